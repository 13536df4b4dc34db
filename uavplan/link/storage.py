"""What a real autopilot keeps of a mission item, and so what a download returns.

Verification compares the vehicle's read-back with ``stored_item(sent)``, not with the item as
sent: real vehicles drop, round and rewrite fields (ArduCopter keeps 15 bytes per command;
PX4 keeps its own mission-item struct). The mock autopilot answers downloads with the same
function, so unit tests see what a real vehicle would send.

The tables are **recorded, not read from source**: ``tools/record_autopilots.py`` uploads
every command uavplan writes, with a distinct value in every parameter slot, to ArduCopter
4.5.6 and PX4 v1.16.0 SITL and saves what came back to ``tests/data/autopilots/``;
``tests/link/test_recordings.py`` holds these tables (and the mock) to every recording, and a
SITL test holds the mock to the live vehicle. docs/LINK.md, "What the autopilots keep", has the
same facts as a table. A command not listed is assumed kept as sent (apart from the frame
numbering), which is all that is known of it.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field, replace

import numpy as np

from uavplan.link._mav import mavlink
from uavplan.missions.items import POSITIONAL_COMMANDS, MissionItem

__all__ = [
    "Keeps",
    "KEEPS",
    "LOCATED_COMMANDS",
    "has_home_slot",
    "stored_item",
    "stored_frame",
    "storage_notes",
    "upload_refusal",
]

# INT and non-INT twins of the global frames (the INT-ness only says how MISSION_ITEM encodes
# x/y). ArduPilot answers with the non-INT numbers, PX4 with the INT ones (both recorded).
_TO_PLAIN = {
    mavlink.MAV_FRAME_GLOBAL_INT: mavlink.MAV_FRAME_GLOBAL,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
}
_TO_INT = {v: k for k, v in _TO_PLAIN.items()}


@dataclass(frozen=True)
class Keeps:
    """How one firmware stores one command.

    Slots are the parameters 1-7 (5, 6, 7 are x, y, z of a command without a position).
    ``dropped``: slots read back as 0. ``whole``: slots read back truncated to an integer and
    clamped to 0..65535 (ArduPilot stores them as unsigned integers). ``trunc``: slots truncated
    towards zero, sign kept (ArduPilot's int8/int16 fields: gimbal angles, yaw direction).
    ``constant``: slots that read back as a fixed value whatever was sent. ``uint16``: slots stored
    as an unsigned 16-bit integer (PX4's DO_JUMP repeat count: -1 reads back 65535). ``flag``:
    slots stored as a yes/no, read back 1 when sent > 0, else 0 (NaN reads 0). ``sign``: slots of
    which only the sign is kept, read back -1 when sent < 0, else 1 (ArduPilot's loiter direction).
    ``yaw``: a heading stored by PX4 as float32 radians wrapped to [0, 2π) (-90.5 reads back 269.5).
    ``frame``: the frame read back when it does not depend on what was sent (ArduPilot: 0 for
    every command without a position and for fence items; PX4: fence items, given by the non-INT
    number and read back as its INT twin to MISSION_REQUEST_INT). ``autocontinue``: the autocontinue
    flag read back whatever was sent (both firmwares: 0 for fence items; ArduPilot: 0 for rally points).
    Slot 7 (z) of a fence or rally item is its altitude; the same rules apply to it.
    """

    dropped: tuple[int, ...] = ()
    whole: tuple[int, ...] = ()
    trunc: tuple[int, ...] = ()
    constant: dict[int, float] = field(default_factory=dict)
    uint16: tuple[int, ...] = ()
    flag: tuple[int, ...] = ()
    sign: tuple[int, ...] = ()
    yaw: tuple[int, ...] = ()
    frame: int | None = None
    autocontinue: int | None = None


_AP_CMD_FRAME = 0  # MAV_FRAME_GLOBAL: what ArduCopter reads back for commands without a position
_FENCE_CMDS = (
    mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
)
_AP_FENCE = Keeps(dropped=(2, 3, 4, 7), frame=mavlink.MAV_FRAME_GLOBAL, autocontinue=0)
_PX4_FENCE = Keeps(dropped=(2, 3, 4), frame=mavlink.MAV_FRAME_GLOBAL, autocontinue=0)
# Fence and rally items carry a position in x/y (like a waypoint) though they are not mission NAV commands:
# their frame says how to read the altitude, so verify compares it.
LOCATED_COMMANDS = frozenset(_FENCE_CMDS + (mavlink.MAV_CMD_NAV_RALLY_POINT,))

KEEPS: dict[str, dict[int, Keeps]] = {
    "ardupilot": {
        mavlink.MAV_CMD_NAV_WAYPOINT: Keeps(dropped=(2, 3, 4), whole=(1,)),
        mavlink.MAV_CMD_NAV_TAKEOFF: Keeps(dropped=(2, 3, 4), whole=(1,)),
        mavlink.MAV_CMD_NAV_LAND: Keeps(dropped=(2, 3), whole=(1,), constant={4: 1.0}),
        mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: Keeps(dropped=(1, 2, 3, 4), frame=_AP_CMD_FRAME),
        mavlink.MAV_CMD_NAV_DELAY: Keeps(frame=_AP_CMD_FRAME),
        mavlink.MAV_CMD_DO_CHANGE_SPEED: Keeps(dropped=(4,), frame=_AP_CMD_FRAME),
        mavlink.MAV_CMD_DO_JUMP: Keeps(dropped=(3, 4), frame=_AP_CMD_FRAME),
        # Site actions (issue 26). NaN in any of their parameters is refused (upload_refusal).
        mavlink.MAV_CMD_NAV_LOITER_TIME: Keeps(dropped=(2,), whole=(1,), sign=(3,), flag=(4,)),
        mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: Keeps(dropped=(6,), trunc=(1, 2, 3, 4), frame=_AP_CMD_FRAME),
        mavlink.MAV_CMD_DO_MOUNT_CONTROL: Keeps(dropped=(4, 5, 6, 7), frame=_AP_CMD_FRAME),
        mavlink.MAV_CMD_IMAGE_START_CAPTURE: Keeps(dropped=(5, 6, 7), whole=(1, 3, 4), frame=_AP_CMD_FRAME),
        mavlink.MAV_CMD_DO_DIGICAM_CONTROL: Keeps(dropped=(7,), whole=(1, 2, 4), trunc=(3,), frame=_AP_CMD_FRAME),
        mavlink.MAV_CMD_VIDEO_START_CAPTURE: Keeps(dropped=(2, 3, 4, 5, 6, 7), whole=(1,), frame=_AP_CMD_FRAME),
        mavlink.MAV_CMD_VIDEO_STOP_CAPTURE: Keeps(dropped=(2, 3, 4, 5, 6, 7), whole=(1,), frame=_AP_CMD_FRAME),
        mavlink.MAV_CMD_CONDITION_YAW: Keeps(dropped=(5, 6, 7), trunc=(3,), whole=(4,), frame=_AP_CMD_FRAME),
        # Fence and rally (issue 25; tools/record_fence.py): AC_PolyFence keeps a vertex's position and the
        # circle's radius (float32), no altitude; a rally point is its position and whole metres (int16) in
        # its own frame.
        **{cmd: _AP_FENCE for cmd in _FENCE_CMDS},
        mavlink.MAV_CMD_NAV_RALLY_POINT: Keeps(dropped=(1, 2, 3, 4), trunc=(7,), autocontinue=0),
    },
    "px4": {
        mavlink.MAV_CMD_NAV_WAYPOINT: Keeps(dropped=(3,), yaw=(4,)),
        mavlink.MAV_CMD_NAV_TAKEOFF: Keeps(dropped=(1, 2, 3), yaw=(4,)),
        mavlink.MAV_CMD_NAV_LAND: Keeps(dropped=(1, 3), yaw=(4,)),
        mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: Keeps(),
        mavlink.MAV_CMD_NAV_DELAY: Keeps(),
        mavlink.MAV_CMD_DO_CHANGE_SPEED: Keeps(),
        mavlink.MAV_CMD_DO_JUMP: Keeps(uint16=(2,)),
        # Site actions (issue 26): gimbal, mount, camera and video commands are kept as sent (NaN
        # too); CONDITION_YAW is refused (upload_refusal): the heading is the waypoint's param4.
        mavlink.MAV_CMD_NAV_LOITER_TIME: Keeps(flag=(2, 4)),
        mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: Keeps(),
        mavlink.MAV_CMD_DO_MOUNT_CONTROL: Keeps(),
        mavlink.MAV_CMD_IMAGE_START_CAPTURE: Keeps(),
        mavlink.MAV_CMD_DO_DIGICAM_CONTROL: Keeps(),
        mavlink.MAV_CMD_VIDEO_START_CAPTURE: Keeps(),
        mavlink.MAV_CMD_VIDEO_STOP_CAPTURE: Keeps(),
        # Fence and rally (issue 25; recorded): a fence item keeps its position, param1 and altitude, in
        # MAV_FRAME_GLOBAL(_INT) whatever frame was sent; a rally point keeps its position, altitude and frame.
        **{cmd: _PX4_FENCE for cmd in _FENCE_CMDS},
        mavlink.MAV_CMD_NAV_RALLY_POINT: Keeps(dropped=(1, 2, 3, 4)),
    },
}

# ArduCopter 4.5.6 refuses an item with NaN (or an infinity) in a parameter, answering
# MAV_MISSION_INVALID_PARAM<n> for the first such slot, except in these slots (recorded: the
# yaw of NAV_WAYPOINT, NAV_TAKEOFF and NAV_LAND may be NaN). This is AP_Mission's
# sanity_check_params; the recording shows it for every site action.
_AP_NAN_ALLOWED: dict[int, tuple[int, ...]] = {
    mavlink.MAV_CMD_NAV_WAYPOINT: (4,),
    mavlink.MAV_CMD_NAV_TAKEOFF: (4,),
    mavlink.MAV_CMD_NAV_LAND: (4,),
}
# PX4 v1.16 answers MAV_MISSION_UNSUPPORTED to these commands in a mission (recorded).
_PX4_UNSUPPORTED = frozenset({mavlink.MAV_CMD_CONDITION_YAW})
_INVALID_PARAM = {
    1: mavlink.MAV_MISSION_INVALID_PARAM1,
    2: mavlink.MAV_MISSION_INVALID_PARAM2,
    3: mavlink.MAV_MISSION_INVALID_PARAM3,
    4: mavlink.MAV_MISSION_INVALID_PARAM4,
}


def upload_refusal(it: MissionItem, firmware: str) -> int | None:
    """The MISSION_ACK error a vehicle answers to ``it`` for its parameters or command, None when it takes it.

    Only what was recorded: ArduPilot refuses NaN outside the yaw slot of NAV_WAYPOINT /
    NAV_TAKEOFF / NAV_LAND (INVALID_PARAM1..4), PX4 refuses CONDITION_YAW (UNSUPPORTED). Frame
    rules and DO_JUMP targets are the mock's own.
    """
    if firmware == "ardupilot":
        allowed = _AP_NAN_ALLOWED.get(it.command, ())
        for slot in (1, 2, 3, 4):
            v = float(getattr(it, f"param{slot}"))
            if math.isinf(v) or (math.isnan(v) and slot not in allowed):
                return _INVALID_PARAM[slot]
        return None
    if firmware == "px4" and it.command in _PX4_UNSUPPORTED:
        return mavlink.MAV_MISSION_UNSUPPORTED
    return None


def _px4_yaw(v: float) -> float:
    """PX4's heading round trip: float32 degrees → radians, wrap_2pi, → degrees (matrix::wrap)."""
    if not math.isfinite(v):
        return v
    f = np.float32
    x = f(v) * (f(math.pi) / f(180.0))
    lo, hi = f(0.0), f(2.0 * math.pi)
    if not lo <= x < hi:
        x = f(x - (hi - lo) * np.floor((x - lo) * (f(1.0) / (hi - lo))))
    return float(f(x * (f(180.0) / f(math.pi))))


def _slot_value(v: float, slot: int, k: Keeps) -> float:
    if slot in k.dropped:
        return 0.0
    if slot in k.constant:
        return k.constant[slot]
    if slot in k.flag:
        return 1.0 if v > 0 else 0.0
    if slot in k.sign:
        return -1.0 if v < 0 else 1.0
    if not math.isfinite(v):
        return v
    if slot in k.whole:
        return float(min(max(int(v), 0), 65535))
    if slot in k.trunc:
        return float(int(v))
    if slot in k.uint16:
        return float(int(v) & 0xFFFF)
    if slot in k.yaw:
        return _px4_yaw(v)
    return v


def _f32(v: float) -> float:
    if not math.isfinite(v) or abs(v) > 3.4028234663852886e38:
        return v
    return struct.unpack("<f", struct.pack("<f", v))[0]


def stored_frame(frame: int, command: int, firmware: str, as_int: bool = True) -> int:
    """The frame a download reports for an item stored with ``frame``.

    ArduPilot: the non-INT number for a position (6 → 3, 5 → 0), 0 for a command without one.
    PX4: the INT number to MISSION_REQUEST_INT (3 → 6, 0 → 5), the non-INT one to the legacy
    MISSION_REQUEST; MAV_FRAME_MISSION stays 2.
    """
    if firmware == "ardupilot":
        k = KEEPS["ardupilot"].get(command)
        if k is not None and k.frame is not None:
            return k.frame
        return _TO_PLAIN.get(frame, frame)
    k = KEEPS.get(firmware, {}).get(command)
    if k is not None and k.frame is not None:
        frame = k.frame
    if command in POSITIONAL_COMMANDS or frame in _TO_INT or frame in _TO_PLAIN:
        return _TO_INT.get(frame, frame) if as_int else _TO_PLAIN.get(frame, frame)
    return frame


def stored_item(it: MissionItem, firmware: str, as_int: bool = True) -> MissionItem:
    """``it`` as the vehicle keeps and returns it (parameters and altitude as float32).

    ArduPilot's seq 0 (home) is not modelled here: the vehicle replaces it with its own home.
    """
    k = KEEPS.get(firmware, {}).get(it.command, Keeps())
    p1, p2, p3, p4 = (_f32(_slot_value(float(getattr(it, f"param{slot}")), slot, k)) for slot in (1, 2, 3, 4))
    x, y, z = it.x_lat, it.y_lon, it.z_m
    if it.command not in POSITIONAL_COMMANDS:  # x, y, z are params 5-7 of a command (a fence or rally item's position)
        x = 0.0 if 5 in k.dropped else x
        y = 0.0 if 6 in k.dropped else y
        z = _slot_value(float(z), 7, k)
    frame = stored_frame(it.frame, it.command, firmware, as_int)
    auto = it.autocontinue if k.autocontinue is None else k.autocontinue
    return replace(it, frame=frame, x_lat=x, y_lon=y, z_m=_f32(z), param1=p1, param2=p2, param3=p3, param4=p4, autocontinue=auto)


def has_home_slot(items, firmware: str) -> bool:
    """Whether seq 0 of ``items`` is ArduPilot's home (the vehicle's own): a mission on ArduPilot, never a fence or
    rally list (their ``mission_type``), never on PX4."""
    items = list(items)
    return firmware == "ardupilot" and (not items or items[0].mission_type == mavlink.MAV_MISSION_TYPE_MISSION)


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def storage_notes(sent, firmware: str) -> tuple[str, ...]:
    """One line per (command, parameter) the vehicle does not keep as sent, with a count.

    ArduPilot's home slot (seq 0 of a mission; a fence or rally list has none) is skipped. Float32
    rounding is not worth a note.
    """
    first = 1 if has_home_slot(sent, firmware) else 0
    name = {"ardupilot": "ArduPilot", "px4": "PX4"}.get(firmware, firmware)
    seen: dict[tuple[int, int], list] = {}
    for it in list(sent)[first:]:
        k = KEEPS.get(firmware, {}).get(it.command)
        if k is None:
            continue
        st = stored_item(it, firmware)
        slots = (1, 2, 3, 4) if it.command in POSITIONAL_COMMANDS else (1, 2, 3, 4, 5, 6, 7)
        for slot in slots:
            a, b = _slot_of(it, slot), _slot_of(st, slot)
            a = a if slot in (5, 6) else _f32(a)
            if not _same(a, b):
                seen.setdefault((it.command, slot), [_how(k, slot), 0])[1] += 1
    out = []
    for (cmd, slot), (how, n) in sorted(seen.items()):
        cname = mavlink.enums["MAV_CMD"][cmd].name if cmd in mavlink.enums["MAV_CMD"] else f"MAV_CMD {cmd}"
        out.append(f"{name} does not keep param{slot} of {cname} as sent ({n} item(s)); it reads back {how}")
    return tuple(out)


def _slot_of(it: MissionItem, slot: int) -> float:
    """Parameter ``slot`` (1-7) of a command: 5, 6 are x, y as MISSION_ITEM_INT carries them, 7 is z."""
    if slot <= 4:
        return float(getattr(it, f"param{slot}"))
    return float(it.x_int if slot == 5 else it.y_int if slot == 6 else it.z_m)


def _how(k: Keeps, slot: int) -> str:
    if slot in k.dropped:
        return "0"
    if slot in k.constant:
        return f"{k.constant[slot]:g}"
    if slot in k.flag:
        return "1 when it was > 0, else 0"
    if slot in k.sign:
        return "only its sign (-1 or 1)"
    if slot in k.whole:
        return "a whole number (0..65535)"
    if slot in k.trunc:
        return "a whole number (towards zero)"
    if slot in k.yaw:
        return "the heading wrapped to [0, 360)"
    return "an unsigned 16-bit number"
