"""Scenarios: the base, the fleet, the nodes and the planner settings, loaded and validated.

A scenario is a TOML file (format in the README). Nodes are given inline (``[[nodes]]``) or in a
CSV or GeoJSON file named by ``nodes = "…"``. Every value is checked once, here; everything
downstream may trust a ``Scenario``. Each message names the file, the key or node and the value.
Legal but odd input warns (``warnings.warn``, shown by the CLI as ``warning: …``).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import tomllib
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field, fields, replace
from functools import lru_cache
from pathlib import Path
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from uavplan.errors import ScenarioError
from uavplan.model.airspace import Airspace, AirspaceGeometry, LegGeometry, airspace_from_dict, route_legs
from uavplan.model.geo import LocalPlane
from uavplan.model.roster import UavSpec, assign_slots, spread, uavs_from_tables
from uavplan.options import NAMES, OptionNames
from uavplan.model.timing import TimingModel, timing_from_config
from uavplan.model.wind import Wind, wind_check

MAX_NODE_DISTANCE_M = 50_000.0
MIN_NODE_DISTANCE_M = 1.0
WARN_ALTITUDE_M = 120.0
WARN_PERIOD_S = 60.0
# Landing pads (docs/MODEL.md §1, "Pads"): UAV n takes off from and lands on pad n - 1, an offset from the base.
MIN_PAD_SPACING_M = 5.0  # two pads closer than this are refused
MAX_PAD_DISTANCE_M = 200.0  # a pad farther from the base is refused (a likely unit mistake)
DEFAULT_PAD_SPACING_M = 10.0  # neighbours on the default ring: the landing check's separation (uavplan.analysis.safety)
DEFAULT_PAD_RADIUS_M = 5.0  # the default ring's smallest radius
DEFAULT_ALTITUDE_STEP_M = 5.0  # [fleet] altitude_step_m of a fleet of 2 or more when not given (not under timing "paper")
STEPS_MODES = ("per-uav", "fixed")  # [fleet] steps_mode: each UAV's own K (at most steps), or the paper's one K


def default_pad_ring(n: int) -> tuple[tuple[float, float], ...]:
    """The default pads of an ``n``-UAV fleet: (east, north) offsets in metres on a circle round the base.

    Radius ``r = max(5 m, 10 m / (2 sin(pi / n)))``, so neighbouring pads are at least 10 m apart
    (exactly 10 m from 6 UAVs up; 2 UAVs: 10 m across); UAV 1 due north, the others clockwise at
    ``360° / n`` steps. A fleet of one has no ring: it flies from the base itself.
    """
    if n < 2:
        return ((0.0, 0.0),) * max(n, 0)
    r = max(DEFAULT_PAD_RADIUS_M, DEFAULT_PAD_SPACING_M / (2.0 * math.sin(math.pi / n)))
    a = 2.0 * math.pi * np.arange(n) / n  # clockwise from north
    return tuple((float(r * math.sin(t)), float(r * math.cos(t))) for t in a)


def _face_problem(face_lat: float | None, face_lon: float | None, heading_deg: float | None) -> str:
    """What is wrong with a point to face ("" when nothing): both or neither of face_lat/face_lon, not with heading_deg."""
    if (face_lat is None) != (face_lon is None):
        return f"give both face_lat and face_lon (the point to face), got only {'face_lat' if face_lon is None else 'face_lon'}"
    if face_lat is None or face_lon is None:
        return ""
    if heading_deg is not None:
        return f"give heading_deg ({heading_deg:g}) or a point to face (face_lat/face_lon), not both"
    if not (math.isfinite(face_lat) and -90 <= face_lat <= 90):
        return f"face_lat must be in [-90, 90], got {face_lat:g}"
    if not (math.isfinite(face_lon) and -180 <= face_lon <= 180):
        return f"face_lon must be in [-180, 180], got {face_lon:g}"
    return ""


@dataclass(frozen=True)
class Base:
    """The base: the origin of the plane, the battery-swap point, and where the pads are measured from.

    ``pads`` are the scenario's explicit landing pads, (east, north) metres from the base, UAV n on
    pad n - 1; ``None`` when not given (then ``Scenario.pad_xy`` lays out the default ring).
    """

    lat: float
    lon: float
    alt_amsl_m: float = 0.0
    pads: tuple[tuple[float, float], ...] | None = None
    # [[bases]] (issue 27): the base's name, how many UAVs it can hold, its own battery-swap time
    id: str = ""
    max_uavs: int | None = None
    swap_s: float | None = None


@dataclass(frozen=True)
class Node:
    """A site to revisit at least every ``period_s``; ``x_m``/``y_m`` on the base-centred plane."""

    id: int
    x_m: float
    y_m: float
    lat: float
    lon: float
    period_s: float
    name: str = ""
    # What the patrol does at the site (issue 26; docs/MODEL.md §2, docs/FORMATS.md): None = not given (neither
    # here nor as a [fleet] default). ``dwell_s`` replaces [timing] dwell_s for this site.
    dwell_s: float | None = None
    action: str | None = None  # "none" | "photo" | "video"
    photos: int | None = None  # shots per visit, only with action "photo" (default 1)
    gimbal_pitch_deg: float | None = None  # -90 (straight down) … +30
    heading_deg: float | None = None  # the nose's heading at the site, degrees true, 0 <= h < 360

    def __post_init__(self) -> None:
        if self.id <= 0:
            raise ValueError(f"node {self.id}: id must be a positive integer, got {self.id}")
        if not (self.period_s > 0 and math.isfinite(self.period_s)):
            raise ValueError(f"node {self.id}: period_s must be > 0, got {self.period_s}")
        problem = site_action_problem(self.dwell_s, self.action, self.photos, self.gimbal_pitch_deg, self.heading_deg)
        if problem:
            raise ValueError(f"node {self.id}: {problem}")

    @property
    def has_actions(self) -> bool:
        """The site has any of the per-site keys (dwell, action, gimbal, heading): its mission items and timing follow them."""
        return (
            self.dwell_s is not None
            or (self.action not in (None, "none"))
            or self.gimbal_pitch_deg is not None
            or self.heading_deg is not None
        )

    @property
    def action_kind(self) -> str:
        """ "none", "photo" or "video"."""
        return self.action or "none"

    @property
    def photo_count(self) -> int:
        """Photos taken at each visit (0 unless the action is "photo")."""
        if self.action != "photo":
            return 0
        return 1 if self.photos is None else int(self.photos)

    def hold_s(self, default: float = 0.0) -> float:
        """The hover at each visit: the site's own (or [fleet]) dwell_s, else ``default`` ([timing] dwell_s)."""
        return float(default if self.dwell_s is None else self.dwell_s)


SITE_ACTIONS = ("none", "photo", "video")
SITE_ACTION_KEYS = ("dwell_s", "action", "photos", "gimbal_pitch_deg", "heading_deg")
GIMBAL_PITCH_RANGE_DEG = (-90.0, 30.0)
# The "copter" timing's worst-case turn to a site's heading: 180° at 40°/s (ArduCopter measured 90° in 2.25 s,
# docs/LINK.md "Site actions on real autopilots"); CONDITION_YAW runs after the hold, so it adds to it. PX4 turns
# to a waypoint's yaw on the leg: 0.
HEADING_YAW_S = {"copter": 4.5}


def site_action_problem(
    dwell_s: float | None,
    action: str | None,
    photos: int | None,
    gimbal_pitch_deg: float | None,
    heading_deg: float | None,
    photos_need_photo: bool = True,
) -> str:
    """What is wrong with a site's action values ("" when nothing): each message names the key and the value.
    ``photos_need_photo``: photos without action "photo" is refused (not for the [fleet] defaults, which give the
    photo sites' count)."""
    if dwell_s is not None and not (math.isfinite(dwell_s) and dwell_s >= 0):
        return f"dwell_s must be a finite number of seconds >= 0, got {dwell_s:g}"
    if action is not None and action not in SITE_ACTIONS:
        return f"action must be one of {', '.join(repr(a) for a in SITE_ACTIONS)}, got {action!r}"
    if photos is not None:
        if isinstance(photos, bool) or not isinstance(photos, int) or photos < 1:
            return f"photos must be a whole number >= 1, got {photos!r}"
        if action != "photo" and photos_need_photo:
            return f'photos = {photos} needs action = "photo" (the action is {action or "none"!r})'
    lo, hi = GIMBAL_PITCH_RANGE_DEG
    if gimbal_pitch_deg is not None and not (math.isfinite(gimbal_pitch_deg) and lo <= gimbal_pitch_deg <= hi):
        return f"gimbal_pitch_deg must be in [{lo:g}, {hi:+g}] degrees (-90 = straight down), got {gimbal_pitch_deg:g}"
    if heading_deg is not None and not (math.isfinite(heading_deg) and 0 <= heading_deg < 360):
        return f"heading_deg must be in [0, 360) degrees true, got {heading_deg:g}"
    return ""


@dataclass(frozen=True)
class Fleet:
    """N identical UAVs (docs/MODEL.md §1): speed v, swap time Δ, K steps per energy cycle."""

    uavs: int
    speed_mps: float
    swap_s: float
    steps: int
    altitude_m: float = 40.0
    endurance_s: float | None = None
    timing: str | None = None
    # UAV n cruises at altitude_m + (n - 1) * step. None = not given: DEFAULT_ALTITUDE_STEP_M for a fleet of 2 or
    # more (0 for one UAV and under timing "paper", the paper's model); ``altitude_step`` is the value in force.
    altitude_step_m: float | None = None
    wind_mps: float = 0.0  # design wind at the cruise altitude (docs/TIMING.md, Wind)
    wind_from_deg: float | None = None  # where it blows from, degrees true; None = any direction (worst case)
    # The crew's battery-swap delay spread: how much later than swap_s a swap may end in the field. When
    # given, it is the default [planner] min_slack_s (every UAV absorbs it) and the slack warnings' bar.
    swap_spread_s: float | None = None
    # The fleet size the default pads and altitude step are laid out for, when it is not ``uavs``: a plan
    # records it (plan.json "layout") so that a replan's survivors keep their pads and altitudes.
    layout_uavs: int | None = None
    # "per-uav" (default): ``steps`` is the most steps a UAV's cycle may have, and each UAV's K is chosen
    # (at least its nodes + 2); "fixed": every UAV flies exactly ``steps``, as in the paper (docs/MODEL.md §2).
    steps_mode: str = "per-uav"
    # Defaults of the per-site actions (issue 26) for every site that does not give its own; None = not given.
    dwell_s: float | None = None
    action: str | None = None
    photos: int | None = None
    gimbal_pitch_deg: float | None = None
    heading_deg: float | None = None
    face_lat: float | None = None  # a point every site faces (its heading: the bearing from the site to it)
    face_lon: float | None = None
    # Each roster UAV's own cruise altitude, (id, metres) ([[uavs]] altitude_m, issue 27): not stepped.
    altitudes: tuple[tuple[int, float], ...] = ()

    def __post_init__(self) -> None:
        problem = site_action_problem(
            self.dwell_s, self.action, self.photos, self.gimbal_pitch_deg, self.heading_deg, photos_need_photo=False
        )
        if problem:
            raise ValueError(f"fleet: {problem}")
        face = _face_problem(self.face_lat, self.face_lon, self.heading_deg)
        if face:
            raise ValueError(f"fleet: {face}")
        if self.steps_mode not in STEPS_MODES:
            raise ValueError(f'fleet: steps_mode must be "per-uav" or "fixed", got {self.steps_mode!r}')
        if self.layout_uavs is not None and self.layout_uavs <= 0:
            raise ValueError(f"fleet: layout_uavs must be > 0, got {self.layout_uavs}")
        if self.uavs <= 0:
            raise ValueError(f"fleet: uavs must be > 0, got {self.uavs}")
        if not self.speed_mps > 0:
            raise ValueError(f"fleet: speed_mps must be > 0, got {self.speed_mps}")
        if not self.swap_s >= 0:
            raise ValueError(f"fleet: swap_s must be >= 0, got {self.swap_s}")
        if self.steps <= 2:
            raise ValueError(f"fleet: steps must be > 2 (the base at both ends and at least one node), got {self.steps}")
        if not self.altitude_m > 0:
            raise ValueError(f"fleet: altitude_m must be > 0, got {self.altitude_m}")
        if self.endurance_s is not None and not self.endurance_s > 0:
            raise ValueError(f"fleet: endurance_s must be > 0, got {self.endurance_s}")
        if self.swap_spread_s is not None and not (math.isfinite(self.swap_spread_s) and self.swap_spread_s >= 0):
            raise ValueError(f"fleet: swap_spread_s must be a finite number of seconds >= 0, got {self.swap_spread_s}")
        if self.altitude_step_m is not None and not self.altitude_step_m >= 0:
            raise ValueError(f"fleet: altitude_step_m must be >= 0, got {self.altitude_step_m}")
        if not (math.isfinite(self.wind_mps) and self.wind_mps >= 0):
            raise ValueError(f"fleet: wind_mps must be >= 0 (a wind speed in m/s), got {self.wind_mps}")
        if self.wind_from_deg is not None and not (math.isfinite(self.wind_from_deg) and 0 <= self.wind_from_deg <= 360):
            raise ValueError(
                f'fleet: wind_from_deg must be in [0, 360] (degrees true the wind blows from, 270 = west) or "any", '
                f"got {self.wind_from_deg}"
            )

    @property
    def per_uav_steps(self) -> bool:
        """Each UAV's steps per cycle is its own (at most ``steps``), not the fleet's fixed K."""
        return self.steps_mode == "per-uav"

    @property
    def wind(self) -> Wind:
        """The design wind the timing model flies every UAV in (calm by default)."""
        return Wind(self.wind_mps, self.wind_from_deg)

    @property
    def paper(self) -> bool:
        """``timing = "paper"``: the paper's model, one base point and one altitude unless given."""
        return self.timing == "paper"

    @property
    def layout_size(self) -> int:
        """How many UAVs the default pads and altitude step are laid out for."""
        return self.uavs if self.layout_uavs is None else self.layout_uavs

    @property
    def altitude_step(self) -> float:
        """The altitude step in force: ``altitude_step_m`` if given, else DEFAULT_ALTITUDE_STEP_M for a fleet of 2 or
        more (not under timing "paper"), else 0."""
        if self.altitude_step_m is not None:
            return float(self.altitude_step_m)
        return DEFAULT_ALTITUDE_STEP_M if (self.layout_size >= 2 and not self.paper) else 0.0

    def cruise_altitude_m(self, uav_id: int | None = None, altitude_step_m: float | None = None) -> float:
        """UAV ``uav_id``'s cruise altitude above home: altitude_m + (uav_id - 1) * step (1-based ids)."""
        if uav_id is None:
            return float(self.altitude_m)
        for u, alt in self.altitudes:
            if u == uav_id:
                return float(alt)
        step = self.altitude_step if altitude_step_m is None else altitude_step_m
        return float(self.altitude_m) + (uav_id - 1) * float(step)


@dataclass(frozen=True)
class PlannerParams:
    """Planner settings; defaults are the paper's (docs/MODEL.md §1, §7, §8)."""

    beta: float = 0.007
    gamma1: float = 0.001
    gamma2: float = 1000.0
    seed: int = 0
    objective: str = "full"  # "full" (eq. 13) or "flight-time" (Table IV, left)
    # ACIGA (docs/MODEL.md §7)
    pop_size: int = 1000
    generations: int = 100
    operators: str = "default"  # "default" or "paper" (flip/swap/slide only)
    aco_alpha: float = 1.0  # pheromone exponent
    aco_beta: float = 2.0  # heuristic exponent
    aco_evaporation: float = 0.1
    aco_pheromone0: float = 1.0
    # Improved K-means (docs/MODEL.md §8)
    omega0: float = 10.0
    p: float = 5.0
    epsilon: float = 0.5
    max_iter2: int = 10
    max_reweight: int = 20  # cap on the ε loop
    transfer_nodes: int = 2  # nodes moved per transfer round
    workers: int = 0  # 0 = all cores
    min_slack_s: float = 0.0  # every UAV must absorb this much extra delay at a battery swap

    def __post_init__(self) -> None:
        for name in ("gamma1", "gamma2", "beta", "min_slack_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"planner: {name} must be a finite number >= 0, got {v}")
        if self.objective not in ("full", "flight-time"):
            raise ValueError(f"planner: objective must be 'full' or 'flight-time', got {self.objective!r}")
        if self.operators not in ("default", "paper"):
            raise ValueError(f"planner: operators must be 'default' or 'paper', got {self.operators!r}")
        for name in ("pop_size", "generations", "max_reweight", "transfer_nodes"):
            if getattr(self, name) <= 0:
                raise ValueError(f"planner: {name} must be > 0, got {getattr(self, name)}")
        if self.pop_size < 4:
            raise ValueError(f"planner: pop_size must be >= 4 (groups of four), got {self.pop_size}")
        for name in ("max_iter2", "workers", "seed"):
            if getattr(self, name) < 0:
                raise ValueError(f"planner: {name} must be >= 0, got {getattr(self, name)}")
        for name in ("aco_alpha", "aco_beta", "aco_evaporation", "aco_pheromone0", "omega0", "p", "epsilon"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"planner: {name} must be a finite number >= 0, got {v}")
        if not 0 <= self.aco_evaporation <= 1:
            raise ValueError(f"planner: aco_evaporation must be in [0, 1], got {self.aco_evaporation}")
        if self.omega0 <= 0:
            raise ValueError(f"planner: omega0 must be > 0, got {self.omega0}")


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario. ``nodes`` keep file order; ``plane`` maps lat/lon <-> metres."""

    name: str
    base: Base
    fleet: Fleet
    planner: PlannerParams
    nodes: tuple[Node, ...]
    timing: TimingModel
    timing_table: dict = field(default_factory=dict)
    source: str = ""  # the file it came from ("" when built in code)
    source_hash: str = ""  # sha256 of what was loaded: the scenario's values (not its comments) and any node file
    source_files: tuple[tuple[str, str], ...] = ()  # (path, sha256) of the scenario file's values and of its node file
    legacy_hash: str = ""  # sha256 of the files' bytes, as plans made before the values hash recorded it
    airspace: Airspace | None = None  # keep-out zones, the keep-in area, rally points (issue 25); None = none given
    # Several bases and UAVs that differ (issue 27, docs/MODEL.md §13); all empty for a [base] and [fleet] uavs = N.
    bases: tuple[Base, ...] = ()  # [[bases]]; ``base`` is the first (the plane's origin)
    roster: tuple[UavSpec, ...] = ()  # the UAVs that fly, each with its base and its own values
    pool: tuple[UavSpec, ...] | None = None  # [[uavs]] as written (the aircraft there are); None: the [fleet]'s kind
    origin: tuple[float, float] | None = None  # a UAV's view (``for_uav``): the plane's origin, ``base`` being its own
    view_of: int | None = None  # the UAV a view is for
    _views: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def plane(self) -> LocalPlane:
        if self.origin is not None:
            return _plane(*self.origin)
        return _plane(self.base.lat, self.base.lon)

    # ---- several bases, UAVs that differ (issue 27)

    @property
    def multi(self) -> bool:
        """The scenario flies a roster ([[bases]] or [[uavs]]): each UAV its own base and values."""
        return bool(self.roster)

    @property
    def all_bases(self) -> tuple[Base, ...]:
        return self.bases if self.bases else (self.base,)

    def base_named(self, base_id: str) -> Base:
        for b in self.all_bases:
            if b.id == base_id:
                return b
        raise ScenarioError(f"{self.source or self.name}: no base {base_id!r} (bases: {', '.join(b.id for b in self.all_bases)})")

    def base_xy(self, base: Base) -> tuple[float, float]:
        """A base's (east, north) metres on the scenario's plane (the first base at (0, 0))."""
        lat0, lon0 = self.origin if self.origin is not None else (self.base.lat, self.base.lon)
        if (base.lat, base.lon) == (lat0, lon0):
            return (0.0, 0.0)
        x, y = self.plane.to_local(base.lat, base.lon)
        return (float(x), float(y))

    def spec(self, uav_id: int) -> UavSpec:
        """UAV ``uav_id`` of the roster (``ScenarioError`` when it has none)."""
        for s in self.roster:
            if s.id == uav_id:
                return s
        ids = ", ".join(str(s.id) for s in self.roster)
        raise ScenarioError(f"{self.source or self.name}: the fleet has no UAV {uav_id} (UAVs: {ids})")

    def base_of(self, uav_id: int) -> Base:
        """The base UAV ``uav_id`` takes off from, swaps at and lands at (the one base without a roster)."""
        return self.base_named(self.spec(uav_id).base) if self.multi else self.base

    def uav_ids(self) -> list[int]:
        """The flying UAVs' ids: the roster's, else 1 .. [fleet] uavs."""
        return [s.id for s in self.roster] if self.multi else list(range(1, self.fleet.uavs + 1))

    @property
    def root(self) -> "Scenario":
        """The scenario a UAV's view (``for_uav``) was made from; the scenario itself otherwise."""
        return self._views.get("root", self)

    def for_uav(self, uav_id: int | None) -> "Scenario":
        """The scenario as UAV ``uav_id`` flies it: its speed, endurance, timing model and base (its swap time and
        home altitude) in ``fleet``, ``timing`` and ``base``, on the same plane. The scenario itself without a roster."""
        if uav_id is None or not self.multi or self.view_of == uav_id:
            return self
        root = self.root
        view = root._views.get(uav_id)
        if view is None:
            spec = root.spec(uav_id)
            base = root.base_named(spec.base)
            fl = root.fleet
            fleet = replace(
                fl,
                speed_mps=fl.speed_mps if spec.speed_mps is None else spec.speed_mps,
                endurance_s=fl.endurance_s if spec.endurance_s is None else spec.endurance_s,
                swap_s=fl.swap_s if base.swap_s is None else base.swap_s,
                timing=fl.timing if spec.timing is None else spec.timing,
            )
            timing = root.timing if fleet.timing == fl.timing else _roster_timing(root, fleet.timing)
            view = replace(root, base=base, fleet=fleet, timing=timing, origin=(root.base.lat, root.base.lon), view_of=uav_id)
            view._views["root"] = root
            root._views[uav_id] = view
        return view

    def with_crew(self, specs: Sequence[UavSpec]) -> "Scenario":
        """The scenario flown by ``specs`` (ids, bases, slots as given): the fleet of that size, their altitudes."""
        specs = tuple(specs)
        alts = tuple((s.id, float(s.altitude_m)) for s in specs if s.altitude_m is not None)
        # The default altitude step is laid out for the largest id, so a replan's survivors keep their altitudes.
        top = max((s.id for s in specs), default=1)
        return replace(self, roster=specs, fleet=replace(self.fleet, uavs=len(specs), altitudes=alts, layout_uavs=top))

    @property
    def node_ids(self) -> tuple[int, ...]:
        return tuple(n.id for n in self.nodes)

    def node(self, node_id: int) -> Node:
        for n in self.nodes:
            if n.id == node_id:
                return n
        raise KeyError(node_id)

    def positions_xy(self, node_ids=None, uav_id: int | None = None) -> np.ndarray:
        """(m+1, 2) array: row 0 the base (0, 0), or UAV ``uav_id``'s pad, then the named nodes (all by default)."""
        nodes = self.nodes if node_ids is None else [self.node(i) for i in node_ids]
        out = np.zeros((len(nodes) + 1, 2))
        if uav_id is not None:
            out[0] = self.pad_xy(uav_id)
        elif self.origin is not None:
            out[0] = self.base_xy(self.base)
        for j, n in enumerate(nodes, start=1):
            out[j] = (n.x_m, n.y_m)
        return out

    @property
    def pad_layout(self) -> str:
        """Where the UAVs take off and land: "scenario" ([base] pads), "ring" (the default ring), "base" (one point),
        or "bases" (a roster: each UAV at its own base, on its slot there)."""
        if self.multi:
            return "bases"
        if self.base.pads is not None:
            return "scenario"
        if self.fleet.layout_size >= 2 and not self.fleet.paper:
            return "ring"
        return "base"

    def pad_xy(self, uav_id: int) -> tuple[float, float]:
        """UAV ``uav_id``'s pad, (east, north) metres on the base plane (docs/MODEL.md §1, "Pads")."""
        layout = self.pad_layout
        if layout == "bases":
            spec = self.spec(uav_id)
            base = self.base_named(spec.base)
            bx, by = self.base_xy(base)
            ring = base.pads if base.pads is not None else default_pad_ring(spec.layout)
            e, n = ring[spec.slot] if spec.slot < len(ring) else (0.0, 0.0)
            return (bx + float(e), by + float(n))
        if layout == "base":
            return (0.0, 0.0)
        pads = self.base.pads if layout == "scenario" else default_pad_ring(self.fleet.layout_size)
        assert pads is not None
        if not 1 <= uav_id <= len(pads):
            what = "[base] pads gives" if layout == "scenario" else f"the default ring of {len(pads)} has"
            raise ScenarioError(
                f"{self.source or self.name}: UAV {uav_id} has no landing pad: {what} {len(pads)} pad(s) for UAVs 1 to {len(pads)}"
            )
        e, n = pads[uav_id - 1]
        return (float(e), float(n))

    def pad_geo(self, uav_id: int) -> tuple[float, float]:
        """UAV ``uav_id``'s pad as (lat, lon): the base itself when it has no pad of its own."""
        e, n = self.pad_xy(uav_id)
        if self.multi:
            base = self.base_of(uav_id)
            if (e, n) == self.base_xy(base):
                return (base.lat, base.lon)
        elif e == 0.0 and n == 0.0:
            return (self.base.lat, self.base.lon)
        lat, lon = self.plane.to_geo(e, n)
        return (float(lat), float(lon))

    def pad_record(self, uav_id: int) -> dict[str, float]:
        """UAV ``uav_id``'s pad as plan.json and the export manifests record it: lat/lon (rounded to 1e-7°, as its
        missions' take-off, landing and home) and the offset from the base in metres."""
        east, north = self.pad_xy(uav_id)
        lat, lon = self.pad_geo(uav_id)
        return {"lat": round(lat * 1e7) / 1e7, "lon": round(lon * 1e7) / 1e7, "east_m": east, "north_m": north}

    def layout_record(self) -> dict[str, Any]:
        """What plan.json records under "layout": the fleet size the pads and altitudes are laid out for, the pads'
        source ("ring", "scenario", "base") and the altitude step in force."""
        out: dict[str, Any] = {
            "uavs": self.fleet.layout_size,
            "pads": self.pad_layout,
            "altitude_step_m": self.fleet.altitude_step,
        }
        if self.multi:
            out["bases"] = [b.id for b in self.all_bases]
        return out

    def has_layout(self) -> bool:
        """True when the UAVs have pads of their own or a default altitude step (what plans made before
        per-UAV pads did not have: plan.json then records "layout")."""
        return self.multi or self.pad_layout != "base" or (self.fleet.altitude_step_m is None and self.fleet.altitude_step > 0)

    @property
    def swap_total_s(self) -> float:
        """The swap Δ the model times: [fleet] swap_s, plus [timing] restart_s when a swap power-cycles the vehicle
        (a UAV's view, ``for_uav``: its base's swap_s and its timing's restart_s)."""
        return float(self.fleet.swap_s) + float(getattr(self.timing, "restart_s", 0.0) or 0.0)

    def periods(self, node_ids=None) -> np.ndarray:
        nodes = self.nodes if node_ids is None else [self.node(i) for i in node_ids]
        return np.array([n.period_s for n in nodes], dtype=float)

    @property
    def has_site_actions(self) -> bool:
        """Some site has its own (or a [fleet]) dwell, action, gimbal or heading (issue 26)."""
        return any(n.has_actions for n in self.nodes)

    def heading_yaw_s(self) -> float:
        """The time the timing model adds to a site's hold for its heading (HEADING_YAW_S: "copter" 4.5 s, else 0)."""
        return float(HEADING_YAW_S.get(self.timing.name, 0.0))

    def site_hold_s(self, node: Node) -> float:
        """A site's time at each visit after its arrival (docs/MODEL.md §2): its dwell (else [timing] dwell_s), plus
        the turn to its heading under the "copter" timing."""
        yaw = self.heading_yaw_s() if node.heading_deg is not None else 0.0
        return node.hold_s(float(getattr(self.timing, "dwell_s", 0.0) or 0.0)) + yaw

    def site_action_record(self, node: Node) -> dict[str, Any]:
        """A site's actions as the exports and the report write them (issue 26): dwell_s (its hover; the heading turn
        is not in it), action, photos (with "photo"), gimbal_pitch_deg and heading_deg when given; {} without actions."""
        if not node.has_actions:
            return {}
        out: dict[str, Any] = {
            "dwell_s": node.hold_s(float(getattr(self.timing, "dwell_s", 0.0) or 0.0)),
            "action": node.action_kind,
        }
        if node.action_kind == "photo":
            out["photos"] = node.photo_count
        if node.gimbal_pitch_deg is not None:
            out["gimbal_pitch_deg"] = node.gimbal_pitch_deg
        if node.heading_deg is not None:
            out["heading_deg"] = round(float(node.heading_deg), 3)
        return out

    def dwell_rows(self, node_ids=None) -> tuple[np.ndarray, np.ndarray] | None:
        """(dwell, stop) per row of ``positions_xy(node_ids)`` for ``TimingModel.bind`` (row 0, the pad, 0 and
        False): each site's hold (``site_hold_s``), and whether it is a stop (a site of its own with a hold > 0).
        None when none of these sites has actions: the model then times [timing] dwell_s as it always has."""
        nodes = self.nodes if node_ids is None else [self.node(i) for i in node_ids]
        if not any(n.has_actions for n in nodes):
            return None
        dwell = np.zeros(len(nodes) + 1)
        stop = np.zeros(len(nodes) + 1, dtype=bool)
        for j, n in enumerate(nodes, start=1):
            dwell[j] = self.site_hold_s(n)
            stop[j] = n.has_actions and dwell[j] > 0
        return dwell, stop

    def bind_timing(self, node_ids=None, uav_id: int | None = None, altitude_m: float | None = None):
        """The scenario's timing bound to these sites (row 0: UAV ``uav_id``'s pad, else the base) at the fleet's
        speed and wind, at ``altitude_m`` (default: that UAV's cruise altitude), with each site's dwell."""
        if uav_id is not None and self.multi and self.view_of != uav_id:
            return self.for_uav(uav_id).bind_timing(node_ids, uav_id=uav_id, altitude_m=altitude_m)
        fl = self.fleet
        pos = self.positions_xy(node_ids, uav_id=uav_id)
        alt = fl.cruise_altitude_m(uav_id) if altitude_m is None else altitude_m
        rows = self.dwell_rows(node_ids)
        legs = self.legs_for(node_ids, uav_id)
        if rows is None:
            if legs is None:
                return self.timing.bind(pos, fl.speed_mps, alt, wind=fl.wind)
            return self.timing.bind(pos, fl.speed_mps, alt, wind=fl.wind, legs=legs)
        return self.timing.bind(pos, fl.speed_mps, alt, wind=fl.wind, dwell_s=rows[0], stop=rows[1], legs=legs)

    @property
    def has_zones(self) -> bool:
        """The scenario has zones its legs fly around (issue 25)."""
        return self.airspace is not None and bool(self.airspace.zones)

    def airspace_geometry(self) -> AirspaceGeometry | None:
        """The zones on the scenario's plane (None without zones)."""
        if not self.has_zones:
            return None
        assert self.airspace is not None
        lat0, lon0 = self.origin if self.origin is not None else (self.base.lat, self.base.lon)
        return _geometry(self.airspace, lat0, lon0)

    def leg_points(self) -> tuple[np.ndarray, dict[int, int]]:
        """The points legs join, (n, 2): row 0 the base, then each pad of the layout, then the sites in file order;
        and each UAV's row of its pad (the base's row 0 when the UAVs share it). With a roster, the bases after the
        first follow the pads, keyed -1, -2, … (``-k`` for ``all_bases[k]``)."""
        layout = self.pad_layout
        pads = [] if layout == "base" else list(range(1, self.fleet.layout_size + 1))
        if layout == "bases":
            pads = [sp.id for sp in self.roster]
        if layout == "scenario" and self.base.pads is not None:
            pads = list(range(1, len(self.base.pads) + 1))
        pts = [(0.0, 0.0)] + [self.pad_xy(u) for u in pads]
        if layout == "bases":
            root = self.root
            others = list(root.all_bases[1:])
            pts += [root.base_xy(b) for b in others]
            pads = pads + [-k for k in range(1, len(others) + 1)]
        pts += [(n.x_m, n.y_m) for n in self.nodes]
        return np.asarray(pts, dtype=float), {u: k for k, u in enumerate(pads, start=1)}

    def legs(self) -> LegGeometry | None:
        """Every leg between the base, the pads and the sites as flown around the zones, timed by the scenario's
        model at the fleet's speed and wind (None without zones: every leg is straight)."""
        if not self.has_zones:
            return None
        pts, _ = self.leg_points()
        lat0, lon0 = self.origin if self.origin is not None else (self.base.lat, self.base.lon)
        return _legs(
            self.airspace,
            lat0,
            lon0,
            pts.tobytes(),
            self.timing,  # type: ignore[arg-type]  # every timing model is a frozen dataclass
            self.fleet.speed_mps,
            self.fleet.wind,
        )

    def leg_rows(self, node_ids=None, uav_id: int | None = None) -> np.ndarray:
        """The rows of ``legs()`` that ``positions_xy(node_ids, uav_id)`` holds, in its order."""
        _, pad_rows = self.leg_points()
        index = {n.id: k for k, n in enumerate(self.nodes, start=1 + len(pad_rows))}
        ids = self.node_ids if node_ids is None else node_ids
        row0 = 0 if uav_id is None else pad_rows.get(uav_id, 0)
        if uav_id is None and self.multi and self.origin is not None:
            root = self.root
            k = next(i for i, b in enumerate(root.all_bases) if b.id == self.base.id)
            row0 = 0 if k == 0 else pad_rows[-k]
        return np.asarray([row0] + [index[i] for i in ids], dtype=np.int64)

    def legs_for(self, node_ids=None, uav_id: int | None = None) -> LegGeometry | None:
        """``legs()`` for the rows of ``positions_xy(node_ids, uav_id)`` (None without zones)."""
        if uav_id is not None and self.multi and self.view_of != uav_id:
            return self.for_uav(uav_id).legs_for(node_ids, uav_id)
        legs = self.legs()
        return None if legs is None else legs.sub(self.leg_rows(node_ids, uav_id))

    def route_corners(self, route: Sequence[int], uav_id: int | None = None) -> list[list[tuple[float, float]]]:
        """The corners (lat, lon) each leg of a loop turns at around the zones: leg k flies from the pad (k = 0) or
        site route[k-1] to site route[k], the last one back to the pad; ``len(route) + 1`` lists, all empty without
        zones. The missions fly them as passing waypoints (issue 25)."""
        route = list(route)
        out: list[list[tuple[float, float]]] = [[] for _ in range(len(route) + 1)]
        legs = self.legs_for(route, uav_id) if route else None
        if legs is None or not legs.detour.any():
            return out
        rows = [0, *range(1, len(route) + 1), 0]
        plane = self.plane
        for k in range(len(route) + 1):
            xy = legs.corner_path(rows[k], rows[k + 1])
            if len(xy):
                lat, lon = plane.to_geo(xy[:, 0], xy[:, 1])
                out[k] = [(float(a), float(b)) for a, b in zip(np.atleast_1d(lat), np.atleast_1d(lon))]
        return out

    def route_detours(self, route: Sequence[int], uav_id: int | None = None) -> dict[str, float]:
        """How a loop meets the zones: its legs (out, between sites, home), how many fly around a zone, their
        corners, and the metres those add to the straight lines (all 0 without zones)."""
        route = list(route)
        out = {"legs": float(len(route) + 1), "around": 0.0, "corners": 0.0, "extra_m": 0.0}
        legs = self.legs_for(route, uav_id) if route else None
        if legs is None:
            return out
        rows = np.asarray([0, *range(1, len(route) + 1), 0])
        a, b = rows[:-1], rows[1:]
        pos = self.positions_xy(route, uav_id=uav_id)
        straight = np.hypot(*(pos[b] - pos[a]).T)
        around = legs.detour[a, b]
        out["around"] = float(around.sum())
        out["corners"] = float(sum(len(legs.corner_path(int(i), int(j))) for i, j in zip(a[around], b[around])))
        out["extra_m"] = float((legs.length[a, b] - straight)[around].sum())
        return out

    def replace(self, **changes) -> "Scenario":
        """A copy with fields changed (``fleet``/``planner`` take dataclass values)."""
        return replace(self, **changes)


_PLANES: dict[tuple[float, float], LocalPlane] = {}


@lru_cache(maxsize=8)
def _geometry(airspace: Airspace, lat: float, lon: float) -> AirspaceGeometry:
    return AirspaceGeometry(airspace, _plane(lat, lon))


@lru_cache(maxsize=4)  # (n, n) arrays: about 100 MB each for 1000 sites
def _legs(airspace, lat: float, lon: float, pts: bytes, timing, speed_mps: float, wind: Wind) -> LegGeometry:
    """The legs among ``pts`` (the bytes of an (n, 2) float array) around the zones: one routing per scenario,
    speed, wind and timing model, shared by every UAV and every evaluation."""
    turn, seg = timing.leg_functions(speed_mps, wind)
    return route_legs(_geometry(airspace, lat, lon), np.frombuffer(pts, dtype=float).reshape(-1, 2), turn_s=turn, seg_s=seg)


def _plane(lat: float, lon: float) -> LocalPlane:
    key = (lat, lon)
    if key not in _PLANES:
        _PLANES[key] = LocalPlane(lat, lon)
    return _PLANES[key]


# --------------------------------------------------------------------------- parsing helpers

_TOP_KEYS = {"name", "base", "bases", "fleet", "planner", "nodes", "timing", "airspace", "zones", "rally", "uavs"}
_BASE_KEYS = {"lat": float, "lon": float, "alt_amsl_m": float}  # and pads (``_pads_from``)
# A site's actions (issue 26): per node, and as [fleet] defaults.
_SITE_TYPES: dict[str, type] = {
    "dwell_s": float,
    "action": str,
    "photos": int,
    "gimbal_pitch_deg": float,
    "heading_deg": float,
    "face_lat": float,
    "face_lon": float,
}
_FLEET_KEYS = {
    "uavs": int,
    "speed_mps": float,
    "swap_s": float,
    "steps": int,
    "altitude_m": float,
    "endurance_s": float,
    "timing": str,
    "altitude_step_m": float,
    "wind_mps": float,
    "wind_from_deg": float,
    "swap_spread_s": float,
    "steps_mode": str,
    **_SITE_TYPES,  # a site's actions, as the fleet's defaults
}
_FLEET_REQUIRED = ("uavs", "speed_mps", "swap_s", "steps")
_NODE_KEYS = {
    "id": int,
    "x_m": float,
    "y_m": float,
    "lat": float,
    "lon": float,
    "period_s": float,
    "name": str,
    **_SITE_TYPES,  # site actions (issue 26)
}
_SITE_KEYS = tuple(_SITE_TYPES)


def _typed(value: Any, kind: type, where: str, key: str) -> Any:
    """Check one value's type; ints are accepted where floats are; bools never pass as numbers."""
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{where}: {key} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ScenarioError(f"{where}: {key} must be finite, got {value}")
        return value
    if kind is int:
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{where}: {key} must be an integer, got {value!r}")
        return value
    if kind is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{where}: {key} must be a string, got {value!r}")
        return value
    raise AssertionError(kind)  # pragma: no cover


def _table(data: Any, spec: Mapping[str, type], where: str, required: Sequence[str] = ()) -> dict[str, Any]:
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: must be a table, got {data!r}")
    unknown = sorted(set(data) - set(spec))
    if unknown:
        raise ScenarioError(f"{where}: unknown key {unknown[0]!r} (known keys: {', '.join(sorted(spec))})")
    missing = [k for k in required if k not in data]
    if missing:
        raise ScenarioError(f"{where}: missing key {missing[0]!r}")
    return {k: _typed(v, spec[k], where, k) for k, v in data.items()}


def _construct(cls, values: dict[str, Any], where: str):
    try:
        return cls(**values)
    except ValueError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


# --------------------------------------------------------------------------- node sources


_POSITION_HINT = "x_m,y_m (metres east/north of the base) or lat,lon"


def _csv_delimiter(header: str) -> str:
    """',' unless the header line is clearly ';'- or tab-separated (spreadsheet exports in many locales)."""
    for d in (";", "\t"):
        if d in header and "," not in header:
            return d
    return ","


def _raw_nodes_from_csv(path: Path) -> list[dict[str, Any]]:
    text = path.read_text(encoding="utf-8-sig")
    header = text.splitlines()[0] if text.strip() else ""
    delim = _csv_delimiter(header)
    reader = csv.DictReader(io.StringIO(text), delimiter=delim)
    if reader.fieldnames is None:
        raise ScenarioError(f"{path}: empty CSV (expected a header id,period_s,x_m,y_m or id,period_s,lat,lon)")
    cols = [c.strip() for c in reader.fieldnames]
    reader.fieldnames = cols
    known = [c for c in cols if c in _NODE_KEYS]
    extra = [c for c in cols if c not in _NODE_KEYS]
    has = set(known)
    missing = [c for c in ("id", "period_s") if c not in has]
    if not ({"x_m", "y_m"} <= has or {"lat", "lon"} <= has):
        missing.append(_POSITION_HINT)
    if missing:
        hint = ""
        if len(cols) == 1 and ";" in cols[0]:
            hint = "; the file looks ';'-separated but its header also has commas: save it as comma-separated CSV"
        elif extra:
            hint = f"; did you mean one of the other columns ({', '.join(repr(c) for c in extra[:6])})?"
        raise ScenarioError(
            f"{path}: column missing from the header: {', '.join(missing)} (the header has: {', '.join(cols) or 'nothing'}; "
            f"needed: id, period_s and {_POSITION_HINT}, optional name){hint}"
        )
    if extra:
        warnings.warn(
            f"{path}: ignoring column(s) {', '.join(repr(c) for c in extra)} (uavplan reads {', '.join(sorted(_NODE_KEYS))})",
            UserWarning,
            stacklevel=5,
        )
    out = []
    bad = _BadRows()
    for lineno, row in enumerate(reader, start=2):
        with bad.row():
            out.append(_csv_record(path, lineno, row, cols, delim))
    bad.raise_if_any()
    return out


class _BadRows:
    """Collects one ``ScenarioError`` per bad row, so that a file's every bad row is reported in one run."""

    LIMIT = 20  # rows listed; the rest are counted

    def __init__(self) -> None:
        self.errors: list[str] = []

    @contextmanager
    def row(self) -> Iterator[None]:
        try:
            yield
        except ScenarioError as exc:
            if str(exc) not in self.errors:  # e.g. a [base] far from every site: said once, not per row
                self.errors.append(str(exc))

    def raise_if_any(self) -> None:
        """One error: as it is. Several: the first, then the others each on a line of its own."""
        if not self.errors:
            return
        shown = self.errors[: self.LIMIT]
        more = len(self.errors) - len(shown)
        text = "\n  ".join(shown) + (f"\n  … and {more} more bad row(s)" if more else "")
        if len(self.errors) > 1:
            text += f"\n  ({len(self.errors)} bad rows in all: fix them and load it again)"
        raise ScenarioError(text)


def _csv_record(path: Path, lineno: int, row: dict, cols: list[str], delim: str) -> dict[str, Any]:
    """One CSV row as a node record (numbers parsed), or the ``ScenarioError`` naming its line."""
    rec: dict[str, Any] = {"_where": f"{path}: line {lineno}"}
    for k, v in row.items():
        if k is None:
            raise ScenarioError(
                f"{path}: line {lineno}: more fields than the header's {len(cols)} columns "
                f"(a '{delim}' inside a value? quote it, or add a column name to the header)"
            )
        if k not in _NODE_KEYS:
            continue  # an extra column, warned about once above
        v = (v or "").strip()
        if v == "":
            continue
        if _NODE_KEYS[k] is str:
            rec[k] = v
            continue
        try:
            num = float(v)
        except ValueError:
            comma = " (a decimal comma? write numbers with a point: 47.5)" if "," in v and delim != "," else ""
            raise ScenarioError(f"{path}: line {lineno}: {k} must be a number, got {v!r}{comma}") from None
        if _NODE_KEYS[k] is int:
            if not num.is_integer():
                raise ScenarioError(f"{path}: line {lineno}: {k} must be an integer, got {v!r}")
            num = int(num)
        rec[k] = num
    return rec


_GEOJSON_PROPS = frozenset({"id", "period_s", "name", *_SITE_KEYS})


def _raw_nodes_from_geojson(path: Path) -> list[dict[str, Any]]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        raise ScenarioError(f"{path}: expected a GeoJSON FeatureCollection")
    out = []
    extra: set[str] = set()
    feats = doc.get("features", [])
    if not isinstance(feats, list):
        raise ScenarioError(f"{path}: features must be a list, got {feats!r}")
    for k, feat in enumerate(feats):
        where = f"{path}: feature {k}"
        if not isinstance(feat, dict):
            raise ScenarioError(f"{where}: must be a Feature object, got {feat!r}")
        geom = feat.get("geometry") or {}
        if not isinstance(geom, dict) or geom.get("type") != "Point":
            raise ScenarioError(
                f"{where}: geometry must be a Point, got {(geom.get('type') if isinstance(geom, dict) else geom)!r}"
            )
        coords = geom.get("coordinates")
        if not isinstance(coords, list) or len(coords) < 2:
            raise ScenarioError(f"{where}: Point needs [lon, lat] coordinates, got {coords!r}")
        props = feat.get("properties") or {}
        if not isinstance(props, dict):
            raise ScenarioError(f"{where}: properties must be an object, got {props!r}")
        extra.update(set(props) - _GEOJSON_PROPS)
        props = {k: v for k, v in props.items() if k in _GEOJSON_PROPS}
        rec = {"_where": where, "lon": coords[0], "lat": coords[1], **props}
        out.append(rec)
    if extra:  # GIS exports carry many properties: read what uavplan needs, say what it ignores
        warnings.warn(
            f"{path}: ignoring propert{'y' if len(extra) == 1 else 'ies'} {', '.join(repr(k) for k in sorted(extra))} "
            f"(uavplan reads {', '.join(sorted(_GEOJSON_PROPS))})",
            UserWarning,
            stacklevel=5,
        )
    return out


# --------------------------------------------------------------------------- loading


def load_scenario(
    path: str | Path,
    *,
    uavs: int | None = None,
    steps: int | str | None = None,
    names: OptionNames = NAMES,
    steps_mode: str | None = None,
) -> Scenario:
    """Read and validate a scenario TOML file (and the node file it names).

    ``uavs``: the fleet size the fleet's rules are checked for (``plan --uavs N``; [fleet] uavs
    itself is kept). ``steps`` replaces [fleet] steps before those checks (``plan --steps``), and
    ``"auto"`` puts the least that holds the largest share (``min_steps``). ``names``: the words
    messages use for those choices. ``steps_mode`` replaces [fleet] steps_mode (``plan --steps-mode``).
    The scenario's hash stays the file's."""
    path = Path(path)
    try:
        raw_bytes = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: is a folder, expected a scenario .toml file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        data = tomllib.loads(raw_bytes.decode("utf-8"))
    except UnicodeDecodeError:
        raise ScenarioError(f"{path}: not a text file (expected TOML)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: invalid TOML: {exc}") from None
    # Hash what is loaded, not the bytes: a comment or a blank line does not change a plan's scenario,
    # every value does. The node file (CSV/GeoJSON) is hashed as it is.
    legacy = hashlib.sha256(raw_bytes)
    toml_hash = hashlib.sha256(_canonical(data)).hexdigest()
    files = [(str(path), toml_hash)]
    nodes_ref = data.get("nodes")
    if isinstance(nodes_ref, str):
        node_path = path.parent / nodes_ref
        try:
            node_bytes = node_path.read_bytes()
        except (OSError, ValueError):
            pass  # reported properly by scenario_from_dict
        else:
            legacy.update(node_bytes)
            files.append((str(node_path), hashlib.sha256(node_bytes).hexdigest()))
    zones_ref = data.get("zones")
    if isinstance(zones_ref, str):
        zone_path = path.parent / zones_ref
        try:
            zone_bytes = zone_path.read_bytes()
        except (OSError, ValueError):
            pass  # reported properly by scenario_from_dict
        else:
            files.append((str(zone_path), hashlib.sha256(zone_bytes).hexdigest()))
    combined = hashlib.sha256("".join(h for _, h in files).encode()).hexdigest()
    scen = scenario_from_dict(
        data,
        where=str(path),
        base_dir=path.parent,
        source=str(path),
        source_hash=combined,
        uavs=uavs,
        steps=steps,
        names=names,
        steps_mode=steps_mode,
    )
    return scen.replace(source_files=tuple(files), legacy_hash=legacy.hexdigest())


def _canonical(data: Any) -> bytes:
    """The parsed TOML as canonical JSON (sorted keys): equal for files that differ only in comments and layout."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"), default=str, allow_nan=True).encode("utf-8")


def scenario_from_dict(
    data: dict[str, Any],
    where: str = "scenario",
    base_dir: str | Path = ".",
    source: str = "",
    source_hash: str = "",
    uavs: int | None = None,
    steps: int | str | None = None,
    names: OptionNames = NAMES,
    steps_mode: str | None = None,
) -> Scenario:
    """Validate a scenario given as the parsed TOML dictionary (``uavs``, ``steps``, ``steps_mode``: as
    ``load_scenario``'s)."""
    _check_top_level(data, where)
    name = _typed(data.get("name", Path(where).stem), str, where, "name")
    bases: tuple[Base, ...] = ()
    if "bases" in data:
        bases = _bases_from(data["bases"], where)
        base = bases[0]
    else:
        base = _base_from(data["base"], where)
    pool = None
    raw_fleet = data["fleet"]
    if "uavs" in data:
        from uavplan.model.timing import TIMING_KINDS

        if not bases:
            base = replace(base, id="base")
        pool = uavs_from_tables(data["uavs"], where, [b.id for b in (bases or (base,))], TIMING_KINDS)
    if pool is not None or bases:
        raw_fleet = _fleet_defaults_from_roster(raw_fleet, pool, bases or (base,), where)
    fleet = _fleet_from(raw_fleet, where)
    if steps_mode is not None:
        if steps_mode not in STEPS_MODES:
            raise ScenarioError(f"{names.steps_mode} must be one of {', '.join(STEPS_MODES)}, got {steps_mode!r}")
        fleet = replace(fleet, steps_mode=steps_mode)
    steps_label = "[fleet] steps"
    if steps is not None and steps != "auto":
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 3:
            raise ScenarioError(
                f"{names.steps} must be a whole number >= 3 (the base at both ends and at least one node) or 'auto', got {steps!r}"
            )
        fleet = replace(fleet, steps=steps)
        steps_label = names.steps

    ptypes = {fl.name: type(fl.default) for fl in fields(PlannerParams)}
    pvals = _table(data.get("planner", {}), ptypes, f"{where}: [planner]")
    if fleet.swap_spread_s is not None and "min_slack_s" not in pvals:
        pvals["min_slack_s"] = fleet.swap_spread_s  # plan for the crew's spread unless told otherwise
    planner = _construct(PlannerParams, pvals, where)

    timing_table = data.get("timing", {})
    if not isinstance(timing_table, dict):
        raise ScenarioError(f"{where}: [timing] must be a table, got {timing_table!r}")
    timing = timing_from_config(fleet.timing, timing_table, where)
    refusal, _ = wind_check(fleet.wind, fleet.speed_mps, timing)
    if refusal:
        raise ScenarioError(f"{where}: {refusal}")

    raw_nodes = _raw_node_records(data["nodes"], where, Path(base_dir))
    airspace = airspace_from_dict(data, where, Path(base_dir), _plane(base.lat, base.lon))
    scen = Scenario(
        name=name,
        base=base,
        fleet=fleet,
        planner=planner,
        nodes=_nodes_from_records(raw_nodes, base, where, fleet, bases),
        timing=timing,
        timing_table=dict(timing_table),
        source=source,
        source_hash=source_hash,
        airspace=airspace,
        bases=bases,
        pool=pool,
    )
    if bases or pool is not None:
        scen = _with_roster(scen, where, uavs)
    check_airspace(scen, where)
    if steps == "auto":
        scen = scen.replace(fleet=replace(fleet, steps=min_steps(len(scen.nodes), fleet.uavs if uavs is None else uavs)))
    check_fleet_fits(scen, where, uavs=uavs, steps_label=steps_label, names=names)
    _warn_odd(scen, where)
    return scen


def _check_top_level(data: dict[str, Any], where: str) -> None:
    """Only known top-level keys, and [base], [fleet] and nodes present (a misplaced key is named)."""
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ScenarioError(f"{where}: unknown key {unknown[0]!r} (known top-level keys: {', '.join(sorted(_TOP_KEYS))})")
    if "base" in data and "bases" in data:
        raise ScenarioError(f"{where}: give [base] (one base) or [[bases]] (several), not both")
    for key in ("base", "fleet", "nodes"):
        if key == "base" and "bases" in data:
            continue
        if key not in data:
            stray = [t for t, v in data.items() if isinstance(v, dict) and key in v]
            if stray:
                raise ScenarioError(
                    f"{where}: [{stray[0]}] has a key {key!r}: a top-level {key} = … must come before the first "
                    f"[table] header (TOML puts it inside the table above it)"
                )
            raise ScenarioError(
                f"{where}: missing [{key}]"
                if key != "nodes"
                else f'{where}: missing nodes ([[nodes]] tables or nodes = "file.csv")'
            )


def _base_from(table: Any, where: str) -> Base:
    pads = None
    if isinstance(table, dict) and "pads" in table:
        pads = _pads_from(table["pads"], where)
        table = {k: v for k, v in table.items() if k != "pads"}
    b = _table(table, {**_BASE_KEYS, "pads": list}, f"{where}: [base]", required=("lat", "lon"))
    if not -90 <= b["lat"] <= 90:
        raise ScenarioError(f"{where}: [base] lat must be in [-90, 90], got {b['lat']}{_swapped_range_hint(b['lat'], b['lon'])}")
    if not -180 <= b["lon"] <= 180:
        raise ScenarioError(f"{where}: [base] lon must be in [-180, 180], got {b['lon']}")
    return Base(**b, pads=pads)


_BASES_KEYS = {**_BASE_KEYS, "id": str, "max_uavs": int, "swap_s": float}


def _bases_from(raw: Any, where: str) -> tuple[Base, ...]:
    """``[[bases]]``: each a [base] with an ``id`` (distinct), optional ``max_uavs`` (> 0) and ``swap_s`` (>= 0)."""
    if not isinstance(raw, list) or not raw or not all(isinstance(t, dict) for t in raw):
        raise ScenarioError(f"{where}: bases must be [[bases]] tables (one per base), got {raw!r}")
    out: list[Base] = []
    seen: dict[str, int] = {}
    for k, t in enumerate(raw, start=1):
        w = f"{where}: [[bases]] #{k}"
        if "id" not in t:
            raise ScenarioError(f"{w}: missing key 'id' (the base's name, e.g. id = \"north\"; [[uavs]] base = … names it)")
        pads = _pads_from(t["pads"], w) if "pads" in t else None
        v = _table({kk: vv for kk, vv in t.items() if kk != "pads"}, _BASES_KEYS, w, required=("id", "lat", "lon"))
        w = f"{where}: [[bases]] #{k} ({v['id']!r})"
        if not v["id"].strip():
            raise ScenarioError(f"{w}: id must not be empty")
        if v["id"] in seen:
            raise ScenarioError(f"{w}: duplicate base id {v['id']!r} (first at [[bases]] #{seen[v['id']]})")
        seen[v["id"]] = k
        if not -90 <= v["lat"] <= 90:
            raise ScenarioError(f"{w}: lat must be in [-90, 90], got {v['lat']}{_swapped_range_hint(v['lat'], v['lon'])}")
        if not -180 <= v["lon"] <= 180:
            raise ScenarioError(f"{w}: lon must be in [-180, 180], got {v['lon']}")
        if "max_uavs" in v and v["max_uavs"] <= 0:
            raise ScenarioError(f"{w}: max_uavs must be > 0 (the UAVs the base can hold), got {v['max_uavs']}")
        if "swap_s" in v and not (math.isfinite(v["swap_s"]) and v["swap_s"] >= 0):
            raise ScenarioError(f"{w}: swap_s must be a finite number of seconds >= 0, got {v['swap_s']}")
        if pads is not None and v.get("max_uavs") is not None and len(pads) < v["max_uavs"]:
            raise ScenarioError(f"{w}: pads lists {len(pads)} pad(s) for max_uavs = {v['max_uavs']}; add pads or lower max_uavs")
        out.append(Base(**v, pads=pads))
    first = out[0]
    plane = _plane(first.lat, first.lon)
    for k, b in enumerate(out[1:], start=2):
        d = float(math.hypot(*plane.to_local(b.lat, b.lon)))
        if d > MAX_NODE_DISTANCE_M:
            raise ScenarioError(
                f"{where}: [[bases]] #{k} ({b.id!r}) is {d / 1000:.1f} km from the first base ({first.id!r}), beyond the "
                f"{MAX_NODE_DISTANCE_M / 1000:.0f} km one plane holds; plan the two areas apart"
            )
    return tuple(out)


def _fleet_defaults_from_roster(raw_fleet: Any, pool: Sequence[UavSpec] | None, bases: Sequence[Base], where: str) -> Any:
    """[fleet] with [[uavs]] or [[bases]]: ``uavs`` may be left out with [[uavs]] (the roster's size; given, it must
    be that), ``speed_mps`` when every UAV gives its own, ``swap_s`` when every base does."""
    if not isinstance(raw_fleet, dict):
        return raw_fleet
    out = dict(raw_fleet)
    if "swap_s" not in out and all(b.swap_s is not None for b in bases):
        out["swap_s"] = bases[0].swap_s
    if pool is None:
        return out
    if "uavs" in out and isinstance(out["uavs"], int) and out["uavs"] != len(pool):
        raise ScenarioError(
            f"{where}: [fleet] uavs = {out['uavs']} but [[uavs]] lists {len(pool)} UAV(s); leave uavs out of [fleet] "
            f"(the roster is the fleet), or plan fewer UAVs (uavs N)"
        )
    out.setdefault("uavs", len(pool))
    if "speed_mps" not in out and all(s.speed_mps is not None for s in pool):
        out["speed_mps"] = pool[0].speed_mps
    return out


def _roster_timing(scen: "Scenario", name: str | None) -> TimingModel:
    """The timing model ``name`` with the scenario's [timing] table when it suits it (a "paper" table suits "paper" only)."""
    key = ("timing", name)
    got = scen._views.get(key)
    if got is None:
        same = (name == "paper") == (scen.fleet.timing == "paper")
        got = timing_from_config(name, scen.timing_table if same else {}, scen.source or scen.name)
        scen._views[key] = got
    return got


def base_demand(scen: "Scenario", node_ids=None) -> np.ndarray:
    """Each base's share of the work: over the sites nearest it, the time out and back at the [fleet] speed per
    second of period (what ``spread`` divides the UAVs by)."""
    bases = scen.all_bases
    bxy = np.asarray([scen.base_xy(b) for b in bases], dtype=float)
    nodes = scen.nodes if node_ids is None else [scen.node(i) for i in node_ids]
    xy = np.asarray([(n.x_m, n.y_m) for n in nodes], dtype=float).reshape(-1, 2)
    d = np.hypot(*(xy[:, None, :] - bxy[None, :, :]).transpose(2, 0, 1))
    near = np.argmin(d, axis=1)
    per = np.asarray([n.period_s for n in nodes], dtype=float)
    work = (2.0 * d[np.arange(len(nodes)), near] / scen.fleet.speed_mps + 10.0) / per
    return np.bincount(near, weights=work, minlength=len(bases))


def base_caps(scen: "Scenario") -> list[int]:
    """How many UAVs each base can fly: its max_uavs, and with [[uavs]] no more than the roster puts there."""
    caps = []
    for b in scen.all_bases:
        c = b.max_uavs if b.max_uavs is not None else len(scen.nodes)
        if scen.pool is not None:
            c = min(c, sum(1 for s in scen.pool if s.base == b.id))
        caps.append(int(c))
    return caps


def crew_of(scen: "Scenario", counts: Sequence[int]) -> tuple[UavSpec, ...]:
    """The UAVs that fly with ``counts[k]`` at base k: the roster's first there (its order), or, without [[uavs]],
    UAVs of the [fleet]'s kind numbered 1, 2, … base by base, each on the next slot of its base."""
    bases = scen.all_bases
    if scen.pool is not None:
        out = []
        for b, c in zip(bases, counts):
            out += [s for s in scen.pool if s.base == b.id][: int(c)]
        return tuple(sorted(out, key=lambda s: s.id))
    specs = [UavSpec(id=0, base=b.id) for b, c in zip(bases, counts) for _ in range(int(c))]
    specs = [replace(sp, id=k) for k, sp in enumerate(specs, start=1)]
    return assign_slots(
        specs, {b.id: (len(b.pads) if b.pads is not None else None) for b in bases}, {b.id: b.max_uavs for b in bases}
    )


def choose_crew(scen: "Scenario", N: int) -> tuple[UavSpec, ...]:
    """A crew of ``N`` UAVs spread over the bases by their work (``base_demand``, ``spread``) within their places."""
    counts = spread(base_demand(scen), N, base_caps(scen), scen.source or scen.name)
    return crew_of(scen, counts)


def check_roster_pads(scen: "Scenario", where: str) -> None:
    """No two UAVs of a roster land closer than MIN_PAD_SPACING_M (two bases on top of one another, or pads that
    overlap another base's)."""
    ids = scen.uav_ids()
    if len(ids) < 2:
        return
    xy = np.asarray([scen.pad_xy(u) for u in ids], dtype=float)
    dist = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    dist[np.tril_indices(len(ids))] = np.inf
    i, j = np.unravel_index(int(np.argmin(dist)), dist.shape)
    if dist[i, j] < MIN_PAD_SPACING_M:
        a, b = scen.spec(ids[i]), scen.spec(ids[j])
        raise ScenarioError(
            f"{where}: UAV {a.id} (base {a.base!r}) and UAV {b.id} (base {b.base!r}) would land {dist[i, j]:.2f} m apart, "
            f"closer than {MIN_PAD_SPACING_M:g} m; move a base or give its pads"
        )


def _with_roster(scen: "Scenario", where: str, uavs: int | None) -> "Scenario":
    """The scenario with its roster: [[uavs]] as given (checked against max_uavs), else [fleet] uavs of the [fleet]'s
    kind spread over the bases; every UAV's speed checked against the wind."""
    bases = scen.all_bases
    if scen.pool is not None:
        pads_of = {b.id: (len(b.pads) if b.pads is not None else None) for b in bases}
        pool = assign_slots(scen.pool, pads_of, {b.id: b.max_uavs for b in bases})
        for b in bases:
            here = [s.id for s in pool if s.base == b.id]
            if b.max_uavs is not None and len(here) > b.max_uavs:
                raise ScenarioError(
                    f"{where}: base {b.id!r} has max_uavs = {b.max_uavs} but [[uavs]] puts {len(here)} UAVs there "
                    f"({', '.join(map(str, here))}); move some to another base, or raise max_uavs"
                )
            if b.pads is not None and len(here) > len(b.pads):
                raise ScenarioError(f"{where}: base {b.id!r} lists {len(b.pads)} pad(s) for its {len(here)} UAVs; add pads")
        scen = scen.replace(pool=pool).with_crew(pool)
    else:
        if len(bases) == 1 and bases[0].max_uavs is not None and scen.fleet.uavs > bases[0].max_uavs:
            raise ScenarioError(
                f"{where}: [fleet] uavs = {scen.fleet.uavs} is more than base {bases[0].id!r}'s max_uavs = {bases[0].max_uavs}"
            )
        scen = scen.with_crew(choose_crew(scen, scen.fleet.uavs))
    check_roster_pads(scen, where)
    for s in scen.roster:
        v = scen.for_uav(s.id)
        refusal, _ = wind_check(v.fleet.wind, v.fleet.speed_mps, v.timing)
        if refusal:
            raise ScenarioError(f"{where}: UAV {s.id}: {refusal}")
    return scen


def _pads_from(raw: Any, where: str) -> tuple[tuple[float, float], ...]:
    """``[base] pads = [[east_m, north_m], …]``: finite offsets within MAX_PAD_DISTANCE_M of the base, no two
    closer than MIN_PAD_SPACING_M. Pad k (1-based) is UAV k's."""
    w = f"{where}: [base] pads"
    if not isinstance(raw, list) or not raw:
        raise ScenarioError(f"{w} must be a non-empty list of [east_m, north_m] offsets from the base, got {raw!r}")
    pads: list[tuple[float, float]] = []
    for k, p in enumerate(raw, start=1):
        ok = isinstance(p, list) and len(p) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in p)
        if not ok:
            raise ScenarioError(f"{w}: pad {k} must be [east_m, north_m] (two numbers, metres from the base), got {p!r}")
        e, n = float(p[0]), float(p[1])
        if not (math.isfinite(e) and math.isfinite(n)):
            raise ScenarioError(f"{w}: pad {k} = {p!r}: east_m and north_m must be finite")
        d = math.hypot(e, n)
        if d > MAX_PAD_DISTANCE_M:
            raise ScenarioError(
                f"{w}: pad {k} = [{e:g}, {n:g}] is {d:.1f} m from the base, more than {MAX_PAD_DISTANCE_M:g} m "
                f"(pads are offsets in metres east and north of the base: a unit mistake?)"
            )
        pads.append((e, n))
    xy = np.asarray(pads)
    dist = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    dist[np.tril_indices(len(pads))] = np.inf
    i, j = np.unravel_index(int(np.argmin(dist)), dist.shape)
    if dist[i, j] < MIN_PAD_SPACING_M:
        raise ScenarioError(
            f"{w}: pad {i + 1} = [{pads[i][0]:g}, {pads[i][1]:g}] and pad {j + 1} = [{pads[j][0]:g}, {pads[j][1]:g}] are "
            f"{dist[i, j]:.2f} m apart, closer than {MIN_PAD_SPACING_M:g} m"
        )
    return tuple(pads)


def check_pads(scen: Scenario, where: str, uavs: int | None = None) -> None:
    """Every UAV of a fleet of ``uavs`` (default: the scenario's) has a pad of its own."""
    n = scen.fleet.uavs if uavs is None else uavs
    pads = scen.base.pads
    if pads is not None and len(pads) < n:
        raise ScenarioError(
            f"{where}: [base] pads gives {len(pads)} pad(s) for {n} UAVs: each UAV takes off and lands on its own pad "
            f"(UAV n on pad n); add {n - len(pads)} more, or fly fewer UAVs"
        )


def _fleet_from(raw_fleet: Any, where: str) -> Fleet:
    """The [fleet] table as a Fleet; ``wind_from_deg = "any"`` becomes None (the worst case per leg)."""
    if isinstance(raw_fleet, dict) and isinstance(raw_fleet.get("wind_from_deg"), str):
        if raw_fleet["wind_from_deg"].strip().lower() != "any":
            raise ScenarioError(
                f"{where}: [fleet] wind_from_deg must be a number of degrees (where the wind blows from, 270 = west) "
                f'or "any", got {raw_fleet["wind_from_deg"]!r}'
            )
        raw_fleet = {k: v for k, v in raw_fleet.items() if k != "wind_from_deg"}
    f = _table(raw_fleet, _FLEET_KEYS, f"{where}: [fleet]", required=_FLEET_REQUIRED)
    if "wind_from_deg" in f and not f.get("wind_mps"):
        warnings.warn(
            f"{where}: [fleet] wind_from_deg = {f['wind_from_deg']:g} has no effect without wind_mps > 0",
            UserWarning,
            stacklevel=3,
        )
    return _construct(Fleet, f, where)


def _raw_node_records(raw: Any, where: str, base_dir: Path) -> list[dict[str, Any]]:
    """The node records, each with its ``_where`` (for messages), from [[nodes]] tables or the file ``nodes`` names."""
    if isinstance(raw, str):
        npath = base_dir / raw
        if not npath.is_file():
            raise ScenarioError(f"{where}: nodes file {raw!r} not found (looked for {npath})")
        suffix = npath.suffix.lower()
        try:
            if suffix == ".csv":
                raw_nodes = _raw_nodes_from_csv(npath)
            elif suffix in (".geojson", ".json"):
                raw_nodes = _raw_nodes_from_geojson(npath)
            else:
                raise ScenarioError(f"{where}: nodes file {raw!r} must be .csv or .geojson, got {suffix or 'no extension'}")
        except UnicodeDecodeError:
            raise ScenarioError(f"{npath}: not a text file") from None
    elif isinstance(raw, list):
        raw_nodes = []
        for k, rec in enumerate(raw):
            if not isinstance(rec, dict):
                raise ScenarioError(f"{where}: nodes[{k}] must be a table, got {rec!r}")
            raw_nodes.append({"_where": f"{where}: [[nodes]] #{k + 1}", **rec})
    else:
        raise ScenarioError(f"{where}: nodes must be [[nodes]] tables or a file name, got {raw!r}")
    if not raw_nodes:
        raise ScenarioError(f"{where}: no nodes")
    return raw_nodes


def _nodes_from_records(
    raw_nodes: list[dict[str, Any]], base: Base, where: str, fleet: Fleet | None = None, bases: Sequence[Base] = ()
) -> tuple[Node, ...]:
    """Validate each node record (ids unique, one position, within reach of the base) into a ``Node``."""
    plane = _plane(base.lat, base.lon)
    others = [(float(a), float(b)) for a, b in (plane.to_local(bb.lat, bb.lon) for bb in bases[1:])]
    nodes = []
    seen: dict[int, str] = {}
    # The sites that have a valid lat/lon, to name [base] when it is the one far from all of them.
    raw_nodes_ll = [
        (float(r["lat"]), float(r["lon"]))
        for r in raw_nodes
        if all(
            isinstance(r.get(k), (int, float)) and not isinstance(r.get(k), bool) and math.isfinite(r[k]) for k in ("lat", "lon")
        )
        and -90 <= r["lat"] <= 90
        and -180 <= r["lon"] <= 180
    ]
    bad = _BadRows()
    for rec in raw_nodes:
        with bad.row():
            node = _node_from_record(rec, seen, plane, base, raw_nodes_ll, where, fleet, others)
            nodes.append(node)
    bad.raise_if_any()
    return tuple(nodes)


def _node_from_record(
    rec: dict[str, Any],
    seen: dict[int, str],
    plane: LocalPlane,
    base: Base,
    raw_nodes_ll: list,
    where: str,
    fleet: Fleet | None = None,
    others: Sequence[tuple[float, float]] = (),
) -> Node:
    """One node record validated into a ``Node`` (its id noted in ``seen``), or the ``ScenarioError`` naming it."""
    rwhere = rec.pop("_where")
    if "id" in rec and isinstance(rec["id"], int) and not isinstance(rec["id"], bool):
        rwhere = f"{rwhere} (node {rec['id']})"
    v = _table(rec, _NODE_KEYS, rwhere, required=("id", "period_s"))
    if v["period_s"] <= 0:
        raise ScenarioError(f"{rwhere}: period_s must be > 0, got {v['period_s']:g}")
    if v["id"] <= 0:
        raise ScenarioError(f"{rwhere}: id must be a positive integer, got {v['id']}")
    if v["id"] in seen:
        raise ScenarioError(f"{rwhere}: duplicate node id {v['id']} (first at {seen[v['id']]})")
    seen[v["id"]] = rwhere
    x, y, lat, lon = _node_position(v, rwhere, plane)
    _check_node_distance(x, y, lat, lon, "lat" in v, rwhere, base, raw_nodes_ll, where, others)
    actions = _site_actions(v, fleet, float(lat), float(lon), rwhere)
    try:
        return Node(
            id=v["id"],
            x_m=float(x),
            y_m=float(y),
            lat=float(lat),
            lon=float(lon),
            period_s=v["period_s"],
            name=v.get("name", ""),
            **actions,
        )
    except ValueError as exc:
        raise ScenarioError(f"{rwhere}: {exc}") from None


def _site_actions(v: dict[str, Any], fleet: Fleet | None, lat: float, lon: float, rwhere: str) -> dict[str, Any]:
    """The site's action values (issue 26): its own, else the [fleet] defaults; a point to face becomes its heading.

    Refuses a bad value naming the key and the value (``ScenarioError`` with ``rwhere``)."""
    from uavplan.model.geo import bearing_deg, distance_m

    out: dict[str, Any] = {}
    for k in SITE_ACTION_KEYS:
        if k in v:
            out[k] = v[k]
        elif fleet is not None and getattr(fleet, k) is not None and not (k == "heading_deg" and "face_lat" in v):
            out[k] = getattr(fleet, k)
    own_face = "face_lat" in v or "face_lon" in v
    face = (v.get("face_lat"), v.get("face_lon")) if own_face else (None, None)
    if own_face and "heading_deg" in v:
        raise ScenarioError(f"{rwhere}: give heading_deg ({v['heading_deg']:g}) or a point to face (face_lat/face_lon), not both")
    problem = _face_problem(face[0], face[1], None)
    if problem:
        raise ScenarioError(f"{rwhere}: {problem}")
    if not own_face and "heading_deg" not in v and fleet is not None and fleet.face_lat is not None:
        face = (fleet.face_lat, fleet.face_lon)
    if face[0] is not None and face[1] is not None:
        if distance_m(lat, lon, face[0], face[1]) < MIN_NODE_DISTANCE_M:
            raise ScenarioError(
                f"{rwhere}: the point to face (face_lat {face[0]:g}, face_lon {face[1]:g}) is the site itself: no heading to it"
            )
        out["heading_deg"] = float(bearing_deg(lat, lon, face[0], face[1])) % 360.0
    if "photos" in v and out.get("action") != "photo":
        raise ScenarioError(
            f'{rwhere}: photos = {v["photos"]} needs action = "photo" (the action is {out.get("action") or "none"!r})'
        )
    if "photos" not in v and out.get("action") != "photo":
        out.pop("photos", None)  # a [fleet] photos default applies only to the photo sites
    problem = site_action_problem(
        out.get("dwell_s"), out.get("action"), out.get("photos"), out.get("gimbal_pitch_deg"), out.get("heading_deg")
    )
    if problem:
        raise ScenarioError(f"{rwhere}: {problem}")
    return out


def _node_position(v: dict[str, Any], rwhere: str, plane: LocalPlane) -> tuple[float, float, float, float]:
    """(x, y, lat, lon) of a node given as x_m/y_m or as lat/lon (exactly one of the two)."""
    has_xy = "x_m" in v or "y_m" in v
    has_ll = "lat" in v or "lon" in v
    if has_xy and has_ll:
        raise ScenarioError(f"{rwhere}: give either x_m/y_m or lat/lon, not both")
    if has_xy:
        if "x_m" not in v or "y_m" not in v:
            raise ScenarioError(f"{rwhere}: missing key {'y_m' if 'x_m' in v else 'x_m'!r}")
        x, y = v["x_m"], v["y_m"]
        lat, lon = plane.to_geo(x, y)
    elif has_ll:
        if "lat" not in v or "lon" not in v:
            raise ScenarioError(f"{rwhere}: missing key {'lon' if 'lat' in v else 'lat'!r}")
        lat, lon = v["lat"], v["lon"]
        if not -90 <= lat <= 90:
            raise ScenarioError(f"{rwhere}: lat must be in [-90, 90], got {lat}{_swapped_range_hint(lat, lon)}")
        if not -180 <= lon <= 180:
            raise ScenarioError(f"{rwhere}: lon must be in [-180, 180], got {lon}")
        x, y = plane.to_local(lat, lon)
    else:
        raise ScenarioError(f"{rwhere}: missing position (x_m and y_m, or lat and lon)")
    return x, y, lat, lon


def _check_node_distance(
    x: float,
    y: float,
    lat: float,
    lon: float,
    has_ll: bool,
    rwhere: str,
    base: Base,
    raw_nodes_ll: list[tuple[float, float]],
    where: str,
    others: Sequence[tuple[float, float]] = (),
) -> None:
    """A node lies between MIN_NODE_DISTANCE_M and MAX_NODE_DISTANCE_M from the base (a far one names a likely swap);
    with several bases, from the nearest."""
    dist = min([math.hypot(x, y)] + [math.hypot(x - bx, y - by) for bx, by in others])
    if not math.isfinite(dist):
        raise ScenarioError(f"{rwhere}: position does not project to finite metres (lat {lat}, lon {lon})")
    if dist > MAX_NODE_DISTANCE_M:
        odd = _base_odd_one_out(base, raw_nodes_ll)
        if odd:
            raise ScenarioError(f"{where}: {odd}")
        hint = _swapped_node_hint(base, lat, lon) if has_ll else ""
        raise ScenarioError(
            f"{rwhere}: {dist / 1000:.1f} km from the base, beyond the {MAX_NODE_DISTANCE_M / 1000:.0f} km limit{hint}"
        )
    if dist < MIN_NODE_DISTANCE_M:
        raise ScenarioError(
            f"{rwhere}: at the base ({dist:.2f} m away); a node must be at least {MIN_NODE_DISTANCE_M:.0f} m from it"
        )


def _swapped_range_hint(lat: float, lon: float) -> str:
    """' (lat/lon swapped? …)' when exchanging an out-of-range lat with its lon gives a valid point."""
    if -90 <= lon <= 90 and -180 <= lat <= 180:
        return f" (lat/lon swapped? lat = {lon}, lon = {lat} would be valid)"
    return ""


def _swapped_node_hint(base: Base, lat: float, lon: float) -> str:
    """'; lat/lon swapped? …' when this site, with lat and lon exchanged, lies within the distance limit."""
    from uavplan.model.geo import distance_m

    if -90 <= lon <= 90 and -180 <= lat <= 180:
        d = distance_m(base.lat, base.lon, lon, lat)
        if d <= MAX_NODE_DISTANCE_M:
            return f"; lat/lon swapped? exchanged (lat = {lon}, lon = {lat}) it would be {d / 1000:.1f} km from the base"
    return ""


def _base_odd_one_out(base: Base, points: list[tuple[float, float]]) -> str | None:
    """A message pointing at [base] when most sites are far from it but close to each other (a swapped or mistyped base)."""
    from uavplan.model.geo import distance_m

    if not points:
        return None
    far = [p for p in points if distance_m(base.lat, base.lon, *p) > MAX_NODE_DISTANCE_M]
    if 2 * len(far) < len(points):
        return None
    lats = sorted(p[0] for p in points)
    lons = sorted(p[1] for p in points)
    centre = (lats[len(lats) // 2], lons[len(lons) // 2])
    spread = max(distance_m(*centre, *p) for p in points)
    if spread > MAX_NODE_DISTANCE_M:
        return None
    away = distance_m(base.lat, base.lon, *centre)
    msg = (
        f"[base] is the odd one out: lat/lon swapped? the base (lat {base.lat}, lon {base.lon}) is {away / 1000:.0f} km "
        f"from the sites, which lie within {spread / 1000:.1f} km of each other"
    )
    if -90 <= base.lon <= 90:
        d = distance_m(base.lon, base.lat, *centre)
        if d <= MAX_NODE_DISTANCE_M:
            return msg + f"; exchanged ([base] lat = {base.lon}, lon = {base.lat}) it is {d / 1000:.1f} km from them"
    return msg + "; check [base] lat and lon"


def check_airspace(scen: Scenario, where: str) -> None:
    """The base, every pad, site and rally point clear of the keep-out zones (with their margins) and inside the
    keep-in area; every site reachable from the base around the zones (issue 25)."""
    geom = scen.airspace_geometry()
    if geom is None:
        return
    assert scen.airspace is not None
    points: list[tuple[str, float, float, str]] = [("the base", 0.0, 0.0, "move the base")]
    pts, pad_rows = scen.leg_points()
    for k, b in enumerate(scen.all_bases[1:], start=1):
        points.append((f"base {b.id!r}", float(pts[pad_rows[-k], 0]), float(pts[pad_rows[-k], 1]), "move the base"))
    for u, row in pad_rows.items():
        if u < 0:
            continue
        points.append((f"UAV {u}'s landing pad", float(pts[row, 0]), float(pts[row, 1]), "move the pad ([base] pads)"))
    for n in scen.nodes:
        label = f"node {n.id}" + (f" ({n.name})" if n.name else "")
        points.append((label, n.x_m, n.y_m, "move the site"))
    plane = scen.plane
    for k, r in enumerate(scen.airspace.rally, start=1):
        x, y = plane.to_local(r.lat, r.lon)
        points.append((f"rally point {k}" + (f" ({r.name})" if r.name else ""), float(x), float(y), "move the rally point"))
    for label, x, y, fix in points:
        bad = geom.conflict(x, y)
        if bad is not None:
            zone, why = bad
            more = f", or reduce its margin_m ({zone.margin_m:g} m)" if "margin" in why else ""
            raise ScenarioError(f"{where}: {label} {why} ({zone.where}); {fix}{more}")
    legs = scen.legs()
    assert legs is not None
    _, pad_rows = scen.leg_points()
    first_site = 1 + len(pad_rows)
    out = legs.length[0, first_site:]
    for miss in np.flatnonzero(~np.isfinite(out)).tolist():
        node = scen.nodes[miss]
        raise ScenarioError(
            f"{where}: node {node.id}{f' ({node.name})' if node.name else ''} cannot be reached from the base: every path to it "
            f"crosses a keep-out zone or leaves the keep-in area (with their margins); move the site, or reduce margin_m"
        )
    for u, row in pad_rows.items():
        if u < 0:
            continue
        if not np.all(np.isfinite(legs.length[row, first_site:])):
            raise ScenarioError(f"{where}: UAV {u}'s landing pad cannot reach every site around the zones; move the pad")


def min_steps(n_nodes: int, uavs: int) -> int:
    """The least steps per cycle that holds ``n_nodes`` nodes over ``uavs`` UAVs: the largest share once, the base at
    both ends. Only a lower bound: a site whose period is shorter than a cycle needs more visits (``plan --steps auto``)."""
    return max(3, math.ceil(n_nodes / max(1, uavs)) + 2)


def check_fleet_fits(
    scen: Scenario,
    where: str = "scenario",
    uavs: int | None = None,
    steps: int | None = None,
    steps_label: str = "[fleet] steps",
    names: OptionNames = NAMES,
) -> None:
    """The scenario-level rules that depend on the fleet: UAV count, steps, unservable nodes."""
    n = len(scen.nodes)
    uavs = scen.fleet.uavs if uavs is None else uavs
    steps = scen.fleet.steps if steps is None else steps
    if not scen.multi:
        check_pads(scen, where, uavs)
    if uavs > n:
        raise ScenarioError(f"{where}: more UAVs ({uavs}) than nodes ({n}); every UAV needs at least one node")
    if steps > 3 and 2 * uavs > n and not scen.fleet.per_uav_steps:
        raise ScenarioError(
            f"{where}: {uavs} UAV{'s need' if uavs > 1 else ' needs'} at least {2 * uavs} nodes with steps = {steps}: a UAV with one node "
            f"cannot fill {steps - 2} interior steps without visiting it twice in a row (there are {n} nodes)"
        )
    share = math.ceil(n / uavs)
    if share + 2 > steps:
        raise ScenarioError(
            f"{where}: {steps_label} = {steps} is too small: {n} nodes over {uavs} UAV(s) gives a UAV "
            f"{share} nodes, which needs steps >= {share + 2} (base at both ends, each node once). That is the least "
            f"that fits, not always one that meets the periods (a site due more often than a cycle takes needs more "
            f"visits): {names.steps_search} finds the least steps that meets every period"
        )
    if scen.multi:
        bad_multi = unservable_roster_nodes(scen)
        if bad_multi:
            node, need, who = bad_multi[0]
            more = f" (and {len(bad_multi) - 1} more node(s))" if len(bad_multi) > 1 else ""
            raise ScenarioError(
                f"{where}: node {node.id}{f' ({node.name})' if node.name else ''} can never be served: its period_s is "
                f"{node.period_s:g} s but no UAV of any base can revisit it that often; the closest is {who}, whose "
                f"shortest revisit (out, back and its battery swap) is {need:.1f} s{more}"
            )
        return
    bad = unservable_nodes(scen)
    if bad:
        node, need = bad[0]
        more = f" (and {len(bad) - 1} more node(s))" if len(bad) > 1 else ""
        raise ScenarioError(
            f"{where}: node {node.id} can never be served: its period_s is {node.period_s:g} s but the shortest "
            f"possible revisit (out, back and the {scen.swap_total_s:g} s battery swap) is {need:.1f} s{more}"
        )


def unservable_roster_nodes(scen: Scenario) -> list[tuple[Node, float, str]]:
    """With a roster: the nodes no UAV of any base can revisit within their period, each with the shortest revisit
    of the UAV that comes closest and its name. The UAVs weighed are the [[uavs]] listed, else one UAV of the
    [fleet]'s kind at each base that may hold one."""
    if scen.pool is not None:
        cands = [(scen.with_crew(scen.pool), s.id, f"UAV {s.id} (base {s.base!r})") for s in scen.pool]
    else:
        cands = []
        for b, cap in zip(scen.all_bases, base_caps(scen)):
            if cap > 0:
                cands.append((scen.with_crew((UavSpec(id=1, base=b.id),)), 1, f"a UAV at base {b.id!r}"))
    best = np.full(len(scen.nodes), np.inf)
    who = [""] * len(scen.nodes)
    for sc, u, label in cands:
        v = sc.for_uav(u)
        bound = v.bind_timing(uav_id=u, altitude_m=v.fleet.cruise_altitude_m(u))
        need = np.asarray(bound.round_trip_lower_bound_s(), dtype=np.float64) + v.swap_total_s
        for j in np.flatnonzero(need < best):
            best[j], who[j] = need[j], label
    return [(nd, float(best[j]), who[j]) for j, nd in enumerate(scen.nodes) if nd.period_s < best[j] - 1e-9]


def unservable_nodes(scen: Scenario) -> list[tuple[Node, float]]:
    """Nodes whose period is below the shortest revisit any loop can give (docs/MODEL.md §3: V_i >= 1).

    Every loop flies out to a node and back with a swap in between, so its wrap-around gap is at
    least out + back + Δ, timed by the scenario's model.
    """
    bound = scen.bind_timing(altitude_m=scen.fleet.altitude_m)
    need = np.asarray(bound.round_trip_lower_bound_s(), dtype=np.float64) + scen.swap_total_s
    return [(nd, float(need[j])) for j, nd in enumerate(scen.nodes) if nd.period_s < need[j] - 1e-9]


def _warn_odd(scen: Scenario, where: str) -> None:
    _, wind_warning = wind_check(scen.fleet.wind, scen.fleet.speed_mps, scen.timing)
    if wind_warning:
        warnings.warn(f"{where}: {wind_warning}", UserWarning, stacklevel=3)
    if scen.fleet.altitude_m > WARN_ALTITUDE_M:
        warnings.warn(
            f"{where}: [fleet] altitude_m = {scen.fleet.altitude_m:g} m is above {WARN_ALTITUDE_M:g} m, the usual legal ceiling",
            UserWarning,
            stacklevel=3,
        )
    # the highest cruise: a UAV's own [[uavs]] altitude_m, else the fleet's stepped one by its id
    given = dict(scen.fleet.altitudes)
    crew = scen.uav_ids()
    top_id = max(crew, key=lambda u: (scen.fleet.cruise_altitude_m(u), -u), default=1)
    top = scen.fleet.cruise_altitude_m(top_id)
    if len(crew) > 1 and scen.fleet.altitude_m <= WARN_ALTITUDE_M < top:
        why = (
            f"[[uavs]] id = {top_id} altitude_m"
            if top_id in given
            else f"altitude_m {scen.fleet.altitude_m:g} + {top_id - 1} x altitude_step_m {scen.fleet.altitude_step:g}"
        )
        warnings.warn(
            f"{where}: [fleet] UAV {top_id} cruises at {top:g} m ({why}), above {WARN_ALTITUDE_M:g} m, the usual legal ceiling",
            UserWarning,
            stacklevel=3,
        )
    short = [n for n in scen.nodes if n.period_s < WARN_PERIOD_S]
    if short:
        ids = ", ".join(str(n.id) for n in short[:5]) + (" …" if len(short) > 5 else "")
        warnings.warn(
            f"{where}: node(s) {ids} have a period shorter than a minute (e.g. node {short[0].id}: {short[0].period_s:g} s)",
            UserWarning,
            stacklevel=3,
        )
