"""Library messages name the library's parameters; the CLI's messages name its flags (``uavplan.options.OptionNames``)."""

from __future__ import annotations

import ast
import re
import shutil
from pathlib import Path

import pytest

import uavplan
from uavplan.ops.calibrate import MissionLog, mission_segments
from uavplan.cli import main
from uavplan.cli._common import FLAGS
from uavplan.errors import CalibrationError, InfeasibleError, MissionError, PlanError, ScenarioError, SimulationError
from uavplan.missions.formats import load_export, read_manifest
from uavplan.analysis.safety import UavSlack, slack_warnings
from uavplan.analysis.simulate import parse_delay_spec
from uavplan.ops.workflow import export_plan_file, plan_scenario, replan_plan

from tests.helpers import PAPER15, ROOT

FLAG = re.compile(r"(?<![\w-])--[a-z]")


@pytest.fixture(scope="module")
def infeasible_plan(tmp_path_factory) -> Path:
    """plan.json of paper-15 for 2 UAVs (a quick search), infeasible by a huge min_slack_s (made through the library)."""
    out = tmp_path_factory.mktemp("paper15-2")
    scen = out / "paper-15.toml"
    shutil.copy(PAPER15, scen)
    quick = {"pop_size": 8, "generations": 2, "workers": 1, "min_slack_s": 1e5}
    res = plan_scenario(scen, out / "plan", uavs=2, planner=quick, firmware=None)
    assert not res.plan.feasible and res.written == (out / "plan" / "plan.json",)
    return res.plan_path


def _cli(capsys, *argv: str) -> tuple[int, str]:
    code = main(list(argv))
    return code, capsys.readouterr().err


def test_the_library_names_no_cli_flag_in_its_messages():
    """Outside uavplan/cli, no string but a docstring holds a ``--flag``: the CLI adds those."""
    found = []
    for path in sorted((ROOT / "uavplan").rglob("*.py")):
        if "cli" in path.relative_to(ROOT / "uavplan").parts:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        docs = set()
        for node in ast.walk(tree):
            body = getattr(node, "body", None)
            if isinstance(body, list) and body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                docs.add(id(body[0].value))
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
                if FLAG.search(node.value):
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno}: {node.value!r}")
    assert found == []


def test_swap_delay_is_named_swap_delay_in_python_and_the_flag_in_the_cli(infeasible_plan, capsys):
    with pytest.raises(SimulationError) as exc:
        parse_delay_spec("uniform:5:1")
    assert str(exc.value) == "swap_delay 'uniform:5:1': uniform:A:B needs A <= B"
    code, err = _cli(capsys, "simulate", str(infeasible_plan), "--swap-delay-s", "uniform:5:1")
    assert code == 2 and err == "error: --swap-delay-s 'uniform:5:1': uniform:A:B needs A <= B\n"


def test_firmware_is_named_firmware_in_python_and_the_flag_in_the_cli(infeasible_plan, tmp_path, capsys):
    out = tmp_path / "e"
    export_plan_file(infeasible_plan, out, firmware="px4", formats="plan,waypoints", allow_infeasible=True)
    with pytest.raises(MissionError, match=r"is a px4 mission, not firmware ardupilot$"):
        load_export(out / "uav1-px4.plan", "ardupilot")
    with pytest.raises(MissionError, match=r"no such file \(export with firmware ardupilot first\)$"):
        read_manifest(out, "ardupilot")
    bare = tmp_path / "uav1.waypoints"
    shutil.copy(out / "uav1-px4.waypoints", bare)
    with pytest.raises(MissionError, match=r"does not say its firmware; give firmware px4 or ardupilot$"):
        load_export(bare)
    with pytest.raises(MissionError, match=r"give --firmware px4 or ardupilot$"):
        load_export(bare, names=FLAGS)
    code, err = _cli(capsys, "upload", str(out / "uav1-px4.plan"), "--firmware", "ardupilot", "--connect", "udpin:127.0.0.1:0")
    assert code == 2 and err.endswith("is a px4 mission, not --firmware ardupilot\n")
    code, err = _cli(capsys, "upload", str(out), "--firmware", "ardupilot", "--connect", "udpin:127.0.0.1:0")
    assert code == 2 and err.endswith("(export with --firmware ardupilot first)\n")


def test_an_infeasible_plan_names_allow_infeasible_in_python_and_the_flag_in_the_cli(infeasible_plan, tmp_path, capsys):
    with pytest.raises(InfeasibleError) as exc:
        export_plan_file(infeasible_plan, tmp_path / "e")
    text = str(exc.value)
    assert "Plan again (min_fleet, one more UAV" in text and text.endswith("or give allow_infeasible=True to export it anyway")
    assert not (tmp_path / "e").exists()
    code, err = _cli(capsys, "export", str(infeasible_plan), "-o", str(tmp_path / "e"))
    assert code == 1 and "Plan again (--uavs auto, one more UAV" in err
    assert err.endswith("or give --allow-infeasible to export it anyway\n")
    res = export_plan_file(infeasible_plan, tmp_path / "e", allow_infeasible=True)
    assert [w.split(": ", 2)[1] for w in res.warnings] == ["allow_infeasible=True"]
    code, err = _cli(capsys, "export", str(infeasible_plan), "-o", str(tmp_path / "e"), "--allow-infeasible", "-q")
    assert code == 0 and err.startswith(f"warning: {infeasible_plan}: --allow-infeasible: this plan is INFEASIBLE")


def test_thin_slack_names_the_planner_setting_in_python_and_the_flag_in_the_cli():
    rows = [UavSlack(uav=2, slack_s=5.0, node=7)]
    assert slack_warnings(rows)[0].endswith("plan again with PlannerParams.min_slack_s (or [planner] min_slack_s)")
    assert slack_warnings(rows, names=FLAGS)[0].endswith("plan again with --min-slack-s (or [planner] min_slack_s)")


def test_replan_names_lost_steps_and_planner_in_python_and_the_flags_in_the_cli(infeasible_plan, tmp_path, capsys):
    with pytest.raises(PlanError, match=rf"^lost: {re.escape(str(infeasible_plan))} has no UAV 9 \(its UAVs: 1, 2\)$"):
        replan_plan(infeasible_plan, [9], tmp_path / "r")
    with pytest.raises(InfeasibleError, match=r"try steps 17 or more \(no scenario edit needed\)"):
        replan_plan(infeasible_plan, [1], tmp_path / "r", steps=3)
    with pytest.raises(ScenarioError, match=r"^planner overrides: planner: pop_size must be >= 4"):
        replan_plan(infeasible_plan, [1], tmp_path / "r", planner={"pop_size": 2})
    assert not (tmp_path / "r").exists()
    plan = str(infeasible_plan)
    code, err = _cli(capsys, "replan", plan, "--lost", "9", "-o", str(tmp_path / "r"))
    assert code == 2 and err == f"error: --lost: {plan} has no UAV 9 (its UAVs: 1, 2)\n"
    code, err = _cli(capsys, "replan", plan, "--lost", "1", "--steps", "3", "-o", str(tmp_path / "r"))
    assert code == 1 and "try --steps 17 or more (no scenario edit needed)" in err
    code, err = _cli(capsys, "replan", plan, "--lost", "1", "--pop-size", "2", "-o", str(tmp_path / "r"))
    assert code == 2 and err.startswith("error: command line: planner: pop_size must be >= 4")


def test_calibration_asks_for_base_in_python_and_for_the_scenario_in_the_cli():
    log = MissionLog(items=(), events=(), source="flight.tlog")
    with pytest.raises(CalibrationError, match=r"^flight\.tlog: cannot tell where the base is .*; give base$"):
        mission_segments(log)
    with pytest.raises(CalibrationError, match=r"; give --scenario$"):
        mission_segments(log, names=FLAGS)


def test_option_names_is_one_class_for_the_library_and_the_link():
    from uavplan.link import OptionNames

    assert OptionNames is uavplan.OptionNames
    assert FLAGS.firmware == "--firmware" and uavplan.OptionNames().firmware == "firmware"
