"""Field safety (uavplan/analysis/safety.py, and the commands that gate on it): infeasible plans never go up silently;
thin slack is warned about."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from uavplan.cli import main
from uavplan.planning.plan import build_plan, save_plan
from uavplan.model.scenario import load_scenario

from tests.helpers import MISSIONS, QUICK_PLANNER as FAST

DEAD = ["--connect", "udpout:127.0.0.1:9", "--timeout", "0.5"]  # nothing answers there


def _split_plan(tmp_path: Path, uavs: int = 3) -> Path:
    """paper-15 split by hand into `uavs` UAVs: UAV 2 misses periods. Saved as tmp/plan.json."""
    scen = load_scenario(MISSIONS / "paper-15.toml")
    ids = list(scen.node_ids)
    per = len(ids) // uavs
    parts = [tuple(ids[i * per : (i + 1) * per]) for i in range(uavs)]
    parts[-1] = tuple(ids[(uavs - 1) * per :])
    longest = max(len(p) for p in parts)
    routes = [p + p[:1] * (longest - len(p)) for p in parts]
    plan = build_plan(scen, list(zip(parts, routes)), seed=0, algorithm="given", steps=longest + 2)
    assert not plan.feasible
    return save_plan(plan, tmp_path / "plan.json")


def _tiny_copy(tmp_path: Path, extra_fleet: str = "", extra_planner: str = "") -> Path:
    text = (MISSIONS / "tiny.toml").read_text()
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
    rc = main(
        [
            "plan",
            str(MISSIONS / "paper-15.toml"),
            "-o",
            str(tmp_path / "o"),
            "--uavs",
            "1",
            "--pop-size",
            "16",
            "--generations",
            "2",
            "--workers",
            "1",
            "--firmware",
            "px4",
            "-q",
            "--steps-mode",
            "fixed",  # one UAV over 15 sites at the paper's K = 22 misses periods (with its own K it would not)
        ]
    )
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
    from uavplan.planning.plan import load_plan

    path = _endurance_plan(tmp_path)
    plan, _ = load_plan(path)
    print_verdict(plan)
    err = capsys.readouterr().err
    assert "endurance" in err and "miss periods" not in err and "misses periods" not in err
    assert main(["export", str(path), "-o", str(tmp_path / "m")]) == 1
    err = capsys.readouterr().err
    assert "battery endurance 150.0 s" in err and "> period" not in err


# --------------------------------------------------------------------------- Safety 3: margins


def _thin_tiny(tmp_path: Path) -> Path:
    """tiny with node 3's period 210.3 s: its best route revisits node 3 every 210 s, 0.3 s of slack."""
    text = (MISSIONS / "tiny.toml").read_text().replace("period_s = 250", "period_s = 210.3")
    p = tmp_path / "thin.toml"
    p.write_text(text)
    return p


def test_plan_warns_on_thin_slack_naming_uav_and_site(tmp_path, capsys):
    """A feasible plan with 0.3 s of slack: `plan` still exits 0 but warns, naming the UAV and the site (also with -q)."""
    assert (
        main(["plan", str(_thin_tiny(tmp_path)), "-o", str(tmp_path / "o"), "--no-export", "-q", "--steps-mode", "fixed"] + FAST)
        == 0
    )
    err = capsys.readouterr().err
    assert "warning: UAV 1 absorbs only 0.3 s" in err and "site 3" in err and "--min-slack-s" in err


def test_report_and_upload_warn_on_thin_slack(tmp_path, capsys):
    """report and upload warn about the same UAV and site (upload from what the manifest records)."""
    assert (
        main(
            ["plan", str(_thin_tiny(tmp_path)), "-o", str(tmp_path / "o"), "--firmware", "px4", "-q", "--steps-mode", "fixed"]
            + FAST
        )
        == 0
    )
    capsys.readouterr()
    assert main(["report", str(tmp_path / "o" / "plan.json"), "-q"]) == 0
    err = capsys.readouterr().err
    assert "UAV 1 absorbs only 0.3 s" in err and "site 3" in err
    assert main(["upload", str(tmp_path / "o"), "--connect", "udpout:127.0.0.1:9", "--timeout", "0.3"]) == 3
    err = capsys.readouterr().err
    assert "UAV 1 absorbs only 0.3 s" in err and "site 3" in err


def test_min_slack_s_is_honoured_by_planning_and_the_simulation_agrees(tmp_path, capsys):
    """--min-slack-s 30: a feasible plan whose every UAV absorbs a 29 s late swap with no violation in 20 cycles."""
    from uavplan.planning.plan import load_plan
    from uavplan.analysis.safety import plan_slack

    assert (
        main(["plan", str(MISSIONS / "tiny.toml"), "-o", str(tmp_path / "o"), "--no-export", "--min-slack-s", "30", "-q"] + FAST)
        == 0
    )
    plan, scen = load_plan(tmp_path / "o" / "plan.json")
    assert plan.min_slack_s == 30 and scen.planner.min_slack_s == 30
    assert all(s.slack_s >= 30 for s in plan_slack(plan, scen))
    capsys.readouterr()
    assert main(["simulate", str(tmp_path / "o" / "plan.json"), "--swap-delay-s", "const:29", "-q"]) == 0


def test_min_slack_s_makes_a_thin_plan_infeasible_and_says_why(tmp_path, capsys):
    """[planner] min_slack_s = 50 on tiny (40 s at best): infeasible, exit 1, the failure names min_slack_s."""
    p = _tiny_copy(tmp_path, extra_planner="min_slack_s = 50.0\n")
    assert main(["plan", str(p), "-o", str(tmp_path / "o"), "--no-export"] + FAST) == 1
    err = capsys.readouterr().err
    assert "min_slack_s 50" in err and "site 3" in err
    d = json.loads((tmp_path / "o" / "plan.json").read_text())
    assert d["feasible"] is False and d["min_slack_s"] == 50 and d["failures"][0]["min_slack_s"] == 50


def test_uavs_auto_honours_min_slack_s(tmp_path, capsys):
    """paper-15 --uavs auto (the paper's one K): 2 UAVs suffice with no margin, a 500 s margin needs 3."""
    base = [
        "plan",
        str(MISSIONS / "paper-15.toml"),
        "--uavs",
        "auto",
        "--no-export",
        "-q",
        "--json",
        "--steps-mode",
        "fixed",
    ] + FAST
    main(base + ["-o", str(tmp_path / "a")])
    a = json.loads(capsys.readouterr().out)
    main(base + ["-o", str(tmp_path / "b"), "--min-slack-s", "500"])
    b = json.loads(capsys.readouterr().out)
    assert len(a["uavs"]) == 2 and a["feasible"]
    assert len(b["uavs"]) == 3 and b["feasible"] and b["min_slack_s"] == 500


def test_min_slack_s_bad_values_are_refused(tmp_path, capsys):
    """A negative --min-slack-s or [planner] min_slack_s is bad input (exit 2), named, nothing written."""
    assert main(["plan", str(MISSIONS / "tiny.toml"), "-o", str(tmp_path / "o"), "--min-slack-s", "-1"]) == 2
    assert "min_slack_s" in capsys.readouterr().err and not (tmp_path / "o").exists()
    p = _tiny_copy(tmp_path, extra_planner="min_slack_s = -5.0\n")
    assert main(["validate", str(p)]) == 2
    assert "min_slack_s" in capsys.readouterr().err


def test_swap_spread_is_the_default_min_slack_and_the_warning_bar(tmp_path, tiny_plan, tiny_scenario):
    """[fleet] swap_spread_s: the crew's delay spread. Planned for by default (min_slack_s), unless [planner]
    min_slack_s says otherwise; a UAV whose slack is below it is warned about, naming the spread."""
    import dataclasses

    from uavplan.errors import ScenarioError
    from uavplan.analysis.safety import plan_slack_warnings
    from uavplan.model.scenario import load_scenario

    text = (MISSIONS / "tiny.toml").read_text()
    assert "\n[fleet]\n" in text and "min_slack_s" not in text
    (tmp_path / "s.toml").write_text(text.replace("\n[fleet]\n", "\n[fleet]\nswap_spread_s = 120\n", 1))
    assert load_scenario(tmp_path / "s.toml").planner.min_slack_s == 120.0
    spread_text = text.replace("\n[fleet]\n", "\n[fleet]\nswap_spread_s = 120\n", 1)
    (tmp_path / "t.toml").write_text(spread_text.replace("\n[planner]\n", "\n[planner]\nmin_slack_s = 10\n", 1))
    assert load_scenario(tmp_path / "t.toml").planner.min_slack_s == 10.0
    (tmp_path / "bad.toml").write_text(text.replace("\n[fleet]\n", "\n[fleet]\nswap_spread_s = -5\n", 1))
    with pytest.raises(ScenarioError, match="swap_spread_s"):
        load_scenario(tmp_path / "bad.toml")
    # tiny's one UAV absorbs 40 s: silent at the 30 s bar, warned about below a 60 s spread
    assert plan_slack_warnings(tiny_plan, tiny_scenario) == []
    spread = tiny_scenario.replace(fleet=dataclasses.replace(tiny_scenario.fleet, swap_spread_s=60.0))
    (w,) = plan_slack_warnings(tiny_plan, spread)
    assert "absorbs only 40.0 s" in w and "below 60 s, the crew's swap spread [fleet] swap_spread_s" in w
