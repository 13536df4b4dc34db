"""uavplan watch: every site's revisit clock, the vehicles' states and early alarms, live from telemetry."""

from __future__ import annotations

import json
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from uavplan.cli._common import FLAGS, add_json, add_quiet
from uavplan.errors import EXIT_FAILED, EXIT_OK

NAME = "watch"
ORDER = 75
PLANS = True  # runs the planners: kernels.for_command (uavplan/cli/__init__.py)
HELP = "watch the flying fleet: each site's revisit clock, vehicle states, alarms before a site goes overdue"
DESCRIPTION = """\
Follow the fleet flying an export's missions (OUT/ with plan.json and missions-{firmware}.json)
over the same connections as `upload` (one --connect per vehicle, or one shared link; UAV n =
sysid n unless --sysid-map says otherwise; without --sysid-map, each UAV goes to the vehicle
its upload recorded in OUT/vehicles-{firmware}.json). First each vehicle's mission is
downloaded and compared with its UAV's: one that holds another (or none) raises a
wrong-mission alarm and none of its visits count until it is checked again (when it starts
flying, or after a replan's verified upload). Visits come from MISSION_ITEM_REACHED of the item
that visits each site (or the position, when the autopilot does not report the item);
predictions from the plan's timing model and each vehicle's progress.

Shows per site: last visit, time since, period, time left, next visit and by whom, status
(ok / soon / overdue); per vehicle: heard ago, armed, mode, item, state (flying / landing /
swap / ground / lost), battery, lag behind the plan, next site and ETA. Alarms, each once and
cleared when resolved: a site predicted overdue (with the lead time), a vehicle on the ground
longer than its swap allows ("launch UAV 2 within 85 s or site 14 goes overdue"), a vehicle not
heard for --lost-after-s, battery below --battery-low.

A live table on a terminal, one line per event otherwise, --json: JSON lines (visit, alarm,
clear, state, replan). Always an event log (--log, default OUT/watch-YYYYMMDD-HHMMSS.jsonl);
`uavplan report OUT/plan.json --flown LOG` turns it into the flown-vs-planned table.

--replan-on-loss: a vehicle lost for --replan-after-s is replanned away (as `uavplan replan
--lost`), the survivors' missions exported into OUT/replan-N/, uploaded and verified (asked
first unless --yes; an infeasible new plan is not uploaded unless --allow-infeasible), made
current on the vehicles in the air, and watched. --speed N watches a simulator running N times
faster than real time in its own seconds.

Ctrl-C or SIGTERM ends the watch (the log's last event is "stop"). Exit 0 no site went
overdue while watched, 1 one did, 2 bad input, 3 link failure.

examples:
  uavplan watch out/ --connect udpin:0.0.0.0:14550
  uavplan watch out/ --connect tcp:127.0.0.1:5760 --connect tcp:127.0.0.1:5770 --connect tcp:127.0.0.1:5780 --json
  uavplan watch out/ --connect udpin:0.0.0.0:14550 --sysid-map 1=11,2=12,3=13 --replan-on-loss --replan-after-s 20
"""


def add_arguments(p) -> None:
    add_watch_arguments(p)
    p.add_argument(
        "--seconds",
        type=float,
        default=None,
        metavar="S",
        help="stop after S seconds of wall-clock time, whatever --speed (default: Ctrl-C)",
    )
    p.add_argument("--until-done", action="store_true", help="stop when every vehicle is on the ground, disarmed, after flying")
    add_json(p)
    add_quiet(p)


def add_watch_arguments(p, patrol: bool = False) -> None:
    """The options ``watch`` and ``patrol`` share."""
    p.add_argument("source", help="export folder with plan.json and missions-{firmware}.json")
    p.add_argument(
        "--connect", action="append", required=True, metavar="URL", help="pymavlink connection (repeat: one per vehicle)"
    )
    p.add_argument("--sysid-map", default=None, metavar="UAV=SYSID,...", help="vehicle system id of each UAV (as for upload)")
    p.add_argument("--firmware", choices=("px4", "ardupilot"), default=None, help="which export to watch when OUT/ has both")
    p.add_argument("--signing-key", default=None, metavar="FILE", help="MAVLink 2 signing key file")
    p.add_argument(
        "--timeout", type=float, default=10.0, metavar="S", help="seconds to wait for each vehicle's heartbeat (default 10)"
    )
    p.add_argument("--source-system", type=int, default=254, metavar="SYSID", help="our MAVLink system id (default 254)")
    p.add_argument(
        "--speed", type=float, default=1.0, metavar="N", help="watch a simulator running N times real time (default 1)"
    )
    p.add_argument(
        "--lost-after-s", type=float, default=5.0, metavar="S", help="a vehicle not heard this long is lost (default 5)"
    )
    p.add_argument("--battery-low", type=float, default=25.0, metavar="PCT", help="battery alarm below this (default 25 %%)")
    p.add_argument("--soon-s", type=float, default=60.0, metavar="S", help="a site is 'soon' with less time left (default 60)")
    p.add_argument(
        "--telemetry-hz", type=float, default=10.0, metavar="HZ", help="stream rate asked of the vehicles (default 10)"
    )
    p.add_argument(
        "--log",
        default=None,
        metavar="FILE",
        help=f"event log (JSON lines; default OUT/{'patrol' if patrol else 'watch'}-<UTC time>.jsonl)",
    )
    p.add_argument("--replan-on-loss", action="store_true", help="replan for the survivors when a vehicle is lost")
    p.add_argument("--replan-after-s", type=float, default=30.0, metavar="S", help="lost this long before a replan (default 30)")
    p.add_argument(
        "--yes",
        action="store_true",
        help="launch the fleet and upload a replan without asking" if patrol else "upload a replan without asking",
    )
    p.add_argument(
        "--allow-infeasible",
        action="store_true",
        help="fly (and upload a replan of) a plan that misses a period (warns)"
        if patrol
        else "upload a replan even when it misses a period (warns)",
    )
    add_web_arguments(p, live=True)


WEB_PORT = 8765  # --web without a port


def add_web_arguments(p, live: bool) -> None:
    """--web [PORT] (live) or --port (serve), --bind, --tiles: the operator's map (uavplan.ops.webmap)."""
    if live:
        p.add_argument(
            "--web",
            nargs="?",
            type=int,
            const=WEB_PORT,
            default=None,
            metavar="PORT",
            help=f"serve the live map on 127.0.0.1:PORT (default {WEB_PORT}; 0: any free port) while watching",
        )
    else:
        p.add_argument("--port", type=int, default=WEB_PORT, metavar="PORT", help=f"port (default {WEB_PORT}; 0: any free port)")
    p.add_argument(
        "--bind",
        default="127.0.0.1",
        metavar="ADDR",
        help="address to serve the map on (default 127.0.0.1, this machine only); any other needs the access token it prints",
    )
    p.add_argument(
        "--tiles",
        default=None,
        metavar="URL-TEMPLATE",
        help="a tile layer under the map, e.g. http://127.0.0.1:8080/{z}/{x}/{y}.png (default: none, a plain background)",
    )


def print_web(url: str, bind: str) -> None:
    """The map's address (and, off loopback, that it carries the access token)."""
    from uavplan.ops.webmap import is_loopback

    note = "" if is_loopback(bind) else " (the access token is part of the address: share it only with who may see the map)"
    sys.stderr.write(f"map: {url}{note}\n")
    sys.stderr.flush()


_TIME_FMT = "%H:%M:%S"


def event_line(e: dict) -> str | None:
    kind = e["event"]
    stamp = time.strftime(_TIME_FMT, time.gmtime(e.get("wall", time.time())))
    if kind == "visit":
        gap = "" if e.get("gap_s") is None else f", {e['gap_s']:.0f} s since the last (period {e['period_s']:.0f} s)"
        src = "" if e.get("source") == "reached" else f" [{e.get('source')}]"
        name = f" ({e['name']})" if e.get("name") else ""
        return f"{stamp} visit  site {e['site']}{name} by UAV {e['uav']} (item {e['seq']}){gap}{src}"
    if kind == "alarm":
        return f"{stamp} ALARM  {e['message']}"
    if kind == "clear":
        return f"{stamp} clear  {e['message']}"
    if kind == "state":
        return f"{stamp} state  UAV {e['uav']}: {e['previous']} -> {e['state']}"
    if kind == "replan":
        return f"{stamp} replan {e.get('step')}: {e.get('message', '')}".rstrip()
    if kind == "mission-check":
        return f"{stamp} check  {e['message']}"
    if kind == "link-error":
        return f"{stamp} LINK   {e['url']}: {e['message']}"
    if kind == "plan":
        return f"{stamp} plan   watching UAV {', '.join(map(str, e['uavs']))} ({e['source']})"
    return None


def _n(v, fmt: str = "{:.0f}") -> str:
    return "-" if v is None else fmt.format(v)


def _tables(snap: dict):
    from rich.console import Group
    from rich.table import Table

    colors = {
        "ok": "green",
        "soon": "yellow",
        "will be late": "yellow",
        "no visit due": "magenta",
        "overdue": "bold red",
        "waiting": "dim",
    }
    st = Table(title=f"sites (seconds; watch clock {snap['t']:.0f})", expand=False)
    for c in ("site", "name", "since", "period", "left", "next in", "by", "visits", "status"):
        st.add_column(c, justify="left" if c in ("name", "status") else "right", no_wrap=True)
    for s in snap["sites"]:
        st.add_row(
            str(s["site"]),
            s["name"],
            _n(s["since_s"]),
            _n(s["period_s"]),
            _n(s["left_s"]),
            _n(s["next_in_s"]),
            _n(s["next_uav"], "UAV {}"),
            str(s["visits"]),
            f"[{colors.get(s['status'], 'white')}]{s['status']}[/]",
        )
    vt = Table(title="vehicles (heard, lag, ETA in s)", expand=False)
    for c in ("UAV", "sys", "heard", "arm", "mode", "item", "state", "batt", "lag", "next", "ETA"):
        vt.add_column(c, justify="right", no_wrap=True)
    for v in snap["vehicles"]:
        vt.add_row(
            str(v["uav"]),
            str(v["sysid"]),
            _n(v["heard_s"], "{:.1f}"),
            "yes" if v["armed"] else "no",
            v["mode"],
            f"{_n(v['item'], '{}')}/{v['items'] - 1}",
            (
                "[bold red]lost[/]"
                if v["state"] == "lost"
                else v["state"]
                if v.get("mission_ok", True)
                else "[bold red]wrong mission[/]"
            ),
            _n(v["battery_pct"], "{}%"),
            _n(None if v["lag_s"] is None else round(v["lag_s"]) + 0, "{:+d}"),
            _n(v["next_site"], "site {}"),
            _n(v["eta_s"], "{:.0f}"),
        )
    at = Table(title="alarms", expand=False, show_header=False)
    at.add_column("alarm")
    for a in snap["alarms"]:
        at.add_row(f"[bold red]{a['message']}[/]")
    if not snap["alarms"]:
        at.add_row("[green]none[/]")
    return Group(st, vt, at)


def confirm_replan_question(question: str) -> bool:
    """Ask on the terminal before a replan is uploaded (never without one: --yes uploads unattended)."""
    if not sys.stdin.isatty():
        sys.stderr.write(f"{question} not asked (no terminal; give --yes to upload unattended)\n")
        return False
    sys.stderr.write(f"{question} [y/N] ")
    sys.stderr.flush()
    return sys.stdin.readline().strip().lower() in ("y", "yes")


def print_targets(targets, log_path: Path, table: bool) -> None:
    """The UAV -> vehicle lines and the log's path (unless --json or --quiet); a warning for every UAV not on its
    own sysid or link (always, on stderr)."""
    from uavplan.link import mapping_warnings

    if table:
        for t in targets:
            sys.stdout.write(f"UAV {t.uav_id} -> sysid {t.sysid} on {t.url}: {t.reason}\n")
        sys.stdout.write(f"event log: {log_path}\n")
        sys.stdout.flush()
    for w in mapping_warnings(targets):
        sys.stderr.write(f"warning: {w}\n")


def print_summary(snap: dict, log_path: Path, overdue: bool) -> None:
    """The end-of-watch table: per site its name, visits, time since the last, period, time left and status;
    then a verdict line."""
    sys.stdout.write(f"{'site':>5} {'name':<12} {'visits':>6} {'since':>7} {'period':>7} {'left':>7}  status\n")
    for s in snap["sites"]:
        sys.stdout.write(
            f"{s['site']:>5} {(s.get('name') or '')[:12]:<12} {s['visits']:>6} {_n(s['since_s']):>7} {_n(s['period_s']):>7} "
            f"{_n(s['left_s']):>7}  {s['status']}\n"
        )
    late = [s for s in snap["sites"] if s["status"] == "overdue"]
    unseen = [s for s in snap["sites"] if s["visits"] == 0]
    if overdue or late:
        names = ", ".join(str(s["site"]) for s in late) or "see the log"
        sys.stdout.write(f"verdict: SOME SITES WENT OVERDUE while watched ({names})\n")
    else:
        sys.stdout.write(
            "verdict: every visited site was revisited within its period while watched"
            + (f"; {len(unseen)} site(s) never visited" if unseen else "")
            + "\n"
        )
    sys.stdout.write(f"event log: {log_path}\n")


def watch_options(args):
    """The ``WatchOptions`` of ``watch``'s (and ``patrol``'s) arguments."""
    from uavplan.ops.live import WatchOptions

    return WatchOptions(
        firmware=args.firmware,
        signing_key_file=args.signing_key,
        heartbeat_s=args.timeout,
        source_system=args.source_system,
        speed=args.speed,
        seconds=getattr(args, "seconds", None),
        until_done=getattr(args, "until_done", False),
        lost_after_s=args.lost_after_s,
        battery_low_pct=args.battery_low,
        soon_s=args.soon_s,
        telemetry_hz=args.telemetry_hz,
        log_path=args.log,
        replan_on_loss=args.replan_on_loss,
        replan_after_s=args.replan_after_s,
        yes=args.yes,
        allow_infeasible=args.allow_infeasible,
        web_port=args.web,
        web_bind=args.bind,
        web_tiles=args.tiles,
    )


def run(args) -> int:
    from uavplan.cli._common import parse_sysid_map
    from uavplan.ops.live import run_watch

    options = watch_options(args)
    sysids = parse_sysid_map(args.sysid_map)
    interactive = sys.stdout.isatty() and not args.json and not args.quiet
    out_stream = sys.stdout
    live_view = None

    def emit(e: dict) -> None:
        if args.json:
            out_stream.write(json.dumps(e, allow_nan=False, default=str) + "\n")
            out_stream.flush()
        elif not args.quiet or e["event"] in ("alarm", "replan"):
            line = event_line(e)
            if line is None:
                return
            if live_view is not None:
                if e["event"] in ("alarm", "clear", "replan", "state"):
                    live_view.console.print(line, highlight=False)
            else:
                (sys.stderr if e["event"] == "alarm" and args.quiet else sys.stdout).write(line + "\n")
                sys.stdout.flush()

    @contextmanager
    def view(snap: dict):
        nonlocal live_view
        from rich.live import Live

        with Live(_tables(snap), refresh_per_second=4, transient=False) as live:
            live_view = live
            yield lambda s: live.update(_tables(s))

    if args.json:
        # stdout carries the JSON events only: anything a library prints goes to stderr meanwhile.
        sys.stdout = sys.stderr
    try:
        result = run_watch(
            args.source,
            args.connect,
            options,
            sysid_map=sysids,
            confirm=confirm_replan_question,
            emit=emit,
            on_targets=lambda targets, log_path: print_targets(targets, log_path, not (args.json or args.quiet)),
            view=view if interactive else None,
            names=FLAGS,
            on_web=lambda url: print_web(url, args.bind),
        )
    finally:
        sys.stdout = out_stream
    if not args.json and not args.quiet and not interactive:
        print_summary(result.snapshot, result.log_path, result.overdue)
    return EXIT_FAILED if result.overdue else EXIT_OK
