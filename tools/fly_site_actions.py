"""Fly site actions (hold, gimbal, photo, heading) on a real SITL autopilot and record what it says.

Issue 26: before uavplan writes actions at each site visit we measure, on the real flight stacks,
which messages show each photo (CAMERA_FEEDBACK, CAMERA_IMAGE_CAPTURED, MISSION_ITEM_REACHED),
how MISSION_CURRENT moves through the DO items, and how long a waypoint's hold really lasts.

    UAVPLAN_SITL_ARDUPILOT=…/arducopter .venv/bin/python tools/fly_site_actions.py ardupilot \\
        tests/data/autopilots/ardupilot-actions-flight.json [--camera servo|relay|none]
    UAVPLAN_SITL_PX4=…/px4-folder .venv/bin/python tools/fly_site_actions.py px4 OUT.json

The mission (plain pymavlink upload, independent of uavplan's client) visits four sites around
home, 60 m apart, at 20 m:

- site A: NAV_WAYPOINT hold 10 s, then DO_MOUNT_CONTROL (pitch -45), IMAGE_START_CAPTURE (one photo);
- site B: NAV_WAYPOINT hold 10 s, then DO_GIMBAL_MANAGER_PITCHYAW (pitch -90), DO_DIGICAM_CONTROL (shutter);
- site C: NAV_WAYPOINT hold 10 s, then DO_MOUNT_CONTROL (pitch -30), IMAGE_START_CAPTURE and
  DO_DIGICAM_CONTROL (two photos);
- site D: NAV_WAYPOINT hold 0, then (ArduPilot) CONDITION_YAW 90 / (PX4) the waypoint's yaw 90,
  DO_MOUNT_CONTROL, IMAGE_START_CAPTURE, then NAV_LOITER_TIME 10 s at the same place;

then RTL. Every message of the types in KEEP is written with the vehicle's time (time_boot_ms of
the latest SYSTEM_TIME / position message) to a JSON timeline, with a summary.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl_tests import harness  # noqa: E402
from sitl_tests.checks import Telemetry, command, m  # noqa: E402
from sitl_tests.harness import HOME  # noqa: E402

KEEP = {
    "HEARTBEAT": ("base_mode", "custom_mode", "system_status"),
    "MISSION_CURRENT": ("seq", "total", "mission_state"),
    "MISSION_ITEM_REACHED": ("seq",),
    "CAMERA_FEEDBACK": ("time_usec", "img_idx", "cam_idx", "flags", "lat", "lng", "alt_rel", "completed_captures"),
    "CAMERA_IMAGE_CAPTURED": ("time_boot_ms", "image_index", "capture_result", "camera_id", "lat", "lon"),
    "CAMERA_CAPTURE_STATUS": ("image_status", "image_count", "image_interval"),
    "CAMERA_TRIGGER": ("seq",),
    "MOUNT_STATUS": ("pointing_a", "pointing_b", "pointing_c"),
    "GIMBAL_DEVICE_ATTITUDE_STATUS": ("q",),
    "COMMAND_LONG": ("command", "target_system", "target_component", "param1", "param2", "param3", "param5"),
    "STATUSTEXT": ("text",),
    "GLOBAL_POSITION_INT": ("lat", "lon", "relative_alt", "hdg", "vx", "vy"),
}
# Kept at most this often (vehicle seconds) to keep the file small.
THIN = {"GLOBAL_POSITION_INT": 0.2, "MOUNT_STATUS": 1.0, "GIMBAL_DEVICE_ATTITUDE_STATUS": 1.0, "CAMERA_CAPTURE_STATUS": 2.0}
# Changes only (the rest repeats at the stream rate).
CHANGES = {"HEARTBEAT", "MISSION_CURRENT", "MOUNT_STATUS", "GIMBAL_DEVICE_ATTITUDE_STATUS", "CAMERA_CAPTURE_STATUS"}

CAMERAS = {
    # CAM1_TYPE 1: servo shutter on SERVO11 (function 10, camera trigger); 2: relay 1 (function 4 = camera)
    "servo": {"CAM1_TYPE": 1, "SERVO11_FUNCTION": 10},
    "relay": {"CAM1_TYPE": 2, "RELAY1_FUNCTION": 4, "RELAY1_PIN": 13},
    "none": {},
}
MOUNT = {"MNT1_TYPE": 1, "SERVO9_FUNCTION": 7, "SERVO10_FUNCTION": 6, "MNT1_PITCH_MIN": -90, "MNT1_PITCH_MAX": 20}

W, T, R, LT = m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_TAKEOFF, m.MAV_CMD_NAV_RETURN_TO_LAUNCH, m.MAV_CMD_NAV_LOITER_TIME
MNT, GMP, ISC, DGC, CY = (
    m.MAV_CMD_DO_MOUNT_CONTROL,
    m.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
    m.MAV_CMD_IMAGE_START_CAPTURE,
    m.MAV_CMD_DO_DIGICAM_CONTROL,
    m.MAV_CMD_CONDITION_YAW,
)
REL, MIS = m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_FRAME_MISSION
ALT = 20.0


def _site(k: int) -> tuple[int, int]:
    """Site k's position (degE7): a square 60 m from home."""
    dn, de = [(60, 0), (60, 60), (0, 60), (-40, 30)][k]
    lat = HOME[0] + dn / 111_320.0
    lon = HOME[1] + de / (111_320.0 * math.cos(math.radians(HOME[0])))
    return int(round(lat * 1e7)), int(round(lon * 1e7))


def mission(firmware: str) -> list[dict]:
    rows: list[tuple] = []  # (command, frame, p1..p4, x, y, z)

    # Yaw as uavplan writes it: NaN on PX4 (keep the yaw mode; 0 would mean "face north"), 0 on ArduPilot.
    free = math.nan if firmware == "px4" else 0.0

    def nav(cmd, k, p1=0.0, p4=free):
        x, y = _site(k)
        rows.append((cmd, REL, p1, 0.0, 0.0, p4, x, y, ALT))

    def do(cmd, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0):
        rows.append((cmd, MIS, p1, p2, p3, p4, x, y, z))

    if firmware == "ardupilot":
        rows.append((W, 0, 0, 0, 0, 0, int(HOME[0] * 1e7), int(HOME[1] * 1e7), HOME[2]))  # home slot
    rows.append((T, REL, 0, 0, 0, free, int(HOME[0] * 1e7), int(HOME[1] * 1e7), ALT))
    nav(W, 0, p1=10)  # site A
    do(MNT, -45, 0, 0, 0, 0, 0, m.MAV_MOUNT_MODE_MAVLINK_TARGETING)
    do(ISC, 0, 0, 1, 0)
    nav(W, 1, p1=10)  # site B
    do(GMP, -90, 0, 0, 0, 0, 0, 0)
    do(DGC, 0, 0, 0, 0, 1, 0, 0)
    nav(W, 2, p1=10)  # site C
    do(MNT, -30, 0, 0, 0, 0, 0, m.MAV_MOUNT_MODE_MAVLINK_TARGETING)
    do(ISC, 0, 0, 1, 0)
    do(DGC, 0, 0, 0, 0, 1, 0, 0)
    if firmware == "ardupilot":  # site D: arrive, point, shoot, then hover 10 s
        nav(W, 3, p1=0)
        do(CY, 90, 0, 0, 0)  # ArduCopter drops a waypoint's yaw (recorded): the heading is CONDITION_YAW
    else:
        nav(W, 3, p1=0, p4=90)  # PX4 refuses CONDITION_YAW (recorded): the heading is the waypoint's yaw
    do(MNT, -60, 0, 0, 0, 0, 0, m.MAV_MOUNT_MODE_MAVLINK_TARGETING)
    do(ISC, 0, 0, 1, 0)
    nav(LT, 3, p1=10, p4=0.0)  # param4 of LOITER_TIME is the exit-xtrack flag, not a yaw
    rows.append((R, MIS, 0, 0, 0, 0, 0, 0, 0.0))
    return [
        dict(seq=i, frame=r[1], command=r[0], current=0, autocontinue=1, param1=float(r[2]), param2=float(r[3]))
        | dict(param3=float(r[4]), param4=float(r[5]), x=int(r[6]), y=int(r[7]), z=float(r[8]))
        for i, r in enumerate(rows)
    ]


def _jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, bytes):
        return v.decode("ascii", "replace").rstrip("\0")
    return v


def _dist_m(lat1: int, lon1: int, lat2: int, lon2: int) -> float:
    dn = (lat1 - lat2) * 1e-7 * 111_320.0
    de = (lon1 - lon2) * 1e-7 * 111_320.0 * math.cos(math.radians(HOME[0]))
    return math.hypot(dn, de)


def summarise(items: list[dict], events: list[dict], arrive_m: float = 1.0) -> dict:
    """Holds (arrival within ``arrive_m`` of the item's position → its MISSION_ITEM_REACHED → MISSION_CURRENT
    on the next NAV item) and photos (each camera message with the nearest site and the distance to it)."""
    nav_seqs = [d["seq"] for d in items if d["command"] in (W, T, LT, R)]
    reached = [(e["seq"], e["t"]) for e in events if e["type"] == "MISSION_ITEM_REACHED"]
    current = [(e["seq"], e["t"]) for e in events if e["type"] == "MISSION_CURRENT"]
    pos = [e for e in events if e["type"] == "GLOBAL_POSITION_INT"]
    holds = []
    for d in items:
        if d["command"] not in (W, LT) or d["seq"] == 0:
            continue
        nxt = next((s for s in nav_seqs if s > d["seq"]), len(items))
        started = next((t for s, t in current if s == d["seq"]), None)
        if started is None:
            continue
        arrived = next(
            (e["t"] for e in pos if e["t"] >= started and _dist_m(e["lat"], e["lon"], d["x"], d["y"]) <= arrive_m), None
        )
        left = None
        if arrived is not None:
            left = next(
                (e["t"] for e in pos if e["t"] > arrived and _dist_m(e["lat"], e["lon"], d["x"], d["y"]) > arrive_m), None
            )
        # ArduCopter: a DO item completed in the same loop overwrites the waypoint's MISSION_ITEM_REACHED seq.
        rch = next(((s, t) for s, t in reached if t >= started and d["seq"] <= s < nxt), (None, None))
        moved = next((t for s, t in current if s == nxt and t >= started), None)
        holds.append(
            dict(
                seq=d["seq"],
                command=d["command"],
                hold_s=d["param1"],
                current_t=started,
                arrived_t=arrived,
                left_t=left,
                within_s=None if arrived is None or left is None else round(left - arrived, 3),
                reached_seq=rch[0],
                reached_t=rch[1],
                next_nav=nxt,
                current_next_t=moved,
                arrival_to_reached_s=None if arrived is None or rch[1] is None else round(rch[1] - arrived, 3),
                reached_to_next_s=None if moved is None or rch[1] is None else round(moved - rch[1], 3),
            )
        )
    sites = [d for d in items if d["command"] in (W, LT) and d["seq"] != 0]
    photos = []
    for e in events:
        if e["type"] in ("CAMERA_FEEDBACK", "CAMERA_IMAGE_CAPTURED", "CAMERA_TRIGGER"):
            p = next((q for q in reversed(pos) if q["t"] <= e["t"]), None)
            if p is None:
                continue
            near = min(sites, key=lambda d: _dist_m(p["lat"], p["lon"], d["x"], d["y"]))
            photos.append(
                dict(
                    type=e["type"],
                    t=e["t"],
                    near_seq=near["seq"],
                    dist_m=round(_dist_m(p["lat"], p["lon"], near["x"], near["y"]), 2),
                )
            )
    return dict(
        reached=reached,
        current_seqs=[s for s, _ in current],
        do_seqs=[d["seq"] for d in items if d["seq"] not in nav_seqs and d["seq"] != 0],
        holds=holds,
        photos=photos,
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("firmware", choices=["ardupilot", "px4"])
    ap.add_argument("out")
    ap.add_argument("--camera", choices=sorted(CAMERAS), default="servo")
    ap.add_argument("--speedup", type=int, default=5)
    ap.add_argument("--wall-limit-s", type=float, default=240)
    a = ap.parse_args()
    items = mission(a.firmware)
    params: dict[str, float] = {}
    if a.firmware == "ardupilot":
        params = {**CAMERAS[a.camera], **MOUNT}
        v = harness.start_ardupilot(sysid=1, speedup=a.speedup, params=params)
        autopilot = f"ArduCopter 4.5.6 SITL (quad, copter.parm defaults, --speedup {a.speedup})"
    else:
        v = harness.start_px4(speedup=a.speedup)
        autopilot = f"PX4 v1.16.0 SITL (SIH quadrotor, PX4_SIM_SPEED_FACTOR={a.speedup})"
    events: list[dict] = []
    last: dict[str, tuple] = {}
    last_t: dict[str, float] = {}
    try:
        time.sleep(2.0)
        with harness.Gcs(v.url, v.sysid) as g:
            for _ in range(40):
                ack = g.upload(items)
                if ack != m.MAV_MISSION_NO_SPACE:
                    break
                time.sleep(0.5)
            print("upload ack", ack)
            if ack != 0:
                print(v.console_tail())
                return 1
            stored = g.download()
            tel = Telemetry(g)
            orig = tel.on

            def on(msg):
                orig(msg)
                t = msg.get_type()
                if t not in KEEP:
                    return
                vals = tuple(_jsonable(getattr(msg, k, None)) for k in KEEP[t])
                if t in CHANGES and last.get(t) == vals:
                    return
                now = tel.boot_ms / 1000.0
                if t in THIN and now - last_t.get(t, -1e9) < THIN[t]:
                    return
                last[t], last_t[t] = vals, now
                events.append({"t": round(now, 3), "type": t, **dict(zip(KEEP[t], vals))})

            tel.on = on
            tel.request_streams(10)
            for msg_id in (
                m.MAVLINK_MSG_ID_MISSION_CURRENT,
                m.MAVLINK_MSG_ID_CAMERA_CAPTURE_STATUS,
                m.MAVLINK_MSG_ID_MOUNT_STATUS,
                m.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS,
            ):
                g.c.mav.command_long_send(*g.target, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 1e5, 0, 0, 0, 0, 0)
            g.c.mav.command_long_send(
                *g.target, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, m.MAVLINK_MSG_ID_SYSTEM_TIME, 5e4, 0, 0, 0, 0, 0
            )
            if a.firmware == "ardupilot":
                tel.arm(lambda: g.c.set_mode("GUIDED"), 90, "ArduCopter")
                g.c.set_mode("AUTO")
                tel.pump(0.5)
                print("MISSION_START", command(g, m.MAV_CMD_MISSION_START, 0, 0))
            else:
                tel.arm(lambda: command(g, m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4), 90, "PX4")
            tel.follow(a.wall_limit_s, stall_s=120.0)
            tel.pump(2.0)
    finally:
        v.stop()
    rec = dict(
        format="uavplan-site-actions-flight",
        version=1,
        what=(
            "A 4-site mission with holds, gimbal, photo and heading items, flown once; every kept message with "
            "the vehicle's time t (s since boot, from the latest SYSTEM_TIME/position time_boot_ms). "
            "HEARTBEAT, MISSION_CURRENT, mount and camera status only when they change; positions at most 5/s. "
            "summary: holds (arrived_t: first position within 1 m of the item; within_s: time within 1 m; "
            "reached_seq/t: the first MISSION_ITEM_REACHED from the item up to the next NAV item) and photos "
            "(each camera message with the nearest site)."
        ),
        firmware=a.firmware,
        autopilot=autopilot,
        recorded_with=f"tools/fly_site_actions.py {a.firmware} --camera {a.camera} --speedup {a.speedup}",
        params=params,
        mission=[{k: _jsonable(x) for k, x in d.items()} for d in items],
        stored=[{k: _jsonable(x) for k, x in d.items()} for d in stored],
        summary=summarise(items, events),
        events=events,
    )
    lines = ",\n".join("  " + json.dumps(e) for e in events)
    text = json.dumps({**rec, "events": "@EVENTS@"}, indent=1).replace('"@EVENTS@"', "[\n" + lines + "\n ]")
    Path(a.out).write_text(text + "\n")
    print(json.dumps(rec["summary"], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
