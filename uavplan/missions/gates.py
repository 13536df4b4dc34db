"""What may fly: the gates ``export`` and ``upload`` pass missions through.

Never an infeasible plan's missions without a loud word: they are refused unless the caller
allows it (``allow_infeasible``; the CLI's ``--allow-infeasible``), and then every run warns. Never
the missions of a stale plan: an export whose scenario changed since its plan was made is refused
(no override). Thin slack warns. Messages name those choices as ``names`` (an ``OptionNames``) says.

``check_plan_flyable`` is pure; ``check_manifest_scenario`` and ``upload_gate`` read the export
manifest and the scenario it records.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping, Sequence

from uavplan.analysis.safety import SLACK_WARN_S, UavSlack, slack_warnings
from uavplan.errors import InfeasibleError, PlanError
from uavplan.missions.formats import manifest_firmware, manifest_name, read_manifest
from uavplan.missions.items import FIRMWARES
from uavplan.options import NAMES, OptionNames
from uavplan.planning.failures import failure_summary
from uavplan.planning.plan import check_scenario_unchanged, read_plan_json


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
    plan's (``uavplan.planning.plan.check_scenario_unchanged``: the same ``PlanError``, also when the file
    is gone). A manifest written before it recorded the path is checked through the plan.json
    beside it, if that is the plan it was exported from; otherwise it is not checked (a warning).
    """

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


__all__ = ["check_manifest_flyable", "check_manifest_scenario", "check_plan_flyable", "upload_gate"]
