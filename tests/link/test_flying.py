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

    scen = load_scenario(MISSIONS / "field-6.toml", steps_mode="fixed")  # the recorded flight flew K = 9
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


@pytest.fixture(scope="module")
def sorties(field6, tmp_path_factory):
    """field-6's plan exported as one sortie (take-off … final LAND) for each firmware."""
    plan, scen, _ = field6
    out = tmp_path_factory.mktemp("sortie")
    files, mans = prepare_export(plan, scen, ("ardupilot", "px4"), swap="sortie")
    write_export(out, files, mans)
    return {fw: load_export(out, fw)[0] for fw in ("ardupilot", "px4")}


def _record(g, until, guard_s: float) -> list[tuple[float, object]]:
    """(monotonic time, message) of everything the vehicle sends until ``until(got so far)`` (``guard_s``: a hang guard)."""
    import time

    got: list[tuple[float, object]] = []
    end = time.monotonic() + guard_s
    while not until(got):
        assert time.monotonic() < end, "hang guard"
        msg = g.c.recv_match(blocking=True, timeout=0.02)
        if msg is not None and msg.get_srcSystem() == 1:
            got.append((time.monotonic(), msg))
    return got


def _of(msgs, mtype: str) -> list:
    return [m for _, m in msgs if m.get_type() == mtype]


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_reboot_on_swap_comes_back_as_a_fresh_boot(sorties, firmware):
    """reboot_on_swap: after the final LAND the vehicle disarms, stays on the ground (still sending), goes silent
    for reboot_s (commands unheard), then boots: time_boot_ms from 0 and counting, disarmed, mode 0, battery 100,
    MISSION_CURRENT 0, the same stored mission; armed and started again it flies the mission again and swaps again."""
    import time

    from sitl_tests.checks import command
    from sitl_tests.harness import Gcs
    from uavplan.link import download_mission

    m = sorties[firmware]
    speed, ground, off = 200.0, 200.0, 200.0  # 1 s of wall time on the ground, 1 s without power
    fm = _fly(m, speed=speed, heartbeat_hz=20.0, reboot_on_swap=True, reboot_s=off, swap_after_s=ground)
    wps = [it.seq for it in m.wire_items() if it.command == mavlink.MAV_CMD_NAV_WAYPOINT and it.seq > 0]
    arm, start = mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_MISSION_START
    try:
        with connect(fm.url) as link:
            before = [repr(it) for it in download_mission(link)]  # repr: NaN params compare equal
        with Gcs(fm.url, 1) as g:
            assert command(g, arm, 1) == mavlink.MAV_RESULT_ACCEPTED
            assert command(g, start, 0, 0) == mavlink.MAV_RESULT_ACCEPTED
            flight = _record(g, lambda got: not fm.powered, 30.0)
            assert fm.rebooted == 0 and fm.boot_count == 1
            heard = fm.count("COMMAND_LONG")
            assert command(g, arm, 1, timeout=0.3) is None  # no power: not heard, not answered
            assert not fm.powered and fm.count("COMMAND_LONG") == heard  # (sent while the battery was out)
            t_off = time.monotonic()
            boot = _record(g, lambda got: fm.powered and time.monotonic() - t_off > 1.5, 30.0)
            assert fm.rebooted == 1 and fm.boot_count == 2 and not fm.armed
            msgs = flight + boot
            gaps = [(b[0] - a[0], i) for i, (a, b) in enumerate(zip(msgs, msgs[1:]))]
            gap, at = max(gaps)
            assert gap > 0.6 * off / speed  # silent while the battery is out (10 Hz telemetry otherwise)
            assert sorted(gaps)[-2][0] < 0.5  # and only then
            pre, post = msgs[: at + 1], msgs[at + 1 :]
            hb_pre, hb_post = _of(pre, "HEARTBEAT"), _of(post, "HEARTBEAT")
            armed = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            assert any(h.base_mode & armed for h in hb_pre)  # it flew
            last_armed = max(i for i, h in enumerate(hb_pre) if h.base_mode & armed)
            assert len(hb_pre) - last_armed > 5  # then heartbeats disarmed on the ground, before the silence
            assert hb_post and all(not h.base_mode & armed and h.custom_mode == 0 for h in hb_post)
            assert all(h.system_status == mavlink.MAV_STATE_STANDBY for h in hb_post)
            # time_boot_ms: a new boot, counting in simulated time
            pos_pre, pos_post = _of(pre, "GLOBAL_POSITION_INT"), _of(post, "GLOBAL_POSITION_INT")
            assert pos_pre[-1].time_boot_ms > 1000 * (ground + 100.0) and pos_pre[-1].relative_alt == 0
            tb = [p.time_boot_ms for p in pos_post]
            assert tb[0] < 30_000 and tb == sorted(tb)
            t_pos = [t for t, p in post if p.get_type() == "GLOBAL_POSITION_INT"]
            assert (tb[-1] - tb[0]) / 1000.0 == pytest.approx(speed * (t_pos[-1] - t_pos[0]), rel=0.2)
            assert _of(pre, "SYS_STATUS")[-1].battery_remaining < 95  # drained by the sortie
            assert {s.battery_remaining for s in _of(post, "SYS_STATUS")} == {100}
            assert {c.seq for c in _of(post, "MISSION_CURRENT")} == {0}
            if firmware == "ardupilot":
                assert _of(pre, "MISSION_CURRENT")[-1].seq == 2  # before the swap: the pointer after the disarm
            with connect(fm.url) as link:
                assert [repr(it) for it in download_mission(link)] == before  # the mission stays on board
            # the next sortie: armed and started, it flies the mission again
            n = len(fm.reached_log)
            assert command(g, arm, 1) == mavlink.MAV_RESULT_ACCEPTED
            assert command(g, start, 0, 0) == mavlink.MAV_RESULT_ACCEPTED
            # every waypoint reported reached again, on the wire (the hang guard fails the test otherwise)
            _record(g, lambda got: {r.seq for r in _of(got, "MISSION_ITEM_REACHED")} >= set(wps), 30.0)
            # the mock logs a report just after it sends it (CI run 27: the last one read from the log before it was
            # logged): wait for the log to hold what the wire did
            assert wait_until(lambda: set(wps) <= {s for s, _ in fm.reached_log[n:]}, 10.0)
            again = [s for s, _ in fm.reached_log[n:]]
            # every waypoint again, in the first run's order (CI run 24: under load the reports around the take-off
            # came in another order, so the order is checked on the waypoints only)
            assert [s for s in again if s in wps][: len(wps)] == list(wps), again
            assert wait_until(lambda: fm.rebooted == 2, 30.0)  # and the next swap is a power cycle again
        kinds = [e for _, e in fm.events]
        assert kinds.count("battery out") == 2 and kinds.count("booted (boot 3)") == 1
    finally:
        fm.stop()


def test_reboot_on_swap_only_at_the_end_of_a_continuous_run(field6):
    """A continuous mission (2 cycles, a swap delay between): the swap inside it is flown as before (no reboot, the
    recorded reached sequence), only the disarm at the end of the run powers the vehicle off and boots it again."""
    rec = json.loads(RECORDING.read_text())
    _, _, out = field6
    m = load_export(out, "ardupilot")[0]
    fm = _fly(m, speed=200.0, autostart=True, reboot_on_swap=True)  # defaults: 2 s on the ground, 20 s without power
    try:
        assert wait_until(lambda: fm.rebooted == 1, 60.0)
        events = list(fm.events)
        reached = list(fm.reached_log)
    finally:
        fm.stop()
    assert [s for s, _ in reached] == [s for s, _ in rec["reached"]]
    kinds = [e for _, e in events]
    assert kinds.count("disarmed") == 1 and kinds.count("battery out") == 1
    i_dis, i_out, i_boot = kinds.index("disarmed"), kinds.index("battery out"), kinds.index("booted (boot 2)")
    assert any(k.startswith("delay ") for k in kinds[:i_dis])  # the swap inside the run came before
    land = max(i for i, k in enumerate(kinds) if k.startswith("land "))
    assert land < i_dis < i_out < i_boot
    assert events[i_out][0] - events[i_dis][0] == pytest.approx(2.0, abs=0.01)
    assert events[i_boot][0] < 5.0  # time_boot of the new boot
    assert not fm.armed and fm.current_seq == 0 and fm.battery_pct == 100.0 and fm.custom_mode == 0


def test_without_reboot_on_swap_the_vehicle_stays_up():
    """Defaults: no reboot (reboot_on_swap False, reboot_s 20, swap_after_s 2); a negative reboot_s is refused."""
    import inspect

    from uavplan.errors import UavplanError

    sig = inspect.signature(FlyingAutopilot.__init__).parameters
    assert sig["reboot_on_swap"].default is False and sig["reboot_s"].default == 20.0 and sig["swap_after_s"].default == 2.0
    with pytest.raises(UavplanError, match="reboot_s"):
        FlyingAutopilot(firmware="px4", reboot_s=-1.0)
