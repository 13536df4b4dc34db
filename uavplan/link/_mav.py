"""pymavlink set up for MAVLink 2, plus the protocol constants and names the link layer shares.

pymavlink picks its wire version when ``mavutil`` is first imported (``MAVLINK20`` in the
environment). ``uavplan.missions.items`` may have imported it already in MAVLink 1 mode, so this module
sets the variable and, if needed, reloads the dialect: every connection opened afterwards speaks
MAVLink 2 (required for signing, MISSION_ITEM_INT extensions and mission_type).
"""

from __future__ import annotations

import math
import os
import struct

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil as mavutil  # noqa: E402  (re-exported: the link modules use this set-up)

if getattr(mavutil.mavlink, "WIRE_PROTOCOL_VERSION", "1.0") != "2.0":
    os.environ["MAVLINK20"] = "1"
    mavutil.set_dialect(mavutil.current_dialect)

mavlink = mavutil.mavlink

# Defaults of the MAVLink mission protocol page (docs/FORMATS.md §8).
COUNT_TIMEOUT_S = 1.5
ITEM_TIMEOUT_S = 0.25
ACK_TIMEOUT_S = 1.5
RETRIES = 5

RESULT_TEXT = {
    mavlink.MAV_MISSION_ACCEPTED: "accepted",
    mavlink.MAV_MISSION_ERROR: "generic error (ArduPilot: bad item content, e.g. a DO_JUMP target)",
    mavlink.MAV_MISSION_UNSUPPORTED_FRAME: "coordinate frame not supported for this command",
    mavlink.MAV_MISSION_UNSUPPORTED: "command not supported",
    mavlink.MAV_MISSION_NO_SPACE: "mission does not fit into the vehicle's storage (or the vehicle is still booting)",
    mavlink.MAV_MISSION_INVALID: "one of the parameters has an invalid value",
    mavlink.MAV_MISSION_INVALID_PARAM1: "param1 has an invalid value",
    mavlink.MAV_MISSION_INVALID_PARAM2: "param2 has an invalid value",
    mavlink.MAV_MISSION_INVALID_PARAM3: "param3 has an invalid value",
    mavlink.MAV_MISSION_INVALID_PARAM4: "param4 has an invalid value",
    mavlink.MAV_MISSION_INVALID_PARAM5_X: "x (param5, latitude) has an invalid value",
    mavlink.MAV_MISSION_INVALID_PARAM6_Y: "y (param6, longitude) has an invalid value",
    mavlink.MAV_MISSION_INVALID_PARAM7: "z (param7, altitude) has an invalid value",
    mavlink.MAV_MISSION_INVALID_SEQUENCE: "item received out of sequence",
    mavlink.MAV_MISSION_DENIED: "vehicle is not accepting mission commands (e.g. armed / in a mission)",
    mavlink.MAV_MISSION_OPERATION_CANCELLED: "the vehicle cancelled the transfer",
}


def result_name(code: int) -> str:
    """``MAV_MISSION_ERROR (1)`` style name of a MAV_MISSION_RESULT value."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(code)
    name = entry.name if entry is not None else "MAV_MISSION_RESULT_UNKNOWN"
    return f"{name} ({code})"


def result_text(code: int) -> str:
    return RESULT_TEXT.get(code, "unknown result code")


def command_name(cmd: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(cmd)
    return entry.name if entry is not None else f"MAV_CMD {cmd}"


# ArduPilot reports frames of downloaded items by their non-INT numbers (measured on 4.5.6).
_AP_FRAME_EQUIV = {
    mavlink.MAV_FRAME_GLOBAL_INT: mavlink.MAV_FRAME_GLOBAL,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
}


def normalize_frame(frame: int) -> int:
    """The non-INT twin of a frame: 6→3, 5→0, 11→10 (INT and non-INT frames mean the same location).

    Used both to compare frames and as what ArduPilot reports for a stored frame on download
    (it returns the non-INT numbers, measured); PX4 returns the INT ones to MISSION_REQUEST_INT.
    """
    return _AP_FRAME_EQUIV.get(frame, frame)


AUTOPILOT_FIRMWARE = {
    mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot",
    mavlink.MAV_AUTOPILOT_PX4: "px4",
}

INT_PARAM_TYPES = frozenset(
    {
        mavlink.MAV_PARAM_TYPE_UINT8,
        mavlink.MAV_PARAM_TYPE_INT8,
        mavlink.MAV_PARAM_TYPE_UINT16,
        mavlink.MAV_PARAM_TYPE_INT16,
        mavlink.MAV_PARAM_TYPE_UINT32,
        mavlink.MAV_PARAM_TYPE_INT32,
    }
)


def encode_param(value: float, param_type: int, bytewise: bool) -> float:
    """The float that carries ``value`` in PARAM_SET/PARAM_VALUE.

    PX4 encodes integer parameters bytewise (the int's bytes reinterpreted as a float);
    ArduPilot casts the value. ``bytewise`` selects PX4's convention.
    """
    if bytewise and param_type in INT_PARAM_TYPES:
        return struct.unpack("<f", struct.pack("<i", int(round(value))))[0]
    return float(value)


def decode_param(raw: float, param_type: int, bytewise: bool) -> float:
    """Inverse of ``encode_param``."""
    if bytewise and param_type in INT_PARAM_TYPES:
        return float(struct.unpack("<i", struct.pack("<f", raw))[0])
    return float(raw)


def param_id_str(pid) -> str:
    if isinstance(pid, bytes):
        pid = pid.decode("ascii", "replace")
    return pid.split("\x00", 1)[0]


def f32(v: float) -> float:
    """Round a float to what a float32 field carries."""
    if math.isnan(v) or math.isinf(v):
        return v
    if abs(v) > FLOAT32_MAX:
        return math.copysign(math.inf, v)
    return struct.unpack("<f", struct.pack("<f", v))[0]


FLOAT32_MAX = 3.4028234663852886e38


def item_fields(it, target: tuple[int, int], mission_type: int = 0) -> dict:
    """The fields MISSION_ITEM(_INT) carries for a ``MissionItem``, except x and y (their units differ)."""
    return dict(
        target_system=target[0],
        target_component=target[1],
        seq=it.seq,
        frame=it.frame,
        command=it.command,
        current=it.current,
        autocontinue=it.autocontinue,
        param1=it.param1,
        param2=it.param2,
        param3=it.param3,
        param4=it.param4,
        z=it.z_m,
        mission_type=mission_type,
    )


def item_from_msg(msg):
    """The ``MissionItem`` a MISSION_ITEM_INT (degE7) or legacy MISSION_ITEM (degrees) carries.

    Raises ``ValueError`` (from ``MissionItem``) for a position out of range.
    """
    from uavplan.missions.items import MissionItem

    if msg.get_type() == "MISSION_ITEM_INT":
        lat, lon = msg.x / 1e7, msg.y / 1e7
    else:
        lat, lon = float(msg.x), float(msg.y)
    return MissionItem(
        seq=msg.seq,
        command=msg.command,
        frame=msg.frame,
        param1=float(msg.param1),
        param2=float(msg.param2),
        param3=float(msg.param3),
        param4=float(msg.param4),
        x_lat=lat,
        y_lon=lon,
        z_m=float(msg.z),
        autocontinue=msg.autocontinue,
        current=msg.current,
        mission_type=getattr(msg, "mission_type", mavlink.MAV_MISSION_TYPE_MISSION),
    )
