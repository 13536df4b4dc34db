"""The watch state machine on its own (uavplan/ops/watch.py): messages and a clock in, events out, no sockets."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from uavplan.link._mav import mavlink
from uavplan.link.flying import mission_timeline
from uavplan.missions.items import MissionItem
from uavplan.ops.watch import SiteInfo, VehiclePlan, Watch, WatchConfig, WatchPlan
from uavplan.model.timing import COPTER

HOME = (-35.363261, 149.165230, 584.0)
SITES = {1: SiteInfo(1, "gate", 300.0, -35.3625, 149.1660), 2: SiteInfo(2, "", 300.0, -35.3620, 149.1640)}


def _plan(firmware: str = "ardupilot") -> WatchPlan:
    nav = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT

    def wp(site: int) -> MissionItem:
        s = SITES[site]
        return MissionItem(0, mavlink.MAV_CMD_NAV_WAYPOINT, nav, x_lat=s.lat, y_lon=s.lon, z_m=20.0)

    items = [
        MissionItem(0, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL, x_lat=HOME[0], y_lon=HOME[1], z_m=HOME[2]),
        MissionItem(0, mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_FRAME_MISSION, param1=1, param2=8.0, param3=-1),
        MissionItem(0, mavlink.MAV_CMD_NAV_TAKEOFF, nav, x_lat=HOME[0], y_lon=HOME[1], z_m=20.0),
        wp(1),
        wp(2),
        MissionItem(0, mavlink.MAV_CMD_NAV_LAND, nav, x_lat=HOME[0], y_lon=HOME[1]),
    ]
    items = [MissionItem(**{**it.__dict__, "seq": i}) for i, it in enumerate(items)]
    tl = mission_timeline(items, "ardupilot", COPTER, HOME)
    vp = VehiclePlan(1, firmware, tuple(items), {3: 1, 4: 2}, tuple(tl), HOME, 15.0, sortie=True)
    return WatchPlan(SITES, {1: vp}, "test")


def msg(mtype: str, **fields):
    return SimpleNamespace(get_type=lambda: mtype, **fields)


def hb(armed: bool = True):
    return msg("HEARTBEAT", autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode=217 if armed else 89, custom_mode=3)


def pos(lat: float, lon: float, t_ms: int, alt_m: float = 20.0):
    return msg("GLOBAL_POSITION_INT", lat=int(lat * 1e7), lon=int(lon * 1e7), relative_alt=int(alt_m * 1000), time_boot_ms=t_ms)


def _kinds(events, event="alarm"):
    return [e["kind"] for e in events if e["event"] == event]


def test_position_visit_when_the_autopilot_reports_no_item():
    """No MISSION_ITEM_REACHED: the closest approach within the radius counts once the vehicle moves on."""
    w = Watch(_plan(), {1: 7})
    w.feed(7, hb(), 0.0)
    w.feed(7, msg("MISSION_CURRENT", seq=3), 0.0)
    w.feed(7, pos(-35.3627, 149.1659, 10_000), 10.0)  # on the way, far away
    w.feed(7, pos(SITES[1].lat, SITES[1].lon + 1e-5, 20_000), 20.0)  # ~0.9 m from the site
    w.feed(7, pos(SITES[1].lat, SITES[1].lon, 21_000), 21.0)  # closest
    ev = w.feed(7, msg("MISSION_CURRENT", seq=4), 22.0)
    ev += w.tick(23.0)  # it waits 2 s for a late report of the item
    assert not [e for e in ev if e["event"] == "visit"]
    ev += w.tick(24.5)
    visits = [e for e in ev if e["event"] == "visit"]
    assert len(visits) == 1 and visits[0]["site"] == 1 and visits[0]["source"] == "position"
    assert visits[0]["boot_s"] == 21.0


def test_report_after_the_current_item_moved_on_is_the_visit():
    """PX4 may advance MISSION_CURRENT before it reports the item: the report, not the approach, is the one visit."""
    w = Watch(_plan(), {1: 7})
    w.feed(7, hb(), 0.0)
    w.feed(7, msg("MISSION_CURRENT", seq=3), 0.0)
    w.feed(7, pos(SITES[1].lat, SITES[1].lon, 20_000), 20.0)
    ev = w.feed(7, msg("MISSION_CURRENT", seq=4), 20.5)
    w.feed(7, pos(SITES[1].lat, SITES[1].lon + 2e-5, 20_600), 20.6)
    ev += w.feed(7, msg("MISSION_ITEM_REACHED", seq=3), 20.7)
    ev += w.tick(30.0)
    visits = [e for e in ev if e["event"] == "visit"]
    assert [(e["seq"], e["source"], e["boot_s"]) for e in visits] == [(3, "reached", 20.6)]


def test_repeated_reached_is_one_visit():
    """PX4 repeats the last MISSION_ITEM_REACHED about once a second: one visit."""
    w = Watch(_plan(), {1: 1})
    w.feed(1, hb(), 0.0)
    w.feed(1, pos(SITES[1].lat, SITES[1].lon, 5_000), 5.0)
    out = []
    for t in (5.0, 6.0, 7.0):
        out += w.feed(1, msg("MISSION_ITEM_REACHED", seq=3), t)
    assert [e["site"] for e in out if e["event"] == "visit"] == [1]


def test_lost_alarm_once_and_cleared_when_heard_again():
    """Not heard for lost_after_s (wall seconds, the clock divided by time_scale): one alarm, cleared on the next message."""
    w = Watch(_plan(), {1: 1}, WatchConfig(lost_after_s=5.0, time_scale=10.0))
    w.feed(1, hb(), 0.0)
    assert "lost" not in _kinds(w.tick(40.0))  # 4 s of wall time
    first = w.tick(60.0)
    assert _kinds(first) == ["lost"] and "UAV 1" in first[-1]["message"]
    assert "lost" not in _kinds(w.tick(70.0))  # once
    w.feed(1, hb(), 80.0)
    assert "lost" in _kinds(w.tick(80.0), "clear")


def test_battery_alarm_in_flight_and_clear_after_swap():
    """Battery below the threshold while flying: one alarm; full again (after the swap): cleared."""
    w = Watch(_plan(), {1: 1}, WatchConfig(battery_low_pct=25))
    w.feed(1, hb(), 0.0)
    w.feed(1, msg("MISSION_CURRENT", seq=3), 0.0)
    w.feed(1, pos(-35.3627, 149.1659, 1000), 1.0)
    w.feed(1, msg("SYS_STATUS", battery_remaining=20), 1.0)
    ev = w.tick(1.0)
    assert _kinds(ev) == ["battery"] and "20 %" in ev[-1]["message"]
    w.feed(1, msg("SYS_STATUS", battery_remaining=100), 2.0)
    assert _kinds(w.tick(2.0), "clear") == ["battery"]


def test_predicted_overdue_with_lead_time():
    """A vehicle stuck on the leg to site 2 (head wind): once its predicted arrival passes the deadline of site 2's
    last visit, an alarm names the site and the lead time left before the deadline."""
    w = Watch(_plan(), {1: 1})
    w.feed(1, hb(), 0.0)
    w.feed(1, msg("MISSION_ITEM_REACHED", seq=4), 0.0)  # site 2 visited at t = 0 (boot 0)
    w.feed(1, msg("MISSION_CURRENT", seq=5), 0.0)
    # the mission is a sortie: it lands, disarms and is restarted after the swap; hold it on the ground
    w.feed(1, msg("MISSION_ITEM_REACHED", seq=5), 60.0)
    w.feed(1, hb(armed=False), 60.0)
    ok = w.tick(60.0)
    assert "predicted-overdue" not in _kinds(ok)
    # Every second on the ground beyond the 15 s swap pushes the next visit of site 2 back.
    tl = {r.seq: r for r in w.plan.vehicles[1].timeline}
    to_site2 = sum(tl[s].duration_s for s in (1, 2, 3, 4))
    late_at = 300.0 - to_site2  # restart time after which site 2 is reached after its deadline
    ev = []
    t = 60.0
    while t < late_at + 5:
        w.feed(1, hb(armed=False), t)
        ev += w.tick(t)
        t += 1.0
    pred = [e for e in ev if e["event"] == "alarm" and e["kind"] == "predicted-overdue"]
    assert len(pred) == 1 and pred[0]["site"] == 2
    assert pred[0]["t"] == pytest.approx(late_at + 0.5, abs=1.01)  # late_tol_s = 0.5
    assert pred[0]["lead_s"] == pytest.approx(300.0 - pred[0]["t"], abs=0.1)
    swaps = [e for e in ev if e["event"] == "alarm" and e["kind"] == "late-swap"]
    assert len(swaps) == 1 and "launch UAV 1 within" in swaps[0]["message"]


def test_an_export_folder_elsewhere_is_watchable(tmp_path, tiny_plan, tiny_scenario):
    """Field trial: `export … -o out/sitl/` left plan.json behind and copying it in broke the scenario's relative
    path. The manifest now records where the plan is, so the folder is watchable as it is; a missing or different
    plan is refused, naming it."""
    import json
    import shutil

    from uavplan.errors import MissionError
    from uavplan.ops.watch import load_watch_plan
    from uavplan.planning.plan import save_plan
    from uavplan.ops.workflow import export_plan_file

    shutil.copy(tiny_scenario.source, tmp_path / "tiny.toml")
    from uavplan.model.scenario import load_scenario

    scen = load_scenario(tmp_path / "tiny.toml")
    from uavplan.planning.plan import build_plan

    plan = build_plan(scen, [((1, 2, 3), (1, 2, 3, 1))], seed=0, algorithm="manual")
    save_plan(plan, tmp_path / "out" / "plan.json")
    export_plan_file(tmp_path / "out" / "plan.json", tmp_path / "out" / "sitl", firmware="ardupilot", swap="continuous")
    man = json.loads((tmp_path / "out" / "sitl" / "missions-ardupilot.json").read_text())
    assert man["plan_path"] == "../plan.json"
    wp, got, _, _ = load_watch_plan(tmp_path / "out" / "sitl", "ardupilot")
    assert [u.route for u in got.uavs] == [u.route for u in plan.uavs] and wp.vehicles[1].seq_site
    # another plan in its place: refused
    other = build_plan(scen, [((1, 2, 3), (1, 3, 2, 1))], seed=0, algorithm="manual")
    save_plan(other, tmp_path / "out" / "plan.json")
    with pytest.raises(MissionError, match="were not exported from"):
        load_watch_plan(tmp_path / "out" / "sitl", "ardupilot")
    (tmp_path / "out" / "plan.json").unlink()
    with pytest.raises(MissionError, match="is not there"):
        load_watch_plan(tmp_path / "out" / "sitl", "ardupilot")


def test_a_battery_that_reads_0_percent_throughout_is_no_battery_data_said_once():
    """Field trial: "battery 0 %" was raised at every take-off and "resolved" at 0 %. A battery that never changes
    from 0 % is no data: one no-battery-data alarm, standing, and no battery alarm at all."""
    w = Watch(_plan(), {1: 1}, WatchConfig(battery_low_pct=25))
    events = []
    for k in range(3):  # three flights, each landing in between
        t0 = 100.0 * k
        events += w.feed(1, hb(), t0)
        events += w.feed(1, msg("MISSION_CURRENT", seq=3), t0)
        events += w.feed(1, pos(-35.3627, 149.1659, int(t0 * 1000) + 1000), t0 + 1.0)
        events += w.feed(1, msg("SYS_STATUS", battery_remaining=0), t0 + 1.0)
        events += w.tick(t0 + 2.0)
        events += w.feed(1, hb(armed=False), t0 + 50.0)
        events += w.tick(t0 + 51.0)
    assert _kinds(events) == ["no-battery-data"] and not _kinds(events, "clear")


def test_a_low_battery_alarm_stands_until_the_swap_not_the_landing():
    """A real low battery: raised in flight, still standing after the landing, cleared once a fresh battery reads."""
    w = Watch(_plan(), {1: 1}, WatchConfig(battery_low_pct=25))
    w.feed(1, hb(), 0.0)
    w.feed(1, msg("MISSION_CURRENT", seq=3), 0.0)
    w.feed(1, pos(-35.3627, 149.1659, 1000), 1.0)
    w.feed(1, msg("SYS_STATUS", battery_remaining=30), 1.0)
    w.feed(1, msg("SYS_STATUS", battery_remaining=22), 5.0)
    assert _kinds(w.tick(5.0)) == ["battery"]
    w.feed(1, hb(armed=False), 40.0)
    assert not _kinds(w.tick(41.0), "clear")  # landed: still low
    w.feed(1, msg("SYS_STATUS", battery_remaining=100), 60.0)
    assert _kinds(w.tick(60.0), "clear") == ["battery"]


def _flown_and_landed(w: Watch, landed_at: float) -> list[dict]:
    ev = w.feed(1, hb(), 0.0)
    ev += w.feed(1, msg("MISSION_CURRENT", seq=3), 0.0)
    ev += w.feed(1, pos(SITES[1].lat, SITES[1].lon, 10_000), 10.0)
    ev += w.feed(1, msg("MISSION_ITEM_REACHED", seq=3), 10.0)
    ev += w.feed(1, pos(SITES[2].lat, SITES[2].lon, 20_000), 20.0)
    ev += w.feed(1, msg("MISSION_ITEM_REACHED", seq=4), 20.0)
    ev += w.feed(1, pos(HOME[0], HOME[1], int(landed_at * 1000), alt_m=0.0), landed_at)
    ev += w.feed(1, hb(armed=False), landed_at)
    return ev + w.tick(landed_at)


def test_a_take_off_a_few_seconds_late_raises_no_late_swap_alarm():
    """Field trial: a late-swap alarm was raised and cleared within 5 s (ArduCopter spins up for a few seconds after
    its swap). The overrun must stand late_swap_confirm_s (10 s) before the alarm is raised; a longer one is raised."""
    quick = Watch(_plan(), {1: 1}, WatchConfig(swap_grace_s=2.0, late_swap_confirm_s=10.0, lost_after_s=1000.0))
    ev = _flown_and_landed(quick, 50.0)
    for t in (66.0, 68.0, 70.0, 72.0):  # the swap (15 s) ends at 65: 3 .. 7 s over, then it takes off
        ev += quick.tick(t)
    ev += quick.feed(1, hb(), 72.5)
    ev += quick.tick(73.0)
    assert "late-swap" not in _kinds(ev)
    slow = Watch(_plan(), {1: 1}, WatchConfig(swap_grace_s=2.0, late_swap_confirm_s=10.0, lost_after_s=1000.0))
    ev = _flown_and_landed(slow, 50.0)
    for t in range(66, 90, 2):
        ev += slow.tick(float(t))
    raised = [e for e in ev if e["event"] == "alarm" and e["kind"] == "late-swap"]
    assert len(raised) == 1 and raised[0]["t"] >= 67.0 + 10.0


def test_the_watch_counts_each_arm_and_climb_as_they_are_fed():
    """What a patrol asks after a tick that came late (a loop behind on its messages): did it arm since, and did it
    climb while armed since its last arm. Counted per message, so a whole flight fed between two ticks still shows."""
    w = Watch(_plan(), {1: 1}, WatchConfig(lost_after_s=1000.0))
    v = w.vehicles[1]
    w.feed(1, hb(armed=False), 0.0)
    w.feed(1, pos(HOME[0], HOME[1], 1_000, alt_m=0.0), 0.1)
    assert (v.arms, v.climbed) == (0, False)
    w.feed(1, pos(HOME[0], HOME[1], 2_000, alt_m=30.0), 0.2)  # carried high while disarmed: no take-off
    assert v.climbed is False
    w.feed(1, hb(), 1.0)
    w.feed(1, pos(HOME[0], HOME[1], 3_000, alt_m=1.0), 1.1)
    assert (v.arms, v.climbed) == (1, False)  # 1 m: spinning up, not flying
    w.feed(1, pos(HOME[0], HOME[1], 4_000, alt_m=12.0), 1.2)
    w.feed(1, pos(HOME[0], HOME[1], 9_000, alt_m=0.0), 1.3)
    w.feed(1, hb(armed=False), 1.4)
    assert (v.arms, v.climbed) == (1, True)  # down and disarmed: it still flew since its last arm
    w.feed(1, hb(), 2.0)
    assert (v.arms, v.climbed) == (2, False)
    # A launch at t = 10: heartbeats received before it (queued, fed late) never count; those after it that say
    # disarmed do.
    w.count_disarmed_from(1, 10.0)
    w.feed(1, hb(armed=False), 9.5)
    assert v.hb_disarmed == 0
    w.feed(1, hb(armed=False), 10.5)
    w.feed(1, hb(armed=True), 11.0)
    w.feed(1, hb(armed=False), 11.5)
    assert v.hb_disarmed == 2


def test_a_uav_down_after_its_last_sortie_raises_no_late_swap_alarm():
    """A patrol's last sortie (``repeat(closing=True)``): the UAV lands for good and waits for no swap, so its time
    on the ground is no late-swap alarm (one CI run: "UAV 1 on the ground 122 s longer than its 165 s swap allows"
    after its last landing). The same landing without closing is alarmed."""
    ends = Watch(_plan(), {1: 1}, WatchConfig(swap_grace_s=2.0, late_swap_confirm_s=10.0, lost_after_s=1000.0))
    ends.repeat(1, False, closing=True)
    ev = _flown_and_landed(ends, 50.0)
    for t in range(66, 120, 2):
        ev += ends.tick(float(t))
    assert "late-swap" not in _kinds(ev)
    goes_on = Watch(_plan(), {1: 1}, WatchConfig(swap_grace_s=2.0, late_swap_confirm_s=10.0, lost_after_s=1000.0))
    ev = _flown_and_landed(goes_on, 50.0)
    for t in range(66, 120, 2):
        ev += goes_on.tick(float(t))
    assert "late-swap" in _kinds(ev)


def test_the_end_of_a_mission_is_one_alarm_per_uav_not_one_per_site():
    """Field trial: 29 "no vehicle is due to visit it" alarms, one per site, when a mission ended. Now one
    mission-ending alarm for the UAV, naming how many of its sites get no more visits and the first to go overdue."""
    plan = _plan()
    vp = plan.vehicles[1]
    cont = WatchPlan(
        plan.sites, {1: VehiclePlan(1, vp.firmware, vp.items, vp.seq_site, vp.timeline, HOME, 15.0, sortie=False)}, "t"
    )
    w = Watch(cont, {1: 1}, WatchConfig(lost_after_s=1000.0))
    ev = _flown_and_landed(w, 50.0)
    ev += w.tick(60.0)
    kinds = _kinds(ev)
    assert kinds.count("mission-ending") == 1 and "unserved" not in kinds, kinds
    a = next(e for e in ev if e["event"] == "alarm" and e["kind"] == "mission-ending")
    assert a["uav"] == 1 and sorted(a["sites"]) == [1, 2] and a["site"] == 1 and "2 of its sites" in a["message"]


def test_the_end_of_watch_summary_names_sites_time_left_and_a_verdict(capsys):
    """Field trial: "soon" for a site visited 21 s ago with a 1500 s period, no names, no time left, no verdict.
    A site no vehicle is due to visit is "no visit due"; the summary has names, time left and a verdict line."""
    from uavplan.cli.cmd_watch import print_summary

    plan = _plan()
    vp = plan.vehicles[1]
    cont = WatchPlan(
        plan.sites, {1: VehiclePlan(1, vp.firmware, vp.items, vp.seq_site, vp.timeline, HOME, 15.0, sortie=False)}, "t"
    )
    w = Watch(cont, {1: 1}, WatchConfig(lost_after_s=1000.0))
    _flown_and_landed(w, 50.0)
    snap = w.snapshot(71.0)
    assert {s["site"]: s["status"] for s in snap["sites"]} == {1: "no visit due", 2: "no visit due"}
    print_summary(snap, "log.jsonl", overdue=False)
    out = capsys.readouterr().out
    row = next(ln for ln in out.splitlines() if ln.split()[:2] == ["1", "gate"])
    assert row.split()[2:] == ["1", "61", "300", "239", "no", "visit", "due"], row  # visited at 10 s, period 300 s
    assert "verdict: every visited site was revisited within its period while watched" in out


def test_after_a_replan_in_the_air_old_reports_are_never_credited_to_the_new_missions_sites():
    """SITL: the replan's upload blocks the loop while the vehicle still flies the old mission; its queued
    MISSION_ITEM_REACHED / MISSION_CURRENT, numbered as the old mission, were credited to the new mission's sites
    (a position visit of the wrong site). Until the vehicle reports an item at or below the new mission's first
    waypoint, nothing is credited; then visits count again."""
    w = Watch(_plan(), {1: 1}, WatchConfig(lost_after_s=1000.0))
    w.feed(1, hb(), 0.0)
    w.feed(1, msg("MISSION_CURRENT", seq=3), 0.0)
    plan = _plan()
    swapped = {3: 2, 4: 1}  # the new mission visits the sites in the other order
    vp = plan.vehicles[1]
    new = WatchPlan(plan.sites, {1: VehiclePlan(1, vp.firmware, vp.items, swapped, vp.timeline, HOME, 15.0, sortie=True)}, "n")
    w.replace_plan(new, {1: 1}, 10.0, restarted={1: 1})
    ev = w.feed(1, msg("MISSION_ITEM_REACHED", seq=4), 11.0)  # the old mission's item 4 (site 2): queued, stale
    ev += w.feed(1, msg("MISSION_CURRENT", seq=4), 11.0)
    ev += w.feed(1, pos(SITES[1].lat, SITES[1].lon, 11_500), 11.5)  # over site 1 = the new seq 4's site
    ev += w.feed(1, pos(SITES[1].lat, SITES[1].lon + 3e-4, 12_000), 12.0)
    ev += w.tick(15.0)
    assert not [e for e in ev if e["event"] == "visit"], ev
    ev = w.feed(1, msg("MISSION_CURRENT", seq=1), 16.0)  # restarted: the new numbering from here
    ev += w.feed(1, msg("MISSION_CURRENT", seq=3), 20.0)
    ev += w.feed(1, pos(SITES[2].lat, SITES[2].lon, 30_000), 30.0)
    ev += w.feed(1, msg("MISSION_ITEM_REACHED", seq=3), 30.0)
    assert [(e["site"], e["seq"]) for e in ev if e["event"] == "visit"] == [(2, 3)]


def test_a_late_message_does_not_move_the_vehicles_clock():
    """The watch maps vehicle stamps onto its clock by the smallest (arrival - stamp) of the last 2 s of wall time:
    a message held up 0.5 s by a busy host (50 s at 100x) leaves visit times where they were."""
    w = Watch(_plan(), {1: 1}, WatchConfig(time_scale=100.0, lost_after_s=1000.0))
    w.feed(1, hb(), 0.0)
    w.feed(1, msg("MISSION_CURRENT", seq=3), 0.0)
    for k in range(1, 20):  # 10 Hz of wall time, on time: arrival == stamp
        w.feed(1, pos(-35.3627, 149.1659, k * 10_000), k * 10.0)
    # the next message arrives 0.5 s of wall time late (50 mission seconds), then the reached item comes on time
    w.feed(1, pos(SITES[1].lat, SITES[1].lon, 200_000), 250.0)
    ev = w.feed(1, msg("MISSION_ITEM_REACHED", seq=3), 250.0)
    (visit,) = [e for e in ev if e["event"] == "visit"]
    assert visit["boot_s"] == 200.0 and visit["t"] == pytest.approx(200.0)
