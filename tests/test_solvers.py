"""uavplan.solve: one entry point for every single-UAV planner, ACIGA by default."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import uavplan
from uavplan.planning import aciga, baselines
from uavplan.errors import RouteError
from uavplan.model.evaluate import RouteProblem
from uavplan.model.scenario import load_scenario

MISSIONS = Path(__file__).resolve().parents[1] / "missions"


@pytest.fixture(scope="module")
def scen_tiny():
    return load_scenario(MISSIONS / "tiny.toml")


@pytest.fixture(scope="module")
def problem_tiny(scen_tiny):
    return RouteProblem.from_scenario(scen_tiny)


def rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)


def same(a, b) -> None:
    assert a.algorithm == b.algorithm
    assert a.path.tolist() == b.path.tolist()
    assert a.history == b.history


def test_default_is_aciga_with_its_own_defaults(problem_tiny):
    """solve(problem, rng, ...) is aciga.solve(problem, rng, ...): existing callers get the same path."""
    same(
        uavplan.solve(problem_tiny, rng(3), pop_size=16, generations=4),
        aciga.solve(problem_tiny, rng(3), pop_size=16, generations=4),
    )
    # Options of ACIGA's own function pass through.
    got = uavplan.solve(problem_tiny, rng(3), pop_size=16, generations=4, local_search_budget=0.0, operators="paper")
    same(got, aciga.solve(problem_tiny, rng(3), pop_size=16, generations=4, local_search_budget=0.0, operators="paper"))


@pytest.mark.parametrize(
    ("algorithm", "direct"),
    [
        ("ga", lambda p: baselines.solve_ga(p, rng(5), pop_size=16, generations=3)),
        ("oaco", lambda p: baselines.solve_oaco(p, rng(5), ants=16, iterations=3)),
        ("aciga", lambda p: aciga.solve(p, rng(5), pop_size=16, generations=3)),
    ],
)
def test_each_algorithm_by_name_is_its_own_planner(problem_tiny, algorithm, direct):
    """pop_size/generations are the GA's population and generations and OACO's ants and iterations."""
    same(uavplan.solve(problem_tiny, rng(5), algorithm=algorithm, pop_size=16, generations=3), direct(problem_tiny))


def test_exact_needs_no_rng(problem_tiny):
    same(uavplan.solve(problem_tiny, algorithm="exact"), baselines.solve_exact(problem_tiny))


def test_settings_not_given_come_from_the_planner(scen_tiny, problem_tiny):
    params = replace(scen_tiny.planner, pop_size=12, generations=3, operators="paper", aco_beta=3.0, aco_evaporation=0.3)
    same(uavplan.solve(problem_tiny, rng(7), planner=params), aciga.solve_params(problem_tiny, rng(7), params))
    # An explicit setting wins over the planner's.
    same(
        uavplan.solve(problem_tiny, rng(7), planner=params, generations=5, operators="default"),
        aciga.solve_params(problem_tiny, rng(7), replace(params, generations=5, operators="default")),
    )
    # The GA takes the planner's sizes but keeps the paper's operators unless told otherwise.
    same(
        uavplan.solve(problem_tiny, rng(7), algorithm="ga", planner=replace(params, operators="default")),
        baselines.solve_ga(problem_tiny, rng(7), pop_size=12, generations=3, operators="paper"),
    )
    # OACO takes the planner's colony settings, and 100 ants x 100 iterations unless given.
    same(
        uavplan.solve(problem_tiny, rng(7), algorithm="oaco", planner=params, pop_size=8, generations=2),
        baselines.solve_oaco(problem_tiny, rng(7), ants=8, iterations=2, beta=3.0, evaporation=0.3),
    )


def test_bad_choices_name_the_value(problem_tiny):
    with pytest.raises(RouteError, match="algorithm must be one of aciga, ga, oaco, exact, got 'tabu'"):
        uavplan.solve(problem_tiny, rng(0), algorithm="tabu")
    with pytest.raises(RouteError, match="'oaco' is randomised: pass rng"):
        uavplan.solve(problem_tiny, algorithm="oaco")
    with pytest.raises(ValueError, match="pop_size must be >= 4"):
        uavplan.solve(problem_tiny, rng(0), pop_size=2)
    assert uavplan.ALGORITHMS == ("aciga", "ga", "oaco", "exact")
