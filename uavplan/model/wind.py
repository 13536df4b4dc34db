"""A design wind and what it does to the legs of a flight (docs/TIMING.md, "Wind").

The scenario's ``[fleet] wind_mps`` and ``wind_from_deg`` give one steady, horizontal wind at
the cruise altitude: its speed ``w`` and the direction it blows **from** (meteorological, as
ArduPilot SITL's SIM_WIND_DIR: 270 = a west wind, blowing towards the east), or ``"any"``: the
direction is not known, so every leg is timed in the worst case for it, a headwind.

For a leg with course (ground track) ``u`` the wind splits into the along-track component
``w_a = w·u`` (a tailwind > 0) and the crosswind ``w_c = |w × u|``. A vehicle that can reach
the airspeed ``v_air`` makes good the ground speed ``w_a + sqrt(v_air² − w_c²)`` along the
track (the wind triangle). Two kinds of vehicle:

* ``hold="ground"``: a multirotor's waypoint navigation commands a *ground* speed ``v``
  (ArduCopter WPNAV_SPEED, PX4 MPC_XY_CRUISE) and leans as far as it must to hold it, up to its
  tilt limit, which caps the airspeed at ``v_air`` (the copter model's ``max_speed_mps``: the
  speed its tilt limit gives in still air). The ground speed is
  ``g = min(v, w_a + sqrt(v_air² − w_c²))``: unchanged with a tailwind or a light crosswind,
  slower only on legs into the wind where holding ``v`` would need more than ``v_air``.
* ``hold="air"``: the commanded speed is the airspeed (``v_air = v``), the textbook triangle
  ``g = w_a + sqrt(v² − w_c²)``: faster downwind, slower upwind (the paper's model).

"any" direction: the worst course relative to the wind is straight into it (``w_a = −w``,
``w_c = 0``), so every leg gets ``min(v, v_air − w)`` (ground hold) or ``v − w`` (air hold),
the same both ways (the leg matrix stays symmetric). A known direction makes it asymmetric:
``i → j`` and ``j → i`` differ, and every cost in uavplan is taken directionally from it.

Pure functions on numpy arrays; no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

# validate / load: a wind at or above this share of the cruise speed is warned about.
WIND_WARN_RATIO = 0.7


@dataclass(frozen=True)
class Wind:
    """A steady wind: ``speed_mps`` from ``from_deg`` (degrees clockwise from north), or from
    any direction (``from_deg = None``: the worst case for each leg)."""

    speed_mps: float = 0.0
    from_deg: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speed_mps) and self.speed_mps >= 0):
            raise ValueError(f"wind_mps must be a finite number >= 0, got {self.speed_mps}")
        if self.from_deg is not None:
            if not math.isfinite(self.from_deg):
                raise ValueError(f"wind_from_deg must be a finite number of degrees or 'any', got {self.from_deg}")
            object.__setattr__(self, "from_deg", float(self.from_deg) % 360.0)

    @property
    def calm(self) -> bool:
        return self.speed_mps == 0.0

    @property
    def any_direction(self) -> bool:
        return self.from_deg is None

    def velocity_en(self) -> np.ndarray:
        """The air's velocity over the ground (east, north) in m/s: towards ``from_deg + 180``."""
        if self.from_deg is None:
            raise ValueError("a wind from any direction has no velocity vector")
        a = math.radians(self.from_deg)
        return np.array([-self.speed_mps * math.sin(a), -self.speed_mps * math.cos(a)])

    def describe(self) -> dict[str, Any]:
        """What plan.json and the reports record: ``{"wind_mps": w, "wind_from_deg": deg | "any"}``."""
        return {"wind_mps": self.speed_mps, "wind_from_deg": "any" if self.from_deg is None else self.from_deg}

    def summary(self) -> str:
        if self.calm:
            return "none"
        d = "any direction (worst case per leg)" if self.from_deg is None else f"from {self.from_deg:g}°"
        return f"{self.speed_mps:g} m/s {d}"


CALM = Wind()


def ground_speed(
    u_en: np.ndarray, speed_mps: float, air_max_mps: float, wind: Wind, hold: str = "ground", oblique_gain: float = 0.0
) -> np.ndarray:
    """Ground speed along unit courses ``u_en`` (..., 2: east, north) in ``wind``.

    ``speed_mps`` is the commanded speed (a ground speed for ``hold="ground"``, an airspeed for
    ``hold="air"``), ``air_max_mps`` the highest airspeed the vehicle reaches with the airflow
    on its nose (its tilt limit; for ``hold="air"`` it is ``speed_mps``). ``oblique_gain`` k
    (ground hold only): the vehicle flies nose along the track, and its highest airspeed with
    the airflow φ off the nose is ``air_max_mps · (1 + k sin²2φ)`` (measured on ArduCopter SITL's
    quad: k = 0.12, docs/TIMING.md, Wind). Zero course vectors (zero-length legs) get the
    still-air speed. Raises ``ValueError`` when the wind is not below ``air_max_mps`` (no
    headway into it).
    """
    u = np.asarray(u_en, dtype=float)
    v = float(speed_mps)
    if hold not in ("ground", "air"):
        raise ValueError(f"hold must be 'ground' or 'air', got {hold!r}")
    if hold == "air":
        va = v
    else:
        va = float(air_max_mps)
        v = min(v, va)  # the still-air cruise cap (v_eff)
    if wind.calm:
        return np.full(u.shape[:-1], v)
    w = wind.speed_mps
    if w >= va:
        raise ValueError(f"a {w:g} m/s wind is not below the vehicle's {va:g} m/s airspeed: it cannot fly against it")
    if wind.from_deg is None:  # worst case: straight into the wind, whatever the course
        wa = np.full(u.shape[:-1], -w)
        wc = np.zeros(u.shape[:-1])
    else:
        wv = wind.velocity_en()
        wa = u @ wv
        wc = np.abs(u[..., 0] * wv[1] - u[..., 1] * wv[0])
    g = wa + np.sqrt(np.maximum(va * va - wc * wc, 0.0))
    if hold == "ground":
        g = np.minimum(v, g)
        if oblique_gain > 0:
            g = _oblique(g, v, va, wa, wc, float(oblique_gain))
    zero = ~((u**2).sum(axis=-1) > 0)
    return np.where(zero, v, g)


def _oblique(g0: np.ndarray, v: float, va: float, wa: np.ndarray, wc: np.ndarray, k: float) -> np.ndarray:
    """Ground speed where the airspeed limit grows with the airflow's angle φ off the nose.

    The air velocity of a vehicle making good g along the track has the components ``g − w_a``
    (along the nose) and ``w_c`` (across), so ``|a|² = (g − w_a)² + w_c²`` and
    ``sin 2φ = 2 w_c (g − w_a) / |a|²``. The largest g ≤ v with ``|a| ≤ va (1 + k sin²2φ)`` is
    found by bisection between the isotropic answer ``g0`` (always reachable: the limit only
    grows) and v, where the limit is exceeded.
    """

    def excess(g):
        along = g - wa
        a2 = along * along + wc * wc
        with np.errstate(invalid="ignore", divide="ignore"):
            s2 = np.where(a2 > 0, 2.0 * wc * along / np.where(a2 > 0, a2, 1.0), 0.0)
        return np.sqrt(a2) - va * (1.0 + k * s2 * s2)

    hi = np.full_like(g0, v)
    done = excess(hi) <= 0
    lo = g0.copy()
    for _ in range(50):  # brackets 10 m/s to 1e-14
        mid = 0.5 * (lo + hi)
        ok = excess(mid) <= 0
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    return np.where(done, v, lo)


def course_units(pos_xy: np.ndarray) -> np.ndarray:
    """(n, n, 2) unit vectors of the course from row i to row j of ``pos_xy`` (0 where they coincide)."""
    pos = np.asarray(pos_xy, dtype=float)
    diff = pos[None, :, :] - pos[:, None, :]  # [i, j] = pos[j] − pos[i]
    dist = np.sqrt((diff**2).sum(axis=-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(dist[..., None] > 0, diff / dist[..., None], 0.0)


def ground_speed_matrix(
    pos_xy: np.ndarray, speed_mps: float, air_max_mps: float, wind: Wind, hold: str = "ground", oblique_gain: float = 0.0
) -> np.ndarray:
    """(n, n) ground speed of the leg from row i to row j of ``pos_xy`` (directional)."""
    return ground_speed(course_units(pos_xy), speed_mps, air_max_mps, wind, hold, oblique_gain)


def vehicle_airspeed_limit(timing: Any, speed_mps: float) -> tuple[float, str]:
    """(the highest airspeed, hold) of a timing model: a copter model's ``max_speed_mps`` with
    ground-speed hold; any other model flies the commanded speed as an airspeed."""
    cap = getattr(timing, "max_speed_mps", None)
    if cap is not None:
        return float(cap), "ground"
    return float(speed_mps), "air"


def wind_check(wind: Wind, speed_mps: float, timing: Any) -> tuple[str | None, str | None]:
    """(refusal, warning) for flying ``timing``'s vehicle at ``speed_mps`` in ``wind``; each None when fine.

    Refused: a wind at or above the vehicle's highest airspeed (it could not make headway into
    it). Warned: a wind at or above ``WIND_WARN_RATIO`` of the cruise speed (legs into it slow
    down a lot, and a gust beyond the design wind matters).
    """
    if wind.calm:
        return None, None
    va, hold = vehicle_airspeed_limit(timing, speed_mps)
    w = wind.speed_mps
    what = (
        f"the {va:g} m/s airspeed its tilt limit allows (the timing model's max_speed_mps)"
        if hold == "ground"
        else f"the cruise speed ({va:g} m/s, flown as an airspeed by this timing model)"
    )
    if w >= va:
        return (
            f"[fleet] wind_mps = {w:g} m/s: the vehicle cannot fly against it, the wind is not below {what}; "
            f"plan for a calmer day, or a vehicle (max_speed_mps) that is faster",
            None,
        )
    if w >= WIND_WARN_RATIO * speed_mps:
        head = min(speed_mps, va) if hold == "ground" else speed_mps
        slow = max(va - w, 0.0)
        return None, (
            f"[fleet] wind_mps = {w:g} m/s is {w / speed_mps:.0%} of the {speed_mps:g} m/s cruise speed: "
            f"straight into it the ground speed drops from {head:g} to {slow:.2g} m/s, and a gust above the "
            f"design wind costs time the plan does not have (keep slack: [planner] min_slack_s)"
        )
    return None, None
