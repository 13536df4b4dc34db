"""The geofence and rally points as MAVLink items (issue 25): what ``upload`` sends as MISSION_TYPE_FENCE and
MISSION_TYPE_RALLY with the mission protocol, and what the ArduPilot fence and rally files hold.

From a scenario's airspace (``uavplan.model.airspace``), for both firmwares:

* a polygon zone: one MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION (keep-out) or ..._INCLUSION (keep-in) item per
  corner, param1 = the polygon's corner count (how the receiver groups consecutive vertices into polygons);
* a circle zone: one MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION / ..._INCLUSION item, param1 = the radius (m), after
  every polygon (PX4 1.16 discards areas when a polygon follows a circle; ``fence_items``);
* a rally point: one MAV_CMD_NAV_RALLY_POINT item at its altitude above home.

The fence is the zones as drawn, without the planning margin: the margin keeps the routes away from the fence,
the fence is what the vehicle enforces. Positions are rounded to degE7 (what MISSION_ITEM_INT carries), so files,
uploads and read-backs hold the same numbers.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from uavplan.missions.items import MissionItem, degE7

FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY
# Fence items carry absolute positions without an altitude (QGroundControl writes MAV_FRAME_GLOBAL); rally points
# an altitude above home.
FENCE_FRAME = mavlink.MAV_FRAME_GLOBAL
RALLY_FRAME = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT

FENCE_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT,
    }
)


def fence_items(airspace) -> list[MissionItem]:
    """The fence items of ``airspace`` (an ``Airspace`` or None), seq from 0 (mission_type FENCE): the polygons in zone
    order, then the circles in zone order.

    Circles go last because PX4 1.16 does not load a polygon that follows a circle as it loads the same polygon
    placed before it (measured, tools/record_fence.py): with field-zones' areas in the scenario's order (keep-out
    polygon, keep-out circle, keep-in polygon) it reports "Geofence invalid, doesn't contain Home position" three
    times and discards what it judged so; with the circle last it loads them without a word. ArduPilot takes
    either order.
    """
    out: list[MissionItem] = []
    if airspace is None:
        return out
    zones = [z for z in airspace.zones if z.circle is None] + [z for z in airspace.zones if z.circle is not None]
    for z in zones:
        keep_in = z.kind == "keep-in"
        if z.circle is not None:
            lat, lon, r = z.circle
            cmd = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION if keep_in else mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
            out.append(_item(len(out), cmd, FENCE_FRAME, FENCE, lat, lon, param1=float(r)))
            continue
        cmd = (
            mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION if keep_in else mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        )
        for lat, lon in z.polygon:
            out.append(_item(len(out), cmd, FENCE_FRAME, FENCE, lat, lon, param1=float(len(z.polygon))))
    return out


def rally_items(airspace) -> list[MissionItem]:
    """The rally points of ``airspace`` (an ``Airspace`` or None), seq from 0 (mission_type RALLY)."""
    if airspace is None:
        return []
    return [
        _item(k, mavlink.MAV_CMD_NAV_RALLY_POINT, RALLY_FRAME, RALLY, r.lat, r.lon, z=float(r.alt_m))
        for k, r in enumerate(airspace.rally)
    ]


def _item(seq: int, cmd: int, frame: int, mission_type: int, lat: float, lon: float, *, param1: float = 0.0, z: float = 0.0):
    return MissionItem(
        seq=seq,
        command=cmd,
        frame=frame,
        param1=param1,
        x_lat=degE7(lat),
        y_lon=degE7(lon),
        z_m=z,
        mission_type=mission_type,
    )
