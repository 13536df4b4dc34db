"""uavplan watch against three real ArduCopter 4.5.6 SITL vehicles flying a continuous 3-UAV plan.

The vehicles are flown by a plain pymavlink client on their SERIAL1 port (arm, AUTO,
MISSION_START), which also records every MISSION_ITEM_REACHED with the vehicle's time_boot_ms
(sitl_tests/checks.py), independently of uavplan. `uavplan watch` runs as a user runs it, on
SERIAL0, with --replan-on-loss --yes. One instance is killed mid-flight: the watch must raise the
lost alarm, replan for the other two, and the other two must hold the new missions.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sitl_tests import harness
from sitl_tests.checks import Telemetry, command, compare_download, file_items, m
from sitl_tests.conftest import ROOT, export_continuous, uavplan

pytestmark = pytest.mark.sitl


class Pilot(threading.Thread):
    """Arms one vehicle, starts its mission and records what it reports, on its SERIAL1 link."""

    def __init__(self, v) -> None:
        super().__init__(daemon=True, name=f"pilot {v.sysid}")
        self.v = v
        self.stop = threading.Event()
        self.started = threading.Event()
        self.tel: Telemetry | None = None
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            with harness.Gcs(self.v.extra_urls[0], self.v.sysid) as g:
                self.tel = tel = Telemetry(g)
                tel.request_streams(10)
                tel.arm(lambda: g.c.set_mode("GUIDED"), 90, f"ArduCopter {self.v.sysid}")
                g.c.set_mode("AUTO")
                tel.pump(0.5)
                assert command(g, m.MAV_CMD_MISSION_START, 0, 0) == m.MAV_RESULT_ACCEPTED
                self.started.set()
                while not self.stop.is_set() and self.v.alive():
                    tel.pump(0.5)
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            self.error = exc
            self.started.set()


def _watch_process(args: list[str]) -> tuple[subprocess.Popen, list[dict], threading.Thread]:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.Popen(
        [sys.executable, "-m", "uavplan", "watch", *args],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    events: list[dict] = []

    def read() -> None:
        for line in p.stdout:
            try:
                events.append(json.loads(line))
            except json.JSONDecodeError:
                pass

    th = threading.Thread(target=read, daemon=True)
    th.start()
    p.err_lines = []  # type: ignore[attr-defined]

    def read_err() -> None:
        for line in p.stderr:
            p.err_lines.append(line)  # type: ignore[attr-defined]

    threading.Thread(target=read_err, daemon=True).start()
    return p, events, th


def _diag(p, events: list[dict]) -> str:
    """What the watch said besides visits, and its stderr: for a failing assertion."""
    lines = [json.dumps(e)[:300] for e in events if e["event"] not in ("visit",)]
    return "\n".join(lines[-40:]) + "\n--- stderr ---\n" + "".join(p.err_lines[-30:])


def _read_log(path: Path) -> list[dict]:
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError:
        return []
    out = []
    for line in lines:
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            pass  # a line being written
    return out


def _wait(cond, seconds: float) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.2)
    return cond()


def _stored_mission(ardupilot, v, sysid: int):
    """The mission vehicle ``v`` holds, read by the plain client on SERIAL2 (a link nobody used).

    Seen in about 1 of 5 runs on a loaded 2-core host: after the watch has ended, an ArduCopter SITL of this test
    sends nothing on any port (its console stops logging connections). The stored mission is then read after a
    restart without wipe (ArduPilot keeps it in eeprom.bin, as a real vehicle keeps it across a reboot), so the
    check stays an independent read of what is on board; the restart is printed."""
    try:
        with harness.Gcs(v.extra_urls[-1], sysid, tries=1) as g:
            return g.download()
    except RuntimeError as exc:
        print(f"sysid {sysid}: {exc}; restarting it without wipe to read its stored mission")
    wd, inst = v.workdir, v.instance
    v.stop(remove=False)
    v2 = ardupilot(sysid=sysid, workdir=wd, wipe=False, instance=inst)
    with harness.Gcs(v2.url, sysid) as g:
        return g.download()


def test_watch_three_vehicles_visits_lost_alarm_and_replan(ardupilot, tmp_path):
    """Watch's visits are the vehicles' MISSION_ITEM_REACHED stamps (time_boot_ms, within one 10 Hz tick);
    killing UAV 3 raises the lost alarm; the replan is uploaded to, verified on and flown by UAVs 1 and 2."""
    d = tmp_path / "fleet"
    # plan.json beside the missions (watch reads both); the missions continuous, 2 cycles
    uavplan("plan", "missions/field-9x3.toml", "--firmware", "ardupilot", "-o", str(d), "-q", check=True)
    export_continuous(d / "plan.json", d, "ardupilot", 2)
    vs = [ardupilot(sysid=n) for n in (1, 2, 3)]
    connect = [a for v in vs for a in ("--connect", v.url)]
    up = uavplan("upload", str(d), "--firmware", "ardupilot", "--timeout", "30", *connect)
    assert up.returncode == 0, up.stdout + up.stderr
    log = tmp_path / "watch.jsonl"
    p, events, reader = _watch_process(
        [str(d), "--firmware", "ardupilot", *connect, "--speed", str(harness.AP_SPEEDUP), "--json", "--timeout", "30"]
        + ["--lost-after-s", "2", "--replan-on-loss", "--replan-after-s", "2", "--yes", "--seconds", "240", "--log", str(log)]
    )
    pilots = [Pilot(v) for v in vs]
    try:
        assert _wait(lambda: any(e["event"] == "start" for e in events), 60), _diag(p, events)
        for pl in pilots:
            pl.start()
        for pl in pilots:
            assert pl.started.wait(120) and pl.error is None, pl.error
        logged = lambda: _read_log(log)  # noqa: E731
        visits3 = lambda: [e for e in logged() if e["event"] == "visit" and e["uav"] == 3]  # noqa: E731
        assert _wait(lambda: len(visits3()) >= 2, 120), "UAV 3 visited no sites"
        vs[2].kill()
        killed_at = time.monotonic()
        assert _wait(
            lambda: any(e["event"] == "replan" and e["step"] in ("done", "refused", "failed", "declined") for e in logged()), 90
        ), _diag(p, logged())
        # the survivors fly the new missions: wait for a visit of a new-mission item by each
        done_t = max(e["t"] for e in logged() if e["event"] == "replan")
        assert _wait(lambda: {e["uav"] for e in logged() if e["event"] == "visit" and e["t"] > done_t} >= {1, 2}, 120)
    finally:
        p.send_signal(signal.SIGTERM)  # (SIGINT may be ignored: a background job's children inherit that)
        try:
            p.wait(20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(10)
        reader.join(5)
        for pl in pilots:
            pl.stop.set()
        for pl in pilots:
            pl.join(10)
    streamed = len(events)
    events = _read_log(log)
    err = _diag(p, events)  # the event log: every event, flushed line by line
    assert streamed >= len(events) // 2, "--json streamed few events"
    lost = [e for e in events if e["event"] == "alarm" and e["kind"] == "lost"]
    assert [e["uav"] for e in lost] == [3], err
    steps = [(e["step"], e.get("uav")) for e in events if e["event"] == "replan"]
    planned = next(e for e in events if e["event"] == "replan" and e["step"] == "planned")
    assert planned["survivors"] == [1, 2]
    assert planned["feasible"], planned["message"]  # field-9x3's periods leave room for two UAVs
    assert ("uploaded", 1) in steps and ("uploaded", 2) in steps and steps[-1][0] == "done", steps
    new = d / "replan-1"
    for n, v in ((1, vs[0]), (2, vs[1])):
        got = _stored_mission(ardupilot, v, n)
        assert compare_download(file_items(new / f"uav{n}-ardupilot.waypoints", "ardupilot"), got, "ardupilot") == []
    # visits == reached stamps of the plain listener (another link: within one 10 Hz tick)
    reached = {pl.v.sysid: pl.tel.reached for pl in pilots}
    n_checked = 0
    for e in events:
        if e["event"] != "visit":
            continue
        stamps = [t for s, t in reached[e["uav"]] if s == e["seq"]]
        assert stamps, (
            f"watch saw UAV {e['uav']} reach item {e['seq']} ({e}), the vehicle's own link did not: {reached[e['uav']]}; "
            f"the watch's events of UAV {e['uav']}: {[x for x in events if x.get('uav') == e['uav'] and x['event'] != 'state']}"
        )
        assert min(abs(t - e["boot_s"]) for t in stamps) <= 0.15, (e, stamps)
        n_checked += 1
    assert n_checked >= 6
    print(f"{n_checked} visits checked; lost alarm {lost[0]['t']:.0f}; replan steps {steps}; killed {killed_at:.0f}")


@pytest.mark.xdist_group("px4")
def test_watch_px4_one_vehicle_visits_equal_reached_stamps(px4, tmp_path):
    """One PX4 1.16 SITL vehicle flies field-6 as a sortie under the watch (library, on PX4's one GCS link):
    every waypoint is one visit (PX4's repeated reports de-duplicated), stamped as a plain recorder on
    the same link stamps the vehicle's MISSION_ITEM_REACHED, and the vehicle ends landed and disarmed."""
    from uavplan.link import connect
    from uavplan.link.fleet import assign_targets
    from uavplan.ops.live import EventLog, LiveWatch
    from uavplan.ops.watch import Watch, WatchConfig, load_watch_plan

    d = tmp_path / "px4"
    uavplan("plan", "missions/field-6.toml", "--firmware", "px4", "-o", str(d), "-q", check=True)
    v = px4()
    up = uavplan("upload", str(d), "--connect", v.url, "--firmware", "px4", "--timeout", "30")
    assert up.returncode == 0, up.stdout + up.stderr
    wp, *_ = load_watch_plan(d, "px4")
    events: list[dict] = []
    reached: list[tuple[int, float]] = []
    with connect(v.url) as link:
        targets = assign_targets([(1, v.url)], {v.url: link}, timeout_s=30)
        sid, comp = targets[0].sysid, targets[0].vehicle.compid
        w = Watch(
            wp,
            {1: sid},
            WatchConfig(time_scale=harness.PX4_SPEEDUP),
            now=time.monotonic() * harness.PX4_SPEEDUP,
            compids={1: comp},
        )
        lw = LiveWatch(w, {v.url: link}, targets, EventLog(tmp_path / "px4.jsonl"), emit=events.append)
        box = link.inbox(sid, comp)  # the independent recorder: latest time_boot_ms, reached de-duplicated
        stop = threading.Event()

        def record() -> None:
            boot = 0
            while not stop.is_set():
                msg = box.get(("MISSION_ITEM_REACHED", "GLOBAL_POSITION_INT", "SYS_STATUS", "ATTITUDE", "SYSTEM_TIME"), 0.2)
                if msg is None:
                    continue
                if msg.get_type() == "MISSION_ITEM_REACHED":
                    if not reached or reached[-1][0] != msg.seq:
                        reached.append((msg.seq, boot / 1000.0))
                elif getattr(msg, "time_boot_ms", None) is not None:
                    boot = max(boot, msg.time_boot_ms)

        rec = threading.Thread(target=record, daemon=True)
        rec.start()
        watcher = threading.Thread(target=lambda: lw.run(seconds=400, until=lambda w: w.finished()), daemon=True)
        watcher.start()

        def cmd(command: int, *p: float) -> int | None:
            with link.inbox(sid, types=("COMMAND_ACK",)) as acks:
                link.send(link.mav.command_long_encode(sid, comp, command, 0, *(list(p) + [0.0] * (7 - len(p)))))
                a = acks.get(("COMMAND_ACK",), 3.0)
                return None if a is None else a.result

        end = time.monotonic() + 120
        while time.monotonic() < end:  # Mission mode (AUTO.MISSION), then arm: PX4 takes off and flies it
            cmd(m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4)
            if cmd(m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED:
                break
            time.sleep(1.0)
        else:
            pytest.fail("PX4 would not arm\n" + v.console_tail())
        watcher.join(420)
        stop.set()
        rec.join(5)
    visits = [e for e in events if e["event"] == "visit"]
    seq_site = wp.vehicles[1].seq_site
    want = [(s, t) for s, t in reached if s in seq_site]
    print("PX4 reached:", reached)
    assert [e["seq"] for e in visits] == [s for s, _ in want] == sorted(seq_site), repr((reached, [e["seq"] for e in visits]))
    for e, (_, t) in zip(visits, want):
        assert abs(e["boot_s"] - t) <= 0.15, (e, t)
    assert w.finished(), "the vehicle did not land and disarm at the end"
    print("PX4 visits:", [(e["seq"], e["site"], e["boot_s"]) for e in visits])
