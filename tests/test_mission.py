"""Mission builder: item sequences per firmware and swap leg, options, limits, route fidelity."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink import mavutil

from uavplan.errors import MissionError
from uavplan.missions.items import (
    MISSION_LIMITS,
    Mission,
    build_mission,
    build_missions,
    cruise_altitude_m,
    mission_notes,
    same_items,
)
from uavplan.planning.plan import build_plan
from uavplan.model.scenario import scenario_from_dict

from tests.helpers import mission_of_commands


M = mavutil.mavlink
TOL_DEG = 1e-7


def commands(m: Mission) -> list[int]:
    return [it.command for it in m.items]


def assert_waypoints_match_route(mission: Mission, plan, scen, cycles: int = 1) -> None:
    """Every NAV_WAYPOINT equals the route's node, step for step, for every cycle (1e-7 deg)."""
    route = plan.uav(mission.uav_id).route
    wps = [it for it in mission.items if it.command == M.MAV_CMD_NAV_WAYPOINT]
    assert len(wps) == cycles * len(route)
    for k, it in enumerate(wps):
        node = scen.node(route[k % len(route)])
        assert abs(it.x_lat - node.lat) <= TOL_DEG
        assert abs(it.y_lon - node.lon) <= TOL_DEG


def test_px4_sortie_sequence(tiny_scenario, tiny_plan):
    """PX4 sortie: speed, take-off at the base, one waypoint per route step, LAND at the base; no home."""
    m = build_mission(tiny_plan, tiny_scenario, 1, "px4")
    assert commands(m) == [
        M.MAV_CMD_DO_CHANGE_SPEED,
        M.MAV_CMD_NAV_TAKEOFF,
        *[M.MAV_CMD_NAV_WAYPOINT] * 4,
        M.MAV_CMD_NAV_LAND,
    ]
    assert len(m.wire_items()) == len(m.items)  # PX4: no home slot on the wire
    speed, to, *_, land = m.items
    assert (speed.frame, speed.param1, speed.param2, speed.param3) == (M.MAV_FRAME_MISSION, 1.0, 10.0, -1.0)
    assert (to.x_lat, to.y_lon, to.z_m) == (tiny_scenario.base.lat, tiny_scenario.base.lon, 30.0)
    assert (land.x_lat, land.y_lon, land.z_m) == (tiny_scenario.base.lat, tiny_scenario.base.lon, 0.0)
    assert m.params == ()
    assert [it.seq for it in m.items] == list(range(len(m.items)))
    assert_waypoints_match_route(m, tiny_plan, tiny_scenario)


def test_ardupilot_sortie_has_home_on_the_wire(tiny_scenario, tiny_plan):
    """ArduPilot: the same items, with home (the base, AMSL) at wire seq 0."""
    m = build_mission(tiny_plan, tiny_scenario, 1, "ardupilot")
    wire = m.wire_items()
    assert len(wire) == len(m.items) + 1
    home = wire[0]
    assert (home.command, home.x_lat, home.y_lon, home.z_m) == (
        M.MAV_CMD_NAV_WAYPOINT,
        tiny_scenario.base.lat,
        tiny_scenario.base.lon,
        584.0,
    )
    assert [it.command for it in wire[1:]] == commands(m)
    assert Mission.from_wire(wire, "ardupilot").items == m.items


def test_frames_per_item_kind(tiny_scenario, tiny_plan):
    """Navigation items use the relative-altitude frame; DO_*, NAV_DELAY and RTL use MAV_FRAME_MISSION."""
    for fw in ("px4", "ardupilot"):
        for kw in ({}, {"ret": "rtl"}, {"swap": "continuous", "cycles": 3}):
            m = build_mission(tiny_plan, tiny_scenario, 1, fw, **kw)
            for it in m.items:
                if it.command in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND):
                    assert it.frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT
                else:
                    assert it.command in (M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_NAV_DELAY, M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
                    assert it.frame == M.MAV_FRAME_MISSION


def test_return_rtl_ends_with_rtl(tiny_scenario, tiny_plan):
    """--return rtl replaces the final LAND with NAV_RETURN_TO_LAUNCH."""
    m = build_mission(tiny_plan, tiny_scenario, 1, "px4", ret="rtl")
    assert m.items[-1].command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH
    assert M.MAV_CMD_NAV_LAND not in commands(m)


def test_ardupilot_continuous_sequence_and_params(tiny_scenario, tiny_plan):
    """ArduPilot continuous: LAND -> NAV_DELAY swap_s -> TAKEOFF between cycles; MIS_OPTIONS=4, DISARM_DELAY=0."""
    m = build_mission(tiny_plan, tiny_scenario, 1, "ardupilot", swap="continuous", cycles=3)
    wp = [M.MAV_CMD_NAV_WAYPOINT] * 4
    cyc = [M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_DELAY, M.MAV_CMD_NAV_TAKEOFF]
    assert commands(m) == [M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_NAV_TAKEOFF, *wp, *cyc, *wp, *cyc, *wp, M.MAV_CMD_NAV_LAND]
    delays = [it for it in m.items if it.command == M.MAV_CMD_NAV_DELAY]
    assert [d.param1 for d in delays] == [30.0, 30.0]
    assert dict(m.params) == {"MIS_OPTIONS": 4.0, "DISARM_DELAY": 0.0}
    notes = " ".join(mission_notes(m, swap="continuous"))
    assert "MIS_OPTIONS=4" in notes and "DISARM_DELAY=0" in notes
    assert_waypoints_match_route(m, tiny_plan, tiny_scenario, cycles=3)


def test_px4_continuous_has_a_single_takeoff(tiny_scenario, tiny_plan):
    """PX4 continuous: LAND -> NAV_DELAY (frame 2) -> LAND -> next waypoint (the sequence PX4 1.16 flies);
    exactly one NAV_TAKEOFF, the first positional item."""
    m = build_mission(tiny_plan, tiny_scenario, 1, "px4", swap="continuous", cycles=3)
    wp = [M.MAV_CMD_NAV_WAYPOINT] * 4
    cyc = [M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_DELAY, M.MAV_CMD_NAV_LAND]
    assert commands(m) == [M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_NAV_TAKEOFF, *wp, *cyc, *wp, *cyc, *wp, M.MAV_CMD_NAV_LAND]
    assert commands(m).count(M.MAV_CMD_NAV_TAKEOFF) == 1
    first_pos = next(it for it in m.items if it.frame != M.MAV_FRAME_MISSION)
    assert first_pos.command == M.MAV_CMD_NAV_TAKEOFF
    assert all(it.frame == M.MAV_FRAME_MISSION for it in m.items if it.command == M.MAV_CMD_NAV_DELAY)
    assert m.params == ()
    assert_waypoints_match_route(m, tiny_plan, tiny_scenario, cycles=3)


def test_ardupilot_zero_swap_time_gets_no_delay(tiny_scenario, tiny_plan):
    """ArduPilot reads NAV_DELAY 0 s as a time-of-day wait, so a zero swap time gets no delay item."""
    from dataclasses import replace

    scen = tiny_scenario.replace(fleet=replace(tiny_scenario.fleet, swap_s=0.0))
    m = build_mission(tiny_plan, scen, 1, "ardupilot", swap="continuous", cycles=2)
    assert M.MAV_CMD_NAV_DELAY not in commands(m)
    assert commands(m).count(M.MAV_CMD_NAV_TAKEOFF) == 2


def two_uav_plan():
    scen = _scenario([(300, 0), (0, 400), (-300, 0), (0, -400)], [500, 500, 500, 500], 2, 4)
    return build_plan(scen, [((1, 2), (1, 2)), ((3, 4), (3, 4))], seed=0, algorithm="manual"), scen


def test_altitude_step_separates_uavs():
    """UAV n cruises at altitude_m + (n-1)*step on every take-off and waypoint; default step from the scenario."""
    plan, scen = two_uav_plan()
    ms = build_missions(plan, scen, "px4")
    assert [m.uav_id for m in ms] == [1, 2]
    for m, want in zip(ms, (25.0, 30.0)):
        assert cruise_altitude_m(scen, m.uav_id) == want
        for it in m.items:
            if it.command in (M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_WAYPOINT):
                assert it.z_m == want
        assert_waypoints_match_route(m, plan, scen)
    with pytest.warns(UserWarning, match="altitude step 20 m differs from the scenario's 5 m"):
        m2 = build_mission(plan, scen, 2, "ardupilot", altitude_step_m=20.0)
    assert {it.z_m for it in m2.items if it.command == M.MAV_CMD_NAV_WAYPOINT} == {45.0}


def test_return_follows_the_timing_model_and_a_mismatch_warns():
    """Without --return the mission ends as the copter model times it (RTL here); LAND against an RTL model warns."""
    from uavplan.model.timing import timing_from_config

    plan, scen = two_uav_plan()
    rtl = scen.replace(timing=timing_from_config("copter", {"return": "rtl"}, "t"))
    m = build_mission(plan, rtl, 1, "px4")
    assert m.items[-1].command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH
    with pytest.warns(UserWarning, match="returns with LAND but the timing model assumes RTL"):
        m = build_mission(plan, rtl, 1, "px4", ret="land")
    assert m.items[-1].command == M.MAV_CMD_NAV_LAND
    assert build_mission(plan, scen, 1, "px4").items[-1].command == M.MAV_CMD_NAV_LAND


def test_speed_radius_and_hold_options(tiny_scenario, tiny_plan):
    """speed_mps sets DO_CHANGE_SPEED; hold_s and acceptance radius go to every waypoint's param1/param2."""
    m = build_mission(tiny_plan, tiny_scenario, 1, "ardupilot", speed_mps=6.0, hold_s=3.0, acceptance_radius_m=4.0)
    assert m.items[0].param2 == 6.0
    wps = [it for it in m.items if it.command == M.MAV_CMD_NAV_WAYPOINT]
    assert {(it.param1, it.param2) for it in wps} == {(3.0, 4.0)}


def test_px4_yaw_is_nan_ardupilot_zero(tiny_scenario, tiny_plan):
    """Positional items leave yaw to the vehicle: NaN on PX4 (0 would mean north), 0 on ArduPilot (ignored)."""
    px4 = build_mission(tiny_plan, tiny_scenario, 1, "px4")
    ap = build_mission(tiny_plan, tiny_scenario, 1, "ardupilot")
    assert all(math.isnan(it.param4) for it in px4.items if it.frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    assert all(it.param4 == 0.0 for it in ap.items)
    assert same_items(px4.items, build_mission(tiny_plan, tiny_scenario, 1, "px4").items)


@pytest.mark.parametrize(
    "kw, text",
    [
        ({"swap": "forever"}, "swap must be one of"),
        ({"ret": "hover"}, "return must be one of"),
        ({"cycles": 0, "swap": "continuous"}, "cycles must be an integer >= 1"),
        ({"cycles": 2}, "cycles must be 1"),
        ({"acceptance_radius_m": 0.0}, "acceptance_radius_m must be > 0"),
        ({"hold_s": -1.0}, "hold_s must be >= 0"),
        ({"speed_mps": float("nan")}, "speed_mps must be > 0"),
        ({"altitude_step_m": -5.0}, "altitude_step_m must be >= 0"),
    ],
)
def test_bad_options_raise_mission_error(tiny_scenario, tiny_plan, kw, text):
    """Every bad option is a MissionError naming the option and the value."""
    with pytest.raises(MissionError, match=text):
        build_mission(tiny_plan, tiny_scenario, 1, "px4", **kw)


def test_unknown_uav_and_firmware(tiny_scenario, tiny_plan):
    """An unknown UAV id or firmware is a MissionError, not a crash."""
    with pytest.raises(MissionError, match="no UAV 7"):
        build_mission(tiny_plan, tiny_scenario, 7, "px4")
    with pytest.raises(MissionError, match="firmware must be one of"):
        build_mission(tiny_plan, tiny_scenario, 1, "inav")


def test_too_long_mission_is_refused_with_the_numbers(tiny_scenario, tiny_plan):
    """A mission over the firmware's limit is refused, naming its item count and the limit."""
    # ArduPilot: 2 + 4 + (cycles-1)*7 + 1 items + home; 94 cycles -> 659 > 650
    with pytest.raises(MissionError, match=r"has 659 items including home at seq 0, more than the 650"):
        build_mission(tiny_plan, tiny_scenario, 1, "ardupilot", swap="continuous", cycles=94)
    ok = build_mission(tiny_plan, tiny_scenario, 1, "ardupilot", swap="continuous", cycles=92)
    assert len(ok.wire_items()) <= MISSION_LIMITS["ardupilot"]
    # PX4: 2 + 4 + (cycles-1)*7 + 1 items (LAND, NAV_DELAY, LAND, 4 waypoints per swap); 72 cycles -> 504 > 500
    with pytest.raises(MissionError, match=r"has 504 items, more than the 500"):
        build_mission(tiny_plan, tiny_scenario, 1, "px4", swap="continuous", cycles=72)
    big = build_mission(tiny_plan, tiny_scenario, 1, "px4", swap="continuous", cycles=72, max_items=1000)
    assert len(big.items) == 504


# --------------------------------------------------------------------------- property


def _scenario(points, periods, uavs: int, steps: int):
    return scenario_from_dict(
        {
            "name": "prop",
            "base": {"lat": 47.397742, "lon": 8.545594, "alt_amsl_m": 488.0},
            "fleet": {"uavs": uavs, "speed_mps": 8.0, "swap_s": 20.0, "steps": steps, "altitude_m": 25.0, "altitude_step_m": 5.0},
            "nodes": [{"id": i + 1, "x_m": x, "y_m": y, "period_s": T} for i, ((x, y), T) in enumerate(zip(points, periods))],
        }
    )


@st.composite
def plans(draw):
    n = draw(st.integers(1, 5))
    coords = st.floats(-2000, 2000, allow_nan=False).filter(lambda v: abs(v) > 5)
    pts = draw(st.lists(st.tuples(coords, coords), min_size=n, max_size=n, unique=True))
    periods = [draw(st.floats(2000, 20000)) for _ in range(n)]  # every node servable
    extra = draw(st.integers(0, 3))
    # a valid route: every node once in a random order, then extra steps, no neighbours equal
    order = draw(st.permutations(list(range(1, n + 1))))
    route = list(order)
    for _ in range(extra):
        choices = [i for i in range(1, n + 1) if i != route[-1]]
        if not choices:
            break
        route.append(draw(st.sampled_from(choices)))
    scen = _scenario(pts, periods, 1, len(route) + 2)
    plan = build_plan(scen, [(tuple(range(1, n + 1)), tuple(route))], seed=0, algorithm="manual")
    return plan, scen


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(plans(), st.sampled_from(["px4", "ardupilot"]), st.sampled_from(["sortie", "continuous"]), st.integers(1, 3))
def test_property_every_waypoint_matches_the_route(pc, firmware, swap, cycles):
    """Property: every NAV_WAYPOINT of every mission is the route's node, step for step, within 1e-7 deg."""
    plan, scen = pc
    cycles = cycles if swap == "continuous" else 1
    for m in build_missions(plan, scen, firmware, swap=swap, cycles=cycles):
        assert_waypoints_match_route(m, plan, scen, cycles=cycles)
        takeoffs = commands(m).count(M.MAV_CMD_NAV_TAKEOFF)
        assert takeoffs == (cycles if firmware == "ardupilot" else 1)


def test_check_mission_refuses_what_px4_refuses(tiny_scenario, tiny_plan):
    """check_mission: a PX4 DO_* item outside frame 2, or a second NAV_TAKEOFF, is a MissionError."""
    from dataclasses import replace

    from uavplan.missions.items import check_mission

    m = build_mission(tiny_plan, tiny_scenario, 1, "px4", swap="continuous", cycles=2)
    check_mission(m)
    items = list(m.items)
    items[0] = replace(items[0], frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    with pytest.raises(MissionError, match="accepts only MAV_FRAME_MISSION"):
        check_mission(replace(m, items=tuple(items)))
    ap = build_mission(tiny_plan, tiny_scenario, 1, "ardupilot", swap="continuous", cycles=2)
    as_px4 = replace(ap, firmware="px4", params=())
    with pytest.raises(MissionError, match="NAV_TAKEOFF after the first positional item"):
        check_mission(as_px4)
    check_mission(ap)  # ArduPilot takes off again after each landing


def test_fractional_hold_warns_on_ardupilot(tiny_scenario, tiny_plan):
    """A fractional hold time warns for ArduPilot (it keeps whole seconds), not for PX4."""
    import warnings

    with pytest.warns(UserWarning, match="keeps whole seconds"):
        build_mission(tiny_plan, tiny_scenario, 1, "ardupilot", hold_s=2.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        build_mission(tiny_plan, tiny_scenario, 1, "px4", hold_s=2.5)


_mav = mavutil.mavlink
T, W, L, D = (_mav.MAV_CMD_NAV_TAKEOFF, _mav.MAV_CMD_NAV_WAYPOINT, _mav.MAV_CMD_NAV_LAND, _mav.MAV_CMD_NAV_DELAY)


@pytest.mark.parametrize(
    "firmware, commands, want",
    [
        ("ardupilot", [T, W, L, D, T, W, L], {"MIS_OPTIONS": 4, "DISARM_DELAY": 0}),
        ("ardupilot", [T, W, L, T, W, L], {"MIS_OPTIONS": 4, "DISARM_DELAY": 0}),
        ("ardupilot", [T, W, L], {}),
        ("ardupilot", [T, W, L, D, W, L], {}),
        ("px4", [T, W, L, D, W, L], {}),
    ],
)
def test_required_params_detects_ardupilot_land_takeoff(firmware, commands, want):
    """required_params asks for MIS_OPTIONS 4 and DISARM_DELAY 0 exactly when an ArduPilot LAND (DELAY) TAKEOFF occurs."""
    from uavplan.missions.items import required_params

    assert required_params(mission_of_commands(firmware, commands)) == want
