"""The planners' fast cost paths (issue 13) give exactly the reference numbers: the overdue penalty W
of every formulation equals the step loop bit for bit, lazily computed search costs equal
``evaluate_population(...).cost`` where exact and never exceed it elsewhere, and the lazy group
minimum is the same member ``np.argmin`` of the exact costs picks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavplan.planning import aciga

from uavplan.model import evaluate
from uavplan.model.evaluate import RouteProblem, evaluate_population, search_costs
from uavplan.model.timing import PaperTiming

from tests.test_evaluate import random_instance


def _ant_instance(seed: int, n: int = 200, tight: bool = True):
    """A problem where many ant paths are late (short periods), and such paths plus their children.
    ``tight``: one node's period is below its round trip, so every path is late."""
    rng = np.random.default_rng(seed)
    m = int(rng.integers(3, 10))
    K = int(rng.integers(m + 2, m + 9))
    pos = rng.uniform(-500, 500, size=(m + 1, 2))
    lb = 2 * np.sqrt((pos[1:] ** 2).sum(axis=1)) / 10 + 30
    period = lb * rng.uniform(1.0, 3.0, size=m)
    if tight:
        period[rng.integers(m)] = 0.9 * lb.min()
    pr = RouteProblem(
        node_ids=tuple(range(1, m + 1)),
        pos_xy=pos,
        period_s=period,
        steps=K,
        speed_mps=10.0,
        swap_s=30.0,
        timing=PaperTiming().bind(pos, 10.0, 0.0),
        margin_s=float(rng.choice([0.0, 5.0])),
        endurance_s=float(rng.choice([1e9, 0.8 * K * 100])),
    )
    pop = aciga.ant_paths(pr, rng, n)
    kids = aciga.offspring(pop, rng, "default", m, leg=aciga.leg_times(pr)).reshape(-1, K)
    return pr, np.concatenate([pop, kids])


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_every_overdue_formulation_equals_the_step_loop_bit_for_bit(seed):
    pr, paths = _ant_instance(seed)
    dt = pr.timing.step_times(paths)
    ref = evaluate._overdue_penalty_loop(pr, paths, dt)
    R = evaluate_population(pr, paths).max_revisit_s
    assert (ref > 0).any()
    for n in (1, 5, evaluate._OVERDUE_PAIRS_MAX_ROWS, evaluate._OVERDUE_PAIRS_MAX_ROWS + 1, len(paths)):
        for r in (None, R[:n]):
            got = evaluate._overdue_penalty(pr, paths[:n], dt[:n], r)
            assert got.tobytes() == ref[:n].tobytes()


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_lazy_search_costs_are_exact_or_lower_bounds_and_resolve_to_the_reference(seed):
    pr, paths = _ant_instance(seed)
    ref = evaluate_population(pr, paths).cost
    sc = search_costs(pr, paths)
    assert (~sc.exact).any()
    assert sc.cost[sc.exact].tobytes() == ref[sc.exact].tobytes()
    assert (sc.cost[~sc.exact] <= ref[~sc.exact]).all()
    rows = np.flatnonzero(~sc.exact)[::2]
    sc.resolve(pr, rows)
    assert sc.exact[rows].all()
    assert sc.cost[sc.exact].tobytes() == ref[sc.exact].tobytes()


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([2, 4, 7]))
def test_lazy_group_minimum_is_the_exact_argmin(seed, width):
    pr, paths = _ant_instance(seed, tight=seed % 2 == 0)
    # Duplicates make exact ties: the first of equal costs must win, as np.argmin picks it.
    paths = np.concatenate([paths, paths[::3]])
    rng = np.random.default_rng(seed)
    n = len(paths) // width * width
    groups = rng.permutation(len(paths))[:n].reshape(-1, width)
    ref = evaluate_population(pr, paths).cost
    sc = search_costs(pr, paths)
    w = aciga.resolve_min(pr, sc, groups)
    assert np.array_equal(w, np.argmin(ref[groups], axis=1))
    assert sc.exact[groups[np.arange(len(groups)), w]].all()


def test_random_paths_of_the_evaluator_tests_resolve_to_the_reference():
    for seed in range(20):
        pr, paths = random_instance(seed)
        sc = search_costs(pr, paths)
        sc.resolve(pr, np.arange(len(paths)))
        assert sc.cost.tobytes() == evaluate_population(pr, paths).cost.tobytes()


@pytest.mark.parametrize("operators", ["default", "paper"])
def test_genetic_search_matches_the_eager_reference(operators):
    """The lazy GA takes every decision exact costs would: same best path, cost and history as
    a reference GA that evaluates every path in full (the algorithm before issue 13)."""
    rng = np.random.default_rng(3)
    pr, _ = _ant_instance(11, tight=False)
    pop = aciga.ant_paths(pr, rng, 120)
    for islands in (1, 3):
        got = aciga.genetic_search(pr, np.random.default_rng(5), pop, 25, operators, islands=islands)
        want = _eager_genetic_search(pr, np.random.default_rng(5), pop, 25, operators, islands=islands)
        assert np.array_equal(got[0], want[0])
        assert got[1] == want[1]
        assert got[2] == want[2]
        assert np.array_equal(got[3], want[3])


def _eager_genetic_search(problem, rng, pop, generations, operators, islands=1):
    """genetic_search as it was, every path evaluated in full (kept here as the reference)."""
    pop = np.array(pop, dtype=np.int64)
    P, K = pop.shape
    cost = evaluate_population(problem, pop).cost
    b = int(np.argmin(cost))
    best_path, best_cost = pop[b].copy(), float(cost[b])
    history = []
    islands = max(1, min(int(islands), P // 4))
    isl = (P // 4 // islands) * 4
    G = isl * islands // 4
    garange = np.arange(G)
    tail = np.arange(isl * islands, P)
    leg = aciga.leg_times(problem) if operators == "default" else None
    for _ in range(generations):
        if islands == 1:
            perm = rng.permutation(P)
        else:
            perm = np.concatenate(
                [(np.argsort(rng.random((islands, isl)), axis=1) + isl * np.arange(islands)[:, None]).ravel(), tail]
            )
        pop = pop[perm]
        cost = cost[perm]
        grp = pop[: 4 * G].reshape(G, 4, K)
        gcost = cost[: 4 * G].reshape(G, 4)
        w = np.argmin(gcost, axis=1)
        t0 = grp[garange, w]
        t0_cost = gcost[garange, w]
        kids = aciga.offspring(t0, rng, operators, problem.m, 0.5, 0.5, leg)
        kid_cost = evaluate_population(problem, kids.reshape(-1, K)).cost.reshape(G, 3)
        pop[: 4 * G] = np.concatenate([t0[:, None, :], kids], axis=1).reshape(-1, K)
        cost[: 4 * G] = np.concatenate([t0_cost[:, None], kid_cost], axis=1).ravel()
        b = int(np.argmin(cost))
        if cost[b] < best_cost:
            best_path, best_cost = pop[b].copy(), float(cost[b])
        history.append(best_cost)
    if islands == 1:
        elites = best_path[None, :]
    else:
        blocks = cost[: isl * islands].reshape(islands, isl)
        elites = pop[np.argmin(blocks, axis=1) + isl * np.arange(islands)]
    return best_path, best_cost, history, elites
