"""What watching costs: `uavplan watch` of 10 vehicles streaming telemetry at 10 Hz, CPU share of one core.

    .venv/bin/python benchmarks/bench_watch.py              # 30 s per load
    .venv/bin/python benchmarks/bench_watch.py --seconds 60

A 30-site / 10-UAV scenario (copter timing) is planned and exported for ArduPilot (continuous,
3 cycles). Ten flying mock vehicles run in a separate process (`uavplan mock-autopilot --fly
--vehicles 10 --autostart`, real time), all sending to one UDP port, as a telemetry radio or
router would deliver them. The missions are uploaded through that link, then this process
watches it with the library (``uavplan.ops.live.LiveWatch`` on one shared link, 4 ticks a
second, the event log written) and its CPU time (user + system, all its threads) is divided by
the wall time. Two loads:

- ``watch streams``: what the mocks send, at 10 Hz each: GLOBAL_POSITION_INT, SYS_STATUS,
  MISSION_CURRENT, EXTENDED_SYS_STATE, plus heartbeats and the mission events (~42 msg/s per vehicle);
- ``watch streams + the map``: the same, with the map served and its event stream read by another process;
- ``+ full ArduPilot set``: a second process adds, for each of the 10 sysids, the 26 other
  messages ArduCopter 4.5.6 SITL streamed at 10 Hz when asked for MAV_DATA_STREAM_ALL
  (tools/record_flight.py: ATTITUDE, VFR_HUD, RAW_IMU, ...): ~300 msg/s per vehicle, 3000 in all.

Target (issue 16): under 10 % of one core. A third load serves the operator's map as ``--web`` does, with one
page's event stream open (issue 28's target: at most 5 % of one core more than the watch alone). The script prints the load average before and after;
the machine is shared, so the figures are an upper bound.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

SCENARIO = """
name = "bench-watch-30x10"
[base]
lat = -35.363261
lon = 149.165230
alt_amsl_m = 584.0
[fleet]
uavs = 10
speed_mps = 8.0
swap_s = 15.0
steps = 5
altitude_m = 20.0
altitude_step_m = 2.0
timing = "copter"
[planner]
seed = 0
pop_size = 40
generations = 10
"""

# The other messages ArduCopter streamed at 10 Hz with MAV_DATA_STREAM_ALL (recorded flight).
EXTRA = (
    "RAW_IMU ATTITUDE POWER_STATUS MEMINFO NAV_CONTROLLER_OUTPUT VFR_HUD SERVO_OUTPUT_RAW RC_CHANNELS "
    "SCALED_IMU2 SCALED_IMU3 SCALED_PRESSURE SCALED_PRESSURE2 GPS_RAW_INT SYSTEM_TIME AHRS SIMSTATE AHRS2 "
    "TERRAIN_REPORT EKF_STATUS_REPORT VIBRATION BATTERY_STATUS ESC_TELEMETRY_1_TO_4 WIND LOCAL_POSITION_NED "
    "POSITION_TARGET_GLOBAL_INT"
).split()

GENERATOR = r"""
import os, socket, sys, time
os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mav
port, names, hz, seconds = int(sys.argv[1]), sys.argv[2].split(","), float(sys.argv[3]), float(sys.argv[4])
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
class W:
    def write(self, b): s.sendto(bytes(b), ("127.0.0.1", port))
pkts = []
for sid in range(1, 11):
    m = mav.MAVLink(W(), srcSystem=sid, srcComponent=1)
    for n in names:
        cls = getattr(mav, "MAVLink_" + n.lower() + "_message")
        kw = {}
        for f in cls.fieldnames:
            t = cls.fieldtypes[cls.fieldnames.index(f)]
            ln = cls.array_lengths[cls.ordered_fieldnames.index(f)]
            kw[f] = b"" if t == "char" else ([0] * ln if ln else 0)
        pkts.append((m, cls(**kw)))
end = time.monotonic() + seconds
nxt = time.monotonic()
while time.monotonic() < end:
    for m, msg in pkts:
        m.send(msg)
    nxt += 1.0 / hz
    time.sleep(max(0.0, nxt - time.monotonic()))
"""


def _free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _prepare(tmp: Path) -> Path:
    import random

    from uavplan.planning.allocate import balance
    from uavplan.missions.formats import prepare_export, write_export
    from uavplan.planning.plan import save_plan
    from uavplan.model.scenario import load_scenario

    rnd = random.Random(0)
    text = SCENARIO
    for i in range(1, 31):
        text += f"[[nodes]]\nid = {i}\nx_m = {rnd.uniform(-400, 400):.1f}\ny_m = {rnd.uniform(-400, 400):.1f}\nperiod_s = 900\n"
    (tmp / "bench.toml").write_text(text)
    scen = load_scenario(tmp / "bench.toml")
    plan = balance(scen, seed=0)
    out = tmp / "out"
    files, mans = prepare_export(plan, scen, "ardupilot", swap="continuous", cycles=3)
    write_export(out, files, mans)
    save_plan(plan, out / "plan.json")
    return out


def _measure(out: Path, port: int, seconds: float, web: bool = False) -> dict:
    """The watch's CPU share; ``web``: with the operator's map served (issue 28) and a page's event stream read by
    another process (curl, as a browser would: each tick's state as a server-sent event)."""
    from uavplan.link import connect
    from uavplan.link.fleet import assign_targets
    from uavplan.ops.live import EventLog, LiveWatch
    from uavplan.ops.watch import Watch, WatchConfig, load_watch_plan

    wp, *_ = load_watch_plan(out, "ardupilot")
    url = f"udpin:127.0.0.1:{port}"
    link = connect(url)
    counts: dict[str, int] = {}
    try:
        targets = assign_targets([(u, url) for u in sorted(wp.vehicles)], {url: link})
        w = Watch(wp, {t.uav_id: t.sysid for t in targets}, WatchConfig(), now=time.monotonic())
        events = 0

        def emit(e):
            nonlocal events
            events += 1

        server = reader = None
        if web:
            from uavplan.ops.webmap import MapServer, map_data
            from uavplan.planning.plan import load_plan

            plan, scen = load_plan(out / "plan.json")
            server = MapServer(map_data(plan, scen), live=True).start()

        def emit_all(e):
            emit(e)
            if server is not None:
                server.event(e)

        lw = LiveWatch(w, {url: link}, targets, EventLog(out / "bench-watch.jsonl"), emit=emit_all)
        if server is not None:
            lw.observers.append(server.update)
            reader = subprocess.Popen(["curl", "-sN", server.url + "events"], stdout=subprocess.DEVNULL)
        c0, t0 = time.process_time(), time.monotonic()
        lw.run(seconds=seconds)
        cpu, wall = time.process_time() - c0, time.monotonic() - t0
        if reader is not None:
            reader.terminate()
            reader.wait(10)
        if server is not None:
            server.stop()
        # Messages per second on the link (all types), counted over one second after the run.
        box = link.inbox(None)  # for the message count only
        time.sleep(1.0)
        n = box.drain()
        box.close()
        snap = w.snapshot(time.monotonic())
        flying = sum(1 for v in snap["vehicles"] if v["state"] == "flying")
        visits = sum(s["visits"] for s in snap["sites"])
    finally:
        link.close()
    counts["msgs_per_s"] = n
    return {"cpu_pct": 100.0 * cpu / wall, "wall_s": wall, "events": events, "flying": flying, "visits": visits, **counts}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=30.0)
    a = ap.parse_args()
    print(f"python {sys.version.split()[0]}, load average before {os.getloadavg()}")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with tempfile.TemporaryDirectory(prefix="bench-watch-") as td:
        tmp = Path(td)
        out = _prepare(tmp)
        port = _free_port()
        mocks = subprocess.Popen(
            [sys.executable, "-m", "uavplan", "mock-autopilot", "--fly", "--autostart", "--firmware", "ardupilot"]
            + ["--vehicles", "10", "--listen", f"udpout:127.0.0.1:{port}", "--seconds", str(4 * a.seconds + 120), "-q"],
            env=env,
            stdout=subprocess.DEVNULL,
        )
        try:
            time.sleep(2.0)
            up = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "uavplan",
                    "upload",
                    str(out),
                    "--firmware",
                    "ardupilot",
                    "--connect",
                    f"udpin:127.0.0.1:{port}",
                    "-q",
                ],
                env=env,
                capture_output=True,
                text=True,
            )
            if up.returncode:
                print(up.stdout, up.stderr)
                return 1
            rows = [("watch streams", _measure(out, port, a.seconds))]
            rows.append(("watch streams + the map (--web) with a page open", _measure(out, port, a.seconds, web=True)))
            gen = subprocess.Popen(
                [sys.executable, "-c", GENERATOR, str(port), ",".join(EXTRA), "10", str(a.seconds + 10)], env=env
            )
            try:
                time.sleep(1.0)
                rows.append(("+ full ArduPilot set", _measure(out, port, a.seconds)))
            finally:
                gen.terminate()
                gen.wait(10)
        finally:
            mocks.terminate()
            mocks.wait(10)
    print(f"load average after {os.getloadavg()}")
    print("| load | vehicles | msg/s received | watch CPU (% of one core) | events | visits | wall (s) |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, r in rows:
        print(f"| {name} | 10 | {r['msgs_per_s']} | {r['cpu_pct']:.1f} | {r['events']} | {r['visits']} | {r['wall_s']:.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
