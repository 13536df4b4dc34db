"""uavplan download: save the mission a vehicle holds as a .plan or .waypoints file."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from uavplan.cli._common import FLAGS, add_json, add_quiet, print_json
from uavplan.errors import UavplanError

NAME = "download"
ORDER = 71
HELP = "read the mission a vehicle holds and save it as .plan or .waypoints"
DESCRIPTION = """\
Download the mission of one vehicle over MAVLink and write it as a QGroundControl .plan or a
QGC WPL 110 .waypoints file (chosen by the extension of -o). The firmware comes from the
vehicle's heartbeat (--firmware for other autopilots). ArduPilot's seq 0 (home) becomes the
file's home; it reads 0,0,0 until the vehicle has a home position.
Exit 0 saved, 1 the transfer failed, 2 bad input, 3 link failure.

examples:
  uavplan download --connect udpin:127.0.0.1:14550 -o onboard.plan
  uavplan download --connect tcp:127.0.0.1:5760 --sysid 2 -o uav2.waypoints
"""


def add_arguments(p) -> None:
    p.add_argument("--connect", required=True, metavar="URL", help="pymavlink connection string (see `uavplan upload -h`)")
    p.add_argument("--sysid", type=int, default=None, help="vehicle system id (default: the first autopilot heard)")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="output file, .plan or .waypoints")
    p.add_argument(
        "--firmware",
        choices=("px4", "ardupilot"),
        default=None,
        help="firmware of the vehicle when its heartbeat does not say (default: from the heartbeat)",
    )
    p.add_argument("--uav", type=int, default=None, help="UAV id to record in the file (default: the sysid)")
    p.add_argument("--signing-key", default=None, metavar="FILE", help="MAVLink 2 signing key file")
    p.add_argument("--timeout", type=float, default=10.0, metavar="S", help="seconds to wait for the heartbeat (default 10)")
    add_json(p)
    add_quiet(p)


def run(args) -> int:
    from uavplan.missions.formats.qgc_plan import write_plan
    from uavplan.missions.formats.waypoints import write_waypoints
    from uavplan.link import LinkOptions, Timeouts, download_vehicle_mission, load_signing_key

    out = Path(args.output)
    suffix = out.suffix.lower()
    if suffix not in (".plan", ".waypoints"):
        raise UavplanError(f"-o {out}: the extension must be .plan or .waypoints")
    if args.timeout <= 0:
        raise UavplanError(f"--timeout must be > 0, got {args.timeout}")
    key = load_signing_key(args.signing_key) if args.signing_key else None
    got = download_vehicle_mission(
        args.connect,
        sysid=args.sysid,
        firmware=args.firmware,
        uav_id=args.uav,
        options=LinkOptions(signing_key=key, heartbeat_s=args.timeout),
        timeouts=replace(Timeouts(), heartbeat_s=args.timeout),
        names=FLAGS,
    )
    if suffix == ".plan":
        write_plan(out, got.mission)
    else:
        write_waypoints(out, got.mission)
    sysid, fw, n = got.vehicle.sysid, got.firmware, len(got.items)
    if args.json:
        print_json({"sysid": sysid, "firmware": fw, "items": n, "file": str(out)})
    elif not args.quiet:
        sys.stdout.write(f"saved {n} items ({fw}, sysid {sysid}) to {out}\n")
    return 0
