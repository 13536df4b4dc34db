"""The planted-instance generator and the balanced (feasibility-first) allocator."""

from __future__ import annotations

import dataclasses
import sys

import pytest

from tests.helpers import ROOT

sys.path.insert(0, str(ROOT / "tools"))

import make_planted  # noqa: E402
from uavplan.allocate import balance, replan, sweep_labels  # noqa: E402
from uavplan.evaluate import RouteProblem, evaluate_path  # noqa: E402
from uavplan.plan import build_plan, plan_to_dict  # noqa: E402


def _quick(scen, pop=200, gens=30):
    return scen.replace(planner=dataclasses.replace(scen.planner, pop_size=pop, generations=gens))


def _feasible_by_scalar(scen, plan) -> list[bool]:
    out = []
    for u in plan.uavs:
        pr = RouteProblem.from_scenario(scen, u.nodes, steps=plan.steps, uav_id=u.id)
        out.append(evaluate_path(pr, pr.path_from_route(u.route)).feasible)
    return out


@pytest.mark.parametrize("timing", ["paper", "copter"])
@pytest.mark.parametrize("sites,uavs,seed", [(40, 2, 0), (120, 6, 3)])
def test_planted_solution_meets_every_period_with_its_slack(sites, uavs, seed, timing):
    """The planted allocation covers every site once and meets every period with >= 8 % to spare (scalar evaluator)."""
    p = make_planted.planted(sites, uavs, seed=seed, timing=timing)
    assert make_planted.verify(p) >= 0.08
    scen = p.scenario()
    assert len(scen.nodes) == sites and scen.fleet.uavs == uavs
    assert scen.fleet.steps == max(len(set(r)) for r in p.routes) + 3  # capacity K - 2 is one site above the share
    plan = build_plan(scen, p.assignments, seed=0, algorithm="planted")
    assert plan.feasible and all(_feasible_by_scalar(scen, plan))


def test_planted_ids_are_shuffled_and_the_toml_round_trips():
    """Site ids do not follow the sectors, and the TOML text parses to the same scenario."""
    import tomllib

    p = make_planted.planted(60, 3, seed=1)
    first = sorted(p.routes[0])
    assert first != list(range(1, len(first) + 1))
    assert tomllib.loads(p.toml)["nodes"] == p.data["nodes"]


def test_sweep_gives_equal_counts_within_the_bounds():
    """Every angular sweep splits the nodes into N runs whose sizes differ by at most one."""
    import numpy as np

    X = np.random.default_rng(0).normal(size=(53, 2)) * 1000
    for lab in sweep_labels(X, 5, 2, 12):
        counts = np.bincount(lab, minlength=5)
        assert counts.max() - counts.min() <= 1 and counts.sum() == 53


def test_balanced_finds_an_all_feasible_plan_on_a_planted_instance():
    """On a small planted instance the balanced allocator makes every UAV feasible (judged by the scalar evaluator)."""
    scen = _quick(make_planted.planted(40, 2, seed=2).scenario())
    plan = balance(scen, allocator="balanced", workers=1)
    assert plan.extra["allocator"] == "balanced" and plan.algorithm.startswith("balanced+")
    assert all(_feasible_by_scalar(scen, plan)) and plan.feasible
    assert sorted(n for u in plan.uavs for n in u.nodes) == sorted(scen.node_ids)


def test_balanced_is_deterministic_for_a_seed_and_worker_count():
    """The same seed and worker count give identical plan.json figures."""
    scen = _quick(make_planted.planted(30, 3, seed=4).scenario(), pop=100, gens=15)
    a, b = (plan_to_dict(balance(scen, allocator="balanced", workers=1, seed=7)) for _ in range(2))
    for d in (a, b):
        d.pop("runtime_s", None)
    assert a == b


def test_balanced_min_fleet_uses_the_balanced_allocator():
    """--uavs auto (min_fleet) with allocator="balanced" plans every fleet size with it."""
    from uavplan.allocate import min_fleet

    scen = _quick(make_planted.planted(24, 2, seed=6).scenario(), pop=100, gens=15)
    n, plan = min_fleet(scen, allocator="balanced", workers=1)
    assert plan.algorithm.startswith("balanced+") and plan.extra["fleet_search"]["tried"][-1]["uavs"] == n


def test_balanced_replan_covers_every_node_and_keeps_survivor_ids():
    """replan with the balanced allocator gives the lost UAV's nodes to survivors that keep their ids."""
    scen = _quick(make_planted.planted(36, 3, seed=5, spare=4).scenario(), pop=100, gens=15)
    plan = balance(scen, allocator="balanced", workers=1)
    new = replan(plan, scen, [2], allocator="balanced", workers=1, steps=scen.fleet.steps + 10)
    assert [u.id for u in new.uavs] == [1, 3]
    assert sorted(n for u in new.uavs for n in u.nodes) == sorted(scen.node_ids)
    assert new.algorithm.startswith("replan+balanced+")
