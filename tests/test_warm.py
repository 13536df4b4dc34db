"""Warm-started routes (uavplan/planning/warm.py, docs/MODEL.md §10 step 4): a share's route from a neighbouring share's."""

import numpy as np
import pytest

from uavplan.model.evaluate import RouteProblem, check_path, evaluate_path, evaluate_population
from uavplan.planning.warm import warm_path, warm_solve

SHARE = (1, 2, 3, 4, 5, 6, 7, 8, 9, 10)


@pytest.fixture(scope="module")
def share_route(p43_scenario):
    """A good route of ten paper-43 sites at K = 16 (from a warm start of its own sorted ids)."""
    problem = RouteProblem.from_scenario(p43_scenario, SHARE, steps=16)
    path, ev = warm_solve(problem, SHARE)
    assert ev.feasible
    return problem.route_from_path(path)


@pytest.mark.parametrize(
    "nodes",
    [
        SHARE[1:],  # a site left
        SHARE + (11,),  # a site came
        SHARE[1:] + (11,),  # an exchange
        (20, 21, 22, 23),  # none of the route's sites: every site is inserted
    ],
    ids=["removed", "added", "exchanged", "disjoint"],
)
def test_a_warm_path_is_a_valid_k_step_path_of_the_new_share(p43_scenario, share_route, nodes):
    problem = RouteProblem.from_scenario(p43_scenario, tuple(sorted(nodes)), steps=16)
    path = warm_path(problem, share_route)
    check_path(problem, path)  # raises on any broken rule of docs/MODEL.md §2
    assert len(path) == 16 and set(path[1:-1].tolist()) == set(range(1, problem.m + 1))


def test_a_site_that_left_takes_only_its_own_steps_with_it(p43_scenario, share_route):
    """With K matching, the new route is the old one minus the site's steps (adjacent repeats merged)."""
    kept: list[int] = []
    for v in share_route:
        if v != SHARE[0] and (not kept or kept[-1] != v):
            kept.append(v)
    problem = RouteProblem.from_scenario(p43_scenario, SHARE[1:], steps=len(kept) + 2)
    assert problem.route_from_path(warm_path(problem, share_route)) == kept


def test_warm_solve_only_improves_on_the_warm_path_and_is_deterministic(p43_scenario, share_route):
    problem = RouteProblem.from_scenario(p43_scenario, SHARE[1:] + (11,), steps=16)
    start = warm_path(problem, share_route)
    start_cost = float(evaluate_population(problem, start[None, :]).cost[0])
    a, ev = warm_solve(problem, share_route)
    b, _ = warm_solve(problem, share_route)
    assert np.array_equal(a, b)
    assert ev.objective <= start_cost
    assert ev == evaluate_path(problem, a)


def test_no_valid_path_is_a_clear_error(p43_scenario):
    """One site and two interior steps cannot avoid visiting it twice in a row."""
    problem = RouteProblem.from_scenario(p43_scenario, (1,), steps=4)
    with pytest.raises(ValueError, match="no valid 4-step path of 1 node"):
        warm_path(problem, (1, 2))
