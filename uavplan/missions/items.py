"""Mission items: the one internal form every exporter and the link share.

A ``MissionItem`` is one MAVLink mission item as MISSION_ITEM_INT carries it, with lat/lon in
degrees (floats) rather than 1e7 integers. Internal lists hold no home slot; the per-firmware
conversion (ArduPilot puts home at seq 0, PX4 does not) happens at export and upload time.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from dataclasses import replace as _replace

from pymavlink import mavutil

from uavplan.errors import MissionError, ScenarioError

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

    ``home`` is (lat, lon, alt_amsl_m) of the UAV's pad (the base without pads; the base's AMSL
    altitude). ``params`` are vehicle parameters the mission relies on (ArduPilot continuous swap legs need ``MIS_OPTIONS=4`` and ``DISARM_DELAY=0``).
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
            out.append(_replace(it, seq=base + i))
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
            items=tuple(_replace(it, seq=i) for i, it in enumerate(items)),
            params=params,
        )


# --------------------------------------------------------------------------- the builder
#
# Plan -> one Mission per UAV. The item sequences are the ones measured on ArduCopter 4.5.6 and
# PX4 v1.16.0 SITL (docs/FORMATS.md §8, "Battery-swap legs inside one mission"); §2 of the same
# page shows them item by item.

SWAPS = ("sortie", "continuous")
RETURNS = ("land", "rtl")

# Most items one vehicle's mission may hold, counted as on the wire (ArduPilot: home included).
# ArduPilot: AP_Mission stores (storage bytes - 4) / 15 commands, home at index 0. ArduCopter's
# StorageManager layout on 16 KB-storage boards (Pixhawk 1, Cube Black and the like)
# gives the mission 2422 + 2132 + 5204 = 9758 bytes -> 650 commands (boards that keep missions
# on the SD card, BRD_SD_MISSION, hold more: pass max_items). PX4: NUM_MISSIONS_SUPPORTED in
# navigation.h is 500 on NuttX flight controllers (50 on memory-constrained boards, 65534 in SITL).
MISSION_LIMITS = {"ardupilot": 650, "px4": 500}

# PX4 refuses any frame but MAV_FRAME_MISSION for these (PX4 mavlink_mission.cpp).
MISSION_FRAME_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_DO_JUMP,
        mavlink.MAV_CMD_DO_CHANGE_SPEED,
        mavlink.MAV_CMD_DO_LAND_START,
        mavlink.MAV_CMD_NAV_DELAY,
        mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH,
        mavlink.MAV_CMD_CONDITION_DELAY,
    }
)

# Navigation items use the relative-altitude frame (3). MAVLink deprecates the *_INT twins
# (6 = GLOBAL_RELATIVE_ALT_INT): MISSION_ITEM_INT with frame 3 already carries degE7 integers;
# QGroundControl and Mission Planner files use 3, and ArduPilot reads 3 back (it answers 6 with 3).
NAV_FRAME = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
CMD_FRAME = mavlink.MAV_FRAME_MISSION


def degE7(deg: float) -> float:
    """``deg`` rounded to the nearest 1e-7 degree (the MISSION_ITEM_INT resolution)."""
    return round(float(deg) * 1e7) / 1e7


def cruise_altitude_m(scenario, uav_id: int, altitude_step_m: float | None = None) -> float:
    """UAV ``uav_id``'s cruise altitude above home: altitude_m + (uav_id - 1) * step."""
    return scenario.fleet.cruise_altitude_m(uav_id, altitude_step_m)


def _finite(name: str, value: float, *, positive: bool = False, where: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise MissionError(f"{where}: {name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or (v <= 0 if positive else v < 0):
        raise MissionError(f"{where}: {name} must be {'> 0' if positive else '>= 0'} and finite, got {value!r}")
    return v


def _renumber(items: list[MissionItem]) -> tuple[MissionItem, ...]:
    return tuple(_replace(it, seq=i) for i, it in enumerate(items))


def resolve_return(scenario, ret: str | None, where: str = "mission") -> str:
    """How a mission ends: ``ret`` if given, else the return the timing model assumes (LAND).

    An explicit ``ret`` that differs from the copter model's ``return`` warns: the model times
    the return (an RTL climbs, loiters and flies at its own speed), so the plan's figures would
    no longer be the flown ones.
    """
    model_ret = getattr(scenario.timing, "return_mode", "land")
    if ret is None:
        return model_ret
    if ret != model_ret and scenario.timing.name != "paper":
        warnings.warn(
            f"{where}: the mission returns with {ret.upper()} but the timing model assumes {model_ret.upper()} "
            f'([timing] return = "{model_ret}"): the plan\'s revisit times will not hold; set it in the scenario and plan again',
            stacklevel=3,
        )
    return ret


def build_mission(
    plan,
    scenario,
    uav_id: int,
    firmware: str,
    *,
    swap: str = "sortie",
    cycles: int = 1,
    ret: str | None = None,
    acceptance_radius_m: float = 2.0,
    hold_s: float = 0.0,
    altitude_step_m: float | None = None,
    speed_mps: float | None = None,
    max_items: int | None = None,
) -> Mission:
    """The mission UAV ``uav_id`` of ``plan`` flies on ``firmware`` ("px4" or "ardupilot").

    One cycle: DO_CHANGE_SPEED to ``speed_mps`` (default: the fleet's, so flown legs match the
    planned ones), NAV_TAKEOFF at the UAV's pad (``Scenario.pad_geo``: the base without pads) to its
    cruise altitude, one NAV_WAYPOINT per
    interior step of its route in route order, then the battery-swap leg:

    - ``swap="sortie"`` (one cycle): NAV_LAND at the base, or NAV_RETURN_TO_LAUNCH (``ret="rtl"``);
    - ``swap="continuous"``, ``cycles=N``: the cycles joined by LAND at the base -> NAV_DELAY swap_s;
      ArduPilot then takes off again with a NAV_TAKEOFF (needs MIS_OPTIONS=4 and DISARM_DELAY=0,
      returned in ``Mission.params``); PX4 gets a second LAND at the base (it is already down:
      the item completes at once) and then flies on to the next waypoint by itself (it rejects a
      NAV_TAKEOFF after the first positional item, and does not climb out of a NAV_DELAY). The last cycle ends as ``ret`` says
      (default: as the scenario's timing model assumes, ``[timing] return``, else LAND).

    Options that make the flight differ from what the plan was timed with (a return, a speed or
    an altitude step other than the scenario's) warn: the plan's revisit times would not hold.

    Raises ``MissionError`` for a bad option, an unknown UAV, or a mission longer than the
    firmware's limit (``MISSION_LIMITS``, or ``max_items``).
    """
    from uavplan.errors import PlanError

    where = f"UAV {uav_id}"
    try:  # a roster's UAV (issue 27): its speed, timing, base (home, swap) and altitude
        scenario = scenario.for_uav(uav_id)
    except ScenarioError as exc:
        raise MissionError(str(exc)) from None
    if firmware not in FIRMWARES:
        raise MissionError(f"{where}: firmware must be one of {', '.join(FIRMWARES)}, got {firmware!r}")
    if swap not in SWAPS:
        raise MissionError(f"{where}: swap must be one of {', '.join(SWAPS)}, got {swap!r}")
    ret = resolve_return(scenario, ret, where)
    if ret not in RETURNS:
        raise MissionError(f"{where}: return must be one of {', '.join(RETURNS)}, got {ret!r}")
    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
        raise MissionError(f"{where}: cycles must be an integer >= 1, got {cycles!r}")
    if swap == "sortie" and cycles != 1:
        raise MissionError(
            f"{where}: a sortie mission is one energy cycle (cycles must be 1, got {cycles}); "
            f"use swap 'continuous' for several cycles in one mission"
        )
    radius = _finite("acceptance_radius_m", acceptance_radius_m, positive=True, where=where)
    hold = _finite("hold_s", hold_s, where=where)
    speed = _finite("speed_mps", scenario.fleet.speed_mps if speed_mps is None else speed_mps, positive=True, where=where)
    step = _finite("altitude_step_m", scenario.fleet.altitude_step if altitude_step_m is None else altitude_step_m, where=where)
    _warn_untimed(scenario, firmware, speed, step, hold, where)
    try:
        uav = plan.uav(uav_id)
    except PlanError as exc:
        raise MissionError(str(exc)) from None
    alt = cruise_altitude_m(scenario, uav_id, step)
    base = scenario.base
    # The UAV's own pad (the base itself without pads): it takes off, lands and is armed there, so its
    # home (and with it ArduPilot's and PX4's RTL) is the pad, as the planner timed it.
    pad_lat, pad_lon = scenario.pad_geo(uav_id)
    if (pad_lat, pad_lon) != (base.lat, base.lon):  # home exactly where the LAND item puts it (degE7)
        pad_lat, pad_lon = degE7(pad_lat), degE7(pad_lon)
    px4 = firmware == "px4"
    # Yaw (param4) of positional items: NaN = "keep the vehicle's yaw mode" (MAVLink; what QGC
    # writes for PX4, where 0 would mean "face north"). ArduCopter ignores it and reads back 0.
    yaw = math.nan if px4 else 0.0
    takeoff = _nav(mavlink.MAV_CMD_NAV_TAKEOFF, pad_lat, pad_lon, alt, yaw)
    land = _nav(mavlink.MAV_CMD_NAV_LAND, pad_lat, pad_lon, 0.0, yaw)
    # Around the zones (issue 25) a leg flies through its corners: passing waypoints (no hold), never visits.
    corners = scenario.route_corners(uav.route, uav_id) if getattr(scenario, "has_zones", False) else None

    def passing(k: int) -> list[MissionItem]:
        if not corners:
            return []
        return [_nav(mavlink.MAV_CMD_NAV_WAYPOINT, la, lo, alt, yaw, param2=radius) for la, lo in corners[k]]

    waypoints: list[MissionItem] = []
    for k, node in enumerate(map(scenario.node, uav.route)):
        waypoints += passing(k)
        waypoints += site_items(node, firmware, alt, hold=hold, radius=radius, yaw=yaw, where=where)
    waypoints += passing(len(uav.route))  # the way home
    final_leg = _cmd(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH) if ret == "rtl" else land

    items: list[MissionItem] = [
        # param1 1 = ground speed, param3 -1 = throttle unchanged, param4 0 = absolute speed.
        _cmd(mavlink.MAV_CMD_DO_CHANGE_SPEED, param1=1.0, param2=speed, param3=-1.0, param4=0.0),
        takeoff,
    ]
    for c in range(cycles):
        items += waypoints
        if c == cycles - 1:
            items.append(final_leg)
            break
        items += _swap_leg(land, takeoff, float(scenario.swap_total_s), px4)

    params: tuple[tuple[str, float], ...] = ()
    if swap == "continuous" and cycles > 1 and not px4:
        params = (("MIS_OPTIONS", 4.0), ("DISARM_DELAY", 0.0))
    mission = Mission(
        uav_id=uav_id, firmware=firmware, home=(pad_lat, pad_lon, base.alt_amsl_m), items=_renumber(items), params=params
    )
    check_mission(mission, max_items=max_items)
    return mission


# The DO items a site's actions write (issue 26), both firmwares; the watch and the flying mock credit a
# MISSION_ITEM_REACHED naming one of them to the waypoint before it (docs/LINK.md, "Site actions on real autopilots").
SITE_ACTION_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_DO_MOUNT_CONTROL,
        mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
        mavlink.MAV_CMD_VIDEO_START_CAPTURE,
        mavlink.MAV_CMD_VIDEO_STOP_CAPTURE,
        mavlink.MAV_CMD_IMAGE_START_CAPTURE,
        mavlink.MAV_CMD_DO_DIGICAM_CONTROL,
        mavlink.MAV_CMD_CONDITION_YAW,
    }
)


def site_items(
    node, firmware: str, alt: float, *, hold: float = 0.0, radius: float = 2.0, yaw: float | None = None, where: str = ""
) -> list[MissionItem]:
    """The items of one visit of ``node`` (a ``Scenario`` node) on ``firmware`` (docs/FORMATS.md, "Site actions").

    A site without actions: one NAV_WAYPOINT (hold ``hold``). With actions, in this order:
    ``[gimbal] [video start] NAV_WAYPOINT(hold = dwell, PX4: yaw = heading) [ArduPilot: CONDITION_YAW heading]
    [photo] [video stop]``. The gimbal (ArduPilot DO_MOUNT_CONTROL pitch, 0, 0; PX4
    DO_GIMBAL_MANAGER_PITCHYAW pitch, NaN, NaN, NaN) runs when the previous item finishes, so it is set on the
    way in; the items after the waypoint run at the end of its hold on both firmwares (measured). Only values
    each autopilot keeps: ArduPilot refuses NaN in these commands' params 1-4, PX4 refuses CONDITION_YAW.
    """
    px4 = firmware == "px4"
    if yaw is None:
        yaw = math.nan if px4 else 0.0
    if not getattr(node, "has_actions", False):
        return [_nav(mavlink.MAV_CMD_NAV_WAYPOINT, node.lat, node.lon, alt, yaw, param1=hold, param2=radius)]
    dwell = node.hold_s(hold)
    if not px4 and not float(dwell).is_integer():
        warnings.warn(
            f"{where}: site {node.id} dwell_s {dwell:g} s: ArduCopter keeps whole seconds of a waypoint's hold time "
            f"(it will hold {int(dwell)} s)",
            stacklevel=3,
        )
    heading = node.heading_deg
    wp_yaw = float(heading) if (px4 and heading is not None) else yaw
    before: list[MissionItem] = []
    after: list[MissionItem] = []
    if node.gimbal_pitch_deg is not None:
        pitch = float(node.gimbal_pitch_deg)
        if px4:
            before.append(
                _cmd(mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, param1=pitch, param2=math.nan, param3=math.nan, param4=math.nan)
            )
        else:
            before.append(_cmd(mavlink.MAV_CMD_DO_MOUNT_CONTROL, param1=pitch, param2=0.0, param3=0.0))
    action = node.action_kind
    if action == "video":
        before.append(_cmd(mavlink.MAV_CMD_VIDEO_START_CAPTURE))
    if heading is not None and not px4:
        # param2 0: the default rate; param3 0: the shorter way; param4 0: an absolute heading.
        after.append(_cmd(mavlink.MAV_CMD_CONDITION_YAW, param1=float(heading)))
    if action == "photo":
        n = node.photo_count
        # param1 0: all cameras; param2 interval (s) between shots; param3 how many; param4 0: no sequence number.
        after.append(_cmd(mavlink.MAV_CMD_IMAGE_START_CAPTURE, param2=1.0 if n > 1 else 0.0, param3=float(n)))
    if action == "video":
        after.append(_cmd(mavlink.MAV_CMD_VIDEO_STOP_CAPTURE))
    wp = _nav(mavlink.MAV_CMD_NAV_WAYPOINT, node.lat, node.lon, alt, wp_yaw, param1=dwell, param2=radius)
    return [*before, wp, *after]


def _warn_untimed(scenario, firmware: str, speed: float, step: float, hold: float, where: str) -> None:
    """Warn (at ``build_mission``'s caller) about options that make the flight differ from what the plan was timed with."""
    if scenario.timing.name != "paper":  # the paper's model times none of these
        if speed != scenario.fleet.speed_mps:
            warnings.warn(
                f"{where}: cruise speed {speed:g} m/s differs from the {scenario.fleet.speed_mps:g} m/s "
                f"the plan was timed at: revisit times will not hold",
                stacklevel=3,
            )
        if step != scenario.fleet.altitude_step:
            warnings.warn(
                f"{where}: altitude step {step:g} m differs from the scenario's {scenario.fleet.altitude_step:g} m "
                f"the plan was timed with (climb and descent times change)",
                stacklevel=3,
            )
    if firmware == "ardupilot" and not float(hold).is_integer():
        warnings.warn(
            f"{where}: hold_s {hold:g} s: ArduCopter keeps whole seconds of a waypoint's hold time (it will hold {int(hold)} s)",
            stacklevel=3,
        )


def _nav(command: int, lat: float, lon: float, z: float, yaw: float, *, param1: float = 0.0, param2: float = 0.0) -> MissionItem:
    """A positional item (renumbered later). Positions rounded to the degE7 integers MISSION_ITEM_INT
    carries, so every file and every upload holds exactly these numbers (error <= 5e-8 degrees, ~6 mm)."""
    return MissionItem(
        seq=0,
        command=command,
        frame=NAV_FRAME,
        param1=param1,
        param2=param2,
        param4=yaw,
        x_lat=degE7(lat),
        y_lon=degE7(lon),
        z_m=z,
    )


def _cmd(command: int, *, param1: float = 0.0, param2: float = 0.0, param3: float = 0.0, param4: float = 0.0) -> MissionItem:
    """A non-positional item (renumbered later)."""
    return MissionItem(seq=0, command=command, frame=CMD_FRAME, param1=param1, param2=param2, param3=param3, param4=param4)


def _swap_leg(land: MissionItem, takeoff: MissionItem, swap_s: float, px4: bool) -> list[MissionItem]:
    """The items between two cycles of a continuous mission: land at the base, wait out the swap, go on."""
    items = [land]
    # NAV_DELAY param1 = seconds; params 2-4 (time of day) 0: what ArduPilot stores and
    # reads back. ArduPilot treats seconds <= 0 as "wait for that time of day", so a zero
    # swap time gets no delay item there (LAND -> TAKEOFF directly is allowed).
    if px4 or swap_s > 0:
        items.append(_cmd(mavlink.MAV_CMD_NAV_DELAY, param1=swap_s))
    if px4:
        # Measured on PX4 1.16 SITL: after LAND -> NAV_DELAY the vehicle stayed on the ground,
        # armed (the next waypoint never started its climb) in every variant tried; straight
        # after a LAND it does climb to the next waypoint. A second LAND at the base after the
        # delay completes at once; with it PX4 took off again, but not in every flight
        # (docs/FORMATS.md, "Battery-swap legs inside one mission").
        items.append(land)
    else:
        items.append(takeoff)
    return items


# ArduPilot (AP_Mission): after a NAV_LAND the mission continues only if MIS_OPTIONS bit 2 is set
# and the next navigation command is a TAKEOFF, with at most these in between.
_LAND_TAKEOFF_GAP = frozenset({mavlink.MAV_CMD_NAV_DELAY, mavlink.MAV_CMD_DO_AUX_FUNCTION})
MIS_OPTIONS_CONTINUE_AFTER_LAND = 4  # MIS_OPTIONS bit 2


def required_params(mission: Mission) -> dict[str, float]:
    """Vehicle parameters the mission's items need to fly as written, whatever file it came from.

    ArduPilot: a NAV_LAND followed (after NAV_DELAY / DO_AUX_FUNCTION items only) by a
    NAV_TAKEOFF is a swap landing inside the mission; it needs ``MIS_OPTIONS`` bit 2 (continue
    after land) and ``DISARM_DELAY=0`` (measured: with the default 10 s the copter disarms during
    the delay), so this returns ``{"MIS_OPTIONS": 4, "DISARM_DELAY": 0}``. Otherwise ``{}``.
    ``MIS_OPTIONS`` is a bitmask: the uploader ORs the bit into the vehicle's value.
    """
    if mission.firmware != "ardupilot":
        return {}
    items = mission.items
    for i, it in enumerate(items):
        if it.command != mavlink.MAV_CMD_NAV_LAND:
            continue
        j = i + 1
        while j < len(items) and items[j].command in _LAND_TAKEOFF_GAP:
            j += 1
        if j < len(items) and items[j].command == mavlink.MAV_CMD_NAV_TAKEOFF:
            return {"MIS_OPTIONS": float(MIS_OPTIONS_CONTINUE_AFTER_LAND), "DISARM_DELAY": 0.0}
    return {}


def check_mission(mission: Mission, max_items: int | None = None) -> None:
    """Refuse what the firmware would refuse: too many items; on PX4 a DO_*/NAV_DELAY/RTL item
    outside MAV_FRAME_MISSION, or a NAV_TAKEOFF after the first positional item (both measured
    or read in PX4's source, docs/FORMATS.md §8). Useful for hand-edited files before upload."""
    check_mission_size(mission, max_items=max_items)
    if mission.firmware != "px4":
        return
    seen_positional = False
    for it in mission.items:
        if it.command in MISSION_FRAME_COMMANDS and it.frame != mavlink.MAV_FRAME_MISSION:
            raise MissionError(
                f"UAV {mission.uav_id}: item {it.seq} (command {it.command}) has frame {it.frame}; "
                f"PX4 accepts only MAV_FRAME_MISSION ({mavlink.MAV_FRAME_MISSION}) for it"
            )
        if it.command == mavlink.MAV_CMD_NAV_TAKEOFF and seen_positional:
            raise MissionError(
                f"UAV {mission.uav_id}: item {it.seq} is a NAV_TAKEOFF after the first positional item; "
                f"PX4 rejects such a mission (use swap legs LAND -> NAV_DELAY -> next waypoint)"
            )
        if it.command in POSITIONAL_COMMANDS:
            seen_positional = True


def check_mission_size(mission: Mission, max_items: int | None = None) -> None:
    """Refuse a mission with more items on the wire than its firmware (or ``max_items``) holds."""
    limit = MISSION_LIMITS[mission.firmware] if max_items is None else int(max_items)
    n = len(mission.wire_items())
    if n > limit:
        home = " including home at seq 0" if mission.firmware == "ardupilot" else ""
        raise MissionError(
            f"UAV {mission.uav_id}: the {mission.firmware} mission has {n} items{home}, more than the "
            f"{limit} the vehicle can hold; use fewer cycles (or a larger max_items if this vehicle "
            f"is known to store more)"
        )


def build_missions(plan, scenario, firmware: str, **kw) -> list[Mission]:
    """``build_mission`` for every UAV of ``plan``, in UAV order (all built before any is returned)."""
    return [build_mission(plan, scenario, u.id, firmware, **kw) for u in plan.uavs]


def mission_notes(mission: Mission, *, swap: str = "sortie", ret: str = "land") -> list[str]:
    """Human notes for an exported mission: the parameters it needs and how the swap works."""
    notes: list[str] = []
    if mission.params:
        notes.append(
            "set "
            + ", ".join(f"{k}={v:g}" for k, v in mission.params)
            + " before flying: ArduCopter continues after LAND only with MIS_OPTIONS bit 2 (4), and "
            "disarms during the NAV_DELAY on the ground unless DISARM_DELAY=0"
        )
    if swap == "continuous" and mission.firmware == "px4":
        notes.append(
            "PX4 stays armed on the ground during each NAV_DELAY; a second LAND at the base after it "
            "completes at once and PX4 takes off by itself towards the next waypoint (no NAV_TAKEOFF "
            "after the first one: PX4 rejects it)"
        )
        notes.append(
            "WARNING: on PX4 1.16 SITL the vehicle did not always take off again after the swap landing "
            "(it stayed on the ground, armed); watch it at every swap and be ready to restart the "
            "mission, or fly sortie missions (docs/FORMATS.md, 'Battery-swap legs')"
        )
    if swap == "sortie":
        notes.append("one energy cycle: swap the battery at the base and restart the mission")
    if mission.firmware == "ardupilot":
        notes.append(
            "ArduCopter reaches each waypoint within WPNAV_RADIUS; it does not store the items' "
            "acceptance radius (param2 reads back 0)"
        )
    if ret == "rtl" and mission.firmware == "px4":
        notes.append("PX4 flies RTL at its RTL_RETURN_ALT (30 m by default), not the cruise altitude")
    if ret == "rtl" and mission.firmware == "ardupilot":
        notes.append("ArduCopter flies RTL at RTL_ALT and ignores DO_CHANGE_SPEED on the way home")
    return notes


def _key(v: float):
    return None if isinstance(v, float) and math.isnan(v) else v


def item_key(it: MissionItem) -> tuple:
    """A comparable form of an item: NaN params compare equal to each other (NaN != NaN otherwise)."""
    return (
        it.seq,
        it.command,
        it.frame,
        _key(it.param1),
        _key(it.param2),
        _key(it.param3),
        _key(it.param4),
        it.x_lat,
        it.y_lon,
        it.z_m,
        it.autocontinue,
        it.current,
        it.mission_type,
    )


def same_items(a, b) -> bool:
    """True when two item sequences are identical field for field (NaN equal to NaN)."""
    a, b = list(a), list(b)
    return len(a) == len(b) and all(item_key(x) == item_key(y) for x, y in zip(a, b))
