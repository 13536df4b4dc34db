"""A fleet plan: each UAV's nodes and looping route with its figures, and plan.json I/O.

``build_plan`` evaluates routes against their scenario (the figures in a ``Plan`` always come
from ``evaluate``); ``load_plan`` re-evaluates a plan.json against its scenario and refuses one
that does not match. plan.json is a public format, documented in the README.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from uavplan.errors import PlanError, ScenarioError, UavplanError
from uavplan.model.evaluate import PathEval, RouteProblem, check_path, evaluate_path
from uavplan.fileio import atomic_write_text
from uavplan.jsoncheck import Schema, is_num

PLAN_FORMAT = "uavplan-plan"
PLAN_VERSION = 1
MATCH_TOL = 1e-6


@dataclass(frozen=True)
class UavRoute:
    """One UAV's share: ``nodes`` (its set G_n) and ``route`` (interior steps, base implied)."""

    id: int
    nodes: tuple[int, ...]
    route: tuple[int, ...]
    flight_time_s: float
    loop_period_s: float
    difficulty: float
    overdue_penalty: float
    objective: float
    mean_waiting_factor: float
    variance_waiting_factor: float
    max_revisit_s: dict[int, float]
    waiting_factors: dict[int, float]
    feasible: bool
    steps: int = 0  # this UAV's steps per cycle K (len(route) + 2)

    @classmethod
    def from_eval(cls, uav_id: int, problem: RouteProblem, ev: PathEval) -> "UavRoute":
        ids = problem.node_ids
        return cls(
            id=uav_id,
            nodes=tuple(ids),
            route=tuple(problem.route_from_path(ev.path)),
            flight_time_s=ev.flight_time_s,
            loop_period_s=ev.loop_period_s,
            difficulty=ev.difficulty,
            overdue_penalty=ev.overdue_penalty,
            objective=ev.objective,
            mean_waiting_factor=ev.mean_waiting_factor,
            variance_waiting_factor=ev.variance_waiting_factor,
            max_revisit_s=dict(zip(ids, ev.max_revisit_s)),
            waiting_factors=dict(zip(ids, ev.waiting_factors)),
            feasible=ev.feasible,
            steps=problem.steps,
        )


@dataclass(frozen=True)
class Failure:
    """A period (or the endurance) a UAV's route does not meet, and by how much."""

    uav: int
    node: int | None  # None: the endurance, not a node
    required_s: float  # the longest revisit allowed: the period less min_slack_s (or the endurance)
    actual_s: float
    min_slack_s: float = 0.0  # the margin the plan was asked for (required_s = period − min_slack_s)

    @property
    def overdue_s(self) -> float:
        return self.actual_s - self.required_s


@dataclass(frozen=True)
class Plan:
    scenario_name: str
    scenario_hash: str
    scenario_path: str
    seed: int
    algorithm: str
    uavs: tuple[UavRoute, ...]
    history: tuple[float, ...] = ()
    runtime_s: float = 0.0
    timing: dict[str, Any] = field(default_factory=dict)
    steps: int = 0  # K: every UAV's (steps_mode "fixed"), or the most a UAV may fly ("per-uav": each UavRoute.steps)
    failures: tuple[Failure, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)  # allocator details (iterations, workers, …)
    min_slack_s: float = 0.0  # [planner] min_slack_s / --min-slack-s the plan was made (and is checked) with
    scenario_files: tuple[tuple[str, str], ...] = ()  # (path, sha256) per file the scenario was loaded from
    wind: dict[str, Any] | None = None  # the design wind ([fleet] wind_mps, wind_from_deg); None = calm
    # The fleet's pads and altitudes (Scenario.layout_record) and each UAV's pad and cruise altitude; None / empty
    # when every UAV flies from the base (timing "paper", one UAV): such plans stay as they were written before.
    layout: dict[str, Any] | None = None
    pads: dict[int, dict[str, float]] = field(default_factory=dict)
    cruise_altitudes_m: dict[int, float] = field(default_factory=dict)
    # A roster's UAVs (issue 27): each one's base, landing slot and own values (UavSpec.record); empty without one.
    aircraft: dict[int, dict[str, Any]] = field(default_factory=dict)
    steps_mode: str = "fixed"  # [fleet] steps_mode the plan was made with
    # Lower bounds (docs/MODEL.md §11, ``uavplan.planning.bounds.with_bounds``): the fleet's ("min_uavs", "argument",
    # "text", …) and each UAV's single tour ("loop_lower_s", "loop_tsp_s", "tsp_optimal"); None / empty when not computed.
    bounds: dict[str, Any] | None = None
    loop_bounds: dict[int, dict[str, Any]] = field(default_factory=dict)

    @property
    def max_difficulty(self) -> float:
        return max(u.difficulty for u in self.uavs)

    @property
    def min_difficulty(self) -> float:
        return min(u.difficulty for u in self.uavs)

    @property
    def max_deviation(self) -> float:
        """C_max − C_min (docs/MODEL.md §5); +inf when some UAV's C is +inf."""
        hi, lo = self.max_difficulty, self.min_difficulty
        return math.inf if math.isinf(hi) else hi - lo

    @property
    def feasible(self) -> bool:
        return all(u.feasible for u in self.uavs)

    def uav(self, uav_id: int) -> UavRoute:
        for u in self.uavs:
            if u.id == uav_id:
                return u
        raise PlanError(f"plan has no UAV {uav_id} (UAVs: {', '.join(str(u.id) for u in self.uavs)})")


def _failures(scen, routes: Sequence[UavRoute]) -> tuple[Failure, ...]:
    out = []
    margin = scen.planner.min_slack_s
    for u in routes:
        for nid in u.nodes:
            T = scen.node(nid).period_s - margin
            R = u.max_revisit_s[nid]
            if R > T + 1e-9:
                out.append(Failure(uav=u.id, node=nid, required_s=T, actual_s=R, min_slack_s=margin))
        E = scen.for_uav(u.id).fleet.endurance_s  # a roster's UAV: its own (issue 27)
        if E is not None and u.flight_time_s > E + 1e-9:
            out.append(Failure(uav=u.id, node=None, required_s=E, actual_s=u.flight_time_s))
    return tuple(out)


def crew_scenario(scen, plan: "Plan"):
    """``scen`` flown by ``plan``'s UAVs: a roster plan's crew (each at its recorded base and slot, issue 27), else
    the scenario with [fleet] uavs the plan's size."""
    from dataclasses import replace

    if not scen.multi:
        return scen.replace(fleet=replace(scen.fleet, uavs=len(plan.uavs)))
    from uavplan.model.roster import UavSpec

    specs = []
    for u in plan.uavs:
        rec = plan.aircraft[u.id]
        listed = [s for s in (scen.pool or ()) if s.id == u.id]
        spec = listed[0] if listed else UavSpec(id=u.id, base=rec["base"])
        specs.append(replace(spec, slot=int(rec["slot"]), layout=int(rec["layout"])))
    return scen.with_crew(specs)


def aircraft_record(scen, uav_id: int) -> dict[str, Any]:
    """What plan.json records of a roster's UAV: its base, its landing slot there (and the ring's size), and the
    values the scenario gives it (speed, endurance, firmware, sysid, timing, altitude)."""
    spec = scen.spec(uav_id)
    return {**spec.record(), "slot": spec.slot, "layout": spec.layout}


def build_plan(
    scen,
    assignments: Sequence[tuple[Sequence[int], Sequence[int]]],
    *,
    seed: int,
    algorithm: str,
    history: Sequence[float] = (),
    runtime_s: float = 0.0,
    steps: int | None = None,
    extra: dict[str, Any] | None = None,
    uav_ids: Sequence[int] | None = None,
) -> Plan:
    """Evaluate each UAV's (nodes, route) against ``scen`` and assemble a ``Plan``.

    UAV ids are ``uav_ids`` (default 1..N in the order given; a replanned fleet keeps its
    survivors' ids, so UAV 3 stays UAV 3). Each UAV is timed at its own cruise altitude. Under
    ``[fleet] steps_mode = "per-uav"`` each UAV's K is its route's length + 2, at most ``steps``
    (default [fleet] steps); under "fixed" every route has ``steps`` − 2 interior steps. Raises
    ``PlanError`` unless the node sets partition the scenario's nodes and every route is a
    valid path over its set.
    """
    K = scen.fleet.steps if steps is None else steps
    per_uav = scen.fleet.per_uav_steps
    ids = list(range(1, len(assignments) + 1)) if uav_ids is None else [int(v) for v in uav_ids]
    if len(ids) != len(assignments):
        raise PlanError(f"plan: {len(assignments)} UAV route(s) but {len(ids)} UAV id(s)")
    if any(v <= 0 for v in ids) or len(set(ids)) != len(ids):
        raise PlanError(f"plan: UAV ids must be distinct positive integers, got {ids}")
    all_ids = set(scen.node_ids)
    seen: dict[int, int] = {}
    routes = []
    for n, (nodes, route) in zip(ids, assignments):
        if not nodes:
            raise PlanError(f"UAV {n}: has no nodes")
        for nid in nodes:
            if nid not in all_ids:
                raise PlanError(f"UAV {n}: node {nid} is not in scenario {scen.name!r}")
            if nid in seen:
                raise PlanError(f"node {nid} is assigned to UAV {seen[nid]} and UAV {n}")
            seen[nid] = n
        Kn = len(route) + 2 if per_uav else K
        if Kn > K:
            raise PlanError(f"UAV {n}: its route has {len(route)} steps, more than steps = {K} allows ({K - 2} at most)")
        try:
            problem = RouteProblem.from_scenario(scen, tuple(nodes), steps=Kn, uav_id=n)
        except ValueError as exc:
            raise PlanError(f"UAV {n}: {exc}") from None
        path = problem.path_from_route(route)
        try:
            check_path(problem, path)
        except Exception as exc:
            raise PlanError(f"UAV {n}: {exc}") from None
        routes.append(UavRoute.from_eval(n, problem, evaluate_path(problem, path, check=False)))
    missing = sorted(all_ids - set(seen))
    if missing:
        raise PlanError(f"node(s) {', '.join(map(str, missing))} are assigned to no UAV")
    layout = scen.layout_record() if scen.has_layout() else None
    padded = scen.pad_layout != "base"
    return Plan(
        scenario_name=scen.name,
        scenario_hash=scen.source_hash,
        scenario_path=scen.source,
        seed=seed,
        algorithm=algorithm,
        uavs=tuple(routes),
        history=tuple(float(h) for h in history),
        runtime_s=float(runtime_s),
        timing=scen.timing.describe(),
        steps=K,
        failures=_failures(scen, routes),
        extra=dict(extra or {}),
        min_slack_s=float(scen.planner.min_slack_s),
        scenario_files=tuple(scen.source_files),
        wind=None if scen.fleet.wind.calm else scen.fleet.wind.describe(),
        layout=layout,
        pads={n: scen.pad_record(n) for n in ids} if padded else {},
        cruise_altitudes_m={n: scen.fleet.cruise_altitude_m(n) for n in ids} if layout else {},
        aircraft={n: aircraft_record(scen, n) for n in ids} if scen.multi else {},
        steps_mode=scen.fleet.steps_mode,
    )


# --------------------------------------------------------------------------- JSON


def _num(v: float) -> float | None:
    return None if (isinstance(v, float) and not math.isfinite(v)) else v


def failure_dict(f: Failure) -> dict[str, Any]:
    """A failure as plan.json (and the export manifest) record it."""
    d = {"uav": f.uav, "node": f.node, "required_s": f.required_s, "actual_s": f.actual_s, "overdue_s": f.overdue_s}
    if f.min_slack_s:
        d["min_slack_s"] = f.min_slack_s
    return d


def relative_to_folder(p: str, folder: str | Path) -> str:
    """``p`` relative to ``folder`` (as plan.json and the export manifests record the scenario); absolute
    when no relative path exists (another drive on Windows); "" stays "" (a scenario made in memory)."""
    if not p:
        return p
    try:
        return os.path.relpath(Path(p).resolve(), Path(folder).resolve())
    except ValueError:  # other drive on Windows
        return str(Path(p).resolve())


def plan_to_dict(plan: Plan, plan_path: str | Path | None = None) -> dict[str, Any]:
    """The plan.json object. ``plan_path`` (where it will be written) makes the scenario path relative."""

    def rel(p: str) -> str:
        return p if plan_path is None else relative_to_folder(p, Path(plan_path).resolve().parent)

    scenario: dict[str, Any] = {"name": plan.scenario_name, "sha256": plan.scenario_hash, "path": rel(plan.scenario_path)}
    if plan.scenario_files:
        scenario["files"] = [{"path": rel(p), "sha256": h} for p, h in plan.scenario_files]
    out: dict[str, Any] = {
        "format": PLAN_FORMAT,
        "version": PLAN_VERSION,
        "scenario": scenario,
        "seed": plan.seed,
        "algorithm": plan.algorithm,
        "steps": plan.steps,
        "timing": plan.timing,
        "max_deviation": _num(plan.max_deviation),
        "max_difficulty": _num(plan.max_difficulty),
        "min_slack_s": plan.min_slack_s,
        "feasible": plan.feasible,
        "failures": [failure_dict(f) for f in plan.failures],
        "history": [_num(h) for h in plan.history],
        "runtime_s": plan.runtime_s,
        "allocator": plan.extra,
        **({"bounds": plan.bounds} if plan.bounds is not None else {}),
        "uavs": [
            {
                "id": u.id,
                "nodes": list(u.nodes),
                "route": list(u.route),
                "flight_time_s": u.flight_time_s,
                "loop_period_s": u.loop_period_s,
                "difficulty": _num(u.difficulty),
                "overdue_penalty": u.overdue_penalty,
                "objective": _num(u.objective),
                "mean_waiting_factor": u.mean_waiting_factor,
                "variance_waiting_factor": u.variance_waiting_factor,
                "max_revisit_s": {str(k): v for k, v in u.max_revisit_s.items()},
                "waiting_factors": {str(k): v for k, v in u.waiting_factors.items()},
                "feasible": u.feasible,
            }
            | ({"cruise_altitude_m": plan.cruise_altitudes_m[u.id]} if u.id in plan.cruise_altitudes_m else {})
            | ({"pad": dict(plan.pads[u.id])} if u.id in plan.pads else {})
            | ({"aircraft": dict(plan.aircraft[u.id])} if u.id in plan.aircraft else {})
            | ({"steps": u.steps} if plan.steps_mode == "per-uav" else {})
            | {k: v for k, v in plan.loop_bounds.get(u.id, {}).items() if k in ("loop_lower_s", "loop_tsp_s")}
            for u in plan.uavs
        ],
    }
    after_timing = {}
    if plan.wind:  # only a windy plan has the key: calm plans stay byte for byte as before
        after_timing["wind"] = dict(plan.wind)
    if plan.layout:  # only a plan whose UAVs have pads of their own or a default altitude step
        after_timing["layout"] = dict(plan.layout)
    if plan.steps_mode != "fixed":  # a fixed-K plan (the paper's) stays byte for byte as before
        out = {k: out[k] for k in list(out)[: list(out).index("steps") + 1]} | {"steps_mode": plan.steps_mode} | out
    if after_timing:
        out = {k: out[k] for k in list(out)[: list(out).index("timing") + 1]} | after_timing | out
    return out


def save_plan(plan: Plan, path: str | Path) -> Path:
    """Write plan.json atomically."""
    path = Path(path)
    text = json.dumps(plan_to_dict(plan, path), indent=2, allow_nan=False) + "\n"
    return atomic_write_text(path, text)


def read_plan_json(path: str | Path) -> dict[str, Any]:
    """plan.json as a dictionary, checked key by key (``validate_plan_dict``); ``PlanError`` names the key."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise PlanError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise PlanError(f"{path}: is a folder; expected a plan.json file") from None
    except OSError as exc:
        raise PlanError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise PlanError(f"{path}: not UTF-8 text (byte {exc.start}); is it a plan.json? plan again to rewrite it") from None
    try:
        data = json.loads(text, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise PlanError(f"{path}: not valid JSON: {exc}") from None
    except ValueError as exc:
        raise PlanError(f"{path}: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != PLAN_FORMAT:
        raise PlanError(f'{path}: not a uavplan plan.json (missing "format": "{PLAN_FORMAT}")')
    if data.get("version") != PLAN_VERSION:
        raise PlanError(f"{path}: plan format version {data.get('version')!r} is not supported (expected {PLAN_VERSION})")
    validate_plan_dict(data, path)
    return data


def _no_constant(name: str):
    raise ValueError(f"{name} is not a number JSON allows (infinite figures are written as null)")


# --------------------------------------------------------------------------- plan.json schema

_TOP = {
    "format",
    "version",
    "scenario",
    "seed",
    "algorithm",
    "steps",
    "steps_mode",
    "timing",
    "wind",
    "layout",
    "max_deviation",
    "max_difficulty",
    "min_slack_s",
    "feasible",
    "failures",
    "history",
    "runtime_s",
    "allocator",
    "bounds",
    "uavs",
}
_TOP_REQUIRED = ("scenario", "seed", "algorithm", "steps", "uavs")
_UAV = {
    "id",
    "nodes",
    "route",
    "flight_time_s",
    "loop_period_s",
    "difficulty",
    "overdue_penalty",
    "objective",
    "mean_waiting_factor",
    "variance_waiting_factor",
    "max_revisit_s",
    "waiting_factors",
    "feasible",
    "cruise_altitude_m",
    "pad",
    "steps",
    "loop_lower_s",
    "loop_tsp_s",
    "aircraft",
}
_AIRCRAFT = {"base", "slot", "layout", "speed_mps", "endurance_s", "firmware", "sysid", "timing", "altitude_m"}
_PAD = {"lat", "lon", "east_m", "north_m"}
_UAV_REQUIRED = ("id", "nodes", "route", "flight_time_s", "difficulty", "overdue_penalty")


def validate_plan_dict(data: dict[str, Any], path: str | Path) -> None:
    """Check every key and value type of a plan.json object; raise ``PlanError`` naming the first bad key.

    The figures themselves are checked later, against a re-evaluation of each route.
    """
    c = Schema(Path(path), PlanError)
    c.keys(data, "", _TOP, _TOP_REQUIRED)
    sc = c.keys(data["scenario"], "scenario", {"name", "sha256", "path", "files"}, ("name", "path"))
    files = sc.get("files", [])
    if not isinstance(files, list):
        c.fail("scenario.files", "a list of {path, sha256}", files)
    for i, f in enumerate(files):
        c.keys(f, f"scenario.files[{i}]", {"path", "sha256"}, ("path", "sha256"))
        for k in ("path", "sha256"):
            if not isinstance(f[k], str):
                c.fail(f"scenario.files[{i}].{k}", "a string", f[k])
    for k in ("name", "sha256", "path"):
        if k in sc and not isinstance(sc[k], str):
            c.fail(f"scenario.{k}", "a string", sc[k])
    c.int_(data, "seed", "seed", lo=0)
    c.type_(data, "algorithm", "algorithm", str, "a string")
    c.int_(data, "steps", "steps", lo=3)
    if "steps_mode" in data and data["steps_mode"] not in ("per-uav", "fixed"):
        c.fail("steps_mode", '"per-uav" or "fixed"', data["steps_mode"])
    if "bounds" in data:
        c.type_(data, "bounds", "bounds", dict, "an object")
    c.type_(data, "timing", "timing", dict, "an object")
    if "wind" in data:
        w = c.keys(data["wind"], "wind", {"wind_mps", "wind_from_deg"}, ("wind_mps", "wind_from_deg"))
        c.num(data["wind"], "wind_mps", "wind.wind_mps", lo=0.0)
        d = w["wind_from_deg"]
        if d != "any" and not (is_num(d) and 0 <= d <= 360):
            c.fail("wind.wind_from_deg", 'degrees in [0, 360] or "any"', d)
    if "layout" in data:
        lay = c.keys(data["layout"], "layout", {"uavs", "pads", "altitude_step_m", "bases"}, ("uavs", "pads", "altitude_step_m"))
        c.int_(lay, "uavs", "layout.uavs", lo=1)
        if lay["pads"] not in ("ring", "scenario", "base", "bases"):
            c.fail("layout.pads", '"ring", "scenario", "base" or "bases"', lay["pads"])
        if "bases" in lay and not (isinstance(lay["bases"], list) and all(isinstance(b, str) for b in lay["bases"])):
            c.fail("layout.bases", "a list of base ids", lay["bases"])
        c.num(lay, "altitude_step_m", "layout.altitude_step_m", lo=0.0)
    for k in ("max_deviation", "max_difficulty"):
        c.num(data, k, k, null=True)
    c.num(data, "min_slack_s", "min_slack_s", lo=0.0)
    c.num(data, "runtime_s", "runtime_s", lo=0.0)
    c.type_(data, "feasible", "feasible", bool, "true or false")
    c.type_(data, "failures", "failures", list, "a list")
    for i, f in enumerate(data.get("failures", [])):
        if not isinstance(f, dict):
            c.fail(f"failures[{i}]", "an object", f)
    hist = data.get("history", [])
    if not isinstance(hist, list) or not all(h is None or is_num(h) for h in hist):
        c.fail("history", "a list of numbers (null for infinite)", hist)
    alloc = data.get("allocator", {})
    c.type_(data, "allocator", "allocator", dict, "an object")
    for k in ("planner", "replan", "fleet_search"):
        if k in alloc and not isinstance(alloc[k], dict):
            c.fail(f"allocator.{k}", "an object", alloc[k])
    uavs = data["uavs"]
    if not isinstance(uavs, list) or not uavs:
        c.fail("uavs", "a non-empty list of UAV objects", uavs)
    for i, u in enumerate(uavs):
        key = f"uavs[{i}]"
        c.keys(u, key, _UAV, _UAV_REQUIRED)
        c.int_(u, "id", f"{key}.id", lo=1)
        c.ids(u, "nodes", f"{key}.nodes")
        c.ids(u, "route", f"{key}.route")
        for k in ("flight_time_s", "loop_period_s", "overdue_penalty", "mean_waiting_factor", "variance_waiting_factor"):
            c.num(u, k, f"{key}.{k}")
        for k in ("difficulty", "objective"):
            c.num(u, k, f"{key}.{k}", null=True)
        c.num_map(u, "max_revisit_s", f"{key}.max_revisit_s")
        c.num_map(u, "waiting_factors", f"{key}.waiting_factors")
        c.type_(u, "feasible", f"{key}.feasible", bool, "true or false")
        c.num(u, "cruise_altitude_m", f"{key}.cruise_altitude_m")
        c.int_(u, "steps", f"{key}.steps", lo=3)
        for k in ("loop_lower_s", "loop_tsp_s"):
            c.num(u, k, f"{key}.{k}", lo=0.0)
        if "aircraft" in u:
            a = c.keys(u["aircraft"], f"{key}.aircraft", _AIRCRAFT, ("base", "slot", "layout"))
            c.type_(a, "base", f"{key}.aircraft.base", str, "a base id")
            c.int_(a, "slot", f"{key}.aircraft.slot", lo=0)
            c.int_(a, "layout", f"{key}.aircraft.layout", lo=1)
        if "pad" in u:
            c.keys(u["pad"], f"{key}.pad", _PAD, tuple(sorted(_PAD)))
            for k in sorted(_PAD):
                c.num(u["pad"], k, f"{key}.pad.{k}")


def _check_scenario_hash(path: Path, sc: dict[str, Any], scenario) -> None:
    """Refuse a plan whose scenario changed, naming the file that changed (the TOML's values or its node file)."""
    rec = sc.get("sha256")
    if not rec or not scenario.source_hash or rec in (scenario.source_hash, scenario.legacy_hash):
        return  # legacy_hash: a plan made before the values hash, whose files are byte for byte the same
    now = {str(Path(p).resolve()): (p, h) for p, h in scenario.source_files}
    changed = []
    for f in sc.get("files", []):
        p = Path(f["path"]) if Path(f["path"]).is_absolute() else path.parent / f["path"]
        cur = now.get(str(p.resolve()))
        if cur is None:
            changed.append(f"{f['path']} (no longer part of the scenario)")
        elif cur[1] != f["sha256"]:
            changed.append(cur[0])
    recorded = {
        str((Path(f["path"]) if Path(f["path"]).is_absolute() else path.parent / f["path"]).resolve())
        for f in sc.get("files", [])
    }
    changed += [p for key, (p, _) in now.items() if sc.get("files") and key not in recorded]
    if changed:
        which = " and ".join(repr(c) for c in changed)
        raise PlanError(
            f"{path}: {which} changed since this plan was made (the plan's figures depend on every value in it); "
            f"plan again, or undo the edit"
        )
    raise PlanError(
        f"{path}: the scenario {scenario.source or scenario.name!r} changed since this plan was made "
        f"(sha256 {scenario.source_hash[:12]}… vs {str(rec)[:12]}… in the plan); plan again"
    )


def _load_recorded_scenario(
    path: Path, sc: dict[str, Any], uavs: int | None = None, steps: int | None = None, steps_mode: str | None = None
):
    """The scenario ``sc`` (a plan.json's "scenario" object) names, its path relative to ``path``'s folder; its fleet
    rules checked for the plan's ``uavs`` and ``steps`` when given (a plan made with ``--uavs``/``--steps``)."""
    from uavplan.model.scenario import load_scenario

    spath = Path(sc["path"])
    if not spath.is_absolute():
        spath = path.parent / spath
    try:
        found = bool(sc["path"]) and spath.is_file()
    except (OSError, ValueError):  # a NUL byte or an over-long name
        found = False
    if not found:
        raise PlanError(
            f"{path}: its scenario file {sc['path']!r} is not found (looked for {spath}); "
            f"put it back, or move the two together as they were"
        )
    try:
        return load_scenario(spath, uavs=uavs, steps=steps, steps_mode=steps_mode)
    except ScenarioError as exc:
        raise PlanError(f"{path}: its scenario does not load: {exc}") from None


def check_scenario_unchanged(path: str | Path, sc: dict[str, Any]):
    """Load the scenario a plan (or an export manifest) at ``path`` records and refuse it if it changed.

    ``sc`` is a plan.json's "scenario" object: "path" (relative to ``path``'s folder), "sha256" (the
    values hash) and "files" (each file's path and hash). Raises ``PlanError``, as ``load_plan`` does,
    when the file is not found, does not load, or changed since the plan was made; returns the scenario.
    """
    path = Path(path)
    scenario = _load_recorded_scenario(path, sc)
    _check_scenario_hash(path, sc, scenario)
    return scenario


def _wind_text(w: dict[str, Any] | None) -> str:
    if not w:
        return "no wind"
    d = "any direction" if w.get("wind_from_deg") == "any" else f"from {w.get('wind_from_deg')}°"
    return f"a {w.get('wind_mps')} m/s wind {d}"


def _with_recorded_layout(path: Path, data: dict[str, Any], scenario):
    """The scenario laid out as the plan was: its "layout" fleet size (a plan for another number of UAVs than
    [fleet] uavs, a replan's survivors), checked against each UAV's recorded pad. A plan without "layout" was
    made for one point and one altitude: refused when its scenario now gives its UAVs pads of their own."""
    from dataclasses import replace

    lay = data.get("layout")
    n_uavs = len(data["uavs"])
    if scenario.multi or (lay is not None and lay.get("pads") == "bases"):
        return _with_recorded_crew(path, data, scenario)
    if lay is None:
        one = scenario.replace(fleet=replace(scenario.fleet, layout_uavs=1))
        if (n_uavs > 1 and scenario.has_layout()) or one.has_layout():
            raise PlanError(
                f"{path}: the plan has no key 'layout': it was made before UAVs took off from pads of their own "
                f"([base] pads, or the default ring) and at a default altitude step, so its figures are not its "
                f"scenario's; plan again"
            )
        return one
    scenario = scenario.replace(fleet=replace(scenario.fleet, layout_uavs=int(lay["uavs"])))
    want = scenario.layout_record()
    if lay["pads"] != want["pads"] or abs(float(lay["altitude_step_m"]) - want["altitude_step_m"]) > 1e-9:
        raise PlanError(
            f"{path}: key 'layout': the plan was made with pads {lay['pads']!r} and an altitude step of "
            f"{lay['altitude_step_m']:g} m, its scenario gives {want['pads']!r} and {want['altitude_step_m']:g} m; plan again"
        )
    for i, u in enumerate(data["uavs"]):
        rec = u.get("pad")
        if want["pads"] == "base":
            continue
        try:
            e, n = scenario.pad_xy(int(u["id"]))
        except ScenarioError as exc:
            raise PlanError(f"{path}: key 'uavs[{i}].pad': {exc}") from None
        if rec is None or abs(rec["east_m"] - e) > 1e-6 or abs(rec["north_m"] - n) > 1e-6:
            got = "none" if rec is None else f"[{rec['east_m']:g}, {rec['north_m']:g}]"
            raise PlanError(
                f"{path}: key 'uavs[{i}].pad': UAV {u['id']}'s recorded pad {got} is not its scenario's "
                f"[{e:g}, {n:g}] (east, north m from the base); plan again"
            )
    return scenario


def _with_recorded_crew(path: Path, data: dict[str, Any], scenario):
    """A roster plan's scenario flown by the plan's UAVs (issue 27): each at its recorded base and slot, the
    [[uavs]] entry of its id (same base) or one of the [fleet]'s kind; each recorded pad checked."""
    from dataclasses import replace

    from uavplan.model.roster import UavSpec

    lay = data.get("layout") or {}
    if not scenario.multi or lay.get("pads") != "bases":
        raise PlanError(
            f"{path}: key 'layout': the plan was made for "
            f"{'UAVs at several bases' if lay.get('pads') == 'bases' else 'one base'}, its scenario now gives "
            f"{'[[bases]]/[[uavs]]' if scenario.multi else 'one [base]'}; plan again"
        )
    bases = [b.id for b in scenario.all_bases]
    if list(lay.get("bases", bases)) != bases:
        raise PlanError(
            f"{path}: key 'layout.bases': the plan's bases {lay.get('bases')} are not its scenario's {bases}; plan again"
        )
    specs = []
    for i, u in enumerate(data["uavs"]):
        rec = u.get("aircraft")
        if rec is None:
            raise PlanError(f"{path}: key 'uavs[{i}].aircraft' is missing: a plan for several bases records each UAV's base")
        if rec["base"] not in bases:
            raise PlanError(
                f"{path}: key 'uavs[{i}].aircraft.base': {rec['base']!r} is not a base of the scenario ({', '.join(bases)})"
            )
        uid = int(u["id"])
        if scenario.pool is not None:
            listed = [s for s in scenario.pool if s.id == uid]
            if not listed:
                raise PlanError(f"{path}: key 'uavs[{i}].id': the scenario's [[uavs]] has no UAV {uid}; plan again")
            spec = listed[0]
            if spec.base != rec["base"]:
                raise PlanError(
                    f"{path}: key 'uavs[{i}].aircraft.base': UAV {uid} flew from {rec['base']!r}, the scenario now puts it at "
                    f"{spec.base!r}; plan again"
                )
        else:
            spec = UavSpec(id=uid, base=rec["base"])
        specs.append(replace(spec, slot=int(rec["slot"]), layout=int(rec["layout"])))
    scenario = scenario.with_crew(specs)
    for i, u in enumerate(data["uavs"]):
        rec = u.get("pad")
        e, n = scenario.pad_xy(int(u["id"]))
        if rec is None or abs(rec["east_m"] - e) > 1e-6 or abs(rec["north_m"] - n) > 1e-6:
            got = "none" if rec is None else f"[{rec['east_m']:g}, {rec['north_m']:g}]"
            raise PlanError(
                f"{path}: key 'uavs[{i}].pad': UAV {u['id']}'s recorded pad {got} is not its scenario's "
                f"[{e:g}, {n:g}] (east, north m from the first base); plan again"
            )
    return scenario


def _check_bounds(path: Path, bounds: dict[str, Any], plan: Plan, scenario) -> None:
    """A recorded fleet bound must be the scenario's (recomputed: 10 ms) and its "optimal_fleet" the plan's own."""
    from dataclasses import replace

    from uavplan.planning.bounds import fleet_lower_bound

    try:
        want = fleet_lower_bound(scenario.replace(fleet=replace(scenario.fleet, steps=plan.steps))).min_uavs
    except ValueError:
        want = None
    optimal = bool(plan.feasible and want is not None and len(plan.uavs) == want)
    if bounds.get("min_uavs") != want or bounds.get("optimal_fleet") != optimal:
        raise PlanError(
            f"{path}: key 'bounds': recorded min_uavs {bounds.get('min_uavs')!r} (optimal_fleet {bounds.get('optimal_fleet')!r}) "
            f"but the scenario gives {want!r} ({str(optimal).lower()}); was the plan edited? plan again"
        )


def load_plan(path: str | Path, scenario=None):
    """Load plan.json, load (or take) its scenario, re-evaluate every route, and check they match.

    Returns ``(plan, scenario)``. Raises ``PlanError`` when the file is malformed (naming the
    key), the scenario changed since planning (hash), or any recorded figure differs from the
    re-evaluation.
    """
    path = Path(path)
    data = read_plan_json(path)
    sc = data["scenario"]
    uavs = data["uavs"]
    seed = data["seed"]
    algorithm = data["algorithm"]
    steps = data["steps"]
    steps_mode = data.get("steps_mode", "fixed")  # plans made before per-UAV steps flew one K
    if scenario is None:
        scenario = _load_recorded_scenario(path, sc, uavs=len(uavs) or None, steps=steps, steps_mode=steps_mode)
    _check_scenario_hash(path, sc, scenario)
    if scenario.fleet.steps_mode != steps_mode:
        from dataclasses import replace

        scenario = scenario.replace(fleet=replace(scenario.fleet, steps_mode=steps_mode))
    if sc.get("name") != scenario.name:
        raise PlanError(f"{path}: plan is for scenario {sc.get('name')!r}, not {scenario.name!r}")
    want_wind = None if scenario.fleet.wind.calm else scenario.fleet.wind.describe()
    if data.get("wind") != want_wind:
        raise PlanError(
            f"{path}: key 'wind': the plan was made for {_wind_text(data.get('wind'))}, its scenario says "
            f"{_wind_text(want_wind)} ([fleet] wind_mps, wind_from_deg); plan again"
        )
    scenario = _with_recorded_layout(path, data, scenario)
    margin = float(data.get("min_slack_s", 0.0))
    if margin != scenario.planner.min_slack_s:  # made with --min-slack-s: checked with it too
        from dataclasses import replace

        scenario = scenario.replace(planner=replace(scenario.planner, min_slack_s=margin))
    assignments = [(tuple(u["nodes"]), tuple(u["route"])) for u in uavs]
    uav_ids = [u["id"] for u in uavs]
    try:
        plan = build_plan(
            scenario,
            assignments,
            seed=seed,
            algorithm=algorithm,
            history=[math.inf if h is None else h for h in data.get("history", [])],
            runtime_s=float(data.get("runtime_s", 0.0)),
            steps=steps,
            extra=data.get("allocator") or {},
            uav_ids=uav_ids,
        )
    except PlanError as exc:
        raise PlanError(f"{path}: {exc}") from None
    except (UavplanError, ValueError) as exc:  # a route or steps edited into something no UAV can fly
        raise PlanError(f"{path}: key 'uavs' / 'steps': {exc}") from None
    if "feasible" in data and data["feasible"] != plan.feasible:
        raise PlanError(
            f"{path}: key 'feasible': recorded {str(data['feasible']).lower()} but its routes are "
            f"{'feasible' if plan.feasible else 'infeasible'} against the scenario (was the plan edited?)"
        )
    loops = {
        int(u["id"]): {k: float(u[k]) for k in ("loop_lower_s", "loop_tsp_s") if k in u}
        for u in uavs
        if "loop_lower_s" in u or "loop_tsp_s" in u
    }
    if "bounds" in data or loops:  # figures of the scenario (checked by its hash), carried as recorded
        from dataclasses import replace as _replace

        bounds = data.get("bounds")
        if bounds is not None:
            _check_bounds(path, bounds, plan, scenario)
        plan = _replace(plan, bounds=bounds, loop_bounds=loops)
    for u_json, u in zip(uavs, plan.uavs):
        if "steps" in u_json and u_json["steps"] != u.steps:
            raise PlanError(
                f"{path}: UAV {u.id}: recorded steps {u_json['steps']} but its route of {len(u.route)} steps flies "
                f"K = {u.steps} (was the plan edited?)"
            )
        for key in ("flight_time_s", "difficulty", "overdue_penalty"):
            rec = u_json.get(key)
            val = getattr(u, key)
            rec = math.inf if rec is None else float(rec)
            if not (rec == val or abs(rec - val) <= MATCH_TOL * max(1.0, abs(val))):
                raise PlanError(
                    f"{path}: UAV {u.id}: recorded {key} {rec} does not match the scenario's {val} "
                    f"(was the plan edited, or made for another scenario?)"
                )
    return plan, scenario
