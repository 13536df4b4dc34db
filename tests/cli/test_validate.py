"""`uavplan validate`: the summary, warnings, -q, bad files (exit 2, no traceback) and unknown commands."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from uavplan.cli import main

from tests.helpers import DATA, MISSIONS, TWO_BASES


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


def test_validate_lists_every_base_and_each_uav_with_its_own_values(capsys):
    """Several bases (issue 27): a line per base (position, places, swap, its UAVs), the fleet's speeds and swaps as
    ranges (no one speed claimed), node distances from the nearest base, each UAV with its base and own values."""
    assert main(["validate", str(TWO_BASES)]) == 0
    out = capsys.readouterr().out
    lines = {ln.split(":")[0].strip(): ln for ln in out.splitlines()}
    assert "-35.3402000, 149.1650000, 580 m AMSL, max 3 UAV(s), swap 90 s, UAV(s) 1, 2" in lines["base      north"]
    south = lines["base      south"]
    assert "-35.3672000, 149.1650000, 584 m AMSL (+0 m E, -2996 m N of north), places not limited, swap 60 s, UAV(s) 3" in south
    assert "fleet     3 UAV(s) at 2 base(s), 8-12 m/s, swap 60-90 s, K = 8 steps, cruise 40-45 m" in out
    assert "6 at 280-511 m from the nearest base" in out  # site 4 is 280 m from south, 2.8 km from north
    (u3,) = [ln for ln in out.splitlines() if ln.startswith("  UAV 3 ")]
    assert "base south, pad +0.0 m E, +0.0 m N of it (-35.3672000, 149.1650000)" in u3
    assert "8 m/s, endurance 900 s, swap 60 s, timing copter" in u3 and "cruise 45 m" in u3
    (u2,) = [ln for ln in out.splitlines() if ln.startswith("  UAV 2 ")]
    assert "base north" in u2 and "10 m/s, endurance not limited, swap 90 s" in u2


def test_validate_json_lists_the_bases_and_the_roster(capsys, tmp_path):
    src = tmp_path / "fw.toml"
    src.write_text(TWO_BASES.read_text().replace("speed_mps = 8\n", 'speed_mps = 8\nfirmware = "px4"\nsysid = 7\n'))
    assert main(["validate", "--json", str(src)]) == 0
    s = json.loads(capsys.readouterr().out)
    assert [(b["id"], b["lat"], b["lon"], b["max_uavs"], b["swap_s"], b["uavs"]) for b in s["bases"]] == [
        ("north", -35.3402, 149.165, 3, 90.0, [1, 2]),
        ("south", -35.3672, 149.165, None, 60.0, [3]),
    ]
    u = {a["uav"]: a for a in s["uavs"]}
    assert (u[3]["base"], u[3]["speed_mps"], u[3]["endurance_s"], u[3]["swap_s"]) == ("south", 8.0, 900.0, 60.0)
    assert (u[3]["firmware"], u[3]["sysid"], u[3]["timing"], u[3]["cruise_altitude_m"]) == ("px4", 7, "copter", 45.0)
    assert (u[3]["pad"]["lat"], u[3]["pad"]["lon"]) == (-35.3672, 149.165)
    assert u[1]["firmware"] is None and u[1]["sysid"] is None
    assert s["fleet"]["speed_mps"] is None and s["fleet"]["speed_range_mps"] == [8.0, 12.0]
    assert s["fleet"]["swap_s"] is None and s["fleet"]["swap_range_s"] == [60.0, 90.0]
    assert s["node_distance_m"]["from"] == "the nearest base" and round(s["node_distance_m"]["min"]) == 280


def test_validate_of_one_base_has_no_roster(capsys):
    assert main(["validate", "--json", str(MISSIONS / "tiny.toml")]) == 0
    s = json.loads(capsys.readouterr().out)
    assert "bases" not in s and "uavs" not in s and s["fleet"]["speed_mps"] == 10.0
