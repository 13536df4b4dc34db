"""Lower bounds on the fleet size and on one loop (uavplan/planning/bounds.py, docs/MODEL.md §11)."""

from __future__ import annotations

import importlib.util
import itertools
import json
import math

import numpy as np
import pytest

from tests.helpers import MISSIONS, PAPER43
from uavplan.model.evaluate import RouteProblem, evaluate_path
from uavplan.model.scenario import default_pad_ring, load_scenario, scenario_from_dict
from uavplan.planning.bounds import (
    _pad_distance,
    fleet_lower_bound,
    forest_m,
    held_karp_bound,
    loop_bounds,
    mst_edges,
    tour_length,
)


needs_pyvrp = pytest.mark.skipif(importlib.util.find_spec("pyvrp") is None, reason="PyVRP is not installed")


def make_scenario(sites, *, uavs=1, steps=None, speed=10.0, swap=0.0, slack=0.0, timing="paper", **fleet):
    """A scenario from (x, y, period) triples, ids 1…n."""
    data = {
        "base": {"lat": -35.0, "lon": 149.0},
        "fleet": {
            "uavs": uavs,
            "speed_mps": speed,
            "swap_s": swap,
            "steps": steps if steps is not None else len(sites) + 2,
            "timing": timing,
            **fleet,
        },
        "planner": {"min_slack_s": slack},
        "nodes": [{"id": i, "x_m": float(x), "y_m": float(y), "period_s": float(t)} for i, (x, y, t) in enumerate(sites, 1)],
    }
    return scenario_from_dict(data)


def random_sites(seed: int, n: int, box: float = 1000.0):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-box, box, size=(n, 2))
    return [(x, y, 1e6) for x, y in xy]


# --------------------------------------------------------------------------- the fleet


def test_capacity_bound_on_a_small_scenario():
    """10 sites, K = 5: at most 3 sites a loop, so 4 UAVs at least; the other bounds are 1 on these long periods."""
    sites = [(100.0 * k, 50.0, 5000.0) for k in range(1, 11)]
    fb = fleet_lower_bound(make_scenario(sites, uavs=4, steps=5))
    assert (fb.capacity, fb.visit_rate, fb.window) == (4, 1, 1)
    assert (fb.min_uavs, fb.argument) == (4, "capacity")
    assert fb.text == "no plan with fewer than 4 UAVs exists (capacity: 10 sites, at most 3 per UAV with steps = 5)"


def test_window_bound_by_hand_on_a_line():
    """Sites at x = −1000, −900, 900, 1000 on a line through the base; deadlines T − slack = 150, 150, 150, 350 s.

    τ = 150: S = {−1000, −900, 900}, MST edges 100 and 1800 (1900 m). One UAV flies 1500 m in 150 s < 1900;
    two fly 3000 m ≥ 1900 − 1800 = 100. So 2. τ = 350: all four, MST 100 + 1800 + 100 = 2000 m ≤ 3500 m: 1.
    """
    sites = [(-1000.0, 0.0, 400.0), (-900.0, 0.0, 400.0), (900.0, 0.0, 400.0), (1000.0, 0.0, 600.0)]
    fb = fleet_lower_bound(make_scenario(sites, slack=250.0))
    assert fb.window == 2
    assert (fb.window_deadline_s, fb.window_sites) == (150.0, 3)
    assert fb.window_reach_m == pytest.approx(1500.0)
    assert fb.window_forest_m == pytest.approx(1900.0)
    assert fb.argument == "window" and fb.min_uavs == 2
    assert "the 3 sites due within 150 s" in fb.text and "one UAV flies at most 1 500 m in it" in fb.text
    assert "1 900 m of the shortest spanning tree" in fb.text


def test_window_bound_of_three_clusters():
    """Three pairs of sites 10 m apart, about 1.4 km from one another; deadlines 1000 − 950 = 50 s, 500 m each.
    MST: 10 + 10 + 10 + 1407.2 (A–C) + 1414.2 (B–C). Two UAVs (1000 m) < the 2-part forest, 30 + 1407.2 m;
    three (1500 m) ≥ 30 m. So 3."""
    sites = [(-1000.0, 0.0), (-990.0, 0.0), (1000.0, 0.0), (1010.0, 0.0), (0.0, 1000.0), (0.0, 1010.0)]
    fb = fleet_lower_bound(make_scenario([(x, y, 1000.0) for x, y in sites], slack=950.0))
    assert fb.window == 3 and fb.min_uavs == 3 and fb.argument == "window"
    assert fb.window_forest_m == pytest.approx(30.0 + math.hypot(990.0, 1000.0))
    assert "2 UAVs fly at most 2 × 500 m in it, less than the 1 437 m of the shortest spanning forest in 2 parts" in fb.text


def test_mst_and_forest_by_hand():
    xy = np.array([[-1000.0, 0.0], [-900.0, 0.0], [900.0, 0.0], [1000.0, 0.0]])
    edges = mst_edges(xy)
    assert sorted(edges) == pytest.approx([100.0, 100.0, 1800.0])
    assert [forest_m(edges, k) for k in (1, 2, 3, 4)] == pytest.approx([2000.0, 200.0, 100.0, 0.0])


def test_mst_matches_brute_force_on_random_points():
    """Prim's tree is no longer than any spanning tree Kruskal's brute force finds (both are minimum)."""
    rng = np.random.default_rng(5)
    for _ in range(5):
        xy = rng.uniform(0, 100, size=(9, 2))
        d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        parent = list(range(9))

        def find(a):
            while parent[a] != a:
                a = parent[a]
            return a

        total = 0.0
        for w, a, b in sorted((d[a, b], a, b) for a in range(9) for b in range(a + 1, 9)):
            ra, rb = find(a), find(b)
            if ra != rb:
                parent[ra] = rb
                total += w
        assert mst_edges(xy).sum() == pytest.approx(total, rel=1e-12)


def test_visit_rate_bound_by_hand():
    """Four sites 100 m from the base, 141 m from each other: nn = 100 m, 10 s at 10 m/s; K = 6: a swap of
    80 s per 4 visits, 20 s a visit. L = 4 × (10 + 20) / 100 = 1.2, so 2 UAVs; capacity and window give 1."""
    sites = [(100.0, 0.0, 100.0), (0.0, 100.0, 100.0), (-100.0, 0.0, 100.0), (0.0, -100.0, 100.0)]
    fb = fleet_lower_bound(make_scenario(sites, swap=80.0))
    assert fb.visit_rate_load == pytest.approx(1.2)
    assert (fb.capacity, fb.window, fb.visit_rate) == (1, 1, 2)
    assert (fb.min_uavs, fb.argument) == (2, "visit-rate")
    assert fb.text.startswith("no plan with fewer than 2 UAVs exists (visit rate: ")


def test_visit_rate_counts_the_nearest_site_not_only_the_base():
    """Two sites 30 m apart, 1 km out: each visit's leg is at least 30 m, not 1000 m."""
    sites = [(1000.0, 0.0, 1000.0), (1000.0, 30.0, 1000.0)]
    fb = fleet_lower_bound(make_scenario(sites, swap=60.0))
    assert fb.visit_rate_load == pytest.approx(2 * (3.0 + 30.0) / 1000.0)


def test_visit_rate_bound_is_an_integer_when_the_load_is_whole():
    """L = 1.0 up to rounding gives 1, not 2 (the 1e-9 taken off before the ceiling)."""
    sites = [(100.0, 0.0, 100.0), (0.0, 100.0, 100.0), (-100.0, 0.0, 100.0), (0.0, -100.0, 100.0)]
    fb = fleet_lower_bound(make_scenario(sites, swap=60.0))
    assert fb.visit_rate_load == pytest.approx(1.0)
    assert fb.visit_rate == 1


def test_ties_go_to_capacity_then_window():
    sites = [(-1000.0, 0.0, 400.0), (-900.0, 0.0, 400.0), (900.0, 0.0, 400.0), (1000.0, 0.0, 600.0)]
    fb = fleet_lower_bound(make_scenario(sites, uavs=2, steps=4, slack=250.0))
    assert (fb.capacity, fb.window) == (2, 2)
    assert fb.argument == "capacity"


def test_pad_distance_is_at_most_the_distance_to_any_ring_pad():
    """Copter timing without [base] pads: a plan of M UAVs flies from the default ring of M (the base for one)."""
    rng = np.random.default_rng(3)
    sites = [(x, y, 1e5) for x, y in rng.uniform(-40, 40, size=(12, 2))] + [(500.0, 0.0, 1e5)]
    scen = make_scenario(sites, timing="copter")
    xy = scen.positions_xy()[1:]
    floor = _pad_distance(scen, xy)
    for m in range(1, len(sites) + 1):
        pads = np.asarray(default_pad_ring(m)) if m >= 2 else np.zeros((1, 2))
        d = np.hypot(xy[:, None, 0] - pads[None, :, 0], xy[:, None, 1] - pads[None, :, 1]).min(axis=1)
        assert np.all(floor <= d + 1e-9), m


def test_pad_distance_uses_the_scenarios_pads():
    sites = [(100.0, 0.0, 1e5), (0.0, 100.0, 1e5)]
    data_scen = make_scenario(sites, timing="copter")
    scen = data_scen.replace(base=type(data_scen.base)(lat=-35.0, lon=149.0, pads=((90.0, 0.0), (0.0, -50.0))))
    assert _pad_distance(scen, scen.positions_xy()[1:]) == pytest.approx([10.0, np.hypot(90.0, 100.0)])


@pytest.mark.parametrize(("mission", "feasible_uavs"), [(PAPER43, 2), (MISSIONS / "recipe-200.toml", 8)])
def test_bound_never_exceeds_a_fleet_known_to_be_feasible(mission, feasible_uavs):
    """paper-43 has a feasible 2-UAV plan and recipe-200 an 8-UAV one (K = 30): the bound allows them."""
    fb = fleet_lower_bound(load_scenario(mission))
    assert fb.min_uavs <= feasible_uavs
    assert fb.capacity == feasible_uavs  # ⌈43 / 28⌉ = 2, ⌈200 / 28⌉ = 8
    assert max(fb.visit_rate, fb.window) <= feasible_uavs
    json.dumps(fb.as_dict())


def test_fleet_bound_is_deterministic_and_json_ready():
    scen = load_scenario(PAPER43)
    a, b = fleet_lower_bound(scen).as_dict(), fleet_lower_bound(scen).as_dict()
    assert a == b
    assert json.loads(json.dumps(a)) == a


# --------------------------------------------------------------------------- one loop


def brute_force_tour(dist: np.ndarray) -> float:
    n = len(dist) - 1
    return min(tour_length(dist, p) for p in itertools.permutations(range(1, n + 1)) if p[0] < p[-1])


@needs_pyvrp
@pytest.mark.parametrize("seed", range(12))
def test_seven_sites_hk_below_the_optimum_and_the_tour_is_the_optimum(seed):
    scen = make_scenario(random_sites(seed, 7))
    lb = loop_bounds(scen, scen.node_ids, seed=0)
    pos = scen.positions_xy()
    dist = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1))
    opt = brute_force_tour(dist)
    assert lb.hk_m <= opt * (1 + 1e-12)
    assert lb.tour_m == pytest.approx(opt, rel=1e-9)
    assert sorted(lb.tour_route) == sorted(scen.node_ids)


@needs_pyvrp
@pytest.mark.parametrize("seed", range(8))
def test_lower_is_below_the_tour_on_random_instances(seed):
    """timing "paper": the tour's time is its length / speed, so lower_s ≤ tour_s; the tour is timed by the model."""
    n = 4 + 3 * seed
    scen = make_scenario(random_sites(100 + seed, n))
    lb = loop_bounds(scen, scen.node_ids, seed=seed)
    assert lb.lower_s <= lb.tour_s + 1e-9
    assert lb.tour_s == pytest.approx(lb.tour_m / 10.0, rel=1e-12)
    problem = RouteProblem.from_scenario(scen, scen.node_ids, steps=n + 2)
    assert lb.tour_s == evaluate_path(problem, problem.path_from_route(lb.tour_route)).flight_time_s
    assert lb.gap >= 0 and lb.optimal == (lb.tour_m - lb.hk_m <= 1e-6 * lb.tour_m)


def test_held_karp_bound_is_below_every_tour_it_is_given():
    """Any penalty vector gives a valid bound: with a poor upper bound the ascent still stays below the optimum."""
    rng = np.random.default_rng(9)
    xy = rng.uniform(0, 500, size=(8, 2))
    dist = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    opt = brute_force_tour(dist)
    for upper in (opt, 1.5 * opt, 3 * opt):
        assert held_karp_bound(dist, upper) <= opt * (1 + 1e-12)


@pytest.mark.parametrize("m", [1, 2, 3])
def test_small_shares_are_enumerated_and_optimal(m):
    scen = make_scenario(random_sites(m, m))
    lb = loop_bounds(scen, scen.node_ids)
    pos = scen.positions_xy()
    dist = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1))
    opt = 2 * dist[0, 1] if m == 1 else brute_force_tour(dist)
    assert lb.method == "enumerated" and lb.optimal and lb.gap == 0.0
    assert lb.tour_m == pytest.approx(opt) and lb.hk_m == lb.tour_m


@needs_pyvrp
def test_loop_is_flown_from_the_uavs_pad():
    """Row 0 is UAV n's pad: under the copter model with the default ring the tour starts there."""
    sites = [(300.0, 0.0, 1e5), (300.0, 300.0, 1e5), (0.0, 300.0, 1e5), (-300.0, 300.0, 1e5), (-300.0, 0.0, 1e5)]
    scen = make_scenario(sites, uavs=2, timing="copter")
    lb = loop_bounds(scen, [1, 2, 3, 4, 5], uav_id=2)
    pos = scen.positions_xy([1, 2, 3, 4, 5], uav_id=2)
    assert tuple(pos[0]) == scen.pad_xy(2) != (0.0, 0.0)
    dist = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1))
    index = {nid: j for j, nid in enumerate([1, 2, 3, 4, 5], 1)}
    assert lb.tour_m == pytest.approx(tour_length(dist, [index[i] for i in lb.tour_route]))
    problem = RouteProblem.from_scenario(scen, [1, 2, 3, 4, 5], steps=7, uav_id=2)
    assert lb.tour_s == evaluate_path(problem, problem.path_from_route(lb.tour_route)).flight_time_s
    assert lb.lower_s < lb.tour_s  # take-off and landing alone are several seconds


@needs_pyvrp
def test_same_seed_same_tour():
    scen = load_scenario(PAPER43)
    ids = scen.node_ids[:25]
    a, b = loop_bounds(scen, ids, seed=3), loop_bounds(scen, ids, seed=3)
    assert a == b
    assert json.loads(json.dumps(a.as_dict())) == a.as_dict()
    assert math.isfinite(a.gap)


def test_loop_bounds_refuses_empty_or_repeated_shares():
    scen = make_scenario(random_sites(0, 4))
    with pytest.raises(ValueError, match="at least one"):
        loop_bounds(scen, [])
    with pytest.raises(ValueError, match="twice"):
        loop_bounds(scen, [1, 1, 2])
