"""Per-UAV steps per cycle ([fleet] steps_mode = "per-uav", the default) and PyVRP's seed (issue 29).

Every UAV flies its own K (at most [fleet] steps, at least its sites + 2): the planner, plan.json,
load_plan, the report, the exporter and the watch all read a UAV's K from its route. "fixed"
keeps the paper's one K for every UAV, and its plan.json as it was.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from uavplan.cli import main
from uavplan.errors import PlanError
from uavplan.model.evaluate import RouteProblem, evaluate_path
from uavplan.model.scenario import load_scenario, scenario_from_dict
from uavplan.planning.allocate import balance, min_fleet, step_ladder
from uavplan.planning.plan import build_plan, load_plan, plan_to_dict, save_plan
from uavplan.planning.vrp import vrp_shares
from tests.helpers import MISSIONS, feasible_by_scalar

BASE = {"lat": -35.363261, "lon": 149.165230}


def _scen(nodes, steps=10, uavs=1, mode="per-uav", swap=30.0):
    return scenario_from_dict(
        {
            "name": "k",
            "base": BASE,
            "fleet": {"uavs": uavs, "speed_mps": 10.0, "swap_s": swap, "steps": steps, "timing": "paper", "steps_mode": mode},
            "planner": {"seed": 0, "pop_size": 60, "generations": 15},
            "nodes": [{"id": i + 1, "x_m": x, "y_m": y, "period_s": T} for i, (x, y, T) in enumerate(nodes)],
        }
    )


def _exact(problem):
    """Solve by enumeration (tiny problems): the best path by the evaluator's cost, for step_ladder tests."""
    from itertools import product

    from uavplan.model.evaluate import evaluate_population

    m, L = problem.m, problem.steps - 2
    rows = [
        [0, *b, 0]
        for b in product(range(1, m + 1), repeat=L)
        if set(b) == set(range(1, m + 1)) and all(b[i] != b[i + 1] for i in range(L - 1))
    ]
    arr = np.array(rows, dtype=np.int64)
    best = arr[int(np.argmin(evaluate_population(problem, arr).cost))]
    return best, evaluate_path(problem, best)


def test_the_ladder_stops_at_one_visit_each_when_that_meets_every_period():
    scen = _scen([(500, 0, 3000), (0, 500, 3000), (-500, 0, 3000)])
    problem = RouteProblem.from_scenario(scen, (1, 2, 3), steps=8)
    p, path, ev = step_ladder(problem, _exact)
    assert p.steps == 5 and len(path) == 5 and ev.feasible


def test_the_ladder_adds_a_visit_for_a_site_due_more_often_than_a_loop():
    # Site 1 (near the base, due every 250 s) is late on a one-visit loop of 240 s flight + 30 s swap; a second
    # visit within the loop meets it, and the ladder climbs by the one late site to K = 6.
    scen = _scen([(200, 0, 250), (1000, 0, 5000), (900, 400, 5000)])
    problem = RouteProblem.from_scenario(scen, (1, 2, 3), steps=9)
    once = evaluate_path(problem.__class__(**{**_fields(problem), "steps": 5}), np.array([0, 1, 2, 3, 0]))
    assert not once.feasible
    p, path, ev = step_ladder(problem, _exact)
    assert p.steps == 6 and ev.feasible and list(path).count(1) == 2


def _fields(problem):
    return {f.name: getattr(problem, f.name) for f in dataclasses.fields(problem) if f.init}


def test_the_ladder_returns_the_least_late_route_when_no_k_meets_the_periods():
    scen = _scen([(1000, 0, 250), (0, 1000, 250)], swap=30.0)
    problem = RouteProblem.from_scenario(scen, (1, 2), steps=6)
    p, _, ev = step_ladder(problem, _exact)
    assert not ev.feasible
    W = [_exact(RouteProblem.from_scenario(scen, (1, 2), steps=k))[1].overdue_penalty for k in (4, 5, 6)]
    assert ev.overdue_penalty == pytest.approx(min(W))


def test_one_node_shares_fly_k_3_under_per_uav_steps_and_are_refused_fixed():
    nodes = [(800, 0, 3000), (0, 800, 3000), (-800, 0, 3000)]
    plan = balance(_scen(nodes, steps=8, uavs=3), workers=1)
    assert plan.feasible and [u.steps for u in plan.uavs] == [3, 3, 3]
    from uavplan.errors import ScenarioError

    with pytest.raises(ScenarioError, match="at least 6 nodes"):
        _scen(nodes, steps=8, uavs=3, mode="fixed")


@pytest.fixture(scope="module")
def p43_auto():
    scen = load_scenario(MISSIONS / "paper-43.toml")
    return scen, min_fleet(scen, workers=1)


def test_paper43_needs_two_uavs_each_with_its_own_k_and_every_route_rechecked(p43_auto):
    """The issue's first figure: 2 UAVs (PyVRP's single-visit fleet; the paper's one K needed 3)."""
    scen, (n, plan) = p43_auto
    assert n == 2 and plan.feasible and all(feasible_by_scalar(scen, plan))
    assert plan.steps_mode == "per-uav" and plan.steps == 30
    for u in plan.uavs:
        assert u.steps == len(u.route) + 2 <= 30 and u.steps >= len(u.nodes) + 2
    fs = plan.extra["fleet_search"]
    assert fs["pyvrp"]["uavs"] == 2 and fs["pyvrp"]["feasible"]


def test_a_per_uav_plan_json_records_each_k_and_loads_back(p43_auto, tmp_path):
    scen, (_, plan) = p43_auto
    path = save_plan(plan, tmp_path / "plan.json")
    data = json.loads(path.read_text())
    assert data["steps_mode"] == "per-uav" and list(data)[list(data).index("steps") + 1] == "steps_mode"
    assert [u["steps"] for u in data["uavs"]] == [u.steps for u in plan.uavs]
    # save_plan records the scenario's path relative to plan.json: put the plan beside the bundled mission
    data["scenario"]["path"] = str(MISSIONS / "paper-43.toml")
    path.write_text(json.dumps(data))
    back, _ = load_plan(path)
    assert [u.route for u in back.uavs] == [u.route for u in plan.uavs] and back.steps_mode == "per-uav"
    data["uavs"][0]["steps"] += 1
    path.write_text(json.dumps(data))
    with pytest.raises(PlanError, match="recorded steps"):
        load_plan(path)


def test_a_route_longer_than_steps_allows_is_refused():
    scen = _scen([(500, 0, 3000), (0, 500, 3000)], steps=5)
    with pytest.raises(PlanError, match="more than steps = 5 allows"):
        build_plan(scen, [((1, 2), (1, 2, 1, 2))], seed=0, algorithm="given")


def test_a_fixed_plan_json_has_no_per_uav_keys():
    """steps_mode = "fixed": plan.json as it was before per-UAV steps (no steps_mode, no UAV steps)."""
    scen = _scen([(500, 0, 3000), (0, 500, 3000)], steps=5, mode="fixed")
    d = plan_to_dict(build_plan(scen, [((1, 2), (1, 2, 1))], seed=0, algorithm="given"))
    assert "steps_mode" not in d and "steps" not in d["uavs"][0] and d["steps"] == 5


def test_more_steps_never_needs_more_uavs_on_paper43(p43_auto):
    scen, (n30, _) = p43_auto
    n24, _ = min_fleet(scen.replace(fleet=dataclasses.replace(scen.fleet, steps=24)), workers=1)
    n40, _ = min_fleet(scen.replace(fleet=dataclasses.replace(scen.fleet, steps=40)), workers=1)
    assert n40 <= n30 <= n24


def test_pyvrp_loops_partition_the_sites_and_are_the_same_for_a_seed():
    scen = load_scenario(MISSIONS / "paper-43.toml")
    a, b = vrp_shares(scen, seed=3), vrp_shares(scen, seed=3)
    assert a is not None and b is not None and a.routes == b.routes
    assert sorted(v for r in a.routes for v in r) == sorted(scen.node_ids)
    assert all(len(r) <= scen.fleet.steps - 2 for r in a.routes) and a.feasible
    for r in a.routes:  # each loop, flown once, meets every period: the evaluator says so
        p = RouteProblem.from_scenario(scen, tuple(sorted(r)), steps=len(r) + 2)
        assert evaluate_path(p, p.path_from_route(r)).feasible


def test_export_and_watch_follow_each_uavs_own_route(p43_auto, tmp_path):
    """Each UAV's mission visits its route once per cycle (its own K), and the watch maps every waypoint to a site."""
    from uavplan.missions.formats import load_export, prepare_export, write_export
    from uavplan.ops.watch import seq_sites

    scen, (_, plan) = p43_auto
    files, mans = prepare_export(plan, scen.replace(fleet=dataclasses.replace(scen.fleet, uavs=2)), "ardupilot", swap="sortie")
    write_export(tmp_path, files, mans)
    for m in load_export(tmp_path, "ardupilot"):
        u = plan.uav(m.uav_id)
        wps = [it for it in m.items if it.command == 16]
        assert len(wps) == len(u.route)
        sites = seq_sites(list(m.items), list(u.route), "test")
        assert list(sites.values()) == list(u.route)


def test_plan_cli_prints_each_k_and_the_bound(tmp_path, capsys):
    rc = main(
        ["plan", str(MISSIONS / "paper-43.toml"), "-o", str(tmp_path / "o"), "--uavs", "auto", "--no-export", "--workers", "1"]
    )
    out = capsys.readouterr().out
    assert rc == 0 and "smallest feasible fleet: 2 UAV(s)" in out
    assert "lower bound: 2 UAV(s): optimal, it equals the lower bound (capacity" in out
    header = next(ln for ln in out.splitlines() if ln.startswith("UAV"))
    assert header.split()[:3] == ["UAV", "nodes", "K"]
    data = json.loads((tmp_path / "o" / "plan.json").read_text())
    assert data["bounds"]["min_uavs"] == 2 and data["bounds"]["optimal_fleet"] is True
    for u in data["uavs"]:
        assert u["loop_lower_s"] <= u["loop_tsp_s"] + 1e-9 <= u["flight_time_s"] + 1e-6 or len(u["route"]) > len(u["nodes"])


def test_evaluate_takes_a_route_shorter_than_steps_allows_as_its_own_k(tmp_path, capsys):
    """`uavplan evaluate` under per-UAV steps: a route of fewer than steps - 2 interior steps is flown with K = its
    length + 2; under "fixed" it is refused, naming the --steps that evaluates it."""
    text = (MISSIONS / "tiny.toml").read_text()
    assert main(["evaluate", str(MISSIONS / "tiny.toml"), "--route", "1,2,3", "--json"]) in (0, 1)
    out = json.loads(capsys.readouterr().out)
    assert out["route"] == [1, 2, 3] and out["max_revisit_s"]["1"] == pytest.approx(out["loop_period_s"])
    fixed = tmp_path / "tiny-fixed.toml"
    fixed.write_text(text.replace("[fleet]\n", '[fleet]\nsteps_mode = "fixed"\n', 1))
    assert main(["evaluate", str(fixed), "--route", "1,2,3"]) == 2
    assert "give --steps 5" in capsys.readouterr().err


def test_the_fleet_search_goes_down_from_pyvrps_fleet_and_screens_smaller_sizes():
    """Two clusters 2 km east and west: no bound rules out one UAV, PyVRP needs two (one loop over both is ~800 s
    against 670 s). The search tries PyVRP's 2 first, then 1 by the screening planner, and answers 2."""
    nodes = [(2000 + dx, dy, 700) for dx, dy in ((0, 0), (60, 40), (-40, 70))]
    nodes += [(-2000 + dx, dy, 700) for dx, dy in ((0, 0), (50, -60), (-70, 30))]
    scen = _scen(nodes, steps=10, uavs=1)
    n, plan = min_fleet(scen, workers=1)
    fs = plan.extra["fleet_search"]
    assert n == 2 and plan.feasible and fs["lower_bound"] == 1 and fs["pyvrp"]["uavs"] == 2
    assert fs["order"] == "down from PyVRP's fleet"
    assert [(t["uavs"], t["feasible"], t.get("screened", False)) for t in fs["tried"]] == [(2, True, False), (1, False, True)]
    assert "not_tried_below" not in fs  # 1 is the lower bound itself


def test_an_edited_bound_in_plan_json_is_refused(tmp_path, capsys):
    """plan.json "bounds" is checked on load against the scenario: a plan cannot claim an optimal fleet it has not."""
    assert main(["plan", str(MISSIONS / "paper-43.toml"), "-o", str(tmp_path / "o"), "--uavs", "3", "--no-export", "-q"]) == 0
    path = tmp_path / "o" / "plan.json"
    data = json.loads(path.read_text())
    assert data["bounds"]["min_uavs"] == 2 and data["bounds"]["optimal_fleet"] is False
    load_plan(path)
    data["bounds"]["optimal_fleet"] = True
    path.write_text(json.dumps(data))
    with pytest.raises(PlanError, match="key 'bounds'"):
        load_plan(path)
