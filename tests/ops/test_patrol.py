"""uavplan patrol against the flying mock fleet (uavplan/ops/patrol.py): launch, land, swap, relaunch, and the refusals."""

from __future__ import annotations

import json
from types import SimpleNamespace
from pathlib import Path

import pytest

from uavplan.link import FleetJob, connect, upload_fleet
from uavplan.link.fleet import assign_targets
from uavplan.link.flying import FlyingAutopilot
from uavplan.missions.formats import load_export, prepare_export, write_export
from uavplan.ops.live import WatchOptions
from uavplan.ops.patrol import PatrolSettings, run_patrol
from uavplan.planning.plan import save_plan
from tests.helpers import MISSIONS

SPEED = 100.0


@pytest.fixture(scope="module")
def sortie_export(tmp_path_factory):
    """missions/field-9x3.toml planned for its 3 UAVs, exported for ArduPilot as sorties (one cycle, ending with LAND)."""
    from uavplan.model.scenario import load_scenario
    from uavplan.planning.allocate import balance

    scen = load_scenario(MISSIONS / "field-9x3.toml")
    plan = balance(scen, seed=0)
    assert plan.feasible
    out = tmp_path_factory.mktemp("f9x3-sortie")
    files, mans = prepare_export(plan, scen, "ardupilot", swap="sortie", cycles=1)
    write_export(out, files, mans)
    save_plan(plan, out / "plan.json")
    return out, plan, scen


class Fleet:
    """Flying mocks holding the export's missions (uploaded unless told otherwise)."""

    def __init__(self, out: Path, upload: bool = True, **kw) -> None:
        self.missions = load_export(out, "ardupilot")
        self.mocks = [
            FlyingAutopilot(firmware="ardupilot", sysid=m.uav_id, home=m.home, speed=SPEED, **kw).start() for m in self.missions
        ]
        self.urls = [mk.url for mk in self.mocks]
        if upload:
            links = {u: connect(u) for u in self.urls}
            targets = assign_targets([(m.uav_id, mk.url) for m, mk in zip(self.missions, self.mocks)], links)
            jobs = [
                FleetJob(m.uav_id, links[t.url], m, (t.sysid, t.vehicle.compid), params=dict(m.params))
                for m, t in zip(self.missions, targets)
            ]
            assert all(r.ok for r in upload_fleet(jobs))
            for link in links.values():
                link.close()

    def close(self) -> None:
        for mk in self.mocks:
            mk.stop()


def _options(tmp_path: Path, **kw) -> WatchOptions:
    kw.setdefault("seconds", 120.0)  # a hang guard: the runs take 10-20 s
    kw.setdefault("yes", True)
    return WatchOptions(firmware="ardupilot", speed=SPEED, log_path=tmp_path / "patrol.jsonl", **kw)


def _events(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_every_uav_flies_its_sorties_and_is_launched_again_after_each_swap(sortie_export, tmp_path):
    out, plan, _ = sortie_export
    fleet = Fleet(out)
    try:
        res = run_patrol(
            out, fleet.urls, _options(tmp_path), PatrolSettings(swap="auto", swap_wait_s=10.0, cycles=2, min_battery_pct=0)
        )
    finally:
        fleet.close()
    assert res.launched and res.sorties == {1: 2, 2: 2, 3: 2}
    ev = _events(res.log_path)
    for u in (1, 2, 3):
        phases = [e["phase"] for e in ev if e["event"] == "sortie" and e["uav"] == u]
        assert phases == ["launched", "landed", "swapped", "launched", "landed"], (u, phases)
        acts = [e for e in ev if e["event"] == "action" and e["uav"] == u]
        assert [a["command"] for a in acts] == ["mode GUIDED", "current item 1", "arm", "mode AUTO", "mission start"] * 2
        assert all(a["ok"] for a in acts)
    kinds = {e.get("kind") for e in ev if e["event"] == "alarm"}
    assert not kinds & {
        "lost",
        "mission-ending",
        "unserved",
        "overdue",
        "launch-failed",
        "wrong-mission",
        "sortie-incomplete",
        "rebooted-in-flight",
        "rebooted-at-launch",
    }, kinds
    # every sortie's visits were credited: each site visited twice (once per sortie)
    visits = [e for e in ev if e["event"] == "visit"]
    per_site: dict[int, int] = {}
    for e in visits:
        per_site[e["site"]] = per_site.get(e["site"], 0) + 1
    assert set(per_site) == {n.id for n in sortie_export[2].nodes} and min(per_site.values()) >= 2
    assert not res.overdue


def test_patrol_web_serves_the_live_map_while_it_flies(sortie_export, tmp_path):
    """`patrol --web`: while the patrol flies, the map's state shows the three vehicles flying and sites visited."""
    import threading
    import urllib.request

    out, plan, _ = sortie_export
    fleet = Fleet(out)
    urls: list[str] = []
    seen: list[dict] = []
    stop = threading.Event()

    def poll() -> None:
        while not stop.is_set():
            if urls:
                try:
                    with urllib.request.urlopen(urls[0] + "state.json", timeout=5) as r:
                        seen.append(json.loads(r.read()))
                except OSError:
                    pass
            stop.wait(0.5)

    th = threading.Thread(target=poll, daemon=True)
    th.start()
    try:
        res = run_patrol(
            out,
            fleet.urls,
            _options(tmp_path, web_port=0),
            PatrolSettings(swap="auto", swap_wait_s=10.0, cycles=1, min_battery_pct=0),
            on_web=urls.append,
        )
    finally:
        stop.set()
        fleet.close()
    assert res.launched
    assert urls and urls[0].startswith("http://127.0.0.1:")
    assert seen and all(st["kind"] == "live" for st in seen)
    assert any({v["uav"] for v in st["vehicles"] if v["state"] == "flying"} == {1, 2, 3} for st in seen)
    assert any(s["status"] == "ok" for st in seen for s in st["sites"])


def test_a_vehicle_without_its_mission_gets_it_uploaded_and_verified_before_it_is_armed(sortie_export, tmp_path):
    """UAV 2's vehicle holds nothing: the patrol uploads its mission and checks it again before the first arm."""
    out, _, _ = sortie_export
    fleet = Fleet(out)
    fleet.mocks[1]._store = fleet.mocks[1]._store[:1]  # only ArduPilot's home left: the mission is gone
    try:
        res = run_patrol(
            out, fleet.urls, _options(tmp_path), PatrolSettings(swap="auto", swap_wait_s=10.0, cycles=1, min_battery_pct=0)
        )
    finally:
        fleet.close()
    assert res.sorties == {1: 1, 2: 1, 3: 1}
    ev = [e for e in _events(res.log_path) if e.get("uav") == 2 and e["event"] in ("mission-check", "action")]
    steps = [(e["event"], e.get("command"), e.get("ok")) for e in ev]
    first_arm = steps.index(("action", "arm", True))
    upload = steps.index(("action", "upload", True))
    assert upload < first_arm
    assert ("mission-check", None, False) in steps[:upload]  # found missing ...
    assert ("mission-check", None, True) in steps[upload:first_arm]  # ... and checked again after the upload


def test_a_refused_launch_is_retried_then_alarmed_and_never_skipped(sortie_export, tmp_path, monkeypatch):
    """UAV 2 refuses to arm every time: three tries, then a launch-failed alarm naming the refusal, and it keeps trying;
    the others fly."""
    from uavplan.link.commands import CommandResult, start_sortie
    from uavplan.link._mav import mavlink
    import uavplan.ops.patrol as patrol_mod

    tries = []

    def start(link, target, firmware):
        if target[0] == 2:
            tries.append(target)
            return [
                CommandResult("mode GUIDED", mavlink.MAV_RESULT_ACCEPTED, 1, 0.0),
                CommandResult("arm", mavlink.MAV_RESULT_DENIED, 1, 0.0),
            ]
        return start_sortie(link, target, firmware)

    monkeypatch.setattr(patrol_mod, "_start_sortie", start)
    out, _, _ = sortie_export
    fleet = Fleet(out)
    settings = PatrolSettings(swap="auto", swap_wait_s=10.0, cycles=1, min_battery_pct=0, launch_retry_s=0.3, launch_alarm_s=60.0)
    try:
        res = run_patrol(out, fleet.urls, _options(tmp_path, seconds=8.0), settings)
    finally:
        fleet.close()
    assert res.sorties[2] == 0 and res.sorties[1] == 1 and res.sorties[3] == 1
    assert len(tries) > 3  # still trying after the alarm
    alarms = [e for e in _events(res.log_path) if e["event"] == "alarm" and e.get("kind") == "launch-failed"]
    assert len(alarms) == 1 and alarms[0]["uav"] == 2 and "arm: DENIED" in alarms[0]["message"]


def test_no_vehicle_is_armed_without_the_launch_confirmed(sortie_export, tmp_path):
    out, _, _ = sortie_export
    fleet = Fleet(out)
    seen = []
    try:
        res = run_patrol(
            out,
            fleet.urls,
            _options(tmp_path, yes=False, seconds=10.0),
            PatrolSettings(swap="auto", swap_wait_s=10.0, cycles=1, min_battery_pct=0),
            confirm_launch=lambda rows: seen.append(rows) or False,
        )
        armed = [mk.armed for mk in fleet.mocks]
    finally:
        fleet.close()
    assert not res.launched and res.sorties == {1: 0, 2: 0, 3: 0} and armed == [False] * 3
    rows = seen[0]
    assert [r["uav"] for r in rows] == [1, 2, 3] and all(r["mission"] == "holds its mission" for r in rows)
    assert not [e for e in _events(res.log_path) if e["event"] == "action"]


def test_a_stale_export_is_refused_before_any_link(tmp_path):
    """The upload's gate: the scenario changed since the plan was made, so the patrol refuses to fly it."""
    import shutil

    from uavplan.errors import PlanError
    from uavplan.model.scenario import load_scenario
    from uavplan.planning.allocate import balance

    scen_path = tmp_path / "field-9x3.toml"
    shutil.copy(MISSIONS / "field-9x3.toml", scen_path)
    scen = load_scenario(scen_path)
    plan = balance(scen, seed=0, workers=1)
    out = tmp_path / "out"
    files, mans = prepare_export(plan, scen, "ardupilot", swap="sortie", cycles=1)
    write_export(out, files, mans)
    save_plan(plan, out / "plan.json")
    scen_path.write_text(scen_path.read_text().replace("swap_s = ", "swap_s = 1", 1))
    with pytest.raises(PlanError, match="changed since"):
        run_patrol(out, ["udpout:127.0.0.1:9"], _options(tmp_path), PatrolSettings(swap="auto", swap_wait_s=10.0, cycles=1))


def test_patrol_command_flies_and_prints_json_events(sortie_export, tmp_path, capsys):
    from uavplan.cli import main

    out, _, _ = sortie_export
    fleet = Fleet(out)
    args = [
        "patrol",
        str(out),
        "--speed",
        str(SPEED),
        "--swap",
        "auto",
        "--swap-wait-s",
        "10",
        "--cycles",
        "1",
        "--min-battery-pct",
        "0",
    ]
    args += ["--yes", "--json", "--log", str(tmp_path / "p.jsonl"), "--seconds", "120"]
    for u in fleet.urls:
        args += ["--connect", u]
    try:
        rc = main(args)
    finally:
        fleet.close()
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert rc == 0
    sorties = [(e["uav"], e["phase"]) for e in lines if e["event"] == "sortie"]
    assert sorted(sorties) == sorted([(u, p) for u in (1, 2, 3) for p in ("launched", "landed")])
    # the patrol's log is a watch log for `report --flown`
    assert main(["report", str(out / "plan.json"), "-o", str(tmp_path / "rep.md"), "--flown", str(tmp_path / "p.jsonl")]) == 0
    text = (tmp_path / "rep.md").read_text()
    assert "flown" in text.lower() and "error" not in capsys.readouterr().err.lower()


def test_a_power_cycle_with_a_full_battery_counts_as_the_swap_and_the_mission_is_checked_again(sortie_export, tmp_path):
    """--swap manual with vehicles that reboot at each swap (the flying mock's power cycle): nobody types anything, the
    new boot with a full battery is the swap, the mission is downloaded and compared again, and the next sortie flies."""
    out, _, _ = sortie_export
    fleet = Fleet(out, reboot_on_swap=True, reboot_s=30.0, swap_after_s=5.0)
    try:
        res = run_patrol(out, fleet.urls, _options(tmp_path), PatrolSettings(swap="manual", cycles=2, min_battery_pct=90))
        reboots = [mk.rebooted for mk in fleet.mocks]
    finally:
        fleet.close()
    assert res.sorties == {1: 2, 2: 2, 3: 2} and reboots == [2, 2, 2]
    ev = _events(res.log_path)
    for u in (1, 2, 3):
        mine = [e for e in ev if e.get("uav") == u and e["event"] in ("sortie", "mission-check", "action")]
        seq = [e.get("phase") or e.get("command") or e["event"] for e in mine]
        rebooted, swapped = seq.index("rebooted"), seq.index("swapped")
        assert rebooted < swapped and seq[swapped + 1] == "mission-check", seq  # checked again after the reboot ...
        assert "arm" in seq[swapped + 2 :]  # ... before it is armed again
        swapped = [e for e in mine if e.get("phase") == "swapped"][0]
        assert swapped["by"] == "power cycle"
    kinds = {e.get("kind") for e in ev if e["event"] == "alarm"}
    assert "lost" not in kinds and "launch-failed" not in kinds, kinds


def test_a_vehicle_that_does_not_come_back_from_its_swap_is_lost(sortie_export, tmp_path):
    """The battery out for longer than --swap-silence-s: the watch's lost alarm, and no launch."""
    out, _, _ = sortie_export
    fleet = Fleet(out, reboot_on_swap=True, reboot_s=100000.0, swap_after_s=5.0)
    try:
        res = run_patrol(
            out,
            fleet.urls,
            _options(tmp_path, seconds=12.0, lost_after_s=1.0),
            PatrolSettings(swap="manual", cycles=2, min_battery_pct=90, swap_silence_s=60.0),
        )
    finally:
        fleet.close()
    assert res.sorties == {1: 1, 2: 1, 3: 1}
    lost = {e["uav"] for e in _events(res.log_path) if e["event"] == "alarm" and e.get("kind") == "lost"}
    assert lost == {1, 2, 3}


def test_preflight_holds_a_launch_for_each_missing_condition():
    """What holds a launch: not heard, no 3D fix (when the vehicle reports GPS_RAW_INT), no position, armed already,
    a battery below the minimum; a battery that never reported a change at 0 % (no monitor) does not."""
    from types import SimpleNamespace

    from uavplan.ops.patrol import Patrol, _Uav

    p = Patrol(PatrolSettings(min_battery_pct=90), [1], "ardupilot")
    lw = SimpleNamespace(scale=1.0)
    ok = dict(heard=100.0, gps_fix=3, lat=-35.36, lon=149.16, armed=False, battery=95, battery_changed=False, battery_first=95)

    def why(**change):
        return p._preflight(lw, _Uav(1), SimpleNamespace(**{**ok, **change}), 100.5)

    assert why() is None
    assert "not heard" in why(heard=90.0)
    assert "3D GPS fix" in why(gps_fix=2)
    assert why(gps_fix=None) is None  # no GPS_RAW_INT: the position and the autopilot's own checks decide
    assert "no position" in why(lat=float("nan"))
    assert "armed already" in why(armed=True)
    assert "below 90" in why(battery=70, battery_changed=True)
    assert "below 90" in why(battery=70, battery_first=70)
    assert why(battery=0, battery_first=0) is None  # reads 0 % and never changes: no battery data


def _actor_world(**vehicle):
    """A patrol of one UAV with a hand-set vehicle as the watch reports it, and the events it says."""
    from types import SimpleNamespace

    from uavplan.ops.patrol import Patrol

    events: list[dict] = []
    v = SimpleNamespace(
        **{
            "armed": False,
            "arms": 0,
            "climbed": False,
            "state": "ground",
            "heard": 0.0,
            "last_reached": None,
            "flown": False,
            "finished": False,
            "boot_s": None,
            "hb_disarmed": 0,
            **vehicle,
        }
    )

    def count_disarmed_from(uav: int, t: float) -> None:
        v.hb_disarmed = 0

    watch = SimpleNamespace(
        repeat=lambda *a, **k: None, expect_silence=lambda *a, **k: None, vehicles={1: v}, count_disarmed_from=count_disarmed_from
    )
    lw = SimpleNamespace(scale=1.0, watch=watch, event=events.append)
    return Patrol(PatrolSettings(cycles=3), [1], "ardupilot"), lw, v, events


def test_a_reboot_after_the_launch_before_the_take_off_aborts_that_sortie_and_launches_it_again():
    """The start sequence was acknowledged, then the vehicle rebooted on the ground before it was seen flying (a
    brown-out at arming; in one CI run a battery pulled late). No sortie was flown: it is aborted with a
    rebooted-at-launch alarm and the UAV goes back to its launch. A reboot once it has been seen flying is the in-flight
    alarm, and its sortie stands."""
    p, lw, v, events = _actor_world()
    u = p.uavs[1]
    u.boot_s = 400.0
    p._launched(lw, u, 900.0)
    assert (u.phase, u.cycle) == ("flying", 1)
    p._note_boot(lw, u, SimpleNamespace(boot_s=3.0), 1000.0)
    assert (u.phase, u.cycle) == ("launch", 0)
    assert [e.get("phase") for e in events if e["event"] == "sortie"] == ["launched", "rebooted", "aborted"]
    assert [e["kind"] for e in events if e["event"] == "alarm"] == ["rebooted-at-launch"]
    assert u.next_try == 1000.0 + p.s.launch_retry_s  # tried again as a refused launch is

    events.clear()
    p._launched(lw, u, 1100.0)
    u.seen_armed = u.seen_air = True
    u.boot_s = 500.0
    p._note_boot(lw, u, SimpleNamespace(boot_s=2.0), 1500.0)
    assert (u.phase, u.cycle) == ("flying", 1)
    assert [e["kind"] for e in events if e["event"] == "alarm"] == ["rebooted-in-flight"]


def test_a_launch_never_seen_armed_is_aborted_after_its_next_heartbeats_say_disarmed():
    """Every command acknowledged, but the heartbeats received since all report it disarmed (armed and disarmed between
    two heartbeats, or a reboot whose boot clock the watch has not seen go back yet): it flew no sortie, and is not
    left "flying" for a landing that never comes. Counted by the watch from the launch's time as each heartbeat is
    fed (Watch.count_disarmed_from), so the heartbeats queued before the arm never count, however late the tick."""
    p, lw, v, events = _actor_world()
    u = p.uavs[1]
    p._launched(lw, u, 1000.0)
    v.hb_disarmed = p.s.arm_seen_heartbeats - 1
    p.tick(SimpleNamespace(**vars(lw), targets={1: None}), 1060.0)
    assert u.phase == "flying"
    v.hb_disarmed = p.s.arm_seen_heartbeats
    p.tick(SimpleNamespace(**vars(lw), targets={1: None}), 1061.0)
    assert (u.phase, u.cycle) == ("launch", 0)
    aborted = [e for e in events if e["event"] == "sortie" and e["phase"] == "aborted"]
    assert len(aborted) == 1 and "not seen armed" in aborted[0]["why"]


def test_a_flight_the_ticks_missed_still_counts_as_flown():
    """The loop was blocked (another UAV's mission check) while this one armed, climbed and came down; the first tick
    after sees it disarmed on the ground. The watch counted the arm and the climb as the messages were fed, so the
    sortie is flown, not aborted as "disarmed without taking off"."""
    p, lw, v, events = _actor_world()
    u = p.uavs[1]
    p._launched(lw, u, 1000.0)
    # armed, climbed, flew to its last site, landed and disarmed: all between two ticks
    v.arms, v.climbed, v.heard, v.flown, v.finished, v.last_reached = 1, True, 1200.0, True, True, 3
    v.plan = SimpleNamespace(seq_site={3: 1})
    p.tick(SimpleNamespace(**vars(lw), targets={1: None}), 1200.0)
    assert (u.phase, u.cycle) == ("swap", 1)
    landed = [e for e in events if e["event"] == "sortie" and e["phase"] == "landed"]
    assert len(landed) == 1 and landed[0]["complete"]
    assert not [e for e in events if e.get("phase") == "aborted"]


@pytest.mark.parametrize(
    "extra,needle",
    [
        (["--swap", "auto"], "--swap auto needs --swap-wait-s"),
        (["--cycles", "0"], "--cycles must be >= 1"),
        (["--until", "25:00"], "--until must be a UTC time of day"),
        (["--swap", "manual", "--min-battery-pct", "200"], "min_battery_pct must be 0..100"),
    ],
)
def test_bad_patrol_options_exit_2_before_any_link(sortie_export, capsys, extra, needle):
    from uavplan.cli import main

    out, _, _ = sortie_export
    assert main(["patrol", str(out), "--connect", "udpout:127.0.0.1:9", *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err and "Traceback" not in err
