"""uavplan export: a plan.json -> mission files per UAV and firmware, plus fleet maps."""

from __future__ import annotations

import sys

from uavplan.cli._common import FLAGS, add_json, add_quiet, collect_warnings, print_json, print_warnings

NAME = "export"
ORDER = 40
HELP = "write each UAV's mission (.plan, .waypoints) for PX4/ArduPilot and the fleet map (.geojson, .kml)"
DESCRIPTION = """\
Turn a plan.json into the missions the autopilots fly and the files ground stations open:
uav{n}-{firmware}.plan (QGroundControl), uav{n}-{firmware}.waypoints (Mission Planner,
MAVProxy), fleet.geojson and fleet.kml (maps), and missions-{firmware}.json (a manifest: files,
item counts, vehicle parameters the mission needs). A scenario with zones or rally points puts
them in every .plan (geoFence, rallyPoints) and, for ArduPilot, into fence.waypoints and
rally.waypoints (MAVProxy `fence load`, Mission Planner's plan screen). A mission is one energy cycle: set speed,
take off, fly the route, land (or RTL) at the base. --swap continuous --cycles N strings N cycles
together with a landing and a NAV_DELAY of the swap time between them (SITL, unattended runs);
on ArduPilot that needs MIS_OPTIONS=4 and DISARM_DELAY=0 (the export says so).

The missions of an infeasible plan (a period or the battery endurance missed) are refused,
exit 1, unless --allow-infeasible is given; then every run warns. The manifest records the
plan's feasibility, its failures and each UAV's slack, which `uavplan upload` checks again.

examples:
  uavplan export out/plan.json --firmware px4 -o out/
  uavplan export out/plan.json --firmware both --format plan,waypoints -o out/missions
  uavplan export out/plan.json --firmware ardupilot --swap continuous --cycles 3 --altitude-step-m 5
"""


def add_arguments(p) -> None:
    p.add_argument("plan", help="plan.json written by `uavplan plan`")
    p.add_argument(
        "--firmware",
        default="auto",
        help="px4, ardupilot or both (comma list allowed); default: each UAV's own when [[uavs]] names it, else px4",
    )
    p.add_argument(
        "--format",
        default="plan,waypoints,geojson,kml",
        dest="formats",
        help="comma list of plan, waypoints, geojson, kml (default: all)",
    )
    p.add_argument("-o", "--outdir", default=None, help="folder to write into (default: the plan's folder)")
    p.add_argument(
        "--swap",
        choices=("sortie", "continuous"),
        default="sortie",
        help="sortie: one cycle, swap by hand (default); continuous: --cycles cycles in one mission",
    )
    p.add_argument("--cycles", type=int, default=1, help="energy cycles in one continuous mission (default 1)")
    p.add_argument(
        "--return",
        dest="ret",
        choices=("land", "rtl"),
        default=None,
        help="how the (last) cycle ends: LAND at the base or RTL (default: what the scenario's "
        "timing model assumes, [timing] return, else land)",
    )
    p.add_argument(
        "--altitude-step-m",
        type=float,
        default=None,
        help="UAV n cruises at altitude_m + (n-1)*step (default: the scenario's altitude_step_m)",
    )
    p.add_argument("--acceptance-radius-m", type=float, default=2.0, help="waypoint acceptance radius (default 2)")
    p.add_argument("--hold-s", type=float, default=0.0, help="hold time at each waypoint (default 0)")
    p.add_argument(
        "--max-items", type=int, default=None, help="override the firmware's mission size limit (ArduPilot 650, PX4 500)"
    )
    p.add_argument(
        "--allow-infeasible",
        action="store_true",
        help="export the missions of a plan that misses periods or the endurance (refused without it; warns)",
    )
    add_json(p)
    add_quiet(p)


def run(args) -> int:
    from uavplan.missions.formats import manifest_name
    from uavplan.ops.workflow import export_plan_file

    with collect_warnings() as caught:

        def before_write(loud: tuple[str, ...]) -> None:
            print_warnings(caught, args.quiet)
            caught.clear()
            for w in loud:  # safety warnings: printed even with --quiet
                sys.stderr.write(f"warning: {w}\n")

        result = export_plan_file(
            args.plan,
            args.outdir or None,
            firmware=args.firmware,
            formats=args.formats,
            allow_infeasible=args.allow_infeasible,
            before_write=before_write,
            names=FLAGS,
            swap=args.swap,
            cycles=args.cycles,
            ret=args.ret,
            altitude_step_m=args.altitude_step_m,
            acceptance_radius_m=args.acceptance_radius_m,
            hold_s=args.hold_s,
            max_items=args.max_items,
        )
    print_warnings(caught, args.quiet)
    outdir, written, manifests, gone = result.outdir, list(result.written), result.manifests, result.removed
    if gone and not args.quiet and not args.json:
        sys.stderr.write(f"removed {len(gone)} mission file(s) of an earlier export: {', '.join(p.name for p in gone)}\n")
    if args.json:
        print_json({"outdir": str(outdir), "written": [str(w) for w in written], "manifests": manifests})
        return 0
    if args.quiet:
        return 0
    out = sys.stdout
    for fw, man in manifests.items():
        out.write(f"{fw} ({man['swap']}, {man['cycles']} cycle(s), ends with {man['return'].upper()}):\n")
        for u in man["uavs"]:
            names = ", ".join(u["files"].values()) or "(no mission files)"
            out.write(f"  uav {u['id']}: {u['items']} items at {u['cruise_altitude_m']:g} m -> {names}\n")
            if u["params"]:
                out.write("    requires: " + " ".join(f"{k}={v}" for k, v in u["params"].items()) + "\n")
        out.write(f"  manifest: {manifest_name(fw)}\n")
    maps = [w.name for w in written if w.suffix in (".geojson", ".kml")]
    if maps:
        out.write("maps: " + ", ".join(maps) + "\n")
    shared = [w.name for w in written if w.name in ("fence.waypoints", "rally.waypoints")]
    if shared:
        out.write("fence and rally points (MAVProxy, Mission Planner): " + ", ".join(shared) + "\n")
    out.write(f"wrote {len(written)} file(s) to {outdir}\n")
    return 0
