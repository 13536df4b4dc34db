"""Mission items: the one internal form every exporter and the link share.

A ``MissionItem`` is one MAVLink mission item as MISSION_ITEM_INT carries it, with lat/lon in
degrees (floats) rather than 1e7 integers. Internal lists hold no home slot; the per-firmware
conversion (ArduPilot puts home at seq 0, PX4 does not) happens at export and upload time.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink import mavutil

mavlink = mavutil.mavlink

# Commands whose x/y are a position (lat/lon) rather than free parameters.
POSITIONAL_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_NAV_WAYPOINT,
        mavlink.MAV_CMD_NAV_TAKEOFF,
        mavlink.MAV_CMD_NAV_LAND,
        mavlink.MAV_CMD_NAV_LOITER_UNLIM,
        mavlink.MAV_CMD_NAV_LOITER_TIME,
        mavlink.MAV_CMD_NAV_LOITER_TURNS,
    }
)


@dataclass(frozen=True)
class MissionItem:
    """One mission item; ``x_lat``/``y_lon`` in degrees for positional commands, ``z_m`` metres.

    ``seq`` is the index in the list it belongs to; ``current`` marks the item to start at.
    """

    seq: int
    command: int
    frame: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x_lat: float = 0.0
    y_lon: float = 0.0
    z_m: float = 0.0
    autocontinue: int = 1
    current: int = 0
    mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION

    def __post_init__(self) -> None:
        if self.seq < 0:
            raise ValueError(f"mission item: seq must be >= 0, got {self.seq}")
        if not (-90.0 <= self.x_lat <= 90.0):
            raise ValueError(f"mission item {self.seq}: latitude out of range, got {self.x_lat}")
        if not (-180.0 <= self.y_lon <= 180.0):
            raise ValueError(f"mission item {self.seq}: longitude out of range, got {self.y_lon}")

    @property
    def x_int(self) -> int:
        """Latitude as MISSION_ITEM_INT carries it (degE7)."""
        return int(round(self.x_lat * 1e7))

    @property
    def y_int(self) -> int:
        """Longitude as MISSION_ITEM_INT carries it (degE7)."""
        return int(round(self.y_lon * 1e7))
