"""uavplan calibrate: a synthetic .tlog written with pymavlink from the copter model with known
parameters and noise; the fit must recover them, and the CLI must write a loadable [timing] table."""

from __future__ import annotations

import math
import struct
import tomllib
from dataclasses import replace

import numpy as np
import pytest

from uavplan.ops.calibrate import (
    CalibrationError,
    calibrate_tlog,
    fit_timing,
    mission_segments,
    read_tlog,
)
from uavplan.cli import main
from uavplan.model.geo import LocalPlane
from uavplan.link._mav import mavutil
from uavplan.model.timing import COPTER, PX4, timing_from_config

mav = mavutil.mavlink
HOME = (-35.363261, 149.165230)
LOG_T0 = 1_700_000_000.0
SPEEDUP = 10.0  # the log's wall clock runs 10x slower than the vehicle's boot clock (SITL -S --speedup 10)


def true_model(prior=COPTER):
    """The "real vehicle": the prior with other constants and overheads (what the fit must find)."""
    return replace(
        prior,
        takeoff_const_s=3.4,
        land_const_s=5.1,
        turn_overhead_s=tuple(tuple(round(a * 1.25 + 0.2, 3) for a in row) for row in prior.turn_overhead_s),
        stop_overhead_s=tuple(round(a * 0.9, 3) for a in prior.stop_overhead_s),
    )


def route_xy(turns=(45, 90, 0, 135, 180, 90, 45, 135, 0, 180, 45, 90, 135), start=(150.0, 80.0)):
    """Waypoints whose headings change by exactly the given angles (alternating left/right)."""
    pts = [np.array(start)]
    heading = 0.3
    lengths = [120, 160, 90, 200, 140, 110, 180, 130, 150, 100, 170, 120, 140, 160]
    pts.append(pts[-1] + lengths[0] * np.array([math.cos(heading), math.sin(heading)]))
    for k, t in enumerate(turns):
        heading += math.radians(t) * (1 if k % 2 == 0 else -1)
        pts.append(pts[-1] + lengths[(k + 1) % len(lengths)] * np.array([math.cos(heading), math.sin(heading)]))
    return np.array(pts)


def build_mission(wps_ll, alt, speed, cycles, ret="land", swap_s=20.0, home=HOME):
    """ArduPilot-style continuous mission: home, DO_CHANGE_SPEED, TAKEOFF, WPs, LAND, NAV_DELAY, TAKEOFF …"""
    items = [(mav.MAV_CMD_NAV_WAYPOINT, home[0], home[1], 0.0, 0.0, 0.0)]
    items.append((mav.MAV_CMD_DO_CHANGE_SPEED, 0, 0, 0, 1.0, speed))
    items.append((mav.MAV_CMD_NAV_TAKEOFF, home[0], home[1], alt, 0.0, 0.0))
    for c in range(cycles):
        for lat, lon in wps_ll:
            items.append((mav.MAV_CMD_NAV_WAYPOINT, lat, lon, alt, 0.0, 2.0))
        if c == cycles - 1:
            if ret == "rtl":
                items.append((mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0))
            else:
                items.append((mav.MAV_CMD_NAV_LAND, home[0], home[1], 0.0, 0.0, 0.0))
            break
        items.append((mav.MAV_CMD_NAV_LAND, home[0], home[1], 0.0, 0.0, 0.0))
        items.append((mav.MAV_CMD_NAV_DELAY, 0, 0, 0, swap_s, 0.0))
        items.append((mav.MAV_CMD_NAV_TAKEOFF, home[0], home[1], alt, 0.0, 0.0))
    return items


def flown_events(model, xy, alt, speed, cycles, swap_s, rng, noise_s):
    """(boot time, seq) of each nav item's completion, timed by the model's own step_times."""
    pos = np.vstack([[0.0, 0.0], xy])
    n = len(xy)
    bt = model.bind(pos, speed, alt)
    dt = bt.step_times(np.array([[0, *range(1, n + 1), 0]]))[0]
    t = 30.0  # mission start (arming) on the boot clock
    events = []
    seq = 2  # the first TAKEOFF
    for c in range(cycles):
        takeoff = model.takeoff_time(alt)
        t += takeoff
        events.append((t, seq))  # TAKEOFF reached
        seq += 1
        # The leg after a TAKEOFF item: d/v_eff + a_ss/2 + the first waypoint's overhead. (dt[0],
        # the model's first step, is PX4's after-swap leg under the px4 preset.)
        t += dt[0] - bt.first_s[1] + float(np.hypot(*xy[0])) / model.v_eff(speed) + model.stop_overhead(speed) / 2
        events.append((t, seq))
        for k in range(1, n):
            seq += 1
            t += dt[k]
            events.append((t, seq))
        seq += 1
        t += dt[-1]
        events.append((t, seq))  # LAND / RTL complete
        if c < cycles - 1:
            seq += 1
            t += swap_s + 0.003
            events.append((t, seq))  # NAV_DELAY done
            seq += 1
    return [(tt + rng.normal(0, noise_s), s) for tt, s in events]


def write_tlog(path, items, events, repeat_reached=False, gcs_commands=()):
    """A .tlog as a GCS records it: timestamped MAVLink 2 packets written through pymavlink.
    ``gcs_commands``: boot times at which the ground station sent a COMMAND_LONG (DO_SET_MODE)."""
    path.touch()  # mavlink_connection opens an existing file as a log
    out = mavutil.mavlink_connection(str(path), write=True)
    m = out.mav
    stream = []
    for t in gcs_commands:
        stream.append((t, 255, m.command_long_encode(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 4, 4, 0, 0, 0, 0)))

    def put(boot_s, msg, src):
        stream.append((boot_s, src, msg))

    put(0.5, m.mission_count_encode(1, 1, len(items), 0), 255)
    for seq, (cmd, x, y, z, p1, p2) in enumerate(items):
        put(0.2 + 0.01 * seq, None, 1)  # placeholder keeps order; request not needed for the reader
        put(
            0.6 + 0.01 * seq,
            m.mission_item_int_encode(
                1,
                1,
                seq,
                mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                cmd,
                0,
                1,
                p1,
                p2,
                0,
                0,
                int(round(x * 1e7)),
                int(round(y * 1e7)),
                z,
                0,
            ),
            255,
        )
    end = max((t for t, _ in events), default=0.0) + 10
    for k in range(int(end)):
        put(float(k), m.system_time_encode(int((LOG_T0 + k / SPEEDUP) * 1e6), int(k * 1000)), 1)
        put(k + 0.5, m.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0), 1)
    for i, (t, seq) in enumerate(events):
        put(t, m.mission_item_reached_encode(seq), 1)
        # PX4 repeats the last item reached about once a second, until the next one.
        if repeat_reached and all(not (t <= t2 <= t + 1.0) for t2, _ in events[i + 1 :]):
            put(t + 1.0, m.mission_item_reached_encode(seq), 1)
    stream.sort(key=lambda e: e[0])
    for boot_s, src, msg in stream:
        if msg is None:
            continue
        m.srcSystem = src
        buf = msg.pack(m)
        out.write(struct.pack(">Q", int(round((LOG_T0 + boot_s / SPEEDUP) * 1e6))) + buf)
    out.close()


def synthetic_flight(tmp_path, model, speed=7.0, alt=30.0, cycles=3, ret="land", noise_s=0.05, seed=1, **kw):
    plane = LocalPlane(*HOME)
    xy = route_xy()
    lat, lon = plane.to_geo(xy[:, 0], xy[:, 1])
    items = build_mission(list(zip(lat, lon)), alt, speed, cycles, ret=ret)
    events = flown_events(model, xy, alt, speed, cycles, 20.0, np.random.default_rng(seed), noise_s)
    path = tmp_path / "flight.tlog"
    write_tlog(path, items, events, **kw)
    return path, items, events


@pytest.mark.parametrize("speed", [7.0, 8.0])
def test_fit_recovers_the_known_parameters_from_a_synthetic_tlog(tmp_path, speed):
    """From a log generated with known constants and overheads (+0.05 s noise) the fit recovers them."""
    truth = true_model()
    path, _, _ = synthetic_flight(tmp_path, truth, speed=speed)
    res = calibrate_tlog(path, prior=COPTER)
    m = res.model
    assert m.takeoff_const_s == pytest.approx(truth.takeoff_const_s, abs=0.15)
    assert m.land_const_s == pytest.approx(truth.land_const_s, abs=0.25)
    assert m.stop_overhead(speed) == pytest.approx(truth.stop_overhead(speed), abs=0.25)
    for theta in (0, 45, 90, 135, 180):
        assert float(m.turn_overhead(theta, speed)) == pytest.approx(float(truth.turn_overhead(theta, speed)), abs=0.3), theta
    assert np.sqrt(np.mean(res.residuals_s**2)) < 0.1
    # The prior (the defaults) is measurably worse on this vehicle.
    assert np.sqrt(np.mean(res.prior_residuals_s**2)) > 3 * np.sqrt(np.mean(res.residuals_s**2))
    assert m.flight_measured and "flight.tlog" in m.source


def test_reader_uses_the_boot_clock_and_drops_repeated_reached_messages(tmp_path):
    """Event times come from time_boot_ms (not the 10x slower log clock); PX4-style repeats are dropped."""
    path, items, events = synthetic_flight(tmp_path, COPTER, noise_s=0.0, repeat_reached=True)
    log = read_tlog(path)
    assert log.clock == "time_boot_ms"
    assert len(log.items) == len(items)
    assert [s for _, s in log.events] == [s for _, s in events]
    np.testing.assert_allclose([t for t, _ in log.events], [t for t, _ in events], atol=2e-5)
    segs, home = mission_segments(log)
    assert home == pytest.approx(HOME)
    kinds = [s.kind for s in segs]
    assert kinds.count("takeoff") == 2 and kinds.count("land") == 3
    # Turn angles are the ones the route was built with.
    turns = sorted({round(s.end) for s in segs if s.kind == "leg" and s.end != "stop"})
    assert {0, 45, 90, 135, 180} <= set(turns)


def test_noise_free_log_is_reproduced_exactly_by_the_fitted_model(tmp_path):
    """Without noise the fitted model predicts every flown segment to the millisecond."""
    truth = true_model()
    path, _, _ = synthetic_flight(tmp_path, truth, noise_s=0.0)
    res = calibrate_tlog(path)
    assert np.abs(res.residuals_s).max() < 0.01


def test_rtl_mission_fits_the_rtl_constant_and_sets_return(tmp_path):
    """A mission ending in NAV_RETURN_TO_LAUNCH fits rtl_const_s and writes return = 'rtl'.

    Flown at RTL's own speed (10 m/s), so a_ss at that speed is fitted too and the constant is separable.
    """
    truth = replace(true_model(), return_mode="rtl", rtl_const_s=5.5)
    path, _, _ = synthetic_flight(tmp_path, truth, speed=10.0, cycles=1, ret="rtl", noise_s=0.02)
    res = calibrate_tlog(path)
    assert res.model.return_mode == "rtl"
    assert res.fitted["rtl_const_s"] == pytest.approx(5.5, abs=0.4)
    assert abs(res.residuals_s[-1]) < 0.2 and res.segments[-1].kind == "rtl"
    assert "takeoff_const_s" in res.unexercised  # the single take-off has no measured start


def test_cli_writes_a_timing_table_the_scenario_loader_accepts(tmp_path, capsys):
    """calibrate -o writes a [timing] table; timing_from_config accepts it and gives the fitted model."""
    truth = true_model(PX4)
    path, _, _ = synthetic_flight(tmp_path, truth, speed=5.0)
    out = tmp_path / "timing.toml"
    assert main(["calibrate", str(path), "-o", str(out), "--prior", "px4"]) == 0
    text = capsys.readouterr().out
    assert "residual rms" in text and "takeoff_const_s" in text
    table = tomllib.loads(out.read_text())["timing"]
    model = timing_from_config("px4", table, str(out))
    assert model.takeoff_const_s == pytest.approx(3.4, abs=0.15)
    assert model.flight_measured is True
    assert model.stop_overhead(5.0) == pytest.approx(truth.stop_overhead(5.0), abs=0.25)


def test_cli_refuses_a_log_without_a_mission(tmp_path, capsys):
    """A log without a mission transfer is bad input (exit 2) with a message naming the file."""
    path = tmp_path / "empty.tlog"
    path.touch()
    out = mavutil.mavlink_connection(str(path), write=True)
    m = out.mav
    m.srcSystem = 1
    for k in range(3):
        out.write(struct.pack(">Q", int((LOG_T0 + k) * 1e6)) + m.heartbeat_encode(2, 3, 0, 0, 0).pack(m))
    out.close()
    assert main(["calibrate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "empty.tlog" in err and "no complete mission transfer" in err
    assert main(["calibrate", str(tmp_path / "missing.tlog")]) == 2


def test_fit_needs_segments():
    """Fitting nothing is an error, not a silent prior."""
    with pytest.raises(CalibrationError, match="no timed segments"):
        fit_timing([])


# --------------------------------------------------------------------------- exporter <-> model


def _scenario(timing="copter", speed=8.0, alt=30.0):
    from uavplan.model.scenario import scenario_from_dict

    nodes = [(1, 250.0, 120.0), (2, 420.0, -60.0), (3, 640.0, 80.0), (4, 300.0, -300.0)]
    return scenario_from_dict(
        {
            "base": {"lat": HOME[0], "lon": HOME[1]},
            "fleet": {"uavs": 1, "speed_mps": speed, "swap_s": 20.0, "steps": 7, "altitude_m": alt, "timing": timing},
            "nodes": [{"id": i, "x_m": x, "y_m": y, "period_s": 2000} for i, x, y in nodes],
        }
    )


def flown_events_from_items(items, dt, takeoff_s, px4, after_takeoff_s, t0=30.0):
    """Completion times of an exported mission's items when the flight takes the model's times.

    ``dt`` is the model's step times of one cycle; its first step is the leg from the ground after
    the swap (ArduPilot: TAKEOFF + leg; PX4: the after-swap climb-and-fly). ``after_takeoff_s``
    is the leg after a TAKEOFF item (the mission's first, on PX4)."""
    t, events, k, last = t0, [], 0, None
    for it in items:
        c = it.command
        if c == mav.MAV_CMD_NAV_TAKEOFF:
            t += takeoff_s
        elif c == mav.MAV_CMD_NAV_WAYPOINT and not (not px4 and it.seq == 0):
            t += (after_takeoff_s if last == mav.MAV_CMD_NAV_TAKEOFF else dt[0]) if k == 0 else dt[k]
            k += 1
        elif c == mav.MAV_CMD_NAV_LAND and last == mav.MAV_CMD_NAV_DELAY:
            pass  # PX4's second LAND after the swap, already on the ground: completes at once
        elif c in (mav.MAV_CMD_NAV_LAND, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH):
            t += dt[-1]
            k = 0
            if px4 and c == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                last = c
                continue  # PX4 sends no MISSION_ITEM_REACHED for RTL
        elif c == mav.MAV_CMD_NAV_DELAY:
            t += it.param1
        else:
            continue
        last = c
        events.append((t, it.seq))
    return events


@pytest.mark.parametrize("firmware,timing", [("ardupilot", "copter"), ("px4", "px4")])
def test_exported_continuous_mission_is_timed_by_the_model_segment_for_segment(tmp_path, firmware, timing):
    """An exported continuous mission flown at the model's times is predicted by the model to 1 ms, segment by segment.

    The exporter's DO_CHANGE_SPEED, take-off altitude and LAND at the base are what the model assumes,
    and calibrate reads the exporter's mission the way step_times times the planned path.
    """
    from uavplan.model.evaluate import RouteProblem
    from uavplan.missions.items import build_mission
    from uavplan.planning.plan import build_plan

    scen = _scenario(timing)
    route = (1, 2, 3, 2, 4)  # node 3 is a reversal (2 -> 3 -> 2)
    plan = build_plan(scen, [((1, 2, 3, 4), route)], seed=0, algorithm="test")
    mission = build_mission(plan, scen, 1, firmware, swap="continuous", cycles=3)
    wire = mission.wire_items()
    speeds = [it.param2 for it in wire if it.command == mav.MAV_CMD_DO_CHANGE_SPEED]
    assert speeds == [scen.fleet.speed_mps]
    assert {it.z_m for it in wire if it.command == mav.MAV_CMD_NAV_TAKEOFF} == {scen.fleet.altitude_m}
    lands = [it for it in wire if it.command == mav.MAV_CMD_NAV_LAND]
    assert all((it.x_lat, it.y_lon) == pytest.approx(HOME, abs=1e-6) for it in lands)

    problem = RouteProblem.from_scenario(scen)
    path = problem.path_from_route(route)
    dt = problem.timing.step_times(path[None, :])[0]
    assert plan.uavs[0].flight_time_s == pytest.approx(dt.sum())
    takeoff_s = scen.timing.takeoff_time(scen.fleet.altitude_m)
    plain = replace(scen, timing=replace(scen.timing, swap_climb_mps=0.0))  # first step = TAKEOFF + leg
    after_takeoff = RouteProblem.from_scenario(plain).timing.step_times(path[None, :])[0][0] - takeoff_s
    events = flown_events_from_items(wire, dt, takeoff_s, firmware == "px4", after_takeoff)
    rows = [(it.command, it.x_lat, it.y_lon, it.z_m, it.param1, it.param2) for it in wire]
    tlog = tmp_path / "flown.tlog"
    write_tlog(tlog, rows, events, repeat_reached=firmware == "px4")
    res = calibrate_tlog(tlog, prior=scen.timing, base=HOME)
    kinds = [s.kind for s in res.segments]
    assert kinds.count("land") == 3 and kinds.count("leg") == 3 * (len(route) - 1) + (3 if firmware == "ardupilot" else 1)
    assert np.abs(res.prior_residuals_s).max() < 1e-3
    # A cycle as flown after a swap (the delay's end to the next landing) is the planned flight time.
    delay_end = next(t for t, s in events if wire[s].command == mav.MAV_CMD_NAV_DELAY)
    lands = [t for t, s in events if wire[s].command == mav.MAV_CMD_NAV_LAND and t > delay_end + 1e-9]
    assert lands[0] - delay_end == pytest.approx(plan.uavs[0].flight_time_s, abs=1e-6)


def test_climb_rate_is_fitted_from_takeoffs_to_several_altitudes():
    """docs/TIMING.md Table 2's take-offs (20/40/60 m) give climb 2.5 m/s and the 3.95 s constant."""
    from uavplan.ops.calibrate import Segment

    segs = [Segment("takeoff", 0, 1, d, alt_m=h) for h, d in ((20, 11.94), (40, 19.95), (60, 27.95))]
    res = fit_timing(segs, prior=replace(COPTER, climb_mps=2.0, takeoff_const_s=2.0))
    assert res.model.climb_mps == pytest.approx(2.5, abs=0.05)
    assert res.model.takeoff_const_s == pytest.approx(3.95, abs=0.1)


def test_cli_takes_the_prior_and_base_from_the_scenario(tmp_path, capsys):
    """--scenario supplies the prior (its copter model) and base; a paper-timed scenario is refused."""
    path, _, _ = synthetic_flight(tmp_path, true_model(), speed=8.0, cycles=2)
    scen = tmp_path / "site.toml"
    body = f"""
[base]
lat = {HOME[0]}
lon = {HOME[1]}
[fleet]
uavs = 1
speed_mps = 8.0
swap_s = 20.0
steps = 3
timing = "{{kind}}"
[[nodes]]
id = 1
x_m = 100.0
y_m = 0.0
period_s = 3000
"""
    scen.write_text(body.replace("{kind}", "px4"))
    assert main(["calibrate", str(path), "--scenario", str(scen), "--json"]) == 0
    assert '"model": "px4"' in capsys.readouterr().out
    scen.write_text(body.replace("{kind}", "paper"))
    assert main(["calibrate", str(path), "--scenario", str(scen)]) == 2
    assert "calibrate fits the copter model" in capsys.readouterr().err


def test_log_with_a_mission_but_no_item_completions_is_refused(tmp_path):
    """A mission transfer alone gives nothing to time: CalibrationError naming the file."""
    plane = LocalPlane(*HOME)
    lat, lon = plane.to_geo(route_xy()[:, 0], route_xy()[:, 1])
    items = build_mission(list(zip(lat, lon)), 30.0, 8.0, 1)
    path = tmp_path / "quiet.tlog"
    write_tlog(path, items, [])
    with pytest.raises(CalibrationError, match="quiet.tlog: no MISSION_ITEM_REACHED"):
        read_tlog(path)


def test_take_off_is_timed_across_a_delay_without_its_own_completion(tmp_path):
    """LAND -> NAV_DELAY -> TAKEOFF with no MISSION_ITEM_REACHED for the delay: the known delay is subtracted."""
    truth = true_model()
    path, items, events = synthetic_flight(tmp_path, truth, speed=8.0, noise_s=0.0)
    delays = {seq for seq, it in enumerate(items) if it[0] == mav.MAV_CMD_NAV_DELAY}
    write_tlog(path, items, [e for e in events if e[1] not in delays])
    res = calibrate_tlog(path)
    takeoffs = [s for s in res.segments if s.kind == "takeoff"]
    assert len(takeoffs) == 2 and all(s.hold_s == 20.0 for s in takeoffs)
    assert res.model.takeoff_const_s == pytest.approx(truth.takeoff_const_s, abs=0.01)


def test_segments_with_a_ground_station_command_in_them_are_left_out(tmp_path):
    """A COMMAND_LONG from the ground station during the flight (e.g. a mode change) drops the segment
    it falls in, and only that one: the vehicle did not time it by itself."""
    model = true_model()
    clean, _, _ = synthetic_flight(tmp_path, model)
    segs = calibrate_tlog(clean).segments
    plane = LocalPlane(*HOME)
    xy = route_xy()
    lat, lon = plane.to_geo(xy[:, 0], xy[:, 1])
    items = build_mission(list(zip(lat, lon)), 30.0, 7.0, 3)
    events = flown_events(model, xy, 30.0, 7.0, 3, 20.0, np.random.default_rng(1), 0.05)
    t_mid = (events[4][0] + events[5][0]) / 2
    path = tmp_path / "commanded.tlog"
    write_tlog(path, items, events, gcs_commands=[t_mid])
    log = read_tlog(path)
    assert len(log.interventions) == 1 and log.interventions[0] == pytest.approx(t_mid, abs=0.05)
    got = calibrate_tlog(path).segments
    assert len(got) == len(segs) - 1
    assert (events[4][1], events[5][1]) not in {(s.seq_from, s.seq_to) for s in got}
