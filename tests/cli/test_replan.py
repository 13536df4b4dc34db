"""`uavplan replan`: a plan re-made for the UAVs left, its ids, and what it says when the rest cannot fit."""

from __future__ import annotations

import json

import pytest

from uavplan.cli import main

from tests.helpers import MISSIONS, plan_json, QUICK_PLANNER as FAST


@pytest.fixture(scope="module")
def p15_three(tmp_path_factory):
    """paper-15 planned for 3 UAVs as the paper plans (one K = 22 for every UAV; replans keep the plan's mode)."""
    d = tmp_path_factory.mktemp("r15")
    argv = [
        "plan",
        str(MISSIONS / "paper-15.toml"),
        "-o",
        str(d / "o"),
        "--uavs",
        "3",
        "--no-export",
        "-q",
        "--steps-mode",
        "fixed",
    ]
    assert main(argv + FAST) == 0
    return d / "o" / "plan.json"


def test_replan_that_cannot_fit_says_what_would(p15_three, tmp_path, capsys):
    """Losing 2 of 3 UAVs: exit 1, a hint with --steps N and what it gives, and one naming the UAV to keep and what that gives."""
    rc = main(["replan", str(p15_three), "--lost", "2,3", "-o", str(tmp_path / "r"), "--no-export", "-q"] + FAST)
    err = capsys.readouterr().err
    assert rc == 1
    steps_hint = [ln for ln in err.splitlines() if ln.startswith("hint: more steps")]
    assert steps_hint and "--steps " in steps_hint[0] and "would" in steps_hint[0]
    assert "hint: more UAVs: keeping UAV 3 flying, the fleet would meet every period" in err


def test_replan_steps_option_tries_more_steps_without_editing_the_scenario(p15_three, tmp_path, capsys):
    """replan --steps K plans the survivors with K steps (recorded in plan.json); the scenario file is untouched."""

    before = (MISSIONS / "paper-15.toml").read_bytes()
    rc = main(["replan", str(p15_three), "--lost", "3", "-o", str(tmp_path / "r"), "--no-export", "-q", "--steps", "26"] + FAST)
    assert rc in (0, 1)
    assert json.loads((tmp_path / "r" / "plan.json").read_text())["steps"] == 26
    assert (MISSIONS / "paper-15.toml").read_bytes() == before


def test_replan_too_few_steps_says_how_many(p15_three, tmp_path, capsys):
    """One survivor cannot carry 15 sites in 10 steps: exit 1 and the message names --steps 17."""
    rc = main(["replan", str(p15_three), "--lost", "2,3", "-o", str(tmp_path / "r"), "--steps", "10"] + FAST)
    assert rc == 1 and "try --steps 17" in capsys.readouterr().err


def test_replan_after_losing_uav_2(p43_planned, tmp_path, capsys):
    """replan --lost 2: UAVs 1 and 3 carry all nodes, their files are written, the verdict is stated."""
    _, src = p43_planned
    rc = main(["replan", str(src / "plan.json"), "--lost", "2", "-o", str(tmp_path)] + FAST)
    out, err = capsys.readouterr()
    d = json.loads((tmp_path / "plan.json").read_text())
    assert [u["id"] for u in d["uavs"]] == [1, 3]
    assert sorted(n for u in d["uavs"] for n in u["nodes"]) == list(range(1, 44))
    assert d["allocator"]["replan"]["lost"] == [2]
    assert "lost UAV(s) 2; survivors 1, 3" in out
    assert ("every period can still be met" in out) if rc == 0 else ("cannot meet every period" in err and rc == 1)
    names = {p.name for p in tmp_path.iterdir()}
    assert {"uav1-px4.plan", "uav3-ardupilot.plan"} <= names and "uav2-px4.plan" not in names


def test_replan_json(p43_planned, tmp_path, capsys):
    """replan --json prints the new plan with the replan record."""
    _, src = p43_planned
    rc, d = plan_json(capsys, ["replan", str(src / "plan.json"), "--lost", "3", "-o", str(tmp_path), "--no-export"] + FAST)
    assert [u["id"] for u in d["uavs"]] == [1, 2]
    assert d["allocator"]["replan"]["survivors"] == [1, 2] and rc == (0 if d["feasible"] else 1)
    src_uav3 = json.loads((src / "plan.json").read_text())["uavs"][2]["nodes"]
    assert set(d["allocator"]["replan"]["lost_nodes_to"]) == {str(n) for n in src_uav3}


def test_replan_uses_the_plans_own_planner_settings(p43_planned, tmp_path, capsys):
    """Without --pop-size/--generations, replan plans with the settings the plan was made with."""
    _, src = p43_planned
    rc, d = plan_json(
        capsys, ["replan", str(src / "plan.json"), "--lost", "2", "-o", str(tmp_path), "--no-export", "--workers", "1"]
    )
    assert d["allocator"]["planner"]["pop_size"] == 16 and d["allocator"]["planner"]["generations"] == 3


@pytest.mark.parametrize(
    "lost,needle",
    [
        ("7", "has no UAV 7"),
        ("x", "is not a UAV id"),
        ("0", "start at 1"),
        ("1,2,3", "every UAV of the plan is lost"),
        ("1,3", "cannot carry 43 nodes"),
    ],
)
def test_replan_bad_lost_writes_nothing(p43_planned, tmp_path, capsys, lost, needle):
    """Unknown, malformed or all-lost --lost: an error naming it, nothing written."""
    _, src = p43_planned
    out = tmp_path / "o"
    rc = main(["replan", str(src / "plan.json"), "--lost", lost, "-o", str(out)] + FAST)
    err = capsys.readouterr().err
    assert rc in (1, 2) and needle in err and not out.exists()


def test_replan_refuses_a_plan_that_is_not_a_plan(tmp_path, capsys):
    """A file that is not plan.json is bad input."""
    bad = tmp_path / "plan.json"
    bad.write_text("{}")
    assert main(["replan", str(bad), "--lost", "1", "-o", str(tmp_path / "o")]) == 2
    assert "not a uavplan plan.json" in capsys.readouterr().err


def test_the_more_steps_hint_costs_at_most_one_planner_run_per_survivor(p15_three, tmp_path):
    """The more-steps check keeps the replan's shares and routes each again (warm start, then at most one
    planner run): never a whole replan. What it reports is true of the plan it made: same shares, the new K."""
    from uavplan.planning.alternatives import reroute_shares
    from uavplan.ops.workflow import replan_plan

    res = replan_plan(p15_three, [2, 3], tmp_path / "r", firmware=None, alternatives=True)
    new = res.plan
    assert not new.feasible
    alt = next(a for a in res.alternatives if a.kind == "more_steps")
    assert alt.planner_runs <= len(new.uavs)
    checked, runs = reroute_shares(new, res.scenario, alt.steps, new.seed)
    assert runs == alt.planner_runs and checked.steps == alt.steps
    assert [u.nodes for u in checked.uavs] == [u.nodes for u in new.uavs]
    assert checked.feasible == alt.feasible and alt.outcome.startswith("would meet" if alt.feasible else "would still")
