"""Mission and map files: QGC .plan, QGC WPL 110 .waypoints, GeoJSON and KML.

The ``dumps_*`` functions are pure (text in memory); ``write_*`` and ``export_plan`` do the disk,
atomically. ``export_plan`` writes one folder per plan (layout in docs/FORMATS.md)::

    uav{n}-{firmware}.plan        QGroundControl, per UAV and firmware
    uav{n}-{firmware}.waypoints   Mission Planner / MAVProxy, per UAV and firmware
    fence.waypoints, rally.waypoints  the scenario's fence and rally points for MAVProxy / Mission
                                  Planner, with the ArduPilot .waypoints (only when it has them)
    fleet.geojson, fleet.kml      the whole fleet on a map (firmware-independent)
    missions-{firmware}.json      manifest: files, item counts, required vehicle params, notes
    vehicles-{firmware}.json      written by an upload, not the export: which vehicle holds which
                                  UAV's mission (``uavplan.missions.formats.vehicles``)

Everything is built and checked in memory first; only then is anything written, and each
manifest last, so a failed export writes nothing and a manifest never names a missing file.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any, Iterable

from uavplan.errors import MissionError
from uavplan.fileio import atomic_write_text
from uavplan.options import NAMES, OptionNames
from uavplan.missions.items import FIRMWARES, build_mission, cruise_altitude_m, mission_notes, resolve_return
from uavplan.missions.formats.qgc_plan import param_value

FORMATS = ("plan", "waypoints", "geojson", "kml")
MANIFEST_FORMAT = "uavplan-missions"
MANIFEST_VERSION = 1


def manifest_name(firmware: str) -> str:
    """File name of the manifest for ``firmware``: ``missions-{firmware}.json``."""
    return f"missions-{firmware}.json"


def roster_firmwares(plan, scenario) -> dict[int, str]:
    """Each UAV's own firmware ([[uavs]] firmware, issue 27), when the scenario gives every UAV of the plan one;
    {} when none does. A roster that gives some and not others is refused (``MissionError``)."""
    if not getattr(scenario, "multi", False):
        return {}
    own = {u.id: scenario.spec(u.id).firmware for u in plan.uavs}
    if not any(own.values()):
        return {}
    missing = [str(u) for u, fw in own.items() if fw is None]
    if missing:
        raise MissionError(
            f"[[uavs]] gives a firmware to some UAVs but not to UAV {', '.join(missing)}: give each one, "
            f"or choose one for all (firmware px4 or ardupilot)"
        )
    return {u: str(fw) for u, fw in own.items()}


def resolve_firmware(plan, scenario, firmware, default: str = "px4"):
    """``firmware`` as ``prepare_export`` takes it: "auto" is each UAV's own when the roster names them ("own"), else
    ``default``; anything else as given ("own", or the firmware names)."""
    if isinstance(firmware, str) and firmware == "auto":
        return "own" if roster_firmwares(plan, scenario) else parse_firmwares(default)
    if isinstance(firmware, str) and firmware == "own":
        return "own"
    return parse_firmwares(firmware)


def parse_firmwares(spec: str | Iterable[str]) -> tuple[str, ...]:
    """ "px4", "ardupilot", "both" or a comma list (or an iterable of names) -> firmware tuple."""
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

    ``mission_kw`` go to ``uavplan.missions.items.build_mission`` (swap, cycles, ret,
    acceptance_radius_m, hold_s, altitude_step_m, speed_mps, max_items). Raises
    ``MissionError`` before anything is written.
    """
    from uavplan.missions.fence import fence_items, rally_items
    from uavplan.missions.formats.fence_files import FENCE_FILE, RALLY_FILE, dumps_items
    from uavplan.missions.formats.geo_export import dumps_geojson, dumps_kml
    from uavplan.missions.formats.qgc_plan import dumps_plan
    from uavplan.missions.formats.waypoints import dumps_waypoints

    own: dict[int, str] = {}
    if isinstance(firmware, str) and firmware == "own":  # each UAV in its [[uavs]] firmware (issue 27)
        own = roster_firmwares(plan, scenario)
        if not own:
            raise MissionError(
                "no UAV of the scenario names its firmware ([[uavs]] firmware = …): choose one (firmware px4 or ardupilot)"
            )
        fws = tuple(f for f in FIRMWARES if f in own.values())
    else:
        fws = parse_firmwares(firmware)
    fmts = parse_formats(formats)
    swap = mission_kw.get("swap", "sortie")
    ret = mission_kw.get("ret") or resolve_return(scenario, None)  # build_missions warns on a mismatch
    step = mission_kw.get("altitude_step_m")
    files: dict[str, str] = {}
    manifests: dict[str, dict[str, Any]] = {}
    from uavplan.analysis.safety import plan_record

    record = plan_record(plan, scenario)  # feasibility, failures, slack: what `upload` checks
    airspace = scenario.airspace  # None without [[zones]] / [[rally]]: every file as before
    fence, rally = fence_items(airspace), rally_items(airspace)
    source: dict[str, Any] = {}  # where the scenario is, to refuse a stale plan's upload (write_export makes it relative)
    if plan.scenario_path:
        source["scenario_path"] = str(Path(plan.scenario_path).resolve())
        source["scenario_files"] = [{"path": str(Path(f).resolve()), "sha256": h} for f, h in plan.scenario_files]
    for fw in fws:
        flown = [u for u in plan.uavs if not own or own[u.id] == fw]
        missions = [build_mission(plan, scenario, u.id, fw, **mission_kw) for u in flown]
        uavs = []
        for u, m in zip(flown, missions):
            names: dict[str, str] = {}
            if "plan" in fmts:
                names["plan"] = f"uav{m.uav_id}-{fw}.plan"
                files[names["plan"]] = dumps_plan(m, airspace=airspace)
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
            if scenario.pad_layout != "base":  # where to put this aircraft (a plan without pads: as before)
                uavs[-1]["pad"] = scenario.pad_record(m.uav_id)
            if getattr(scenario, "multi", False):  # its base, and the system id the roster gives it (issue 27)
                spec = scenario.spec(m.uav_id)
                uavs[-1]["base"] = spec.base
                if spec.sysid is not None:
                    uavs[-1]["sysid"] = spec.sysid
        shared: dict[str, str] = {}  # one fence and one rally file per folder: every UAV shares the airspace
        if fw == "ardupilot" and "waypoints" in fmts:
            for kind, name, items in (("fence", FENCE_FILE, fence), ("rally", RALLY_FILE, rally)):
                if items:
                    shared[kind] = name
                    files[name] = dumps_items(items)
        manifests[fw] = {
            "format": MANIFEST_FORMAT,
            "version": MANIFEST_VERSION,
            "firmware": fw,
            **({"fleet_firmwares": {str(k): v for k, v in sorted(own.items())}} if own else {}),
            "swap": swap,
            "cycles": int(mission_kw.get("cycles", 1)),
            "return": ret,
            "scenario": scenario.name,
            "scenario_sha256": scenario.source_hash,
            **source,
            "seed": plan.seed,
            "algorithm": plan.algorithm,
            "items_counted": "on the wire (ArduPilot: including home at seq 0)",
            **record,
            "uavs": uavs,
        }
        if airspace is not None and not airspace.empty:
            manifests[fw]["airspace"] = {
                "zones": len(airspace.zones),
                "rally_points": len(airspace.rally),
                "fence_items": len(fence),
                "files": shared,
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
    """Write what ``prepare_export`` built: every file atomically, each manifest last.

    A manifest's scenario paths are written relative to ``outdir`` (as plan.json records its
    scenario's, relative to itself): an export folder moved together with its scenario still
    finds it.
    """
    from uavplan.planning.plan import relative_to_folder

    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise MissionError(f"{outdir}: exists and is not a folder")
    written: list[Path] = []
    for name, text in files.items():
        written.append(atomic_write_text(outdir / name, text))
    for fw, man in manifests.items():
        if man.get("plan_path"):
            man = dict(man, plan_path=relative_to_folder(man["plan_path"], outdir))
        if man.get("scenario_path"):
            man = dict(man, scenario_path=relative_to_folder(man["scenario_path"], outdir))
            man["scenario_files"] = [
                {"path": relative_to_folder(f["path"], outdir), "sha256": f["sha256"]} for f in man.get("scenario_files", [])
            ]
        text = json.dumps(man, indent=2, allow_nan=False) + "\n"
        written.append(atomic_write_text(outdir / manifest_name(fw), text))
    return written


_GENERATED = re.compile(
    r"^(uav\d+-(px4|ardupilot)\.(plan|waypoints)|missions-(px4|ardupilot)\.json|fleet\.(geojson|kml)|(fence|rally)\.waypoints)$"
)
_ARDUPILOT_ONLY = ("fence.waypoints", "rally.waypoints")  # written with the ArduPilot missions only
_PLOTS = ("allocation.png", "revisits.png", "history.png", "timelines.png")


def stale_files(
    outdir: str | os.PathLike, written: Iterable[str | os.PathLike], firmwares: Iterable[str] | None = None, plots: bool = False
) -> list[Path]:
    """Files uavplan generated in ``outdir`` earlier that this run did not write: they belong to an older plan.

    Only uavplan's own names count (``uav{n}-{fw}.plan/.waypoints``, ``missions-{fw}.json``,
    ``fleet.geojson/.kml``, ``fence.waypoints``/``rally.waypoints``; with ``plots``, the four PNGs
    in ``outdir/plots``). ``firmwares`` limits them to those firmwares' mission files and manifests
    (an export of one firmware leaves the other's files and the maps alone); the fence and rally
    files count as ArduPilot's, so an ArduPilot export of a plan without zones removes an older one.
    """
    outdir = Path(outdir)
    keep = {Path(w).resolve() for w in written}
    fws = None if firmwares is None else set(firmwares)
    out: list[Path] = []
    if outdir.is_dir():
        for p in sorted(outdir.iterdir()):
            m = _GENERATED.match(p.name)
            if not m or not p.is_file() or p.resolve() in keep:
                continue
            fw = m.group(2) or m.group(4) or ("ardupilot" if p.name in _ARDUPILOT_ONLY else None)
            if fws is not None and (fw is None or fw not in fws):
                continue
            out.append(p)
    if plots and (outdir / "plots").is_dir():
        out += [
            outdir / "plots" / n
            for n in _PLOTS
            if (outdir / "plots" / n).is_file() and (outdir / "plots" / n).resolve() not in keep
        ]
    return out


def remove_stale(
    outdir: str | os.PathLike, written: Iterable[str | os.PathLike], firmwares: Iterable[str] | None = None, plots: bool = False
) -> list[Path]:
    """Delete ``stale_files(...)`` and return them (so nothing of an older plan sits beside a new one)."""
    gone = []
    for p in stale_files(outdir, written, firmwares, plots):
        try:
            p.unlink()
        except FileNotFoundError:
            continue
        gone.append(p)
    return gone


def read_manifest(outdir: str | os.PathLike, firmware: str, names: OptionNames = NAMES) -> dict[str, Any]:
    """Load ``missions-{firmware}.json`` from an export folder, checked key by key (``MissionError``
    naming the file and the key if it is absent, not UTF-8, not JSON or malformed)."""
    path = Path(outdir) / manifest_name(firmware)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise MissionError(f"{path}: no such file (export with {names.firmware} {firmware} first)") from None
    except OSError as exc:
        raise MissionError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        data = json.loads(raw.decode("utf-8-sig"), parse_constant=_no_constant)
    except UnicodeDecodeError as exc:
        raise MissionError(f"{path}: not UTF-8 text (byte {exc.start}); export again to rewrite it") from None
    except json.JSONDecodeError as exc:
        raise MissionError(f"{path}: not valid JSON: {exc}; export again to rewrite it") from None
    except ValueError as exc:
        raise MissionError(f"{path}: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT:
        raise MissionError(f'{path}: not a uavplan missions manifest (missing "format": "{MANIFEST_FORMAT}")')
    validate_manifest(data, path)
    return data


def _no_constant(name: str):
    raise ValueError(f"{name} is not a number JSON allows")


_MAN_KEYS = {
    "format",
    "version",
    "firmware",
    "swap",
    "cycles",
    "return",
    "scenario",
    "scenario_sha256",
    "scenario_path",
    "scenario_files",
    "plan_path",
    "seed",
    "algorithm",
    "items_counted",
    "feasible",
    "failures",
    "min_slack_s",
    "slack",
    "uavs",
    "airspace",
    "fleet_firmwares",
}
_MAN_AIRSPACE_KEYS = {"zones", "rally_points", "fence_items", "files"}
_MAN_UAV_KEYS = {"id", "files", "params", "items", "cruise_altitude_m", "route", "flight_time_s", "notes", "pad", "base", "sysid"}
_PAD_KEYS = {"lat", "lon", "east_m", "north_m"}


def validate_manifest(data: dict[str, Any], path: str | os.PathLike) -> None:
    """Check every key of an export manifest; ``MissionError`` names the file and the first bad key."""
    from uavplan.jsoncheck import Schema, is_int, is_num

    c = Schema(Path(path), MissionError)
    c.keys(data, "", _MAN_KEYS, ("format", "version", "firmware", "uavs"))
    if data["version"] != MANIFEST_VERSION:
        raise MissionError(f"{path}: manifest version {data['version']!r} is not supported (expected {MANIFEST_VERSION})")
    if data["firmware"] not in FIRMWARES:
        c.fail("firmware", "px4 or ardupilot", data["firmware"])
    if "swap" in data and data["swap"] not in ("sortie", "continuous"):
        c.fail("swap", "sortie or continuous", data["swap"])
    c.int_(data, "cycles", "cycles", lo=1)
    c.int_(data, "seed", "seed", lo=0)
    for k in ("return", "scenario", "scenario_sha256", "scenario_path", "plan_path", "algorithm", "items_counted"):
        c.type_(data, k, k, str, "a string")
    sfiles = data.get("scenario_files", [])
    if not isinstance(sfiles, list):
        c.fail("scenario_files", "a list of {path, sha256}", sfiles)
    for i, f in enumerate(sfiles):
        c.keys(f, f"scenario_files[{i}]", {"path", "sha256"}, ("path", "sha256"))
        for k in ("path", "sha256"):
            if not isinstance(f[k], str) or not f[k]:
                c.fail(f"scenario_files[{i}].{k}", "a non-empty string", f[k])
    c.type_(data, "feasible", "feasible", bool, "true or false")
    c.num(data, "min_slack_s", "min_slack_s", lo=0.0)
    fails = data.get("failures", [])
    if not isinstance(fails, list):
        c.fail("failures", "a list", fails)
    for i, f in enumerate(fails):
        key = f"failures[{i}]"
        c.keys(
            f,
            key,
            {"uav", "node", "required_s", "actual_s", "overdue_s", "min_slack_s"},
            ("uav", "node", "required_s", "actual_s"),
        )
        c.int_(f, "uav", f"{key}.uav", lo=1)
        if f["node"] is not None and not (is_int(f["node"]) and f["node"] > 0):
            c.fail(f"{key}.node", "a node id or null (the endurance)", f["node"])
        for k in ("required_s", "actual_s", "overdue_s"):
            c.num(f, k, f"{key}.{k}")
        c.num(f, "min_slack_s", f"{key}.min_slack_s", lo=0.0)
    slack = data.get("slack", {})
    if not isinstance(slack, dict):
        c.fail("slack", "an object of UAV id -> {slack_s, node, name}", slack)
    for k, rec in slack.items():
        key = f"slack.{k}"
        if not k.isdigit():
            c.fail("slack", "UAV ids as keys", k)
        c.keys(rec, key, {"slack_s", "node", "name"}, ("slack_s", "node"))
        c.num(rec, "slack_s", f"{key}.slack_s")
        c.int_(rec, "node", f"{key}.node", lo=1)
        c.type_(rec, "name", f"{key}.name", str, "a string")
    if "airspace" in data:
        a = data["airspace"]
        c.keys(a, "airspace", _MAN_AIRSPACE_KEYS, tuple(sorted(_MAN_AIRSPACE_KEYS)))
        for k in ("zones", "rally_points", "fence_items"):
            c.int_(a, k, f"airspace.{k}", lo=0)
        if not isinstance(a["files"], dict) or set(a["files"]) - {"fence", "rally"}:
            c.fail("airspace.files", "an object with fence and/or rally file names", a["files"])
        for kind, name in a["files"].items():
            if not isinstance(name, str) or not name or Path(name).name != name or name in (".", ".."):
                c.fail(f"airspace.files.{kind}", "a file name in the export folder (no folders)", name)
    uavs = data["uavs"]
    if not isinstance(uavs, list) or not uavs:
        c.fail("uavs", "a non-empty list of UAV objects", uavs)
    seen = set()
    for i, u in enumerate(uavs):
        key = f"uavs[{i}]"
        c.keys(u, key, _MAN_UAV_KEYS, ("id", "files"))
        c.int_(u, "id", f"{key}.id", lo=1)
        if u["id"] in seen:
            raise MissionError(f"{path}: key '{key}.id': UAV {u['id']} is listed twice")
        seen.add(u["id"])
        files = u["files"]
        if not isinstance(files, dict) or set(files) - {"plan", "waypoints"}:
            c.fail(f"{key}.files", "an object with plan and/or waypoints file names", files)
        for kind, name in files.items():
            if not isinstance(name, str) or not name or Path(name).name != name or name in (".", ".."):
                c.fail(f"{key}.files.{kind}", "a file name in the export folder (no folders)", name)
        params = u.get("params", {})
        if not isinstance(params, dict) or not all(isinstance(k, str) and k and is_num(v) for k, v in params.items()):
            c.fail(f"{key}.params", "an object of parameter name -> number", params)
        c.int_(u, "items", f"{key}.items", lo=0)
        c.num(u, "cruise_altitude_m", f"{key}.cruise_altitude_m")
        c.num(u, "flight_time_s", f"{key}.flight_time_s")
        if "pad" in u:
            c.keys(u["pad"], f"{key}.pad", _PAD_KEYS, tuple(sorted(_PAD_KEYS)))
            for k in sorted(_PAD_KEYS):
                c.num(u["pad"], k, f"{key}.pad.{k}")
        if "route" in u and not (isinstance(u["route"], list) and all(is_int(x) for x in u["route"])):
            c.fail(f"{key}.route", "a list of node ids", u["route"])
        if "notes" in u and not (isinstance(u["notes"], list) and all(isinstance(x, str) for x in u["notes"])):
            c.fail(f"{key}.notes", "a list of strings", u["notes"])
        c.type_(u, "base", f"{key}.base", str, "a string (the UAV's base id)")
        if "sysid" in u and not (is_int(u["sysid"]) and 1 <= u["sysid"] <= 255):
            c.fail(f"{key}.sysid", "a MAVLink system id 1..255", u["sysid"])
    if "fleet_firmwares" in data:  # a split export (issue 27): every UAV's firmware, the same in each manifest
        ff = data["fleet_firmwares"]
        if not isinstance(ff, dict) or not ff or not all(k.isdigit() and int(k) > 0 and v in FIRMWARES for k, v in ff.items()):
            c.fail("fleet_firmwares", 'an object of UAV id -> "px4" or "ardupilot"', ff)
        for i, u in enumerate(uavs):
            if ff.get(str(u["id"])) != data["firmware"]:
                c.fail(f"uavs[{i}].id", f"a UAV that fleet_firmwares gives {data['firmware']}", u["id"])


def firmware_from_name(path: str | os.PathLike) -> str | None:
    """The firmware an exported file's name says (``uav1-px4.waypoints`` -> "px4"), else None."""
    stem = Path(path).stem.lower()
    for fw in FIRMWARES:
        if stem.endswith("-" + fw):
            return fw
    return None


def manifest_firmware(folder: Path, firmware: str | None, names: OptionNames = NAMES) -> str:
    """The firmware whose export manifest ``folder`` holds: ``firmware`` if given, else the only one there
    (a ``MissionError`` asking for ``names.firmware`` when it holds both)."""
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
        raise MissionError(f"{folder}: holds missions for px4 and ardupilot; choose one with {names.firmware}")
    return have[0]


# What the manifests of one split export (``--firmware auto`` with a roster naming firmwares) share: a manifest pair
# that differs in any of these was not written by one export.
_SPLIT_SAME = (
    "fleet_firmwares",
    "scenario_sha256",
    "scenario_path",
    "plan_path",
    "seed",
    "algorithm",
    "swap",
    "cycles",
    "return",
)


def _fleet_firmwares(man: dict[str, Any]) -> dict[int, str]:
    return {int(k): v for k, v in (man.get("fleet_firmwares") or {}).items()}


def export_manifests(
    folder: str | os.PathLike, firmware: str | None = None, names: OptionNames = NAMES
) -> list[tuple[str, Path, dict[str, Any]]]:
    """The manifests an export folder's fleet is made of, as (firmware, path, manifest), checked.

    ``firmware`` given: that one manifest. Otherwise the only one there, or, when the folder holds both, both if they
    are one split export (``export --firmware auto`` with a roster naming each UAV's firmware: each carries the same
    ``fleet_firmwares``, issue 27), so every UAV flies its own firmware's mission. A ``MissionError`` when they are
    not one export (the other manifest's ``fleet_firmwares``, scenario, plan, seed, swap or cycles differ), when a UAV
    that ``fleet_firmwares`` names has no mission (its firmware's manifest is gone, or does not list it), and, as
    before, when the folder holds both firmwares' missions of an export that was not split (choose one with
    ``names.firmware``).
    """
    folder = Path(folder)
    if firmware is not None:
        fw = manifest_firmware(folder, firmware, names)
        return [(fw, folder / manifest_name(fw), read_manifest(folder, fw, names))]
    have = [fw for fw in FIRMWARES if (folder / manifest_name(fw)).is_file()]
    if len(have) <= 1:
        fw = manifest_firmware(folder, None, names)
        found = [(fw, folder / manifest_name(fw), read_manifest(folder, fw, names))]
    else:
        found = [(fw, folder / manifest_name(fw), read_manifest(folder, fw, names)) for fw in have]
        split = [bool(m.get("fleet_firmwares")) for _, _, m in found]
        if not any(split):
            raise MissionError(f"{folder}: holds missions for px4 and ardupilot; choose one with {names.firmware}")
        if not all(split):
            one = next(p for (_, p, _), s in zip(found, split) if s)
            other = next(p for (_, p, _), s in zip(found, split) if not s)
            raise MissionError(
                f"{folder}: {one.name} is a split export (each UAV in its own firmware) but {other.name} is not (exported "
                f"separately): export again into an empty folder, or choose one with {names.firmware}"
            )
        (_, p0, m0), (_, p1, m1) = found
        for key in _SPLIT_SAME:
            if m0.get(key) != m1.get(key):
                raise MissionError(
                    f"{folder}: {p0.name} and {p1.name} are not one export: their {key!r} differs ({m0.get(key)!r} vs "
                    f"{m1.get(key)!r}); export again into an empty folder, or choose one with {names.firmware}"
                )
    fleet = _fleet_firmwares(found[0][2])
    if fleet and firmware is None:  # a split export: every UAV it names has its mission in its own firmware's manifest
        listed = {u["id"]: fw for fw, _, m in found for u in m["uavs"]}
        for uav, fw in sorted(fleet.items()):
            if uav in listed:
                continue
            mpath = folder / manifest_name(fw)
            where = f"{mpath.name} does not list it" if mpath.is_file() else f"{mpath.name} is not in the folder"
            raise MissionError(
                f"{folder}: UAV {uav}'s mission is missing: the export gives it {fw} (fleet_firmwares) but {where}; export "
                f"again, or choose the other firmware's UAVs alone with {names.firmware}"
            )
    return found


def export_sysids(manifests: Iterable[tuple[str, Path, dict[str, Any]]]) -> dict[int, int]:
    """UAV id -> the system id the scenario's roster gives it (``[[uavs]] sysid``, recorded in the manifests)."""
    return {int(u["id"]): int(u["sysid"]) for _, _, m in manifests for u in m["uavs"] if "sysid" in u}


def _load_manifest_missions(folder: Path, firmware: str | None, names: OptionNames) -> list:
    found = export_manifests(folder, firmware, names)
    missions = [m for fw, mpath, man in found for m in _manifest_missions(folder, fw, mpath, man)]
    return sorted(missions, key=lambda m: m.uav_id)


def _manifest_missions(folder: Path, fw_req: str, mpath: Path, man: dict[str, Any]) -> list:
    from dataclasses import replace

    from uavplan.missions.formats.qgc_plan import read_plan
    from uavplan.missions.formats.waypoints import read_waypoints

    fw = man.get("firmware", fw_req)
    if fw != fw_req:
        raise MissionError(f"{mpath}: missions are for {fw!r}, not {fw_req}")
    uavs = man.get("uavs")
    if not isinstance(uavs, list) or not uavs:
        raise MissionError(f"{mpath}: lists no UAVs")
    missions = []
    for u in uavs:
        uid = u["id"]  # read_manifest checked every key
        files = u["files"]
        params = {k: float(v) for k, v in (u.get("params") or {}).items()}
        name = files.get("plan") or files.get("waypoints")
        if name and not (folder / name).is_file():  # say which manifest names it: the file alone says little
            raise MissionError(f"{mpath}: UAV {uid}'s file {name!r} is not in {folder}; export again")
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


def load_export(source: str | os.PathLike, firmware: str | None = None, names: OptionNames = NAMES) -> list:
    """The ``Mission``s to upload from an export folder (its ``missions-{firmware}.json``) or one file.

    Folder: the manifest of ``firmware`` (or the only one there, or both of a split export:
    ``export_manifests``, every UAV in its own firmware, in UAV order); each UAV's .plan (else
    .waypoints) with the manifest's params merged over the file's. A ``.plan`` file carries its
    firmware (``firmware``, if given, must match). A ``.waypoints`` file does not: ``firmware``
    if given, else what its name says (``uav1-px4.waypoints``, as ``export`` names it), else
    ``MissionError`` asking for one. Raises ``MissionError`` naming the file; messages name the
    ``firmware`` choice as ``names.firmware`` says (the CLI: ``--firmware``).
    """
    from uavplan.missions.formats.qgc_plan import read_plan, uav_id_from_name
    from uavplan.missions.formats.waypoints import read_waypoints

    path = Path(source)
    if path.is_dir():
        return _load_manifest_missions(path, firmware, names)
    if not path.exists():
        raise MissionError(f"{path}: no such file or folder")
    suffix = path.suffix.lower()
    if suffix == ".plan":
        m = read_plan(path)
        if firmware is not None and m.firmware != firmware:
            raise MissionError(f"{path}: is a {m.firmware} mission, not {names.firmware} {firmware}")
        return [m]
    if suffix in (".waypoints", ".txt"):
        if path.name.lower() in _ARDUPILOT_ONLY:
            raise MissionError(
                f"{path}: is an export's {path.stem} file, not a mission; give the export folder (or a uav{{n}}-… file)"
            )
        fw = firmware or firmware_from_name(path)
        if fw is None:
            raise MissionError(f"{path}: a .waypoints file does not say its firmware; give {names.firmware} px4 or ardupilot")
        uav_id = uav_id_from_name(path)
        return [read_waypoints(path, firmware=fw, uav_id=1 if uav_id is None else uav_id)]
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
    "manifest_firmware",
    "export_manifests",
    "export_sysids",
    "manifest_name",
    "read_manifest",
    "remove_stale",
    "stale_files",
]
