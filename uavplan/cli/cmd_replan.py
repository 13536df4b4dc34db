"""uavplan replan: rebalance a plan's nodes over the UAVs left after some are lost."""

from __future__ import annotations

import dataclasses
import sys

from uavplan.cli._common import ProgressBar, add_json, add_quiet, collect_warnings, print_json, print_warnings
from uavplan.cli._planning import (
    add_min_slack,
    apply_overrides,
    output_options,
    prepare_files,
    print_slack_warnings,
    print_table,
    print_verdict,
    result_json,
    write_all,
)
from uavplan.errors import EXIT_FAILED, EXIT_OK, PlanError

NAME = "replan"
ORDER = 31
HELP = "rebalance a plan after losing UAVs: the lost UAVs' nodes go to the survivors"
DESCRIPTION = """\
Read a plan.json (re-evaluated against its scenario), drop the --lost UAVs and give their
nodes to the survivors, keeping the survivors' own nodes and routes where that stays balanced
(maximum deviation below ε and every period met); otherwise the improved K-means loop
rebalances the survivors fully. Survivors keep their UAV ids (losing UAV 2 of 1..3 leaves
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
        choices=("improved", "balanced"),
        default="improved",
        help="improved: the paper's transfer rounds and loop (default); balanced: screened repairs and transfers",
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
    p.add_argument("--firmware", default="px4,ardupilot", help="missions for px4, ardupilot or both (default both)")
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
    from uavplan.allocate import replan
    from uavplan.plan import load_plan

    lost = parse_lost(args.lost)
    outdir, firmware = output_options(args)
    with collect_warnings() as caught:
        plan, scen = load_plan(args.plan)
    print_warnings(caught, quiet=args.quiet)
    ids = [u.id for u in plan.uavs]
    unknown = [v for v in lost if v not in ids]
    if unknown:
        raise PlanError(f"--lost: {args.plan} has no UAV {unknown[0]} (its UAVs: {', '.join(map(str, ids))})")
    # Unless told otherwise, replan with the planner settings the plan itself was made with.
    recorded = (plan.extra or {}).get("planner") or {}
    for opt in ("pop_size", "generations"):
        if getattr(args, opt, None) is None and isinstance(recorded.get(opt), int):
            setattr(args, opt, recorded[opt])
    if isinstance(recorded.get("operators"), str) and recorded["operators"] != scen.planner.operators:
        scen = scen.replace(planner=dataclasses.replace(scen.planner, operators=recorded["operators"]))
    scen = apply_overrides(scen, args)
    bar = ProgressBar("replanning", args.quiet or args.json)
    try:
        new = replan(plan, scen, lost, seed=args.seed, progress=bar, steps=args.steps, allocator=args.allocator)
    finally:
        bar.close()
    export = prepare_files(new, scen, firmware)
    written = write_all(new, outdir, export, quiet=args.quiet or args.json)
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
        print_slack_warnings(new, scen)
        sys.stdout.write(f"wrote {outdir / 'plan.json'}" + (f" and {len(written) - 1} mission file(s)" if export else "") + "\n")
    else:
        if not new.feasible:
            print_verdict(new)
        print_slack_warnings(new, scen)
    if not new.feasible and not args.json:
        for line in replan_hints(args, plan, scen, new, lost):
            sys.stderr.write(line + "\n")
    return EXIT_OK if new.feasible else EXIT_FAILED


def replan_hints(args, old, scen, new, lost: list[int]) -> list[str]:
    """``hint:`` lines saying what would fit when the survivors cannot meet every period
    (``uavplan.alternatives``: more steps, one UAV fewer lost; same settings, same seed), with the command for each."""
    from uavplan.alternatives import replan_alternatives

    out = []
    base_cmd = f"uavplan replan {args.plan} -o {args.outdir}"
    for alt in replan_alternatives(old, scen, lost, new, seed=args.seed, allocator=args.allocator):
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
