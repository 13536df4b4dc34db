"""Field safety (issue 12): infeasible plans never go up silently; thin slack is warned about."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from uavplan.cli import main
from uavplan.plan import build_plan, save_plan
from uavplan.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
DEAD = ["--connect", "udpout:127.0.0.1:9", "--timeout", "0.5"]  # nothing answers there


def _split_plan(tmp_path: Path, uavs: int = 3) -> Path:
    """paper-15 split by hand into `uavs` UAVs: UAV 2 misses periods. Saved as tmp/plan.json."""
    scen = load_scenario(ROOT / "missions" / "paper-15.toml")
    ids = list(scen.node_ids)
    per = len(ids) // uavs
    parts = [tuple(ids[i * per:(i + 1) * per]) for i in range(uavs)]
    parts[-1] = tuple(ids[(uavs - 1) * per:])
    longest = max(len(p) for p in parts)
    routes = [p + p[:1] * (longest - len(p)) for p in parts]
    plan = build_plan(scen, list(zip(parts, routes)), seed=0, algorithm="given", steps=longest + 2)
    assert not plan.feasible
    return save_plan(plan, tmp_path / "plan.json")


def _tiny_copy(tmp_path: Path, extra_fleet: str = "", extra_planner: str = "") -> Path:
    text = (ROOT / "missions" / "tiny.toml").read_text()
    text = text.replace("[fleet]\n", "[fleet]\n" + extra_fleet, 1).replace("[planner]\n", "[planner]\n" + extra_planner, 1)
    p = tmp_path / "tiny.toml"
    p.write_text(text)
    return p


def _endurance_plan(tmp_path: Path) -> Path:
    """tiny with endurance_s = 150 s: its route 1,2,3,1 flies 180 s, so the plan fails on endurance only."""
    scen = load_scenario(_tiny_copy(tmp_path, "endurance_s = 150.0\n"))
    plan = build_plan(scen, [((1, 2, 3), (1, 2, 3, 1))], seed=0, algorithm="manual")
    assert not plan.feasible and [f.node for f in plan.failures] == [None]
    return save_plan(plan, tmp_path / "plan.json")


def test_export_refuses_an_infeasible_plan_and_writes_nothing(tmp_path, capsys):
    """export of a plan that misses periods: exit 1, one error naming the failure and --allow-infeasible, no file."""
    plan = _split_plan(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["export", str(plan), "-o", str(tmp_path / "m")]) == 1
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "infeasible" in err and "UAV 2" in err and "--allow-infeasible" in err
    assert "Traceback" not in err and sorted(p.name for p in tmp_path.iterdir()) == before


def test_export_allow_infeasible_warns_even_quiet_and_the_manifest_records_it(tmp_path, capsys):
    """--allow-infeasible exports with a warning (also under -q); the manifest records feasible, failures and slack."""
    plan = _split_plan(tmp_path)
    assert main(["export", str(plan), "-o", str(tmp_path / "m"), "--allow-infeasible", "-q"]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "INFEASIBLE" in err
    man = json.loads((tmp_path / "m" / "missions-px4.json").read_text())
    assert man["feasible"] is False and {f["uav"] for f in man["failures"]} == {2}
    assert set(man["slack"]) == {"1", "2", "3"} and man["slack"]["2"]["slack_s"] < 0


def test_upload_refuses_an_infeasible_export_before_any_traffic(tmp_path, capsys):
    """upload of an infeasible plan's export: exit 1 and the refusal, not a link error (nothing was sent)."""
    plan = _split_plan(tmp_path)
    main(["export", str(plan), "-o", str(tmp_path / "m"), "--allow-infeasible", "-q"])
    capsys.readouterr()
    assert main(["upload", str(tmp_path / "m"), *DEAD]) == 1
    err = capsys.readouterr().err
    assert "infeasible" in err and "--allow-infeasible" in err and "heartbeat" not in err


def test_upload_refuses_one_file_of_an_infeasible_export(tmp_path, capsys):
    """A single mission file is checked against the manifest beside it that lists it."""
    plan = _split_plan(tmp_path)
    main(["export", str(plan), "-o", str(tmp_path / "m"), "--allow-infeasible", "-q"])
    capsys.readouterr()
    assert main(["upload", str(tmp_path / "m" / "uav1-px4.plan"), *DEAD]) == 1
    assert "--allow-infeasible" in capsys.readouterr().err


def test_plan_command_missions_of_an_infeasible_plan_are_refused_by_upload(tmp_path, capsys):
    """`plan` writes an infeasible plan's missions, but upload then refuses them: never 'all verified' silently."""
    rc = main(["plan", str(ROOT / "missions" / "paper-15.toml"), "-o", str(tmp_path / "o"), "--uavs", "1",
               "--pop-size", "16", "--generations", "2", "--workers", "1", "--firmware", "px4", "-q"])
    assert rc == 1
    assert "upload" in capsys.readouterr().err
    assert main(["upload", str(tmp_path / "o"), *DEAD]) == 1
    assert "infeasible" in capsys.readouterr().err


def test_upload_allow_infeasible_uploads_with_a_warning(tmp_path, capsys):
    """With --allow-infeasible the upload goes ahead (verified, exit 0) and warns that the plan is infeasible."""
    from uavplan.link.mock import MockAutopilot

    plan = _split_plan(tmp_path, uavs=1)
    main(["export", str(plan), "-o", str(tmp_path / "m"), "--allow-infeasible", "-q"])
    capsys.readouterr()
    mock = MockAutopilot(firmware="px4", sysid=1).start()
    try:
        rc = main(["upload", str(tmp_path / "m"), "--connect", mock.url, "--allow-infeasible", "--timeout", "3", "-q"])
    finally:
        mock.stop()
    err = capsys.readouterr().err
    assert rc == 0 and "warning:" in err and "INFEASIBLE" in err


def test_endurance_failure_says_endurance(tmp_path, capsys):
    """A plan that only exceeds the battery endurance says 'endurance' in the verdict and the refusal, not 'periods'."""
    from uavplan.cli.cmd_plan import print_verdict
    from uavplan.plan import load_plan

    path = _endurance_plan(tmp_path)
    plan, _ = load_plan(path)
    print_verdict(plan)
    err = capsys.readouterr().err
    assert "endurance" in err and "miss periods" not in err and "misses periods" not in err
    assert main(["export", str(path), "-o", str(tmp_path / "m")]) == 1
    err = capsys.readouterr().err
    assert "battery endurance 150.0 s" in err and "> period" not in err
