"""How long things take: the timing models every duration in uavplan comes from.

A ``TimingModel`` is bound to one UAV's geometry (``bind``) and then answers two questions the
evaluator asks (docs/MODEL.md §2–3):

* ``step_times(paths)``: the duration of every step of every path, shape (P, K-1), for paths
  of shape (P, K) holding local indices (0 = base, 1..m = the UAV's nodes);
* ``base_to_node_s()``: ``t_is0`` of the waiting factor, the model's shortest time from the
  base to each node, shape (m,).

Two families:

* ``PaperTiming`` is the paper's model (distance / speed) with docs/MODEL.md §2's optional realism terms
  (dwell at each visit, take-off and landing at the base), all 0 by default.
* ``CopterTiming`` is the model fitted to a real multirotor mission (docs/TIMING.md,
  Measurements): take-off ``h / climb + const``; each leg ``d / min(v, v_max)`` plus an
  overhead at both ends that depends on the turn angle at that waypoint and on the speed
  (Table 1, interpolated linearly in both), a larger stop–start overhead at the first leg
  after the take-off and at the last waypoint; the landing from the last waypoint (horizontal
  leg, fast descent to ``land_alt_low_m``, then the final rate, + const), or an RTL with its
  own speed, altitude and loiter. Presets: ``"copter"`` (ArduCopter 4.5.6, measured) and
  ``"px4"`` (PX4 1.16 SIH, measured).

Convention (both models): a visit's time is the moment the autopilot reports the waypoint
reached. A waypoint's turn overhead ``a(θ, v)`` is split half to the leg that arrives and half
to the leg that leaves, so the arrival time of waypoint k is the sum of the legs before it
with half of waypoint k's own overhead. Revisit gaps are differences of such times.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Protocol

import numpy as np

from uavplan.errors import ScenarioError
from uavplan.model.airspace import LegGeometry, SegFn, TurnFn
from uavplan.model.wind import CALM, Wind, ground_speed, ground_speed_matrix


class BoundTiming(Protocol):
    """A timing model bound to one scenario's positions, speed and altitude (``TimingModel.bind``)."""

    def step_times(self, paths: np.ndarray) -> np.ndarray:
        """(n, K-1) the duration of every leg of each of the ``n`` paths (n, K)."""
        ...

    def base_to_node_s(self) -> np.ndarray:
        """(m,) the earliest time any path can reach each node after the take-off (t_is0)."""
        ...

    def round_trip_lower_bound_s(self) -> np.ndarray:
        """(m,) the shortest time any loop spends from its last visit of a node to its first visit
        of the next cycle, excluding the swap."""
        ...


class TimingModel(Protocol):
    @property
    def name(self) -> str: ...

    def bind(
        self,
        pos_xy: np.ndarray,
        speed_mps: float,
        altitude_m: float,
        wind: Wind | None = None,
        dwell_s: np.ndarray | None = None,
        stop: np.ndarray | None = None,
        legs: LegGeometry | None = None,
    ) -> BoundTiming: ...

    def describe(self) -> dict[str, Any]: ...

    def leg_functions(self, speed_mps: float, wind: Wind | None = None) -> tuple[TurnFn | None, SegFn | None]: ...


def distance_matrix(pos_xy: np.ndarray) -> np.ndarray:
    """Euclidean distances between all rows of ``pos_xy`` (n, 2) on the local plane."""
    diff = pos_xy[:, None, :] - pos_xy[None, :, :]
    return np.sqrt((diff**2).sum(axis=-1))


# =========================================================================== paper


@dataclass(frozen=True)
class PaperTiming:
    """The paper's model: a leg lasts distance / speed (docs/MODEL.md §2), plus optional fixed terms.

    ``dwell_s`` is spent at each node visit (after the arrival, so it delays the next leg);
    ``takeoff_s`` is added to the first leg and ``landing_s`` to the last; ``t_is0`` is the
    straight flight from the base plus ``takeoff_s``.
    """

    dwell_s: float = 0.0
    takeoff_s: float = 0.0
    landing_s: float = 0.0
    name: str = "paper"

    def __post_init__(self) -> None:
        for f in ("dwell_s", "takeoff_s", "landing_s"):
            v = getattr(self, f)
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"timing: {f} must be a finite number >= 0, got {v}")

    def bind(
        self,
        pos_xy: np.ndarray,
        speed_mps: float,
        altitude_m: float = 0.0,
        wind: Wind | None = None,
        dwell_s: np.ndarray | None = None,
        stop: np.ndarray | None = None,
        legs: LegGeometry | None = None,
    ) -> "_BoundPaper":
        """``wind`` (docs/TIMING.md, Wind): the speed is flown as an airspeed, legs take d / ground speed.
        ``dwell_s``: each row's dwell (row 0, the base, 0), replacing ``self.dwell_s`` (per-site dwell, issue 26);
        ``stop`` is ignored (the paper's model has no turns). ``legs`` (issue 25): the legs as flown around the
        scenario's zones (their lengths, and in a wind their segments' times), from ``leg_functions``."""
        return _BoundPaper(self, np.asarray(pos_xy, dtype=float), float(speed_mps), wind or CALM, dwell_s, legs)

    def leg_functions(self, speed_mps: float, wind: Wind | None = None) -> tuple[TurnFn | None, SegFn | None]:
        """How a leg around the zones is timed (``airspace.route_legs``): no turn overhead at its corners (the
        paper's model has none), and in a wind each segment at the ground speed its airspeed gives."""
        w = wind or CALM
        if w.calm:
            return None, None
        v = float(speed_mps)

        def seg(vec: np.ndarray) -> np.ndarray:
            d = np.sqrt((np.asarray(vec) ** 2).sum(axis=-1))
            u = np.where(d[..., None] > 0, vec / np.where(d > 0, d, 1.0)[..., None], 0.0)
            return d / ground_speed(u, v, v, w, hold="air")

        return None, seg

    def describe(self) -> dict[str, Any]:
        d = asdict(self)
        d["model"] = d.pop("name")
        return d


class _BoundPaper:
    def __init__(
        self,
        model: PaperTiming,
        pos_xy: np.ndarray,
        speed_mps: float,
        wind: Wind = CALM,
        dwell_s: np.ndarray | None = None,
        legs: LegGeometry | None = None,
    ) -> None:
        self.model = model
        self.wind = wind
        self.legs = legs
        if legs is None:
            self.dist = distance_matrix(pos_xy)
            self.ground_speed_mps = None if wind.calm else ground_speed_matrix(pos_xy, speed_mps, speed_mps, wind, hold="air")
            self.leg_s = self.dist / (speed_mps if self.ground_speed_mps is None else self.ground_speed_mps)
        else:
            _check_legs(legs, len(pos_xy))
            self.dist = legs.length
            if wind.calm:
                self.ground_speed_mps = None
                self.leg_s = legs.length / speed_mps
            else:
                if legs.air_s is None:
                    raise ValueError("timing: legs around zones in a wind need their segment times (route_legs seg_s)")
                self.leg_s = legs.air_s.copy()
                with np.errstate(invalid="ignore", divide="ignore"):
                    self.ground_speed_mps = np.where(self.leg_s > 0, legs.length / self.leg_s, speed_mps)
        self._leg_flat = self.leg_s.ravel()
        # Departing a node costs the dwell there; departing the base costs nothing extra.
        self._depart_extra = np.full(len(pos_xy), model.dwell_s)
        if dwell_s is not None:
            self._depart_extra = _dwell_rows(dwell_s, len(pos_xy))
        self._depart_extra[0] = 0.0
        self._any_dwell = bool(np.any(self._depart_extra))

    def step_times(self, paths: np.ndarray) -> np.ndarray:
        a = paths[:, :-1]
        b = paths[:, 1:]
        dt = self._leg_flat[a * len(self.leg_s) + b]  # leg_s[a, b], as one flat gather (twice as fast)
        m = self.model
        if self._any_dwell:
            dt = dt + self._depart_extra[a]
        if m.takeoff_s:
            dt[:, 0] += m.takeoff_s
        if m.landing_s:
            dt[:, -1] += m.landing_s
        return dt

    def base_to_node_s(self) -> np.ndarray:
        return self.leg_s[0, 1:] + self.model.takeoff_s

    def round_trip_lower_bound_s(self) -> np.ndarray:
        """(m,) the shortest time any loop spends from its last visit of a node to its first
        (excluding the swap): out and back, here exactly ``step_times([0, j, 0]).sum()``."""
        m = self.model
        return self.leg_s[0, 1:] + self.leg_s[1:, 0] + m.takeoff_s + m.landing_s + self._depart_extra[1:]


# =========================================================================== copter

# docs/TIMING.md, Measurements, Table 1: a(θ, v) = leg time − d/v_eff (s) for legs with turn θ at both
# ends; rows θ = 0, 45, 90, 135, 180°, columns v = 5, 8, 10, 12 m/s. The v = 12 column is the
# one measured against d / 10.33 (the speed the quad actually cruises at with 12 commanded).
ARDUCOPTER_TURN_ANGLES_DEG = (0.0, 45.0, 90.0, 135.0, 180.0)
ARDUCOPTER_TURN_SPEEDS_MPS = (5.0, 8.0, 10.0, 12.0)
ARDUCOPTER_TURN_OVERHEAD_S = (
    (0.00, 0.00, 0.36, 0.43),
    (-0.20, 0.70, 1.65, 1.99),
    (0.47, 1.78, 2.72, 3.01),
    (1.06, 2.42, 3.38, 3.55),
    (1.52, 2.95, 3.93, 4.02),
)
# Table 1, last row: a_ss, a leg stopped at both ends (lead-in from hover + lead-out to a stop).
ARDUCOPTER_STOP_OVERHEAD_S = (5.14, 6.49, 7.34, 7.73)

# PX4 v1.16.0 SIH SITL, default parameters, flight-measured (docs/TIMING.md, "PX4"): 7 recorded
# flights, tests/data/flights/px4/*.tlog, fitted by `uavplan calibrate --fit-split`
# (tests/test_calibrate_px4.py reproduces these numbers from the logs). Same grid as
# ArduCopter's; the v = 12 column is 12 m/s commanded, which SIH flies at 10 m/s (max_speed_mps).
PX4_TURN_OVERHEAD_S = (
    (0.58, 0.92, 0.75, 0.72),
    (1.93, 3.10, 4.03, 4.27),
    (4.77, 6.28, 6.82, 5.67),
    (6.40, 8.38, 9.74, 7.95),
    (5.40, 8.30, 9.99, 8.26),
)
PX4_STOP_OVERHEAD_S = (2.72, 4.71, 5.97, 3.28)

# (P·K lookups of a (m+1)³ table are the fastest way to get the turn overhead; beyond this many
# entries the overhead is computed from the positions instead, with the same result.)
TURN_TABLE_MAX_ENTRIES = 300_000


def _tuple2(rows) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(x) for x in r) for r in rows)


@dataclass(frozen=True)
class CopterTiming:
    """A multirotor flying a waypoint mission (docs/TIMING.md). Defaults: ArduCopter, measured.

    Durations of one path 0, x_2 … x_{K-1}, 0 at cruise speed v and altitude h:

    * step 1: ``takeoff(h) + d/v_eff + a_ss(v)/2 + c(θ_2)``;
    * inner steps: ``d/v_eff + c(θ_start) + c(θ_end)`` with ``c = turn_scale · a(θ, v) / 2``;
    * the step into the last waypoint ends with ``a_ss(v)/2`` (the vehicle stops there before
      LAND/RTL);
    * the last step: ``land(h, d, v)`` or ``rtl(h, d)``.

    ``v_eff = min(v, max_speed_mps)``. ``a`` and ``a_ss`` interpolate linearly in θ and in v
    over the grid; outside the speed grid the nearest column holds. ``dwell_s`` is spent at
    each visit, after its arrival. With ``turn_split`` f ≠ 0.5 a waypoint's a(θ) is split f to
    the arriving leg and 1 − f to the leaving one instead of half and half. With
    ``swap_climb_mps`` > 0 (PX4) step 1 is the after-swap climb-and-fly leg
    ``ground_land_s + max(h / swap_climb_mps, d / v_eff) + swap_takeoff_const_s + f · a(θ_2)``
    (``first_leg_time``).
    """

    name: str = "copter"
    source: str = "ArduCopter 4.5.6 SITL, default parameters, flight-measured (docs/TIMING.md, Measurements)"
    flight_measured: bool = True
    climb_mps: float = 2.5  # WPNAV_SPEED_UP
    takeoff_const_s: float = 3.95
    descent_mps: float = 1.5  # WPNAV_SPEED_DN (= LAND_SPEED_HIGH 0)
    land_speed_mps: float = 0.5  # LAND_SPEED
    land_alt_low_m: float = 10.0  # LAND_ALT_LOW
    land_ramp_m: float = 0.0  # PX4: MPC_LAND_ALT1 − MPC_LAND_ALT2, speed ramps over it
    land_const_s: float = 4.3
    max_speed_mps: float = 10.33  # ANGLE_MAX 30° caps the cruise speed
    return_mode: str = "land"  # "land" | "rtl" (TOML key: return)
    rtl_speed_mps: float = 10.0  # RTL_SPEED 0 = WPNAV_SPEED
    rtl_loiter_s: float = 5.0  # RTL_LOIT_TIME
    rtl_alt_m: float = 15.0  # RTL_ALT
    rtl_const_s: float = 4.0
    dwell_s: float = 0.0
    # A site held by its own dwell (issue 26) is left this much later than arrival + dwell: PX4 1.16 SIH flew each
    # leg after a 10 s hold 0.2-0.8 s slower than the stop overheads give (6 legs, mean 0.51 s; docs/TIMING.md,
    # "Holds at a site"); ArduCopter none (−0.2 … −0.5 % over its 2-cycle flights). Recorded in a plan only when it
    # differs from the preset's, so plans stay as they were.
    hold_settle_s: float = 0.0
    # PX4 continuous missions: the second NAV_LAND after the swap's NAV_DELAY (already on the
    # ground), counted in the after-swap first step (docs/TIMING.md, "PX4"). ArduCopter: none.
    ground_land_s: float = 0.0
    # PX4: after the swap it climbs and flies to the first waypoint at once (no take-off item):
    # that step takes ground_land_s + max(h / swap_climb_mps, d / v_eff) + swap_takeoff_const_s
    # + c(θ) instead of takeoff(h) + d/v_eff + a_ss/2 + c(θ). 0 = off (ArduCopter: TAKEOFF item).
    swap_climb_mps: float = 0.0
    swap_takeoff_const_s: float = 0.0
    turn_scale: float = 1.0
    # The share of a waypoint's turn overhead a(θ, v) that falls before the autopilot reports it
    # reached (the arriving leg); the leaving leg gets the rest. ArduCopter: half (0.5); PX4
    # reports a waypoint early in the turn (measured 0.15). Visit times hold this share.
    turn_split: float = 0.5
    turn_angles_deg: tuple[float, ...] = ARDUCOPTER_TURN_ANGLES_DEG
    turn_speeds_mps: tuple[float, ...] = ARDUCOPTER_TURN_SPEEDS_MPS
    turn_overhead_s: tuple[tuple[float, ...], ...] = ARDUCOPTER_TURN_OVERHEAD_S
    stop_overhead_s: tuple[float, ...] = ARDUCOPTER_STOP_OVERHEAD_S
    # In a wind (docs/TIMING.md, Wind): the highest airspeed with the airflow φ off the nose is
    # max_speed_mps · (1 + k sin²2φ); k measured on ArduCopter SITL's quad, 0 = the same all round.
    wind_oblique_gain: float = 0.12
    # A battery swap that power-cycles the vehicle (``uavplan patrol``): from the new battery to the next take-off,
    # the reboot, its pre-arm checks and the patrol's commands. Added to every swap Δ the model times
    # (``Scenario.swap_total_s``). Measured on SITL (docs/PATROL.md): ArduCopter 4.5.6 42-52 s from a restart to
    # an accepted arm, PX4 1.16 SIH about 4 s. 0 = a swap that does not reboot it (a hot swap, a dock).
    restart_s: float = 0.0

    def __post_init__(self) -> None:
        for f in ("turn_angles_deg", "turn_speeds_mps", "stop_overhead_s"):
            object.__setattr__(self, f, tuple(float(x) for x in getattr(self, f)))
        object.__setattr__(self, "turn_overhead_s", _tuple2(self.turn_overhead_s))
        for f in ("climb_mps", "descent_mps", "land_speed_mps", "max_speed_mps", "rtl_speed_mps"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{f} must be a finite number > 0, got {v}")
        for f in (
            "takeoff_const_s",
            "land_const_s",
            "land_alt_low_m",
            "land_ramp_m",
            "rtl_loiter_s",
            "rtl_alt_m",
            "rtl_const_s",
            "dwell_s",
            "hold_settle_s",
            "ground_land_s",
            "swap_climb_mps",
            "swap_takeoff_const_s",
            "turn_scale",
            "restart_s",
        ):
            v = getattr(self, f)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{f} must be a finite number >= 0, got {v}")
        if not (math.isfinite(self.wind_oblique_gain) and 0 <= self.wind_oblique_gain <= 1):
            raise ValueError(f"wind_oblique_gain must be a number in [0, 1], got {self.wind_oblique_gain}")
        if not (math.isfinite(self.turn_split) and 0.0 <= self.turn_split <= 1.0):
            raise ValueError(f"turn_split must be between 0 and 1, got {self.turn_split}")
        if self.land_ramp_m > self.land_alt_low_m:
            raise ValueError(f"land_ramp_m ({self.land_ramp_m:g}) must not exceed land_alt_low_m ({self.land_alt_low_m:g})")
        if self.return_mode not in ("land", "rtl"):
            raise ValueError(f"return must be 'land' or 'rtl', got {self.return_mode!r}")
        ang, spd = self.turn_angles_deg, self.turn_speeds_mps
        if len(ang) < 2 or ang[0] != 0.0 or ang[-1] != 180.0 or any(b <= a for a, b in zip(ang, ang[1:])):
            raise ValueError(f"turn_angles_deg must increase strictly from 0 to 180, got {list(ang)}")
        if not spd or any(not (math.isfinite(s) and s > 0) for s in spd) or any(b <= a for a, b in zip(spd, spd[1:])):
            raise ValueError(f"turn_speeds_mps must be positive and strictly increasing, got {list(spd)}")
        tab = self.turn_overhead_s
        if len(tab) != len(ang) or any(len(r) != len(spd) for r in tab):
            raise ValueError(
                f"turn_overhead_s must have one row per turn angle ({len(ang)}) and one column per speed "
                f"({len(spd)}), got {len(tab)} row(s) of {sorted({len(r) for r in tab})} column(s)"
            )
        if len(self.stop_overhead_s) != len(spd):
            raise ValueError(
                f"stop_overhead_s must have one value per speed in turn_speeds_mps ({len(spd)}), got {len(self.stop_overhead_s)}"
            )
        for r in tab:
            for x in r:
                if not math.isfinite(x):
                    raise ValueError(f"turn_overhead_s values must be finite, got {x}")
        for x in self.stop_overhead_s:
            if not (math.isfinite(x) and x >= 0):
                raise ValueError(f"stop_overhead_s values must be finite and >= 0, got {x}")

    # ---- the model's pieces, for one speed / altitude (also used by calibrate)

    def v_eff(self, speed_mps: float) -> float:
        """The speed the vehicle cruises at when ``speed_mps`` is commanded."""
        return min(float(speed_mps), self.max_speed_mps)

    def turn_column(self, speed_mps: float) -> np.ndarray:
        """``a(θ_g, v)`` at every grid angle for one speed (linear in v, nearest column outside)."""
        tab = np.asarray(self.turn_overhead_s)
        spd = np.asarray(self.turn_speeds_mps)
        return np.array([np.interp(speed_mps, spd, row) for row in tab]) * self.turn_scale

    def turn_overhead(self, theta_deg, speed_mps: float) -> np.ndarray:
        """``a(θ, v)`` (s) for turn angles in degrees (0 = straight on, 180 = reversal)."""
        return np.interp(theta_deg, self.turn_angles_deg, self.turn_column(speed_mps))

    def stop_overhead(self, speed_mps: float) -> float:
        """``a_ss(v)``: the overhead of a leg that starts from and ends in a hover."""
        return float(np.interp(speed_mps, self.turn_speeds_mps, self.stop_overhead_s))

    def takeoff_time(self, altitude_m: float) -> float:
        """From the ground to ``altitude_m`` (TAKEOFF started -> reached)."""
        return altitude_m / self.climb_mps + self.takeoff_const_s

    def first_leg_time(self, altitude_m: float, dist_m: float, speed_mps: float) -> float:
        """From the ground at the base to the first waypoint, without that waypoint's own overhead:
        the after-swap leg (PX4, ``swap_climb_mps`` > 0) or ``takeoff(h) + d/v_eff + a_ss/2``."""
        if self.swap_climb_mps > 0:
            climb = float(altitude_m) / self.swap_climb_mps
            return self.ground_land_s + max(climb, dist_m / self.v_eff(speed_mps)) + self.swap_takeoff_const_s
        return (
            self.ground_land_s
            + self.takeoff_time(altitude_m)
            + dist_m / self.v_eff(speed_mps)
            + self.stop_overhead(speed_mps) / 2
        )

    def descent_time(self, altitude_m: float) -> float:
        """Vertical descent from ``altitude_m`` to the ground: fast to land_alt_low_m, then slow."""
        h = max(float(altitude_m), 0.0)
        low, ramp = self.land_alt_low_m, self.land_ramp_m
        fast, slow = self.descent_mps, self.land_speed_mps
        t = max(h - low, 0.0) / fast
        # Between low and low − ramp the rate falls linearly with altitude from fast to slow:
        # ∫ dz / v(z) = ramp / (fast − slow) · ln(fast / slow) over the whole band.
        top = min(h, low)
        bottom = max(low - ramp, 0.0)
        if ramp > 0 and top > bottom:
            k = (fast - slow) / ramp  # dv/dz
            v_top = slow + k * (top - bottom)
            t += math.log(v_top / slow) / k if k != 0 else (top - bottom) / slow
        t += min(h, bottom) / slow
        return t

    def land_time(self, altitude_m: float, dist_m: float, speed_mps: float) -> float:
        """docs/TIMING.md (Measurements) ``land(h, d, v)``: last waypoint reached -> LAND complete."""
        return dist_m / self.v_eff(speed_mps) + self.stop_overhead(speed_mps) + self.descent_time(altitude_m) + self.land_const_s

    def rtl_time(self, altitude_m: float, dist_m: float) -> float:
        """docs/TIMING.md (Measurements) ``rtl(h, d)``: last waypoint reached -> RTL complete (own speed, loiter)."""
        h = float(altitude_m)
        climb = max(self.rtl_alt_m - h, 0.0) / self.climb_mps
        v = self.rtl_speed_mps
        return (
            climb
            + dist_m / self.v_eff(v)
            + self.stop_overhead(v)
            + self.rtl_loiter_s
            + self.descent_time(max(h, self.rtl_alt_m))
            + self.rtl_const_s
        )

    def return_time(self, altitude_m: float, dist_m: float, speed_mps: float) -> float:
        """Landing from the last waypoint, by the model's return mode."""
        if self.return_mode == "rtl":
            return self.rtl_time(altitude_m, dist_m)
        return self.land_time(altitude_m, dist_m, speed_mps)

    # ---- protocol

    def bind(
        self,
        pos_xy: np.ndarray,
        speed_mps: float,
        altitude_m: float = 40.0,
        wind: Wind | None = None,
        dwell_s: np.ndarray | None = None,
        stop: np.ndarray | None = None,
        legs: LegGeometry | None = None,
    ) -> "_BoundCopter":
        """``wind`` (docs/TIMING.md, Wind): horizontal legs at the ground speed the vehicle holds in it.

        ``dwell_s`` (issue 26): each row's time after its arrival (row 0, the pad, 0), replacing
        ``self.dwell_s``; ``stop``: the rows where the vehicle holds, whose turn overhead on arriving and on
        leaving is ``a_ss(v)/2`` each (default: the rows with a dwell > 0). ``legs`` (issue 25): the legs as
        flown around the scenario's zones, from ``airspace.route_legs`` with ``leg_functions`` (docs/MODEL.md §12):
        a leg's length is its path's, each of its corners adds its full turn overhead, and a site's turn is
        between the course the leg arrives on and the one the next leaves on."""
        return _BoundCopter(
            self, np.asarray(pos_xy, dtype=float), float(speed_mps), float(altitude_m), wind or CALM, dwell_s, stop, legs
        )

    def leg_functions(self, speed_mps: float, wind: Wind | None = None) -> tuple[TurnFn | None, SegFn | None]:
        """How a leg around the zones is timed (``airspace.route_legs``): each corner is a waypoint flown through,
        its full turn overhead ``a(θ, v)``; in a wind each segment at the ground speed the vehicle holds on it."""
        w = wind or CALM
        v = float(speed_mps)

        def turn(theta: np.ndarray) -> np.ndarray:
            return np.asarray(self.turn_overhead(theta, v), dtype=float)

        if w.calm:
            return turn, None
        vmax, k = self.max_speed_mps, self.wind_oblique_gain

        def seg(vec: np.ndarray) -> np.ndarray:
            d = np.sqrt((np.asarray(vec) ** 2).sum(axis=-1))
            u = np.where(d[..., None] > 0, vec / np.where(d > 0, d, 1.0)[..., None], 0.0)
            return d / ground_speed(u, v, vmax, w, hold="ground", oblique_gain=k)

        return turn, seg

    def describe(self) -> dict[str, Any]:
        d: dict[str, Any] = {"model": self.name}
        preset = PRESETS.get(self.name)
        for f in fields(self):
            if f.name == "name":
                continue
            if (
                f.name in ("wind_oblique_gain", "hold_settle_s")
                and preset is not None
                and getattr(self, f.name) == getattr(preset, f.name)
            ):
                continue  # recorded only when it differs from the preset's (plans without it stay as they were)
            if f.name == "hold_settle_s" and preset is None and not self.hold_settle_s:
                continue
            if f.name == "restart_s" and not self.restart_s:
                continue  # recorded only when given (plans without it stay as they were)
            v = getattr(self, f.name)
            key = "return" if f.name == "return_mode" else f.name
            d[key] = [list(r) for r in v] if f.name == "turn_overhead_s" else (list(v) if isinstance(v, tuple) else v)
        return d


def turn_angles_deg(pos_xy: np.ndarray, prev: np.ndarray, cur: np.ndarray, nxt: np.ndarray) -> np.ndarray:
    """Heading change (degrees, 0 = straight on, 180 = reversal) at ``cur`` between prev and nxt.

    Index arrays of any equal shape into ``pos_xy``. A zero-length leg counts as straight on.
    """
    pos = np.asarray(pos_xy, dtype=float)
    u = pos[cur] - pos[prev]
    w = pos[nxt] - pos[cur]
    nu = np.sqrt((u**2).sum(axis=-1))
    nw = np.sqrt((w**2).sum(axis=-1))
    ok = (nu > 0) & (nw > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.where(ok, (u * w).sum(axis=-1) / np.where(ok, nu * nw, 1.0), 1.0)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


class _BoundCopter:
    """A ``CopterTiming`` for one geometry, speed and altitude: lookup tables, then gathers."""

    def __init__(
        self,
        model: CopterTiming,
        pos_xy: np.ndarray,
        speed_mps: float,
        altitude_m: float,
        wind: Wind = CALM,
        dwell_s: np.ndarray | None = None,
        stop: np.ndarray | None = None,
        legs: LegGeometry | None = None,
    ) -> None:
        self.model = model
        self.pos_xy = pos_xy
        self.speed_mps = speed_mps
        self.altitude_m = altitude_m
        self.wind = wind
        self.legs = legs
        n = len(pos_xy)
        if legs is not None:
            _check_legs(legs, n)
            if not wind.calm and legs.air_s is None:
                raise ValueError("timing: legs around zones in a wind need their segment times (route_legs seg_s)")
        dist = distance_matrix(pos_xy) if legs is None else legs.length
        self.dist = dist
        self.leg_s = dist / model.v_eff(speed_mps)
        self.ground_speed_mps: np.ndarray | None = None  # per-leg ground speeds, set only in a wind
        # In a wind (_apply_wind): RTL's ground speed home, and the bound speeds round_trip_lower_bound_s uses.
        self._rtl_ground_mps: np.ndarray | None = None
        self._fast_ground_mps: np.ndarray | None = None
        self._fast_rtl_ground_mps: np.ndarray | None = None
        self.half_stop_s = model.stop_overhead(speed_mps) / 2.0
        self._angles = np.asarray(model.turn_angles_deg)
        self._half_col = model.turn_column(speed_mps) / 2.0
        self.takeoff_s = model.takeoff_time(altitude_m)
        # From the ground at the base to each node (without the node's overhead): the first step.
        self.first_s = np.array([model.first_leg_time(altitude_m, float(dist[0, j]), speed_mps) for j in range(n)])
        # Landing (or RTL) from each possible last waypoint; includes that waypoint's departure.
        self.return_s = np.array([model.return_time(altitude_m, float(dist[j, 0]), speed_mps) for j in range(n)])
        if not wind.calm:
            _apply_wind(self, model, wind)
        # Legs home around a zone (issue 25): the last site is flown through (a turn, not a stop), the vehicle stops
        # at the leg's last corner and lands from there. None: every leg home is straight.
        self._home_detour: np.ndarray | None = None
        if legs is not None and legs.detour.any():
            # A leg around a zone: its corners' turns, on the leg and on the take-off's first leg.
            self.leg_s = self.leg_s + legs.corner_s
            out = legs.detour[0].copy()
            out[0] = False
            if out.any():
                # The take-off (or PX4's after-swap climb) flies to the leg's first corner, then on through the rest.
                head = legs.first_len[0]
                if wind.calm or legs.first_air is None or legs.air_s is None:
                    rest = (dist[0] - head) / model.v_eff(speed_mps)
                    start = np.array([model.first_leg_time(altitude_m, float(d), speed_mps) for d in head])
                else:
                    rest = legs.air_s[0] - legs.first_air[0]
                    start = _first_steps(self, legs.first_air[0])
                self.first_s = np.where(out, start + rest + legs.corner_s[0], self.first_s)
            home = legs.detour[:, 0].copy()
            home[0] = False
            if home.any():
                self._home_detour = home
                tail = legs.last_len[:, 0]
                if wind.calm or legs.last_air is None or legs.air_s is None:
                    to_corner = (dist[:, 0] - tail) / model.v_eff(speed_mps)
                else:
                    to_corner = legs.air_s[:, 0] - legs.last_air[:, 0]
                back = np.array([model.return_time(altitude_m, float(d), speed_mps) for d in tail])
                if not wind.calm and model.return_mode == "land" and legs.last_air is not None:
                    back = back + legs.last_air[:, 0] - tail / model.v_eff(speed_mps)
                via = to_corner + legs.corner_s[:, 0] - legs.last_turn_s[:, 0] + self.half_stop_s + back
                self.return_s = np.where(home, via, self.return_s)
        # Per-row dwell and stops (issue 26); None = every node dwells model.dwell_s with no stop (as before).
        self.dwell: np.ndarray | None = None
        self.stop: np.ndarray | None = None
        if dwell_s is not None:
            self.dwell = _dwell_rows(dwell_s, n)
            self.dwell[0] = 0.0
            st = self.dwell > 0 if stop is None else np.asarray(stop, dtype=bool).reshape(-1).copy()
            if st.shape != (n,):
                raise ValueError(f"timing: stop must have one flag per row ({n}), got {st.shape}")
            st[0] = False
            self.stop = st if st.any() else None
            if self.stop is not None and model.hold_settle_s:
                self.dwell = self.dwell + np.where(self.stop, model.hold_settle_s, 0.0)
        self._c3 = None
        if n**3 <= TURN_TABLE_MAX_ENTRIES:
            # cos θ[i, j, k] = u(i→j) · u(j→k) for unit vectors u; a zero-length leg is straight on. Around zones
            # the course arriving at j (from the leg's last corner) and the one leaving it (to the next's first).
            if legs is None:
                diff = pos_xy[None, :, :] - pos_xy[:, None, :]  # [i, j] = pos[j] − pos[i]
                with np.errstate(invalid="ignore", divide="ignore"):
                    unit = np.where(dist[..., None] > 0, diff / dist[..., None], 0.0)
                cos = np.einsum("ijd,jkd->ijk", unit, unit)
            else:
                cos = np.einsum("ijd,jkd->ijk", legs.arr, legs.dep)
            zero = (dist[:, :, None] == 0) | (dist[None, :, :] == 0)
            cos[zero] = 1.0
            self._c3 = self._half_turn(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))

    def _half_turn(self, theta_deg: np.ndarray) -> np.ndarray:
        return np.interp(theta_deg, self._angles, self._half_col)

    def half_turn_s(self, prev: np.ndarray, cur: np.ndarray, nxt: np.ndarray) -> np.ndarray:
        """``c(θ, v) = a(θ, v)/2`` at waypoint ``cur`` flown from ``prev`` towards ``nxt``."""
        if self._c3 is not None:
            return self._c3[prev, cur, nxt]
        if self.legs is not None:
            u, w = self.legs.arr[prev, cur], self.legs.dep[cur, nxt]
            ok = ((u**2).sum(axis=-1) > 0) & ((w**2).sum(axis=-1) > 0)
            cos = np.where(ok, (u * w).sum(axis=-1), 1.0)
            return self._half_turn(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
        return self._half_turn(turn_angles_deg(self.pos_xy, prev, cur, nxt))

    def step_times(self, paths: np.ndarray) -> np.ndarray:
        paths = np.asarray(paths)
        dt = self.leg_s[paths[:, :-1], paths[:, 1:]]  # (P, K-1), plain d / v_eff
        m = self.model
        # Overhead at every interior waypoint (P, K-2); the last one is a stop before LAND/RTL.
        ov = self.half_turn_s(paths[:, :-2], paths[:, 1:-1], paths[:, 2:])
        if m.turn_split != 0.5:  # (at 0.5 both shares are ov itself, bit for bit)
            arrive, leave = ov * (2.0 * m.turn_split), ov * (2.0 * (1.0 - m.turn_split))
        else:
            arrive, leave = ov, ov
        if self.stop is not None:  # a held site is a stop: a_ss/2 on arriving and on leaving, whatever the turn
            held = self.stop[paths[:, 1:-1]]
            arrive = np.where(held, self.half_stop_s, arrive)
            leave = np.where(held, self.half_stop_s, leave)
        last = paths[:, -2]
        home_turn = None
        if self._home_detour is not None and self._home_detour[last].any():
            # The way home turns at a zone's corner: the last site is a turn towards it (a stop if held there).
            via = self._home_detour[last]
            h = self.half_turn_s(paths[:, -3], last, np.zeros_like(last))
            h_in, h_out = (h, h) if m.turn_split == 0.5 else (h * (2.0 * m.turn_split), h * (2.0 * (1.0 - m.turn_split)))
            if self.stop is not None:
                held = self.stop[last]
                h_in = np.where(held, self.half_stop_s, h_in)
                h_out = np.where(held, self.half_stop_s, h_out)
            arrive[:, -1] = np.where(via, h_in, self.half_stop_s)
            home_turn = np.where(via, h_out, 0.0)
        else:
            arrive[:, -1] = self.half_stop_s
        dt[:, :-1] += arrive  # turn_split of a(θ) to the arriving leg (half of a_ss at the last waypoint)
        dt[:, 1:-1] += leave[:, :-1]  # the rest to the leaving leg (the last one's is in return_s)
        dt[:, 0] = self.first_s[paths[:, 1]] + arrive[:, 0]  # take-off (or PX4's after-swap climb) to x_2
        dt[:, -1] = self.return_s[last] if home_turn is None else self.return_s[last] + home_turn
        if self.dwell is not None:
            dt[:, 1:] += self.dwell[paths[:, 1:-1]]
        elif m.dwell_s:
            dt[:, 1:] += m.dwell_s
        return dt

    def base_to_node_s(self) -> np.ndarray:
        # Take-off, start from hover, straight flight, and the smallest overhead any turn at the
        # node adds to its arrival: no path reaches the node sooner.
        first = self.first_s[1:] + 2.0 * self.model.turn_split * float(self._half_col.min())
        if self.stop is not None:  # a held site is reached with a stop, whatever the turn
            first = np.where(self.stop[1:], self.first_s[1:] + self.half_stop_s, first)
        return first

    def round_trip_lower_bound_s(self) -> np.ndarray:
        """(m,) the shortest time any loop spends from its last visit of a node to its first
        visit of the next cycle, excluding the swap (the bound behind "can never be served").

        ``step_times([0, j, 0]).sum()`` also charges a stop on arrival at j; a longer loop may
        reach j first with a turn instead. The bound is the first arrival ``base_to_node_s``
        (smallest turn overhead) plus the landing from j as the last waypoint, which every
        other continuation exceeds (it adds a stop at its own last waypoint). Corner-cutting
        gains at other waypoints (Table 1: at most 0.2 s, at 45° and 5 m/s) are ignored. An RTL
        slower than the cruise could be shortened by flying on towards the base first, so its
        horizontal part is counted at the faster of the two speeds.

        In a wind the airspeed limit depends on the airflow's angle off the nose
        (``wind_oblique_gain``), so a zig-zag through other nodes can beat a straight leg into
        the wind; the bound's horizontal legs out and home fly at the isotropic triangle with
        the largest airspeed, ``max_speed_mps · (1 + k)``, which no path beats.
        """
        back = self.return_s[1:]
        first = self.base_to_node_s()
        m = self.model
        d = self.dist[1:, 0]
        if not self.wind.calm:
            assert self._fast_ground_mps is not None  # set by _apply_wind whenever there is a wind
            fast_first = _first_steps(self, self.dist[0, 1:] / self._fast_ground_mps[0, 1:])
            first = first - self.first_s[1:] + fast_first
            if m.return_mode == "land":
                back = back - self.leg_s[1:, 0] + d / self._fast_ground_mps[1:, 0]
        if m.return_mode == "rtl":
            v_rtl, v_fast = self._return_ground_speeds()
            back = back - d / v_rtl + d / v_fast
        dwell = m.dwell_s if self.dwell is None else self.dwell[1:]
        return first + dwell + back

    def _return_ground_speeds(self) -> tuple[np.ndarray, np.ndarray]:
        """(m,) ground speeds of the flight home from each node: at RTL's speed, and the faster of that
        and the cruise (the lower bound's "fly on towards the base first")."""
        m = self.model
        if self.wind.calm:
            v_rtl = np.full(len(self.pos_xy) - 1, m.v_eff(m.rtl_speed_mps))
            v_fast = np.maximum(v_rtl, m.v_eff(self.speed_mps))
        else:
            assert (
                self._rtl_ground_mps is not None and self._fast_rtl_ground_mps is not None and self._fast_ground_mps is not None
            )
            v_rtl = self._rtl_ground_mps[1:]
            v_fast = np.maximum(self._fast_rtl_ground_mps[1:], self._fast_ground_mps[1:, 0])
        return v_rtl, v_fast


def _check_legs(legs: LegGeometry, n: int) -> None:
    if legs.length.shape != (n, n):
        raise ValueError(f"timing: legs must be for the {n} rows bound, got {legs.length.shape}")
    if not np.all(np.isfinite(legs.length)):
        raise ValueError("timing: a leg has no path around the zones (infinite length)")


def _dwell_rows(dwell_s, n: int) -> np.ndarray:
    """A per-row dwell array (n,), finite and >= 0 (``bind(dwell_s=…)``)."""
    d = np.asarray(dwell_s, dtype=float).reshape(-1).copy()
    if d.shape != (n,):
        raise ValueError(f"timing: dwell_s must have one value per row ({n}), got {d.shape}")
    if not np.all(np.isfinite(d) & (d >= 0)):
        raise ValueError(f"timing: dwell_s must be finite numbers >= 0, got {d.tolist()}")
    return d


def _first_steps(b: "_BoundCopter", leg_s: np.ndarray) -> np.ndarray:
    """``first_leg_time`` over horizontal legs of ``leg_s`` seconds (a wind's ground speeds) instead of ``d / v_eff``."""
    m = b.model
    if m.swap_climb_mps > 0:
        return m.ground_land_s + np.maximum(float(b.altitude_m) / m.swap_climb_mps, leg_s) + m.swap_takeoff_const_s
    return m.ground_land_s + b.takeoff_s + leg_s + b.half_stop_s


def _apply_wind(b: "_BoundCopter", model: CopterTiming, wind: Wind) -> None:
    """Wind on a bound copter model (docs/TIMING.md, Wind): every horizontal leg at its ground speed.

    The cruise legs ``d / v_eff`` become ``d / g(i→j)`` with ``g = min(v_eff, w_a + sqrt(v_air² −
    w_c²))``, ``v_air = max_speed_mps`` (the autopilot holds the commanded ground speed while its tilt
    limit allows); the horizontal part of the landing leg (or the RTL's, at RTL's own speed) likewise.
    Turn and stop overheads, take-off, descent and the constants stay as in still air (measured in
    SITL: docs/TIMING.md, Wind).
    """
    k = model.wind_oblique_gain
    g = ground_speed_matrix(b.pos_xy, b.speed_mps, model.max_speed_mps, wind, hold="ground", oblique_gain=k)
    detour = None
    if b.legs is not None and b.legs.detour.any():
        # Around a zone: the leg's flight time over its segments, each at its own ground speed (route_legs seg_s).
        assert b.legs.air_s is not None
        detour = b.legs.detour
        with np.errstate(invalid="ignore", divide="ignore"):
            g = np.where(detour, b.dist / np.where(b.legs.air_s > 0, b.legs.air_s, 1.0), g)
    b.ground_speed_mps = g
    b.leg_s = b.dist / g
    b.first_s = np.concatenate(([b.first_s[0]], _first_steps(b, b.leg_s[0, 1:])))
    home = b.dist[:, 0]
    b._rtl_ground_mps = ground_speed_matrix(b.pos_xy, model.rtl_speed_mps, model.max_speed_mps, wind, "ground", k)[:, 0]
    # For round_trip_lower_bound_s: no path, however it zig-zags, beats the largest airspeed all round.
    fast_air = model.max_speed_mps * (1.0 + k)
    b._fast_ground_mps = ground_speed_matrix(b.pos_xy, b.speed_mps, fast_air, wind, "ground")
    b._fast_ground_mps = np.minimum(b._fast_ground_mps, model.v_eff(b.speed_mps))
    if detour is not None:  # a leg of several courses: no faster than the still-air cruise (a bound, not a time)
        b._fast_ground_mps = np.where(detour, model.v_eff(b.speed_mps), b._fast_ground_mps)
    b._fast_rtl_ground_mps = np.minimum(
        ground_speed_matrix(b.pos_xy, model.rtl_speed_mps, fast_air, wind, "ground")[:, 0], model.v_eff(model.rtl_speed_mps)
    )
    if model.return_mode == "rtl":
        b.return_s = b.return_s + home / b._rtl_ground_mps - home / model.v_eff(model.rtl_speed_mps)
    else:
        b.return_s = b.return_s + home / g[:, 0] - home / model.v_eff(b.speed_mps)


# =========================================================================== presets

COPTER = CopterTiming()
PX4 = CopterTiming(
    name="px4",
    source="PX4 v1.16.0 SIH SITL, default parameters, flight-measured (7 flights, tests/data/flights/px4; docs/TIMING.md)",
    flight_measured=True,
    climb_mps=2.89,  # TAKEOFF item: fitted over 20-60 m (MPC_Z_V_AUTO_UP 3 m/s, ramped)
    takeoff_const_s=11.13,  # mission start (arming) -> TAKEOFF reached, beyond h / climb
    descent_mps=1.5,  # MPC_Z_V_AUTO_DN
    land_speed_mps=0.7,  # MPC_LAND_SPEED
    land_alt_low_m=10.0,  # MPC_LAND_ALT1
    land_ramp_m=5.0,  # MPC_LAND_ALT1 − MPC_LAND_ALT2
    land_const_s=15.24,  # last waypoint -> touchdown detected (the NAV_DELAY starts), beyond the rest
    max_speed_mps=10.0,  # measured cruise with 10 and 12 m/s commanded
    rtl_speed_mps=5.0,  # MPC_XY_CRUISE
    rtl_loiter_s=0.0,  # RTL_LAND_DELAY
    rtl_alt_m=30.0,  # RTL_DESCEND_ALT / cone near home
    rtl_const_s=14.45,  # one RTL flown
    ground_land_s=0.0,  # the second LAND after the delay: reported with the delay's end
    swap_climb_mps=3.0,  # after the swap PX4 climbs and flies at once, up to MPC_Z_V_AUTO_UP
    swap_takeoff_const_s=7.38,
    turn_split=0.15,  # PX4 reports a waypoint reached early in the turn
    turn_overhead_s=PX4_TURN_OVERHEAD_S,
    stop_overhead_s=PX4_STOP_OVERHEAD_S,
    wind_oblique_gain=0.0,  # not measured: the same airspeed limit all round
    hold_settle_s=0.5,  # after a site's hold, before the next leg starts (6 legs measured, mean 0.51 s)
)
PRESETS: dict[str, CopterTiming] = {"copter": COPTER, "px4": PX4}

# Scenarios that do not say which model they use get this one.
DEFAULT_TIMING = "copter"
TIMING_KINDS = ("copter", "px4", "paper")

# [timing] keys of the copter model: TOML key -> (field, kind)
_COPTER_KEYS: dict[str, tuple[str, str]] = {
    "climb_mps": ("climb_mps", "num"),
    "takeoff_const_s": ("takeoff_const_s", "num"),
    "descent_mps": ("descent_mps", "num"),
    "land_speed_mps": ("land_speed_mps", "num"),
    "land_alt_low_m": ("land_alt_low_m", "num"),
    "land_ramp_m": ("land_ramp_m", "num"),
    "land_const_s": ("land_const_s", "num"),
    "max_speed_mps": ("max_speed_mps", "num"),
    "return": ("return_mode", "str"),
    "rtl_speed_mps": ("rtl_speed_mps", "num"),
    "rtl_loiter_s": ("rtl_loiter_s", "num"),
    "rtl_alt_m": ("rtl_alt_m", "num"),
    "rtl_const_s": ("rtl_const_s", "num"),
    "dwell_s": ("dwell_s", "num"),
    "ground_land_s": ("ground_land_s", "num"),
    "swap_climb_mps": ("swap_climb_mps", "num"),
    "swap_takeoff_const_s": ("swap_takeoff_const_s", "num"),
    "turn_scale": ("turn_scale", "num"),
    "turn_split": ("turn_split", "num"),
    "turn_angles_deg": ("turn_angles_deg", "list"),
    "turn_speeds_mps": ("turn_speeds_mps", "list"),
    "turn_overhead_s": ("turn_overhead_s", "table"),
    "stop_overhead_s": ("stop_overhead_s", "list"),
    "wind_oblique_gain": ("wind_oblique_gain", "num"),
    "hold_settle_s": ("hold_settle_s", "num"),
    "restart_s": ("restart_s", "num"),
    "source": ("source", "str"),
    "flight_measured": ("flight_measured", "bool"),
}
COPTER_TABLE_KEYS = tuple(_COPTER_KEYS)


def _is_num(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(float(v))


def _copter_value(key: str, kind: str, v: Any, where: str) -> Any:
    if kind == "num":
        if not _is_num(v):
            raise ScenarioError(f"{where}: [timing] {key} must be a finite number, got {v!r}")
        return float(v)
    if kind == "str":
        if not isinstance(v, str):
            raise ScenarioError(f"{where}: [timing] {key} must be a string, got {v!r}")
        return v
    if kind == "bool":
        if not isinstance(v, bool):
            raise ScenarioError(f"{where}: [timing] {key} must be true or false, got {v!r}")
        return v
    if kind == "list":
        if not isinstance(v, list) or not v or not all(_is_num(x) for x in v):
            raise ScenarioError(f"{where}: [timing] {key} must be a non-empty array of numbers, got {v!r}")
        return tuple(float(x) for x in v)
    if kind == "table":
        if not isinstance(v, list) or not v or not all(isinstance(r, list) and r and all(_is_num(x) for x in r) for r in v):
            raise ScenarioError(
                f"{where}: [timing] {key} must be an array of arrays of numbers (one row per turn angle), got {v!r}"
            )
        return _tuple2(v)
    raise AssertionError(kind)  # pragma: no cover


def copter_from_table(kind: str, table: dict[str, Any], where: str) -> CopterTiming:
    """The ``kind`` preset with the ``[timing]`` table's overrides, validated."""
    unknown = sorted(set(table) - set(_COPTER_KEYS))
    if unknown:
        raise ScenarioError(
            f"{where}: [timing] unknown key(s) {', '.join(unknown)} for timing = {kind!r} "
            f"(allowed: {', '.join(sorted(_COPTER_KEYS))})"
        )
    changes = {}
    for key, v in table.items():
        fname, vk = _COPTER_KEYS[key]
        changes[fname] = _copter_value(key, vk, v, where)
    base = PRESETS[kind]
    # A new speed grid without its tables would pair the old overheads with the wrong speeds.
    if "turn_speeds_mps" in changes and not {"turn_overhead_s", "stop_overhead_s"} <= set(changes):
        raise ScenarioError(f"{where}: [timing] turn_speeds_mps needs turn_overhead_s and stop_overhead_s for the same speeds")
    if "turn_angles_deg" in changes and "turn_overhead_s" not in changes:
        raise ScenarioError(f"{where}: [timing] turn_angles_deg needs turn_overhead_s for the same angles")
    if changes and "source" not in changes:
        changes["source"] = base.source + "; overridden by [timing]: " + ", ".join(sorted(table))
    try:
        return replace(base, **changes)
    except ValueError as exc:
        raise ScenarioError(f"{where}: [timing] {exc}") from None


def summarize(desc: dict[str, Any]) -> str:
    """One line naming a model and its main parameters, from ``describe()`` (or plan.json's "timing")."""
    model = desc.get("model", "?")
    if model == "paper":
        extra = [f"{k} {desc[k]:g} s" for k in ("dwell_s", "takeoff_s", "landing_s") if desc.get(k)]
        return "paper (distance / speed" + (", " + ", ".join(extra) if extra else "") + ")"
    if "climb_mps" not in desc:
        return str(model)
    measured = "flight-measured" if desc.get("flight_measured") else "NOT flight-measured"
    ret = desc.get("return", "land")
    back = (
        f"RTL at {desc['rtl_speed_mps']:g} m/s + {desc['rtl_loiter_s']:g} s loiter + {desc['rtl_const_s']:g} s"
        if ret == "rtl"
        else f"land {desc['descent_mps']:g}/{desc['land_speed_mps']:g} m/s below {desc['land_alt_low_m']:g} m + {desc['land_const_s']:g} s"
    )
    scale = f" x{desc['turn_scale']:g}" if desc.get("turn_scale", 1.0) != 1.0 else ""
    return (
        f"{model} ({measured}): take-off h/{desc['climb_mps']:g} m/s + {desc['takeoff_const_s']:g} s, "
        f"turn/stop overheads a(θ, v){scale}, cruise cap {desc['max_speed_mps']:g} m/s, {back}"
    )


def timing_from_config(kind: str | None, table: dict[str, Any] | None, where: str) -> TimingModel:
    """Build the model named by ``[fleet] timing`` with the optional ``[timing]`` table.

    ``where`` names the file for error messages.
    """
    kind = DEFAULT_TIMING if kind is None else kind
    table = dict(table or {})
    if kind == "paper":
        allowed = {"dwell_s", "takeoff_s", "landing_s"}
        unknown = sorted(set(table) - allowed)
        if unknown:
            raise ScenarioError(
                f'{where}: [timing] unknown key(s) {", ".join(unknown)} for timing = "paper" '
                f"(allowed: {', '.join(sorted(allowed))})"
            )
        for k, v in table.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ScenarioError(f"{where}: [timing] {k} must be a number, got {v!r}")
        try:
            values: dict[str, Any] = {k: float(v) for k, v in table.items()}
            return PaperTiming(**values)
        except ValueError as exc:
            raise ScenarioError(f"{where}: {exc}") from None
    if kind in PRESETS:
        return copter_from_table(kind, table, where)
    raise ScenarioError(f"{where}: [fleet] timing must be one of {', '.join(repr(k) for k in TIMING_KINDS)}, got {kind!r}")
