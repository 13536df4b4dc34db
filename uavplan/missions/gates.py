"""What may fly: the gates ``export`` and ``upload`` pass missions through.

Never an infeasible plan's missions without a loud word: they are refused unless the caller
allows it (``allow_infeasible``; the CLI's ``--allow-infeasible``), and then every run warns. Never
the missions of a stale plan: an export whose scenario changed since its plan was made is refused
(no override). Thin slack warns. Messages name those choices as ``names`` (an ``OptionNames``) says.

``check_plan_flyable`` is pure; ``check_manifest_scenario`` and ``upload_gate`` read the export
manifest and the scenario it records; ``export_airspace`` gives that scenario's airspace (the source
of the fence and rally points an upload sends, issue 25), and ``leg_crossings`` says which legs of a
mission fly into a keep-out zone or out of the keep-in area as drawn (PX4 1.16 checks only that each
waypoint is inside its geofence, not the legs between them: measured, docs/LINK.md).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

from uavplan.analysis.safety import SLACK_WARN_S, UavSlack, slack_warnings
from uavplan.errors import InfeasibleError, PlanError
from uavplan.missions.formats import export_manifests, export_sysids, manifest_name, read_manifest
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
    if path.is_dir():  # one manifest, or both of a split export (each UAV in its own firmware): each is checked
        found = [(mpath, man) for _, mpath, man in export_manifests(path, firmware, names)]
    else:
        one = _manifest_naming(path, firmware, names)
        if one is None:
            return [f"{path}: no export manifest beside it lists this file, so its plan's feasibility and slack are not checked"]
        found = [one]
    out: list[str] = []
    for mpath, man in found:
        own = [u["id"] for u in man["uavs"] if uav_ids is None or u["id"] in uav_ids]  # its own UAVs' slack, once
        if len(found) > 1 and not own:
            continue
        out += check_manifest_scenario(man, mpath)
        out += check_manifest_flyable(man, str(mpath), allow_infeasible, own if len(found) > 1 else uav_ids, names=names)
    return out


def _manifest_of(source: str | os.PathLike, firmware: str | None, names: OptionNames) -> tuple[Path, dict[str, Any]] | None:
    path = Path(source)
    if path.is_dir():  # a split export's manifests share their scenario (export_manifests checks it): the first
        _, mpath, man = export_manifests(path, firmware, names)[0]
        return mpath, man
    return _manifest_naming(path, firmware, names)


def export_sysids_of(source: str | os.PathLike, firmware: str | None, names: OptionNames = NAMES) -> dict[int, int]:
    """UAV id -> the system id the plan's roster gives it (``[[uavs]] sysid``, issue 27), as the export's manifests
    record it ({} when they record none, or a mission file has no manifest beside it)."""
    path = Path(source)
    if path.is_dir():
        return export_sysids(export_manifests(path, firmware, names))
    one = _manifest_naming(path, firmware, names)
    if one is None:
        return {}
    return export_sysids([(str(one[1].get("firmware")), one[0], one[1])])


def export_airspace(source: str | os.PathLike, firmware: str | None, names: OptionNames = NAMES):
    """The airspace (``uavplan.model.airspace.Airspace``) of the scenario an export was planned from, or None.

    None when the export's manifest records no scenario (an older export, a mission file without a manifest)
    or the scenario has neither zones nor rally points. The scenario is loaded and checked unchanged as
    ``upload_gate`` checks it (a ``PlanError`` when it changed or is gone).
    """
    found = _manifest_of(source, firmware, names)
    if found is None:
        return None
    mpath, man = found
    if not man.get("scenario_path"):
        return None
    sc = {"path": man["scenario_path"], "sha256": man.get("scenario_sha256"), "files": man.get("scenario_files") or []}
    airspace = check_scenario_unchanged(mpath, sc).airspace
    return None if airspace is None or airspace.empty else airspace


def _mission_path(mission) -> list[tuple[int, float, float]]:
    """The positions ``mission`` (a ``Mission``) flies through, in order, as (wire seq, lat, lon): its home first
    (where it takes off), then every positional item (a take-off or landing at 0, 0 stays where the vehicle is),
    home again at each RETURN_TO_LAUNCH; a DO_JUMP adds the jump back to its target's next position."""
    from uavplan.missions.items import POSITIONAL_COMMANDS, mavlink

    first = 1 if mission.firmware == "ardupilot" else 0  # wire seq of items[0]
    home = mission.home
    known_home = not (home[0] == 0.0 and home[1] == 0.0)
    path: list[tuple[int, float, float]] = [(0 if first else -1, home[0], home[1])] if known_home else []
    positions: dict[int, tuple[float, float]] = {}
    for k, it in enumerate(mission.items):
        seq = k + first
        if it.command in POSITIONAL_COMMANDS and not (it.x_lat == 0.0 and it.y_lon == 0.0):
            positions[k] = (it.x_lat, it.y_lon)
            path.append((seq, it.x_lat, it.y_lon))
        elif it.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH and known_home:
            path.append((seq, home[0], home[1]))
        elif it.command == mavlink.MAV_CMD_DO_JUMP:
            target = int(it.param1) - first  # a jump back: to the first position at or after its target
            nxt = min((j for j in positions if j >= target), default=None)
            if nxt is not None:
                path.append((nxt + first, *positions[nxt]))
    return path


def leg_crossings(mission, airspace, limit: int = 5) -> list[str]:
    """The legs of ``mission`` (a ``Mission``) whose straight line enters a keep-out zone of ``airspace`` or leaves its
    keep-in area, the zones as drawn (no margin: the fence the vehicle enforces). One line per leg, at most
    ``limit``, naming the items (wire seq, as a ground station numbers them), the zone and how far the leg runs
    inside it. Empty when every leg stays clear, or when ``airspace`` is None or has no zones.
    """
    if airspace is None or not airspace.zones:
        return []
    from shapely.geometry import LineString, Point, Polygon

    from uavplan.model.geo import LocalPlane

    path = _mission_path(mission)
    if len(path) < 2:
        return []
    lat0, lon0 = path[0][1], path[0][2]
    plane = LocalPlane(lat0, lon0)

    def xy(lat: float, lon: float) -> tuple[float, float]:
        x, y = plane.to_local(lat, lon)
        return float(x), float(y)

    shapes = []
    for z in airspace.zones:
        if z.circle is not None:
            cx, cy = xy(z.circle[0], z.circle[1])
            shapes.append((z, Point(cx, cy).buffer(z.circle[2], quad_segs=64)))
        else:
            shapes.append((z, Polygon([xy(a, b) for a, b in z.polygon])))
    out: list[str] = []
    for (s0, a0, b0), (s1, a1, b1) in zip(path, path[1:]):
        p0, p1 = xy(a0, b0), xy(a1, b1)
        if math.dist(p0, p1) < 1e-6:
            continue
        leg = LineString([p0, p1])
        for z, shape in shapes:
            if z.kind == "keep-in":
                outside = leg.difference(shape).length
                if outside > 0.01:
                    out.append(f"{_leg_name(s0, s1)} leaves keep-in zone {z.name!r} for {outside:.0f} m")
            else:
                inside = leg.intersection(shape).length
                if inside > 0.01:
                    out.append(f"{_leg_name(s0, s1)} crosses keep-out zone {z.name!r} ({inside:.0f} m inside it)")
        if len(out) >= limit:
            return out[:limit] + ["…"]
    return out


def _leg_name(s0: int, s1: int) -> str:
    frm = "home" if s0 <= 0 else f"item {s0}"
    to = "home" if s1 <= 0 else f"item {s1}"
    return f"the leg from {frm} to {to}"


__all__ = [
    "check_manifest_flyable",
    "check_manifest_scenario",
    "check_plan_flyable",
    "export_airspace",
    "leg_crossings",
    "upload_gate",
]
