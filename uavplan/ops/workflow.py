"""What ``uavplan plan``, ``replan`` and ``export`` do, one library call each.

* ``plan_scenario``: a scenario file -> a balanced plan, written as ``OUTDIR/plan.json`` with
  every UAV's mission files beside it;
* ``replan_plan``: a plan.json and the UAVs it lost -> the survivors' plan, written the same
  way, planned with the settings the plan itself was made with unless told otherwise;
* ``export_plan_file``: a plan.json -> its mission and map files (``uavplan.missions.formats.export_plan``
  with the safety gate: an infeasible plan's missions only with ``allow_infeasible``).

Each returns a result object holding what it did (the plan, the files written, the files of an
earlier plan it removed, the safety warnings to show) and prints nothing. The library's
``UserWarning``s (odd input) are warnings as usual. Messages name the choices a caller can
change as ``names`` says (``uavplan.options.OptionNames``; the CLI passes its flags).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping, Sequence

from uavplan.errors import PlanError, ScenarioError
from uavplan.options import NAMES, OptionNames

if TYPE_CHECKING:
    from uavplan.planning.alternatives import Alternative
    from uavplan.planning.plan import Plan
    from uavplan.model.scenario import Scenario

Progress = Callable[[int, int], None]
BOTH = ("px4", "ardupilot")


@dataclass(frozen=True)
class PlanResult:
    """A plan written into ``outdir``.

    ``scenario`` is the one it was planned with (the caller's planner settings applied);
    ``written`` the mission files, then plan.json (last); ``exported`` whether mission files were
    written at all; ``removed`` the files of an earlier plan in ``outdir`` that were deleted;
    ``warnings`` the safety warnings (UAVs with thin slack), to show even when quiet.
    """

    plan: Plan
    scenario: Scenario
    outdir: Path
    written: tuple[Path, ...]
    exported: bool
    removed: tuple[Path, ...]
    warnings: tuple[str, ...]

    @property
    def plan_path(self) -> Path:
        return self.outdir / "plan.json"


@dataclass(frozen=True)
class ReplanResult(PlanResult):
    """A replan written into ``outdir``: ``previous`` is the plan the UAVs were lost from, ``lost``
    their ids, ``alternatives`` (when asked for and the survivors miss a period) what would fit."""

    previous: Plan | None = None
    lost: tuple[int, ...] = ()
    alternatives: tuple[Alternative, ...] = ()


@dataclass(frozen=True)
class ExportResult:
    """An export written into ``outdir``: ``written`` the files, ``manifests`` per firmware what
    ``missions-{firmware}.json`` holds, ``removed`` the files of an earlier export of the same
    firmware(s) that were deleted, ``warnings`` the safety warnings (an infeasible plan allowed)."""

    outdir: Path
    written: tuple[Path, ...]
    manifests: dict[str, dict[str, Any]]
    removed: tuple[Path, ...]
    warnings: tuple[str, ...]


def with_planner(scenario: Scenario, planner: Mapping[str, Any] | None, names: OptionNames = NAMES) -> Scenario:
    """``scenario`` with the ``planner`` changes (``pop_size``, ``generations``, ``workers``,
    ``min_slack_s``, …; ``None`` values ignored) applied to its [planner], validated there."""
    changes = {k: v for k, v in (planner or {}).items() if v is not None}
    if not changes:
        return scenario
    try:
        return scenario.replace(planner=dataclasses.replace(scenario.planner, **changes))
    except ValueError as exc:
        raise ScenarioError(f"{names.planner}: {exc}") from None


def _write(plan: Plan, scenario: Scenario, outdir: Path, firmware: Iterable[str] | None) -> tuple[list[Path], list[Path]]:
    """Mission files first (each atomic, manifests last), plan.json last of all; then the files an
    older plan left in the folder (``uav4-*`` after a 3-UAV plan, its plots) are removed.
    Returns (written, removed). Everything is built in memory before the first file is written."""
    from uavplan.missions.formats import prepare_export, remove_stale, write_export
    from uavplan.planning.plan import save_plan

    from uavplan.missions.formats import resolve_firmware

    fw = (
        None
        if firmware is None
        else resolve_firmware(plan, scenario, firmware if isinstance(firmware, str) else ",".join(firmware), ",".join(BOTH))
    )
    export = None if fw is None else prepare_export(plan, scenario, fw)
    written: list[Path] = []
    if export is not None:
        files, manifests = export
        written += write_export(outdir, files, with_plan_path(manifests, outdir / "plan.json"))
    written.append(save_plan(plan, outdir / "plan.json"))
    return written, remove_stale(outdir, written, plots=True)


def _check_outdir(outdir: Path) -> None:
    if outdir.exists() and not outdir.is_dir():
        raise ScenarioError(f"{outdir}: exists and is not a folder")


def _firmwares(firmware: str | Iterable[str] | None) -> tuple[str, ...] | None:
    from uavplan.missions.formats import parse_firmwares

    if isinstance(firmware, str) and firmware in ("auto", "own"):
        return firmware  # type: ignore[return-value]  # resolved against the plan's roster (resolve_firmware)
    return None if firmware is None else parse_firmwares(firmware)


def plan_scenario(
    scenario: str | Path,
    outdir: str | Path,
    *,
    uavs: int | str | None = None,
    steps: int | str | None = None,
    allocator: str = "balanced",
    seed: int | None = None,
    planner: Mapping[str, Any] | None = None,
    firmware: str | Iterable[str] | None = BOTH,
    progress: Progress | None = None,
    names: OptionNames = NAMES,
    steps_mode: str | None = None,
) -> PlanResult:
    """Plan the scenario file ``scenario`` for its fleet and write the plan into ``outdir``.

    ``uavs``: the fleet size (default: [fleet] uavs), or ``"auto"`` for the smallest fleet with a
    feasible plan (``uavplan.planning.allocate.min_fleet``). ``steps``: the steps per energy cycle K (default:
    [fleet] steps; the plan records it), or ``"auto"`` for the least K with a feasible plan
    (``uavplan.planning.allocate.least_steps``; not with ``uavs="auto"``). ``steps_mode``: "per-uav" (each UAV's
    own K, at most ``steps``) or "fixed" (the paper's one K), default [fleet] steps_mode. ``allocator``: "improved", "balanced" or
    "kmeans" (``uavplan.planning.allocate.balance``). ``seed``: default [planner] seed. ``planner``:
    changes to [planner] (``pop_size``, ``generations``, ``workers``, ``min_slack_s``).
    ``firmware``: the firmwares to export missions for (``None``: plan.json only).

    An infeasible plan is still written (its ``feasible`` says so; ``export`` and ``upload``
    refuse its missions without ``allow_infeasible``). Bad input raises a ``UavplanError``
    before anything is written.
    """
    from uavplan.planning.allocate import balance, least_steps, min_fleet
    from uavplan.planning.bounds import with_bounds
    from uavplan.analysis.safety import plan_safety_warnings
    from uavplan.model.scenario import load_scenario

    outdir = Path(outdir)
    _check_outdir(outdir)
    fws = _firmwares(firmware)
    if isinstance(uavs, str) and uavs != "auto":
        raise ScenarioError(f"uavs must be a whole number or 'auto', got {uavs!r}")
    if isinstance(steps, str) and steps != "auto":
        raise ScenarioError(f"{names.steps} must be a whole number or 'auto', got {steps!r}")
    if uavs == "auto" and steps == "auto":
        raise ScenarioError(
            f"{names.smallest_fleet} and {names.steps} auto cannot be searched together: fix one of them (a fleet size, or "
            f"the scenario's steps) and search the other"
        )
    scen = with_planner(
        load_scenario(scenario, uavs=uavs if isinstance(uavs, int) else None, steps=steps, names=names, steps_mode=steps_mode),
        planner,
        names,
    )
    if uavs == "auto":
        _, plan = min_fleet(scen, allocator=allocator, seed=seed, progress=progress)
    elif steps == "auto":
        _, plan = least_steps(
            scen, uavs=uavs if isinstance(uavs, int) else None, allocator=allocator, seed=seed, progress=progress
        )
    else:
        plan = balance(scen, uavs=uavs if isinstance(uavs, int) else None, allocator=allocator, seed=seed, progress=progress)
    from uavplan.planning.plan import crew_scenario

    scen_n = crew_scenario(scen, plan)  # the plan's fleet (with several bases: its UAVs at their bases)
    plan = with_bounds(plan, scen_n)  # docs/MODEL.md §11: the fleet's and each loop's lower bounds
    written, removed = _write(plan, scen_n, outdir, fws)
    return PlanResult(
        plan=plan,
        scenario=scen,
        outdir=outdir,
        written=tuple(written),
        exported=fws is not None,
        removed=tuple(removed),
        warnings=tuple(plan_safety_warnings(plan, scen_n, names=names)),
    )


def replan_plan(
    plan: str | Path,
    lost: Sequence[int],
    outdir: str | Path,
    *,
    seed: int | None = None,
    allocator: str = "balanced",
    planner: Mapping[str, Any] | None = None,
    steps: int | None = None,
    firmware: str | Iterable[str] | None = BOTH,
    alternatives: bool = False,
    progress: Progress | None = None,
    names: OptionNames = NAMES,
) -> ReplanResult:
    """Read the plan.json ``plan`` (checked against its scenario), drop the ``lost`` UAVs and give
    their nodes to the survivors (``uavplan.planning.allocate.replan``); write the new plan into ``outdir``.

    Unless ``planner`` says otherwise, the new plan is made with the planner settings the plan
    itself records (``pop_size``, ``generations``, ``operators``); ``seed`` defaults to the
    plan's. ``steps`` replaces the plan's steps per energy cycle. With ``alternatives``, a plan
    whose survivors miss a period comes with what would fit (``uavplan.planning.alternatives``: more
    steps, one UAV fewer lost), each planned with the same settings and seed.
    """
    from uavplan.planning.allocate import replan
    from uavplan.planning.bounds import with_bounds
    from uavplan.planning.plan import load_plan
    from uavplan.analysis.safety import plan_safety_warnings

    outdir = Path(outdir)
    _check_outdir(outdir)
    fws = _firmwares(firmware)
    old, scen = load_plan(plan)
    ids = [u.id for u in old.uavs]
    unknown = [v for v in lost if v not in ids]
    if unknown:
        raise PlanError(f"{names.lost}: {plan} has no UAV {unknown[0]} (its UAVs: {', '.join(map(str, ids))})")
    # Unless told otherwise, replan with the planner settings the plan itself was made with.
    recorded = (old.extra or {}).get("planner") or {}
    changes = {k: v for k, v in (planner or {}).items() if v is not None}
    for opt in ("pop_size", "generations"):
        if opt not in changes and isinstance(recorded.get(opt), int):
            changes[opt] = recorded[opt]
    if isinstance(recorded.get("operators"), str) and recorded["operators"] != scen.planner.operators:
        scen = scen.replace(planner=dataclasses.replace(scen.planner, operators=recorded["operators"]))
    scen = with_planner(scen, changes, names)
    new = replan(old, scen, list(lost), seed=seed, progress=progress, steps=steps, allocator=allocator, names=names)
    new = with_bounds(new, scen.replace(fleet=dataclasses.replace(scen.fleet, uavs=len(new.uavs))))
    written, removed = _write(new, scen, outdir, fws)
    alts: list[Alternative] = []
    if alternatives and not new.feasible:
        from uavplan.planning.alternatives import replan_alternatives

        alts = replan_alternatives(old, scen, list(lost), new, seed=seed, allocator=allocator, names=names)
    return ReplanResult(
        plan=new,
        scenario=scen,
        outdir=outdir,
        written=tuple(written),
        exported=fws is not None,
        removed=tuple(removed),
        warnings=tuple(plan_safety_warnings(new, scen, names=names)),
        previous=old,
        lost=tuple(lost),
        alternatives=tuple(alts),
    )


def with_plan_path(manifests: dict[str, dict[str, Any]], plan_json: Path) -> dict[str, dict[str, Any]]:
    """The manifests with ``plan_path``, where the plan.json the missions come from is (``write_export`` makes it
    relative to the export folder, as it does the scenario's)."""
    return {fw: {**man, "plan_path": str(plan_json.resolve())} for fw, man in manifests.items()}


def export_plan_file(
    plan: str | Path,
    outdir: str | Path | None = None,
    *,
    firmware: str | Iterable[str] = "px4",
    formats: str | Iterable[str] | None = None,
    allow_infeasible: bool = False,
    before_write: Callable[[tuple[str, ...]], None] | None = None,
    names: OptionNames = NAMES,
    **mission_kw: Any,
) -> ExportResult:
    """Write the missions and maps of the plan.json ``plan`` into ``outdir`` (default: its folder).

    ``firmware``: "px4", "ardupilot", "both" or a list; ``formats``: any of plan, waypoints,
    geojson, kml (default all); ``mission_kw`` go to ``uavplan.missions.items.build_mission`` (swap,
    cycles, ret, altitude_step_m, acceptance_radius_m, hold_s, max_items). The missions of an
    infeasible plan raise ``InfeasibleError`` unless ``allow_infeasible`` (then a safety warning
    says so). Everything is built in memory first; ``before_write(warnings)``, if given, is called
    then, before the first file is written. Mission files of an earlier export of the same
    firmware(s) that this one did not write (``uav4-*`` after a 3-UAV plan) are removed.
    """
    from uavplan.missions.formats import FORMATS, parse_formats, prepare_export, remove_stale, write_export
    from uavplan.planning.plan import load_plan
    from uavplan.missions.gates import check_plan_flyable

    from uavplan.missions.formats import resolve_firmware

    fmts = parse_formats(FORMATS if formats is None else formats)
    out = Path(outdir) if outdir is not None else Path(plan).resolve().parent
    p, scenario = load_plan(plan)
    fws = resolve_firmware(p, scenario, firmware, "px4")
    loud = tuple(check_plan_flyable(p, str(plan), allow_infeasible, names=names))
    files, manifests = prepare_export(p, scenario, fws, fmts, **mission_kw)
    fws = tuple(manifests)
    manifests = with_plan_path(manifests, Path(plan))  # an export folder elsewhere still finds its plan (watch)
    if before_write is not None:
        before_write(loud)
    written = write_export(out, files, manifests)
    removed = remove_stale(out, written, firmwares=fws)  # uav4-* of an older 4-UAV export, same firmware
    return ExportResult(outdir=out, written=tuple(written), manifests=manifests, removed=tuple(removed), warnings=loud)


__all__ = [
    "ExportResult",
    "PlanResult",
    "ReplanResult",
    "export_plan_file",
    "plan_scenario",
    "replan_plan",
    "with_planner",
]
