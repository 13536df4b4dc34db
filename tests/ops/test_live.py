"""uavplan watch against the flying mock fleet (uavplan/ops, uavplan/link/flying.py): visits, alarms, replan on loss."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from uavplan.cli import main
from uavplan.missions.formats import load_export, prepare_export, write_export
from uavplan.link import FleetJob, connect, upload_fleet
from uavplan.link.fleet import assign_targets
from uavplan.link.flying import FlyingAutopilot
from uavplan.ops.live import EventLog, LiveWatch, Replanner
from uavplan.ops.watch import Watch, WatchConfig, load_watch_plan
from uavplan.planning.plan import save_plan
from tests.helpers import MISSIONS

SPEED = 100.0


@pytest.fixture(scope="module")
def fleet_export(tmp_path_factory):
    """missions/field-9x3.toml planned for its 3 UAVs, exported for ArduPilot: continuous, 2 cycles."""
    from uavplan.planning.allocate import balance
    from uavplan.model.scenario import load_scenario

    scen = load_scenario(MISSIONS / "field-9x3.toml")
    plan = balance(scen, seed=0)
    assert plan.feasible
    out = tmp_path_factory.mktemp("f9x3")
    files, mans = prepare_export(plan, scen, "ardupilot", swap="continuous", cycles=2)
    write_export(out, files, mans)
    save_plan(plan, out / "plan.json")
    return out, plan, scen


class Fleet:
    """Three flying mocks holding the export's missions, their links and targets."""

    def __init__(self, out: Path, speed: float = SPEED, **kw) -> None:
        self.missions = load_export(out, "ardupilot")
        self.mocks = [
            FlyingAutopilot(firmware="ardupilot", sysid=m.uav_id, home=m.home, speed=speed, **kw).start() for m in self.missions
        ]
        self.links = {mk.url: connect(mk.url) for mk in self.mocks}
        self.targets = assign_targets([(m.uav_id, mk.url) for m, mk in zip(self.missions, self.mocks)], self.links)

    def upload(self, autostart: bool = True) -> None:
        jobs = [
            FleetJob(m.uav_id, self.links[t.url], m, (t.sysid, t.vehicle.compid), params=dict(m.params))
            for m, t in zip(self.missions, self.targets)
        ]
        assert all(r.ok for r in upload_fleet(jobs))

    def mock(self, uav: int) -> FlyingAutopilot:
        return self.mocks[[m.uav_id for m in self.missions].index(uav)]

    def close(self) -> None:
        for link in self.links.values():
            link.close()
        for mk in self.mocks:
            mk.stop()


def _watch(out: Path, fleet: Fleet, speed: float = SPEED, **cfg):
    wp, plan, scen, man = load_watch_plan(out, "ardupilot")
    w = Watch(wp, {t.uav_id: t.sysid for t in fleet.targets}, WatchConfig(time_scale=speed, **cfg), now=time.monotonic() * speed)
    return w, plan, scen, man


def test_visit_times_equal_the_vehicles_reached_stamps(fleet_export, tmp_path):
    """Every visit the watch logs is a MISSION_ITEM_REACHED of a site's item, with the vehicle's own time_boot_ms
    stamp (to the millisecond), and every reached waypoint of every vehicle is a visit."""
    out, plan, scen = fleet_export
    fleet = Fleet(out, autostart=True)
    events: list[dict] = []
    try:
        w, *_ = _watch(out, fleet)
        lw = LiveWatch(w, fleet.links, fleet.targets, EventLog(tmp_path / "log.jsonl"), emit=events.append)
        fleet.upload()
        lw.run(seconds=30, until=lambda w: w.finished())
    finally:
        fleet.close()
    visits = [e for e in events if e["event"] == "visit"]
    wp = w.plan
    want = {
        (m.uav_id, seq, t)
        for m, mk in zip(fleet.missions, fleet.mocks)
        for seq, t in mk.reached_log
        if seq in wp.vehicles[m.uav_id].seq_site
    }
    got = {(e["uav"], e["seq"], e["boot_s"]) for e in visits}
    assert got == want
    assert all(e["source"] == "reached" for e in visits)
    assert len(want) == sum(len(v.seq_site) for v in wp.vehicles.values())  # both cycles flown to the end
    for e in visits:
        assert e["site"] == wp.vehicles[e["uav"]].seq_site[e["seq"]]
    # the gaps between a site's visits are the planned revisits (same timing model), within the watch's tick
    for e in visits:
        if e["gap_s"] is not None and e["site"] in plan.uav(e["uav"]).max_revisit_s:
            assert e["gap_s"] <= plan.uav(e["uav"]).max_revisit_s[e["site"]] + 0.5
    assert not any(e["event"] == "alarm" and e["kind"] in ("overdue", "late-swap", "lost") for e in events)
    lines = [json.loads(x) for x in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert [x for x in lines if x["event"] == "visit"] == visits  # the log holds what was emitted


def test_late_swap_alarm_gives_the_lead_time_the_plan_allows(fleet_export, tmp_path):
    """A vehicle held on the ground at its swap: one late-swap alarm naming the site that goes overdue first,
    whose lead time plus the overrun so far is the UAV's slack (the extra swap delay the plan absorbs)."""
    from uavplan.analysis.safety import plan_slack

    out, plan, scen = fleet_export
    slack = {s.uav: s for s in plan_slack(plan, scen)}
    fleet = Fleet(out, autostart=True)
    events: list[dict] = []
    try:
        fleet.mock(2).hold()  # until released
        w, *_ = _watch(out, fleet)
        lw = LiveWatch(w, fleet.links, fleet.targets, EventLog(tmp_path / "log.jsonl"), emit=events.append)
        fleet.upload()
        lw.run(seconds=30, until=lambda w: any(e["event"] == "alarm" and e["kind"] == "late-swap" for e in events))
        # still held: sites go overdue
        lw2 = LiveWatch(w, fleet.links, fleet.targets, EventLog(tmp_path / "log.jsonl"), emit=events.append)
        lw2.run(seconds=30, until=lambda w: any(e["event"] == "alarm" and e["kind"] == "overdue" for e in events))
    finally:
        fleet.close()
    # Only UAV 2 is held. (At 100x speed a few tens of ms of scheduling delay on a loaded machine are
    # seconds of simulated time, enough for a UAV whose own slack is that small to draw a late-swap
    # alarm of its own; that is not what this test is about.)
    alarms = [e for e in events if e["event"] == "alarm" and e["kind"] == "late-swap" and e["uav"] == 2]
    assert len(alarms) == 1
    a = alarms[0]
    # Each site's room at the swap (period - longest revisit across it): the smallest is the slack.
    from uavplan.analysis.simulate import build_loops

    loop = next(lp for lp in build_loops(plan, scen) if lp.uav == 2)
    room = {n: loop.period_s[n] - loop.wrap_gap_s(n) for n in loop.nodes}
    assert min(room.values()) == pytest.approx(slack[2].slack_s)
    assert a["uav"] == 2
    # to 1 s: the watch maps the vehicle's stamps onto its clock through the link (a few ms x 100 speed-up),
    # so of two sites with nearly the same room either may be named
    assert room[a["site"]] == pytest.approx(slack[2].slack_s, abs=1.0)
    assert a["lead_s"] + a["overrun_s"] == pytest.approx(slack[2].slack_s, abs=1.0)
    assert f"launch UAV 2 within {a['lead_s']:.0f} s or site {a['site']}" in a["message"]
    # Held on: sites go overdue, none before the launch deadline the alarm gave (every site's deadline
    # lies after its next visit had the UAV launched then, and that visit after the launch).
    overdue = [e for e in events if e["event"] == "alarm" and e["kind"] == "overdue"]
    assert overdue and overdue[0]["t"] >= a["t"] + a["lead_s"] - 1.0


def test_lost_vehicle_alarm_and_replan_reaches_the_survivors(fleet_export, tmp_path):
    """UAV 3 goes silent: a lost alarm; with replan-on-loss (--yes) the survivors verify the new missions on board,
    the new plan is feasible or the log says why not, and the watch follows only the survivors."""
    import shutil

    out0, plan, scen = fleet_export
    out = tmp_path / "out"
    shutil.copytree(out0, out)
    save_plan(plan, out / "plan.json")  # its scenario path is relative to the folder
    fleet = Fleet(out, autostart=True)
    events: list[dict] = []
    try:
        # 2 s of wall time (not 0.5): a host that stalls the other vehicles' links for half a second must not make
        # them "lost" (issue 21: no verdict may hang on 0.5 s of scheduling delay)
        w, plan, scen, man = _watch(out, fleet, lost_after_s=2.0)
        rp = Replanner(
            plan, scen, "ardupilot", out, swap="continuous", cycles=2, after_s=2.0, confirm=lambda q: True, seed=plan.seed
        )
        lw = LiveWatch(w, fleet.links, fleet.targets, EventLog(tmp_path / "log.jsonl"), emit=events.append, replanner=rp)
        fleet.upload()
        fleet.mock(3).silent_after_s = fleet.mock(3).boot_s + 120.0  # lost two minutes into the flight
        lw.run(
            seconds=40, until=lambda w: any(e["event"] == "replan" and e["step"] in ("done", "refused", "failed") for e in events)
        )
    finally:
        fleet.close()
    lost = [e for e in events if e["event"] == "alarm" and e["kind"] == "lost"]
    assert [e["uav"] for e in lost] == [3]
    steps = [e["step"] for e in events if e["event"] == "replan"]
    planned = next(e for e in events if e["event"] == "replan" and e["step"] == "planned")
    if planned["feasible"]:
        assert steps[-1] == "done", steps
        assert steps.count("uploaded") == 2
        new = load_export(out / "replan-1", "ardupilot")
        assert sorted(m.uav_id for m in new) == [1, 2]
        for m in new:
            held = fleet.mock(m.uav_id).mission
            key = [(it.command, it.x_int, it.y_int) for it in m.wire_items()[1:]]
            assert [(it.command, it.x_int, it.y_int) for it in held[1:]] == key  # seq 0: the vehicle's home
        assert sorted(w.vehicles) == [1, 2]
        assert any(e["event"] == "plan" and e["uavs"] == [1, 2] for e in events)
    else:
        assert steps[-1] == "refused" and "INFEASIBLE" in planned["message"]


def test_watch_command_json_and_flown_report(fleet_export, tmp_path, capsys):
    """`uavplan watch --json --until-done` streams visit/state events and writes the log; `report --flown` exits 0."""
    out, plan, scen = fleet_export
    fleet = Fleet(out, autostart=True)
    import threading

    try:
        up = threading.Timer(2.5, fleet.upload)  # once the watch has found the vehicles
        up.start()
        argv = [
            "watch",
            str(out),
            "--json",
            "--until-done",
            "--speed",
            str(SPEED),
            "--seconds",
            "30",
            "--log",
            str(tmp_path / "w.jsonl"),
        ]
        for mk in fleet.mocks:
            argv += ["--connect", mk.url]
        rc = main(argv)
        up.join()
    finally:
        fleet.close()
    assert rc == 0
    evs = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    kinds = {e["event"] for e in evs}
    assert {"start", "visit", "state", "stop"} <= kinds
    # Uploaded after the watch started: a vehicle empty at the start check is checked again when it starts flying.
    last_check = {e["uav"]: e["ok"] for e in evs if e["event"] == "mission-check"}
    assert last_check == {1: True, 2: True, 3: True}
    assert main(["report", str(out), "--flown", str(tmp_path / "w.jsonl"), "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert all(r["visits"] >= 2 and r["late_gaps"] == 0 for r in table["sites"])
    # The same log as a plot: a PNG written where asked (and nothing when the folder is wrong).
    png = tmp_path / "flown.png"
    assert main(["report", str(out), "--flown", str(tmp_path / "w.jsonl"), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"wrote {png}" in text
    assert main(["report", str(out), "--flown", str(tmp_path / "w.jsonl"), "--plot", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert main(["report", str(out / "plan.json"), "--plot", str(png)]) == 2
    assert "give it with --flown LOG" in capsys.readouterr().err


def test_flown_plot_marks_late_and_unseen_sites():
    """plot_flown draws a table with a late site and a site seen once (no gap) without failing, as a PNG."""
    from uavplan.ops.flown import plot_flown

    rows = [
        dict(site=1, name="", period_s=300.0, planned_max_revisit_s=250.0, flown_max_gap_s=320.0),
        dict(site=2, name="", period_s=600.0, planned_max_revisit_s=400.0, flown_max_gap_s=None),
        dict(site=3, name="", period_s=600.0, planned_max_revisit_s=None, flown_max_gap_s=410.0),
    ]
    png = plot_flown({"sites": rows})
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000


def test_run_watch_names_its_parameters_and_the_cli_its_flags(fleet_export, tmp_path, capsys):
    """The library's refusals name run_watch's own values; the same refusal from `uavplan watch` names the flag."""
    from uavplan.errors import UavplanError
    from uavplan.ops.live import WatchOptions, run_watch

    out, *_ = fleet_export
    cases = [
        (WatchOptions(heartbeat_s=0), "heartbeat_s must be > 0, got 0", ["--timeout", "0"], "--timeout must be > 0, got 0.0"),
        (
            WatchOptions(yes=True),
            "yes and allow_infeasible=True apply to replan_on_loss",
            ["--yes"],
            "--yes and --allow-infeasible",
        ),
        (WatchOptions(log_path=tmp_path), f"log_path {tmp_path}: is a folder", ["--log", str(tmp_path)], f"--log {tmp_path}: is"),
    ]
    for options, lib_text, argv, cli_text in cases:
        with pytest.raises(UavplanError, match=lib_text.replace("(", r"\(")) as exc:
            run_watch(out, ["udpin:127.0.0.1:9"], options)
        assert "--" not in str(exc.value)
        assert main(["watch", str(out), "--connect", "udpin:127.0.0.1:9", *argv]) == 2
        assert cli_text in capsys.readouterr().err
    with pytest.raises(UavplanError, match=r"^urls given 2 times for 3 UAVs"):
        run_watch(out, ["udpin:127.0.0.1:9", "udpin:127.0.0.1:10"])
    assert not list(out.glob("watch-*.jsonl"))  # nothing opened, nothing written


def _own_copy(fleet_export, tmp_path) -> Path:
    """The module's plan exported again (with its plan.json) into ``tmp_path/out``: a test that uploads from it
    writes its vehicle record there, not beside the other tests' missions."""
    _, plan, scen = fleet_export
    out = tmp_path / "out"
    files, mans = prepare_export(plan, scen, "ardupilot", swap="continuous", cycles=2)
    write_export(out, files, mans)
    save_plan(plan, out / "plan.json")
    return out


def test_watch_reaches_the_vehicles_the_upload_recorded(fleet_export, tmp_path):
    """Three vehicles with sysids 11-13 behind one link, uploaded with --sysid-map 1=11,2=12,3=13: the upload
    records it, and a watch given no sysid map reaches them through the record (before: UAV 1 = sysid 1, not
    heard), saying so in each target's reason; every vehicle holds its mission and its visits count."""
    import socket

    from uavplan.missions.formats.vehicles import read_vehicles, recorded_sysids
    from uavplan.ops.live import WatchOptions, run_watch

    out = _own_copy(fleet_export, tmp_path)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    url = f"udpin:127.0.0.1:{port}"
    missions = load_export(out, "ardupilot")
    mocks = [
        FlyingAutopilot(
            firmware="ardupilot",
            sysid=10 + m.uav_id,
            home=m.home,
            speed=SPEED / 4,
            autostart=True,
            listen=f"udpout:127.0.0.1:{port}",
        ).start()
        for m in missions
    ]
    events: list[dict] = []
    seen: list = []
    try:
        assert main(["upload", str(out), "--connect", url, "--sysid-map", "1=11,2=12,3=13", "--timeout", "5", "-q"]) == 0
        assert recorded_sysids(read_vehicles(out, "ardupilot")) == {1: 11, 2: 12, 3: 13}
        result = run_watch(
            out,
            [url],
            WatchOptions(speed=SPEED / 4, seconds=6, heartbeat_s=5, log_path=tmp_path / "w.jsonl"),
            emit=events.append,
            on_targets=lambda targets, log: seen.extend(targets),
        )
    finally:
        for mk in mocks:
            mk.stop()
    assert [(t.uav_id, t.sysid, t.reason) for t in seen] == [
        (u, 10 + u, "as uploaded (vehicles-ardupilot.json)") for u in (1, 2, 3)
    ]
    checks = [e for e in events if e["event"] == "mission-check"]
    assert [(e["uav"], e["sysid"], e["ok"]) for e in checks] == [(1, 11, True), (2, 12, True), (3, 13, True)]
    visits = [e for e in events if e["event"] == "visit"]
    assert {e["uav"] for e in visits} == {1, 2, 3}
    assert all(e["sysid"] == 10 + e["uav"] for e in visits)
    assert not any(e["event"] == "alarm" and e["kind"] == "wrong-mission" for e in events)
    assert [t.sysid for t in result.targets] == [11, 12, 13]


def test_a_vehicle_holding_another_uavs_mission_is_never_credited(fleet_export, tmp_path):
    """Sysid 1 holds UAV 2's mission (uploaded to it by hand, verified): the watch's check at its start raises a
    wrong-mission alarm for UAV 1 naming its sysid, whose mission it holds and the fix, and credits none of its
    visits; UAVs 2 and 3 hold theirs and every one of their reached site items is a visit."""
    fleet = Fleet(fleet_export[0], autostart=True)
    events: list[dict] = []
    by_uav = {m.uav_id: m for m in fleet.missions}
    try:
        jobs = [
            FleetJob(t.uav_id, fleet.links[t.url], by_uav[2 if t.uav_id == 1 else t.uav_id], (t.sysid, t.vehicle.compid))
            for t in fleet.targets
        ]
        assert all(r.ok for r in upload_fleet(jobs))
        w, *_ = _watch(fleet_export[0], fleet)
        lw = LiveWatch(w, fleet.links, fleet.targets, EventLog(tmp_path / "log.jsonl"), emit=events.append)
        lw.run(seconds=30, until=lambda w: w.finished())
    finally:
        fleet.close()
    wrong = [e for e in events if e["event"] == "alarm" and e["kind"] == "wrong-mission"]
    assert [e["uav"] for e in wrong] == [1], wrong
    msg = wrong[0]["message"]
    assert "UAV 1 (sysid 1" in msg and "holds UAV 2's mission, not UAV 1's" in msg
    assert "upload the export again" in msg and "order of urls" in msg and "sysid_map" in msg
    checks = {e["uav"]: e["ok"] for e in events if e["event"] == "mission-check"}
    assert checks == {1: False, 2: True, 3: True}
    visits = [e for e in events if e["event"] == "visit"]
    assert not [e for e in visits if e["uav"] == 1]
    assert len(fleet.mock(1).reached_log) > 5  # it did fly (UAV 2's route), reporting items
    want = {
        (m.uav_id, seq, t)
        for m, mk in zip(fleet.missions, fleet.mocks)
        if m.uav_id != 1
        for seq, t in mk.reached_log
        if seq in w.plan.vehicles[m.uav_id].seq_site
    }
    assert {(e["uav"], e["seq"], e["boot_s"]) for e in visits} == want and want
    assert w.snapshot(w.start_t)["vehicles"][0]["mission_ok"] is False


def test_a_loop_behind_on_its_messages_calls_no_heard_vehicle_lost(fleet_export, tmp_path):
    """The patrol's launch checks a mission in the loop's thread and blocks it for seconds on a loaded host; the
    messages of the whole fleet queue meanwhile, and a slow feed cannot drain them within the few tick periods a
    tick waits. Every vehicle kept talking, so none is lost: the tick counts the messages still queued as heard
    (one CI run called both UAVs of a patrol lost for 14 s this way)."""
    fleet = Fleet(fleet_export[0], autostart=True)
    events: list[dict] = []

    class Busy:
        """An actor whose one mission check, 1 s into the run, takes 3 s of wall time."""

        def __init__(self) -> None:
            self.t0 = time.monotonic()
            self.done = False

        def tick(self, lw, now: float) -> None:
            if not self.done and time.monotonic() - self.t0 > 1.0:
                self.done = True
                time.sleep(3.0)

    try:
        w, *_ = _watch(fleet_export[0], fleet, lost_after_s=1.0)
        feed = w.feed

        def slow_feed(*a):
            time.sleep(0.005)  # about 200 messages a second against the mocks' 120: the backlog takes seconds
            return feed(*a)

        w.feed = slow_feed  # type: ignore[method-assign]
        lw = LiveWatch(w, fleet.links, fleet.targets, EventLog(tmp_path / "log.jsonl"), emit=events.append)
        lw.actor = Busy()
        fleet.upload()
        lw.run(seconds=9)
    finally:
        fleet.close()
    assert lw.actor.done
    assert not [e for e in events if e["event"] == "alarm" and e["kind"] == "lost"]
    assert {e["uav"] for e in events if e["event"] == "visit"} == {1, 2, 3}  # the backlog was fed: they flew and were seen


def test_a_reboot_seen_in_the_boot_clock_asks_the_vehicle_for_its_telemetry_again(tmp_path):
    """ArduPilot keeps its stream groups across a boot but not the message intervals the watch asked for, so after a
    battery swap on a link that stayed open it would stream the watch's messages at the groups' 2 Hz. Once the boot
    clock goes back the watch asks that vehicle again; ordinary messages ask nothing."""
    from types import SimpleNamespace

    from tests.ops.test_watch import HOME, _plan, pos

    w = Watch(_plan(), {1: 1}, WatchConfig(lost_after_s=1000.0))
    target = SimpleNamespace(uav_id=1, url="tcp:127.0.0.1:1", sysid=1, vehicle=SimpleNamespace(compid=1))
    lw = LiveWatch(w, {}, [target], EventLog(tmp_path / "log.jsonl"), check_missions=False)
    asked: list = []
    lw.request = lambda uav=None: asked.append(uav)  # type: ignore[method-assign]

    def sent(boot_ms: int):
        m = pos(HOME[0], HOME[1], boot_ms, alt_m=0.0)
        m.get_srcSystem = lambda: 1
        m.get_srcComponent = lambda: 1
        return m

    for boot_ms in (100_000, 101_000, 2_000, 3_000):
        lw._q.put(("msg", target.url, sent(boot_ms), lw.now()))
    lw.run(seconds=0.5)
    assert asked == [None, 1]  # the start asks every vehicle; then UAV 1 once, at its new boot
