"""uavplan demo: the whole job on bundled data, from a site list to verified missions on (mock) board."""

from __future__ import annotations

import sys
from pathlib import Path

from uavplan.cli._common import (
    FLAGS,
    ProgressBar,
    add_json,
    add_quiet,
    collect_warnings,
    print_json,
    print_warnings,
    quiet_verdict,
)
from uavplan.ops.demo import SETTINGS, STAGES
from uavplan.errors import EXIT_FAILED, EXIT_OK, UavplanError

NAME = "demo"
ORDER = 1
PLANS = True  # runs the planners: kernels.for_command (uavplan/cli/__init__.py)
HELP = "run the whole workflow on the bundled 43-node mission: plan, export, upload to mock autopilots, verify, simulate, report"
DESCRIPTION = """\
No arguments needed. Plans the bundled missions/paper-43.toml (43 nodes, 3 UAVs, K = 30) with
the default (balanced) allocator and ACIGA, exports every mission format for PX4 and ArduPilot, starts one
in-process mock autopilot per UAV and firmware on 127.0.0.1, uploads and verifies every UAV's
mission, simulates 20 cycles, and writes the report and the plots. Prints a summary and where
everything is. Takes well under a minute on 2 cores with the default --settings paper.

Output folder (-o, default ./uavplan-demo):
  paper-43.toml        the scenario planned (a copy; plan.json refers to it)
  plan.json            the fleet plan
  missions/            uav{n}-{px4,ardupilot}.{plan,waypoints}, fleet.geojson/.kml, missions-*.json
  report.md            per-UAV and fleet summary
  simulation.json      `uavplan simulate --json` of the plan (20 cycles)
  plots/               allocation.png, revisits.png, history.png, timelines.png
  summary.json         what the demo did and how long each step took

Exit 0 every mission verified and the plan feasible, 1 otherwise, 2 bad input.

examples:
  uavplan demo
  uavplan demo -o demo-run --quiet
  uavplan demo --settings light
"""


def add_arguments(p) -> None:
    p.add_argument("-o", "--outdir", default="uavplan-demo", metavar="DIR", help="output folder (default ./uavplan-demo)")
    p.add_argument(
        "--settings",
        choices=tuple(SETTINGS),
        default="paper",
        help="planner settings: paper (pop 1000, 100 generations; default) or light (pop 300, 60)",
    )
    p.add_argument("--pop-size", type=int, default=None, help="override the ACIGA population of --settings")
    p.add_argument("--generations", type=int, default=None, help="override the ACIGA generations of --settings")
    p.add_argument("--workers", type=int, default=None, help="planner processes (0 = all cores, 1 = none; default all cores)")
    add_json(p)
    add_quiet(p)


def planner_overrides(args) -> dict:
    """[planner] changes from --settings, --pop-size, --generations, --workers; checked before any work."""
    from uavplan.ops.demo import planner_changes
    from uavplan.model.scenario import PlannerParams

    out = planner_changes(args.settings, pop_size=args.pop_size, generations=args.generations, workers=args.workers)
    try:
        PlannerParams(**out)
    except ValueError as exc:
        raise UavplanError(f"command line: {exc}") from None
    return out


def run(args) -> int:
    from uavplan.ops.demo import bundled_scenario, run_demo

    outdir = Path(args.outdir)
    if outdir.exists() and not outdir.is_dir():
        raise UavplanError(f"-o {outdir}: exists and is not a folder")
    bundled_scenario()  # missing (an installed wheel): said before the options are checked
    overrides = planner_overrides(args)
    quiet = args.quiet or args.json
    bar = ProgressBar("planning", quiet)
    with collect_warnings() as caught:

        def stage(n: int, text: str) -> None:
            print_warnings(caught, quiet)  # the library's warnings so far, before the next stage is announced
            caught.clear()
            if not quiet:
                sys.stderr.write(f"[{n}/{STAGES}] {text}\n")

        try:
            result = run_demo(
                outdir, args.settings, overrides, on_stage=stage, progress=bar if bar.enabled else None, names=FLAGS
            )
        finally:
            bar.close()
        print_warnings(caught, quiet)
    if not args.json:
        for w in result.warnings:  # thin slack: a safety warning, printed even with --quiet
            sys.stderr.write(f"warning: {w}\n")
    if not quiet:
        sys.stderr.write(f"[{STAGES}/{STAGES}] done\n")
    if args.json:
        print_json(result.summary)
    elif not args.quiet:
        _print_summary(result.summary, result.mission_files)
    elif not result.ok:
        quiet_verdict(f"FAILED: see {result.summary_path}")
    return EXIT_OK if result.ok else EXIT_FAILED


def _fmt(v, spec: str) -> str:
    return "inf" if v is None else format(v, spec)


def _print_summary(s: dict, n_files: int) -> None:
    w = sys.stdout
    w.write(
        f"\nuavplan demo: {s['scenario']}, planner {s['settings']} settings "
        f"(pop {s['planner']['pop_size']}, {s['planner']['generations']} generations, seed {s['planner']['seed']})\n\n"
    )
    w.write(f"{'UAV':>4} {'nodes':>5} {'S s':>8} {'C':>8} {'min V':>7} {'slack s':>8}  feasible\n")
    for u in s["uavs"]:
        w.write(
            f"{u['id']:>4} {u['n_nodes']:>5} {u['flight_time_s']:8.1f} {_fmt(u['difficulty'], '8.4f')} "
            f"{u['min_waiting_factor']:7.3f} {u['slack_s']:8.1f}  {'yes' if u['feasible'] else 'NO'}\n"
        )
    w.write(
        f"fleet: max deviation {_fmt(s['max_deviation'], '.4f')}, max difficulty {_fmt(s['max_difficulty'], '.4f')}, "
        f"{'feasible' if s['feasible'] else 'INFEASIBLE'}\n"
    )
    for f in s["failures"]:
        w.write(
            f"  failure: UAV {f['uav']} {f['what']}: {f['actual_s']:.1f} s > {f['required_s']:.1f} s (+{f['overdue_s']:.1f} s)\n"
        )
    w.write("\nuploads (mock autopilots on 127.0.0.1, verified by download):\n")
    for r in s["uploads"]:
        res = "verified" if r["verified"] else f"FAILED: {r['error']}"
        w.write(f"  {r['firmware']:<9} UAV {r['uav']}  {r['items']:>3} items  {res}\n")
    sim = s["simulation"]
    w.write(f"\nsimulation: {sim['cycles']} cycles, {sim['violations']} violation(s)\n")
    t = s["timings_s"]
    w.write("time: " + ", ".join(f"{k[:-2]} {v:.1f} s" for k, v in t.items()) + "\n")
    f = s["files"]
    w.write(f"\nwrote to {s['outdir']}/:\n")
    w.write(f"  plan       {f['plan']}\n")
    w.write(f"  missions   {f['missions']}/  ({n_files} files: .plan, .waypoints, fleet.geojson, fleet.kml, manifests)\n")
    w.write(f"  report     {f['report']}\n")
    w.write(f"  simulation {f['simulation']}\n")
    w.write(f"  plots      {', '.join(Path(p).name for p in f['plots'])} in {Path(f['plots'][0]).parent}\n")
    w.write(f"\nnext: uavplan upload {f['missions']} --firmware px4 --connect udpin:127.0.0.1:14550   (a real vehicle or SITL)\n")
    w.write(
        (
            "ok: every mission verified on board and the plan is feasible\n"
            if s["ok"]
            else "FAILED: see above (infeasible plan or a mission not verified)\n"
        )
    )
