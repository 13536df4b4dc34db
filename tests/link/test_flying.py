"""The flying mock autopilot (uavplan/link/flying.py): it flies what is uploaded, on the planner's timing
model, and reports it as the recorded ArduCopter 4.5.6 SITL flight does (tests/data/autopilots/ardupilot-flight.json)."""

from __future__ import annotations

import json

import pytest

from uavplan.missions.formats import load_export, prepare_export, write_export
from uavplan.link import connect, upload_and_verify
from uavplan.link._mav import mavlink
from uavplan.link.flying import FlyingAutopilot, mission_timeline, nominal_offsets, wait_until
from uavplan.planning.plan import save_plan
from tests.helpers import DATA, MISSIONS

RECORDING = DATA / "autopilots" / "ardupilot-flight.json"


@pytest.fixture(scope="module")
def field6(tmp_path_factory):
    """missions/field-6.toml planned (its own seed) and exported as the recorded flight was: continuous, 2 cycles."""
    from uavplan.planning.allocate import balance
    from uavplan.model.scenario import load_scenario

    scen = load_scenario(MISSIONS / "field-6.toml")
    plan = balance(scen, uavs=1, seed=0)
    out = tmp_path_factory.mktemp("field6")
    files, mans = prepare_export(plan, scen, "ardupilot", swap="continuous", cycles=2)
    write_export(out, files, mans)
    save_plan(plan, out / "plan.json")
    return plan, scen, out


def _fly(mission, **kw) -> FlyingAutopilot:
    fm = FlyingAutopilot(firmware=mission.firmware, sysid=1, home=mission.home, **kw).start()
    with connect(fm.url) as link:
        upload_and_verify(link, mission, params=dict(mission.params))
    return fm


def test_timeline_waypoints_complete_at_the_planned_arrivals(field6):
    """Every waypoint of the first cycle completes at the planner's arrival time (build_loops), the landing at S."""
    from uavplan.analysis.simulate import build_loops

    plan, scen, out = field6
    loop = build_loops(plan, scen)[0]
    m = load_export(out, "ardupilot")[0]
    tl = mission_timeline(m.wire_items(), "ardupilot", scen.timing, m.home)
    off = nominal_offsets(tl)
    wps = [r.seq for r in tl if r.kind == "waypoint"]
    first = [off[s] for s in wps[: len(loop.route)]]
    assert first == pytest.approx(list(loop.arrivals_s), abs=0.01)  # positions travel as degE7 (~1 cm)
    land = next(r.seq for r in tl if r.kind == "land")
    assert off[land] == pytest.approx(loop.flight_time_s, abs=0.01)  # positions travel as degE7 (~1 cm)
    delay = next(r for r in tl if r.kind == "delay")
    assert delay.duration_s == scen.fleet.swap_s
    # the second cycle repeats the first one after the swap
    second = [off[s] - off[delay.seq] for s in wps[len(loop.route) :]]
    takeoff2 = next(r for r in tl if r.kind == "takeoff" and r.seq > delay.seq)
    assert second == pytest.approx(list(loop.arrivals_s), abs=0.01)
    assert takeoff2.duration_s > 0


def test_mock_reports_the_items_real_arducopter_reports(field6):
    """Reached items, in order, as the recorded SITL flight (no final LAND, item 1 again after the disarm), and
    each item's duration within 1.5 s of the real vehicle's (the timing model's accuracy)."""
    rec = json.loads(RECORDING.read_text())
    _, _, out = field6
    m = load_export(out, "ardupilot")[0]
    fm = _fly(m, speed=200.0, autostart=True)
    try:
        assert wait_until(lambda: any(e[1] == "disarmed" for e in fm.events), 120.0)
        got = fm.reached_log
    finally:
        fm.stop()
    real = rec["reached"]
    assert [s for s, _ in got] == [s for s, _ in real]
    t0, r0 = got[0][1], real[0][1]
    for (seq, t), (_, rt) in zip(got, real):
        assert abs((t - t0) - (rt - r0)) < 1.5 + 0.01 * (rt - r0), (seq, t - t0, rt - r0)


def test_no_flight_without_arm_and_mission_start(field6):
    """Without autostart the vehicle waits; MISSION_START is refused while disarmed, accepted once armed (AUTO)."""
    from sitl_tests.checks import command  # a plain COMMAND_LONG client

    _, _, out = field6
    m = load_export(out, "ardupilot")[0]
    fm = _fly(m, speed=50.0)
    try:
        from sitl_tests.harness import Gcs

        with Gcs(fm.url, 1) as g:
            assert command(g, mavlink.MAV_CMD_MISSION_START, 0, 0) == mavlink.MAV_RESULT_DENIED
            assert not fm.running and fm.reached_log == []
            assert command(g, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
            assert command(g, mavlink.MAV_CMD_MISSION_START, 0, 0) == mavlink.MAV_RESULT_ACCEPTED
            assert wait_until(lambda: len(fm.reached_log) >= 3, 120.0)
            hb = g.c.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
            assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == 3  # AUTO
    finally:
        fm.stop()


def test_hold_slow_and_silence(field6):
    """hold(S) makes the swap S s longer, slow(F) stretches flight items by F, go_silent stops every message."""
    _, scen, out = field6
    m = load_export(out, "ardupilot")[0]
    tl = {r.seq: r for r in mission_timeline(m.wire_items(), "ardupilot", scen.timing, m.home)}
    delay = next(s for s, r in tl.items() if r.kind == "delay")
    fm = _fly(m, speed=200.0, autostart=True)
    fm.hold(40.0)
    fm.slow(1.5)
    try:
        assert wait_until(lambda: any(s == delay + 1 for s, _ in fm.reached_log), 120.0)
        t = dict((s, b) for s, b in fm.reached_log)
        assert t[delay] - t[delay - 1] == pytest.approx(scen.fleet.swap_s + 40.0, abs=0.05)
        wp = delay - 2  # a waypoint of the first cycle
        assert t[wp] - t[wp - 1] == pytest.approx(1.5 * tl[wp].duration_s, abs=0.05)
        fm.go_silent()
        with connect(fm.url) as link:
            with pytest.raises(Exception):
                link.wait_heartbeat(timeout=1.0)
    finally:
        fm.stop()
