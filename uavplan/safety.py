"""Field-safety checks: never fly an infeasible plan without a loud word, warn on thin margins.

A plan that misses a period or the battery endurance is still written (so it can be read and
fixed), but its missions are marked: the export manifest records the plan's feasibility, its
failures and each UAV's slack, and ``export``/``upload`` refuse an infeasible plan's missions
unless the caller allows it (``allow_infeasible``; the CLI's ``--allow-infeasible``), and then
they warn on every run. Messages name those choices as ``names`` (an ``OptionNames``) says.

*Slack* means one thing everywhere in uavplan: the largest extra delay at one battery swap a UAV
absorbs with none of its sites going overdue (``uavplan.simulate.loop_slack_s``). The per-site
``period − longest revisit`` is called the site's *margin*.

Everything here is pure except ``upload_gate`` and ``check_manifest_scenario``, which read the export
manifest and the scenario it records.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from uavplan.errors import InfeasibleError
from uavplan.options import NAMES, OptionNames

SLACK_WARN_S = 30.0  # below this, plan/report/upload warn (a late battery is the usual field problem)


@dataclass(frozen=True)
class UavSlack:
    """One UAV's slack and the site that sets it (the first to go overdue when its swap runs late)."""

    uav: int
    slack_s: float
    node: int
    node_name: str = ""


def plan_slack(plan, scenario) -> tuple[UavSlack, ...]:
    """Each UAV's slack (s) and its tightest site, in plan order."""
    from uavplan.simulate import build_loops, loop_slack_node, loop_slack_s

    out = []
    for lp in build_loops(plan, scenario):
        nid = loop_slack_node(lp)
        out.append(UavSlack(uav=lp.uav, slack_s=float(loop_slack_s(lp)), node=int(nid), node_name=scenario.node(nid).name))
    return tuple(out)


def _site(node: int, name: str = "") -> str:
    return f"site {node} ({name!r})" if name else f"site {node}"


def slack_warnings(
    slacks: Iterable[UavSlack], threshold_s: float = SLACK_WARN_S, names: OptionNames = NAMES, bar: str = ""
) -> list[str]:
    """One warning per UAV whose slack is below ``threshold_s``, naming the UAV and its tightest site
    (``bar`` says where the threshold comes from, e.g. the crew's swap spread)."""
    lines = []
    for s in slacks:
        if s.slack_s < threshold_s:
            if s.slack_s < 0:
                what = f"UAV {s.uav} has no slack ({s.slack_s:.1f} s): {_site(s.node, s.node_name)} is overdue even with an on-time swap"
            else:
                what = (
                    f"UAV {s.uav} absorbs only {s.slack_s:.1f} s of extra delay at a battery swap (below {threshold_s:g} s{bar}): "
                    f"{_site(s.node, s.node_name)} goes overdue first"
                )
            lines.append(
                what + f"; have its battery ready first, or plan again with {names.min_slack_s} (or [planner] min_slack_s)"
            )
    return lines


def spread_bar(scenario, threshold_s: float = SLACK_WARN_S) -> tuple[float, str]:
    """The slack warnings' threshold for ``scenario`` and where it comes from: ``threshold_s``, or the crew's swap
    spread (``[fleet] swap_spread_s``) when that is larger."""
    spread = getattr(scenario.fleet, "swap_spread_s", None)
    if spread is not None and spread > threshold_s:
        return float(spread), ", the crew's swap spread [fleet] swap_spread_s"
    return threshold_s, ""


def plan_slack_warnings(plan, scenario, threshold_s: float = SLACK_WARN_S, names: OptionNames = NAMES) -> list[str]:
    """``slack_warnings`` for a plan's feasible UAVs (an infeasible UAV's failures are reported already), below
    ``threshold_s`` or the scenario's swap spread, whichever is larger."""
    failing = {f.uav for f in plan.failures}
    bar_s, bar = spread_bar(scenario, threshold_s)
    return slack_warnings([s for s in plan_slack(plan, scenario) if s.uav not in failing], bar_s, names, bar)


def _get(f: Any, key: str) -> Any:
    return f.get(key) if isinstance(f, Mapping) else getattr(f, key)


def failure_text(f: Any) -> str:
    """One failure (a ``plan.Failure`` or its plan.json/manifest dict) in words: the period or the endurance."""
    uav, node = _get(f, "uav"), _get(f, "node")
    req, act = float(_get(f, "required_s")), float(_get(f, "actual_s"))
    if node is None:
        return f"UAV {uav}: flight time {act:.1f} s exceeds the battery endurance {req:.1f} s (over by {act - req:.1f} s)"
    margin = _get(f, "min_slack_s") if isinstance(f, Mapping) else getattr(f, "min_slack_s", 0.0)
    margin = float(margin or 0.0)
    if margin > 0:
        period = req + margin
        return (
            f"UAV {uav}: site {node}: longest revisit {act:.1f} s leaves {period - act:.1f} s of its {period:.1f} s period, "
            f"less than min_slack_s {margin:g} s"
        )
    return f"UAV {uav}: site {node}: longest revisit {act:.1f} s > period {req:.1f} s (over by {act - req:.1f} s)"


def failure_summary(failures: Sequence[Any], limit: int = 3) -> str:
    """The first ``limit`` failures, ``; ``-joined, with a count of the rest."""
    parts = [failure_text(f) for f in failures[:limit]]
    if len(failures) > limit:
        parts.append(f"and {len(failures) - limit} more")
    return "; ".join(parts)


def failure_kinds(failures: Sequence[Any]) -> str:
    """'misses periods', 'exceeds endurance' or both, for a headline."""
    kinds = []

    def margin(f) -> float:
        return float((f.get("min_slack_s") if isinstance(f, Mapping) else getattr(f, "min_slack_s", 0.0)) or 0.0)

    nodes = [f for f in failures if _get(f, "node") is not None]
    if any(float(_get(f, "actual_s")) > float(_get(f, "required_s")) + margin(f) + 1e-9 for f in nodes):
        kinds.append("misses periods")
    if any(float(_get(f, "actual_s")) <= float(_get(f, "required_s")) + margin(f) + 1e-9 for f in nodes):
        kinds.append("leaves less than min_slack_s at some sites")
    if any(_get(f, "node") is None for f in failures):
        kinds.append("exceeds the battery endurance")
    return " and ".join(kinds) or "is infeasible"


def plan_record(plan, scenario) -> dict[str, Any]:
    """What an export manifest records about its plan: feasibility, failures, slack per UAV."""
    from uavplan.plan import failure_dict

    slacks = plan_slack(plan, scenario)
    return {
        "feasible": plan.feasible,
        "failures": [failure_dict(f) for f in plan.failures],
        "min_slack_s": float(getattr(plan, "min_slack_s", 0.0)),
        "slack": {str(s.uav): {"slack_s": s.slack_s, "node": s.node, "name": s.node_name} for s in slacks},
    }


def _refusal(where: str, failures: Sequence[Any], action: str, names: OptionNames) -> InfeasibleError:
    return InfeasibleError(
        f"{where}: the plan is infeasible ({failure_summary(failures)}); {action} refused: flown, these sites "
        f"would be missed. Plan again ({names.smallest_fleet}, one more UAV, more [fleet] steps, looser periods), "
        f"or give {names.allow_infeasible} to {action.split()[0]} it anyway"
    )


def _allowed_warning(where: str, failures: Sequence[Any], names: OptionNames) -> str:
    return f"{where}: {names.allow_infeasible}: this plan is INFEASIBLE ({failure_summary(failures)}); its missions will miss these in the air"


def check_plan_flyable(plan, where: str, allow_infeasible: bool, action: str = "export", names: OptionNames = NAMES) -> list[str]:
    """Raise ``InfeasibleError`` for an infeasible plan unless allowed; return the warnings to print."""
    if plan.feasible:
        return []
    if not allow_infeasible:
        raise _refusal(where, plan.failures, action, names)
    return [_allowed_warning(where, plan.failures, names)]


def check_manifest_flyable(
    manifest: Mapping[str, Any],
    where: str,
    allow_infeasible: bool,
    uav_ids: Sequence[int] | None = None,
    threshold_s: float = SLACK_WARN_S,
    names: OptionNames = NAMES,
) -> list[str]:
    """The upload's gate on one manifest: refuse an infeasible plan unless allowed; warn on thin slack."""
    feasible = manifest.get("feasible")
    if feasible is None:
        return [
            f"{where}: does not record whether its plan is feasible (written by an older uavplan); "
            f"export it again to have it checked"
        ]
    out: list[str] = []
    if feasible is False:
        failures = manifest.get("failures") or []
        if not allow_infeasible:
            raise _refusal(where, failures, "upload", names)
        out.append(_allowed_warning(where, failures, names))
    slack = manifest.get("slack") or {}
    failing = {f.get("uav") for f in manifest.get("failures") or []}
    rows = []
    for key, rec in slack.items():
        uav = int(key)
        if (uav_ids is not None and uav not in uav_ids) or uav in failing:
            continue
        rows.append(UavSlack(uav=uav, slack_s=float(rec["slack_s"]), node=int(rec["node"]), node_name=str(rec.get("name") or "")))
    out += [f"{where}: {w}" for w in slack_warnings(rows, threshold_s, names)]
    return out


def check_manifest_scenario(manifest: Mapping[str, Any], where: str | os.PathLike) -> list[str]:
    """Refuse an export whose scenario changed since its plan was made; the warnings to print.

    ``where`` is the manifest's path. Its scenario is found as plan.json finds its own
    (``scenario_path``, relative to the manifest's folder) and checked as ``load_plan`` checks a
    plan's (``uavplan.plan.check_scenario_unchanged``: the same ``PlanError``, also when the file
    is gone). A manifest written before it recorded the path is checked through the plan.json
    beside it, if that is the plan it was exported from; otherwise it is not checked (a warning).
    """
    from uavplan.errors import PlanError
    from uavplan.plan import check_scenario_unchanged, read_plan_json

    mpath = Path(where)
    rec = manifest.get("scenario_sha256")
    if manifest.get("scenario_path"):
        sc = {"path": manifest["scenario_path"], "sha256": rec, "files": manifest.get("scenario_files") or []}
        check_scenario_unchanged(mpath, sc)
        return []
    beside = mpath.parent / "plan.json"
    if rec and beside.is_file():  # an older export: the plan.json it was exported from (same folder) names the scenario
        try:
            psc = read_plan_json(beside)["scenario"]
        except PlanError:
            psc = None
        if psc and psc.get("path"):
            files = psc.get("files", []) if psc.get("sha256") == rec else []  # another plan's file hashes would mislead
            check_scenario_unchanged(mpath, {"path": psc["path"], "sha256": rec, "files": files})
            return []
    return [
        f"{mpath}: does not record where its scenario is (written by an older uavplan, or a scenario made in memory), "
        f"so whether it changed since planning is not checked; export it again to have it checked"
    ]


def _manifest_naming(path: Path, firmware: str | None, names: OptionNames) -> tuple[Path, dict[str, Any]] | None:
    """The export manifest beside ``path`` that lists it, if any."""
    from uavplan.formats import manifest_name, read_manifest
    from uavplan.mission import FIRMWARES

    for fw in (firmware,) if firmware else FIRMWARES:
        mpath = path.parent / manifest_name(fw)
        if not mpath.is_file():
            continue
        man = read_manifest(path.parent, fw, names)
        for u in man.get("uavs") or []:
            if path.name in (u.get("files") or {}).values():
                return mpath, man
    return None


def upload_gate(
    source: str | os.PathLike,
    firmware: str | None,
    allow_infeasible: bool,
    uav_ids: Sequence[int] | None = None,
    names: OptionNames = NAMES,
) -> list[str]:
    """Before an upload: refuse the missions of a stale plan (its scenario changed since planning:
    ``PlanError``, no override) or of an infeasible one unless allowed; the warnings to print.

    ``source`` is an export folder (its ``missions-{firmware}.json``) or one mission file (the
    manifest beside it that lists it, if any; without one there is nothing to check).
    """
    from uavplan.formats import manifest_firmware, manifest_name, read_manifest

    path = Path(source)
    if path.is_dir():
        fw = manifest_firmware(path, firmware, names)
        man = read_manifest(path, fw, names)
        mpath = path / manifest_name(fw)
    else:
        found = _manifest_naming(path, firmware, names)
        if found is None:
            return [f"{path}: no export manifest beside it lists this file, so its plan's feasibility and slack are not checked"]
        mpath, man = found
    stale = check_manifest_scenario(man, mpath)
    return stale + check_manifest_flyable(man, str(mpath), allow_infeasible, uav_ids, names=names)


__all__ = [
    "SLACK_WARN_S",
    "UavSlack",
    "check_manifest_flyable",
    "check_manifest_scenario",
    "check_plan_flyable",
    "failure_kinds",
    "failure_summary",
    "failure_text",
    "plan_record",
    "plan_slack",
    "plan_slack_warnings",
    "slack_warnings",
    "upload_gate",
]
