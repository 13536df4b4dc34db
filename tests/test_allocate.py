"""Allocation (docs/MODEL.md §8, §10): clustering, the improved loop, the balanced allocator on planted
instances, determinism, min_fleet, replan."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavplan.planning import allocate
from uavplan.planning.allocate import (
    assign_capacity,
    balance,
    cluster_entropy,
    kmeans_pp,
    min_fleet,
    ordinary_kmeans,
    replan,
    size_bounds,
    sweep_labels,
    update_weights,
)
from uavplan.errors import InfeasibleError, PlanError, ScenarioError
from uavplan.model.evaluate import evaluate_path, evaluate_population
from uavplan.planning.plan import load_plan, plan_to_dict, save_plan
from uavplan.model.scenario import load_scenario, scenario_from_dict

from tests.helpers import MISSIONS, feasible_by_scalar, import_tool

make_planted = import_tool("make_planted")


# --------------------------------------------------------------------------- a cheap planner


def quick_planner(problem, rng, params=None):
    """Nearest-neighbour + 2-opt tour, then greedy repeat visits by cost (deterministic, ~ms)."""
    m, K = problem.m, problem.steps
    D = np.sqrt(((problem.pos_xy[:, None] - problem.pos_xy[None]) ** 2).sum(-1))
    left, tour = set(range(1, m + 1)), [0]
    while left:
        j = min(left, key=lambda v: (D[tour[-1], v], v))
        tour.append(j)
        left.remove(j)
    tour.append(0)
    better = True
    while better:
        better = False
        for a in range(1, len(tour) - 2):
            for b in range(a + 1, len(tour) - 1):
                if D[tour[a - 1], tour[b]] + D[tour[a], tour[b + 1]] < D[tour[a - 1], tour[a]] + D[tour[b], tour[b + 1]] - 1e-9:
                    tour[a : b + 1] = tour[a : b + 1][::-1]
                    better = True
    path = tour
    while len(path) < K:
        cands = [
            path[:i] + [j] + path[i:] for i in range(1, len(path)) for j in range(1, m + 1) if j not in (path[i - 1], path[i])
        ]
        path = cands[int(np.argmin(evaluate_population(problem, np.array(cands)).cost))]
    path = np.array(path, dtype=np.int64)
    return SimpleNamespace(path=path, eval=evaluate_path(problem, path), algorithm="quick")


CALLS: list[tuple[int, ...]] = []


def counting_planner(problem, rng, params=None):
    """quick_planner that records which node sets it was asked to plan (in-process runs only)."""
    CALLS.append(tuple(problem.node_ids))
    return quick_planner(problem, rng, params)


def noisy_planner(problem, rng, params=None):
    """A planner whose answer depends on its generator: a random valid path (tests seed routing)."""
    m, K = problem.m, problem.steps
    while True:
        inner = list(rng.permutation(np.arange(1, m + 1))) + list(rng.integers(1, m + 1, size=K - 2 - m))
        inner = list(rng.permutation(inner))
        if all(a != b for a, b in zip(inner, inner[1:])):
            break
    path = np.array([0, *inner, 0], dtype=np.int64)
    return SimpleNamespace(path=path, eval=evaluate_path(problem, path), algorithm="noisy")


def hopeless_planner(problem, rng, params=None):
    """quick_planner whose every share reports C = +inf (V̄ + βσ² <= 0, docs/MODEL.md §3)."""
    sol = quick_planner(problem, rng, params)
    return SimpleNamespace(
        path=sol.path, eval=dataclasses.replace(sol.eval, difficulty=math.inf, feasible=False), algorithm="hopeless"
    )


def small(scen, **kw):
    """The scenario with a short improved loop (keeps the tests quick)."""
    base = dict(max_reweight=6, max_iter2=4, pop_size=24, generations=4)
    base.update(kw)
    return scen.replace(planner=dataclasses.replace(scen.planner, **base))


def fixed(scen):
    """The scenario under the paper's one K for every UAV ([fleet] steps_mode = "fixed")."""
    return scen.replace(fleet=dataclasses.replace(scen.fleet, steps_mode="fixed"))


@pytest.fixture(scope="module")
def p43_quick():
    """paper-43 as the paper plans it (one K for every UAV): the paper's allocators are tested on it."""
    return fixed(small(load_scenario(MISSIONS / "paper-43.toml")))


def ring_scenario(periods, radius=1000.0, steps=6, swap=30.0):
    """Nodes evenly on a circle round the base (servable alone; tight together)."""
    n = len(periods)
    nodes = [
        {
            "id": i + 1,
            "x_m": round(radius * math.cos(2 * math.pi * i / n), 1),
            "y_m": round(radius * math.sin(2 * math.pi * i / n), 1),
            "period_s": T,
        }
        for i, T in enumerate(periods)
    ]
    return scenario_from_dict(
        {
            "name": "ring",
            "base": {"lat": -35.363261, "lon": 149.165230},
            "fleet": {"uavs": 2, "speed_mps": 10.0, "swap_s": swap, "steps": steps, "timing": "paper", "steps_mode": "fixed"},
            "planner": {"seed": 0},
            "nodes": nodes,
        }
    )


# --------------------------------------------------------------------------- clustering


@settings(max_examples=60, deadline=None)
@given(n=st.integers(4, 40), N=st.integers(1, 6), hi=st.integers(2, 12), seed=st.integers(0, 10_000))
def test_capacity_aware_assignment_keeps_every_cluster_within_its_bounds(n, N, hi, seed):
    """Every point is assigned and every cluster holds between min and K−2 points, whatever the weights."""
    lo = 2
    if not (N * lo <= n <= N * hi):
        return
    rng = np.random.default_rng(seed)
    X = rng.normal(0, 1000, size=(n, 2))
    centres = rng.normal(0, 1000, size=(N, 2))
    omega = rng.uniform(0.1, 20, size=N)
    labels = assign_capacity(X, centres, omega, lo, hi)
    counts = np.bincount(labels, minlength=N)
    assert labels.min() >= 0 and counts.sum() == n
    assert counts.min() >= lo and counts.max() <= hi


@settings(max_examples=12, deadline=None)
@given(n=st.integers(4, 14), N=st.integers(1, 4), steps=st.integers(4, 12), seed=st.integers(0, 1000))
def test_every_balanced_plan_partitions_the_nodes_with_no_empty_or_overfull_uav(n, N, steps, seed):
    """Random small scenarios: every node on exactly one UAV, each UAV 2..K−2 nodes and a valid route."""
    if not (2 * N <= n <= N * (steps - 2)):
        return
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-1500, 1500, size=(n, 2))
    pts[np.hypot(pts[:, 0], pts[:, 1]) < 50] += 200.0
    scen = scenario_from_dict(
        {
            "name": "random",
            "base": {"lat": -35.363261, "lon": 149.165230},
            "fleet": {"uavs": N, "speed_mps": 10.0, "swap_s": 30.0, "steps": steps, "timing": "paper", "steps_mode": "fixed"},
            "planner": {"seed": seed, "max_reweight": 3, "max_iter2": 2},
            "nodes": [{"id": i + 1, "x_m": float(x), "y_m": float(y), "period_s": 5000} for i, (x, y) in enumerate(pts)],
        }
    )
    plan = balance(scen, planner=quick_planner, allocator="improved", workers=1)
    assert sorted(v for u in plan.uavs for v in u.nodes) == list(range(1, n + 1))
    for u in plan.uavs:
        assert 2 <= len(u.nodes) <= steps - 2 and len(u.route) == steps - 2 and set(u.route) == set(u.nodes)


def test_ordinary_kmeans_finds_three_separated_blobs():
    """Seeded k-means++ + Lloyd recovers three well-separated groups of points."""
    rng = np.random.default_rng(1)
    X = np.vstack([rng.normal(c, 50, size=(8, 2)) for c in ((0, 0), (5000, 0), (0, 5000))])
    labels, _ = ordinary_kmeans(X, 3, 2, 20, np.random.default_rng(0))
    groups = {tuple(sorted(set(labels[i * 8 : (i + 1) * 8]))) for i in range(3)}
    assert groups == {(0,), (1,), (2,)}


def test_kmeans_pp_is_seeded():
    """Same generator seed, same k-means++ centres."""
    X = np.random.default_rng(0).normal(size=(30, 2))
    assert np.array_equal(kmeans_pp(X, 4, np.random.default_rng(5)), kmeans_pp(X, 4, np.random.default_rng(5)))


def test_a_larger_weight_attracts_more_nodes():
    """Eq. 16a: raising ω of one centre (others fixed) never shrinks its cluster."""
    rng = np.random.default_rng(3)
    X = rng.uniform(-2000, 2000, size=(40, 2))
    centres = np.array([[-1000.0, 0.0], [1000.0, 0.0], [0.0, 1500.0]])
    sizes = []
    for w in (5.0, 8.0, 10.0, 12.0, 15.0):
        labels = assign_capacity(X, centres, np.array([w, 10.0, 10.0]), 2, 38)
        sizes.append(int((labels == 0).sum()))
    assert sizes == sorted(sizes) and sizes[-1] > sizes[0]


def test_weight_update_is_eq_16c_with_infinite_difficulty_as_zero():
    """ω ← ω + p(1/C − mean 1/C); C = +inf counts as 1/C = 0, so that UAV loses weight."""
    w = update_weights(np.array([10.0, 10.0, 10.0]), np.array([2.0, 4.0, math.inf]), 5.0, 0.01)
    inv = np.array([0.5, 0.25, 0.0])
    assert w == pytest.approx(10 + 5 * (inv - inv.mean()))
    assert w[2] < 10 < w[0]
    assert update_weights(np.array([0.1, 0.1]), np.array([0.01, math.inf]), 5.0, 0.05)[1] == 0.05


def test_all_infinite_difficulties_stop_the_reweighting(p43_quick):
    """When every C is +inf, eq. 16c moves no weight, so the ε loop stops instead of spinning to its cap."""
    plan = balance(p43_quick, planner=hopeless_planner, allocator="improved", workers=1)
    assert plan.extra["reweight_iterations"] == 0 and plan.extra["planner_runs_reweight"] == 0
    assert math.isinf(plan.history[0])


def test_seed_entropy_depends_on_the_node_set_not_its_order():
    """A cluster's planner seed comes from (seed, iteration, sorted node ids) only."""
    assert cluster_entropy(3, 2, [5, 1, 9]) == cluster_entropy(3, 2, (1, 9, 5))
    assert cluster_entropy(3, 2, [1, 5]) != cluster_entropy(3, 3, [1, 5]) != cluster_entropy(4, 2, [1, 5])


def test_size_bounds():
    """A UAV flies 2..K−2 nodes; only K = 3 allows a single node."""
    assert size_bounds(30) == (2, 28) and size_bounds(3) == (1, 1)


# --------------------------------------------------------------------------- balance


def test_balance_partitions_the_nodes_within_the_size_bounds(p43_quick):
    """Improved K-means gives every node to one UAV, each UAV 2..K−2 nodes, with a valid route."""
    plan = balance(p43_quick, uavs=3, planner=quick_planner, allocator="improved", workers=1)
    nodes = sorted(n for u in plan.uavs for n in u.nodes)
    assert nodes == sorted(p43_quick.node_ids)
    assert all(2 <= len(u.nodes) <= 28 and set(u.route) == set(u.nodes) and len(u.route) == 28 for u in plan.uavs)
    assert [u.id for u in plan.uavs] == [1, 2, 3]
    assert plan.algorithm == "improved-kmeans+quick"
    assert plan.extra["allocator"] == "improved" and plan.extra["uavs"] == 3


def test_improved_is_never_worse_than_ordinary_and_history_starts_there(p43_quick):
    """The improved loop starts from the ordinary clustering and keeps the best allocation seen."""
    ordinary = balance(p43_quick, allocator="kmeans", planner=quick_planner, workers=1)
    improved = balance(p43_quick, allocator="improved", planner=quick_planner, workers=1)
    assert ordinary.algorithm == "kmeans+quick" and len(ordinary.history) == 1
    assert improved.history[0] == pytest.approx(ordinary.max_deviation)
    key = lambda p: (not p.feasible, p.max_deviation, p.max_difficulty)  # noqa: E731
    assert key(improved) <= key(ordinary)
    assert len(improved.history) - (1 + improved.extra["reweight_iterations"] + improved.extra["transfer_rounds"]) in (0, 1)
    assert improved.history[-1] == pytest.approx(improved.max_deviation)


def test_ordinary_kmeans_overloads_one_uav_on_paper43(p43_quick):
    """paper-43's shape: ordinary K-means with 3 UAVs leaves at least one UAV missing periods."""
    plan = balance(p43_quick, allocator="kmeans", planner=quick_planner, workers=1)
    assert not plan.feasible and plan.failures
    assert max(len(u.nodes) for u in plan.uavs) >= 18


def test_stacked_altitudes_plan_each_share_for_the_uav_that_flies_it(p43_quick):
    """With altitude_step_m > 0 the allocator's figures are the plan's (each UAV timed at its altitude)."""
    fleet = dataclasses.replace(p43_quick.fleet, altitude_step_m=30.0, timing="copter")
    from uavplan.model.timing import timing_from_config

    scen = p43_quick.replace(fleet=fleet, timing=timing_from_config("copter", {}, "test"))
    plan = balance(small(scen, max_reweight=2, max_iter2=2), planner=quick_planner, allocator="improved", workers=1)
    assert plan.history[-1] == pytest.approx(plan.max_deviation)
    flat = balance(
        small(p43_quick.replace(timing=scen.timing), max_reweight=2, max_iter2=2),
        planner=quick_planner,
        allocator="improved",
        workers=1,
    )
    assert [u.flight_time_s for u in plan.uavs] != [u.flight_time_s for u in flat.uavs]


def test_unchanged_clusters_are_not_replanned(p43_quick):
    """The planner runs once per distinct node set; the run count is recorded."""
    CALLS.clear()
    plan = balance(p43_quick, planner=counting_planner, allocator="improved", workers=1)
    assert len(CALLS) == len(set(CALLS)) == plan.extra["planner_runs"]


def test_same_plan_for_any_worker_count(p43_quick):
    """workers=1 (in-process) and workers=2 (processes) give the same routes and history."""
    scen = small(p43_quick, max_reweight=3, max_iter2=2)
    a = balance(scen, planner=noisy_planner, allocator="improved", workers=1, seed=4)
    b = balance(scen, planner=noisy_planner, allocator="improved", workers=2, seed=4)
    assert [u.route for u in a.uavs] == [u.route for u in b.uavs]
    assert a.history == b.history and a.seed == b.seed == 4


def test_seed_changes_the_plan_and_defaults_to_the_scenario(p43_quick):
    """seed=None uses [planner] seed; another seed gives another plan with a random planner."""
    scen = small(p43_quick, max_reweight=2, max_iter2=1)
    a = balance(scen, planner=noisy_planner, allocator="improved", workers=1)
    b = balance(scen, planner=noisy_planner, allocator="improved", workers=1, seed=scen.planner.seed)
    c = balance(scen, planner=noisy_planner, allocator="improved", workers=1, seed=scen.planner.seed + 1)
    assert a.seed == scen.planner.seed
    assert [u.route for u in a.uavs] == [u.route for u in b.uavs] != [u.route for u in c.uavs]


def test_progress_runs_from_zero_to_total(p43_quick):
    """progress(done, total) starts at 0, never goes back, and ends at total."""
    seen = []
    balance(
        small(p43_quick, max_reweight=2, max_iter2=2),
        planner=quick_planner,
        allocator="improved",
        workers=1,
        progress=lambda d, t: seen.append((d, t)),
    )
    assert seen[0][0] == 0 and seen[-1][0] == seen[-1][1]
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)


@pytest.mark.parametrize(
    "uavs,needle",
    [
        (44, r"more UAVs \(44\) than nodes"),
        (1, "steps = 30 is too small"),
        (22, "22 UAVs need at least 44 nodes"),
        (0, "must be > 0"),
    ],
)
def test_impossible_fleets_are_refused_before_any_search(p43_quick, uavs, needle):
    """Too many UAVs, too few for K−2 nodes each, or more than n/2 when K > 3: ScenarioError."""
    with pytest.raises(ScenarioError, match=needle):
        balance(p43_quick, uavs=uavs, planner=quick_planner, allocator="improved", workers=1)


def test_unknown_allocator_is_refused(p43_quick):
    """allocator must be 'improved' or 'kmeans'."""
    with pytest.raises(ScenarioError, match="allocator"):
        balance(p43_quick, allocator="greedy", planner=quick_planner)


def test_an_overloaded_fleet_reports_which_uavs_and_nodes_fail():
    """Four nodes 1 km out with 250 s periods: 2 UAVs cannot; the plan lists failures and overruns."""
    scen = ring_scenario([250, 250, 250, 250])
    plan = balance(scen, planner=quick_planner, allocator="improved", workers=1)
    assert not plan.feasible and plan.failures
    for f in plan.failures:
        assert f.uav in (1, 2) and f.node in plan.uav(f.uav).nodes
        assert f.actual_s > f.required_s and f.overdue_s == pytest.approx(f.actual_s - f.required_s)


# --------------------------------------------------------------------------- min_fleet


def test_min_fleet_finds_one_uav_for_tiny():
    """tiny.toml's three nodes fit one UAV (the worked example is feasible)."""
    n, plan = min_fleet(load_scenario(MISSIONS / "tiny.toml"), planner=quick_planner, allocator="improved", workers=1)
    assert n == 1 and plan.feasible and len(plan.uavs) == 1
    assert plan.extra["fleet_search"]["tried"][0] == {
        "uavs": 1,
        "feasible": True,
        "max_deviation": 0.0,
        "max_difficulty": plan.max_difficulty,
        "late_uavs": 0,
        "why": "",
    }


def test_min_fleet_tries_upward_and_stops_at_the_first_feasible():
    """Eight ring nodes, K = 6: N from ceil(8/4) = 2 upward; the first feasible N is reported."""
    scen = ring_scenario([700] * 8, radius=800.0)
    n, plan = min_fleet(scen, planner=quick_planner, allocator="improved", workers=1)
    fs = plan.extra["fleet_search"]
    tried = fs["tried"]
    assert tried[0]["uavs"] == 2 and [t["uavs"] for t in tried] == list(range(2, n + 1))
    assert plan.feasible and all(not t["feasible"] for t in tried[:-1])
    # why each smaller size was passed over: the bound's reason, and each infeasible size's first failure
    assert fs["below_lower_bound"] == "fewer than 2 UAVs cannot carry 8 nodes with steps = 6 (at most 4 nodes each)"
    assert all(t["late_uavs"] >= 1 and t["why"].startswith("UAV ") for t in tried[:-1])


def test_min_fleet_says_when_no_fleet_can():
    """Periods too tight for any pairing: every N up to n/2 fails and the result says so."""
    scen = ring_scenario([250, 250, 250, 250])
    n, plan = min_fleet(scen, planner=quick_planner, allocator="improved", workers=1)
    assert n == 2 and not plan.feasible and plan.extra["fleet_search"]["found"] is False


# --------------------------------------------------------------------------- replan


@pytest.fixture(scope="module")
def plan3(p43_quick):
    return balance(p43_quick, uavs=3, planner=quick_planner, allocator="improved", workers=1)


def test_replan_gives_the_lost_nodes_to_the_survivors_who_keep_their_ids(p43_quick, plan3):
    """Losing UAV 2: UAVs 1 and 3 remain, with every node between them; the plan says what happened."""
    new = replan(plan3, p43_quick, [2], planner=quick_planner, allocator="improved", workers=1)
    assert [u.id for u in new.uavs] == [1, 3]
    assert sorted(n for u in new.uavs for n in u.nodes) == sorted(p43_quick.node_ids)
    info = new.extra["replan"]
    assert info["lost"] == [2] and info["survivors"] == [1, 3]
    assert set(info["lost_nodes_to"]) == {str(n) for n in plan3.uav(2).nodes}
    assert set(info["lost_nodes_to"].values()) <= {1, 3}
    assert all(f.uav in (1, 3) for f in new.failures)
    assert new.algorithm.startswith("replan+")


def test_replan_keeps_a_survivors_route_when_its_nodes_are_unchanged():
    """A survivor that receives no node keeps its route exactly (listed in kept_routes)."""
    pts = [(1000, 0), (1100, 100), (-1000, 0), (-1100, 100), (1000, 500), (1100, 600)]
    scen = scenario_from_dict(
        {
            "name": "three-pairs",
            "base": {"lat": -35.363261, "lon": 149.165230},
            "fleet": {"uavs": 3, "speed_mps": 10.0, "swap_s": 30.0, "steps": 8, "timing": "paper", "steps_mode": "fixed"},
            "planner": {"seed": 0, "max_reweight": 2, "max_iter2": 1, "epsilon": 100.0},
            "nodes": [{"id": i + 1, "x_m": x, "y_m": y, "period_s": 3000} for i, (x, y) in enumerate(pts)],
        }
    )
    plan = balance(scen, planner=quick_planner, allocator="improved", workers=1)
    lost = next(u.id for u in plan.uavs if 5 in u.nodes)
    west = next(u for u in plan.uavs if 3 in u.nodes)
    new = replan(plan, scen, [lost], planner=quick_planner, allocator="improved", workers=1)
    assert new.extra["replan"]["kept_routes"] == [west.id]
    assert new.uav(west.id).route == west.route and new.uav(west.id).nodes == west.nodes
    assert new.feasible


def test_replan_refuses_unknown_or_all_lost_uavs(p43_quick, plan3):
    """Lost ids must exist in the plan; losing every UAV is infeasible."""
    with pytest.raises(PlanError, match="no UAV 7"):
        replan(plan3, p43_quick, [7], planner=quick_planner, allocator="improved", workers=1)
    with pytest.raises(InfeasibleError, match="every UAV"):
        replan(plan3, p43_quick, [1, 2, 3], planner=quick_planner, allocator="improved", workers=1)
    with pytest.raises(InfeasibleError, match="cannot carry 43 nodes"):
        replan(plan3, p43_quick, [1, 2], planner=quick_planner, allocator="improved", workers=1)


def test_a_saved_plan_reloads_and_re_evaluates(p43_quick, plan3, tmp_path):
    """save_plan + load_plan round-trips a balanced plan (figures re-evaluated, same routes)."""
    path = tmp_path / "plan.json"
    save_plan(plan3, path)
    loaded, _ = load_plan(path, scenario=p43_quick)
    assert [u.route for u in loaded.uavs] == [u.route for u in plan3.uavs]
    assert loaded.max_deviation == pytest.approx(plan3.max_deviation)


def test_default_planner_is_aciga(p43_quick):
    """Without planner=, each cluster is planned by uavplan.planning.aciga.solve_params (algorithm name shows it)."""
    scen = small(p43_quick, max_reweight=1, max_iter2=1, pop_size=8, generations=2)
    plan = balance(scen, allocator="kmeans", workers=1)
    assert plan.algorithm in ("kmeans+aciga", "kmeans+aciga-paper")
    assert allocate._default_planner().__module__ == "uavplan.planning.aciga"


def _quick(scen, pop=200, gens=30):
    return scen.replace(planner=dataclasses.replace(scen.planner, pop_size=pop, generations=gens))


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
    assert all(feasible_by_scalar(scen, plan)) and plan.feasible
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
    from uavplan.planning.allocate import min_fleet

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


def test_balanced_is_the_default_allocator_of_balance_min_fleet_and_replan():
    """Without ``allocator`` every entry point uses the balanced allocator (docs/MODEL.md §10)."""
    from uavplan.planning.allocate import min_fleet

    scen = _quick(make_planted.planted(24, 2, seed=6).scenario(), pop=100, gens=15)
    plan = balance(scen, workers=1)
    assert plan.extra["allocator"] == "balanced" and plan.algorithm.startswith("balanced+")
    assert min_fleet(scen, workers=1)[1].algorithm.startswith("balanced+")
    big = scen.replace(fleet=dataclasses.replace(scen.fleet, steps=scen.fleet.steps + 12))
    assert replan(balance(big, workers=1), big, [2], workers=1).algorithm.startswith("replan+balanced+")


def test_balanced_refine_only_lowers_the_deviation_and_keeps_the_evaluators_figures(p43_quick):
    """The refine and polish steps start from the full plan of the repaired start (history[0]) and
    return nothing worse; the plan's figures are the evaluator's on its routes, warm-started or not."""
    from uavplan.model.evaluate import RouteProblem

    plan = balance(_quick(p43_quick, pop=100, gens=20), workers=1)
    assert plan.feasible and plan.extra["warm_runs"] > 0 and plan.extra["refine_rounds"] > 0
    assert plan.max_deviation <= plan.history[0]
    for u in plan.uavs:
        problem = RouteProblem.from_scenario(p43_quick, u.nodes, steps=len(u.route) + 2, uav_id=u.id)
        ev = evaluate_path(problem, problem.path_from_route(u.route))
        assert ev.difficulty == pytest.approx(u.difficulty, rel=1e-12) and ev.feasible == u.feasible


def test_balanced_gives_the_same_plan_for_any_worker_count():
    """Warm starts and full runs in worker processes give the same plan as in-process."""
    scen = _quick(make_planted.planted(30, 3, seed=4).scenario(), pop=100, gens=15)
    a, b = (plan_to_dict(balance(scen, workers=w, seed=3)) for w in (1, 2))
    for d in (a, b):
        d.pop("runtime_s", None)
        d.get("allocator", {}).pop("workers", None)
    assert a == b


def test_a_share_the_warm_start_cannot_route_is_planned_in_full(monkeypatch):
    """When a warm start finds no valid path the allocator plans that share with the full planner."""
    import uavplan.planning.warm

    def no_path(problem, start, budget_rows=0):
        raise ValueError("no valid path")

    monkeypatch.setattr(uavplan.planning.warm, "warm_solve", no_path)
    scen = _quick(make_planted.planted(24, 2, seed=6).scenario(), pop=100, gens=15)
    plan = balance(scen, workers=1)
    assert plan.extra["warm_runs"] > 0
    assert plan.extra["planner_runs"] > 2  # the two starting shares and at least one candidate share
    assert sorted(n for u in plan.uavs for n in u.nodes) == sorted(scen.node_ids)


def test_ctrl_c_silences_only_the_pool_managers_invalid_state_error(monkeypatch):
    """After Ctrl-C, Python 3.11's pool manager thread may raise InvalidStateError on a future that
    was already cancelled; that one exception is dropped, every other thread exception still reaches
    the previous hook."""
    import threading
    from concurrent.futures import InvalidStateError

    seen = []
    monkeypatch.setattr(threading, "excepthook", lambda args: seen.append(args.exc_type))
    allocate._quiet_pool_manager()
    allocate._quiet_pool_manager()  # installing twice wraps once

    class _ExecutorManagerThread(threading.Thread):  # the name concurrent.futures.process gives its thread
        pass

    def args(exc, thread):
        return SimpleNamespace(exc_type=type(exc), exc_value=exc, exc_traceback=None, thread=thread)

    threading.excepthook(args(InvalidStateError("CANCELLED"), _ExecutorManagerThread()))
    threading.excepthook(args(RuntimeError("boom"), _ExecutorManagerThread()))
    threading.excepthook(args(InvalidStateError("CANCELLED"), threading.Thread()))
    assert seen == [RuntimeError, InvalidStateError]
