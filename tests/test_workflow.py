"""uavplan.ops.workflow: what `plan`, `replan` and `export` do, one library call each, printing nothing."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from uavplan.ops.workflow import export_plan_file, plan_scenario, replan_plan

from tests.helpers import PAPER15, TINY

QUICK = {"pop_size": 8, "generations": 2, "workers": 1}


@pytest.fixture(scope="module")
def paper15_plan(tmp_path_factory) -> Path:
    """plan.json of paper-15 for 2 UAVs made with a quick search and the paper's operators."""
    out = tmp_path_factory.mktemp("wf-paper15")
    scen = out / "paper-15.toml"
    text = PAPER15.read_text(encoding="utf-8")
    assert "operators" not in text  # the scenario leaves [planner] operators at its default
    scen.write_text(text, encoding="utf-8")
    res = plan_scenario(scen, out / "plan", uavs=2, planner={**QUICK, "operators": "paper"}, firmware=None)
    return res.plan_path


def test_plan_scenario_writes_the_plan_and_missions_and_removes_what_an_earlier_plan_left(tmp_path, capsys):
    shutil.copy(TINY, tmp_path / "tiny.toml")
    first = plan_scenario(tmp_path / "tiny.toml", tmp_path / "out", planner=QUICK)
    assert first.written[-1] == first.plan_path == tmp_path / "out" / "plan.json"
    assert first.exported and {p.name for p in first.written} >= {"uav1-px4.plan", "uav1-ardupilot.waypoints", "plan.json"}
    assert all(p.is_file() for p in first.written) and first.removed == ()
    assert first.scenario.planner.pop_size == 8 and first.plan.feasible
    again = plan_scenario(tmp_path / "tiny.toml", tmp_path / "out", planner=QUICK, firmware=None)
    assert again.written == (again.plan_path,) and not again.exported
    assert sorted(p.name for p in again.removed) == sorted(p.name for p in first.written[:-1])
    assert not any(p.exists() for p in again.removed)
    assert capsys.readouterr() == ("", "")


def test_replan_plan_uses_the_plans_own_planner_settings_unless_told_otherwise(paper15_plan, tmp_path):
    res = replan_plan(paper15_plan, [2], tmp_path / "r", firmware=None)
    pl = res.scenario.planner
    assert (pl.pop_size, pl.generations, pl.operators) == (8, 2, "paper")  # as recorded in the plan, not the scenario's
    assert [u.id for u in res.plan.uavs] == [1] and res.lost == (2,) and res.previous is not None
    assert res.plan_path.is_file()
    told = replan_plan(paper15_plan, [2], tmp_path / "r2", planner={"pop_size": 12, "workers": 1}, firmware=None)
    assert (told.scenario.planner.pop_size, told.scenario.planner.generations) == (12, 2)


def test_export_plan_file_builds_everything_before_it_writes(paper15_plan, tmp_path):
    out = tmp_path / "e"
    seen = []

    def before_write(warnings: tuple[str, ...]) -> None:
        seen.append((warnings, out.exists()))

    res = export_plan_file(paper15_plan, out, firmware="both", formats="plan", before_write=before_write)
    assert seen == [((), False)]  # called once, nothing written yet
    assert sorted(res.manifests) == ["ardupilot", "px4"] and res.warnings == () and res.removed == ()
    assert sorted(p.name for p in res.written) == sorted(
        [f"uav{n}-{fw}.plan" for n in (1, 2) for fw in ("px4", "ardupilot")] + ["missions-px4.json", "missions-ardupilot.json"]
    )
    assert all(p.is_file() for p in res.written)
