"""The public Python API re-exported by ``import uavplan``."""

from __future__ import annotations

import numpy as np

import uavplan

from tests.helpers import MISSIONS


def test_every_public_name_resolves():
    """Each name in uavplan.__all__ is importable from the package."""
    for name in uavplan.__all__:
        assert getattr(uavplan, name) is not None, name


def test_readme_api_example_runs(tmp_path):
    """The README's API example: load, balance, save, build missions, plan one UAV with ACIGA."""
    from dataclasses import replace

    scen = uavplan.load_scenario(MISSIONS / "paper-43.toml")
    scen = scen.replace(planner=replace(scen.planner, pop_size=40, generations=5, max_iter2=1, max_reweight=2, workers=1))
    plan = uavplan.balance(scen)
    uavplan.save_plan(plan, tmp_path / "plan.json")
    back, _ = uavplan.load_plan(tmp_path / "plan.json")
    assert [u.route for u in back.uavs] == [u.route for u in plan.uavs]
    missions = uavplan.build_missions(plan, scen, "px4")
    assert len(missions) == len(plan.uavs) == 3
    prob = uavplan.RouteProblem.from_scenario(scen, node_ids=[1, 4, 7])
    sol = uavplan.solve(prob, np.random.default_rng(0), pop_size=40, generations=5)
    assert sorted(set(prob.route_from_path(sol.path))) == [1, 4, 7]
