"""A mock autopilot that flies: the uploaded mission executed in simulated time.

``mission_timeline`` is pure: the nominal duration of every wire item of a mission under a
timing model (``uavplan.model.timing``, the one the planner uses), and whether the firmware reports
the item with MISSION_ITEM_REACHED. ``FlyingAutopilot`` is a ``MockAutopilot`` that accepts
arm / mode / mission-start commands, flies the stored mission item by item on that timeline at
``speed`` times real time, and streams HEARTBEAT (armed, mode), MISSION_CURRENT,
MISSION_ITEM_REACHED, GLOBAL_POSITION_INT, SYS_STATUS (battery drains in flight, full after a
swap), EXTENDED_SYS_STATE and, for ArduPilot, a CAMERA_FEEDBACK per photo of a site's
IMAGE_START_CAPTURE (as ArduCopter with CAM1_TYPE 1). A waypoint's hold is hovered at the site.
Fault hooks: ``hold`` (stay on the ground at the next swap),
``go_silent`` (stop sending: a lost vehicle), ``slow`` (flight items take longer: wind).

What it copies from a real ArduCopter 4.5.6 SITL flying a continuous uavplan mission (recorded
with ``tools/record_flight.py``, docs/WATCH.md "What the vehicles send"):

- before arming: HEARTBEAT base_mode 89, system_status STANDBY; MISSION_CURRENT seq 0,
  ``total`` = the index of the last item, mission_state NOT_STARTED;
- armed in AUTO: base_mode 217 (+ SAFETY_ARMED), custom_mode 3; system_status ACTIVE in the air;
- MISSION_ITEM_REACHED for the DO_CHANGE_SPEED at the start, the TAKEOFF, every WAYPOINT, every
  LAND but the last, every NAV_DELAY; none for the final LAND, after which the copter disarms and
  the mission pointer goes back to item 1 (reported reached again) with item 2 current;
- MISSION_CURRENT follows one telemetry tick (0.1 s) after the reached item;
- the first take-off of a flight (armed on the ground, MISSION_START) took 5.15 s longer than the
  model's ``h / climb + const``; later take-offs (after a swap) match the model;
- EXTENDED_SYS_STATE landed_state: 1 on the ground, 3 taking off, 2 in the air, 4 landing;
- ``time_boot_ms`` is simulated time (10 Hz stamps); a reached item is stamped with the time of
  the telemetry message sent just before it.

PX4 1.16 SITL flying a field-6 sortie (sitl_tests/test_watch.py): MISSION_ITEM_REACHED for the
DO_CHANGE_SPEED (item 0), the take-off, every waypoint and the final LAND; none for an RTL
(docs/FORMATS.md §8); the last one is repeated about once a second for 10 s.

``reboot_on_swap``: the battery swap after a sortie as a power cycle. This is modelled on what a
power cycle of a real vehicle does, not recorded from one (no SITL flight of it was recorded).
When a mission run ends (the disarm after its final LAND / RTL; the swap landings inside a
continuous mission do not count) the vehicle stays on the ground ``swap_after_s`` (default 2)
vehicle seconds, still sending (the battery comes out then whatever the ground station does
meanwhile: an arm in those seconds is lost with the power); then for ``reboot_s`` (default 20)
vehicle seconds it sends nothing and hears nothing (commands, uploads, downloads; a transfer
under way is lost); then it boots: ``time_boot_ms`` from 0 again (counting in simulated time),
disarmed, custom_mode 0 (ArduCopter boots in STABILIZE; for PX4 the mock keeps the 0 it has
always started with, not a recorded PX4 boot mode), MISSION_CURRENT seq 0 (mission_state not
started), battery 100 %, MAVLink packet sequence from 0, the stored mission and the parameters
unchanged, the next take-off again a first one (``first_takeoff_extra_s``). It then takes arm /
mode / MISSION_START / set-current as before and flies the mission again from its start; the end
of that run is another power cycle. ``rebooted`` counts the power cycles, ``boot_count`` the
boots; ``reached_log`` and ``events`` keep their entries across boots, stamped with the
time_boot of the boot they happened in. Fault hooks (hold, slow, go_silent) survive a reboot;
``silent_after_s`` is a time_boot, so it counts in whichever boot reaches it first.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, replace

import numpy as np

from uavplan.errors import UavplanError
from uavplan.link._mav import mavlink
from uavplan.link.mock import MockAutopilot
from uavplan.missions.items import SITE_ACTION_COMMANDS, MissionItem

# ArduCopter flight modes (custom_mode) and PX4's (main_mode << 16 | sub_mode << 24).
ARDUPILOT_MODES = {0: "STABILIZE", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL", 9: "LAND"}
PX4_MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED"}
PX4_AUTO_SUB = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}
ARDUPILOT_AUTO = 3
PX4_MISSION_MODE = (4 << 16) | (4 << 24)

# Measured (module docstring): the first take-off of a flight is this much slower than the model.
ARDUPILOT_FIRST_TAKEOFF_EXTRA_S = 5.15
PX4_REACHED_REPEAT_S = 10.0
# Modelled, not recorded (reboot_on_swap): vehicle seconds on the ground after the final disarm before the battery comes out.
SWAP_AFTER_S = 2.0


def mode_name(firmware: str, custom_mode: int) -> str:
    """A flight mode's name from a HEARTBEAT's custom_mode."""
    if firmware == "px4":
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        if main == 4:
            return PX4_AUTO_SUB.get(sub, f"AUTO.{sub}")
        return PX4_MAIN.get(main, f"mode {custom_mode}")
    return ARDUPILOT_MODES.get(custom_mode, f"mode {custom_mode}")


@dataclass(frozen=True)
class ItemTime:
    """One wire item of a mission as flown: its kind, nominal duration and what the vehicle reports.

    ``duration_s``: from the item's start (the previous item's completion) to its own completion,
    nominal (no first-take-off extra, no wind); a waypoint's includes its hold (``hold_s``: it completes,
    and is reported, when the hold ends). ``reached``: the firmware sends
    MISSION_ITEM_REACHED when it completes. ``lat``/``lon``/``alt_m``: where the vehicle is when it
    completes (NaN for commands that do not move it).
    """

    seq: int
    kind: str  # "home", "command", "takeoff", "waypoint", "land", "rtl", "delay"
    duration_s: float
    reached: bool
    lat: float = math.nan
    lon: float = math.nan
    alt_m: float = math.nan
    final: bool = False  # the last LAND / RTL: the flight ends (disarm)
    hold_s: float = 0.0  # a waypoint's time at the site after its arrival, inside duration_s (its hold, a turn to a heading)


_NAV_KIND = {
    mavlink.MAV_CMD_NAV_TAKEOFF: "takeoff",
    mavlink.MAV_CMD_NAV_WAYPOINT: "waypoint",
    mavlink.MAV_CMD_NAV_LAND: "land",
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: "rtl",
    mavlink.MAV_CMD_NAV_DELAY: "delay",
}


def item_kind(it: MissionItem) -> str:
    return _NAV_KIND.get(it.command, "command")


# ArduCopter sends MISSION_ITEM_REACHED for the DO items it verifies itself, and only the last one of a loop goes
# out: one of these after a waypoint replaces the waypoint's report (docs/LINK.md, "Site actions on real autopilots").
_AP_VERIFIED = frozenset({mavlink.MAV_CMD_CONDITION_YAW, mavlink.MAV_CMD_DO_MOUNT_CONTROL})


def _is_home(it: MissionItem, firmware: str) -> bool:
    return firmware == "ardupilot" and it.seq == 0


def report_waypoints(items: list[MissionItem], firmware: str) -> dict[int, int]:
    """Wire seq -> the NAV_WAYPOINT it reports: each waypoint itself, and every item after it up to the next NAV
    item (its site's DO items, and the next site's gimbal). MISSION_ITEM_REACHED comes at the end of the hold
    and may name such a DO item (PX4 always the last one after the waypoint; ArduCopter a CONDITION_YAW or
    DO_MOUNT_CONTROL), so anything counting visits takes it as the waypoint's."""
    out: dict[int, int] = {}
    wp: int | None = None
    for it in items:
        kind = item_kind(it)
        if kind == "waypoint" and not _is_home(it, firmware):
            wp = it.seq
            out[it.seq] = it.seq
        elif kind != "command":
            wp = None
        elif wp is not None:
            out[it.seq] = wp
    return out


def waypoint_holds(items: list[MissionItem], firmware: str, timing=None) -> dict[int, float]:
    """Wire seq of each NAV_WAYPOINT -> its time at the site after the arrival: the hold (param1; ArduCopter keeps
    whole seconds), plus under the "copter" timing the turn to a heading when a CONDITION_YAW follows it."""
    from uavplan.model.scenario import HEADING_YAW_S

    yaw = HEADING_YAW_S.get(getattr(timing, "name", ""), 0.0)
    by_seq = {it.seq: it for it in items}
    out: dict[int, float] = {}
    for seq, wp in report_waypoints(items, firmware).items():
        it = by_seq[seq]
        if seq == wp:
            h = max(float(it.param1), 0.0) if math.isfinite(it.param1) else 0.0
            out[wp] = float(int(h)) if firmware == "ardupilot" else h
        elif it.command == mavlink.MAV_CMD_CONDITION_YAW and yaw:
            out[wp] += yaw
    return out


def _default_speed(firmware: str) -> float:
    return 5.0 if firmware == "px4" else 10.0  # MPC_XY_CRUISE / WPNAV_SPEED defaults


def _takeoff_s(bound, timing) -> float:
    t = getattr(bound, "takeoff_s", None)
    return float(t) if t is not None else float(getattr(timing, "takeoff_s", 0.0))


def mission_timeline(
    items: list[MissionItem],
    firmware: str,
    timing,
    home: tuple[float, float, float],
    *,
    start_seq: int | None = None,
    start_pos: tuple[float, float] | None = None,
    speed_mps: float | None = None,
) -> list[ItemTime]:
    """Nominal timing of every wire item of ``items`` from ``start_seq`` (default: the first real item).

    Each flight segment (a take-off, or on PX4 the first waypoint after a swap, up to the LAND or
    RTL that ends it) is timed as the planner times a route: ``timing.bind(positions, speed,
    altitude).step_times([0, 1 … k, 0])`` with the base at 0, so a waypoint's completion is its
    planned arrival plus its hold: each waypoint's hold (param1; ArduCopter whole seconds, and under
    "copter" 4.5 s more for a CONDITION_YAW after it) is bound as the site's dwell, a stop, as the
    planner times a site's ``dwell_s``, and DO items take 0 s. Which item reports a waypoint with
    site actions follows the autopilots (``_site_reports``). The TAKEOFF item takes ``takeoff_s``; the first waypoint the rest of the first
    step. ``start_pos`` (lat, lon): the vehicle is already in the air there (a mission started or
    replaced in flight): the take-off completes at once and the first leg starts from there.
    Items before ``start_seq`` are returned with duration 0 and not reached.
    """
    from uavplan.model.geo import LocalPlane

    if firmware not in ("px4", "ardupilot"):
        raise UavplanError(f"mission timeline: firmware must be px4 or ardupilot, got {firmware!r}")
    first = (1 if firmware == "ardupilot" else 0) if start_seq is None else int(start_seq)
    plane = LocalPlane(home[0], home[1])
    speed = float(speed_mps) if speed_mps else _default_speed(firmware)
    # The speed in force at start_seq: the last DO_CHANGE_SPEED before it.
    for it in items[:first]:
        speed = _changed_speed(it, speed)
    out = [
        ItemTime(it.seq, "home" if (firmware == "ardupilot" and it.seq == 0) else item_kind(it), 0.0, False)
        for it in items[:first]
    ]
    airborne = start_pos is not None
    cur_xy = plane.to_local(*start_pos) if start_pos is not None else (0.0, 0.0)
    last_land = max((i for i, it in enumerate(items) if item_kind(it) in ("land", "rtl")), default=-1)
    holds = waypoint_holds(items, firmware, timing)
    i = first
    n = len(items)
    while i < n:
        kind = item_kind(items[i])
        if kind in ("command", "delay") or (kind in ("land", "rtl") and not airborne):
            out.append(_plain_item(items[i], kind, home, final=(i == last_land)))
            speed = _changed_speed(items[i], speed)
            i += 1
            continue
        # A flight segment: [TAKEOFF] WAYPOINT* (LAND | RTL), with commands in between.
        j = i
        while j < n and item_kind(items[j]) not in ("land", "rtl"):
            j += 1
        seg = items[i:j]
        wps = [it for it in seg if item_kind(it) == "waypoint"]
        alt = float(wps[0].z_m) if wps else float(items[i].z_m)
        wp_holds = [holds.get(w.seq, 0.0) for w in wps]
        legs, ret, first_leg_offset, tk = _segment_times(wps, alt, plane, cur_xy, airborne, speed, timing, wp_holds)
        out += _segment_rows(seg, legs, tk, first_leg_offset, airborne, home, dict(zip((w.seq for w in wps), wp_holds)))
        for it in seg:
            speed = _changed_speed(it, speed)
        if j < n:
            last_wp = plane.to_local(wps[-1].x_lat, wps[-1].y_lon) if wps else None
            out.append(_segment_end(items[j], firmware, timing, alt, last_wp, ret, j == last_land, home))
            airborne = False
            cur_xy = (0.0, 0.0)
            j += 1
        i = j
    return _site_reports(out, items, firmware)


def _site_reports(rows: list[ItemTime], items: list[MissionItem], firmware: str) -> list[ItemTime]:
    """Which item each waypoint (or take-off) followed by site actions is reported as (docs/LINK.md, "Site actions
    on real autopilots"): PX4 names the last DO item after it; ArduCopter the last CONDITION_YAW / DO_MOUNT_CONTROL
    after it, else the NAV item itself. The other DO items after it are not reported."""
    by_seq = {r.seq: k for k, r in enumerate(rows)}
    cmd = {it.seq: it.command for it in items}
    # Each NAV item (a take-off too: the first site's gimbal follows it) and the DO items after it up to the next one.
    groups: dict[int, list[int]] = {}
    nav: int | None = None
    for it in items:
        if item_kind(it) != "command":
            nav = None if _is_home(it, firmware) else it.seq
        elif nav is not None:
            groups.setdefault(nav, []).append(it.seq)
    out = list(rows)
    for wp, after in groups.items():
        if not any(cmd[s] in SITE_ACTION_COMMANDS for s in after) or wp not in by_seq:
            continue
        if firmware == "px4":
            named: int | None = after[-1]
        else:
            verified = [s for s in after if cmd[s] in _AP_VERIFIED]
            named = verified[-1] if verified else None
        for s in [wp, *after]:
            k = by_seq.get(s)
            if k is not None and out[k].reached != (s == named or (named is None and s == wp)):
                out[k] = replace(out[k], reached=(s == named or (named is None and s == wp)))
    return out


def _changed_speed(it: MissionItem, speed: float) -> float:
    """The speed in force after ``it``: a DO_CHANGE_SPEED with a positive speed sets it."""
    return float(it.param2) if it.command == mavlink.MAV_CMD_DO_CHANGE_SPEED and it.param2 > 0 else speed


def _plain_item(it: MissionItem, kind: str, home: tuple[float, float, float], final: bool) -> ItemTime:
    """A command, a NAV_DELAY, or a LAND / RTL on the ground: an item outside any flight segment."""
    if kind == "command":
        return ItemTime(it.seq, kind, 0.0, True)  # both report it (recorded: ArduCopter item 1, PX4 item 0)
    if kind == "delay":
        return ItemTime(it.seq, kind, max(float(it.param1), 0.0), True, home[0], home[1], 0.0)
    # Already on the ground (PX4's second LAND after the swap delay): completes at once.
    return ItemTime(it.seq, kind, 0.0, True, home[0], home[1], 0.0, final=final)


def _segment_times(
    wps: list[MissionItem],
    alt: float,
    plane,
    cur_xy: tuple[float, float],
    airborne: bool,
    speed: float,
    timing,
    holds: list[float] | None = None,
) -> tuple[list[float], float, float, float]:
    """(legs, return, first-leg offset, take-off time) of one flight segment through ``wps``.

    Timed as the planner times a route: ``timing.bind(positions, speed, alt).step_times([0, 1 … k, 0])``
    with the base at 0; when ``airborne`` the route starts at the vehicle (``cur_xy``, local index 1)
    and the leg base -> vehicle is dropped. On the ground the first leg includes the take-off.
    """
    xy = [cur_xy] + [plane.to_local(w.x_lat, w.y_lon) for w in wps]
    pos = np.asarray(xy, dtype=float)
    pos = np.vstack([[0.0, 0.0], pos[1:]]) if not airborne else np.vstack([[0.0, 0.0], pos])
    idx = list(range(1, len(pos)))
    path = np.asarray([[0, *idx, 0]], dtype=np.int64)
    dwell = None
    if holds and any(h > 0 for h in holds):
        # Each waypoint's hold (and heading turn) as the planner times a site's dwell: spent after the arrival, a
        # stop. step_times puts it on the leg leaving the waypoint; a waypoint completes at the end of its hold.
        dwell = np.zeros(len(pos))
        dwell[len(pos) - len(holds) :] = holds
        bound = timing.bind(pos, speed, alt, dwell_s=dwell, stop=dwell > 0)
    else:
        bound = timing.bind(pos, speed, alt)
    dt = np.asarray(bound.step_times(path), dtype=float)[0] if len(idx) else np.array([0.0])
    if dwell is not None:
        p = path[0]
        dt = dt - dwell[p[:-1]] + dwell[p[1:]]  # each hold moved onto the leg that arrives there
    tk = _takeoff_s(bound, timing)
    if airborne:
        return (list(dt[1:-1]) if len(dt) > 2 else []), float(dt[-1]), 0.0, tk
    return list(dt[:-1]), float(dt[-1]), tk, tk


def _segment_rows(
    seg: list[MissionItem],
    legs: list[float],
    tk: float,
    first_leg_offset: float,
    airborne: bool,
    home: tuple[float, float, float],
    holds: dict[int, float] | None = None,
) -> list[ItemTime]:
    """The rows of a flight segment's items before its LAND / RTL: take-off, waypoints (one leg and its hold each),
    commands."""
    out: list[ItemTime] = []
    w = 0
    saw_takeoff = False
    for sk in seg:
        kk = item_kind(sk)
        if kk == "takeoff":
            out.append(ItemTime(sk.seq, kk, 0.0 if airborne else tk, True, home[0], home[1], float(sk.z_m)))
            saw_takeoff = True
            airborne = True
        elif kk == "waypoint":
            d = float(legs[w]) if w < len(legs) else 0.0
            if w == 0 and saw_takeoff:
                d -= first_leg_offset
            w += 1
            h = (holds or {}).get(sk.seq, 0.0)
            out.append(ItemTime(sk.seq, kk, max(d, 0.0), True, sk.x_lat, sk.y_lon, float(sk.z_m), hold_s=min(h, max(d, 0.0))))
            airborne = True
        else:
            out.append(ItemTime(sk.seq, "command", 0.0, True))
    return out


def _segment_end(
    end: MissionItem,
    firmware: str,
    timing,
    alt: float,
    last_wp: tuple[float, float] | None,
    ret: float,
    final: bool,
    home: tuple[float, float, float],
) -> ItemTime:
    """The LAND / RTL that ends a flight segment: the return leg (an RTL timed by ``timing.rtl_time`` when it has one)."""
    ek = item_kind(end)
    if ek == "rtl" and hasattr(timing, "rtl_time") and last_wp is not None:
        ret = float(timing.rtl_time(alt, math.hypot(*last_wp)))
    # ArduCopter: no MISSION_ITEM_REACHED for the final LAND (it disarms); PX4: none for an RTL.
    reached = not ((firmware == "ardupilot" and final) or (firmware == "px4" and ek == "rtl"))
    return ItemTime(end.seq, ek, ret, reached, home[0], home[1], 0.0, final=final)


def nominal_offsets(timeline: list[ItemTime]) -> dict[int, float]:
    """Each item's nominal completion time from the timeline's start (cumulative durations)."""
    t = 0.0
    out: dict[int, float] = {}
    for r in timeline:
        t += r.duration_s
        out[r.seq] = t
    return out


class FlyingAutopilot(MockAutopilot):
    """A ``MockAutopilot`` that flies its stored mission in simulated time (module docstring).

    ``timing``: a ``uavplan.model.timing`` model (default: the firmware's preset, ``copter`` for
    ArduPilot, ``px4`` for PX4). ``speed``: simulated seconds per wall second. ``telemetry_hz``:
    wall-clock rate of the position / status / mission-current stream. ``autostart``: arm, switch
    to AUTO and start the mission as soon as an upload completes (unattended demos and tests).
    ``endurance_s``: flight time that drains the battery from 100 % to 0 %.
    ``reboot_on_swap``: when a mission run ends (the disarm after its final LAND / RTL) the battery
    is swapped as on a real vehicle, a power cycle: ``swap_after_s`` vehicle seconds more on the
    ground (still sending), then ``reboot_s`` vehicle seconds with nothing sent and nothing heard,
    then a fresh boot (module docstring). ``rebooted`` counts the power cycles, ``boot_count`` the
    boots (1 + rebooted), ``powered`` is False while the battery is out.
    """

    def __init__(
        self,
        *args,
        timing=None,
        speed: float = 1.0,
        telemetry_hz: float = 10.0,
        autostart: bool = False,
        endurance_s: float = 1200.0,
        first_takeoff_extra_s: float | None = None,
        silent_after_s: float | None = None,
        reboot_on_swap: bool = False,
        reboot_s: float = 20.0,
        swap_after_s: float = SWAP_AFTER_S,
        **kw,
    ) -> None:
        kw.setdefault("heartbeat_hz", 2.0)
        super().__init__(*args, **kw)
        if not (math.isfinite(speed) and speed > 0):
            raise UavplanError(f"flying mock: speed must be > 0, got {speed}")
        if not (math.isfinite(endurance_s) and endurance_s > 0):
            raise UavplanError(f"flying mock: endurance_s must be > 0, got {endurance_s}")
        for name, val in (("reboot_s", reboot_s), ("swap_after_s", swap_after_s)):
            if not (math.isfinite(val) and val >= 0):
                raise UavplanError(f"flying mock: {name} must be >= 0, got {val}")
        if timing is None:
            from uavplan.model.timing import PRESETS

            timing = PRESETS["px4" if self.firmware == "px4" else "copter"]
        self.timing = timing
        self.speed = float(speed)
        self.telemetry_hz = float(telemetry_hz)
        self.autostart = autostart
        self.silent_after_s = silent_after_s  # go silent at this time_boot (s): a lost vehicle
        self.endurance_s = float(endurance_s)
        self.first_takeoff_extra_s = (
            (ARDUPILOT_FIRST_TAKEOFF_EXTRA_S if self.firmware == "ardupilot" else 0.0)
            if first_takeoff_extra_s is None
            else float(first_takeoff_extra_s)
        )
        self._home_given = self.home is not None
        self.home: tuple[float, float, float] = self.home or (0.0, 0.0, 0.0)  # until a mission says where the base is
        # flight state (guarded by self._lock)
        self.armed = False
        self.custom_mode = 0
        self.running = False  # the mission is being flown
        self.airborne = False
        self.battery_pct = 100.0
        self.lat, self.lon, self.rel_alt_m = self.home[0], self.home[1], 0.0
        self.reached_log: list[tuple[int, float]] = []  # (seq, time_boot_s) of every MISSION_ITEM_REACHED sent
        self.events: list[tuple[float, str]] = []  # (time_boot_s, what) for tests and the demo
        self._timeline: dict[int, ItemTime] = {}
        self._item_t = 0.0  # simulated seconds spent in the current item
        self._from = (self.lat, self.lon, 0.0)  # where the current item started
        self._boot_s = 0.0
        self._last_wall: float | None = None
        self._next_tel = 0.0
        self._completed_seen = 0
        self._exec_seq = -1
        self._first_takeoff = True
        self._hold_s = 0.0  # extra ground time at the next swap
        self._hold_until_release = False
        self._slow = 1.0
        self._repeat: tuple[int, float] | None = None  # PX4: (seq, until boot_s)
        self._next_repeat = 0.0
        self._pending_start = False
        # battery swap as a power cycle (reboot_on_swap; module docstring)
        self.reboot_on_swap = bool(reboot_on_swap)
        self.reboot_s = float(reboot_s)  # vehicle seconds without power
        self.swap_after_s = float(swap_after_s)  # vehicle seconds on the ground, still sending, before the battery comes out
        self.rebooted = 0  # power cycles completed
        self.boot_count = 1  # boots so far, this one included
        self._swap_at: float | None = None  # time_boot (s) the battery comes out, once the mission run has ended
        self._off_left: float | None = None  # vehicle seconds until the vehicle boots again (None: powered)
        # the camera (ArduPilot personality, CAM1_TYPE 1): CAMERA_FEEDBACK per photo
        self.photos_taken = 0  # img_idx of the last photo
        self.photo_log: list[tuple[int, float, float, float]] = []  # (img_idx, time_boot_s, lat, lon)
        self._photos_due: list[float] = []  # time_boot_s of photos still to take (an interval capture)

    # -- fault hooks (thread-safe) -----------------------------------------------------------
    def start_mission(self) -> None:
        """Arm, switch to AUTO and start the stored mission, as a ground station's arm and MISSION_START do (what
        ``autostart`` does after an upload, at a moment of the caller's choosing)."""
        if len(self._store) <= (1 if self.firmware == "ardupilot" else 0):
            raise UavplanError("flying mock: no mission to start")
        self.armed = True
        self.events.append((self._boot_s, "armed"))
        self.custom_mode = self._auto_mode()
        self._pending_start = True

    def hold(self, extra_s: float | None = None) -> None:
        """Stay on the ground at the next (or current) swap: ``extra_s`` simulated seconds longer
        than its NAV_DELAY, or until ``release()`` when None (a late battery swap)."""
        with self._lock:
            if extra_s is None:
                self._hold_until_release = True
            else:
                self._hold_s = float(extra_s)

    def release(self) -> None:
        with self._lock:
            self._hold_until_release = False
            self._hold_s = 0.0

    def go_silent(self) -> None:
        """Stop sending anything (and stop listening): a vehicle lost from the link."""
        with self._lock:
            self._silent = True

    def slow(self, factor: float) -> None:
        """Flight items take ``factor`` times their nominal duration (head wind); 1 = nominal."""
        if not (math.isfinite(factor) and factor > 0):
            raise UavplanError(f"flying mock: slow factor must be > 0, got {factor}")
        with self._lock:
            self._slow = float(factor)

    @property
    def boot_s(self) -> float:
        return self._boot_s

    @property
    def powered(self) -> bool:
        """False while the battery is out (reboot_on_swap): the vehicle sends nothing and hears nothing."""
        return self._off_left is None

    # -- commands ------------------------------------------------------------------------------
    def _auto_mode(self) -> int:
        return PX4_MISSION_MODE if self.firmware == "px4" else ARDUPILOT_AUTO

    def _is_auto(self) -> bool:
        return self.custom_mode == self._auto_mode()

    def _on_set_mode(self, msg, src) -> None:
        self.custom_mode = int(msg.custom_mode)

    def _on_command_long(self, msg, src) -> None:
        cmd = msg.command
        res = None
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 >= 0.5:
                res = (
                    mavlink.MAV_RESULT_ACCEPTED
                    if len(self._store) > (1 if self.firmware == "ardupilot" else 0)
                    else (mavlink.MAV_RESULT_FAILED)
                )
                if res == mavlink.MAV_RESULT_ACCEPTED:
                    self.armed = True
                    self.events.append((self._boot_s, "armed"))
                    if self.firmware == "px4" and self._is_auto() and not self.airborne:
                        # PX4 1.16 armed in MISSION mode takes off on its mission, no MISSION_START (docs/PATROL.md,
                        # "What the autopilots do": the patrol's start on the SITL build)
                        self._pending_start = True
            elif self.airborne:
                res = mavlink.MAV_RESULT_DENIED
            else:
                self.armed = False
                self.running = False
                res = mavlink.MAV_RESULT_ACCEPTED
        elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
            self.custom_mode = (
                int(msg.param2) if self.firmware == "ardupilot" else ((int(msg.param2) << 16) | (int(msg.param3) << 24))
            )
            res = mavlink.MAV_RESULT_ACCEPTED
        elif cmd == mavlink.MAV_CMD_MISSION_START:
            if not self.armed:
                res = mavlink.MAV_RESULT_DENIED
            else:
                self.custom_mode = self._auto_mode()
                self._pending_start = True
                res = mavlink.MAV_RESULT_ACCEPTED
        if res is None:
            super()._on_command_long(msg, src)
            return
        self._send(
            self.mav.command_ack_encode(
                command=cmd, result=res, progress=0, result_param2=0, target_system=src[0], target_component=src[1]
            )
        )

    # -- telemetry ----------------------------------------------------------------------------
    def _heartbeat(self) -> None:
        if self._silent:
            return
        autopilot = mavlink.MAV_AUTOPILOT_PX4 if self.firmware == "px4" else mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        base = (
            89
            if self.firmware == "ardupilot"
            else (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_AUTO_ENABLED if self._is_auto() else 0))
        )
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        self._send(
            self.mav.heartbeat_encode(
                type=mavlink.MAV_TYPE_QUADROTOR,
                autopilot=autopilot,
                base_mode=base,
                custom_mode=self.custom_mode,
                system_status=mavlink.MAV_STATE_ACTIVE if self.airborne else mavlink.MAV_STATE_STANDBY,
            )
        )

    def _mission_current(self) -> None:
        n = len(self._store)
        if not n:
            state = mavlink.MISSION_STATE_NO_MISSION
        elif self.running:
            state = mavlink.MISSION_STATE_ACTIVE
        else:
            state = mavlink.MISSION_STATE_NOT_STARTED
        total = n - 1 if self.firmware == "ardupilot" else n
        self._send(
            self.mav.mission_current_encode(
                seq=self.current_seq, total=max(total, 0), mission_state=state, mission_mode=1 if self.running else 0
            )
        )

    def _ms(self) -> int:
        return int(self._boot_s * 1000.0)

    def _position(self) -> None:
        self._send(
            self.mav.global_position_int_encode(
                time_boot_ms=self._ms(),
                lat=int(round(self.lat * 1e7)),
                lon=int(round(self.lon * 1e7)),
                alt=int(round((self.home[2] + self.rel_alt_m) * 1000)),
                relative_alt=int(round(self.rel_alt_m * 1000)),
                vx=0,
                vy=0,
                vz=0,
                hdg=65535,
            )
        )

    def _telemetry(self) -> None:
        self._position()
        sensors = mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
        self._send(
            self.mav.sys_status_encode(
                onboard_control_sensors_present=sensors,
                onboard_control_sensors_enabled=sensors,
                onboard_control_sensors_health=sensors,
                load=0,
                voltage_battery=int(12600 - 2000 * (1 - self.battery_pct / 100.0)),
                current_battery=2900 if self.airborne else 0,
                battery_remaining=int(round(self.battery_pct)),
                drop_rate_comm=0,
                errors_comm=0,
                errors_count1=0,
                errors_count2=0,
                errors_count3=0,
                errors_count4=0,
            )
        )
        self._mission_current()
        landed = mavlink.MAV_LANDED_STATE_ON_GROUND
        cur = self._timeline.get(self.current_seq) if self.running else None
        kind = cur.kind if cur is not None else ""
        if self.airborne:
            landed = {"takeoff": mavlink.MAV_LANDED_STATE_TAKEOFF, "land": mavlink.MAV_LANDED_STATE_LANDING}.get(
                kind, mavlink.MAV_LANDED_STATE_IN_AIR
            )
        self._send(self.mav.extended_sys_state_encode(vtol_state=0, landed_state=landed))

    def _reached(self, seq: int) -> None:
        self._position()  # the stamp a ground station gives the reached item (time_boot_ms)
        self._send(self.mav.mission_item_reached_encode(seq=seq))
        self.reached_log.append((seq, self._ms() / 1000.0))
        if self.firmware == "px4":
            self._repeat = (seq, self._boot_s + PX4_REACHED_REPEAT_S)

    # -- the flight ---------------------------------------------------------------------------
    def _first_item(self) -> int:
        return 1 if self.firmware == "ardupilot" else 0

    def _build(self, start_seq: int) -> None:
        if not self._home_given and not self.airborne:
            for it in self._store[self._first_item() :]:
                if item_kind(it) in ("takeoff", "land") and (it.x_lat or it.y_lon):
                    self.home = (it.x_lat, it.y_lon, self.home[2])
                    self.lat, self.lon = it.x_lat, it.y_lon
                    break
        start_pos = (self.lat, self.lon) if self.airborne else None
        tl = mission_timeline(self._store, self.firmware, self.timing, self.home, start_seq=start_seq, start_pos=start_pos)
        self._timeline = {r.seq: r for r in tl}

    def _start(self, seq: int | None = None) -> None:
        seq = self._first_item() if seq is None or seq < self._first_item() else seq
        if seq >= len(self._store):
            return
        self.running = True
        self.current_seq = seq
        self._exec_seq = seq
        self._item_t = 0.0
        self._from = (self.lat, self.lon, self.rel_alt_m)
        self._build(seq)
        self.events.append((self._boot_s, f"start at {seq}"))
        self._mission_current()

    def _duration(self, r: ItemTime) -> float:
        d = r.duration_s
        if r.kind in ("takeoff", "waypoint", "land", "rtl"):
            d = (d - r.hold_s) * self._slow + r.hold_s  # a wind slows the flight, not the hover
        if r.kind == "takeoff" and self._first_takeoff and r.duration_s > 0:
            d += self.first_takeoff_extra_s
        if r.kind == "delay":
            d += self._hold_s
        return d

    def _advance(self, dt: float) -> None:
        while self.running and dt >= 0:
            r = self._timeline.get(self.current_seq)
            if r is None:
                self.running = False
                return
            if r.kind == "delay" and self._hold_until_release:
                self._item_t += dt
                return
            d = self._duration(r)
            left = d - self._item_t
            if dt < left:
                self._item_t += dt
                fly = d - r.hold_s  # a waypoint with a hold: flies there, then hovers until the hold ends
                self._move(r, self._item_t / fly if fly > 0 else 1.0)
                self._drain(dt)
                return
            dt -= max(left, 0.0)
            self._drain(max(left, 0.0))
            self._boot_s_at_complete(dt)
            self._complete(r)
            if dt <= 0:
                return

    def _boot_s_at_complete(self, remaining: float) -> None:
        # The item completes `remaining` simulated seconds before the end of this tick.
        self._complete_boot = self._boot_s - remaining

    def _drain(self, dt: float) -> None:
        if self.airborne:
            self.battery_pct = max(0.0, self.battery_pct - 100.0 * dt / self.endurance_s)

    def _move(self, r: ItemTime, f: float) -> None:
        f = min(max(f, 0.0), 1.0)
        lat0, lon0, alt0 = self._from
        if r.kind == "takeoff":
            self.airborne = True
            self.rel_alt_m = alt0 + (r.alt_m - alt0) * f
        elif r.kind == "waypoint":
            self.lat = lat0 + (r.lat - lat0) * f
            self.lon = lon0 + (r.lon - lon0) * f
            self.rel_alt_m = alt0 + (r.alt_m - alt0) * f
        elif r.kind in ("land", "rtl") and self.airborne:
            # Back over the base in the first half, down in the second.
            g = min(2 * f, 1.0)
            self.lat = lat0 + (self.home[0] - lat0) * g
            self.lon = lon0 + (self.home[1] - lon0) * g
            self.rel_alt_m = alt0 * (1.0 - max(0.0, 2 * f - 1.0))

    def _complete(self, r: ItemTime) -> None:
        saved = self._boot_s
        self._boot_s = getattr(self, "_complete_boot", saved)
        self._move(r, 1.0)
        if r.kind == "takeoff":
            self._first_takeoff = False
        if r.kind in ("land", "rtl"):
            self.airborne = False
            self.rel_alt_m = 0.0
            self.lat, self.lon = self.home[0], self.home[1]
        if r.kind == "delay":
            self.battery_pct = 100.0  # the battery was swapped on the ground
            self._hold_s = 0.0
        if r.reached:
            self._reached(r.seq)
        if r.kind == "command" and self.firmware == "ardupilot" and r.seq < len(self._store):
            self._camera(self._store[r.seq])
        self.events.append((self._boot_s, f"{r.kind} {r.seq} done"))
        nxt = r.seq + 1
        if r.final or nxt >= len(self._store):
            self.running = False
            self.armed = False
            self._first_takeoff = True
            self.events.append((self._boot_s, "disarmed"))
            if self.reboot_on_swap and not self.airborne:
                self._swap_at = self._boot_s + self.swap_after_s  # the operator swaps the battery
            if self.firmware == "ardupilot":
                # Measured: the pointer goes back to item 1 (reported reached) with item 2 current.
                self._reached(1)
                self.current_seq = 2 if len(self._store) > 2 else 1
            else:
                self.current_seq = 0
        else:
            self.current_seq = nxt
        self._exec_seq = self.current_seq
        self._item_t = 0.0
        self._from = (self.lat, self.lon, self.rel_alt_m)
        self._boot_s = saved
        self._next_tel = 0.0  # MISSION_CURRENT follows at the next telemetry tick

    def _camera(self, it: MissionItem) -> None:
        """ArduCopter with a camera (CAM1_TYPE 1, measured): one CAMERA_FEEDBACK per photo, img_idx counting up.
        IMAGE_START_CAPTURE takes param3 photos param2 s apart (the first at once); DO_DIGICAM_CONTROL with
        shutter (x) 1 takes one."""
        if it.command == mavlink.MAV_CMD_IMAGE_START_CAPTURE:
            n = max(int(it.param3), 1) if math.isfinite(it.param3) else 1
            gap = max(float(it.param2), 0.0) if math.isfinite(it.param2) else 0.0
        elif it.command == mavlink.MAV_CMD_DO_DIGICAM_CONTROL and int(it.x_lat) == 1:
            n, gap = 1, 0.0
        else:
            return
        self._photos_due += [self._boot_s + k * gap for k in range(n)]
        self._shoot()

    def _shoot(self) -> None:
        """Send the CAMERA_FEEDBACK of every photo due by now."""
        while self._photos_due and self._photos_due[0] <= self._boot_s + 1e-9:
            self._photos_due.pop(0)
            self.photos_taken += 1
            self._send(
                self.mav.camera_feedback_encode(
                    time_usec=int(self._boot_s * 1e6),
                    target_system=0,  # as ArduCopter sends it (a broadcast)
                    cam_idx=0,
                    img_idx=self.photos_taken,
                    lat=int(round(self.lat * 1e7)),
                    lng=int(round(self.lon * 1e7)),
                    alt_msl=float(self.home[2] + self.rel_alt_m),
                    alt_rel=float(self.rel_alt_m),
                    roll=0.0,
                    pitch=0.0,
                    yaw=0.0,
                    foc_len=0.0,
                    flags=0,
                    completed_captures=self.photos_taken,
                )
            )
            self.photo_log.append((self.photos_taken, self._boot_s, self.lat, self.lon))

    # -- the battery swap as a power cycle (reboot_on_swap) -------------------------------------
    def _emit(self, buf: bytes) -> None:
        if self._off_left is not None:
            return  # no power: nothing goes out
        super()._emit(buf)

    def _on_datagram(self, data: bytes, addr) -> None:
        if self._off_left is not None:
            return  # no power: nothing is heard (commands, uploads, downloads)
        super()._on_datagram(data, addr)

    def _power_off(self) -> None:
        """The battery comes out: the vehicle stops at once; what is stored on board (mission, parameters) stays."""
        self.events.append((self._boot_s, "battery out"))
        self._swap_at = None
        self._off_left = self.reboot_s
        self.armed = False
        self.running = False
        self.airborne = False
        self._pending_start = False
        self._repeat = None
        self._rx = None  # a transfer under way is lost
        self._last_done = None
        self._held = None

    def _power_on(self, since_boot_s: float) -> None:
        """A fresh boot ``since_boot_s`` vehicle seconds ago: disarmed, a new clock, the mission pointer reset, full battery."""
        self._off_left = None
        self._boot_s = max(since_boot_s, 0.0)
        self.rebooted += 1
        self.boot_count += 1
        self.armed = False
        self.running = False
        self.airborne = False
        # ArduCopter boots in STABILIZE (custom_mode 0). PX4: custom_mode 0, what this mock has always
        # assumed for a fresh PX4 vehicle (__init__); not recorded from a real PX4 boot.
        self.custom_mode = 0
        # Both report MISSION_CURRENT seq 0 after a boot (ArduPilot: no current nav command yet).
        self.current_seq = 0
        self._exec_seq = -1
        self.battery_pct = 100.0
        self.lat, self.lon, self.rel_alt_m = self.home[0], self.home[1], 0.0
        self._from = (self.lat, self.lon, 0.0)
        self._item_t = 0.0
        self._first_takeoff = True
        self._repeat = None
        self._next_repeat = 0.0
        self._next_tel = 0.0  # telemetry at once
        self._t0 = time.monotonic()  # "at boot" faults (NO_SPACE_AT_BOOT) count from this boot
        self.mav.seq = 0  # a new MAVLink packet sequence
        self.events.append((self._boot_s, f"booted (boot {self.boot_count})"))

    def _tick(self, now: float) -> None:
        super()._tick(now)
        if self._last_wall is None:
            self._last_wall = now
        dt = (now - self._last_wall) * self.speed
        self._last_wall = now
        if self._off_left is None:
            self._boot_s += dt
            if self._swap_at is not None and self._boot_s >= self._swap_at:
                over = self._boot_s - self._swap_at
                self._boot_s = self._swap_at
                self._power_off()
                self._off_left = self.reboot_s - over  # part of the silence has passed in this tick
        else:
            self._off_left -= dt
        if self._off_left is not None:
            if self._off_left > 0:
                return  # the battery is out
            self._power_on(-self._off_left)
        if self.completed != self._completed_seen:
            self._completed_seen = self.completed
            if self.running:
                # A mission replaced in flight: carry on at the same item of the new one (from where the vehicle is).
                self._start(min(max(self._exec_seq, self._first_item()), len(self._store) - 1))
            elif self.autostart:
                self.armed = True
                self.custom_mode = self._auto_mode()
                self._pending_start = True
        if self._pending_start:
            self._pending_start = False
            self._start(self.current_seq if self.current_seq >= self._first_item() else None)
        elif self.running and self.current_seq != self._exec_seq:
            self._start(self.current_seq)  # the ground station set another current item
        if self.running and self.armed:
            self._advance(dt)
        if self._photos_due and not self._silent:
            self._shoot()
        if self.silent_after_s is not None and self._boot_s >= self.silent_after_s:
            self._silent = True
        if self._silent:
            return
        if self._repeat is not None and self._boot_s >= self._next_repeat:
            seq, until = self._repeat
            if self._boot_s > until:
                self._repeat = None
            else:
                self._send(self.mav.mission_item_reached_encode(seq=seq))
                self._next_repeat = self._boot_s + 1.0
        if self.telemetry_hz > 0 and now >= self._next_tel:
            self._telemetry()
            self._next_tel = now + 1.0 / self.telemetry_hz


def wait_until(cond, timeout_s: float, poll_s: float = 0.02) -> bool:
    """Poll ``cond()`` until it is true or ``timeout_s`` pass (for tests and the demo)."""
    end = time.monotonic() + timeout_s
    ev = threading.Event()
    while time.monotonic() < end:
        if cond():
            return True
        ev.wait(poll_s)
    return bool(cond())
