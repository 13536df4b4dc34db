"""uavplan report: per-UAV and fleet summary of a plan, printed and written as Markdown."""

from __future__ import annotations

import sys
from pathlib import Path

from uavplan.cli._common import (
    FLAGS,
    add_json,
    add_quiet,
    collect_warnings,
    load_plan_arg,
    print_json,
    print_warnings,
    quiet_verdict,
)
from uavplan.errors import EXIT_FAILED, EXIT_OK, UavplanError

NAME = "report"
ORDER = 55
HELP = "summarise a plan per UAV (nodes, S, C, min V, slack, feasible) and per fleet; Markdown or JSON"
DESCRIPTION = """\
Print a plan's summary: per UAV its nodes, flight time S, difficulty C, smallest waiting factor
min V, slack (the largest extra delay at a battery swap it absorbs) and whether it is feasible;
per fleet the maximum deviation C_max - C_min, the maximum difficulty, the timing model and its
parameters; every failure (node period or endurance missed, by how much). With several bases,
each UAV's base, speed, endurance and swap, and a table per base (its UAVs, sites, worst slack).
The plan is checked against its scenario first and simulated for --cycles cycles.

Exit 0 the plan is feasible, 1 it is not, 2 bad input.

examples:
  uavplan report out/plan.json
  uavplan report out/plan.json -o out/report.md
  uavplan report out/plan.json --json
  uavplan report out/ --flown out/watch-20260101-120000.jsonl     # flown vs planned, from a watch log
  uavplan report out/ --flown out/watch.jsonl --plot out/flown.png  # and the same as a plot
"""


def add_arguments(p) -> None:
    p.add_argument("plan", help="plan.json written by `uavplan plan`")
    p.add_argument("-o", "--output", default=None, metavar="FILE.md", help="also write the report as Markdown to this file")
    p.add_argument("--cycles", type=int, default=20, help="cycles simulated for the violation count (default 20)")
    p.add_argument(
        "--flown",
        default=None,
        metavar="LOG",
        help="a `uavplan watch` event log: the flown-vs-planned revisit table instead (exit 1 if a site was late)",
    )
    p.add_argument(
        "--plot",
        default=None,
        metavar="FILE.png",
        help="with --flown: also draw the flown-vs-planned revisits per site as a PNG",
    )
    add_json(p)
    add_quiet(p)


def run(args) -> int:
    from uavplan.analysis.report import report_data, report_markdown, write_report
    from uavplan.analysis.simulate import SimulationError, simulate

    if args.flown:
        return _flown(args)
    if args.plot:
        raise UavplanError("--plot draws the flown-vs-planned revisits: give it with --flown LOG")
    if args.cycles < 1:
        raise SimulationError(f"--cycles must be >= 1, got {args.cycles}")
    out = Path(args.output) if args.output else None
    if out is not None and out.is_dir():
        raise UavplanError(f"-o {out}: is a folder; give a file name such as {out / 'report.md'}")
    with collect_warnings() as caught:
        plan, scen = load_plan_arg(args.plan)
    sim = simulate(plan, scen, cycles=args.cycles)
    data = report_data(plan, scen, sim, FLAGS)
    text = report_markdown(data)
    if out is not None:
        write_report(out, text)
    code = EXIT_OK if plan.feasible else EXIT_FAILED
    if args.json:
        if out is not None:
            data["written"] = str(out)
        print_json(data)
        return code
    print_warnings(caught, args.quiet)
    for w in data["warnings"]:  # safety warnings: printed even with --quiet
        sys.stderr.write(f"warning: {w}\n")
    if not args.quiet:
        sys.stdout.write(text)
        if out is not None:
            sys.stdout.write(f"\nwrote {out}\n")
    elif not plan.feasible:
        from uavplan.planning.failures import failure_summary

        quiet_verdict(f"INFEASIBLE: {failure_summary(plan.failures)}")
    return code


def _flown(args) -> int:
    """--flown LOG: the after-action table (uavplan.ops.flown)."""
    from uavplan.cli._common import load_plan_arg
    from uavplan.fileio import atomic_write_bytes
    from uavplan.ops.flown import flown_markdown, flown_table, plot_flown, read_event_log
    from uavplan.analysis.report import write_report

    src = Path(args.plan)
    with collect_warnings() as caught:
        plan, scen = load_plan_arg(str(src / "plan.json") if src.is_dir() else args.plan)
    plot = Path(args.plot) if args.plot else None
    if plot is not None and plot.is_dir():
        raise UavplanError(f"--plot {plot}: is a folder; give a file name such as {plot / 'flown.png'}")
    table = flown_table(read_event_log(args.flown), plan, scen)
    text = flown_markdown(table)
    png = plot_flown(table, f"{plan.scenario_name}: flown vs planned revisits") if plot is not None else None
    if args.output:
        write_report(Path(args.output), text)
    if png is not None and plot is not None:
        atomic_write_bytes(plot, png)
        table["plot"] = str(plot)
    if args.json:
        print_json(table)
    else:
        print_warnings(caught, args.quiet)
        if not args.quiet:
            sys.stdout.write(text)
            for written in (args.output, plot):
                if written:
                    sys.stdout.write(f"wrote {written}\n")
    return EXIT_OK if table["ok"] else EXIT_FAILED
