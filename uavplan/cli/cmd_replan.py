"""uavplan replan: rebalance a plan's nodes over the UAVs left after some are lost."""

from __future__ import annotations

import sys

from uavplan.cli._common import FLAGS, ProgressBar, add_json, add_quiet, collect_warnings, print_json, print_warnings
from uavplan.cli._planning import (
    add_min_slack,
    output_options,
    planner_changes,
    planner_progress,
    print_removed,
    print_slack_warnings,
    print_table,
    print_verdict,
    result_json,
)
from uavplan.errors import EXIT_FAILED, EXIT_OK, PlanError

NAME = "replan"
ORDER = 31
PLANS = True  # runs the planners: kernels.for_command (uavplan/cli/__init__.py)
HELP = "rebalance a plan after losing UAVs: the lost UAVs' nodes go to the survivors"
DESCRIPTION = """\
Read a plan.json (re-evaluated against its scenario), drop the --lost UAVs and give their
nodes to the survivors, keeping the survivors' own nodes and routes where that stays balanced
(maximum deviation below ε and every period met); otherwise the allocator rebalances the
survivors (--allocator: balanced, the default, repairs late survivors and moves sites on
warm-started routes; improved runs the paper's K-means loop). Survivors keep their UAV ids (losing UAV 2 of 1..3 leaves
UAVs 1 and 3). Writes OUTDIR/plan.json and the missions; states whether every period can
still be met: exit 0 yes, 1 no (the plan is still written, the failures listed), 2 bad input.

examples:
  uavplan replan out/plan.json --lost 2 -o out-lost2/
  uavplan replan out/plan.json --lost 2,3 -o out-lost23/ --json
"""


def add_arguments(p) -> None:
    p.add_argument("plan", help="plan.json written by `uavplan plan`")
    p.add_argument("--lost", required=True, help="ids of the lost UAVs, comma-separated (e.g. 2 or 2,3)")
    p.add_argument("-o", "--outdir", required=True, help="folder for the new plan.json and the mission files")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the plan's seed)")
    p.add_argument(
        "--allocator",
        choices=("balanced", "improved"),
        default="balanced",
        help="balanced: screened repairs and warm-started transfers (default); improved: the paper's transfer rounds and loop",
    )
    p.add_argument("--workers", type=int, default=None, help="worker processes (0 = all cores, 1 = none)")
    p.add_argument(
        "--pop-size", type=int, default=None, help="ACIGA population per cluster (default: what the plan was made with)"
    )
    p.add_argument(
        "--generations", type=int, default=None, help="ACIGA generations per cluster (default: what the plan was made with)"
    )
    p.add_argument(
        "--steps",
        type=int,
        default=None,
        metavar="K",
        help="steps per energy cycle for the new plan (default: the plan's); more steps let a UAV revisit "
        "its tightest nodes, without editing the scenario",
    )
    add_min_slack(p)
    p.add_argument(
        "--firmware",
        default="auto",
        help="missions for px4, ardupilot or both; default: each UAV's own when [[uavs]] names it, else both",
    )
    p.add_argument("--no-export", action="store_true", help="write plan.json only, no mission files")
    add_json(p)
    add_quiet(p)


def parse_lost(value: str) -> list[int]:
    out = []
    for part in value.split(","):
        part = part.strip()
        try:
            v = int(part)
        except ValueError:
            raise PlanError(f"--lost: {part!r} is not a UAV id (expected e.g. 2 or 2,3)") from None
        if v < 1:
            raise PlanError(f"--lost: UAV ids start at 1, got {v}")
        out.append(v)
    return out


def run(args) -> int:
    from uavplan.ops.workflow import replan_plan

    lost = parse_lost(args.lost)
    outdir, firmware = output_options(args)
    bar = ProgressBar("replanning", args.quiet or args.json)
    with collect_warnings() as caught:
        try:
            result = replan_plan(
                args.plan,
                lost,
                outdir,
                seed=args.seed,
                allocator=args.allocator,
                planner=planner_changes(args),
                steps=args.steps,
                firmware=firmware,
                alternatives=not args.json,
                progress=planner_progress(bar, caught, args.quiet),
                names=FLAGS,
            )
        finally:
            bar.close()
            print_warnings(caught, quiet=args.quiet)
    new, scen, written = result.plan, result.scenario, list(result.written)
    print_removed(result, quiet=args.quiet or args.json)
    if args.json:
        print_json(result_json(new, outdir, written))
    elif not args.quiet:
        info = new.extra.get("replan", {})
        kept = info.get("kept_routes", [])
        sys.stdout.write(
            f"lost UAV(s) {', '.join(map(str, info.get('lost', lost)))}; survivors {', '.join(map(str, info.get('survivors', [])))} "
            f"(routes kept: {', '.join(map(str, kept)) if kept else 'none'})\n"
        )
        print_table(new, scen)
        if new.feasible:
            sys.stdout.write("every period can still be met\n")
        else:
            sys.stderr.write("the surviving UAVs cannot meet every period\n")
        print_verdict(new)
        print_slack_warnings(result)
        sys.stdout.write(
            f"wrote {outdir / 'plan.json'}" + (f" and {len(written) - 1} mission file(s)" if result.exported else "") + "\n"
        )
    else:
        if not new.feasible:
            print_verdict(new)
        print_slack_warnings(result)
    if not new.feasible and not args.json:
        for line in replan_hints(args, result):
            sys.stderr.write(line + "\n")
    return EXIT_OK if new.feasible else EXIT_FAILED


def replan_hints(args, result) -> list[str]:
    """``hint:`` lines saying what would fit when the survivors cannot meet every period (the result's
    ``alternatives``: more steps, one UAV fewer lost; same settings, same seed), with the command for each."""
    old, lost = result.previous, list(result.lost)
    out = []
    base_cmd = f"uavplan replan {args.plan} -o {args.outdir}"
    for alt in result.alternatives:
        if alt.kind == "more_steps":
            out.append(
                f"hint: more steps: with --steps {alt.steps} ({alt.late_sites} more, one more visit for each of UAV {alt.uav}'s "
                f"late sites) the survivors {alt.outcome}: {base_cmd} --lost {args.lost} --steps {alt.steps} "
                "(no scenario edit needed)"
            )
        else:
            rest = ",".join(map(str, alt.lost))
            out.append(f"hint: more UAVs: keeping UAV {alt.kept} flying, the fleet {alt.outcome}: {base_cmd} --lost {rest}")
    if len(lost) == 1:
        was = "met every period" if old.feasible else "did not meet every period either"
        out.append(
            f"hint: more UAVs: the plan's {len(old.uavs)} UAVs {was}; bring a spare to replace UAV {lost[0]}, or find the "
            f"smallest fleet that works with `uavplan plan SCENARIO --uavs auto`"
        )
    return out
