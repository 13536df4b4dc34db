"""`uavplan validate`: the summary, warnings, -q, bad files (exit 2, no traceback) and unknown commands."""

from __future__ import annotations

import subprocess
import sys

import pytest

from uavplan.cli import main

from tests.helpers import DATA, MISSIONS


def test_validate_prints_a_summary(capsys):
    """validate names the scenario, the fleet, the nodes and the timing model."""
    assert main(["validate", str(MISSIONS / "paper-43.toml")]) == 0
    out = capsys.readouterr().out
    assert "paper-43" in out and "3 UAV(s)" in out and "43 at" in out and "timing" in out


def test_validate_warnings_go_to_stderr(capsys):
    """Legal but odd input passes with `warning:` lines on stderr."""
    assert main(["validate", str(DATA / "odd-warnings.toml")]) == 0
    assert "warning:" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["broken-toml.toml", "unknown-key.toml", "node-too-far.toml"])
def test_validate_bad_files_exit_2_without_traceback(name):
    """Through the real console script: exit 2, one `error:` line, no Python traceback."""
    proc = subprocess.run([sys.executable, "-m", "uavplan.cli", "validate", str(DATA / name)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.startswith("error:") and "Traceback" not in proc.stderr
    assert proc.stdout == ""


def test_missing_file_and_unknown_command_exit_2(capsys):
    """A missing scenario and an unknown command are bad input (exit 2)."""
    assert main(["validate", "/nonexistent/x.toml"]) == 2
    assert "no such file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["frobnicate"])
    assert exc.value.code == 2


def test_quiet_validate_prints_nothing_and_keeps_the_exit_code(capsys):
    """validate -q: no summary, no warnings; the exit code still tells valid (0) from invalid (2)."""
    assert main(["validate", "-q", str(DATA / "odd-warnings.toml")]) == 0
    got = capsys.readouterr()
    assert got.out == "" and got.err == ""
    assert main(["validate", "-q", str(DATA / "unknown-key.toml")]) == 2
    assert capsys.readouterr().err.startswith("error:")
