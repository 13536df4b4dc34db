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

from uavplan.link._mav import mavlink
from uavplan.missions.items import POSITIONAL_COMMANDS, MissionItem

__all__ = ["Keeps", "KEEPS", "stored_item", "stored_frame", "storage_notes"]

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

    ``dropped``: parameter slots (1-4) read back as 0. ``whole``: slots read back truncated to
    an integer (ArduPilot stores them as uint16). ``constant``: slots that read back as a fixed
    value whatever was sent. ``uint16``: slots stored as an unsigned 16-bit integer (PX4's
    DO_JUMP repeat count: -1 reads back 65535). ``frame``: the frame read back when it does not
    depend on what was sent (ArduPilot: 0 for every command without a position).
    """

    dropped: tuple[int, ...] = ()
    whole: tuple[int, ...] = ()
    constant: dict[int, float] = field(default_factory=dict)
    uint16: tuple[int, ...] = ()
    frame: int | None = None


_AP_CMD_FRAME = 0  # MAV_FRAME_GLOBAL: what ArduCopter reads back for commands without a position

KEEPS: dict[str, dict[int, Keeps]] = {
    "ardupilot": {
        mavlink.MAV_CMD_NAV_WAYPOINT: Keeps(dropped=(2, 3, 4), whole=(1,)),
        mavlink.MAV_CMD_NAV_TAKEOFF: Keeps(dropped=(2, 3, 4), whole=(1,)),
        mavlink.MAV_CMD_NAV_LAND: Keeps(dropped=(2, 3), whole=(1,), constant={4: 1.0}),
        mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: Keeps(dropped=(1, 2, 3, 4), frame=_AP_CMD_FRAME),
        mavlink.MAV_CMD_NAV_DELAY: Keeps(frame=_AP_CMD_FRAME),
        mavlink.MAV_CMD_DO_CHANGE_SPEED: Keeps(dropped=(4,), frame=_AP_CMD_FRAME),
        mavlink.MAV_CMD_DO_JUMP: Keeps(dropped=(3, 4), frame=_AP_CMD_FRAME),
    },
    "px4": {
        mavlink.MAV_CMD_NAV_WAYPOINT: Keeps(dropped=(3,)),
        mavlink.MAV_CMD_NAV_TAKEOFF: Keeps(dropped=(1, 2, 3)),
        mavlink.MAV_CMD_NAV_LAND: Keeps(dropped=(1, 3)),
        mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: Keeps(),
        mavlink.MAV_CMD_NAV_DELAY: Keeps(),
        mavlink.MAV_CMD_DO_CHANGE_SPEED: Keeps(),
        mavlink.MAV_CMD_DO_JUMP: Keeps(uint16=(2,)),
    },
}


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
    if command in POSITIONAL_COMMANDS or frame in _TO_INT or frame in _TO_PLAIN:
        return _TO_INT.get(frame, frame) if as_int else _TO_PLAIN.get(frame, frame)
    return frame


def stored_item(it: MissionItem, firmware: str, as_int: bool = True) -> MissionItem:
    """``it`` as the vehicle keeps and returns it (parameters and altitude as float32).

    ArduPilot's seq 0 (home) is not modelled here: the vehicle replaces it with its own home.
    """
    k = KEEPS.get(firmware, {}).get(it.command, Keeps())
    vals: list[float] = []
    for slot in (1, 2, 3, 4):
        v = float(getattr(it, f"param{slot}"))
        if slot in k.dropped:
            v = 0.0
        elif slot in k.constant:
            v = k.constant[slot]
        elif slot in k.whole and math.isfinite(v):
            v = float(min(max(int(v), 0), 65535))
        elif slot in k.uint16 and math.isfinite(v):
            v = float(int(v) & 0xFFFF)
        vals.append(_f32(v))
    p1, p2, p3, p4 = vals
    frame = stored_frame(it.frame, it.command, firmware, as_int)
    return replace(it, frame=frame, z_m=_f32(it.z_m), param1=p1, param2=p2, param3=p3, param4=p4)


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def storage_notes(sent, firmware: str) -> tuple[str, ...]:
    """One line per (command, parameter) the vehicle does not keep as sent, with a count.

    ArduPilot's home slot (seq 0) is skipped. Float32 rounding is not worth a note.
    """
    first = 1 if firmware == "ardupilot" else 0
    name = {"ardupilot": "ArduPilot", "px4": "PX4"}.get(firmware, firmware)
    seen: dict[tuple[int, int], list] = {}
    for it in list(sent)[first:]:
        k = KEEPS.get(firmware, {}).get(it.command)
        if k is None:
            continue
        st = stored_item(it, firmware)
        for slot in (1, 2, 3, 4):
            a, b = _f32(float(getattr(it, f"param{slot}"))), getattr(st, f"param{slot}")
            if not _same(a, b):
                how = (
                    "0"
                    if slot in k.dropped
                    else f"{k.constant[slot]:g}"
                    if slot in k.constant
                    else "a whole number"
                    if slot in k.whole
                    else "an unsigned 16-bit number"
                )
                seen.setdefault((it.command, slot), [how, 0])[1] += 1
    out = []
    for (cmd, slot), (how, n) in sorted(seen.items()):
        cname = mavlink.enums["MAV_CMD"][cmd].name if cmd in mavlink.enums["MAV_CMD"] else f"MAV_CMD {cmd}"
        out.append(f"{name} does not keep param{slot} of {cname} as sent ({n} item(s)); it reads back {how}")
    return tuple(out)
