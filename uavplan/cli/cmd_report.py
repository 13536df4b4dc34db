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
parameters; every failure (node period or endurance missed, by how much). The plan is checked
against its scenario first and simulated for --cycles cycles.

Exit 0 the plan is feasible, 1 it is not, 2 bad input.

examples:
  uavplan report out/plan.json
  uavplan report out/plan.json -o out/report.md
  uavplan report out/plan.json --json
"""


def add_arguments(p) -> None:
    p.add_argument("plan", help="plan.json written by `uavplan plan`")
    p.add_argument("-o", "--output", default=None, metavar="FILE.md", help="also write the report as Markdown to this file")
    p.add_argument("--cycles", type=int, default=20, help="cycles simulated for the violation count (default 20)")
    add_json(p)
    add_quiet(p)


def run(args) -> int:
    from uavplan.report import report_data, report_markdown, write_report
    from uavplan.simulate import SimulationError, simulate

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
        from uavplan.safety import failure_summary

        quiet_verdict(f"INFEASIBLE: {failure_summary(plan.failures)}")
    return code
