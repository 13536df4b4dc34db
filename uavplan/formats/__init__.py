"""Mission and map files: QGC .plan, QGC WPL 110 .waypoints, GeoJSON and KML.

The ``dumps_*`` functions are pure (text in memory); ``write_*`` and ``export_plan`` do the disk,
atomically. ``export_plan`` writes one folder per plan (layout in docs/FORMATS.md)::

    uav{n}-{firmware}.plan        QGroundControl, per UAV and firmware
    uav{n}-{firmware}.waypoints   Mission Planner / MAVProxy, per UAV and firmware
    fleet.geojson, fleet.kml      the whole fleet on a map (firmware-independent)
    missions-{firmware}.json      manifest: files, item counts, required vehicle params, notes

Everything is built and checked in memory first; only then is anything written, and each
manifest last, so a failed export writes nothing and a manifest never names a missing file.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Iterable

from uavplan.errors import MissionError
from uavplan.fileio import atomic_write_text
from uavplan.mission import FIRMWARES, build_missions, cruise_altitude_m, mission_notes, resolve_return
from uavplan.formats.qgc_plan import param_value

FORMATS = ("plan", "waypoints", "geojson", "kml")
MANIFEST_FORMAT = "uavplan-missions"
MANIFEST_VERSION = 1


def manifest_name(firmware: str) -> str:
    """File name of the manifest for ``firmware``: ``missions-{firmware}.json``."""
    return f"missions-{firmware}.json"


def parse_firmwares(spec: str | Iterable[str]) -> tuple[str, ...]:
    """"px4", "ardupilot", "both" or a comma list (or an iterable of names) -> firmware tuple."""
    parts = [p.strip().lower() for p in (spec.split(",") if isinstance(spec, str) else spec)]
    out: list[str] = []
    for p in parts:
        names = FIRMWARES if p in ("both", "all") else (p,)
        for n in names:
            if n not in FIRMWARES:
                raise MissionError(f"firmware must be px4, ardupilot or both, got {p!r}")
            if n not in out:
                out.append(n)
    if not out:
        raise MissionError("no firmware given (px4, ardupilot or both)")
    return tuple(out)


def parse_formats(spec: str | Iterable[str]) -> tuple[str, ...]:
    parts = [p.strip().lower().lstrip(".") for p in (spec.split(",") if isinstance(spec, str) else spec)]
    out: list[str] = []
    for p in parts:
        if p == "all":
            out += [f for f in FORMATS if f not in out]
            continue
        if p not in FORMATS:
            raise MissionError(f"format must be one of {', '.join(FORMATS)}, got {p!r}")
        if p not in out:
            out.append(p)
    if not out:
        raise MissionError(f"no format given ({', '.join(FORMATS)})")
    return tuple(out)


def prepare_export(
    plan,
    scenario,
    firmware: str | Iterable[str],
    formats: str | Iterable[str] = FORMATS,
    **mission_kw: Any,
) -> tuple[dict[str, str], dict[str, dict[str, Any]]]:
    """Everything ``export_plan`` writes, in memory: ({file name: text}, {firmware: manifest}).

    ``mission_kw`` go to ``uavplan.mission.build_mission`` (swap, cycles, ret,
    acceptance_radius_m, hold_s, altitude_step_m, speed_mps, max_items). Raises
    ``MissionError`` before anything is written.
    """
    from uavplan.formats.geo_export import dumps_geojson, dumps_kml
    from uavplan.formats.qgc_plan import dumps_plan
    from uavplan.formats.waypoints import dumps_waypoints

    fws = parse_firmwares(firmware)
    fmts = parse_formats(formats)
    swap = mission_kw.get("swap", "sortie")
    ret = mission_kw.get("ret") or resolve_return(scenario, None)  # build_missions warns on a mismatch
    step = mission_kw.get("altitude_step_m")
    files: dict[str, str] = {}
    manifests: dict[str, dict[str, Any]] = {}
    from uavplan.safety import plan_record

    record = plan_record(plan, scenario)  # feasibility, failures, slack: what `upload` checks
    for fw in fws:
        missions = build_missions(plan, scenario, fw, **mission_kw)
        uavs = []
        for u, m in zip(plan.uavs, missions):
            names: dict[str, str] = {}
            if "plan" in fmts:
                names["plan"] = f"uav{m.uav_id}-{fw}.plan"
                files[names["plan"]] = dumps_plan(m)
            if "waypoints" in fmts:
                names["waypoints"] = f"uav{m.uav_id}-{fw}.waypoints"
                files[names["waypoints"]] = dumps_waypoints(m)
            uavs.append(
                {
                    "id": m.uav_id,
                    "files": names,
                    "params": {k: param_value(v) for k, v in m.params},
                    "items": len(m.wire_items()),
                    "cruise_altitude_m": cruise_altitude_m(scenario, m.uav_id, step),
                    "route": list(u.route),
                    "flight_time_s": u.flight_time_s,
                    "notes": mission_notes(m, swap=swap, ret=ret),
                }
            )
        manifests[fw] = {
            "format": MANIFEST_FORMAT,
            "version": MANIFEST_VERSION,
            "firmware": fw,
            "swap": swap,
            "cycles": int(mission_kw.get("cycles", 1)),
            "return": ret,
            "scenario": scenario.name,
            "scenario_sha256": scenario.source_hash,
            "seed": plan.seed,
            "algorithm": plan.algorithm,
            "items_counted": "on the wire (ArduPilot: including home at seq 0)",
            **record,
            "uavs": uavs,
        }
    if "geojson" in fmts:
        files["fleet.geojson"] = dumps_geojson(plan, scenario, step)
    if "kml" in fmts:
        files["fleet.kml"] = dumps_kml(plan, scenario, step)
    return files, manifests


def export_plan(
    plan,
    scenario,
    outdir: str | os.PathLike,
    firmware: str | Iterable[str],
    formats: str | Iterable[str] = FORMATS,
    **mission_kw: Any,
) -> list[Path]:
    """Write every mission and map file of ``plan`` into ``outdir``; return the paths written.

    ``firmware``: "px4", "ardupilot", "both" or a list. One manifest per firmware,
    ``missions-{firmware}.json``, written after all the files it names. Exports of the two
    firmwares into one folder do not disturb each other.
    """
    files, manifests = prepare_export(plan, scenario, firmware, formats, **mission_kw)
    return write_export(outdir, files, manifests)


def write_export(outdir: str | os.PathLike, files: dict[str, str], manifests: dict[str, dict[str, Any]]) -> list[Path]:
    """Write what ``prepare_export`` built: every file atomically, each manifest last."""
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise MissionError(f"{outdir}: exists and is not a folder")
    written: list[Path] = []
    for name, text in files.items():
        written.append(atomic_write_text(outdir / name, text))
    for fw, man in manifests.items():
        text = json.dumps(man, indent=2, allow_nan=False) + "\n"
        written.append(atomic_write_text(outdir / manifest_name(fw), text))
    return written


def read_manifest(outdir: str | os.PathLike, firmware: str) -> dict[str, Any]:
    """Load ``missions-{firmware}.json`` from an export folder (``MissionError`` if absent or bad)."""
    path = Path(outdir) / manifest_name(firmware)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MissionError(f"{path}: no such file (export with --firmware {firmware} first)") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise MissionError(f"{path}: cannot read: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT:
        raise MissionError(f"{path}: not a uavplan missions manifest")
    return data


def firmware_from_name(path: str | os.PathLike) -> str | None:
    """The firmware an exported file's name says (``uav1-px4.waypoints`` -> "px4"), else None."""
    stem = Path(path).stem.lower()
    for fw in FIRMWARES:
        if stem.endswith("-" + fw):
            return fw
    return None


def _manifest_firmware(folder: Path, firmware: str | None) -> str:
    have = [fw for fw in FIRMWARES if (folder / manifest_name(fw)).is_file()]
    if firmware is not None:
        if firmware not in FIRMWARES:
            raise MissionError(f"firmware must be px4 or ardupilot, got {firmware!r}")
        return firmware  # read_manifest names the missing file
    if not have:
        raise MissionError(
            f"{folder}: no {manifest_name('px4')} / {manifest_name('ardupilot')} manifest (run `uavplan export` into it first)"
        )
    if len(have) > 1:
        raise MissionError(f"{folder}: holds missions for px4 and ardupilot; choose one with --firmware")
    return have[0]


def _load_manifest_missions(folder: Path, firmware: str | None) -> list:
    from dataclasses import replace

    from uavplan.formats.qgc_plan import read_plan
    from uavplan.formats.waypoints import read_waypoints

    fw_req = _manifest_firmware(folder, firmware)
    mpath = folder / manifest_name(fw_req)
    man = read_manifest(folder, fw_req)
    fw = man.get("firmware", fw_req)
    if fw != fw_req:
        raise MissionError(f"{mpath}: missions are for {fw!r}, not {fw_req}")
    uavs = man.get("uavs")
    if not isinstance(uavs, list) or not uavs:
        raise MissionError(f"{mpath}: lists no UAVs")
    missions = []
    for u in uavs:
        try:
            uid = int(u["id"])
            files = u.get("files") or {}
            params = {str(k): float(v) for k, v in (u.get("params") or {}).items()}
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise MissionError(f"{mpath}: bad UAV entry {u!r} ({exc})") from None
        if files.get("plan"):
            m = read_plan(folder / files["plan"], uav_id=uid)
        elif files.get("waypoints"):
            m = read_waypoints(folder / files["waypoints"], firmware=fw, uav_id=uid)
        else:
            raise MissionError(f"{mpath}: UAV {uid} names no .plan or .waypoints file")
        if m.firmware != fw:
            raise MissionError(f"{mpath}: UAV {uid}'s file is a {m.firmware} mission in a {fw} manifest")
        merged = dict(m.params)
        merged.update(params)
        missions.append(replace(m, uav_id=uid, params=tuple(merged.items())))
    return missions


def load_export(source: str | os.PathLike, firmware: str | None = None) -> list:
    """The ``Mission``s to upload from an export folder (its ``missions-{firmware}.json``) or one file.

    Folder: the manifest of ``firmware`` (or the only one there); each UAV's .plan (else
    .waypoints) with the manifest's params merged over the file's. A ``.plan`` file carries its
    firmware (``firmware``, if given, must match). A ``.waypoints`` file does not: ``firmware``
    if given, else what its name says (``uav1-px4.waypoints``, as ``export`` names it), else
    ``MissionError`` asking for one. Raises ``MissionError`` naming the file.
    """
    from uavplan.formats.qgc_plan import _UAV_RE, read_plan
    from uavplan.formats.waypoints import read_waypoints

    path = Path(source)
    if path.is_dir():
        return _load_manifest_missions(path, firmware)
    if not path.exists():
        raise MissionError(f"{path}: no such file or folder")
    suffix = path.suffix.lower()
    if suffix == ".plan":
        m = read_plan(path)
        if firmware is not None and m.firmware != firmware:
            raise MissionError(f"{path}: is a {m.firmware} mission, not --firmware {firmware}")
        return [m]
    if suffix in (".waypoints", ".txt"):
        fw = firmware or firmware_from_name(path)
        if fw is None:
            raise MissionError(f"{path}: a .waypoints file does not say its firmware; give --firmware px4 or ardupilot")
        mo = _UAV_RE.search(path.name)
        return [read_waypoints(path, firmware=fw, uav_id=int(mo.group(1)) if mo else 1)]
    raise MissionError(f"{path}: expected an export folder, a .plan or a .waypoints file")


__all__ = [
    "load_export",
    "firmware_from_name",
    "FORMATS",
    "export_plan",
    "prepare_export",
    "write_export",
    "parse_firmwares",
    "parse_formats",
    "manifest_name",
    "read_manifest",
]
