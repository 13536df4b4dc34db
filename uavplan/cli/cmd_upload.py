"""uavplan upload: send each UAV's mission to its vehicle, verify it by download, print a table."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from uavplan.cli._common import FLAGS, add_json, add_quiet, collect_warnings, parse_sysid_map, print_json, print_warnings
from uavplan.errors import EXIT_FAILED, EXIT_LINK, EXIT_OK, LinkError, UavplanError, UploadError

if TYPE_CHECKING:  # imported when run: `uavplan --help` does not load pymavlink
    from uavplan.link import FleetResult, LinkOptions, Target
    from uavplan.missions.items import Mission

NAME = "upload"
ORDER = 70
HELP = "upload every UAV's mission to its vehicle over MAVLink and verify it by download"
DESCRIPTION = """\
Upload each UAV's mission (from an export folder's missions-{firmware}.json manifest, or one
.plan / .waypoints file) to its vehicle, all vehicles at once, then download it again and
compare item by item (1e-7 deg, 1 cm). Only a mission read back intact counts as on board.
A .waypoints file's firmware: --firmware, else its name (uav1-px4.waypoints), else the first
vehicle's heartbeat. Parameters the mission needs (an ArduPilot LAND -> TAKEOFF swap:
MIS_OPTIONS bit 2, ORed into the vehicle's value, and DISARM_DELAY=0, even without a manifest),
those the manifest lists and --set-params (set exactly) are set and read back before the upload.

One --connect per vehicle (in the manifest's UAV order), or a single --connect with several
vehicles behind it (UAV n -> sysid n, or the sysid the scenario's [[uavs]] gives it, unless
--sysid-map says otherwise).
A folder exported with each UAV in its own firmware (--firmware auto, a roster naming them) is
one fleet: each vehicle gets its own firmware's mission; a vehicle whose heartbeat's autopilot is
not its mission's firmware refuses the whole upload (exit 1, nothing written).
From an export folder, the vehicles that verified their mission are recorded in it
(vehicles-{firmware}.json: UAV, sysid, link, why, items, digest), and `uavplan watch` reaches
the same vehicles through it; --verify-only refreshes the record too.
The manifest records the plan's scenario: if it changed since planning (or is gone) the missions
are refused (exit 2, nothing sent; plan and export again), as report and export refuse the plan.
It records the plan's feasibility: the missions of an infeasible plan are refused
(exit 1, nothing sent) unless --allow-infeasible is given, which warns on every run; a UAV whose
slack is below 30 s is warned about, naming the site that goes overdue first.
When the plan's scenario has zones or rally points, each vehicle first gets the fence (the zones as
drawn) and the rally points, each read back and compared item by item, then its mission; a mission
with a leg into a keep-out zone (or out of the keep-in area) is refused before anything is written
(exit 1). --enable-fence then turns the fence on (ArduPilot: FENCE_ENABLE=1 and FENCE_TYPE bit 4;
PX4: GF_ACTION=2, hold, when it was 0 or 1); the summary says whether it is on, as the vehicle's
parameters say (PX4 enforces a stored fence unless GF_ACTION is 0 or 1, flag or not). A scenario
without zones or rally points sends and clears nothing of them; a fence or rally points the vehicle
holds anyway are warned about.
Exit 0 all verified, 1 an infeasible plan refused or a vehicle refused or lost its mission (named), 2 bad input
(a stale plan too), 3 link failure (URL cannot be opened, no heartbeat within --timeout).

examples:
  uavplan upload out/ --connect udpin:127.0.0.1:14550
  uavplan upload out/ --firmware ardupilot --connect udpout:127.0.0.1:14552 --connect udpout:127.0.0.1:14562
  uavplan upload out/ --connect udpin:0.0.0.0:14550 --sysid-map 1=11,2=12 --set-params MIS_OPTIONS=4,DISARM_DELAY=0
  uavplan upload out/uav1-px4.plan --connect tcp:127.0.0.1:5760 --signing-key fleet.key
  uavplan upload out/ --connect tcp:127.0.0.1:5760 --verify-only      # is the right mission still on board?
  uavplan upload out/ --connect tcp:127.0.0.1:5760 --enable-fence     # the zones as the vehicle's fence, on
"""


def add_arguments(p) -> None:
    p.add_argument("source", help="export folder (with missions-{firmware}.json) or one .plan / .waypoints file")
    p.add_argument(
        "--connect",
        action="append",
        required=True,
        metavar="URL",
        help="pymavlink connection: udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, serial:/dev/ttyUSB0:57600 "
        "(repeat: one per vehicle)",
    )
    p.add_argument(
        "--sysid-map",
        default=None,
        metavar="UAV=SYSID,...",
        help="vehicle system id of each UAV, e.g. 1=1,2=2 (default: UAV n is sysid n behind a shared link; "
        "the first autopilot heard on a link of its own)",
    )
    p.add_argument(
        "--firmware",
        choices=("px4", "ardupilot"),
        default=None,
        help="which export to upload when the folder has both (default: every UAV's own when the export is split by "
        "firmware, else the first vehicle's, from its heartbeat); "
        "firmware of a .waypoints file (default: its name's -px4 / -ardupilot suffix, else the first vehicle's heartbeat)",
    )
    p.add_argument("--uav", default=None, metavar="N[,M…]", help="upload only these UAVs")
    p.add_argument(
        "--set-params",
        default=None,
        metavar="NAME=VALUE,...",
        help="extra vehicle parameters to set (and read back) before the upload, e.g. MIS_OPTIONS=4",
    )
    p.add_argument(
        "--signing-key",
        default=None,
        metavar="FILE",
        help="MAVLink 2 signing key file (32 raw bytes or 64 hex characters); every message is signed",
    )
    p.add_argument(
        "--timeout", type=float, default=10.0, metavar="S", help="seconds to wait for each vehicle's heartbeat (default 10)"
    )
    p.add_argument("--retries", type=int, default=5, help="resends per message before a transfer attempt gives up (default 5)")
    p.add_argument(
        "--source-system",
        type=int,
        default=255,
        metavar="SYSID",
        help="our own MAVLink system id (default 255; use another when a GCS on the same link is 255)",
    )
    p.add_argument(
        "--timeout-scale",
        type=float,
        default=1.0,
        metavar="F",
        help="multiply the protocol timeouts (1.5 s count/ack, 0.25 s item) for slow radio links",
    )
    p.add_argument(
        "--verify-only",
        action="store_true",
        help="write nothing: read each vehicle's mission (and the parameters it needs) back and compare; "
        "exit 1 naming every item that differs",
    )
    p.add_argument(
        "--enable-fence",
        action="store_true",
        help="turn the uploaded fence on (ArduPilot FENCE_ENABLE=1 with FENCE_TYPE bit 4; PX4 GF_ACTION=2 when it is "
        "0 or 1); with --verify-only: fail unless it is on. Needs zones in the plan's scenario",
    )
    p.add_argument(
        "--allow-infeasible",
        action="store_true",
        help="upload the missions of a plan the manifest records as infeasible (refused without it; warns)",
    )
    add_json(p)
    add_quiet(p)


def _int_list(text: str, what: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise UavplanError(f"{what}: expected comma-separated integers, got {text!r}") from None


def load_missions(source: str, firmware: str | None = None) -> list[Mission]:
    """The Missions to upload (kept for callers of the old name): ``uavplan.missions.formats.load_export``."""
    from uavplan.missions.formats import load_export

    return load_export(source, firmware)


def _link_options(args) -> LinkOptions:
    """--source-system, --signing-key (read now) and --timeout as the library's link options."""
    from uavplan.link import LinkOptions, load_signing_key

    key = load_signing_key(args.signing_key) if args.signing_key else None
    return LinkOptions(source_system=args.source_system, signing_key=key, heartbeat_s=args.timeout)


def _chosen(missions: list[Mission], uavs: str | None, source: str) -> list[Mission]:
    """The missions --uav names (all without it)."""
    if not uavs:
        return missions
    want = _int_list(uavs, "--uav")
    unknown = sorted(set(want) - {m.uav_id for m in missions})
    if unknown:
        raise UavplanError(f"--uav: no mission for UAV {', '.join(map(str, unknown))} in {source}")
    return [m for m in missions if m.uav_id in want]


def _print_targets(targets: list[Target], table: bool) -> None:
    """The UAV -> vehicle lines (unless --json or --quiet), and a warning for every UAV that does not go to its own
    sysid or goes over another link than given (always: a safety warning, printed even with --quiet)."""
    from uavplan.link import mapping_warnings

    if table:
        for t in targets:
            sys.stdout.write(f"UAV {t.uav_id} -> sysid {t.sysid} ({t.vehicle.firmware or 'autopilot'}) on {t.url}: {t.reason}\n")
        sys.stdout.flush()
    for w in mapping_warnings(targets):
        sys.stderr.write(f"warning: {w}\n")


def run(args) -> int:
    from uavplan.missions.formats import load_export
    from uavplan.link import Timeouts, firmware_for_source, parse_params, source_decides_firmware, upload_missions
    from uavplan.missions.gates import export_airspace, export_sysids_of, upload_gate

    if args.timeout <= 0 or args.timeout_scale <= 0 or args.retries < 0:
        raise UavplanError("--timeout and --timeout-scale must be > 0, --retries >= 0")
    if not 1 <= args.source_system <= 255:
        raise UavplanError(f"--source-system must be 1..255, got {args.source_system}")
    firmware = args.firmware
    if firmware is None and not source_decides_firmware(args.source):  # ask the first vehicle (its key read only then)
        firmware = firmware_for_source(args.source, args.connect[0], _link_options(args), FLAGS)
    missions = _chosen(load_export(args.source, firmware, FLAGS), args.uav, args.source)
    # --verify-only writes nothing: an infeasible plan is still worth checking (its warnings still print).
    # A stale plan (its scenario edited since planning) is refused either way: a PlanError, exit 2.
    with collect_warnings() as caught:  # what loading the plan's scenario warns about
        try:
            loud = upload_gate(
                args.source, firmware, args.allow_infeasible or args.verify_only, [m.uav_id for m in missions], FLAGS
            )
        finally:
            print_warnings(caught, args.quiet)
    for w in loud:
        sys.stderr.write(f"warning: {w}\n")  # safety warnings: printed even with --quiet
    airspace = export_airspace(args.source, firmware, FLAGS)  # the fence and rally points, from the checked scenario
    if args.enable_fence and (airspace is None or not airspace.zones):
        raise UavplanError(
            f"--enable-fence: {args.source}: the plan's scenario has no zones, so there is no fence to turn on "
            f"(add [[zones]] to the scenario, plan and export again, or drop --enable-fence)"
        )
    extra = parse_params(args.set_params) if args.set_params else {}
    sysids = parse_sysid_map(args.sysid_map)
    urls = list(args.connect)
    if len(urls) not in (1, len(missions)):
        raise UavplanError(f"--connect given {len(urls)} times for {len(missions)} UAVs: give one per UAV, or one shared link")
    with collect_warnings() as caught:  # a vehicle record that cannot be written
        try:
            results = upload_missions(
                missions,
                [urls[0] if len(urls) == 1 else urls[i] for i in range(len(missions))],
                sysids,
                options=_link_options(args),
                timeouts=replace(Timeouts(retries=args.retries).scaled(args.timeout_scale), heartbeat_s=args.timeout),
                params=extra,
                verify_only=args.verify_only,
                names=FLAGS,
                on_targets=lambda targets: _print_targets(targets, not (args.json or args.quiet)),
                record_dir=args.source if Path(args.source).is_dir() else None,  # vehicles-{firmware}.json, for watch
                airspace=airspace,
                enable_fence=args.enable_fence,
                planned=export_sysids_of(args.source, firmware, FLAGS),  # the roster's [[uavs]] sysid, as exported
            )
        finally:
            print_warnings(caught)  # printed even with --quiet: watch relies on the record
    return _report(args, results)


def _fence_row(rep) -> dict | None:
    """The JSON of a vehicle's fence: None when the plan sends none (and the vehicle holds none of another job's)."""
    if rep is None or (rep.fence_items is None and not rep.fence_warnings):
        return None
    return {
        "items": rep.fence_items,
        "rally_points": rep.rally_points,
        "on": rep.fence_on,
        "state": rep.fence_text or None,
        "warnings": list(rep.fence_warnings),
    }


def _report(args, results: list[FleetResult]) -> int:
    """The table (or JSON), an error line per vehicle that does not hold its mission, and the exit code."""
    rows = [
        {
            "uav": r.uav_id,
            "sysid": r.sysid,
            "url": r.url,
            "items": r.items,
            "ok": r.ok,
            "result": "verified" if r.ok else "FAILED",
            "seconds": round(r.seconds, 3),
            "params": dict(r.report.params) if r.report else {},
            "error": None if r.ok else str(r.error),
            "fence": _fence_row(r.report),
        }
        for r in results
    ]
    failed = [r for r in results if not r.ok]
    if args.json:
        print_json({"ok": not failed, "vehicles": rows})
    elif not args.quiet:
        out = sys.stdout
        out.write(f"{'uav':>4} {'sysid':>5} {'items':>6}  {'result':<9} {'seconds':>8}  link\n")
        for row in rows:
            sid = "?" if row["sysid"] is None else str(row["sysid"])
            out.write(f"{row['uav']:>4} {sid:>5} {row['items']:>6}  {row['result']:<9} {row['seconds']:>8.2f}  {row['url']}\n")
        if not failed:
            if args.verify_only:
                out.write(f"all {len(rows)} vehicle(s) hold their mission (read back; nothing written)\n")
            else:
                out.write(f"all {len(rows)} mission(s) verified on board\n")
    for r in results:
        rep = r.report
        if rep is None:
            continue
        if rep.fence_items is not None and not (args.json or args.quiet):
            hint = " (--enable-fence turns it on)" if rep.fence_on is False else ""
            sys.stdout.write(
                f"UAV {r.uav_id}: fence {rep.fence_items} item(s), {rep.rally_points} rally point(s) read back intact; "
                f"fence {rep.fence_text}{hint}\n"
            )
        for w in rep.fence_warnings:
            sys.stderr.write(f"warning: UAV {r.uav_id}: {w}\n")  # safety: printed even with --quiet or --json
    for r in failed:
        sys.stderr.write(f"error: UAV {r.uav_id}: {r.error}\n")
    if not failed:
        return EXIT_OK
    for r in failed:
        if r.error is not None and not isinstance(r.error, UavplanError):
            raise r.error  # a bug: keep its traceback
    sys.stderr.write(
        f"error: {len(failed)} of {len(rows)} vehicle(s) do NOT hold their mission: UAV "
        + ", ".join(str(r.uav_id) for r in failed)
        + "\n"
    )
    link_only = all(isinstance(r.error, LinkError) and not isinstance(r.error, UploadError) for r in failed)
    return EXIT_LINK if link_only else EXIT_FAILED
