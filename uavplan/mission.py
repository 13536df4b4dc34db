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


FIRMWARES = ("px4", "ardupilot")


@dataclass(frozen=True)
class Mission:
    """One vehicle's mission in the internal form (``items`` has no home slot).

    ``home`` is (lat, lon, alt_amsl_m) of the base. ``params`` are vehicle parameters the mission
    relies on (ArduPilot continuous swap legs need ``MIS_OPTIONS=4`` and ``DISARM_DELAY=0``).
    """

    uav_id: int
    firmware: str
    home: tuple[float, float, float]
    items: tuple[MissionItem, ...]
    params: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        if self.firmware not in FIRMWARES:
            raise ValueError(f"mission for UAV {self.uav_id}: firmware must be one of {FIRMWARES}, got {self.firmware!r}")

    def wire_items(self) -> list[MissionItem]:
        """The items as they go to the vehicle: ArduPilot gets home at seq 0, PX4 does not."""
        from dataclasses import replace

        out: list[MissionItem] = []
        if self.firmware == "ardupilot":
            lat, lon, alt = self.home
            out.append(
                MissionItem(
                    seq=0,
                    command=mavlink.MAV_CMD_NAV_WAYPOINT,
                    frame=mavlink.MAV_FRAME_GLOBAL,
                    x_lat=lat,
                    y_lon=lon,
                    z_m=alt,
                )
            )
        base = len(out)
        for i, it in enumerate(self.items):
            out.append(replace(it, seq=base + i))
        return out

    @classmethod
    def from_wire(
        cls,
        items: list[MissionItem],
        firmware: str,
        uav_id: int = 1,
        home: tuple[float, float, float] | None = None,
        params: tuple[tuple[str, float], ...] = (),
    ) -> "Mission":
        """Inverse of ``wire_items``: strip ArduPilot's home slot (its position becomes ``home``)."""
        from dataclasses import replace

        items = list(items)
        if firmware == "ardupilot" and items:
            h = items[0]
            if home is None:
                home = (h.x_lat, h.y_lon, h.z_m)
            items = items[1:]
        if home is None:
            home = (0.0, 0.0, 0.0)
        return cls(
            uav_id=uav_id,
            firmware=firmware,
            home=home,
            items=tuple(replace(it, seq=i) for i, it in enumerate(items)),
            params=params,
        )
