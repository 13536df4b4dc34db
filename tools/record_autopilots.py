"""Record what real autopilots keep and return for uavplan's mission items.

Starts each SITL build named by the environment (``UAVPLAN_SITL_ARDUPILOT``,
``UAVPLAN_SITL_PX4``; see docs/LINK.md, "SITL tests"), uploads with plain pymavlink (not
uavplan's client) a probe mission that sets every parameter slot of every command uavplan
writes to a distinct value, the site actions (hold, gimbal, camera, video, heading; ACTIONS), then
each export style of a small plan, downloads each one again and writes what was sent and what
came back to ``tests/data/autopilots/FIRMWARE.json``. A site action the vehicle refuses is
recorded alone as a ``refused-COMMAND`` case with the vehicle's MISSION_ACK (recorded so:
ArduCopter 4.5.6 refuses NaN in any parameter but the yaw of a waypoint, takeoff or land, with
INVALID_PARAMn; PX4 1.16 refuses CONDITION_YAW, MAV_MISSION_UNSUPPORTED).

Those recordings are the ground truth of ``uavplan.link.storage`` (what verify expects back)
and of the mock autopilot's personalities: tests/link/test_recordings.py holds both to them.
Re-record after a firmware update:

    UAVPLAN_SITL_ARDUPILOT=…/arducopter UAVPLAN_SITL_PX4=…/px4-folder \\
        .venv/bin/python tools/record_autopilots.py [--firmware ardupilot|px4|both]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

os.environ.setdefault("MAVLINK20", "1")

from sitl_tests import harness  # noqa: E402
from sitl_tests.harness import HOME, Gcs, m  # noqa: E402
from uavplan.missions.items import build_mission  # noqa: E402
from uavplan.planning.plan import build_plan  # noqa: E402
from uavplan.model.scenario import load_scenario  # noqa: E402

OUT = ROOT / "tests" / "data" / "autopilots"
NAN = float("nan")

# (command, frame, (p1, p2, p3, p4), positional). Distinct values in every slot show which ones
# the vehicle keeps, rounds or replaces; frames are sent as uavplan writes them and as a hand-edited
# file might (the INT twins 6, 5 and, on ArduPilot, non-MISSION frames for commands).
W, T, L, R = m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_TAKEOFF, m.MAV_CMD_NAV_LAND, m.MAV_CMD_NAV_RETURN_TO_LAUNCH
D, S, J = m.MAV_CMD_NAV_DELAY, m.MAV_CMD_DO_CHANGE_SPEED, m.MAV_CMD_DO_JUMP
REL, REL_INT, GLOB, GLOB_INT, MIS = (
    m.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    m.MAV_FRAME_GLOBAL,
    m.MAV_FRAME_GLOBAL_INT,
    m.MAV_FRAME_MISSION,
)
PROBE = [
    (S, MIS, (1, 8.5, -1, 0), False),
    (S, MIS, (0, 5.25, 40, 1), False),
    (T, REL, (5.5, 2.5, 1.5, 30), True),
    (T, REL, (0, 0, 0, NAN), True),
    (W, REL, (3.7, 2.5, 1.5, 45), True),
    (W, REL_INT, (0, 2, 0, NAN), True),
    (W, GLOB, (1, 0, 0, 0), True),
    (W, GLOB_INT, (0, 0, 0, 0), True),
    (L, REL, (0, 0, 0, 0), True),
    (L, REL, (2.5, 1, 1.5, 90), True),
    (L, REL, (0, 0, 0, NAN), True),
    (L, REL_INT, (0, 0, 0, 0), True),
    (D, MIS, (15.5, -1, -1, -1), False),
    (D, MIS, (15, 0, 0, 0), False),
    (D, MIS, (30, 2, 3, 4), False),
    (R, MIS, (1, 2, 3, 4), False),
    (R, MIS, (0, 0, 0, 0), False),
    (J, MIS, (3, 2, 0, 0), False),
    (J, MIS, (3, -1, 0, 0), False),
    (J, MIS, (3, 2, 7, 9), False),
]
# Site actions (issue 26): what uavplan will write at a site visit, every slot distinct, frames as
# uavplan writes them (MAV_FRAME_MISSION for commands, relative altitude for positional ones), NaN
# where MAVLink allows "no change". A 5th element gives params 5-7 (x, y, z) of a command. These are
# uploaded one by one first: a command a firmware refuses is recorded alone as a "refused-N" case
# (its MISSION_ACK), the accepted ones together as the "actions" case. Recorded so: ArduCopter 4.5.6
# refuses every row with a NaN here (INVALID_PARAMn for the first NaN slot: LOITER_TIME param4,
# GIMBAL_MANAGER_PITCHYAW param2, MOUNT_CONTROL param1, IMAGE_START_CAPTURE param2,
# VIDEO_START_CAPTURE param3, VIDEO_STOP_CAPTURE param2, CONDITION_YAW param2) and takes the rest;
# PX4 1.16 takes every row (NaN kept) except CONDITION_YAW (MAV_MISSION_UNSUPPORTED, any params).
LT, GMP, MNT = m.MAV_CMD_NAV_LOITER_TIME, m.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, m.MAV_CMD_DO_MOUNT_CONTROL
ISC, DGC, VSC, VXC, CY = (
    m.MAV_CMD_IMAGE_START_CAPTURE,
    m.MAV_CMD_DO_DIGICAM_CONTROL,
    m.MAV_CMD_VIDEO_START_CAPTURE,
    m.MAV_CMD_VIDEO_STOP_CAPTURE,
    m.MAV_CMD_CONDITION_YAW,
)
ACTIONS = [
    (W, REL, (10, 0, 0, 270), True),  # a 10 s hold facing west
    (W, REL, (12.5, 0, 0, -90.5), True),
    (W, REL, (0, 0, 0, 360), True),
    (W, REL, (0, 0, 0, 725.25), True),
    (W, REL, (0, 0, 0, -0.5), True),
    (W, REL, (0, 0, 0, 123.4), True),
    (LT, REL, (12.5, 1, 3.5, 45), True),  # time, heading required, radius, xtrack/yaw
    (LT, REL, (10, 0, 0, NAN), True),
    (LT, REL, (7.25, 2.5, -2, -1), True),
    (LT, REL, (5, 0, 0, 0), True),
    (GMP, MIS, (-45.5, 30.25, 5.5, 10.5), False, (32, 0, 0)),  # pitch, yaw, rates; flags, -, gimbal id
    (GMP, MIS, (-90, NAN, NAN, NAN), False, (0, 0, 1)),  # NaN: no change
    (GMP, MIS, (-30, 120, 0, 0), False, (16, 7, 2)),
    (GMP, MIS, (-100.75, -170.5, 0, 0), False, (0, 0, 0)),
    (MNT, MIS, (-45.5, 2.5, 30.25, 7), False, (3, 4, 2)),  # pitch, roll, yaw, alt; lat, lon, mount mode
    (MNT, MIS, (-90, 0, 0, 0), False, (0, 0, 0)),
    (MNT, MIS, (NAN, 0, NAN, 0), False),
    (ISC, MIS, (0, 0, 1, 0), False),  # id, interval, total, sequence: one photo
    (ISC, MIS, (1, 2.5, 3, 4), False, (5, 6, 7)),
    (ISC, MIS, (0, NAN, 1, NAN), False, (0, 0, NAN)),
    (ISC, MIS, (1.5, 0.75, 2.5, 3.5), False),  # fractions where the slot is a count
    (DGC, MIS, (1, 2, -1, 3), False, (1, 5, 6)),  # session, zoom pos, zoom step, focus; shoot, cmd id, shot id
    (DGC, MIS, (0, 0, 0, 0), False, (1, 0, 0)),
    (DGC, MIS, (1.5, 2.5, -1.5, 3.5), False, (1, 2, 0.5)),
    (VSC, MIS, (1, 2.5, 3, 4), False, (5, 6, 7)),  # stream id, status frequency, reserved
    (VSC, MIS, (0, 0, NAN, NAN), False),
    (VSC, MIS, (1.5, 0, 0, 0), False),
    (VXC, MIS, (1, 2, 3, 4), False, (5, 6, 7)),  # stream id, reserved
    (VXC, MIS, (0, NAN, NAN, NAN), False),
    (VXC, MIS, (2.5, 0, 0, 0), False),
    (CY, MIS, (90.5, 15.25, -1, 0), False, (5, 6, 7)),  # angle, rate, direction, relative
    (CY, MIS, (270, 0, 0, 1), False),
    (CY, MIS, (45, 10, 1, 1), False),
    (CY, MIS, (30.5, 5.5, 0.5, 0.5), False),
    (CY, MIS, (-20, 0, 0, 0), False),
    (CY, MIS, (400, NAN, 0, 0), False),
]
# ArduPilot takes commands in any frame (it reads frame 0 back for them): probe that too.
PROBE_ARDUPILOT_ONLY = [
    (S, GLOB, (1, 7, -1, 0), False),
    (D, GLOB, (10, -1, -1, -1), False),
    (R, GLOB, (0, 0, 0, 0), False),
]

STYLES = [
    ("sortie-land", "sortie", 1, "land"),
    ("sortie-rtl", "sortie", 1, "rtl"),
    ("continuous-land", "continuous", 3, "land"),
    ("continuous-rtl", "continuous", 2, "rtl"),
]


def encode(v):
    """JSON has no NaN: write it as the string "NaN" (recursively)."""
    if isinstance(v, float) and math.isnan(v):
        return "NaN"
    if isinstance(v, dict):
        return {k: encode(x) for k, x in v.items()}
    if isinstance(v, list):
        return [encode(x) for x in v]
    return v


def item(seq, command, frame, p, positional, xyz=None, z=40.0, dlat=0.0):
    """One MISSION_ITEM_INT field dict; ``xyz``: params 5-7 of a command without a position."""
    lat, lon = HOME[0] + dlat, HOME[1] + 0.0004 * (seq % 5)
    if xyz is not None:
        return dict(
            seq=seq,
            frame=frame,
            command=command,
            current=0,
            autocontinue=1,
            param1=float(p[0]),
            param2=float(p[1]),
            param3=float(p[2]),
            param4=float(p[3]),
            x=int(xyz[0]),
            y=int(xyz[1]),
            z=float(xyz[2]),
        )
    return dict(
        seq=seq,
        frame=frame,
        command=command,
        current=0,
        autocontinue=1,
        param1=float(p[0]),
        param2=float(p[1]),
        param3=float(p[2]),
        param4=float(p[3]),
        x=int(round(lat * 1e7)) if positional else 0,
        y=int(round(lon * 1e7)) if positional else 0,
        z=(0.0 if command == L else z) if positional else 0.0,
    )


def probe_items(firmware: str) -> list[dict]:
    rows = PROBE + (PROBE_ARDUPILOT_ONLY if firmware == "ardupilot" else [])
    out = []
    if firmware == "ardupilot":  # seq 0 is home: the vehicle replaces it
        out.append(item(0, W, GLOB, (0, 0, 0, 0), True, z=HOME[2]))
    for command, frame, p, positional, *xyz in rows:
        out.append(item(len(out), command, frame, p, positional, *xyz, dlat=0.0005 * (len(out) % 7)))
    # DO_JUMP targets must be real items (ArduPilot: not home, not past the end).
    for d in out:
        if d["command"] == J:
            d["param1"] = 3.0
    return out


def actions_items(firmware: str, rows=None) -> list[dict]:
    """A takeoff, then the site actions (``rows``, default all of ACTIONS) after it."""
    out = []
    if firmware == "ardupilot":
        out.append(item(0, W, GLOB, (0, 0, 0, 0), True, z=HOME[2]))
    out.append(item(len(out), T, REL, (0, 0, 0, 0), True))
    for command, frame, p, positional, *xyz in ACTIONS if rows is None else rows:
        out.append(item(len(out), command, frame, p, positional, *xyz, dlat=0.0005 * (len(out) % 7)))
    return out


def style_items(firmware: str, swap: str, cycles: int, ret: str) -> list[dict]:
    scen = load_scenario(ROOT / "missions" / "tiny.toml")
    plan = build_plan(scen, [((1, 2, 3), (1, 2, 3, 1))], seed=0, algorithm="given")
    mission = build_mission(plan, scen, 1, firmware, swap=swap, cycles=cycles, ret=ret)
    out = []
    for it in mission.wire_items():
        out.append(
            dict(
                seq=it.seq,
                frame=it.frame,
                command=it.command,
                current=0,
                autocontinue=it.autocontinue,
                param1=it.param1,
                param2=it.param2,
                param3=it.param3,
                param4=it.param4,
                x=it.x_int,
                y=it.y_int,
                z=it.z_m,
            )
        )
    return out


def upload(g, sent: list[dict]) -> int:
    ack = None
    for _ in range(20):  # ArduPilot answers NO_SPACE until it is ready after boot
        ack = g.upload(sent)
        if ack != m.MAV_MISSION_NO_SPACE:
            break
        time.sleep(0.5)
    return ack


def record(firmware: str) -> dict:
    if firmware == "ardupilot":
        v = harness.start_ardupilot(sysid=1)
        version = "ArduCopter 4.5.6 SITL (quad, copter.parm defaults)"
    else:
        v = harness.start_px4()
        version = "PX4 v1.16.0 SITL (SIH quadrotor)"
    cases = []
    try:
        time.sleep(2.0)
        with Gcs(v.url, v.sysid) as g:
            boot = g.download()
            cases_in = [("probe", probe_items(firmware))] + [
                (name, style_items(firmware, swap, cycles, ret)) for name, swap, cycles, ret in STYLES
            ]
            # Each site action alone first: a refused one is its own case, the rest make "actions".
            accepted = []
            for row in ACTIONS:
                sent = actions_items(firmware, [row])
                ack = upload(g, sent)
                if ack == 0:
                    accepted.append(row)
                    continue
                name = f"refused-{row[0]}"
                k = sum(1 for c in cases_in if c[0].startswith(name))
                cases_in.append((name if k == 0 else f"{name}-{k + 1}", sent))
            cases_in.insert(1, ("actions", actions_items(firmware, accepted)))
            for name, sent in cases_in:
                g.upload([])  # a refusal must not be judged against the previous case's mission
                ack = upload(g, sent)
                got = g.download()
                cases.append(dict(name=name, ack=ack, sent=sent, received=got))
                print(f"{firmware} {name}: ack {ack}, sent {len(sent)}, received {len(got)}")
    finally:
        v.stop()
    return dict(
        format="uavplan-autopilot-recording",
        version=1,
        autopilot=version,
        firmware=firmware,
        recorded_with="tools/record_autopilots.py (plain pymavlink: MISSION_ITEM_INT up, MISSION_REQUEST_INT down)",
        home=list(HOME),
        boot_mission=boot,
        cases=cases,
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--firmware", choices=["ardupilot", "px4", "both"], default="both")
    args = ap.parse_args(argv)
    todo = ["ardupilot", "px4"] if args.firmware == "both" else [args.firmware]
    OUT.mkdir(parents=True, exist_ok=True)
    for fw in todo:
        reason = harness.ardupilot_skip_reason() if fw == "ardupilot" else harness.px4_skip_reason()
        if reason:
            print(f"{fw}: {reason}", file=sys.stderr)
            return 2
        rec = record(fw)
        text = json.dumps(encode(rec), indent=1, allow_nan=False)
        path = OUT / f"{fw}.json"
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(text + "\n")
        tmp.replace(path)
        print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
