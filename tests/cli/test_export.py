"""`uavplan export`: a plan.json exported from the command line, and its input errors."""

from __future__ import annotations

import json

from uavplan.planning.plan import save_plan


def test_cli_export(tiny_plan_and_scenario, tmp_path, capsys):
    """uavplan export writes the folder and prints items, files and required params per UAV."""
    from uavplan.cli import main

    plan, scen = tiny_plan_and_scenario
    pj = save_plan(plan, tmp_path / "plan.json")
    out = tmp_path / "out"
    rc = main(["export", str(pj), "--firmware", "ardupilot", "--swap", "continuous", "--cycles", "2", "-o", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "uav 1: 15 items at 30 m -> uav1-ardupilot.plan, uav1-ardupilot.waypoints" in text
    assert "requires: MIS_OPTIONS=4 DISARM_DELAY=0" in text
    assert (out / "missions-ardupilot.json").is_file()
    rc = main(["export", str(pj), "--firmware", "both", "--format", "plan", "-o", str(out), "--json"])
    data = json.loads(capsys.readouterr().out)
    assert rc == 0 and set(data["manifests"]) == {"px4", "ardupilot"}
    rc = main(["export", str(pj), "--altitude-step-m", "5", "--return", "rtl"])  # default outdir: plan's folder
    assert rc == 0 and (tmp_path / "uav1-px4.plan").is_file()
    capsys.readouterr()


def test_cli_export_errors(tiny_plan_and_scenario, tmp_path, capsys):
    """Bad input exits 2 with an error line and no traceback: missing plan, bad firmware, bad option."""
    from uavplan.cli import main

    plan, scen = tiny_plan_and_scenario
    pj = save_plan(plan, tmp_path / "plan.json")
    assert main(["export", str(tmp_path / "none.json")]) == 2
    assert "error:" in capsys.readouterr().err
    assert main(["export", str(pj), "--firmware", "inav"]) == 2
    assert "firmware must be px4, ardupilot or both" in capsys.readouterr().err
    assert main(["export", str(pj), "--cycles", "2"]) == 2
    err = capsys.readouterr().err
    assert "cycles must be 1" in err and "Traceback" not in err
    assert not (tmp_path / "uav1-px4.plan").exists()
