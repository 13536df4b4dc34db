"""Fixtures shared by the whole suite; each name says what it holds.

All of them are built from the bundled missions and are immutable (frozen dataclasses), so they
are made once per session. Paths and settings live in ``tests/helpers.py``.
"""

from __future__ import annotations

import pytest

from tests.helpers import PAPER15, PAPER43, QUICK_PLANNER, TINY, TWO_BASES, once_per_run, shared_tmp

# The route of docs/MODEL.md §6's best path 0 1 2 3 1 0: sites 1, 2, 3 and 1 again between the base visits.
TINY_ROUTE = [((1, 2, 3), (1, 2, 3, 1))]


@pytest.fixture(scope="session")
def tiny_scenario():
    """missions/tiny.toml loaded (a ``Scenario``)."""
    from uavplan.model.scenario import load_scenario

    return load_scenario(TINY)


@pytest.fixture(scope="session")
def tiny_problem(tiny_scenario):
    """The ``RouteProblem`` of tiny.toml's one UAV (the evaluator's and solvers' input)."""
    from uavplan.model.evaluate import RouteProblem

    return RouteProblem.from_scenario(tiny_scenario)


@pytest.fixture(scope="session")
def tiny_plan(tiny_scenario):
    """A ``Plan`` of tiny.toml flying the worked example's route 1, 2, 3, 1 (made by hand, seed 0)."""
    from uavplan.planning.plan import build_plan

    return build_plan(tiny_scenario, TINY_ROUTE, seed=0, algorithm="manual")


@pytest.fixture(scope="session")
def tiny_plan_and_scenario(tiny_plan, tiny_scenario):
    """``(tiny_plan, tiny_scenario)``: what the exporters take."""
    return tiny_plan, tiny_scenario


@pytest.fixture(scope="session")
def two_bases():
    """``(plan, scenario)`` of tests/data/good-two-bases.toml (issue 27): bases "north" (UAVs 1 and 2, swap 90 s) and
    "south" (UAV 3, 8 m/s, endurance 900 s, swap 60 s), planned with seed 0."""
    from uavplan.model.scenario import load_scenario
    from uavplan.planning.allocate import balance

    scen = load_scenario(TWO_BASES)
    return balance(scen, seed=0, workers=1), scen


@pytest.fixture(scope="session")
def p15_scenario():
    """missions/paper-15.toml loaded (a ``Scenario``)."""
    from uavplan.model.scenario import load_scenario

    return load_scenario(PAPER15)


@pytest.fixture(scope="session")
def p15_problem(p15_scenario):
    """The ``RouteProblem`` of all 15 sites of paper-15 for one UAV over K = 22 steps."""
    from uavplan.model.evaluate import RouteProblem

    return RouteProblem.from_scenario(p15_scenario, steps=22)


@pytest.fixture(scope="session")
def p43_scenario():
    """missions/paper-43.toml loaded (a ``Scenario``): the demo's 43 sites."""
    from uavplan.model.scenario import load_scenario

    return load_scenario(PAPER43)


@pytest.fixture(scope="session")
def p43_planned(tmp_path_factory):
    """``(exit code, folder)`` of ``uavplan plan missions/paper-43.toml -o folder --quiet`` (3 UAVs, quick ACIGA).

    Planned once per test run and shared by the xdist workers: read it, write elsewhere.
    """
    from uavplan.cli import main

    r = once_per_run(
        tmp_path_factory,
        "p43-planned",
        lambda out: {"rc": main(["plan", str(PAPER43), "-o", str(out), "--quiet"] + QUICK_PLANNER)},
    )
    return r["rc"], shared_tmp(tmp_path_factory) / "p43-planned"
