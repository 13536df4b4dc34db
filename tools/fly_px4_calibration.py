"""Fly PX4 SITL calibration missions and record small .tlog files for ``uavplan calibrate``.

The PX4 counterpart of the ArduCopter calibration in docs/TIMING.md: take-offs to several
heights, waypoint legs whose turns cover 0-180 degrees at 5, 8, 10 and 12 m/s, stops, landings
from several heights and distances, the battery-swap legs of a continuous mission (LAND ->
NAV_DELAY -> LAND -> next waypoint) and RTL. Each flight is one mission, uploaded with plain
pymavlink (not uavplan's client) and flown in MISSION mode; the log keeps only what calibrate
reads (the mission transfer, MISSION_ITEM_REACHED / MISSION_CURRENT changes, the vehicle clock
around them) plus a position every 2 s, heartbeats and EXTENDED_SYS_STATE on change and status
texts, so a flight is 8-26 KB.

    UAVPLAN_SITL_PX4=.../px4-1.16.0 .venv/bin/python tools/fly_px4_calibration.py [FLIGHT ...] [-o DIR]
    ... tools/fly_px4_calibration.py --route missions/field-6.toml --cycles 2 -o DIR  # an exported plan

Flights: see ``FLIGHTS`` (``--list``); without names, every calibration flight (not the
``probe-*`` ones: missions with MISSION_START / DO_SET_MISSION_CURRENT after the swap, which PX4
1.16 refuses at upload). Output: ``DIR/NAME.tlog`` (default tests/data/flights/px4) and a one-line
summary per flight. A flight ends when PX4 disarms after its last landing, or after ``--stall``
simulated seconds without an item (the recorded swaps-* logs used 60 s, which cut their last
swap; v* 90 s). Only one PX4 SITL runs on a machine (sitl_tests/harness.py takes the lock).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MAVLINK20", "1")

from sitl_tests import harness  # noqa: E402
from sitl_tests.harness import HOME, m  # noqa: E402
from uavplan.model.geo import LocalPlane  # noqa: E402

OUT = ROOT / "tests" / "data" / "flights" / "px4"
NAN = float("nan")
PLANE = LocalPlane(HOME[0], HOME[1])
RADIUS_M = 2.0  # the exporter's acceptance radius (param2)

# Turn sequences (degrees at successive waypoints; the sign alternates to keep the route near
# the base). Every grid angle appears next to itself and next to others, so a(θ) is separable.
TURNS = (0, 0, 45, 45, 90, 90, 135, 135, 180, 180, 90, 0, 135, 45, 180, 0)


@dataclass(frozen=True)
class Flight:
    name: str
    speed: float
    alt: float
    leg_m: float
    turns: tuple[float, ...] = TURNS
    swap_s: float | None = None  # continuous: LAND -> NAV_DELAY -> LAND -> the route again
    second: int = 4  # waypoints flown after the swap
    final: str = "land"  # or "rtl"
    first_dist_m: float = 120.0
    after_swap: str = ""  # "" (the exporter's), "start" (+ MISSION_START), "setcur" (+ DO_SET_MISSION_CURRENT)
    # Swap-leg flights: (altitude m, distance m, bearing deg) of one waypoint per cycle, each cycle
    # LAND -> NAV_DELAY -> LAND -> that waypoint (the after-swap leg) -> LAND.
    swaps: tuple[tuple[float, float, float], ...] = ()


FLIGHTS = {
    f.name: f
    for f in (
        Flight("v05-h20", 5.0, 20.0, 100.0, swap_s=10.0),
        Flight("v08-h40", 8.0, 40.0, 150.0, swap_s=10.0),
        Flight("v10-h60", 10.0, 60.0, 180.0, swap_s=10.0),
        Flight("v12-h30", 12.0, 30.0, 220.0, swap_s=10.0),
        Flight("v10-h25-rtl", 10.0, 25.0, 150.0, turns=(90, 45, 135, 0), final="rtl"),
        Flight(
            "swaps-v8",
            8.0,
            30.0,
            0.0,
            swap_s=15.0,
            swaps=((20.0, 60.0, 0.0), (40.0, 250.0, 70.0), (60.0, 120.0, 140.0), (30.0, 400.0, 210.0), (50.0, 180.0, 280.0)),
        ),
        Flight(
            "swaps-v10",
            10.0,
            30.0,
            0.0,
            swap_s=15.0,
            swaps=((25.0, 150.0, 30.0), (45.0, 300.0, 120.0), (60.0, 60.0, 200.0), (20.0, 220.0, 300.0)),
        ),
        # Short probes of what PX4 does after the swap landing (docs/FORMATS.md).
        Flight("probe-land", 8.0, 10.0, 40.0, turns=(), swap_s=3.0, second=1, first_dist_m=40.0),
        Flight("probe-start", 8.0, 10.0, 40.0, turns=(), swap_s=3.0, second=1, first_dist_m=40.0, after_swap="start"),
        Flight("probe-setcur", 8.0, 10.0, 40.0, turns=(), swap_s=3.0, second=1, first_dist_m=40.0, after_swap="setcur"),
    )
}


def route_xy(f: Flight) -> list[tuple[float, float]]:
    """Waypoint positions (local x east, y north): out from the base, then the turn sequence."""
    heading = math.radians(30.0)
    x, y = f.first_dist_m * math.sin(heading), f.first_dist_m * math.cos(heading)
    pts = [(x, y)]
    for th in f.turns:
        best = None
        for sign in (1.0, -1.0):
            h = heading + sign * math.radians(th)
            nx, ny = x + f.leg_m * math.sin(h), y + f.leg_m * math.cos(h)
            r = math.hypot(nx, ny)
            if best is None or r < best[0]:
                best = (r, h, nx, ny)
        _, heading, x, y = best
        pts.append((x, y))
    return pts


def _item(command: int, frame: int, x: float = 0.0, y: float = 0.0, z: float = 0.0, p1=0.0, p2=0.0, p3=0.0, p4=0.0) -> dict:
    return {
        "command": command,
        "frame": frame,
        "autocontinue": 1,
        "param1": p1,
        "param2": p2,
        "param3": p3,
        "param4": p4,
        "x": int(round(x * 1e7)),
        "y": int(round(y * 1e7)),
        "z": z,
    }


def mission_items(f: Flight) -> list[dict]:
    """PX4 mission items (no home slot), in the exporter's style (docs/FORMATS.md §2)."""
    REL, MIS = m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_FRAME_MISSION
    b = HOME

    def wp(pt):
        lat, lon = PLANE.to_geo(*pt)
        return _item(m.MAV_CMD_NAV_WAYPOINT, REL, lat, lon, f.alt, 0.0, RADIUS_M, 0.0, NAN)

    land = _item(m.MAV_CMD_NAV_LAND, REL, b[0], b[1], 0.0, 0.0, 0.0, 0.0, NAN)
    items = [
        _item(m.MAV_CMD_DO_CHANGE_SPEED, MIS, p1=1.0, p2=f.speed, p3=-1.0),
        _item(m.MAV_CMD_NAV_TAKEOFF, REL, b[0], b[1], f.alt, p4=NAN),
    ]
    if f.swaps:
        items[1]["z"] = f.swaps[0][0]
        for k, (h, d, brg) in enumerate(f.swaps):
            lat, lon = PLANE.to_geo(d * math.sin(math.radians(brg)), d * math.cos(math.radians(brg)))
            if k:
                items += [dict(land), _item(m.MAV_CMD_NAV_DELAY, MIS, p1=f.swap_s), dict(land)]
            items.append(_item(m.MAV_CMD_NAV_WAYPOINT, REL, lat, lon, h, 0.0, RADIUS_M, 0.0, NAN))
        items.append(dict(land))
        return items
    pts = route_xy(f)
    items += [wp(p) for p in pts]
    if f.swap_s is not None:
        items += [dict(land), _item(m.MAV_CMD_NAV_DELAY, MIS, p1=f.swap_s), dict(land)]
        if f.after_swap == "start":  # MISSION_START with the next waypoint as the first item
            items.append(_item(m.MAV_CMD_MISSION_START, MIS, p1=len(items) + 1, p2=0.0))
        elif f.after_swap == "setcur":
            items.append(_item(m.MAV_CMD_DO_SET_MISSION_CURRENT, MIS, p1=len(items) + 1))
        items += [wp(p) for p in pts[: f.second]]
    items.append(dict(land) if f.final == "land" else _item(m.MAV_CMD_NAV_RETURN_TO_LAUNCH, MIS))
    return items


def exported_items(scenario: str, cycles: int, workdir: Path) -> tuple[list[dict], str]:
    """The PX4 mission uavplan exports for a scenario (plan + export --swap continuous)."""
    from sitl_tests.checks import file_items

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    py = sys.executable
    run = lambda *a: subprocess.run([py, "-m", "uavplan", *a], cwd=ROOT, env=env, check=True, capture_output=True)  # noqa: E731
    run("plan", scenario, "-o", str(workdir / "plan"), "-q")
    run(
        "export",
        str(workdir / "plan" / "plan.json"),
        "--firmware",
        "px4",
        "--swap",
        "continuous" if cycles > 1 else "sortie",
        "--cycles",
        str(cycles),
        "-o",
        str(workdir / "export"),
        "-q",
    )
    out = []
    for it in file_items(workdir / "export" / "uav1-px4.waypoints", "px4"):
        out.append(
            _item(it.command, it.frame, it.x_lat, it.y_lon, it.z_m, it.param1, it.param2, it.param3, it.param4)
            | {"autocontinue": int(it.autocontinue)}
        )
    return out, str(workdir / "plan" / "plan.json")


# ----------------------------------------------------------------------------------------------


class TlogWriter:
    """A .tlog: each message as an 8-byte big-endian microsecond timestamp + its MAVLink frame."""

    def __init__(self, path: Path) -> None:
        self.f = open(path, "wb")

    def write(self, msg, ts: float | None = None) -> None:
        buf = msg.get_msgbuf()
        if buf:
            self.f.write(struct.pack(">Q", int((time.time() if ts is None else ts) * 1e6)) + bytes(buf))

    def close(self) -> None:
        self.f.close()


class Recorder:
    """Reads the vehicle, keeps what calibrate needs, and writes it to the log."""

    TRACE_S = 1.0

    def __init__(self, g: harness.Gcs, log: TlogWriter) -> None:
        self.g, self.log = g, log
        self.boot_s = 0.0
        self.reached: list[tuple[int, float]] = []
        self.current = None
        self.hb = None
        self.armed = False
        self.landed_state = None
        self.texts: list[str] = []
        self._clock = None  # (ts, msg, written)
        self._clock_next = False
        self._trace_t = -1e9
        self._hb_t = 0.0
        self.rel_alt = 0.0

    def send(self, msg) -> None:
        self.g.c.mav.send(msg)
        self.log.write(msg)

    def _write_clock(self) -> None:
        if self._clock is not None and not self._clock[2]:
            self.log.write(self._clock[1], self._clock[0])
            self._clock = (self._clock[0], self._clock[1], True)

    def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if time.monotonic() - self._hb_t >= 1.0:
                self.g.c.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self._hb_t = time.monotonic()
            msg = self.g.c.recv_match(blocking=True, timeout=0.1)
            if msg is None or msg.get_srcSystem() != self.g.target[0]:
                continue
            self.on(msg, time.time())

    def on(self, msg, ts: float) -> None:
        t = msg.get_type()
        if t == "SYSTEM_TIME":
            self.boot_s = max(self.boot_s, msg.time_boot_ms / 1000.0)
            self._clock = (ts, msg, False)
            if self._clock_next:
                self._write_clock()
                self._clock_next = False
            return
        if t == "GLOBAL_POSITION_INT":
            self.rel_alt = msg.relative_alt / 1000.0
            if msg.time_boot_ms / 1000.0 - self._trace_t >= self.TRACE_S:
                self._trace_t = msg.time_boot_ms / 1000.0
                self.log.write(msg, ts)
            return
        if t == "MISSION_ITEM_REACHED":
            if not self.reached or self.reached[-1][0] != msg.seq:
                self.reached.append((msg.seq, self.boot_s))
                self._write_clock()
                self.log.write(msg, ts)
                self._clock_next = True
            return
        if t == "MISSION_CURRENT":
            if msg.seq != self.current:
                self.current = msg.seq
                self._write_clock()
                self.log.write(msg, ts)
                self._clock_next = True
            return
        if t == "HEARTBEAT":
            if msg.autopilot == m.MAV_AUTOPILOT_INVALID:
                return
            self.armed = bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
            key = (msg.base_mode, msg.custom_mode, msg.system_status)
            if key != self.hb:
                self.hb = key
                self._write_clock()
                self.log.write(msg, ts)
                self._clock_next = True
            return
        if t == "EXTENDED_SYS_STATE":
            if msg.landed_state != self.landed_state:
                self.landed_state = msg.landed_state
                self._write_clock()
                self.log.write(msg, ts)
                self._clock_next = True
            return
        if t in ("STATUSTEXT", "HOME_POSITION", "MISSION_ACK", "MISSION_REQUEST", "MISSION_REQUEST_INT", "COMMAND_ACK"):
            if t == "STATUSTEXT":
                self.texts.append(msg.text)
            self.log.write(msg, ts)

    def wait(self, types, timeout: float, cond=lambda x: True):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = self.g.c.recv_match(blocking=True, timeout=0.1)
            if msg is None or msg.get_srcSystem() != self.g.target[0]:
                continue
            self.on(msg, time.time())
            if msg.get_type() in types and cond(msg):
                return msg
        return None

    def upload(self, items: list[dict]) -> int:
        mav = self.g.c.mav
        tgt = self.g.target
        self.send(mav.mission_count_encode(*tgt, len(items), m.MAV_MISSION_TYPE_MISSION))
        end = time.monotonic() + 60
        while time.monotonic() < end:
            msg = self.wait(("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"), 3.0)
            if msg is None:
                raise RuntimeError("upload stalled")
            if msg.get_type() == "MISSION_ACK":
                return msg.type
            d = items[msg.seq]
            self.send(
                mav.mission_item_int_encode(
                    *tgt,
                    msg.seq,
                    d["frame"],
                    d["command"],
                    0,
                    d["autocontinue"],
                    d["param1"],
                    d["param2"],
                    d["param3"],
                    d["param4"],
                    d["x"],
                    d["y"],
                    d["z"],
                    m.MAV_MISSION_TYPE_MISSION,
                )
            )
        raise RuntimeError("upload did not end")

    def command(self, cmd: int, *params: float, timeout: float = 3.0):
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self.g.c.mav.command_long_encode(*self.g.target, cmd, 0, *p))
        ack = self.wait(("COMMAND_ACK",), timeout, lambda a: a.command == cmd)
        return None if ack is None else ack.result


KEEP = {
    "MISSION_COUNT",
    "MISSION_ITEM_INT",
    "MISSION_ITEM_REACHED",
    "MISSION_CURRENT",
    "MISSION_SET_CURRENT",
    "SYSTEM_TIME",
    "HEARTBEAT",
    "EXTENDED_SYS_STATE",
    "STATUSTEXT",
    "COMMAND_LONG",
    "COMMAND_ACK",
}


def compact(path: Path, trace_s: float = 2.0) -> int:
    """Rewrite a recorded .tlog keeping what calibrate reads, the first HOME_POSITION and a
    position trace every ``trace_s`` simulated seconds; returns the new size in bytes."""
    from pymavlink import mavutil

    conn = mavutil.mavlogfile(str(path), robust_parsing=True)
    out = bytearray()
    home = False
    last_trace = -1e9
    while True:
        msg = conn.recv_match()
        if msg is None:
            break
        t = msg.get_type()
        keep = t in KEEP
        if t == "HOME_POSITION" and not home:
            keep = home = True
        if t == "GLOBAL_POSITION_INT" and msg.time_boot_ms / 1000.0 - last_trace >= trace_s:
            keep, last_trace = True, msg.time_boot_ms / 1000.0
        if keep:
            out += struct.pack(">Q", int(msg._timestamp * 1e6)) + bytes(msg.get_msgbuf())
    conn.close()
    tmp = path.with_suffix(".tmp")
    tmp.write_bytes(bytes(out))
    tmp.replace(path)
    return len(out)


def fly(items: list[dict], tlog: Path, wall_limit_s: float, stall_s: float, restart_after_s: float | None = None) -> dict:
    """Start PX4, upload, fly in MISSION mode, record; returns a summary."""
    v = harness.start_px4()
    try:
        g = harness.Gcs(v.url, v.sysid)
        log = TlogWriter(tlog)
        rec = Recorder(g, log)
        try:
            tgt = g.target
            g.c.mav.request_data_stream_send(*tgt, m.MAV_DATA_STREAM_ALL, 10, 1)
            for msg_id, hz in (
                (m.MAVLINK_MSG_ID_SYSTEM_TIME, 10),
                (m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 5),
                (m.MAVLINK_MSG_ID_MISSION_CURRENT, 10),
                (m.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 10),
            ):
                g.c.mav.command_long_send(*tgt, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 1e6 / hz, 0, 0, 0, 0, 0)
            g.c.mav.command_long_send(*tgt, m.MAV_CMD_REQUEST_MESSAGE, 0, m.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
            rec.pump(2.0)
            ack = rec.upload(items)
            if ack != m.MAV_MISSION_ACCEPTED:
                raise RuntimeError(f"mission rejected (ack {ack})\n" + v.console_tail())
            end = time.monotonic() + 120
            while True:
                rec.command(m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4)
                if rec.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED:
                    break
                if time.monotonic() > end:
                    raise RuntimeError("PX4 would not arm: " + " | ".join(rec.texts[-5:]))
                rec.pump(1.0)
            end = time.monotonic() + wall_limit_s
            seen_air = False
            cmds = {i: d["command"] for i, d in enumerate(items)}
            ground_since, restarts = None, []
            while time.monotonic() < end:
                rec.pump(0.3)
                stuck = (
                    restart_after_s is not None
                    and rec.armed
                    and cmds.get(rec.current) == m.MAV_CMD_NAV_WAYPOINT
                    and rec.landed_state == m.MAV_LANDED_STATE_ON_GROUND
                )
                ground_since = (ground_since or rec.boot_s) if stuck else None
                if stuck and rec.boot_s - ground_since > restart_after_s:
                    # The operator's way out (docs/TIMING.md, "PX4"): HOLD (PX4 disarms on the
                    # ground), MISSION again, arm: the mission is activated anew and climbs first.
                    restarts.append((rec.current, round(rec.boot_s, 1)))
                    rec.command(m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 3)
                    t_end = time.monotonic() + 20
                    while rec.armed and time.monotonic() < t_end:
                        rec.pump(0.3)
                    rec.command(m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4)
                    rec.pump(0.5)
                    rec.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                    rec.pump(1.0)
                    ground_since = None
                    continue
                seen_air = seen_air or len(rec.reached) > 1
                if seen_air and not rec.armed:
                    break
                idle = rec.boot_s - (rec.reached[-1][1] if rec.reached else rec.boot_s)
                if rec.reached and idle > stall_s:
                    break
            rec.pump(1.0)
        finally:
            log.close()
            g.close()
        return {
            "reached": rec.reached,
            "armed_at_end": rec.armed,
            "restarts": restarts,
            "texts": rec.texts[-8:],
            "bytes": compact(tlog),
        }
    finally:
        v.stop()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("flights", nargs="*", help="flight names (default: all); --list shows them")
    ap.add_argument("-o", "--out", default=str(OUT))
    ap.add_argument("--list", action="store_true")
    ap.add_argument("--route", help="fly this scenario's exported PX4 mission instead (plan + export)")
    ap.add_argument("--cycles", type=int, default=2)
    ap.add_argument("--name", help="log name for --route (default: scenario name + cycles)")
    ap.add_argument("--stall", type=float, default=120.0, help="stop after this long (simulated s) without an item")
    ap.add_argument("--wall", type=float, default=900.0)
    ap.add_argument(
        "--restart-after",
        type=float,
        default=None,
        metavar="S",
        help="when PX4 sits on the ground with a waypoint current for S simulated s: HOLD, MISSION, arm",
    )
    ap.add_argument("--compact", nargs="+", metavar="TLOG", help="only shrink these recorded logs (as after a flight)")
    args = ap.parse_args(argv)
    if args.compact:
        for p in args.compact:
            print(p, compact(Path(p)), "bytes")
        return 0
    if args.list:
        for f in FLIGHTS.values():
            print(f"{f.name}: {len(mission_items(f))} items, v {f.speed:g}, h {f.alt:g}, legs {f.leg_m:g} m, {f.final}")
        return 0
    if reason := harness.px4_skip_reason():
        print(reason, file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = []
    if args.route:
        tmp = Path(tempfile.mkdtemp(prefix="uavplan-px4cal-"))
        items, _ = exported_items(args.route, args.cycles, tmp)
        name = args.name or f"{Path(args.route).stem}-c{args.cycles}"
        jobs.append((name, items))
    else:
        unknown = [n for n in args.flights if n not in FLIGHTS]
        if unknown:
            print(f"unknown flight(s) {', '.join(unknown)}; --list shows them", file=sys.stderr)
            return 2
        for n in args.flights or [n for n in FLIGHTS if not n.startswith("probe-")]:
            jobs.append((n, mission_items(FLIGHTS[n])))
    failed = 0
    for name, items in jobs:
        t0 = time.monotonic()
        try:
            res = fly(items, out / f"{name}.tlog", args.wall, args.stall, args.restart_after)
        except RuntimeError as exc:
            print(f"{name}: {str(exc).splitlines()[0]}", file=sys.stderr, flush=True)
            failed += 1
            continue
        res["wall_s"] = round(time.monotonic() - t0)
        res["items"] = len(items)
        print(name, json.dumps(res), flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
