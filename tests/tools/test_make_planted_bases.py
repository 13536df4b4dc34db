"""tools/make_planted.py --bases: planted instances at several bases with mixed speeds load, their planted
allocation is feasible by uavplan's own evaluator (build_plan), and each planted UAV flies from its own base."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavplan.model.scenario import load_scenario
from uavplan.planning.plan import load_plan

from tests.helpers import feasible_by_scalar, import_tool

make_planted = import_tool("make_planted")


@pytest.mark.parametrize(
    "sites,uavs,bases,seed,timing",
    [(40, 2, 2, 0, "paper"), (60, 4, 2, 1, "copter"), (90, 6, 3, 2, "paper"), (90, 5, 3, 3, "copter")],
)
def test_planted_bases_allocation_is_feasible_from_each_uavs_own_base(sites, uavs, bases, seed, timing):
    p = make_planted.planted_bases(sites, uavs, bases, seed=seed, timing=timing)
    scen = p.scenario()
    assert scen.multi and len(scen.all_bases) == bases and len(scen.nodes) == sites
    assert scen.uav_ids() == list(p.uav_ids) == list(range(1, uavs + 1))
    assert make_planted.verify_bases(p) >= 0.08
    plan = make_planted.planted_plan(p, scen)
    assert plan.feasible and not plan.failures
    assert all(feasible_by_scalar(scen, plan))  # each UAV timed by the scalar evaluator as that UAV
    # every base flies, and the UAVs differ: speeds dealt 8, 10, 12 in turn, swap times 60, 90 by base
    assert {scen.spec(u).base for u in p.uav_ids} == {b.id for b in scen.all_bases}
    assert [scen.for_uav(u).fleet.speed_mps for u in p.uav_ids] == [(8.0, 10.0, 12.0)[k % 3] for k in range(uavs)]
    assert [b.swap_s for b in scen.all_bases] == [(60.0, 90.0)[b % 2] for b in range(bases)]
    bxy = {b.id: np.asarray(scen.base_xy(b)) for b in scen.all_bases}
    # the bases are spread apart (6 km between neighbours)
    ids = list(bxy)
    assert min(np.hypot(*(bxy[a] - bxy[b])) for a in ids for b in ids if a < b) > 5900
    for u, (nodes, _) in zip(plan.uavs, p.assignments):
        own = scen.spec(u.id).base
        assert plan.aircraft[u.id]["base"] == own
        assert set(u.nodes) == set(nodes)
        # its route is timed from its pad at its own base ...
        problem_pad = np.asarray(scen.pad_xy(u.id))
        assert np.hypot(*(problem_pad - bxy[own])) < 50.0
        # ... and its sites lie round that base (within the 3.5 km sectors), whatever the other bases
        xy = scen.positions_xy(u.nodes)[1:]
        assert np.hypot(*(xy - bxy[own]).T).max() <= 3500.0 + 1.0
        # its own endurance covers its planted flight with the 25 % margin, and no more than 10 s above it
        end = scen.for_uav(u.id).fleet.endurance_s
        assert end is not None and u.flight_time_s * 1.25 <= end < u.flight_time_s * 1.25 + 10.0 + 1e-6


def test_planted_bases_routes_miss_periods_when_flown_by_another_base():
    """The planted periods are tight to each UAV's own base and speed: the planted allocation with the UAVs
    of two bases swapped (the same routes flown from the wrong base) misses periods."""
    from uavplan.planning.plan import build_plan

    p = make_planted.planted_bases(40, 2, 2, seed=0)
    scen = p.scenario()
    swapped = build_plan(scen, p.assignments, seed=0, algorithm="planted", uav_ids=[2, 1])
    assert not swapped.feasible and {f.uav for f in swapped.failures} == {1, 2}


def test_planted_bases_files_load_and_the_planted_plan_reloads(tmp_path):
    """--bases -o writes the TOML (with [[bases]] and [[uavs]]), its node CSV and the planted plan.json, which
    uavplan loads and re-evaluates (load_plan) as feasible."""
    out = tmp_path / "mb.toml"
    assert (
        make_planted.main(["--sites", "60", "--uavs", "5", "--bases", "3", "--seed", "4", "--speeds", "9,13", "-o", str(out)])
        == 0
    )
    text = out.read_text()
    assert text.count("[[bases]]") == 3 and text.count("[[uavs]]") == 5 and 'nodes = "mb.csv"' in text
    assert (tmp_path / "mb.csv").read_text().splitlines()[0] == "id,period_s,x_m,y_m"
    scen = load_scenario(out)
    assert len(scen.nodes) == 60 and [scen.for_uav(u).fleet.speed_mps for u in scen.uav_ids()] == [9.0, 13.0, 9.0, 13.0, 9.0]
    plan, again = load_plan(tmp_path / "mb-planted.json")
    assert plan.feasible and [u.id for u in plan.uavs] == [1, 2, 3, 4, 5]
    assert {u: plan.aircraft[u]["base"] for u in plan.aircraft} == {s.id: s.base for s in again.roster}
    # the file's periods are the dictionary's: the same instance as planted_bases builds in memory
    p = make_planted.planted_bases(60, 5, 3, seed=4, speeds=(9.0, 13.0))
    assert {n.id: n.period_s for n in scen.nodes} == {d["id"]: d["period_s"] for d in p.data["nodes"]}


def test_planted_bases_needs_output_and_one_uav_per_base(capsys):
    with pytest.raises(SystemExit):
        make_planted.main(["--sites", "40", "--uavs", "2", "--bases", "2"])
    assert "-o" in capsys.readouterr().err
    with pytest.raises(ValueError, match="one UAV per base"):
        make_planted.planted_bases(40, 2, 3)


@pytest.mark.parametrize("bases", [2, 3, 4])
def test_base_offsets_are_spacing_apart(bases):
    off = make_planted.base_offsets(bases, 6000.0, np.random.default_rng(0))
    assert off[0] == (0.0, 0.0) and len(off) == bases
    d = sorted(math.dist(a, b) for i, a in enumerate(off) for b in off[i + 1 :])
    sides = d[: bases if bases > 2 else 1]  # a regular polygon's sides are its shortest distances
    assert sides == pytest.approx([6000.0] * len(sides))
    assert all(v > 6000.0 + 1.0 for v in d[len(sides) :])  # its diagonals are longer
