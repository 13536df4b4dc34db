"""Baselines (paper Table V): plain GA, OACO and the exhaustive solver for tiny instances."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from uavplan.planning import aciga, baselines
from uavplan.model.evaluate import RouteProblem, check_path, evaluate_path, evaluate_population, is_valid_population
from uavplan.model.timing import PaperTiming


def make_problem(seed, m, steps, objective="full"):
    r = np.random.default_rng(seed)
    pos = np.vstack([[0.0, 0.0], r.uniform(-600, 600, size=(m, 2))])
    return RouteProblem(
        node_ids=tuple(range(11, 11 + m)),
        pos_xy=pos,
        period_s=r.uniform(250, 900, size=m),
        steps=steps,
        speed_mps=10.0,
        swap_s=30.0,
        timing=PaperTiming().bind(pos, 10.0),
        objective=objective,
    )


def brute_force(problem):
    """Plain itertools enumeration of every valid path, scored by the scalar evaluator."""
    best, best_cost = None, np.inf
    L = problem.steps - 2
    for seq in itertools.product(range(1, problem.m + 1), repeat=L):
        path = (0, *seq, 0)
        if any(a == b for a, b in zip(path, path[1:])) or len(set(seq)) < problem.m:
            continue
        c = evaluate_population(problem, np.array([path])).cost[0]
        if c < best_cost:
            best, best_cost = path, c
    return best, best_cost


def test_exact_returns_the_spec_worked_example_row_1(tiny_problem):
    """docs/MODEL.md §6: 0 1 2 3 1 0 (J = 0.934578) is the optimum over every valid path for K = 6."""
    sol = baselines.solve_exact(tiny_problem)
    assert sol.path.tolist() == [0, 1, 2, 3, 1, 0]
    assert sol.eval.objective == pytest.approx(0.934578, abs=1e-6)
    assert sol.eval.difficulty == pytest.approx(0.754578, abs=1e-6)
    assert sol.algorithm == "exact"


@pytest.mark.parametrize(
    "seed,m,steps,objective", [(1, 3, 7, "full"), (2, 4, 7, "full"), (3, 2, 6, "flight-time"), (4, 4, 6, "full")]
)
def test_exact_matches_itertools_brute_force(seed, m, steps, objective):
    """The chunked mixed-radix enumeration finds the same optimal cost as plain itertools."""
    prob = make_problem(seed, m, steps, objective)
    _, best_cost = brute_force(prob)
    sol = baselines.solve_exact(prob, chunk=37)  # small chunks exercise the chunk boundaries
    assert sol.history[-1] == pytest.approx(best_cost, rel=1e-12)
    check_path(prob, sol.path)


@pytest.mark.parametrize("m,steps", [(2, 4), (3, 6), (4, 8), (5, 7)])
def test_count_valid_sequences_matches_enumeration(m, steps):
    """m (m-1)^(L-1) counts the interior sequences with no equal neighbours."""
    L = steps - 2
    n = sum(all(a != b for a, b in zip(s, s[1:])) for s in itertools.product(range(m), repeat=L))
    assert baselines.count_valid_sequences(m, steps) == n


def test_exact_refuses_large_instances():
    """More than 7 nodes or steps > 10 is a ValueError, not an hour of enumeration."""
    with pytest.raises(ValueError, match="at most 7 nodes"):
        baselines.solve_exact(make_problem(0, 8, 10))
    with pytest.raises(ValueError, match="steps <= 10"):
        baselines.solve_exact(make_problem(0, 3, 11))


def test_random_paths_are_valid(p15_problem):
    """The GA's random initial population (permutation + fills) is all valid."""
    paths = baselines.random_paths(p15_problem, np.random.default_rng(0), 500)
    assert is_valid_population(p15_problem, paths).all()


def test_ga_is_deterministic_and_valid(p15_problem):
    """Plain GA: same seed, same path; the path is valid and its history non-increasing."""
    a = baselines.solve_ga(p15_problem, np.random.default_rng(5), pop_size=40, generations=8)
    b = baselines.solve_ga(p15_problem, np.random.default_rng(5), pop_size=40, generations=8)
    assert a.path.tobytes() == b.path.tobytes() and a.history == b.history
    check_path(p15_problem, a.path)
    assert (np.diff(a.history) <= 0).all() and a.algorithm == "ga"


def test_ga_with_default_operators_is_valid(p15_problem):
    """solve_ga(operators='default') (islands, new mutations, local search) returns a valid path."""
    sol = baselines.solve_ga(p15_problem, np.random.default_rng(7), pop_size=40, generations=5, operators="default")
    check_path(p15_problem, sol.path)
    assert sol.algorithm == "ga-default"
    assert sol.history[-1] == pytest.approx(float(evaluate_population(p15_problem, sol.path[None, :]).cost[0]))


def test_oaco_is_deterministic_valid_and_improves(p15_problem):
    """OACO: same seed, same path; valid; best-so-far history non-increasing, one entry per iteration."""
    a = baselines.solve_oaco(p15_problem, np.random.default_rng(6), ants=20, iterations=10)
    b = baselines.solve_oaco(p15_problem, np.random.default_rng(6), ants=20, iterations=10)
    assert a.path.tobytes() == b.path.tobytes()
    check_path(p15_problem, a.path)
    assert len(a.history) == 10 and (np.diff(a.history) <= 0).all()
    ref = evaluate_path(p15_problem, a.path)
    assert a.eval.objective == pytest.approx(ref.objective, rel=1e-9) and a.eval.feasible == ref.feasible


def test_oaco_reports_progress(tiny_problem):
    """OACO calls progress once per iteration."""
    calls = []
    baselines.solve_oaco(tiny_problem, np.random.default_rng(0), ants=5, iterations=4, progress=lambda d, t: calls.append(d))
    assert calls == [1, 2, 3, 4]


def test_heuristics_never_beat_the_exact_optimum_and_aciga_reaches_it():
    """On a 5-node instance ACIGA (default) reaches the exhaustive optimum; no solver goes below it."""
    prob = make_problem(21, 5, 9)
    opt = baselines.solve_exact(prob).history[-1]
    rng = np.random.default_rng
    got = aciga.solve(prob, rng(0), pop_size=200, generations=30).history[-1]
    assert got == pytest.approx(opt, rel=1e-9)
    for s in (
        baselines.solve_ga(prob, rng(0), pop_size=40, generations=10),
        baselines.solve_oaco(prob, rng(0), ants=10, iterations=5),
    ):
        assert s.history[-1] >= opt - 1e-9
