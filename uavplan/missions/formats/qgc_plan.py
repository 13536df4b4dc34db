"""QGroundControl ``.plan`` files (JSON): write one mission, read one back.

Layout as QGroundControl 4.x writes it (its PlanMasterController / MissionController, and what
MAVSDK's importer requires): ``fileType "Plan"``, ``version 1``, and the three objects
``mission`` (version 2), ``geoFence`` and ``rallyPoints`` (both version 2). The
home position lives in ``mission.plannedHomePosition`` ([lat, lon, AMSL m]) and never among the
items, whatever the firmware. Each item is a ``SimpleItem`` with 7 params (lat/lon/alt are
params 5..7; NaN is written as null); ``doJumpId`` is the item's 1-based position and a DO_JUMP's
param1 names its target's doJumpId (QGC's convention), not a MAVLink sequence number.

With a scenario's airspace (``plan_dict(..., airspace=...)``), ``geoFence`` holds its zones as drawn
(no planning margin) as QGC 4.x saves them: ``polygons`` ``{"inclusion", "polygon": [[lat, lon], …],
"version": 1}`` and ``circles`` ``{"circle": {"center": [lat, lon], "radius": m}, "inclusion",
"version": 1}``, inclusion for the keep-in area, exclusion for keep-out zones; ``rallyPoints.points``
holds ``[lat, lon, alt above home]`` per rally point. Positions are rounded to 1e-7° as the fence and
rally items are (``uavplan.missions.fence``), so the file and an upload hold the same numbers.
``loads_plan_airspace`` reads them back as those items. Without an airspace both stay empty.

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
from uavplan.missions.items import FIRMWARES, POSITIONAL_COMMANDS, Mission, MissionItem, degE7, mavlink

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
    airspace=None,
) -> dict[str, Any]:
    """The .plan JSON object for ``mission`` (speeds default to its DO_CHANGE_SPEED); ``airspace`` (an
    ``uavplan.model.airspace.Airspace`` or None) fills ``geoFence`` and ``rallyPoints``."""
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
        "geoFence": geofence_dict(airspace),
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
        "rallyPoints": rally_dict(airspace),
        # [name, value] pairs, not an object: the keys are sorted on output and order matters
        # (the link sets them in this order).
        "uavplan": {"uav_id": mission.uav_id, "params": [[k, param_value(v)] for k, v in mission.params]},
        "version": 1,
    }
    return out


GEOFENCE_VERSION = 2  # GeoFenceController: QGC ignores version 1 fences and refuses others
RALLY_VERSION = 2  # RallyPointController
FENCE_SHAPE_VERSION = 1  # QGCFencePolygon / QGCFenceCircle


def geofence_dict(airspace) -> dict[str, Any]:
    """The .plan ``geoFence`` object of ``airspace`` (None: the empty fence every plan carries)."""
    polygons: list[dict[str, Any]] = []
    circles: list[dict[str, Any]] = []
    for z in airspace.zones if airspace is not None else ():
        inclusion = z.kind == "keep-in"
        if z.circle is not None:
            lat, lon, r = z.circle
            circles.append(
                {
                    "circle": {"center": [degE7(lat), degE7(lon)], "radius": float(r)},
                    "inclusion": inclusion,
                    "version": FENCE_SHAPE_VERSION,
                }
            )
        else:
            polygons.append(
                {
                    "inclusion": inclusion,
                    "polygon": [[degE7(lat), degE7(lon)] for lat, lon in z.polygon],
                    "version": FENCE_SHAPE_VERSION,
                }
            )
    return {"circles": circles, "polygons": polygons, "version": GEOFENCE_VERSION}


def rally_dict(airspace) -> dict[str, Any]:
    """The .plan ``rallyPoints`` object of ``airspace``: [lat, lon, alt above home] per point."""
    points = [[degE7(r.lat), degE7(r.lon), float(r.alt_m)] for r in (airspace.rally if airspace is not None else ())]
    return {"points": points, "version": RALLY_VERSION}


def param_value(v: float) -> float | int:
    """A parameter value as JSON shows it: whole numbers as integers (MIS_OPTIONS 4, not 4.0)."""
    return int(v) if float(v).is_integer() else float(v)


def dumps_plan(
    mission: Mission,
    cruise_speed_mps: float | None = None,
    hover_speed_mps: float | None = None,
    airspace=None,
) -> str:
    """``mission`` as .plan text (4-space indented JSON with sorted keys, as QGC writes it); ``airspace``
    as for ``plan_dict``."""
    d = plan_dict(mission, cruise_speed_mps=cruise_speed_mps, hover_speed_mps=hover_speed_mps, airspace=airspace)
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


def loads_plan_airspace(text: str, source: str = ".plan") -> tuple[list[MissionItem], list[MissionItem]]:
    """The fence and rally points of .plan text as MAVLink items: (fence, rally), seq from 0.

    The fence items are those ``uavplan.missions.fence.fence_items`` makes, polygons first (in file
    order), then circles: QGC keeps them in two lists, so a mix of both comes back grouped by shape.
    A plan without a fence or rally points gives empty lists. Raises ``MissionError`` naming the file
    and the key that is malformed.
    """
    from uavplan.missions.fence import FENCE, FENCE_FRAME, RALLY, RALLY_FRAME

    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionError(f"{source}: not valid JSON: {exc}") from None
    if not isinstance(d, dict) or d.get("fileType") != "Plan":
        raise MissionError(f'{source}: not a QGroundControl plan (fileType must be "Plan")')
    fence: list[MissionItem] = []
    gf = d.get("geoFence", {"version": GEOFENCE_VERSION, "polygons": [], "circles": []})
    if not isinstance(gf, dict):
        raise MissionError(f"{source}: geoFence must be an object, got {gf!r}")
    if gf.get("version") != GEOFENCE_VERSION:
        raise MissionError(
            f"{source}: geoFence version {gf.get('version')!r} is not supported (expected {GEOFENCE_VERSION}, as "
            f"QGroundControl 4 saves it; QGC ignores older fences too): draw the fence again and save the plan"
        )

    def point(v: Any, where: str, n: int) -> list[float]:
        if not isinstance(v, list) or len(v) < n:
            raise MissionError(f"{where}: expected [lat, lon{', alt' if n == 3 else ''}], got {v!r}")
        vals = [_num(x, where) for x in v[:n]]
        if not all(math.isfinite(x) for x in vals) or not (-90 <= vals[0] <= 90 and -180 <= vals[1] <= 180):
            raise MissionError(f"{where}: latitude in -90..90 and longitude in -180..180 expected, got {v!r}")
        return vals

    def inclusion(obj: dict[str, Any], where: str) -> bool:
        inc = obj.get("inclusion")
        if not isinstance(inc, bool):
            raise MissionError(f"{where}: inclusion must be true or false, got {inc!r}")
        return inc

    def add(cmd: int, lat: float, lon: float, p1: float) -> None:
        fence.append(
            MissionItem(
                seq=len(fence),
                command=cmd,
                frame=FENCE_FRAME,
                param1=p1,
                x_lat=degE7(lat),
                y_lon=degE7(lon),
                mission_type=FENCE,
            )
        )

    for key in ("polygons", "circles"):
        if not isinstance(gf.get(key, []), list):
            raise MissionError(f"{source}: geoFence.{key} must be a list, got {gf.get(key)!r}")
    for k, poly in enumerate(gf.get("polygons", [])):
        where = f"{source}: geoFence.polygons[{k}]"
        if not isinstance(poly, dict):
            raise MissionError(f"{where}: must be an object, got {poly!r}")
        inc = inclusion(poly, where)
        corners = poly.get("polygon")
        if not isinstance(corners, list) or len(corners) < 3:
            raise MissionError(f"{where}: polygon must list at least 3 [lat, lon] corners, got {corners!r}")
        cmd = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION if inc else mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        for c, v in enumerate(corners):
            lat, lon = point(v, f"{where}.polygon[{c}]", 2)
            add(cmd, lat, lon, float(len(corners)))
    for k, circ in enumerate(gf.get("circles", [])):
        where = f"{source}: geoFence.circles[{k}]"
        if not isinstance(circ, dict) or not isinstance(circ.get("circle"), dict):
            raise MissionError(f'{where}: must be {{"circle": {{"center": [lat, lon], "radius": m}}, "inclusion": …}}')
        inc = inclusion(circ, where)
        lat, lon = point(circ["circle"].get("center"), f"{where}.circle.center", 2)
        r = _num(circ["circle"].get("radius"), f"{where}.circle.radius")
        if not (math.isfinite(r) and r > 0):
            raise MissionError(f"{where}: circle.radius must be a number of metres > 0, got {circ['circle'].get('radius')!r}")
        add(mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION if inc else mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, lat, lon, r)
    rp = d.get("rallyPoints", {"version": RALLY_VERSION, "points": []})
    if not isinstance(rp, dict) or rp.get("version") != RALLY_VERSION or not isinstance(rp.get("points", []), list):
        raise MissionError(
            f'{source}: rallyPoints must be {{"points": [[lat, lon, alt], …], "version": {RALLY_VERSION}}}, got {rp!r}'
        )
    rally = []
    for k, v in enumerate(rp.get("points", [])):
        lat, lon, alt = point(v, f"{source}: rallyPoints.points[{k}]", 3)
        rally.append(
            MissionItem(
                seq=k,
                command=mavlink.MAV_CMD_NAV_RALLY_POINT,
                frame=RALLY_FRAME,
                x_lat=degE7(lat),
                y_lon=degE7(lon),
                z_m=alt,
                mission_type=RALLY,
            )
        )
    return fence, rally


def read_plan_airspace(path: str | os.PathLike) -> tuple[list[MissionItem], list[MissionItem]]:
    """The fence and rally items of a .plan file (see ``loads_plan_airspace``)."""
    path = Path(path)
    return loads_plan_airspace(read_text(path, MissionError), source=str(path))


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


__all__ = [
    "dumps_plan",
    "loads_plan",
    "loads_plan_airspace",
    "read_plan",
    "read_plan_airspace",
    "write_plan",
    "plan_dict",
    "geofence_dict",
    "rally_dict",
    "FIRMWARES",
]
