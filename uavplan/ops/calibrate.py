"""Fit the copter timing model's overheads to a flown mission's telemetry log (docs/TIMING.md).

Three steps, only the first touches the disk:

1. ``read_tlog(path)`` reads a MAVLink telemetry log (.tlog) with pymavlink: the mission as it
   was transferred (MISSION_COUNT + MISSION_ITEM_INT, or legacy MISSION_ITEM) and the moments
   its items completed (MISSION_ITEM_REACHED, else changes of MISSION_CURRENT), timed on the
   vehicle's clock: ``time_boot_ms`` of SYSTEM_TIME and the other vehicle messages carrying it,
   interpolated at each event's log timestamp (the log's wall clock runs at another rate under
   a SITL speed-up); without any, the log timestamps themselves.
2. ``mission_segments(log, …)`` turns consecutive completions into segments the model times:
   take-off (from the ground, after a LAND or NAV_DELAY), waypoint legs with their end
   conditions (turn angle θ or a stop), the landing or RTL from the last waypoint, and PX4's
   take-off-and-fly leg after a NAV_DELAY.
3. ``fit_timing(segments, prior)`` solves one linear least-squares problem for the take-off,
   landing and RTL constants, the stop–start overhead ``a_ss(v)`` and the turn overheads
   ``a(θ_g, v)`` at the grid angles for each speed flown (θ between grid angles splits its
   weight linearly, exactly as the model interpolates). A weak pull (ridge) towards the prior
   keeps parameters the flight did not exercise at their prior values; the report says which.
   The climb rate is fitted too when take-offs to two or more altitudes were flown.

``timing_toml(result)`` renders the fitted model as a ``[timing]`` table for a scenario.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np

from uavplan.errors import CalibrationError as CalibrationError  # defined with the others; importable from here too
from uavplan.options import NAMES, OptionNames
from uavplan.model.timing import COPTER, CopterTiming, turn_angles_deg

if TYPE_CHECKING:
    from uavplan.model.geo import LocalPlane  # pyproj, imported when segments are made

# Fitted speeds closer than this are one speed (m/s).
SPEED_TOL = 0.05
# Ridge weight towards the prior (1/s² against the squared residuals in s²): small enough that a
# parameter seen in one segment is set by it, large enough to pin parameters seen in none.
RIDGE = 1e-3
# Take-offs to altitudes spread less than this cannot separate the climb rate from the constant.
MIN_ALT_SPREAD_M = 5.0
# The constants of the fit, in the order of its unknowns.
CONSTANTS = ("takeoff_const_s", "land_const_s", "rtl_const_s", "ground_land_s", "swap_takeoff_const_s")


# MAV_CMD numbers, by name (MAVLink common.xml); kept here so the pure part needs no pymavlink.
CMD_WAYPOINT = 16
CMD_RTL = 20
CMD_LAND = 21
CMD_TAKEOFF = 22
CMD_DELAY = 93
CMD_DO_JUMP = 177
CMD_DO_CHANGE_SPEED = 178
NAV_COMMANDS = {CMD_WAYPOINT, CMD_RTL, CMD_LAND, CMD_TAKEOFF, CMD_DELAY}


@dataclass(frozen=True)
class LogItem:
    """One mission item as the log holds it (lat/lon degrees, z metres)."""

    seq: int
    command: int
    lat: float
    lon: float
    z: float
    param1: float = 0.0
    param2: float = 0.0


@dataclass(frozen=True)
class MissionLog:
    """A flown mission: its items by seq, and (time_s, seq) of each item's completion."""

    items: tuple[LogItem, ...]
    events: tuple[tuple[float, int], ...]
    home: tuple[float, float] | None = None
    clock: str = "time_boot_ms"  # or "log timestamps"
    source: str = ""
    autopilot: str = ""  # "px4", "ardupilot" or "" (from the vehicle's HEARTBEAT)
    # Vehicle-clock times at which the ground station commanded the vehicle during the flight
    # (COMMAND_LONG / COMMAND_INT / MISSION_SET_CURRENT after the first item completed): the
    # segments around them are not the autopilot's own timing and are left out.
    interventions: tuple[float, ...] = ()


@dataclass(frozen=True)
class Segment:
    """One timed piece of the flight between two item completions.

    ``kind``: "takeoff", "leg", "takeoff_leg" (PX4: airborne from NAV_DELAY to a waypoint),
    "land" or "rtl". ``start``/``end``: "stop" or a turn angle in degrees (legs only).
    ``hold_s``: known time inside the segment (a waypoint's hold, or a NAV_DELAY whose own
    completion the log does not hold).
    """

    kind: str
    seq_from: int
    seq_to: int
    duration_s: float
    dist_m: float = 0.0
    speed_mps: float = 0.0
    alt_m: float = 0.0
    start: float | str = "stop"
    end: float | str = "stop"
    hold_s: float = 0.0


@dataclass(frozen=True)
class CalibrationResult:
    model: CopterTiming
    prior: CopterTiming
    segments: tuple[Segment, ...]
    predicted_s: np.ndarray  # by the fitted model
    prior_predicted_s: np.ndarray  # by the prior
    fitted: dict[str, Any]  # parameter -> fitted value (only what the log determined)
    unexercised: tuple[str, ...]  # parameters the log did not reach (kept at the prior)

    @property
    def residuals_s(self) -> np.ndarray:
        return np.array([s.duration_s for s in self.segments]) - self.predicted_s

    @property
    def prior_residuals_s(self) -> np.ndarray:
        return np.array([s.duration_s for s in self.segments]) - self.prior_predicted_s


# =========================================================================== reading (I/O)


def read_tlog(path: str | Path) -> MissionLog:
    """The mission and its item completion times from a MAVLink telemetry log."""
    from uavplan.link import open_tlog

    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"{path}: no such file")
    try:
        conn = open_tlog(path)
    except OSError as exc:
        raise CalibrationError(f"{path}: cannot read: {exc}") from None
    try:
        scan = _scan_log(conn)
    finally:
        conn.close()
    if not scan.transfers:
        raise CalibrationError(
            f"{path}: no complete mission transfer (MISSION_COUNT + every MISSION_ITEM_INT) in the log; "
            f"record the log while the mission is uploaded or downloaded"
        )
    reached, current = scan.reached, scan.current
    first_event = reached[0][0] if reached else (current[0][0] if current else math.inf)
    before = [t for t in scan.transfers if t[0] <= first_event]
    items = (before or scan.transfers)[-1][1]
    reached = _as_waypoints(reached, items)
    if scan.autopilot == "px4" and reached and current:
        raw = _px4_completions(_dedupe(reached), current, scan.landed, items)
    else:
        raw = _dedupe(reached) if reached else _completions_from_current(current)
    if not raw:
        raise CalibrationError(f"{path}: no MISSION_ITEM_REACHED or MISSION_CURRENT messages: nothing to time")
    to_boot, clk = _boot_clock(scan.clock)
    times = to_boot([t for t, _ in raw])
    events = tuple((float(t), s) for t, (_, s) in zip(times, raw))
    t_first = raw[0][0]
    gcs = [t for t, src in scan.commands if src != scan.vehicle and t > t_first]
    ordered = tuple(items[k] for k in sorted(items))
    return MissionLog(
        items=ordered,
        events=events,
        home=scan.home,
        clock=clk,
        source=str(path),
        autopilot=scan.autopilot,
        interventions=tuple(float(t) for t in to_boot(gcs)),
    )


@dataclass
class _LogScan:
    """What ``read_tlog`` collects in one pass over a log, each entry with its log timestamp."""

    transfers: list[tuple[float, dict[int, LogItem]]] = field(default_factory=list)  # (completion, items by seq)
    reached: list[tuple[float, int]] = field(default_factory=list)  # MISSION_ITEM_REACHED seq
    current: list[tuple[float, int]] = field(default_factory=list)  # MISSION_CURRENT seq
    landed: list[tuple[float, int]] = field(default_factory=list)  # EXTENDED_SYS_STATE.landed_state
    commands: list[tuple[float, int]] = field(default_factory=list)  # sender of COMMAND_LONG / COMMAND_INT / MISSION_SET_CURRENT
    clock: list[tuple[float, float]] = field(default_factory=list)  # time_boot_ms / 1000
    vehicle: int | None = None  # system id of the first HEARTBEAT that is not a ground station's
    autopilot: str = ""  # "px4", "ardupilot" or "" (from that HEARTBEAT)
    home: tuple[float, float] | None = None  # the first HOME_POSITION


def _scan_log(conn: Any) -> _LogScan:
    """Every complete mission transfer, item completion, landed state, command, boot-clock reading,
    the vehicle and the home of a log."""
    scan = _LogScan()
    cur_count: int | None = None
    cur_items: dict[int, LogItem] = {}
    while True:
        msg = conn.recv_match()
        if msg is None:
            break
        mtype = msg.get_type()
        ts = float(getattr(msg, "_timestamp", 0.0))
        if mtype == "BAD_DATA":
            continue
        if mtype == "MISSION_COUNT":
            if getattr(msg, "mission_type", 0) == 0:
                cur_count, cur_items = int(msg.count), {}
            continue
        if mtype in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            if getattr(msg, "mission_type", 0) != 0 or cur_count is None:
                continue
            scale = 1e-7 if mtype == "MISSION_ITEM_INT" else 1.0
            cur_items[int(msg.seq)] = LogItem(
                seq=int(msg.seq),
                command=int(msg.command),
                lat=float(msg.x) * scale,
                lon=float(msg.y) * scale,
                z=float(msg.z),
                param1=float(msg.param1),
                param2=float(msg.param2),
            )
            if len(cur_items) == cur_count and set(cur_items) == set(range(cur_count)):
                scan.transfers.append((ts, dict(cur_items)))
                cur_count = None
            continue
        if mtype == "MISSION_ITEM_REACHED":
            scan.reached.append((ts, int(msg.seq)))
            continue
        if mtype == "MISSION_CURRENT":
            scan.current.append((ts, int(msg.seq)))
            continue
        if mtype == "HEARTBEAT" and msg.autopilot != 8 and scan.vehicle is None:  # 8: MAV_AUTOPILOT_INVALID (a GCS)
            scan.vehicle = msg.get_srcSystem()
            scan.autopilot = {12: "px4", 3: "ardupilot"}.get(msg.autopilot, "")
        if mtype in ("COMMAND_LONG", "COMMAND_INT", "MISSION_SET_CURRENT"):
            scan.commands.append((ts, msg.get_srcSystem()))
            continue
        if mtype == "EXTENDED_SYS_STATE":
            scan.landed.append((ts, int(msg.landed_state)))
        if mtype == "HOME_POSITION" and scan.home is None:
            scan.home = (msg.latitude * 1e-7, msg.longitude * 1e-7)
        tb = getattr(msg, "time_boot_ms", None)
        if tb is not None and msg.get_srcSystem() != 255:
            scan.clock.append((ts, tb / 1000.0))
    return scan


def _boot_clock(clock: list[tuple[float, float]]) -> tuple[Callable[[list[float]], np.ndarray], str]:
    """Log timestamps -> the vehicle's boot clock (interpolated between its readings), and the
    clock's name; the log timestamps themselves when the log has fewer than two readings."""
    if len(clock) >= 2:
        ct = np.array(clock)
        ct = ct[np.argsort(ct[:, 0], kind="stable")]
        # Keep the monotone part of the boot clock (a reboot restarts it).
        keep = np.concatenate([[True], np.diff(ct[:, 1]) >= 0])
        ct = ct[keep]

        def to_boot(ts_list: list[float]) -> np.ndarray:
            return np.interp(ts_list, ct[:, 0], ct[:, 1]) if len(ts_list) else np.array([])

        return to_boot, "time_boot_ms"

    def as_is(ts_list: list[float]) -> np.ndarray:
        return np.asarray(ts_list, dtype=float)

    return as_is, "log timestamps"


def _dedupe(events: list[tuple[float, int]]) -> list[tuple[float, int]]:
    """Drop repeats of the same seq (PX4 re-sends the last MISSION_ITEM_REACHED about once a second)."""
    out: list[tuple[float, int]] = []
    for t, s in events:
        if out and out[-1][1] == s:
            continue
        out.append((t, s))
    return out


def _px4_completions(
    reached: list[tuple[float, int]],
    current: list[tuple[float, int]],
    landed: list[tuple[float, int]],
    items: dict[int, LogItem],
) -> list[tuple[float, int]]:
    """PX4's item completions (measured on PX4 1.16 SIH, docs/TIMING.md "PX4").

    PX4 reports a NAV_LAND "reached" when it is over the landing point and starts to descend,
    and a NAV_DELAY never. A LAND completes at touchdown: the first EXTENDED_SYS_STATE "on
    ground" after its "reached" (at once when it is on the ground already, as PX4's second LAND
    after a swap), or MISSION_CURRENT moving on, whichever comes first (PX4 streams
    MISSION_CURRENT at about 1 Hz, so it lags); without either its "reached" is dropped. A
    NAV_DELAY completes when the next item is reported reached (PX4's second LAND, on the
    ground, is at once) or MISSION_CURRENT moves on from it, whichever comes first. Every other
    item completes at its MISSION_ITEM_REACHED; an RTL, never reported reached, at the first
    "on ground" after it became the current item.
    """
    moved = _completions_from_current(current)

    def first_after(times, t):
        later = [x for x in times if x >= t - 1e-6]
        return min(later) if later else None

    out: list[tuple[float, int]] = []
    for t, s in reached:
        it = items.get(s)
        if it is None or it.command != CMD_LAND:
            out.append((t, s))
            continue
        before = [st for t1, st in landed if t1 <= t]
        if before and before[-1] == 1:
            out.append((t, s))  # already on the ground (PX4's second LAND after the swap): at once
            continue
        cands = [
            first_after([t1 for t1, a in moved if a == s], t),
            first_after([t1 for t1, st in landed if st == 1], t),  # 1: MAV_LANDED_STATE_ON_GROUND
        ]
        if any(c is not None for c in cands):
            out.append((min(c for c in cands if c is not None), s))
    reached_seqs = {s for _, s in reached}
    # RTL: no "reached" at all; it completes at touchdown after it became the current item.
    for t_cur, seq in current:
        it = items.get(seq)
        if it is not None and it.command == CMD_RTL and seq not in reached_seqs and all(s != seq for _, s in out):
            down = first_after([t1 for t1, st in landed if st == 1], t_cur)
            if down is not None:
                out.append((down, seq))
    for t1, a in moved:
        it = items.get(a)
        if it is None or it.command != CMD_DELAY or a in reached_seqs:
            continue
        # The delay started when the item before it completed (as far as the log says).
        start = max((t for t, s in out if s < a and t <= t1), default=-math.inf)
        nxt = [t for t, s in reached if s > a and start < t <= t1]
        out.append((min(nxt) if nxt else t1, a))
    out.sort(key=lambda e: (e[0], e[1]))
    return out


def _completions_from_current(current: list[tuple[float, int]]) -> list[tuple[float, int]]:
    """When MISSION_CURRENT moves on from item a, item a has completed."""
    out = []
    for (t0, a), (t1, b) in zip(current, current[1:]):
        if b != a:
            out.append((t1, a))
    return out


# =========================================================================== segments (pure)


def _as_waypoints(reached: list[tuple[float, int]], by_seq: dict[int, LogItem]) -> list[tuple[float, int]]:
    """MISSION_ITEM_REACHED of a site's DO item (a gimbal, camera or heading item between a waypoint and the next
    NAV item) as its waypoint's: both autopilots report the waypoint so at the end of its hold (docs/LINK.md,
    "Site actions on real autopilots")."""
    from uavplan.missions.items import SITE_ACTION_COMMANDS

    def wp_of(seq: int) -> int:
        it = by_seq.get(seq)
        if it is None or it.command not in SITE_ACTION_COMMANDS:
            return seq
        s = seq - 1
        while s in by_seq and by_seq[s].command not in NAV_COMMANDS:
            s -= 1
        return s if s in by_seq and by_seq[s].command == CMD_WAYPOINT else seq

    return [(t, wp_of(s)) for t, s in reached]


def _next_nav(by_seq: dict[int, LogItem], seq: int) -> int | None:
    """The nav item flown after item ``seq`` (DO items skipped, DO_JUMP followed once)."""
    s, jumps = seq + 1, 0
    while s in by_seq:
        it = by_seq[s]
        if it.command in NAV_COMMANDS:
            return s
        if it.command == CMD_DO_JUMP and jumps < 1:
            s, jumps = int(it.param1), jumps + 1
            continue
        s += 1
    return None


def _prev_position_item(by_seq: dict[int, LogItem], seq: int) -> LogItem | None:
    for s in range(seq - 1, -1, -1):
        it = by_seq.get(s)
        # A LAND before it means the flight to ``seq`` started at the base (PX4 after NAV_DELAY).
        if it is not None and it.command in (CMD_WAYPOINT, CMD_TAKEOFF, CMD_LAND):
            return it
    return None


def mission_segments(
    log: MissionLog,
    default_speed_mps: float = 10.0,
    base: tuple[float, float] | None = None,
    names: OptionNames = NAMES,
) -> tuple[list[Segment], tuple[float, float]]:
    """The timed segments of a flown mission, and the base (lat, lon) the plane is centred on.

    ``default_speed_mps`` is the cruise speed before any DO_CHANGE_SPEED; ``base`` (lat, lon)
    is used when neither the log's home nor a take-off item gives one (else a ``CalibrationError``
    asking for it, by ``names.base``: the CLI says ``--scenario``).
    """
    from uavplan.model.geo import LocalPlane

    home = _home(log, base, names)
    flown = _FlownMission({it.seq: it for it in log.items}, LocalPlane(*home), default_speed_mps)
    segs: list[Segment] = []
    for (t0, a), (t1, b) in zip(log.events, log.events[1:]):
        if any(t0 < t <= t1 for t in log.interventions):
            continue  # the ground station commanded the vehicle in between
        seg = flown.segment(a, b, t1 - t0)
        if seg is not None:
            segs.append(seg)
    return segs, home


class _FlownMission:
    """A logged mission's items on the local plane: what ``mission_segments`` asks of each pair of completions."""

    def __init__(self, by_seq: dict[int, LogItem], plane: LocalPlane, default_speed_mps: float) -> None:
        self.by_seq = by_seq
        self.plane = plane
        self.default_speed_mps = default_speed_mps

    def xy(self, it: LogItem | None) -> np.ndarray:
        if it is None or (it.lat == 0.0 and it.lon == 0.0):
            return np.zeros(2)
        return np.array(self.plane.to_local(it.lat, it.lon), dtype=float)

    def speed_at(self, seq: int) -> float:
        """The cruise speed in force at item ``seq`` (the last DO_CHANGE_SPEED before it)."""
        v = self.default_speed_mps
        for s in sorted(self.by_seq):
            if s >= seq:
                break
            it = self.by_seq[s]
            if it.command == CMD_DO_CHANGE_SPEED and it.param2 > 0:
                v = it.param2
        return float(v)

    def turn_at(self, prev_it: LogItem | None, it: LogItem, next_seq: int | None) -> float | str:
        """θ at waypoint ``it``; "stop" when it holds or the next item is not a waypoint."""
        nxt = self.by_seq.get(next_seq) if next_seq is not None else None
        if it.param1 > 0 or nxt is None or nxt.command != CMD_WAYPOINT:
            return "stop"
        pos = np.vstack([self.xy(prev_it), self.xy(it), self.xy(nxt)])
        return float(turn_angles_deg(pos, np.array(0), np.array(1), np.array(2)))

    def mission_start(self, seq: int) -> bool:
        """Item ``seq`` is a DO item before the mission's first nav item (PX4 reports it at arming)."""
        by_seq = self.by_seq
        it = by_seq.get(seq)
        return (
            it is not None
            and it.command not in NAV_COMMANDS
            and all(by_seq[s].command not in NAV_COMMANDS for s in by_seq if s < seq)
        )

    def on_ground(self, seq: int) -> bool:
        """The vehicle is on the ground when item ``seq`` completes: it is a LAND or NAV_DELAY, or a
        DO item that follows one (PX4 reports DO items reached, e.g. a MISSION_START after the swap's
        second LAND)."""
        by_seq = self.by_seq
        cmd = by_seq[seq].command
        prev_nav = next(
            (by_seq[s].command for s in sorted(by_seq, reverse=True) if s < seq and by_seq[s].command in NAV_COMMANDS), None
        )
        return cmd in (CMD_LAND, CMD_DELAY) or (cmd not in NAV_COMMANDS and prev_nav in (CMD_LAND, CMD_DELAY))

    def known_delay(self, a: int, b: int) -> float | None:
        """The time known to pass between the completions of items ``a`` and ``b``: 0 when ``b`` is
        the nav item flown after ``a``, a NAV_DELAY's when LAND ``a`` -> NAV_DELAY -> ``b`` has no
        completion logged for the delay; None when the two are not consecutive (a missed event)."""
        by_seq = self.by_seq
        nxt = _next_nav(by_seq, a)
        if nxt == b:
            return 0.0
        if by_seq[a].command == CMD_LAND and nxt is not None and by_seq[nxt].command == CMD_DELAY and _next_nav(by_seq, nxt) == b:
            return max(by_seq[nxt].param1, 0.0)
        return None

    def segment(self, a: int, b: int, dur: float) -> Segment | None:
        """The segment from the completion of item ``a`` to that of ``b`` (``dur`` s later), or None
        when the two are not consecutive in the mission or not a kind the model times."""
        by_seq = self.by_seq
        ia, ib = by_seq.get(a), by_seq.get(b)
        if ia is None or ib is None:
            return None
        if ib.command == CMD_TAKEOFF and self.mission_start(a) and _next_nav(by_seq, a) == b:
            # PX4 reports the DO_CHANGE_SPEED before the take-off as it starts the mission.
            return Segment("takeoff", a, b, dur, alt_m=ib.z)
        delay = self.known_delay(a, b)
        if delay is None:
            return None
        ground = self.on_ground(a)
        if ib.command == CMD_TAKEOFF and ground:
            return Segment("takeoff", a, b, dur, alt_m=ib.z, hold_s=delay)
        if ib.command == CMD_LAND and ia.command == CMD_DELAY:
            # PX4 continuous mission: the second LAND after the swap's delay, already on the ground.
            return Segment("ground_land", a, b, dur)
        if ib.command == CMD_WAYPOINT and ia.command in (CMD_TAKEOFF, CMD_WAYPOINT):
            v = self.speed_at(b)
            d = float(np.linalg.norm(self.xy(ib) - self.xy(ia)))
            start: float | str = "stop"
            if ia.command == CMD_WAYPOINT:
                start = self.turn_at(_prev_position_item(by_seq, a), ia, b)
            end = self.turn_at(ia, ib, _next_nav(by_seq, b))
            hold = ia.param1 if ia.command == CMD_WAYPOINT else 0.0
            return Segment("leg", a, b, dur, dist_m=d, speed_mps=v, alt_m=ib.z, start=start, end=end, hold_s=hold)
        if ib.command == CMD_WAYPOINT and ground:
            # PX4 continuous mission: after the delay it takes off by itself towards the waypoint.
            v = self.speed_at(b)
            d = float(np.linalg.norm(self.xy(ib)))
            end = self.turn_at(None, ib, _next_nav(by_seq, b))
            return Segment("takeoff_leg", a, b, dur, dist_m=d, speed_mps=v, alt_m=ib.z, end=end, hold_s=delay)
        if ib.command == CMD_LAND and ia.command == CMD_WAYPOINT:
            d = float(np.linalg.norm(self.xy(ib) - self.xy(ia))) if not (ib.lat == 0 and ib.lon == 0) else 0.0
            return Segment("land", a, b, dur, dist_m=d, speed_mps=self.speed_at(b), alt_m=ia.z, hold_s=ia.param1)
        if ib.command == CMD_RTL and ia.command == CMD_WAYPOINT:
            d = float(np.linalg.norm(self.xy(ia)))
            return Segment("rtl", a, b, dur, dist_m=d, speed_mps=self.speed_at(b), alt_m=ia.z, hold_s=ia.param1)
        return None


def _home(log: MissionLog, base: tuple[float, float] | None, names: OptionNames = NAMES) -> tuple[float, float]:
    """The base: the scenario's if given, else the log's HOME_POSITION, else the take-off or
    landing position, else ArduPilot's home slot (seq 0)."""
    if base is not None:
        return base
    if log.home is not None:
        return log.home
    items = list(log.items)
    for it in items:
        if it.command in (CMD_TAKEOFF, CMD_LAND) and not (it.lat == 0 and it.lon == 0):
            return (it.lat, it.lon)
    if items and items[0].seq == 0 and not (items[0].lat == 0 and items[0].lon == 0):
        return (items[0].lat, items[0].lon)
    raise CalibrationError(
        f"{log.source or 'log'}: cannot tell where the base is (no home, no take-off or landing position); give {names.base}"
    )


# =========================================================================== fit (pure)


class _Params:
    """Index of the unknowns of the least-squares problem."""

    def __init__(self, speeds: Sequence[float], angles: Sequence[float], fit_climb: bool) -> None:
        self.names: list[str] = list(CONSTANTS)
        if fit_climb:
            self.names.append("climb_mps")
        self.climb = len(CONSTANTS)
        self.fit_climb = fit_climb
        self.speeds = list(speeds)
        self.angles = tuple(angles)
        self.n_angles = len(angles)
        self._base = len(self.names)
        for v in self.speeds:
            self.names += [f"a_ss(v={v:g})"] + [f"a({a:g}°, v={v:g})" for a in angles]

    def ss(self, iv: int) -> int:
        return self._base + iv * (self.n_angles + 1)

    def turn(self, iv: int, g: int) -> int:
        return self.ss(iv) + 1 + g

    def __len__(self) -> int:
        return len(self.names)


def _speed_index(speeds: list[float], v: float) -> int | None:
    for i, s in enumerate(speeds):
        if abs(s - v) <= SPEED_TOL:
            return i
    return None


def _angle_weights(theta: float, angles: Sequence[float]) -> list[tuple[int, float]]:
    """Linear-interpolation weights of θ over the angle grid (as np.interp uses them)."""
    ang = list(angles)
    theta = min(max(theta, ang[0]), ang[-1])
    for g in range(len(ang) - 1):
        if ang[g] <= theta <= ang[g + 1]:
            w = (theta - ang[g]) / (ang[g + 1] - ang[g])
            return [(g, 1.0 - w), (g + 1, w)]
    return [(len(ang) - 1, 1.0)]  # pragma: no cover


def predict(model: CopterTiming, seg: Segment) -> float:
    """The model's duration of one segment (the same formulas as ``step_times``)."""
    v = seg.speed_mps

    def end(c, share):
        return model.stop_overhead(v) / 2 if c == "stop" else float(model.turn_overhead(c, v)) * share

    f = model.turn_split
    if seg.kind == "takeoff":
        return model.takeoff_time(seg.alt_m) + seg.hold_s
    if seg.kind == "leg":
        return seg.dist_m / model.v_eff(v) + end(seg.start, 1.0 - f) + end(seg.end, f) + seg.hold_s
    if seg.kind == "takeoff_leg":
        # The second LAND before it is its own segment (ground_land).
        return model.first_leg_time(seg.alt_m, seg.dist_m, v) - model.ground_land_s + end(seg.end, f) + seg.hold_s
    if seg.kind == "land":
        return model.land_time(seg.alt_m, seg.dist_m, v) + seg.hold_s
    if seg.kind == "rtl":
        return model.rtl_time(seg.alt_m, seg.dist_m) + seg.hold_s
    if seg.kind == "ground_land":
        return model.ground_land_s
    raise ValueError(f"unknown segment kind {seg.kind!r}")


# Grid of turn_split values tried by fit_timing(fit_split=True).
SPLIT_GRID = tuple(round(0.05 * k, 2) for k in range(21))


def fit_timing(
    segments: Sequence[Segment], prior: CopterTiming = COPTER, source: str = "", fit_split: bool = False
) -> CalibrationResult:
    """Least-squares fit of the overheads to measured segments; unexercised values stay at ``prior``.

    ``fit_split``: also choose ``turn_split`` (the share of a turn's overhead before the waypoint
    is reported reached) from SPLIT_GRID, by the smallest residual rms. It needs legs with
    different turns at their two ends; legs with the same turn at both ends cannot tell.
    """
    if fit_split:
        return _fit_with_split(segments, prior, source)
    segs = [s for s in segments if s.duration_s > 0]
    if not segs:
        raise CalibrationError("no timed segments to fit (the log needs at least two consecutive item completions)")
    P = _unknowns(segs, prior)
    x0 = _prior_vector(P, prior)

    rows, rhs = [], []
    touched = np.zeros(len(P), dtype=bool)
    for s in segs:
        equation = _segment_equation(P, prior, s)
        if equation is None:
            continue
        row, known = equation
        touched |= row != 0
        rows.append(row)
        rhs.append(s.duration_s - known)
    x = _ridge_lstsq(np.array(rows), np.array(rhs), x0, P)
    # Parameters outside every segment's row stay exactly at the prior.
    x = np.where(touched, x, x0)
    changes, fitted = _fitted_values(P, prior, x, touched)
    unexercised = [P.names[i] for i in range(len(P)) if not touched[i]]
    if any(s.kind == "rtl" for s in segs) and not any(s.kind == "land" for s in segs):
        changes["return_mode"] = "rtl"
    elif any(s.kind == "land" for s in segs):
        changes["return_mode"] = "land"
    changes["flight_measured"] = True
    changes["source"] = f"calibrated from {source or 'a telemetry log'} ({len(segs)} segments; prior: {prior.name})"
    model = replace(prior, **changes)
    return CalibrationResult(
        model=model,
        prior=prior,
        segments=tuple(segs),
        predicted_s=np.array([predict(model, s) for s in segs]),
        prior_predicted_s=np.array([predict(prior, s) for s in segs]),
        fitted=fitted,
        unexercised=tuple(unexercised),
    )


def _fit_with_split(segments: Sequence[Segment], prior: CopterTiming, source: str) -> CalibrationResult:
    """``fit_timing(fit_split=True)``: the fit at each ``turn_split`` of SPLIT_GRID with the smallest
    residual rms (the first of equals), reported against ``prior`` itself."""
    best = None
    for f in SPLIT_GRID:
        res = fit_timing(segments, replace(prior, turn_split=f), source)
        rms = float(np.sqrt(np.mean(res.residuals_s**2)))
        if best is None or rms < best[0] - 1e-12:
            best = (rms, res)
    assert best is not None  # SPLIT_GRID is not empty
    res = best[1]
    return replace(
        res,
        prior=prior,
        prior_predicted_s=np.array([predict(prior, s) for s in res.segments]),
        fitted={**res.fitted, "turn_split": res.model.turn_split},
    )


def _unknowns(segs: Sequence[Segment], prior: CopterTiming) -> _Params:
    """The unknowns the segments can determine: the constants, the climb rate when take-offs to
    altitudes at least MIN_ALT_SPREAD_M apart were flown, and a_ss and a(θ) for each speed flown."""
    speeds: list[float] = []
    for s in segs:
        if s.kind in ("leg", "takeoff_leg", "land") and _speed_index(speeds, s.speed_mps) is None:
            speeds.append(round(s.speed_mps, 2))
    speeds.sort()
    alts = [s.alt_m for s in segs if s.kind == "takeoff" or (s.kind == "takeoff_leg" and prior.swap_climb_mps <= 0)]
    fit_climb = bool(alts) and (max(alts) - min(alts)) >= MIN_ALT_SPREAD_M
    return _Params(speeds, prior.turn_angles_deg, fit_climb)


def _prior_vector(P: _Params, prior: CopterTiming) -> np.ndarray:
    """The unknowns at the prior's values (the ridge pulls towards them)."""
    x0 = np.zeros(len(P))
    x0[: len(CONSTANTS)] = [getattr(prior, k) for k in CONSTANTS]
    if P.fit_climb:
        x0[P.climb] = 1.0 / prior.climb_mps
    for iv, v in enumerate(P.speeds):
        x0[P.ss(iv)] = prior.stop_overhead(v)
        col = prior.turn_column(v)
        for g in range(P.n_angles):
            x0[P.turn(iv, g)] = col[g]
    return x0


def _segment_equation(P: _Params, prior: CopterTiming, s: Segment) -> tuple[np.ndarray, float] | None:
    """One segment as ``row · x + known = duration``: the unknowns it exercises and the time the
    prior fixes (flight at v_eff, climb and descent at fixed rates, holds); None for a kind the
    fit does not use."""
    row = np.zeros(len(P))
    known = 0.0
    speed_at = _speed_index(P.speeds, s.speed_mps)  # None: a segment with no leg at a fitted speed
    split = prior.turn_split

    def add_end(c: float | str, weight: float = 0.5, share: float = 0.5) -> None:
        """A leg end: half of a_ss at a stop (``weight``), else ``share`` of a(θ)."""
        iv = speed_at
        assert iv is not None  # only legs end at a turn or a stop, and every leg's speed is fitted
        if c == "stop":
            row[P.ss(iv)] += weight
        else:
            for g, w in _angle_weights(float(c), P.angles):
                row[P.turn(iv, g)] += share * w

    def add_takeoff(h: float) -> None:
        nonlocal known
        row[0] += 1.0
        if P.fit_climb:
            row[P.climb] += h
        else:
            known += h / prior.climb_mps

    if s.kind == "takeoff":
        add_takeoff(s.alt_m)
        known += s.hold_s
    elif s.kind == "leg":
        known += s.dist_m / prior.v_eff(s.speed_mps) + s.hold_s
        add_end(s.start, share=1.0 - split)
        add_end(s.end, share=split)
    elif s.kind == "takeoff_leg" and prior.swap_climb_mps > 0:
        # PX4: climbs and flies at once, max(h / swap_climb, d / v_eff) + const + c(θ_end).
        row[4] += 1.0
        known += max(s.alt_m / prior.swap_climb_mps, s.dist_m / prior.v_eff(s.speed_mps)) + s.hold_s
        add_end(s.end, share=split)
    elif s.kind == "takeoff_leg":
        add_takeoff(s.alt_m)
        known += s.dist_m / prior.v_eff(s.speed_mps) + s.hold_s
        add_end("stop")
        add_end(s.end, share=split)
    elif s.kind == "land":
        known += s.dist_m / prior.v_eff(s.speed_mps) + prior.descent_time(s.alt_m) + s.hold_s
        row[1] += 1.0
        add_end("stop", 1.0)
    elif s.kind == "rtl":
        known += _rtl_known(prior, s)
        row[2] += 1.0
        rtl_v = prior.rtl_speed_mps
        jr = _speed_index(P.speeds, rtl_v)
        if jr is not None:
            row[P.ss(jr)] += 1.0
        else:
            known += prior.stop_overhead(rtl_v)
    elif s.kind == "ground_land":
        row[3] += 1.0
    else:
        return None
    return row, known


def _rtl_known(prior: CopterTiming, s: Segment) -> float:
    """The part of an RTL segment the prior fixes: climb to the RTL altitude, the flight home at
    RTL's speed, the loiter over home and the descent (plus the segment's hold)."""
    h = s.alt_m
    return (
        max(prior.rtl_alt_m - h, 0.0) / prior.climb_mps
        + s.dist_m / prior.v_eff(prior.rtl_speed_mps)
        + prior.rtl_loiter_s
        + prior.descent_time(max(h, prior.rtl_alt_m))
        + s.hold_s
    )


def _ridge_lstsq(A: np.ndarray, r: np.ndarray, x0: np.ndarray, P: _Params) -> np.ndarray:
    """Minimise |A x − r|² + RIDGE |x − x0|² (climb's unit is s/m, scaled)."""
    scale = np.ones(len(P))
    if P.fit_climb:
        scale[P.climb] = 40.0  # s/m -> s at a typical altitude
    lam = np.sqrt(RIDGE) * np.diag(scale)
    A_aug = np.vstack([A, lam])
    r_aug = np.concatenate([r, lam @ x0])
    x, *_ = np.linalg.lstsq(A_aug, r_aug, rcond=None)
    return x


def _fitted_values(P: _Params, prior: CopterTiming, x: np.ndarray, touched: np.ndarray) -> tuple[dict[str, Any], dict[str, Any]]:
    """The model fields the fit changes (for ``replace(prior, …)``) and the fitted values for the report."""
    fitted: dict[str, Any] = {}
    changes: dict[str, Any] = {}
    for i, name in enumerate(CONSTANTS):
        if touched[i]:
            val = max(0.0, float(x[i]))
            changes[name] = val
            fitted[name] = val
    if P.fit_climb and touched[P.climb] and x[P.climb] > 0:
        changes["climb_mps"] = fitted["climb_mps"] = 1.0 / float(x[P.climb])
    if P.speeds:
        # The prior's grid with a fitted column per flown speed inserted (or replacing one).
        grid = {round(v, 2): (list(prior.turn_column(v)), prior.stop_overhead(v)) for v in prior.turn_speeds_mps}
        for iv, v in enumerate(P.speeds):
            fitted_col = [float(x[P.turn(iv, g)]) for g in range(P.n_angles)]
            ss = max(0.0, float(x[P.ss(iv)]))
            grid = {k: val for k, val in grid.items() if abs(k - v) > SPEED_TOL}
            grid[round(v, 2)] = (fitted_col, ss)
            fitted[f"a_ss(v={v:g})"] = ss
            fitted[f"a(θ, v={v:g})"] = dict(zip([f"{a:g}" for a in P.angles], fitted_col))
        order = sorted(grid)
        changes["turn_speeds_mps"] = tuple(order)
        changes["turn_overhead_s"] = tuple(tuple(grid[v][0][g] for v in order) for g in range(P.n_angles))
        changes["stop_overhead_s"] = tuple(grid[v][1] for v in order)
        changes["turn_scale"] = 1.0
    return changes, fitted


def calibrate_tlog(
    path: str | Path | Sequence[str | Path],
    prior: CopterTiming = COPTER,
    default_speed_mps: float = 10.0,
    base: tuple[float, float] | None = None,
    fit_split: bool = False,
    names: OptionNames = NAMES,
) -> CalibrationResult:
    """read_tlog + mission_segments + fit_timing, over one log or several (one fit of all segments)."""
    paths = [path] if isinstance(path, (str, Path)) else list(path)
    segs: list[Segment] = []
    for p in paths:
        log = read_tlog(p)
        got, _ = mission_segments(log, default_speed_mps=default_speed_mps, base=base, names=names)
        if not got:
            raise CalibrationError(
                f"{p}: {len(log.events)} item completion(s) but no two consecutive ones of a take-off, "
                f"waypoint leg or landing: nothing to fit"
            )
        segs += got
    files = [Path(p).name for p in paths]
    source = files[0] if len(files) == 1 else f"{len(files)} logs ({', '.join(files)})"
    return fit_timing(segs, prior, source=source, fit_split=fit_split)


# =========================================================================== output


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return f"{round(float(v), 3):g}" if abs(v) < 1e6 else repr(float(v))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        if v and isinstance(v[0], (list, tuple)):
            return "[\n" + "".join(f"    {_toml_value(r)},\n" for r in v) + "]"
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(type(v))  # pragma: no cover


def timing_toml(result: CalibrationResult) -> str:
    """The fitted model as a ``[timing]`` table (every key; paste it into the scenario)."""
    d = result.model.describe()
    kind = d.pop("model")
    lines = [
        f"# Written by `uavplan calibrate`: {result.model.source}.",
        f'# Use with [fleet] timing = "{kind}". Fitted: {", ".join(k for k in result.fitted if not k.startswith("a("))}'
        + (", a(θ, v) columns" if any(k.startswith("a(") for k in result.fitted) else ""),
        "[timing]",
    ]
    for k, v in d.items():
        lines.append(f"{k} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"


def format_report(result: CalibrationResult) -> str:
    """Human-readable fit: the fitted values and each segment's measured, predicted and residual."""
    out = []
    out.append(f"{len(result.segments)} segments; prior: {result.prior.name}")
    out.append("fitted:")
    for k, v in result.fitted.items():
        if isinstance(v, dict):
            out.append(f"  {k}: " + ", ".join(f"{a}°={x:.2f}" for a, x in v.items()))
        else:
            out.append(f"  {k} = {v:.3f}")
    if result.unexercised:
        out.append("not exercised by this flight (kept at the prior): " + ", ".join(result.unexercised))
    out.append("")
    out.append(
        f"{'kind':<12}{'items':>9}{'d m':>8}{'v':>6}{'start':>7}{'end':>7}{'flown s':>9}{'model s':>9}{'resid':>8}{'prior':>8}"
    )
    for s, p, r, rp in zip(result.segments, result.predicted_s, result.residuals_s, result.prior_residuals_s):
        fmt = lambda c: "stop" if c == "stop" else f"{c:.0f}°"  # noqa: E731
        st = fmt(s.start) if s.kind == "leg" else "-"
        en = fmt(s.end) if s.kind in ("leg", "takeoff_leg") else "-"
        d = f"{s.dist_m:.0f}" if s.kind != "takeoff" else "-"
        v = f"{s.speed_mps:.1f}" if s.kind != "takeoff" else "-"
        out.append(
            f"{s.kind:<12}{f'{s.seq_from}->{s.seq_to}':>9}{d:>8}{v:>6}{st:>7}{en:>7}"
            f"{s.duration_s:>9.2f}{p:>9.2f}{r:>+8.2f}{rp:>+8.2f}"
        )
    res, pres = result.residuals_s, result.prior_residuals_s
    out.append("")
    out.append(
        f"residual rms {np.sqrt(np.mean(res**2)):.3f} s, max |{np.abs(res).max():.3f}| s "
        f"(prior: rms {np.sqrt(np.mean(pres**2)):.3f} s, max |{np.abs(pres).max():.3f}| s)"
    )
    return "\n".join(out)
