"""uavplan download: save the mission a vehicle holds as a .plan or .waypoints file."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from uavplan.cli._common import add_json, add_quiet, print_json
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
    from uavplan.formats.qgc_plan import write_plan
    from uavplan.formats.waypoints import write_waypoints
    from uavplan.link import Timeouts, connect, download_mission, load_signing_key
    from uavplan.mission import Mission

    out = Path(args.output)
    suffix = out.suffix.lower()
    if suffix not in (".plan", ".waypoints"):
        raise UavplanError(f"-o {out}: the extension must be .plan or .waypoints")
    if args.timeout <= 0:
        raise UavplanError(f"--timeout must be > 0, got {args.timeout}")
    key = load_signing_key(args.signing_key) if args.signing_key else None
    t = replace(Timeouts(), heartbeat_s=args.timeout)
    with connect(args.connect, signing_key=key) as link:
        info = link.wait_heartbeat(sysid=args.sysid, timeout=args.timeout)
        fw = info.firmware or args.firmware
        if args.firmware and info.firmware and args.firmware != info.firmware:
            raise UavplanError(f"--firmware {args.firmware}, but vehicle sysid {info.sysid} reports {info.firmware}")
        if fw is None:
            raise UavplanError(
                f"vehicle sysid {info.sysid}: autopilot type {info.autopilot} is neither PX4 nor ArduPilot; give --firmware"
            )
        items = download_mission(link, (info.sysid, info.compid), timeouts=t)
    mission = Mission.from_wire(items, fw, uav_id=args.uav if args.uav is not None else info.sysid)
    if suffix == ".plan":
        write_plan(out, mission)
    else:
        write_waypoints(out, mission)
    if args.json:
        print_json({"sysid": info.sysid, "firmware": fw, "items": len(items), "file": str(out)})
    elif not args.quiet:
        sys.stdout.write(f"saved {len(items)} items ({fw}, sysid {info.sysid}) to {out}\n")
    return 0
