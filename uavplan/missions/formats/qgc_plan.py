"""QGroundControl ``.plan`` files (JSON): write one mission, read one back.

Layout as QGroundControl 4.x writes it (its PlanMasterController / MissionController, and what
MAVSDK's importer requires): ``fileType "Plan"``, ``version 1``, and the three objects
``mission`` (version 2), ``geoFence`` and ``rallyPoints`` (both version 2, empty here). The
home position lives in ``mission.plannedHomePosition`` ([lat, lon, AMSL m]) and never among the
items, whatever the firmware. Each item is a ``SimpleItem`` with 7 params (lat/lon/alt are
params 5..7; NaN is written as null); ``doJumpId`` is the item's 1-based position and a DO_JUMP's
param1 names its target's doJumpId (QGC's convention), not a MAVLink sequence number.

A top-level ``uavplan`` object keeps what QGC has no place for (UAV id, required vehicle
parameters); QGC and MAVSDK ignore it.
"""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path
from typing import Any

from uavplan.errors import MissionError
from uavplan.fileio import atomic_write_text, read_text
from uavplan.missions.items import FIRMWARES, POSITIONAL_COMMANDS, Mission, MissionItem, mavlink

FIRMWARE_TYPE = {"px4": mavlink.MAV_AUTOPILOT_PX4, "ardupilot": mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA}
FIRMWARE_OF_TYPE = {v: k for k, v in FIRMWARE_TYPE.items()}
VEHICLE_TYPE = mavlink.MAV_TYPE_QUADROTOR
ALTITUDE_MODE_RELATIVE = 1  # QGroundControlQmlGlobal::AltitudeModeRelative
ALTITUDE_MODE_ABSOLUTE = 2
DEFAULT_CRUISE_SPEED_MPS = 15.0  # QGC's defaults when the mission sets no speed
DEFAULT_HOVER_SPEED_MPS = 5.0


def jump_offset(firmware: str) -> int:
    """Wire seq of the first item: 1 on ArduPilot (home at 0), 0 on PX4."""
    return 1 if firmware == "ardupilot" else 0


def _json_num(v: float) -> float | int | None:
    if isinstance(v, float) and math.isnan(v):
        return None
    if isinstance(v, float) and math.isinf(v):
        raise MissionError(f"a mission item parameter is infinite ({v}); .plan cannot hold it")
    return v


def _speed_of(mission: Mission) -> float | None:
    for it in mission.items:
        if it.command == mavlink.MAV_CMD_DO_CHANGE_SPEED and it.param2 > 0:
            return float(it.param2)
    return None


def plan_dict(
    mission: Mission,
    cruise_speed_mps: float | None = None,
    hover_speed_mps: float | None = None,
) -> dict[str, Any]:
    """The .plan JSON object for ``mission`` (speeds default to its DO_CHANGE_SPEED)."""
    speed = _speed_of(mission)
    cruise = cruise_speed_mps if cruise_speed_mps is not None else (speed or DEFAULT_CRUISE_SPEED_MPS)
    hover = hover_speed_mps if hover_speed_mps is not None else (speed or DEFAULT_HOVER_SPEED_MPS)
    off = jump_offset(mission.firmware)
    n = len(mission.items)
    items = []
    for i, it in enumerate(mission.items):
        p1 = it.param1
        if it.command == mavlink.MAV_CMD_DO_JUMP:
            target = int(round(p1)) - off  # wire seq -> index in items
            if not 0 <= target < n:
                raise MissionError(
                    f"UAV {mission.uav_id}: item {i}: DO_JUMP to seq {p1:g} is outside the mission "
                    f"(items at seq {off}..{off + n - 1})"
                )
            p1 = float(target + 1)  # QGC: param1 is the target's doJumpId
        obj: dict[str, Any] = {
            "autoContinue": bool(it.autocontinue),
            "command": it.command,
            "doJumpId": i + 1,
            "frame": it.frame,
            "params": [_json_num(v) for v in (p1, it.param2, it.param3, it.param4, it.x_lat, it.y_lon, it.z_m)],
            "type": "SimpleItem",
        }
        if it.command in POSITIONAL_COMMANDS:
            obj["AMSLAltAboveTerrain"] = None
            obj["Altitude"] = it.z_m
            obj["AltitudeMode"] = (
                ALTITUDE_MODE_ABSOLUTE
                if it.frame in (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT)
                else ALTITUDE_MODE_RELATIVE
            )
        items.append(obj)
    lat, lon, alt = mission.home
    out: dict[str, Any] = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "uavplan",
        "mission": {
            "cruiseSpeed": cruise,
            "firmwareType": FIRMWARE_TYPE[mission.firmware],
            "globalPlanAltitudeMode": ALTITUDE_MODE_RELATIVE,
            "hoverSpeed": hover,
            "items": items,
            "plannedHomePosition": [lat, lon, alt],
            "vehicleType": VEHICLE_TYPE,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        # [name, value] pairs, not an object: the keys are sorted on output and order matters
        # (the link sets them in this order).
        "uavplan": {"uav_id": mission.uav_id, "params": [[k, param_value(v)] for k, v in mission.params]},
        "version": 1,
    }
    return out


def param_value(v: float) -> float | int:
    """A parameter value as JSON shows it: whole numbers as integers (MIS_OPTIONS 4, not 4.0)."""
    return int(v) if float(v).is_integer() else float(v)


def dumps_plan(
    mission: Mission,
    cruise_speed_mps: float | None = None,
    hover_speed_mps: float | None = None,
) -> str:
    """``mission`` as .plan text (4-space indented JSON with sorted keys, as QGC writes it)."""
    d = plan_dict(mission, cruise_speed_mps=cruise_speed_mps, hover_speed_mps=hover_speed_mps)
    return json.dumps(d, indent=4, sort_keys=True, allow_nan=False) + "\n"


def write_plan(path: str | os.PathLike, mission: Mission, **kw) -> Path:
    """Write ``mission`` to ``path`` atomically; ``kw`` as for ``dumps_plan``."""
    return atomic_write_text(path, dumps_plan(mission, **kw))


# --------------------------------------------------------------------------- reading


def _num(v: Any, where: str) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MissionError(f"{where}: expected a number or null, got {v!r}")
    return float(v)


def _int(v: Any, where: str) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not float(v).is_integer():
        raise MissionError(f"{where}: expected an integer, got {v!r}")
    return int(v)


def loads_plan(text: str, uav_id: int | None = None, source: str = ".plan") -> Mission:
    """Parse .plan text into a ``Mission`` (home from plannedHomePosition, items without home).

    The firmware comes from ``mission.firmwareType`` (12 PX4, 3 ArduPilot). Only SimpleItems are
    understood; anything else raises ``MissionError`` naming the item.
    """
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionError(f"{source}: not valid JSON: {exc}") from None
    m, firmware = _mission_object(d, source)
    home = _home_position(m.get("plannedHomePosition"), source)
    raw_items = m.get("items")
    if not isinstance(raw_items, list):
        raise MissionError(f"{source}: mission.items must be a list")
    uav_id, params = _uavplan_extra(d.get("uavplan"), uav_id, source)
    off = jump_offset(firmware)
    items = [_simple_item(obj, i, off, source) for i, obj in enumerate(raw_items)]
    return Mission(uav_id=uav_id, firmware=firmware, home=home, items=tuple(items), params=params)


def _mission_object(d: Any, source: str) -> tuple[dict[str, Any], str]:
    """The plan's "mission" object and its firmware, after the file and format versions are checked."""
    if not isinstance(d, dict) or d.get("fileType") != "Plan":
        raise MissionError(f'{source}: not a QGroundControl plan (fileType must be "Plan")')
    if d.get("version") != 1:
        raise MissionError(f"{source}: plan version {d.get('version')!r} is not supported (expected 1)")
    m = d.get("mission")
    if not isinstance(m, dict):
        raise MissionError(f'{source}: no "mission" object')
    if m.get("version") != 2:
        raise MissionError(f"{source}: mission version {m.get('version')!r} is not supported (expected 2)")
    ft = m.get("firmwareType")
    if ft not in FIRMWARE_OF_TYPE:
        raise MissionError(
            f"{source}: firmwareType {ft!r} is neither PX4 ({FIRMWARE_TYPE['px4']}) nor ArduPilot ({FIRMWARE_TYPE['ardupilot']})"
        )
    return m, FIRMWARE_OF_TYPE[ft]


def _home_position(home_raw: Any, source: str) -> tuple[float, float, float]:
    if not isinstance(home_raw, list) or len(home_raw) != 3:
        raise MissionError(f"{source}: plannedHomePosition must be [lat, lon, alt], got {home_raw!r}")
    lat, lon, alt = (_num(v, f"{source}: plannedHomePosition") for v in home_raw)
    # The home position becomes ArduPilot's seq 0 and PX4's reference: it must be a real place.
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0 and math.isfinite(lon) and -180.0 <= lon <= 180.0):
        raise MissionError(
            f"{source}: plannedHomePosition must hold a finite latitude in -90..90 and longitude in -180..180, got {home_raw!r}"
        )
    if math.isinf(alt):
        raise MissionError(f"{source}: plannedHomePosition altitude must be finite, got {home_raw!r}")
    return lat, lon, alt


def _uavplan_extra(raw_extra: Any, uav_id: int | None, source: str) -> tuple[int, tuple[tuple[str, float], ...]]:
    """The UAV id (``uav_id`` if given, else the file's, else 1) and vehicle params of the "uavplan" object."""
    extra = raw_extra if isinstance(raw_extra, dict) else {}
    if uav_id is None:
        uav_id = int(extra.get("uav_id", 1)) if isinstance(extra.get("uav_id", 1), int) else 1
    raw_params = extra.get("params") or []
    if isinstance(raw_params, dict):
        raw_params = list(raw_params.items())
    try:
        params = tuple((str(k), float(v)) for k, v in raw_params)
    except (TypeError, ValueError):
        raise MissionError(f"{source}: uavplan.params must be [name, value] pairs, got {raw_params!r}") from None
    return uav_id, params


def _simple_item(obj: Any, i: int, off: int, source: str) -> MissionItem:
    """Item ``i`` (a SimpleItem) as a ``MissionItem``; a DO_JUMP's doJumpId becomes a wire seq (``off``: home slot)."""
    where = f"{source}: mission item {i + 1}"
    if not isinstance(obj, dict) or obj.get("type") != "SimpleItem":
        kind = obj.get("type") if isinstance(obj, dict) else obj
        raise MissionError(f"{where}: only SimpleItem is supported, got {kind!r}")
    for key in ("command", "frame", "params", "autoContinue"):
        if key not in obj:
            raise MissionError(f"{where}: missing {key!r}")
    ps = obj["params"]
    if not isinstance(ps, list) or len(ps) != 7:
        raise MissionError(f"{where}: params must be a list of 7 values, got {ps!r}")
    vals = [_num(v, f"{where}: params") for v in ps]
    command = _int(obj["command"], f"{where}: command")
    if command == mavlink.MAV_CMD_DO_JUMP:
        if not (math.isfinite(vals[0]) and vals[0] >= 1):
            raise MissionError(f"{where}: DO_JUMP param1 must be the target's doJumpId (an integer >= 1), got {ps[0]!r}")
        vals[0] = float(int(round(vals[0])) - 1 + off)  # doJumpId -> wire seq
    try:
        return MissionItem(
            seq=i,
            command=command,
            frame=_int(obj["frame"], f"{where}: frame"),
            param1=vals[0],
            param2=vals[1],
            param3=vals[2],
            param4=vals[3],
            x_lat=0.0 if math.isnan(vals[4]) else vals[4],
            y_lon=0.0 if math.isnan(vals[5]) else vals[5],
            z_m=vals[6],
            autocontinue=1 if obj["autoContinue"] else 0,
        )
    except ValueError as exc:
        raise MissionError(f"{where}: {exc}") from None


_UAV_RE = re.compile(r"uav(\d+)", re.IGNORECASE)


def uav_id_from_name(path: str | os.PathLike) -> int | None:
    """The N of a file named like ``uavN-…`` (as ``export`` names them), else None."""
    mo = _UAV_RE.search(Path(path).name)
    return int(mo.group(1)) if mo else None


def read_plan(path: str | os.PathLike, uav_id: int | None = None) -> Mission:
    """Read a .plan file into a ``Mission`` (``uav_id``: from the file, else its name uavN-…, else 1)."""
    path = Path(path)
    text = read_text(path, MissionError)
    if uav_id is None and '"uav_id"' not in text:
        uav_id = uav_id_from_name(path)
    return loads_plan(text, uav_id=uav_id, source=str(path))


__all__ = ["dumps_plan", "loads_plan", "read_plan", "write_plan", "plan_dict", "FIRMWARES"]
