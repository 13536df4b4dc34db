"""Several bases and UAVs that differ (issue 27): the scenario format, the model, allocation, the fleet search,
the replan, and the missions each UAV flies from its own base."""

from __future__ import annotations

import json
import math
import textwrap

import numpy as np
import pytest

from uavplan.errors import ScenarioError
from uavplan.model.evaluate import RouteProblem, evaluate_path
from uavplan.model.scenario import load_scenario, scenario_from_dict

NORTH = (-35.3402, 149.1650)
SOUTH = (-35.3672, 149.1650)  # about 3.0 km due south

BASES = f"""
[[bases]]
id = "north"
lat = {NORTH[0]}
lon = {NORTH[1]}
alt_amsl_m = 580
max_uavs = 3
swap_s = 90
[[bases]]
id = "south"
lat = {SOUTH[0]}
lon = {SOUTH[1]}
alt_amsl_m = 584
swap_s = 60
"""

NODES = """
[[nodes]]
id = 1
x_m = 300
y_m = 200
period_s = 600
[[nodes]]
id = 2
x_m = -400
y_m = 100
period_s = 600
[[nodes]]
id = 3
x_m = 100
y_m = -500
period_s = 700
[[nodes]]
id = 4
x_m = 200
y_m = -2800
period_s = 600
[[nodes]]
id = 5
x_m = -300
y_m = -3200
period_s = 600
[[nodes]]
id = 6
x_m = 500
y_m = -3100
period_s = 800
"""

UAVS = """
[fleet]
steps = 8
timing = "copter"
[[uavs]]
id = 1
base = "north"
speed_mps = 12
endurance_s = 1500
firmware = "px4"
[[uavs]]
id = 2
base = "north"
speed_mps = 10
firmware = "px4"
[[uavs]]
id = 3
base = "south"
speed_mps = 8
endurance_s = 900
altitude_m = 45
firmware = "ardupilot"
sysid = 7
"""


def write(tmp_path, body: str, name: str = "two.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(body))
    return p


@pytest.fixture
def two(tmp_path):
    return load_scenario(write(tmp_path, 'name = "two-bases"\n' + BASES + UAVS + NODES))


def test_each_uav_flies_from_its_own_base_with_its_own_values(two):
    assert two.multi and [b.id for b in two.all_bases] == ["north", "south"]
    assert [s.base for s in two.roster] == ["north", "north", "south"]
    # UAV 3 alone at the south base: its pad is the base itself, about 3 km south of the plane's origin
    assert two.pad_geo(3) == SOUTH
    x, y = two.pad_xy(3)
    assert abs(x) < 1e-6 and -3010 < y < -2980
    # the two north UAVs on the default ring of the base's max_uavs = 3 (10 m apart), not on the base itself
    d12 = math.dist(two.pad_xy(1), two.pad_xy(2))
    assert d12 == pytest.approx(10.0, abs=1e-6)
    v1, v3 = two.for_uav(1), two.for_uav(3)
    assert (v1.fleet.speed_mps, v1.fleet.endurance_s, v1.swap_total_s) == (12.0, 1500.0, 90.0)
    assert (v3.fleet.speed_mps, v3.fleet.endurance_s, v3.swap_total_s) == (8.0, 900.0, 60.0)
    assert v3.base.id == "south" and v3.base.alt_amsl_m == 584
    assert v3.plane is two.plane  # one plane for the whole scenario
    assert two.fleet.cruise_altitude_m(3) == 45.0  # its own altitude, not stepped
    assert two.fleet.cruise_altitude_m(2) == 45.0  # 40 + one 5 m step


def test_a_uav_at_the_south_base_is_timed_as_a_one_base_scenario_there_times_it(two, tmp_path):
    """Recomputed independently: the same route, flown from a [base] at the south base at UAV 3's speed and swap."""
    route = [5, 4, 6]
    problem = RouteProblem.from_scenario(two, tuple(sorted(route)), steps=len(route) + 2, uav_id=3)
    ev = evaluate_path(problem, problem.path_from_route(route))
    rows = "".join(
        f"[[nodes]]\nid = {n.id}\nlat = {n.lat!r}\nlon = {n.lon!r}\nperiod_s = {n.period_s}\n" for n in two.nodes if n.id in route
    )
    one = load_scenario(
        write(
            tmp_path,
            f"""
            [base]
            lat = {SOUTH[0]}
            lon = {SOUTH[1]}
            [fleet]
            uavs = 1
            speed_mps = 8
            swap_s = 60
            steps = 8
            endurance_s = 900
            altitude_m = 45
            timing = "copter"
            """
            + rows,
            "one.toml",
        )
    )
    p1 = RouteProblem.from_scenario(one, tuple(sorted(route)), steps=len(route) + 2)
    e1 = evaluate_path(p1, p1.path_from_route(route))
    assert ev.flight_time_s == pytest.approx(e1.flight_time_s, abs=1e-3)
    assert problem.swap_s == 60.0 and problem.speed_mps == 8.0 and problem.endurance_s == 900.0
    for a, b in zip(ev.max_revisit_s, e1.max_revisit_s):
        assert a == pytest.approx(b, abs=1e-3)


@pytest.mark.parametrize(
    "patch, message",
    [
        (('base = "north"\nspeed_mps = 12', 'base = "east"\nspeed_mps = 12'), "base 'east' is not a base of the scenario"),
        (("id = 2\nbase", "id = 1\nbase"), "duplicate UAV id 1"),
        (('id = "south"', 'id = "north"'), "duplicate base id 'north'"),
        (("max_uavs = 3", "max_uavs = 1"), "base 'north' has max_uavs = 1 but [[uavs]] puts 2 UAVs there"),
        (('firmware = "ardupilot"', 'firmware = "inav"'), "firmware must be one of ardupilot, px4"),
        (("sysid = 7", "sysid = 300"), "sysid must be in 1..255"),
        (("speed_mps = 8", "speed_mps = 0"), "speed_mps must be > 0"),
        (("[fleet]\n", "[fleet]\nuavs = 2\n"), "[fleet] uavs = 2 but [[uavs]] lists 3 UAV(s)"),
        (("[[uavs]]\nid = 1\n", "[[uavs]]\nid = 1\nwings = 2\n"), "unknown key 'wings'"),
    ],
)
def test_bad_bases_and_uavs_are_refused_naming_the_table_and_the_value(tmp_path, patch, message):
    body = 'name = "two-bases"\n' + BASES + UAVS + NODES
    old, new = patch
    assert old in body
    with pytest.raises(ScenarioError) as exc:
        load_scenario(write(tmp_path, body.replace(old, new, 1)))
    assert message in str(exc.value)
    assert "two.toml" in str(exc.value)


def test_two_bases_whose_uavs_would_land_on_one_another_are_refused(tmp_path):
    body = 'name = "x"\n' + BASES.replace(f"lat = {SOUTH[0]}", f"lat = {NORTH[0] + 0.00005}") + UAVS + NODES
    with pytest.raises(ScenarioError, match=r"UAV \d \(base 'north'\) and UAV 3 \(base 'south'\) would land .* m apart"):
        load_scenario(write(tmp_path, body))


def test_base_and_bases_together_are_refused(tmp_path):
    body = f"[base]\nlat = {NORTH[0]}\nlon = {NORTH[1]}\n" + BASES + UAVS + NODES
    with pytest.raises(ScenarioError, match=r"give \[base\] \(one base\) or \[\[bases\]\] \(several\), not both"):
        load_scenario(write(tmp_path, body))


def test_a_site_no_uav_can_serve_names_the_uav_that_comes_closest(tmp_path):
    body = 'name = "two-bases"\n' + BASES + UAVS + NODES.replace("period_s = 800", "period_s = 100")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(write(tmp_path, body))
    msg = str(exc.value)
    assert "node 6" in msg and "no UAV of any base" in msg
    assert "the closest is UAV 3 (base 'south')" in msg  # 600 m from south, 3.1 km from north


def test_sites_are_checked_against_the_nearest_base(tmp_path):
    # 3 km south of north is next to the south base: fine; far from both: refused
    far = NODES + "[[nodes]]\nid = 9\nx_m = 0\ny_m = -60000\nperiod_s = 9000\n"
    with pytest.raises(ScenarioError, match="node 9.*km from the base"):
        load_scenario(write(tmp_path, 'name = "x"\n' + BASES + UAVS + far))


def test_bases_without_uavs_spread_the_fleet_over_the_bases_by_their_work(tmp_path):
    body = BASES + "[fleet]\nuavs = 3\nspeed_mps = 10\nsteps = 8\n" + NODES
    scen = load_scenario(write(tmp_path, body))
    assert [s.base for s in scen.roster] == ["north", "north", "south"] or [s.base for s in scen.roster] == [
        "north",
        "south",
        "south",
    ]
    assert {s.base for s in scen.roster} == {"north", "south"}  # every base with sites gets a UAV
    assert scen.for_uav(scen.roster[-1].id).swap_total_s == 60.0  # [fleet] swap_s left out: the bases give it


def test_a_two_base_plan_meets_every_period_and_reloads_with_its_crew(two, tmp_path):
    from uavplan.planning.allocate import balance
    from uavplan.planning.plan import load_plan, save_plan

    scen = two.replace(planner=two.planner.__class__(pop_size=60, generations=15, workers=1))
    plan = balance(scen, seed=1)
    assert plan.feasible, plan.failures
    # every south-side site (y < -2000) is flown by the south UAV: 3 km of transit each way would break 600 s
    south_sites = {n.id for n in scen.nodes if n.y_m < -2000}
    assert set(plan.uav(3).nodes) == south_sites
    assert plan.extra["bases"] == {"north": 2, "south": 1}
    path = tmp_path / "out" / "plan.json"
    path.parent.mkdir()
    save_plan(plan, path)
    data = json.loads(path.read_text())
    assert data["layout"]["pads"] == "bases"
    rec = {u["id"]: u["aircraft"] for u in data["uavs"]}
    assert rec[3] == {
        "base": "south",
        "speed_mps": 8.0,
        "endurance_s": 900.0,
        "firmware": "ardupilot",
        "sysid": 7,
        "altitude_m": 45.0,
        "slot": 0,
        "layout": 1,
    }
    again, s2 = load_plan(path, scenario=scen)
    assert [u.flight_time_s for u in again.uavs] == [u.flight_time_s for u in plan.uavs]
    # a plan edited to fly UAV 3 from the other base is refused
    data["uavs"][2]["aircraft"]["base"] = "north"
    path.write_text(json.dumps(data))
    with pytest.raises(Exception, match="UAV 3 flew from 'north', the scenario now puts it at 'south'"):
        load_plan(path, scenario=scen)


def test_the_fleet_search_chooses_how_many_uavs_each_base_gets(tmp_path):
    from uavplan.planning.allocate import min_fleet

    body = BASES.replace("max_uavs = 3", "max_uavs = 2") + (
        '[fleet]\nuavs = 1\nspeed_mps = 10\nsteps = 8\ntiming = "copter"\n[planner]\npop_size = 60\ngenerations = 15\nworkers = 1\n'
    )
    nodes = NODES.replace("period_s = 600", "period_s = 420").replace("period_s = 700", "period_s = 420")
    scen = load_scenario(write(tmp_path, body + nodes))
    n, plan = min_fleet(scen, seed=0)
    assert plan.feasible
    search = plan.extra["fleet_search"]
    assert all("bases" in t for t in search["tried"])
    assert search["tried"][-1]["bases"] == plan.extra["bases"]
    assert sum(plan.extra["bases"].values()) == n
    assert plan.extra["bases"]["south"] >= 1 and plan.extra["bases"]["north"] <= 2  # within max_uavs
    assert search["upper_bound"] <= 2 + len(scen.nodes)


def test_a_lost_uavs_sites_may_go_to_another_bases_uav(two):
    from uavplan.planning.allocate import balance, replan

    scen = two.replace(planner=two.planner.__class__(pop_size=60, generations=15, workers=1))
    plan = balance(scen, seed=1)
    new = replan(plan, scen, [3], seed=1)
    moved = new.extra["replan"]["lost_nodes_to"]
    assert set(moved) == {str(n) for n in plan.uav(3).nodes}
    assert set(moved.values()) <= {1, 2}  # the south base has no other UAV: the north ones take its sites
    assert {u.id for u in new.uavs} == {1, 2}
    assert new.aircraft[1]["base"] == "north" and new.aircraft[2]["slot"] == 1  # survivors keep their pads


def test_each_mission_takes_off_swaps_and_lands_at_its_own_base_in_its_own_firmware(two, tmp_path):
    from uavplan.missions.formats import prepare_export
    from uavplan.planning.allocate import balance

    scen = two.replace(planner=two.planner.__class__(pop_size=60, generations=15, workers=1))
    plan = balance(scen, seed=1)
    files, manifests = prepare_export(plan, scen, "own", ("plan", "waypoints"), swap="continuous", cycles=2)
    assert set(manifests) == {"px4", "ardupilot"}
    assert [u["id"] for u in manifests["px4"]["uavs"]] == [1, 2]
    assert [u["id"] for u in manifests["ardupilot"]["uavs"]] == [3]
    assert manifests["ardupilot"]["uavs"][0]["base"] == "south" and manifests["ardupilot"]["uavs"][0]["sysid"] == 7
    assert manifests["px4"]["fleet_firmwares"] == {"1": "px4", "2": "px4", "3": "ardupilot"}
    assert "uav3-px4.plan" not in files and "uav1-ardupilot.plan" not in files
    qgc = json.loads(files["uav3-ardupilot.plan"])
    home = qgc["mission"]["plannedHomePosition"]
    assert home[:2] == pytest.approx(list(SOUTH), abs=1e-7) and home[2] == pytest.approx(584)
    items = qgc["mission"]["items"]
    takeoffs = [i for i in items if i.get("command") == 22]
    lands = [i for i in items if i.get("command") == 21]
    assert len(lands) == 2 and takeoffs  # two cycles: a swap landing and the last landing
    for it in takeoffs + lands:
        assert it["params"][4:6] == pytest.approx(list(SOUTH), abs=1e-7)
    delays = [i for i in items if i.get("command") == 93]
    assert [d["params"][0] for d in delays] == [60.0]  # the south base's swap
    north = json.loads(files["uav1-px4.plan"])
    assert north["mission"]["plannedHomePosition"][:2] == pytest.approx(list(scen.pad_geo(1)), abs=1e-7)


def test_simulate_swaps_each_uav_at_its_own_base(two):
    from uavplan.analysis.simulate import build_loops
    from uavplan.planning.allocate import balance

    scen = two.replace(planner=two.planner.__class__(pop_size=60, generations=15, workers=1))
    plan = balance(scen, seed=1)
    loops = {lp.uav: lp for lp in build_loops(plan, scen)}
    assert loops[3].swap_s == 60.0 and loops[1].swap_s == 90.0
    for u in plan.uavs:
        assert loops[u.id].flight_time_s == pytest.approx(u.flight_time_s, abs=1e-6)


def test_a_uav_may_fly_another_timing_model(tmp_path):
    body = 'name = "mixed"\n' + BASES + UAVS.replace("sysid = 7", 'sysid = 7\ntiming = "px4"') + NODES
    scen = load_scenario(write(tmp_path, body))
    assert scen.for_uav(3).timing.name == "px4" and scen.for_uav(1).timing.name == "copter"
    assert scen.for_uav(3).timing is not scen.timing


def test_scenarios_without_bases_or_uavs_are_unchanged():
    data = {
        "base": {"lat": NORTH[0], "lon": NORTH[1]},
        "fleet": {"uavs": 2, "speed_mps": 10.0, "swap_s": 60.0, "steps": 5},
        "nodes": [{"id": k, "x_m": 100.0 * k, "y_m": 50.0, "period_s": 900.0} for k in range(1, 5)],
    }
    scen = scenario_from_dict(data)
    assert not scen.multi and scen.roster == () and scen.for_uav(2) is scen
    assert scen.pad_layout == "ring" and scen.layout_record() == {"uavs": 2, "pads": "ring", "altitude_step_m": 5.0}
    assert np.allclose(scen.positions_xy(uav_id=None)[0], (0.0, 0.0))


def test_pyvrps_multi_depot_loops_start_each_uav_at_its_own_base(two):
    """The seed of the default allocator with several bases: one vehicle per UAV, from its own depot, at its own
    speed; every site in exactly one loop, the south sites in the south UAV's."""
    from uavplan.planning.vrp import crew_labels, crew_split, vrp_crew_shares

    shares = vrp_crew_shares(two, seed=0)
    assert shares is not None and len(shares.routes) == 3
    flat = sorted(n for r in shares.routes for n in r)
    assert flat == sorted(two.node_ids)
    assert set(shares.routes[2]) == {n.id for n in two.nodes if n.y_m < -2000}
    flying = crew_split(two, shares, 1)  # PyVRP may leave a UAV idle: it takes half a loop at its own base
    assert flying is not None and all(flying.routes)
    assert sorted(n for r in flying.routes for n in r) == flat
    for c, r in enumerate(shares.routes):
        if not r:  # the idle north UAV took the north loop's second half, not a south site
            assert set(flying.routes[c]) <= {n.id for n in two.nodes if n.y_m > -2000}
    labels = crew_labels(two, flying, 1, 6)
    assert labels is not None and set(labels.tolist()) == {0, 1, 2}
    assert crew_labels(two, flying, 4, 6) is None  # a loop below the least share is no start


@pytest.mark.parametrize("sites,uavs,bases,seed", [(100, 5, 2, 2), (60, 4, 2, 1)])
def test_the_allocator_meets_every_period_on_planted_multi_base_instances(sites, uavs, bases, seed):
    """tools/make_planted.py --bases plants a feasible allocation (a sector per UAV round its own base, mixed speeds
    8/10/12 m/s, swaps 60/90 s by base): the default allocator finds one too. It needs each base's segments dealt to
    its UAVs by their loops (a far segment to a fast UAV): dealt in roster order, 100:2 left 2 of 5 UAVs late."""
    from tests.helpers import import_tool
    from uavplan.planning.allocate import balance

    make_planted = import_tool("make_planted")
    p = make_planted.planted_bases(sites, uavs, bases, seed=seed)
    scen = p.scenario()
    scen = scen.replace(planner=scen.planner.__class__(pop_size=200, generations=40, workers=1))
    plan = balance(scen, seed=0)
    assert plan.feasible, plan.failures
    assert sorted(n for u in plan.uavs for n in u.nodes) == sorted(scen.node_ids)


def _planted_start(sites, uavs, bases, seed):
    """A planted multi-base instance, the balanced allocator's starts on it and a scorer: the share of sites a start
    puts on their planted UAV, UAVs of one base with the same values counting as one (they are interchangeable)."""
    from scipy.optimize import linear_sum_assignment

    from tests.helpers import import_tool
    from uavplan.planning.allocate import base_start_labels, size_bounds

    p = import_tool("make_planted").planted_bases(sites, uavs, bases, seed=seed)
    scen = p.scenario()
    ids = scen.uav_ids()
    planted = {n: ids.index(u) for u, (nodes, _) in zip(p.uav_ids, p.assignments) for n in nodes}
    truth = np.asarray([planted[n] for n in scen.node_ids])
    kind = [(scen.for_uav(u).fleet.speed_mps, scen.for_uav(u).base.id) for u in ids]
    same = np.asarray([[a == b for b in kind] for a in kind])

    def on_planted(lab):
        M = np.zeros((len(ids), len(ids)))
        np.add.at(M, (lab, truth), 1)
        M[~same] = -len(lab)  # a UAV stands for a planted one of its own base and values only
        r, c = linear_sum_assignment(-M)
        return float(M[r, c].clip(min=0).sum() / len(lab))

    lo, hi = size_bounds(scen.fleet.steps)
    starts = base_start_labels(scen, scen.positions_xy()[1:], ids, lo, hi, np.random.default_rng(0))
    return scen, starts, on_planted


@pytest.mark.parametrize("sites,uavs,bases,seed", [(100, 5, 2, 2), (120, 6, 3, 1), (200, 10, 3, 1)])
def test_the_multi_base_starts_hold_the_planted_allocation(sites, uavs, bases, seed):
    """Some start puts every site on its planted UAV: sites go to the bases by the least total distance with each
    base's share fixed, and each base's sweep is cut where the loops say, each arc to a UAV that can fly it. Before
    (greedy nearest base, equal-count cuts) the best start had 60 %, 67 % and 80 % of the sites right."""
    scen, starts, on_planted = _planted_start(sites, uavs, bases, seed)
    lo, hi = 2, scen.fleet.steps - 2
    for lab in starts:
        assert np.bincount(lab, minlength=uavs).min() >= lo and np.bincount(lab).max() <= hi
    assert max(on_planted(lab) for lab in starts) == 1.0


def test_transport_groups_is_the_least_total_distance_within_each_groups_bounds():
    from scipy.optimize import linear_sum_assignment

    from uavplan.planning.allocate import _assign_groups, _distances, _transport_groups

    rng = np.random.default_rng(3)
    X = rng.uniform(-3000, 3000, size=(90, 2))
    centres = np.asarray([[-1500.0, 0.0], [1500.0, 0.0], [0.0, 2500.0]])
    lo, hi = np.asarray([20, 20, 20]), np.asarray([30, 30, 35])
    lab = _transport_groups(X, centres, lo, hi)
    counts = np.bincount(lab, minlength=3)
    assert (counts >= lo).all() and (counts <= hi).all()
    D = _distances(X, centres)
    # the optimum by another method: each group's hi slots as columns (no group below its lo here, checked)
    cols = np.repeat(np.arange(3), hi)
    r, c = linear_sum_assignment(D[:, cols])
    assert (np.bincount(cols[c], minlength=3) >= lo).all()
    assert D[np.arange(90), lab].sum() == pytest.approx(D[r, cols[c]].sum())
    greedy = _assign_groups(X, centres, np.ones(3), lo, hi)
    assert D[np.arange(90), lab].sum() <= D[np.arange(90), greedy].sum() + 1e-9
    assert _transport_groups(X, centres, np.asarray([40, 40, 40]), hi) is None  # no way: nothing, not a guess


def test_the_loop_time_cuts_of_a_base_whose_uavs_all_differ_deal_every_uav_one_arc():
    """Thirteen UAVs at one base, each of its own speed: one state per set of UAVs used would be 2^13; kinds of the
    closest speeds join (flying as the slower) until the states fit, and each kind's arcs go to its UAVs by their own
    values. Every UAV gets one arc, sizes within the bounds, and the arcs are contiguous round the base."""
    from tests.helpers import import_tool
    from uavplan.planning.allocate import ARC_STATES, _arc_cuts, _arc_kinds, size_bounds

    speeds = tuple(8.0 + 0.5 * i for i in range(13))
    p = import_tool("make_planted").planted_bases(260, 26, 2, seed=0, speeds=speeds)
    scen = p.scenario()
    ids = scen.uav_ids()
    base = scen.spec(ids[0]).base
    members = [c for c, u in enumerate(ids) if scen.spec(u).base == base]
    views = [scen.for_uav(ids[c]) for c in members]
    assert len({v.fleet.speed_mps for v in views}) == 13 and 2**13 > ARC_STATES
    of, kinds = _arc_kinds(views)
    assert 1 < len(kinds) < 13 and math.prod(of.count(t) + 1 for t in range(len(kinds))) <= ARC_STATES
    for t, kind in enumerate(kinds):  # a kind: UAVs of neighbouring speeds, flying as the slowest of them
        mine = sorted(v.fleet.speed_mps for v, o in zip(views, of) if o == t)
        assert kind[0] == mine[0] and all(b - a == 0.5 for a, b in zip(mine, mine[1:]))
    X = scen.positions_xy()[1:]
    origin = np.asarray(scen.base_xy(scen.base_named(base)))
    near = np.flatnonzero(
        np.argmin([np.hypot(*(X - scen.base_xy(b)).T) for b in scen.all_bases], axis=0)
        == [b.id for b in scen.all_bases].index(base)
    )
    lo, hi = size_bounds(scen.fleet.steps)
    cuts = _arc_cuts(scen, X[near], scen.periods()[near], members, ids, origin, lo, hi)
    assert cuts
    theta = np.arctan2(*(X[near] - origin).T[::-1])
    ring = np.argsort(theta, kind="stable")
    for lab in cuts:
        assert sorted(set(lab.tolist())) == members
        counts = np.bincount(lab)[members]
        assert counts.min() >= lo and counts.max() <= hi
        changes = int((lab[ring] != np.roll(lab[ring], 1)).sum())
        assert changes == len(members)  # one arc each: as many changes of UAV round the ring as UAVs


def test_the_transport_grouping_puts_the_rim_sites_at_their_own_base():
    """3:500:0 of the planted benchmark: the greedy groupings fill the nearer base first and leave 7-8 sites of a
    neighbour's rim at another base, one whose 9 UAVs then hold 187-188 sites with room for 189; the least total
    distance with each base's share fixed puts every site at its planted base."""
    from tests.helpers import import_tool
    from uavplan.planning.allocate import _assign_groups, _shares, _transport_groups, size_bounds

    p = import_tool("make_planted").planted_bases(500, 25, 3, seed=0)
    scen = p.scenario()
    ids = scen.uav_ids()
    names = [b.id for b in scen.all_bases]
    planted = {n: names.index(scen.spec(u).base) for u, (nodes, _) in zip(p.uav_ids, p.assignments) for n in nodes}
    truth = np.asarray([planted[n] for n in scen.node_ids])
    X = scen.positions_xy()[1:]
    bxy = np.asarray([scen.base_xy(b) for b in scen.all_bases], dtype=float)
    k = np.asarray([sum(scen.spec(u).base == b for u in ids) for b in names], dtype=float)
    lo, hi = size_bounds(scen.fleet.steps)
    share = _shares(len(X), k, lo * k, hi * k)
    assert share.tolist() == [180.0, 160.0, 160.0]
    fixed = _transport_groups(X, bxy, np.floor(share), np.ceil(share))
    assert (fixed == truth).all()
    greedy = _assign_groups(X, bxy, np.ones(3), lo * k, hi * k)
    assert (greedy != truth).sum() >= 5


def test_shares_hold_a_part_at_its_bound_and_split_the_rest():
    from uavplan.planning.allocate import _shares

    assert _shares(100, [1, 4], [2, 8], [84, 84]).tolist() == [20.0, 80.0]
    # one fast UAV at a base against four slow ones: its speed share (27.3) is past what it may fly (21)
    assert _shares(100, [12, 32], [2, 8], [21, 84]).tolist() == [21.0, 79.0]
    assert _shares(30, [1, 1, 1], [12, 2, 2], [50, 50, 50]).tolist() == [12.0, 9.0, 9.0]


def test_the_loop_time_cuts_join_the_kinds_of_closest_endurance_first_and_never_count_on_the_longer():
    from types import SimpleNamespace

    from uavplan.planning.allocate import ARC_STATES, _arc_kinds

    def uav(speed, endurance, swap=60.0, steps=23):
        return SimpleNamespace(fleet=SimpleNamespace(speed_mps=speed, endurance_s=endurance, steps=steps), swap_total_s=swap)

    few = [uav(10, 900), uav(10, 900), uav(12, 1200), uav(10, None)]
    of, kinds = _arc_kinds(few)
    assert kinds == [(10, 60.0, 900.0, 23), (10, 60.0, math.inf, 23), (12, 60.0, 1200.0, 23)]
    assert of == [0, 0, 2, 1]
    # 13 endurances at one speed: 2^13 states, over ARC_STATES. The closest join first: 1000 + 1001 s (ratio 1.001),
    # then 2000 + 2100 (1.05), then 1900 with them (1.053): 3 * 4 * 2^8 = 3072 states. A joined kind flies as the
    # least endurance in it.
    ends = [1000, 1001] + [1100 + 100 * i for i in range(11)]
    assert 2**13 > ARC_STATES >= 3 * 4 * 2**8
    of, kinds = _arc_kinds([uav(10, e) for e in ends])
    assert [k[2] for k in kinds] == [1000.0] + [1100.0 + 100 * i for i in range(8)] + [1900.0]
    assert of == [0, 0] + list(range(1, 9)) + [9, 9, 9]


def test_a_uav_above_the_legal_ceiling_is_named_with_where_its_altitude_comes_from(tmp_path):
    """The warning names the highest-flying UAV and why it flies there: its own [[uavs]] altitude_m, or the fleet's
    stepped altitude by its id (UAV 3's 150 m here, not a step the fleet does not have)."""
    body = 'name = "high"\n' + BASES + UAVS.replace("altitude_m = 45", "altitude_m = 150") + NODES
    with pytest.warns(UserWarning, match=r"UAV 3 cruises at 150 m \(\[\[uavs\]\] id = 3 altitude_m\), above 120 m"):
        load_scenario(write(tmp_path, body, "high.toml"))
    one_base = """
        name = "stepped"
        [base]
        lat = -35.3402
        lon = 149.1650
        alt_amsl_m = 580
        [fleet]
        uavs = 18
        speed_mps = 10
        swap_s = 60
        steps = 4
        altitude_m = 40
        altitude_step_m = 5
        timing = "copter"
    """ + "".join(f"[[nodes]]\nid = {i}\nx_m = {100 * i}\ny_m = 50\nperiod_s = 900\n" for i in range(1, 37))
    with pytest.warns(UserWarning, match=r"UAV 18 cruises at 125 m \(altitude_m 40 \+ 17 x altitude_step_m 5\)"):
        load_scenario(write(tmp_path, one_base, "stepped.toml"))
