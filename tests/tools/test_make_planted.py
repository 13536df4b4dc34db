"""tools/make_planted.py: planted instances meet every period with the slack they promise; ids shuffled; TOML round trip."""

from __future__ import annotations

import pytest

from uavplan.planning.plan import build_plan

from tests.helpers import feasible_by_scalar, import_tool

make_planted = import_tool("make_planted")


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
    assert plan.feasible and all(feasible_by_scalar(scen, plan))


def test_planted_ids_are_shuffled_and_the_toml_round_trips():
    """Site ids do not follow the sectors, and the TOML text parses to the same scenario."""
    import tomllib

    p = make_planted.planted(60, 3, seed=1)
    first = sorted(p.routes[0])
    assert first != list(range(1, len(first) + 1))
    assert tomllib.loads(p.toml)["nodes"] == p.data["nodes"]
