"""The `uavplan` entry point (uavplan/cli/__init__.py): the command list and help, exit codes, signals and pipes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from uavplan.cli import main

from tests.helpers import MISSIONS, ROOT


def test_help_lists_commands_with_examples(capsys):
    """`uavplan --help` lists the commands; each command's help has an example."""
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "validate" in out and "evaluate" in out and "exit codes" in out
    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    assert "example" in capsys.readouterr().out


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc to see the worker processes")
def test_ctrl_c_during_plan_prints_one_line_and_no_worker_traceback(tmp_path):
    """SIGINT to the whole process group while 2 planner workers run: exit 130, one 'error: interrupted' line."""
    import os
    import signal
    import time

    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "uavplan",
            "plan",
            str(MISSIONS / "paper-43.toml"),
            "-o",
            str(tmp_path / "o"),
            "--workers",
            "2",
            "--no-export",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        # As in a terminal's foreground job: a suite started in the background (`pytest &`, nohup)
        # passes SIGINT on ignored, and Python then never turns it into KeyboardInterrupt.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    try:
        for _ in range(600):  # until the worker pool exists (bounded: at most ~60 s)
            if len(_children(proc.pid)) >= 2 or proc.poll() is not None:
                break
            time.sleep(0.1)
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.3)  # let the workers start their first job
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130
    assert err.strip().splitlines() == ["error: interrupted (Ctrl-C)"], err
    assert not (tmp_path / "o" / "plan.json").exists()


def test_broken_pipe_exits_quietly(tmp_path):
    """stdout closed by the reader (`validate … | head -3`): no traceback, no message, exit 141."""
    import os

    r, w = os.pipe()
    os.close(r)
    try:
        res = subprocess.run(
            [sys.executable, "-m", "uavplan", "validate", str(MISSIONS / "paper-43.toml")],
            stdout=w,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
        )
    finally:
        os.close(w)
    assert res.stderr == "" and res.returncode == 141
