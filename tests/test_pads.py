"""Landing pads and altitude separation (docs/MODEL.md §1 "Pads"): UAV n takes off from and lands on its own
pad, every figure is timed from it, the missions fly to it, and plan/report warn about crossing routes at one
altitude and close landings (uavplan.analysis.safety)."""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from uavplan.errors import PlanError, ScenarioError
from uavplan.model.evaluate import RouteProblem, evaluate_path
from uavplan.missions.formats.qgc_plan import dumps_plan
from uavplan.missions.formats.waypoints import dumps_waypoints
from uavplan.missions.items import build_mission, degE7
from uavplan.planning.plan import build_plan, load_plan, plan_to_dict, save_plan
from uavplan.analysis.report import report_data
from uavplan.analysis.safety import conflict_warnings, landing_clashes, plan_safety_warnings, route_crossings, segment_crossings
from uavplan.model.scenario import DEFAULT_ALTITUDE_STEP_M, default_pad_ring, load_scenario
from uavplan.analysis.simulate import simulate
from uavplan.model.timing import COPTER

from tests.helpers import MISSIONS

# Four sites: UAV 1 flies 1 and 2, UAV 2 flies 3 and 4; leg 1 -> 2 crosses leg 3 -> 4 at (0, 300).
SITES = """
[[nodes]]
id = 1
x_m = 200.0
y_m = 200.0
period_s = 2000.0

[[nodes]]
id = 2
x_m = -200.0
y_m = 400.0
period_s = 2000.0

[[nodes]]
id = 3
x_m = -200.0
y_m = 200.0
period_s = 2000.0

[[nodes]]
id = 4
x_m = 200.0
y_m = 400.0
period_s = 2000.0
"""
CROSSING_ROUTES = [((1, 2), (1, 2, 1, 2)), ((3, 4), (3, 4, 3, 4))]


def _write(tmp_path: Path, base: str = "", fleet: str = "", sites: str = SITES, name: str = "pads.toml") -> Path:
    text = (
        f'name = "pads"\n\n[base]\nlat = -35.363261\nlon = 149.165230\nalt_amsl_m = 584.0\n{base}\n'
        f'[fleet]\nuavs = 2\nspeed_mps = 10.0\nswap_s = 30.0\nsteps = 6\naltitude_m = 30.0\ntiming = "copter"\n{fleet}\n'
        f"[planner]\nseed = 0\npop_size = 40\ngenerations = 5\n{sites}"
    )
    p = tmp_path / name
    p.write_text(text)
    return p


# --------------------------------------------------------------------------- parsing and validation


def test_pads_are_read_as_offsets_from_the_base(tmp_path):
    scen = load_scenario(_write(tmp_path, "pads = [[0, 20], [20.5, -3]]"))
    assert scen.base.pads == ((0.0, 20.0), (20.5, -3.0))
    assert scen.pad_layout == "scenario"
    assert scen.pad_xy(1) == (0.0, 20.0) and scen.pad_xy(2) == (20.5, -3.0)
    lat, lon = scen.pad_geo(1)
    assert lat > scen.base.lat and lon == pytest.approx(scen.base.lon, abs=1e-9)  # 20 m due north
    assert scen.plane.to_local(lat, lon)[1] == pytest.approx(20.0, abs=1e-6)


def test_more_pads_than_uavs_is_fine(tmp_path):
    scen = load_scenario(_write(tmp_path, "pads = [[0, 20], [20, 0], [0, -20]]"))
    assert scen.pad_xy(2) == (20.0, 0.0)


@pytest.mark.parametrize(
    "pads, words",
    [
        ("[[0, 20]]", ["gives 1 pad(s) for 2 UAVs"]),
        ("[[0, 20], [3, 20]]", ["pad 1 = [0, 20]", "pad 2 = [3, 20]", "3.00 m apart", "closer than 5 m"]),
        ("[[0, 20], [250, 0]]", ["pad 2 = [250, 0]", "250.0 m from the base", "more than 200 m", "unit mistake"]),
        ("[[0, 20], [nan, 0]]", ["pad 2", "nan", "finite"]),
        ("[[0, 20], [inf, 0]]", ["pad 2", "inf", "finite"]),
        ("[[0, 20], [1, 2, 3]]", ["pad 2", "[1, 2, 3]", "[east_m, north_m]"]),
        ("[[0, 20], ['a', 2]]", ["pad 2", "'a'"]),
        ("[]", ["non-empty list"]),
        ("5", ["non-empty list", "5"]),
    ],
)
def test_bad_pads_are_refused_naming_the_file_the_pad_and_the_value(tmp_path, pads, words):
    path = _write(tmp_path, f"pads = {pads}")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    msg = str(exc.value)
    assert str(path) in msg and "[base] pads" in msg
    for w in words:
        assert w in msg, (w, msg)


def test_a_plan_for_more_uavs_than_pads_is_refused(tmp_path):
    from uavplan.model.scenario import check_fleet_fits

    more = SITES + SITES.replace("id = ", "id = 1").replace("y_m = ", "y_m = -")
    scen = load_scenario(_write(tmp_path, "pads = [[0, 20], [20, 0]]", sites=more))
    with pytest.raises(ScenarioError, match=r"gives 2 pad\(s\) for 3 UAVs"):
        check_fleet_fits(scen, "x.toml", uavs=3)


# --------------------------------------------------------------------------- the default ring


@pytest.mark.parametrize("n", range(2, 9))
def test_default_ring_keeps_pads_apart(n):
    ring = np.asarray(default_pad_ring(n))
    assert ring.shape == (n, 2)
    d = [math.dist(a, b) for a, b in itertools.combinations(ring, 2)]
    assert min(d) >= 10.0 - 1e-9  # neighbours 10 m apart: at least the 5 m minimum, and the landing check's 10 m
    r = np.hypot(ring[:, 0], ring[:, 1])
    assert r == pytest.approx(max(5.0, 10.0 / (2 * math.sin(math.pi / n))))  # the documented radius
    assert ring[0] == pytest.approx((0.0, r[0]))  # UAV 1 due north
    assert ring[1][0] > 0  # UAV 2 clockwise from it (east of north)
    bearings = np.degrees(np.arctan2(ring[:, 0], ring[:, 1])) % 360
    assert np.diff(bearings) == pytest.approx(np.full(n - 1, 360.0 / n))


def test_a_fleet_without_pads_gets_the_default_ring(tmp_path):
    scen = load_scenario(_write(tmp_path))
    assert scen.base.pads is None and scen.pad_layout == "ring"
    assert scen.pad_xy(1) == pytest.approx((0.0, 5.0)) and scen.pad_xy(2) == pytest.approx((0.0, -5.0))


def test_one_uav_and_the_paper_model_keep_the_base(tmp_path):
    one = load_scenario(_write(tmp_path))
    one = one.replace(fleet=replace(one.fleet, uavs=1))
    assert one.pad_layout == "base" and one.pad_xy(1) == (0.0, 0.0) and one.fleet.altitude_step == 0.0
    paper = load_scenario(MISSIONS / "paper-43.toml")
    assert paper.fleet.uavs == 3 and paper.pad_layout == "base" and paper.fleet.altitude_step == 0.0
    assert [paper.fleet.cruise_altitude_m(n) for n in (1, 2, 3)] == [40.0, 40.0, 40.0]
    assert all(paper.pad_xy(n) == (0.0, 0.0) for n in (1, 2, 3))
    tiny = load_scenario(MISSIONS / "tiny.toml")
    assert tiny.pad_layout == "base" and not tiny.has_layout()


def test_paper_model_takes_pads_and_a_step_when_given(tmp_path):
    path = _write(tmp_path, "pads = [[0, 20], [20, 0]]", "altitude_step_m = 3.0\n")
    path.write_text(path.read_text().replace('timing = "copter"', 'timing = "paper"'))
    scen = load_scenario(path)
    assert scen.pad_layout == "scenario" and scen.fleet.altitude_step == 3.0


def test_paper_plans_record_nothing_new():
    """A paper-timing plan's plan.json has no "layout" and no per-UAV "pad" / "cruise_altitude_m": as before."""
    scen = load_scenario(MISSIONS / "paper-43.toml")
    ids = list(scen.node_ids)
    parts = [tuple(ids[k::3]) for k in range(3)]
    plan = build_plan(scen, [(p, tuple(p[k % len(p)] for k in range(28))) for p in parts], seed=0, algorithm="hand")
    d = plan_to_dict(plan)
    assert "layout" not in d and not any({"pad", "cruise_altitude_m"} & set(u) for u in d["uavs"])


# --------------------------------------------------------------------------- the altitude step


def test_default_altitude_step_separates_a_fleet(tmp_path):
    scen = load_scenario(_write(tmp_path))
    assert scen.fleet.altitude_step_m is None and scen.fleet.altitude_step == DEFAULT_ALTITUDE_STEP_M == 5.0
    assert [scen.fleet.cruise_altitude_m(n) for n in (1, 2)] == [30.0, 35.0]
    stacked = load_scenario(_write(tmp_path, fleet="altitude_step_m = 0\n", name="stacked.toml"))
    assert stacked.fleet.altitude_step == 0.0 and stacked.fleet.cruise_altitude_m(2) == 30.0
    m = build_mission(build_plan(scen, CROSSING_ROUTES, seed=0, algorithm="hand"), scen, 2, "ardupilot")
    assert {it.z_m for it in m.items if it.command == mavlink.MAV_CMD_NAV_WAYPOINT} == {35.0}


# --------------------------------------------------------------------------- timing from the pad


def test_uav_problem_is_timed_from_its_pad_paper(tmp_path):
    """Paper model, pad 2 at (20, 0): the legs out and home are |site − pad| / v (by hand: 5.385 s each way)."""
    path = _write(tmp_path, "pads = [[0, 20], [20, 0]]")
    path.write_text(path.read_text().replace('timing = "copter"', 'timing = "paper"'))
    scen = load_scenario(path)
    prob = RouteProblem.from_scenario(scen, (1, 2), steps=4, uav_id=2)
    assert tuple(prob.pos_xy[0]) == (20.0, 0.0)
    dt = prob.timing.step_times(np.asarray([[0, 1, 2, 0]]))[0]
    out = math.hypot(200 - 20, 200 - 0) / 10.0  # pad 2 -> site 1
    home = math.hypot(-200 - 20, 400 - 0) / 10.0  # site 2 -> pad 2
    assert dt == pytest.approx([out, math.hypot(400, 200) / 10.0, home], abs=1e-9)
    base = RouteProblem.from_scenario(scen, (1, 2), steps=4)  # no UAV: the base
    assert base.timing.step_times(np.asarray([[0, 1, 2, 0]]))[0][0] == pytest.approx(math.hypot(200, 200) / 10.0)


def test_uav_problem_is_timed_from_its_pad_copter(tmp_path):
    """Copter model, UAV 2 at 35 m on pad (0, −5): the landing step is land(h, d, v) with d from the last site to the
    pad (docs/TIMING.md), and t_is0 the take-off plus the flight from the pad."""
    scen = load_scenario(_write(tmp_path))
    prob = RouteProblem.from_scenario(scen, (3, 4), steps=6, uav_id=2)
    dt = prob.timing.step_times(np.asarray([[0, 1, 2, 1, 2, 0]]))[0]
    d_home = math.hypot(200 - 0, 400 - (-5.0))  # site 4 -> pad 2
    assert dt[-1] == pytest.approx(COPTER.land_time(35.0, d_home, 10.0), abs=1e-9)
    d_out = math.hypot(-200 - 0, 200 + 5.0)
    v = COPTER.v_eff(10.0)
    min_turn = min(COPTER.turn_overhead(a, 10.0) for a in COPTER.turn_angles_deg) * COPTER.turn_split
    want = COPTER.takeoff_time(35.0) + COPTER.stop_overhead(10.0) / 2 + d_out / v + min_turn
    assert prob.t_is0[0] == pytest.approx(want, abs=1e-9)


def test_plan_simulate_and_evaluate_agree_with_pads(tmp_path):
    """The plan's figures, the evaluator's and the simulation's are the same with pads (and differ from the base's)."""
    scen = load_scenario(_write(tmp_path, "pads = [[0, 60], [60, 0]]"))
    plan = build_plan(scen, CROSSING_ROUTES, seed=0, algorithm="hand")
    sim = simulate(plan, scen, cycles=6)
    for u, us in zip(plan.uavs, sim.uavs):
        prob = RouteProblem.from_scenario(scen, u.nodes, steps=6, uav_id=u.id)
        ev = evaluate_path(prob, prob.path_from_route(u.route))
        assert us.flight_time_s == pytest.approx(u.flight_time_s, abs=1e-9) == ev.flight_time_s
        for nid, r in zip(u.nodes, ev.max_revisit_s):
            assert abs(sim.max_revisit_s[nid] - r) <= 1e-9
    at_base = build_plan(
        scen.replace(base=replace(scen.base, pads=((0.0, 0.0), (5.0, 0.0)))), CROSSING_ROUTES, seed=0, algorithm="x"
    )
    assert abs(at_base.uavs[0].flight_time_s - plan.uavs[0].flight_time_s) > 1.0


# --------------------------------------------------------------------------- plan.json


def test_plan_json_records_the_layout_and_each_pad(tmp_path):
    scen = load_scenario(_write(tmp_path))
    plan = build_plan(scen, CROSSING_ROUTES, seed=0, algorithm="hand")
    path = save_plan(plan, tmp_path / "plan.json")
    data = json.loads(path.read_text())
    assert data["layout"] == {"uavs": 2, "pads": "ring", "altitude_step_m": 5.0}
    u2 = data["uavs"][1]
    assert u2["cruise_altitude_m"] == 35.0
    assert u2["pad"]["north_m"] == pytest.approx(-5.0) and u2["pad"]["lat"] == degE7(scen.pad_geo(2)[0])
    again, scen2 = load_plan(path)
    assert again.uavs[1].flight_time_s == plan.uavs[1].flight_time_s and scen2.fleet.layout_size == 2
    # A plan written before pads (no "layout") is refused: its figures were timed from the base.
    del data["layout"]
    for u in data["uavs"]:
        del u["pad"], u["cruise_altitude_m"]
    path.write_text(json.dumps(data))
    with pytest.raises(PlanError, match="no key 'layout'.*plan again"):
        load_plan(path)


def test_a_replan_keeps_the_survivors_pads(tmp_path):
    """Load a 3-UAV plan, drop UAV 2: UAV 3 stays on its pad of the 3-ring (fleet.uavs is now 2)."""
    sites = SITES + SITES.replace("id = ", "id = 1").replace("y_m = ", "y_m = -")
    scen = load_scenario(_write(tmp_path, sites=sites))
    scen = scen.replace(fleet=replace(scen.fleet, uavs=3))
    plan = build_plan(
        scen, [((1, 2), (1, 2, 1, 2)), ((3, 4), (3, 4, 3, 4)), ((11, 12, 13, 14), (11, 12, 13, 14))], seed=0, algorithm="h"
    )
    p, s = load_plan(save_plan(plan, tmp_path / "plan.json"))
    assert s.fleet.uavs == 2 and s.fleet.layout_size == 3  # the file says 2 UAVs; the plan was laid out for 3
    survivors = s.replace(fleet=replace(s.fleet, uavs=2))
    assert survivors.pad_xy(3) == pytest.approx(default_pad_ring(3)[2])
    assert survivors.fleet.cruise_altitude_m(3) == 40.0


# --------------------------------------------------------------------------- missions


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
@pytest.mark.parametrize("swap, ret", [("sortie", "land"), ("continuous", "land"), ("sortie", "rtl")])
def test_missions_take_off_land_and_home_at_the_pad(tmp_path, firmware, swap, ret):
    scen = load_scenario(_write(tmp_path, "pads = [[0, 20], [30, -10]]"))
    plan = build_plan(scen, CROSSING_ROUTES, seed=0, algorithm="hand")
    cycles = 2 if swap == "continuous" else 1
    with pytest.warns(UserWarning) if ret == "rtl" else _nothing():
        m = build_mission(plan, scen, 2, firmware, swap=swap, cycles=cycles, ret=ret)
    lat, lon = (degE7(v) for v in scen.pad_geo(2))
    assert (lat, lon) != (scen.base.lat, scen.base.lon)
    assert m.home == (lat, lon, scen.base.alt_amsl_m)  # RTL returns to the vehicle's home: its pad
    ends = [it for it in m.items if it.command in (mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LAND)]
    assert ends and all((it.x_lat, it.y_lon) == (lat, lon) for it in ends)
    if ret == "rtl":
        assert m.items[-1].command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
    plan_file = json.loads(dumps_plan(m))
    assert plan_file["mission"]["plannedHomePosition"][:2] == [lat, lon]
    home_row = dumps_waypoints(m).splitlines()[1].split("\t")
    assert (float(home_row[8]), float(home_row[9])) == (lat, lon)
    m1 = build_mission(plan, scen, 1, firmware)
    assert m1.home[:2] == tuple(degE7(v) for v in scen.pad_geo(1)) != m.home[:2]


def test_export_manifest_records_each_pad(tmp_path):
    from uavplan.missions.formats import export_plan, read_manifest

    scen = load_scenario(_write(tmp_path))
    plan = build_plan(scen, CROSSING_ROUTES, seed=0, algorithm="hand")
    out = tmp_path / "out"
    export_plan(plan, scen, out, firmware="px4")
    man = read_manifest(out, "px4")
    assert [u["pad"]["north_m"] for u in man["uavs"]] == pytest.approx([5.0, -5.0])
    assert [u["cruise_altitude_m"] for u in man["uavs"]] == [30.0, 35.0]
    geo = json.loads((out / "fleet.geojson").read_text())
    pads = [f for f in geo["features"] if f["properties"]["kind"] == "pad"]
    assert [f["properties"]["uav"] for f in pads] == [1, 2]
    route2 = next(f for f in geo["features"] if f["properties"]["kind"] == "route" and f["properties"]["uav"] == 2)
    assert route2["geometry"]["coordinates"][0] == pads[1]["geometry"]["coordinates"]


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


# --------------------------------------------------------------------------- the conflict checks


def test_segment_crossings():
    a = np.array([[0.0, 0.0], [10.0, 10.0], [20.0, 0.0]])
    b = np.array([[0.0, 10.0], [10.0, 0.0]])
    assert segment_crossings(a, b).tolist() == [[True], [False]]
    touch = np.array([[5.0, 5.0], [5.0, 20.0]])  # starts on a's first leg
    assert segment_crossings(a, touch).tolist() == [[True], [False]]
    shared = np.array([[0.0, 0.0], [-5.0, 7.0]])  # only shares a's first point (one base)
    assert not segment_crossings(a, shared).any()


def test_crossing_routes_at_one_altitude_warn(tmp_path):
    # Pads 40 m apart, each on the side its UAV's first site is: the first crossing is 1 -> 2 with 3 -> 4 (and the
    # three repeats of each, and the legs home).
    scen = load_scenario(_write(tmp_path, "pads = [[20, 0], [-20, 0]]", "altitude_step_m = 0\n"))
    plan = build_plan(scen, CROSSING_ROUTES, seed=0, algorithm="hand")
    (c,) = route_crossings(plan, scenario=scen)
    assert c.uavs == (1, 2) and c.legs == (("site 1", "site 2"), ("site 3", "site 4")) and c.count >= 9
    (w,) = conflict_warnings(plan, scen)  # pads 40 m apart: no landing warning
    for words in ("UAV 1 and UAV 2", "30 m", "site 1 -> site 2", "site 3 -> site 4", "altitude_step_m", f"{c.count - 1} more"):
        assert words in w, (words, w)
    assert w in plan_safety_warnings(plan, scen)
    assert w in report_data(plan, scen)["warnings"]
    # The default 5 m step (or any step > 2 m) separates them: no warning.
    sep = load_scenario(_write(tmp_path, "pads = [[20, 0], [-20, 0]]", name="sep.toml"))
    assert route_crossings(build_plan(sep, CROSSING_ROUTES, seed=0, algorithm="hand"), sep) == []
    close = load_scenario(_write(tmp_path, "pads = [[20, 0], [-20, 0]]", "altitude_step_m = 2\n", name="close.toml"))
    assert len(route_crossings(build_plan(close, CROSSING_ROUTES, seed=0, algorithm="hand"), close)) == 1


MIRRORED = """
[[nodes]]
id = 1
x_m = 300.0
y_m = 100.0
period_s = 2000.0

[[nodes]]
id = 2
x_m = 300.0
y_m = 200.0
period_s = 2000.0

[[nodes]]
id = 3
x_m = 300.0
y_m = -100.0
period_s = 2000.0

[[nodes]]
id = 4
x_m = 300.0
y_m = -200.0
period_s = 2000.0
"""


def test_close_landings_warn(tmp_path):
    """Mirrored routes from pads 6 m apart: the two UAVs land at the same moment every cycle."""
    scen = load_scenario(_write(tmp_path, "pads = [[0, 3], [0, -3]]", sites=MIRRORED))
    plan = build_plan(scen, CROSSING_ROUTES, seed=0, algorithm="hand")
    assert route_crossings(plan, scen) == []
    (lc,) = landing_clashes(plan, scen)
    S = plan.uavs[0].flight_time_s
    assert lc.uavs == (1, 2) and lc.pad_distance_m == pytest.approx(6.0) and lc.cycles == (1, 1)
    assert lc.times_s[0] == pytest.approx(S) and 0 < lc.times_s[1] - lc.times_s[0] < 30  # UAV 2 is 5 m higher: later
    (w,) = conflict_warnings(plan, scen)
    for words in ("UAV 1 and UAV 2 land on pads 6.0 m apart", f"UAV 1 at {S:.1f} s (cycle 1)", "[base] pads", "30 s"):
        assert words in w, (words, w)
    far = load_scenario(_write(tmp_path, "pads = [[0, 10], [0, -10]]", sites=MIRRORED, name="far.toml"))
    assert landing_clashes(build_plan(far, CROSSING_ROUTES, seed=0, algorithm="hand"), far) == []


def test_cli_plan_and_report_print_the_conflict_warnings(tmp_path, capsys):
    from uavplan.cli import main

    path = _write(tmp_path, "pads = [[0, 3], [0, -3]]", sites=MIRRORED)
    plan = build_plan(load_scenario(path), CROSSING_ROUTES, seed=0, algorithm="hand")
    ppath = save_plan(plan, tmp_path / "plan.json")
    capsys.readouterr()
    assert main(["report", str(ppath), "-q"]) == 0
    err = capsys.readouterr().err
    assert "warning: UAV 1 and UAV 2 land on pads 6.0 m apart" in err
