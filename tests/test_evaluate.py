"""The evaluator (docs/MODEL.md §2–6): the worked example value for value, and its invariants."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavplan.errors import RouteError
from uavplan.model.evaluate import (
    RouteProblem,
    check_path,
    evaluate_path,
    evaluate_population,
    is_valid_population,
    population_row,
)
from uavplan.model.timing import PaperTiming

SPEC_ROWS = [
    # path, S, R, f_K, V, V̄, σ², C, W, J
    ((0, 1, 2, 3, 1, 0), 180, (120, 210, 210), (30, 100, 70), (4.666667, 4.25, 3.0), 3.972222, 0.501543, 0.754578, 0, 0.934578),
    (
        (0, 1, 3, 2, 3, 0),
        180,
        (210, 210, 150),
        (150, 80, 50),
        (0.666667, 4.75, 3.4),
        2.938889,
        2.885247,
        1.013827,
        10,
        10001.193827,
    ),
]


def spec_problem(objective="full", **timing):
    pos = np.array([[0.0, 0.0], [300.0, 0.0], [0.0, 400.0], [300.0, 400.0]])
    return RouteProblem(
        node_ids=(1, 2, 3),
        pos_xy=pos,
        period_s=np.array([200.0, 300.0, 250.0]),
        steps=6,
        speed_mps=10.0,
        swap_s=30.0,
        timing=PaperTiming(**timing).bind(pos, 10.0),
        objective=objective,
    )


@pytest.mark.parametrize("row", SPEC_ROWS, ids=["row1", "row2"])
def test_spec_worked_example_scalar_and_vectorised(row):
    """docs/MODEL.md §6: both evaluators give the table's S, R, f_K, V, V̄, σ², C, W and J (to its 6 decimals)."""
    path, S, R, fK, V, vbar, var, C, W, J = row
    pr = spec_problem()
    ev = evaluate_path(pr, path)
    pop = evaluate_population(pr, np.array([path]))
    for e in (ev, population_row(pr, np.array([path]), pop, 0)):
        assert e.flight_time_s == pytest.approx(S, abs=1e-9)
        assert e.max_revisit_s == pytest.approx(R, abs=1e-9)
        assert e.f_k_s == pytest.approx(fK, abs=1e-9)
        assert e.waiting_factors == pytest.approx(V, abs=5e-7)
        assert e.mean_waiting_factor == pytest.approx(vbar, abs=5e-7)
        assert e.variance_waiting_factor == pytest.approx(var, abs=5e-7)
        assert e.difficulty == pytest.approx(C, abs=5e-7)
        assert e.overdue_penalty == pytest.approx(W, abs=1e-9)
        assert e.objective == pytest.approx(J, abs=5e-7)
        assert e.feasible is (W == 0)


def test_spec_row1_is_the_optimum_of_J_over_every_valid_path():
    """docs/MODEL.md §6: no valid path of K = 6 over the three nodes has a lower J than 0 1 2 3 1 0."""
    pr = spec_problem()
    paths = [
        (0, *mid, 0)
        for mid in itertools.product((1, 2, 3), repeat=4)
        if all(a != b for a, b in zip(mid, mid[1:])) and set(mid) == {1, 2, 3}
    ]
    pop = evaluate_population(pr, np.array(paths))
    best = paths[int(np.argmin(pop.objective))]
    # 0 1 2 3 1 0 and its mirror 0 1 3 2 1 0 ... only the table's row is asked to be optimal
    assert pop.objective.min() == pytest.approx(0.934578, abs=5e-7)
    assert evaluate_path(pr, best).objective == pytest.approx(evaluate_path(pr, (0, 1, 2, 3, 1, 0)).objective, abs=1e-12)


def test_flight_time_objective_drops_the_difficulty():
    """The flight-time variant (Table IV, left) is γ1·S + γ2·W."""
    pr = spec_problem(objective="flight-time")
    ev = evaluate_path(pr, (0, 1, 3, 2, 3, 0))
    assert ev.objective == pytest.approx(0.001 * 180 + 1000 * 10)


def test_difficulty_is_infinite_when_the_denominator_is_not_positive():
    """docs/MODEL.md §3 fix: V̄ + βσ² <= 0 gives C = +inf, and such a path ranks after every finite one."""
    pos = np.array([[0.0, 0.0], [1000.0, 0.0]])
    # Period barely above out-and-back + swap: the node is reachable in time only by flying straight.
    pr = RouteProblem((1,), pos, np.array([190.0]), 3, 10.0, 0.0, PaperTiming().bind(pos, 10.0))
    # V = (190 - 100 - 0) / 100 = 0.9 > 0 here; make the period tight enough that V < 0:
    pr_bad = RouteProblem((1,), pos, np.array([90.0]), 3, 10.0, 0.0, PaperTiming().bind(pos, 10.0))
    ev = evaluate_path(pr_bad, (0, 1, 0))
    assert ev.waiting_factors[0] < 0 and math.isinf(ev.difficulty) and math.isinf(ev.objective)
    pop_bad = evaluate_population(pr_bad, np.array([[0, 1, 0]]))
    pop_ok = evaluate_population(pr, np.array([[0, 1, 0]]))
    assert math.isinf(pop_bad.difficulty[0]) and np.isfinite(pop_bad.cost[0])
    assert pop_bad.cost[0] > pop_ok.cost[0] + 1e9


def test_endurance_makes_a_long_loop_infeasible():
    """With endurance E, a path with S > E is infeasible even when every period is met."""
    pos = np.array([[0.0, 0.0], [300.0, 0.0], [0.0, 400.0], [300.0, 400.0]])
    pr = RouteProblem((1, 2, 3), pos, np.array([1e4, 1e4, 1e4]), 6, 10.0, 30.0, PaperTiming().bind(pos, 10.0), endurance_s=150.0)
    ev = evaluate_path(pr, (0, 1, 2, 3, 1, 0))
    pop = evaluate_population(pr, np.array([(0, 1, 2, 3, 1, 0)]))
    assert ev.flight_time_s == 180 and not ev.feasible and not pop.feasible[0]


@pytest.mark.parametrize(
    "path,msg",
    [
        ((0, 1, 2, 3, 0), "expected 4"),
        ((1, 1, 2, 3, 1, 0), "start and end at the base"),
        ((0, 1, 1, 2, 3, 0), "twice in a row"),
        ((0, 1, 0, 2, 3, 0), "cannot stand in the interior"),
        ((0, 1, 2, 1, 2, 0), "does not visit node(s) 3"),
    ],
)
def test_invalid_paths_are_refused(path, msg):
    """check_path names the broken rule; is_valid_population agrees."""
    pr = spec_problem()
    with pytest.raises(RouteError, match=msg.replace("(", r"\(").replace(")", r"\)")):
        check_path(pr, path)
    if len(path) == 6:
        assert not is_valid_population(pr, np.array([path]))[0]


def test_dwell_and_takeoff_terms_add_to_the_timeline():
    """docs/MODEL.md §2 optional realism: dwell per visit, take-off and landing add to S like leg times."""
    pr = spec_problem(dwell_s=5.0, takeoff_s=10.0, landing_s=20.0)
    ev = evaluate_path(pr, (0, 1, 2, 3, 1, 0))
    assert ev.flight_time_s == pytest.approx(180 + 4 * 5 + 10 + 20)
    assert float(pr.t_is0[0]) == pytest.approx(30 + 10)


# --------------------------------------------------------------------------- properties


def random_instance(seed: int):
    """A random small instance and a population of random valid paths (with repeats)."""
    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 7))
    K = m + 2 + (int(rng.integers(0, 5)) if m > 1 else 0)  # one node cannot repeat without a neighbour
    pos = np.vstack([[0.0, 0.0], rng.uniform(-800, 800, size=(m, 2))])
    speed = float(rng.uniform(3, 15))
    swap = float(rng.uniform(0, 90))
    d0 = np.hypot(pos[1:, 0], pos[1:, 1]) / speed
    periods = 2 * d0 + swap + rng.uniform(0, 600, size=m)
    pr = RouteProblem(
        tuple(range(10, 10 + m)),
        pos,
        periods,
        K,
        speed,
        swap,
        PaperTiming().bind(pos, speed),
        endurance_s=float(rng.uniform(100, 2000)) if rng.random() < 0.3 else None,
    )
    paths = []
    while len(paths) < 12:
        interior = [int(v) for v in rng.permutation(np.arange(1, m + 1))]
        while len(interior) < K - 2:
            interior.insert(int(rng.integers(0, len(interior) + 1)), int(rng.integers(1, m + 1)))
        p = [0, *interior, 0]
        if all(a != b for a, b in zip(p, p[1:])):
            paths.append(p)
    return pr, np.array(paths, dtype=np.int64)


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_scalar_and_vectorised_evaluators_agree(seed):
    """Every figure of the vectorised evaluator equals the scalar one to 1e-9 on random valid paths."""
    pr, paths = random_instance(seed)
    pop = evaluate_population(pr, paths)
    assert is_valid_population(pr, paths).all()
    for i in range(len(paths)):
        ev = evaluate_path(pr, paths[i])
        assert pop.flight_time_s[i] == pytest.approx(ev.flight_time_s, abs=1e-9)
        np.testing.assert_allclose(pop.max_revisit_s[i], ev.max_revisit_s, atol=1e-9, rtol=0)
        np.testing.assert_allclose(pop.f_k_s[i], ev.f_k_s, atol=1e-9, rtol=0)
        np.testing.assert_allclose(pop.waiting_factors[i], ev.waiting_factors, atol=1e-9, rtol=1e-12)
        assert pop.overdue_penalty[i] == pytest.approx(ev.overdue_penalty, abs=1e-9 * max(1, ev.overdue_penalty))
        if math.isinf(ev.difficulty):
            assert math.isinf(pop.difficulty[i])
        else:
            assert pop.difficulty[i] == pytest.approx(ev.difficulty, rel=1e-9, abs=1e-9)
            assert pop.objective[i] == pytest.approx(ev.objective, rel=1e-9, abs=1e-9)
        assert bool(pop.feasible[i]) == ev.feasible


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_W_is_zero_exactly_when_every_revisit_is_within_its_period(seed):
    """docs/MODEL.md §4: W = 0 if and only if R_i <= T_i for every node (checked before the reset)."""
    pr, paths = random_instance(seed)
    for p in paths:
        ev = evaluate_path(pr, p)
        within = all(r <= t + 1e-9 for r, t in zip(ev.max_revisit_s, pr.period_s))
        assert (ev.overdue_penalty == 0) == within


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_every_feasible_path_has_all_waiting_factors_at_least_one(seed):
    """docs/MODEL.md §3: feasibility implies V_i >= 1 for every node."""
    pr, paths = random_instance(seed)
    pop = evaluate_population(pr, paths)
    for i in np.flatnonzero(pop.feasible):
        assert (pop.waiting_factors[i] >= 1 - 1e-9).all()


def test_revisit_of_a_node_visited_once_is_the_loop_period():
    """A node visited once per cycle waits exactly S + Δ between visits (paper §5.1)."""
    pr = spec_problem()
    ev = evaluate_path(pr, (0, 1, 2, 3, 1, 0))
    assert ev.max_revisit_s[1] == pytest.approx(ev.loop_period_s)
