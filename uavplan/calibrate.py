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
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from uavplan.errors import CalibrationError as CalibrationError  # defined with the others; importable from here too
from uavplan.timing import COPTER, CopterTiming, turn_angles_deg

if TYPE_CHECKING:
    from uavplan.geo import LocalPlane

# Fitted speeds closer than this are one speed (m/s).
SPEED_TOL = 0.05
# Ridge weight towards the prior (1/s² against the squared residuals in s²): small enough that a
# parameter seen in one segment is set by it, large enough to pin parameters seen in none.
RIDGE = 1e-3
# Take-offs to altitudes spread less than this cannot separate the climb rate from the constant.
MIN_ALT_SPREAD_M = 5.0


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
    raw = _dedupe(reached) if reached else _completions_from_current(current)
    if not raw:
        raise CalibrationError(f"{path}: no MISSION_ITEM_REACHED or MISSION_CURRENT messages: nothing to time")
    events, clk = _on_vehicle_clock(raw, scan.clock)
    ordered = tuple(items[k] for k in sorted(items))
    return MissionLog(items=ordered, events=events, home=scan.home, clock=clk, source=str(path))


@dataclass
class _LogScan:
    """What ``read_tlog`` collects in one pass over a log, each entry with its log timestamp."""

    transfers: list[tuple[float, dict[int, LogItem]]] = field(default_factory=list)  # (completion, items by seq)
    reached: list[tuple[float, int]] = field(default_factory=list)  # MISSION_ITEM_REACHED seq
    current: list[tuple[float, int]] = field(default_factory=list)  # MISSION_CURRENT seq
    clock: list[tuple[float, float]] = field(default_factory=list)  # time_boot_ms / 1000
    home: tuple[float, float] | None = None


def _scan_log(conn: Any) -> _LogScan:
    """Every complete mission transfer, item completion, boot-clock reading and the home of a log."""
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
        if mtype == "HOME_POSITION":
            scan.home = (msg.latitude * 1e-7, msg.longitude * 1e-7)
        tb = getattr(msg, "time_boot_ms", None)
        if tb is not None and msg.get_srcSystem() != 255:
            scan.clock.append((ts, tb / 1000.0))
    return scan


def _on_vehicle_clock(
    raw: list[tuple[float, int]], clock: list[tuple[float, float]]
) -> tuple[tuple[tuple[float, int], ...], str]:
    """The events timed on the vehicle's boot clock (interpolated at their log timestamps), and
    the clock's name; the log timestamps themselves when the log has fewer than two readings."""
    if len(clock) >= 2:
        ct = np.array(clock)
        ct = ct[np.argsort(ct[:, 0], kind="stable")]
        # Keep the monotone part of the boot clock (a reboot restarts it).
        keep = np.concatenate([[True], np.diff(ct[:, 1]) >= 0])
        ct = ct[keep]
        times = np.interp([t for t, _ in raw], ct[:, 0], ct[:, 1])
        return tuple((float(t), s) for t, (_, s) in zip(times, raw)), "time_boot_ms"
    return tuple((float(t), s) for t, s in raw), "log timestamps"


def _dedupe(events: list[tuple[float, int]]) -> list[tuple[float, int]]:
    """Drop repeats of the same seq (PX4 re-sends the last MISSION_ITEM_REACHED about once a second)."""
    out: list[tuple[float, int]] = []
    for t, s in events:
        if out and out[-1][1] == s:
            continue
        out.append((t, s))
    return out


def _completions_from_current(current: list[tuple[float, int]]) -> list[tuple[float, int]]:
    """When MISSION_CURRENT moves on from item a, item a has completed."""
    out = []
    for (t0, a), (t1, b) in zip(current, current[1:]):
        if b != a:
            out.append((t1, a))
    return out


# =========================================================================== segments (pure)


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
) -> tuple[list[Segment], tuple[float, float]]:
    """The timed segments of a flown mission, and the base (lat, lon) the plane is centred on.

    ``default_speed_mps`` is the cruise speed before any DO_CHANGE_SPEED; ``base`` (lat, lon)
    is used when neither the log's home nor a take-off item gives one.
    """
    from uavplan.geo import LocalPlane

    home = _home(log, base)
    flown = _FlownMission({it.seq: it for it in log.items}, LocalPlane(*home), default_speed_mps)
    segs: list[Segment] = []
    for (t0, a), (t1, b) in zip(log.events, log.events[1:]):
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

    def segment(self, a: int, b: int, dur: float) -> Segment | None:
        """The segment from the completion of item ``a`` to that of ``b`` (``dur`` s later), or None
        when the two are not consecutive in the mission or not a kind the model times."""
        by_seq = self.by_seq
        ia, ib = by_seq.get(a), by_seq.get(b)
        if ia is None or ib is None:
            return None
        nxt = _next_nav(by_seq, a)
        delay = 0.0
        if (
            nxt != b
            and ia.command == CMD_LAND
            and nxt is not None
            and by_seq[nxt].command == CMD_DELAY
            and _next_nav(by_seq, nxt) == b
        ):
            # LAND -> NAV_DELAY -> b with no completion logged for the delay: its time is known.
            delay = max(by_seq[nxt].param1, 0.0)
        elif nxt != b:
            return None  # a missed event, or not consecutive in the mission
        ground = ia.command in (CMD_LAND, CMD_DELAY)
        if ib.command == CMD_TAKEOFF and ground:
            return Segment("takeoff", a, b, dur, alt_m=ib.z, hold_s=delay)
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


def _home(log: MissionLog, base: tuple[float, float] | None) -> tuple[float, float]:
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
        f"{log.source or 'log'}: cannot tell where the base is (no home, no take-off or landing position); give --scenario"
    )


# =========================================================================== fit (pure)


class _Params:
    """Index of the unknowns of the least-squares problem."""

    def __init__(self, speeds: Sequence[float], angles: Sequence[float], fit_climb: bool) -> None:
        self.names: list[str] = ["takeoff_const_s", "land_const_s", "rtl_const_s"]
        if fit_climb:
            self.names.append("climb_mps")
        self.speeds = list(speeds)
        self.angles = tuple(angles)
        self.n_angles = len(angles)
        self.fit_climb = fit_climb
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

    def end(c):
        return model.stop_overhead(v) / 2 if c == "stop" else float(model.turn_overhead(c, v)) / 2

    if seg.kind == "takeoff":
        return model.takeoff_time(seg.alt_m) + seg.hold_s
    if seg.kind == "leg":
        return seg.dist_m / model.v_eff(v) + end(seg.start) + end(seg.end) + seg.hold_s
    if seg.kind == "takeoff_leg":
        return model.takeoff_time(seg.alt_m) + seg.dist_m / model.v_eff(v) + end("stop") + end(seg.end) + seg.hold_s
    if seg.kind == "land":
        return model.land_time(seg.alt_m, seg.dist_m, v) + seg.hold_s
    if seg.kind == "rtl":
        return model.rtl_time(seg.alt_m, seg.dist_m) + seg.hold_s
    raise ValueError(f"unknown segment kind {seg.kind!r}")


def fit_timing(segments: Sequence[Segment], prior: CopterTiming = COPTER, source: str = "") -> CalibrationResult:
    """Least-squares fit of the overheads to measured segments; unexercised values stay at ``prior``."""
    segs = [s for s in segments if s.duration_s > 0]
    if not segs:
        raise CalibrationError("no timed segments to fit (the log needs at least two consecutive item completions)")
    speeds: list[float] = []
    for s in segs:
        if s.kind in ("leg", "takeoff_leg", "land") and _speed_index(speeds, s.speed_mps) is None:
            speeds.append(round(s.speed_mps, 2))
    speeds.sort()
    alts = [s.alt_m for s in segs if s.kind in ("takeoff", "takeoff_leg")]
    fit_climb = bool(alts) and (max(alts) - min(alts)) >= MIN_ALT_SPREAD_M
    P = _Params(speeds, prior.turn_angles_deg, fit_climb)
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
    x = _ridge_lstsq(np.array(rows), np.array(rhs), x0, fit_climb)
    # Parameters outside every segment's row stay exactly at the prior.
    x = np.where(touched, x, x0)
    changes, fitted = _fitted_values(P, prior, x, touched)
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
        unexercised=tuple(P.names[i] for i in range(len(P)) if not touched[i]),
    )


def _prior_vector(P: _Params, prior: CopterTiming) -> np.ndarray:
    """The unknowns at the prior's values (the ridge pulls towards them)."""
    x0 = np.zeros(len(P))
    x0[0], x0[1], x0[2] = prior.takeoff_const_s, prior.land_const_s, prior.rtl_const_s
    if P.fit_climb:
        x0[3] = 1.0 / prior.climb_mps
    for iv, v in enumerate(P.speeds):
        x0[P.ss(iv)] = prior.stop_overhead(v)
        col = prior.turn_column(v)
        for g in range(P.n_angles):
            x0[P.turn(iv, g)] = col[g]
    return x0


def _segment_equation(P: _Params, prior: CopterTiming, s: Segment) -> tuple[np.ndarray, float] | None:
    """One segment as ``row · x + known = duration``: the unknowns it exercises and the time the
    prior fixes (flight at v_eff, descent, holds); None for a kind the fit does not use."""
    row = np.zeros(len(P))
    known = 0.0
    iv = _speed_index(P.speeds, s.speed_mps)

    def add_end(c: float | str, weight: float = 0.5) -> None:
        # Only legs and landings end here; their speeds are all in P.speeds.
        assert iv is not None
        if c == "stop":
            row[P.ss(iv)] += weight
        else:
            for g, w in _angle_weights(float(c), P.angles):
                row[P.turn(iv, g)] += weight * w

    def add_takeoff(h: float) -> None:
        nonlocal known
        row[0] += 1.0
        if P.fit_climb:
            row[3] += h
        else:
            known += h / prior.climb_mps

    if s.kind == "takeoff":
        add_takeoff(s.alt_m)
        known += s.hold_s
    elif s.kind == "leg":
        known += s.dist_m / prior.v_eff(s.speed_mps) + s.hold_s
        add_end(s.start)
        add_end(s.end)
    elif s.kind == "takeoff_leg":
        add_takeoff(s.alt_m)
        known += s.dist_m / prior.v_eff(s.speed_mps) + s.hold_s
        add_end("stop")
        add_end(s.end)
    elif s.kind == "land":
        known += s.dist_m / prior.v_eff(s.speed_mps) + prior.descent_time(s.alt_m) + s.hold_s
        row[1] += 1.0
        add_end("stop", 1.0)
    elif s.kind == "rtl":
        rtl_v = prior.rtl_speed_mps
        h = s.alt_m
        known += (
            max(prior.rtl_alt_m - h, 0.0) / prior.climb_mps
            + s.dist_m / prior.v_eff(rtl_v)
            + prior.rtl_loiter_s
            + prior.descent_time(max(h, prior.rtl_alt_m))
            + s.hold_s
        )
        row[2] += 1.0
        jr = _speed_index(P.speeds, rtl_v)
        if jr is not None:
            row[P.ss(jr)] += 1.0
        else:
            known += prior.stop_overhead(rtl_v)
    else:
        return None
    return row, known


def _ridge_lstsq(A: np.ndarray, r: np.ndarray, x0: np.ndarray, fit_climb: bool) -> np.ndarray:
    """Minimise |A x − r|² + RIDGE |x − x0|² (climb's unit is s/m, scaled)."""
    scale = np.ones(len(x0))
    if fit_climb:
        scale[3] = 40.0  # s/m -> s at a typical altitude
    lam = np.sqrt(RIDGE) * np.diag(scale)
    A_aug = np.vstack([A, lam])
    r_aug = np.concatenate([r, lam @ x0])
    x, *_ = np.linalg.lstsq(A_aug, r_aug, rcond=None)
    return x


def _fitted_values(P: _Params, prior: CopterTiming, x: np.ndarray, touched: np.ndarray) -> tuple[dict[str, Any], dict[str, Any]]:
    """The model fields the fit changes (for ``replace(prior, …)``) and the fitted values for the report."""
    fitted: dict[str, Any] = {}
    changes: dict[str, Any] = {}
    for i, name in enumerate(P.names[:3]):
        if touched[i]:
            val = max(0.0, float(x[i]))
            changes[name] = val
            fitted[name] = val
    if P.fit_climb and touched[3] and x[3] > 0:
        changes["climb_mps"] = fitted["climb_mps"] = 1.0 / float(x[3])
    if P.speeds:
        # The prior's grid with a fitted column per flown speed inserted (or replacing one).
        grid = {round(v, 2): (list(prior.turn_column(v)), prior.stop_overhead(v)) for v in prior.turn_speeds_mps}
        for iv, v in enumerate(P.speeds):
            col = [float(x[P.turn(iv, g)]) for g in range(P.n_angles)]
            ss = max(0.0, float(x[P.ss(iv)]))
            grid = {k: val for k, val in grid.items() if abs(k - v) > SPEED_TOL}
            grid[round(v, 2)] = (col, ss)
            fitted[f"a_ss(v={v:g})"] = ss
            fitted[f"a(θ, v={v:g})"] = dict(zip([f"{a:g}" for a in P.angles], col))
        order = sorted(grid)
        changes["turn_speeds_mps"] = tuple(order)
        changes["turn_overhead_s"] = tuple(tuple(grid[v][0][g] for v in order) for g in range(P.n_angles))
        changes["stop_overhead_s"] = tuple(grid[v][1] for v in order)
        changes["turn_scale"] = 1.0
    return changes, fitted


def calibrate_tlog(
    path: str | Path,
    prior: CopterTiming = COPTER,
    default_speed_mps: float = 10.0,
    base: tuple[float, float] | None = None,
) -> CalibrationResult:
    """read_tlog + mission_segments + fit_timing."""
    log = read_tlog(path)
    segs, _ = mission_segments(log, default_speed_mps=default_speed_mps, base=base)
    if not segs:
        raise CalibrationError(
            f"{path}: {len(log.events)} item completion(s) but no two consecutive ones of a take-off, "
            f"waypoint leg or landing: nothing to fit"
        )
    return fit_timing(segs, prior, source=Path(path).name)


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
