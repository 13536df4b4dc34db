"""uavplan serve: a plan on the operator's map, in a local web page (issue 28)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from uavplan.cli._common import load_plan_arg
from uavplan.errors import EXIT_OK

NAME = "serve"
ORDER = 58
HELP = "show a plan on a map in a local web page: sites, routes, zones, rally points (read-only)"
DESCRIPTION = """\
Serve one page that draws a plan: the base and pads, every site (coloured by whether the plan
meets its period: green ok, red overdue, grey unserved; hover for its period and the plan's
longest revisit), each UAV's route in its colour (through the corners round the zones), the
keep-out zones, the keep-in area and the rally points. `watch --web` and `patrol --web` show the
same map live, with every site's revisit clock, the vehicles and the alarms.

Offline first: without --tiles the map draws on a plain background with a scale bar and a
north arrow, and everything the page needs (Leaflet included) ships with uavplan. The page is
read-only. It is served on 127.0.0.1 unless --bind says otherwise; any other address needs the
random access token printed with the address. GET /state.json is the data the page draws.

Runs until Ctrl-C. Exit 0, 2 bad input.

examples:
  uavplan serve out/
  uavplan serve out/plan.json --port 0
  uavplan serve out/ --tiles http://127.0.0.1:8080/{z}/{x}/{y}.png
"""


def add_arguments(p) -> None:
    from uavplan.cli.cmd_watch import add_web_arguments

    p.add_argument("plan", help="plan.json written by `uavplan plan` (or its folder)")
    add_web_arguments(p, live=False)
    p.add_argument("--seconds", type=float, default=None, metavar="S", help="stop after S seconds (default: Ctrl-C)")


def run(args) -> int:
    from uavplan.cli.cmd_watch import print_web
    from uavplan.ops.webmap import MapServer, map_data

    path = Path(args.plan)
    if path.is_dir():
        path = path / "plan.json"
    plan, scen = load_plan_arg(str(path))
    with MapServer(map_data(plan, scen), host=args.bind, port=args.port, tiles=args.tiles) as web:
        print_web(web.url, args.bind)
        sys.stderr.write("serving until Ctrl-C\n")
        end = None if args.seconds is None else time.monotonic() + args.seconds
        try:
            while end is None or time.monotonic() < end:
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
    return EXIT_OK
