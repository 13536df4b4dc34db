"""What the commands write and print: no stale files beside a new plan, umask-respecting files, one -q, one 'slack'."""

from __future__ import annotations

import os
import stat

import pytest

from uavplan.cli import main

from tests.helpers import MISSIONS, QUICK_PLANNER as FAST

P15 = str(MISSIONS / "paper-15.toml")
TINY = str(MISSIONS / "tiny.toml")


def test_replanning_into_a_folder_removes_the_older_plans_files(tmp_path, capsys):
    """A 2-UAV plan into a folder holding a 3-UAV plan (and its plots): uav3-* and the old plots are gone, and said so."""
    out = tmp_path / "out"
    main(["plan", P15, "-o", str(out), "--uavs", "3", "-q"] + FAST)
    (out / "plots").mkdir()
    (out / "plots" / "allocation.png").write_bytes(b"\x89PNG old")
    (out / "notes.txt").write_text("mine\n")
    capsys.readouterr()
    main(["plan", P15, "-o", str(out), "--uavs", "2"] + FAST)
    err = capsys.readouterr().err
    names = {p.name for p in out.iterdir()}
    assert not any(n.startswith("uav3-") for n in names) and {"uav2-px4.plan", "uav2-ardupilot.waypoints"} <= names
    assert not (out / "plots" / "allocation.png").exists() and (out / "notes.txt").exists()
    assert "removed" in err and "uav3-px4.plan" in err


def test_plan_no_export_removes_the_older_plans_missions(tmp_path, capsys):
    """plan --no-export over an older plan's folder leaves no mission file that does not match the new plan.json."""
    out = tmp_path / "out"
    main(["plan", P15, "-o", str(out), "--uavs", "2", "-q"] + FAST)
    main(["plan", P15, "-o", str(out), "--uavs", "2", "--no-export", "-q"] + FAST)
    assert sorted(p.name for p in out.iterdir()) == ["plan.json"]


def test_export_removes_stale_uav_files_of_the_same_firmware_only(tmp_path, capsys):
    """export of a 2-UAV plan over a 3-UAV export: uav3-px4.* removed, the other firmware's files left alone."""
    a, b, ex = tmp_path / "a", tmp_path / "b", tmp_path / "ex"
    main(["plan", P15, "-o", str(a), "--uavs", "3", "--no-export", "-q"] + FAST)
    main(["plan", P15, "-o", str(b), "--uavs", "2", "--no-export", "-q"] + FAST)
    main(["export", str(a / "plan.json"), "--firmware", "both", "-o", str(ex), "-q", "--allow-infeasible"])
    main(["export", str(b / "plan.json"), "--firmware", "px4", "-o", str(ex), "--allow-infeasible"])
    names = {p.name for p in ex.iterdir()}
    assert "uav3-px4.plan" not in names and "uav3-px4.waypoints" not in names
    assert "uav3-ardupilot.plan" in names  # another firmware's export: not this run's business
    assert "uav3-px4.plan" in capsys.readouterr().err


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_written_files_respect_the_umask(tmp_path, mask, mode):
    """Every file plan writes has mode 0666 & ~umask (it used to be 0600 whatever the umask)."""
    old = os.umask(mask)
    try:
        assert main(["plan", TINY, "-o", str(tmp_path / "o"), "-q"] + FAST) == 0
    finally:
        os.umask(old)
    files = [p for p in (tmp_path / "o").iterdir() if p.is_file()]
    assert files and {stat.S_IMODE(p.stat().st_mode) for p in files} == {mode}


@pytest.fixture(scope="module")
def tiny_plan_folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("q")
    assert main(["plan", TINY, "-o", str(d / "o"), "-q", "--firmware", "px4"] + FAST) == 0
    return d


QUIET_RUNS = {
    "validate": lambda d: ["validate", TINY],
    "evaluate": lambda d: ["evaluate", TINY, "--route", "1,2,3,1"],
    "route": lambda d: ["route", TINY, "--pop-size", "8", "--generations", "2"],
    "plan": lambda d: ["plan", TINY, "-o", str(d / "p")] + FAST,
    "report": lambda d: ["report", str(d / "o" / "plan.json")],
    "simulate": lambda d: ["simulate", str(d / "o" / "plan.json"), "--cycles", "3"],
    "show": lambda d: ["show", str(d / "o" / "plan.json"), "-o", str(d / "plots"), "--cycles", "2"],
    "export": lambda d: ["export", str(d / "o" / "plan.json"), "-o", str(d / "ex")],
    "mock-autopilot": lambda d: ["mock-autopilot", "--listen", "udpin:127.0.0.1:0", "--seconds", "0.1"],
}


@pytest.mark.parametrize("command", sorted(QUIET_RUNS))
def test_quiet_prints_nothing_on_stdout_in_every_command(tiny_plan_folder, tmp_path, capsys, command):
    """-q on a good input: exit 0, stdout empty, stderr empty, in every command (the same meaning everywhere)."""
    argv = QUIET_RUNS[command](tiny_plan_folder) + ["-q"]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    assert out == "" and err == ""


def test_quiet_failure_is_one_verdict_line_on_stderr(tmp_path, capsys):
    """-q on failures: stdout empty, one verdict line on stderr (simulate with late swaps, report/evaluate infeasible)."""
    d = tmp_path
    assert main(["plan", TINY, "-o", str(d / "o"), "-q", "--no-export"] + FAST) == 0
    assert main(["simulate", str(d / "o" / "plan.json"), "--swap-delay-s", "const:100", "-q"]) == 1
    out, err = capsys.readouterr()
    assert out == "" and err.splitlines()[-1].startswith("FAILED:") and len(err.splitlines()) == 1
    assert main(["evaluate", TINY, "--route", "1,2,3,2", "-q"]) == 1
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("FAILED: the route is infeasible") and len(err.splitlines()) == 1


def test_calibrate_has_quiet_and_says_it_needs_an_output(tmp_path, capsys):
    """calibrate -q without -o would print nothing useful: exit 2 with a message asking for -o."""
    assert main(["calibrate", str(tmp_path / "x.tlog"), "-q"]) == 2
    assert "-o" in capsys.readouterr().err


def test_evaluate_calls_period_minus_revisit_margin_not_slack(capsys):
    """'slack' means the swap delay a UAV absorbs; evaluate's per-node period − revisit column is 'margin'."""
    main(["evaluate", TINY, "--route", "1,2,3,1"])
    out = capsys.readouterr().out
    assert "margin s" in out and "slack" not in out
