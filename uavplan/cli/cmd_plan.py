"""uavplan plan: split a scenario's nodes over the fleet, balanced (docs/MODEL.md §8), and write plan.json + missions."""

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
from uavplan.errors import EXIT_FAILED, EXIT_OK, ScenarioError

NAME = "plan"
ORDER = 30
PLANS = True  # runs the planners: kernels.for_command (uavplan/cli/__init__.py)
HELP = "allocate the nodes to the UAVs (balanced) and plan each UAV's path; writes plan.json and missions"
DESCRIPTION = """\
Split the scenario's nodes among the UAVs so that their difficulty levels are as equal as
possible and every node's period is met, then plan each UAV's looping path with ACIGA
(SPEC §8, the paper's Algorithm 2). Writes OUTDIR/plan.json and, unless --no-export, every
UAV's mission for each firmware (uav{n}-{firmware}.plan / .waypoints, fleet maps, manifests;
see `uavplan export`). Prints one line per UAV: its nodes, flight time S, difficulty C, its
worst revisit against that node's period, and whether it meets every period; then the
maximum deviation C_max - C_min and C_max.

  --allocator balanced   feasibility first (default): angular-sector starts screened by a cheap
                         planner, repairs from late UAVs to their neighbours, then the paper's
                         transfer rule on warm-started routes (docs/MODEL.md §10)
  --allocator improved   improved K-means as published: ω-weighted re-clustering + transfer rounds
  --allocator kmeans     ordinary K-means on positions (the paper's baseline)
  --uavs auto            the smallest fleet that gives a feasible plan
  --steps auto           the fewest steps per cycle that give a feasible plan: from the least that
                         holds the largest share once, adding as many as the worst UAV has late sites

Clusters are planned in parallel (--workers, default [planner] workers, 0 = all cores); the
plan is the same for any worker count. Exit 0 when every period is met, 1 when not (the plan
is still written and the failing UAVs and nodes are listed), 2 on bad input (nothing written).

examples:
  uavplan plan missions/paper-43.toml -o out/
  uavplan plan missions/paper-43.toml -o out/ --uavs 6 --allocator kmeans --seed 3
  uavplan plan missions/paper-43.toml -o out/ --uavs auto --firmware px4 --json
  uavplan plan missions/tiny.toml -o out/ --steps auto
"""


def add_arguments(p) -> None:
    p.add_argument("scenario", help="scenario .toml file")
    p.add_argument("-o", "--outdir", required=True, help="folder for plan.json and the mission files")
    p.add_argument("--uavs", default=None, help="fleet size N, or 'auto' for the smallest feasible fleet (default: [fleet] uavs)")
    p.add_argument(
        "--steps",
        default=None,
        help="K, steps per energy cycle incl. the base at both ends, or 'auto' for the fewest that meet every period "
        "(default: [fleet] steps)",
    )
    p.add_argument(
        "--allocator",
        choices=("balanced", "improved", "kmeans"),
        default="balanced",
        help="allocation method (default: balanced)",
    )
    p.add_argument(
        "--steps-mode",
        choices=("per-uav", "fixed"),
        default=None,
        help="per-uav: each UAV flies its own steps per cycle, at most --steps; fixed: every UAV flies exactly "
        "--steps, as in the paper (default: [fleet] steps_mode, per-uav)",
    )
    p.add_argument("--seed", type=int, default=None, help="random seed (default: [planner] seed)")
    p.add_argument(
        "--workers", type=int, default=None, help="worker processes (0 = all cores, 1 = none; default: [planner] workers)"
    )
    p.add_argument("--pop-size", type=int, default=None, help="ACIGA population per cluster (default: [planner] pop_size)")
    p.add_argument("--generations", type=int, default=None, help="ACIGA generations per cluster (default: [planner] generations)")
    add_min_slack(p)
    p.add_argument(
        "--firmware",
        default="auto",
        help="missions for px4, ardupilot or both (comma list); default: each UAV's own when [[uavs]] names it, else both",
    )
    p.add_argument("--no-export", action="store_true", help="write plan.json only, no mission files")
    add_json(p)
    add_quiet(p)


def parse_uavs(value: str | None) -> int | str | None:
    if value is None:
        return None
    if value.strip().lower() == "auto":
        return "auto"
    try:
        n = int(value)
    except ValueError:
        raise ScenarioError(f"--uavs must be a whole number or 'auto', got {value!r}") from None
    if n < 1:
        raise ScenarioError(f"--uavs must be >= 1, got {n}")
    return n


def parse_steps(value: str | None) -> int | str | None:
    if value is None:
        return None
    if value.strip().lower() == "auto":
        return "auto"
    try:
        k = int(value)
    except ValueError:
        raise ScenarioError(f"--steps must be a whole number or 'auto', got {value!r}") from None
    if k < 3:
        raise ScenarioError(f"--steps must be >= 3 (the base at both ends and at least one node), got {k}")
    return k


def run(args) -> int:
    from uavplan.ops.workflow import plan_scenario
    from uavplan.planning.bounds import fleet_verdict

    uavs = parse_uavs(args.uavs)
    steps = parse_steps(args.steps)
    outdir, firmware = output_options(args)
    bar = ProgressBar("planning", args.quiet or args.json)
    with collect_warnings() as caught:
        try:
            result = plan_scenario(
                args.scenario,
                outdir,
                uavs=uavs,
                steps=steps,
                steps_mode=args.steps_mode,
                allocator=args.allocator,
                seed=args.seed,
                planner=planner_changes(args),
                firmware=firmware,
                progress=planner_progress(bar, caught, args.quiet),
                names=FLAGS,
            )
        finally:
            bar.close()
            print_warnings(caught, quiet=args.quiet)
    plan, scen, written = result.plan, result.scenario, list(result.written)
    print_removed(result, quiet=args.quiet or args.json)
    if args.json:
        print_json(result_json(plan, outdir, written))
    elif not args.quiet:
        if uavs == "auto":
            fs = plan.extra.get("fleet_search", {})
            tried = ", ".join(f"{t['uavs']} {'ok' if t['feasible'] else 'no'}" for t in fs.get("tried", []))
            if plan.feasible:
                sys.stdout.write(f"smallest feasible fleet: {len(plan.uavs)} UAV(s) (tried {tried})\n")
            else:
                sys.stderr.write(
                    f"no fleet of {fs.get('lower_bound')}..{fs.get('upper_bound')} UAVs meets every period (tried {tried}); "
                    f"showing the plan for {len(plan.uavs)}\n"
                )
            for line in fleet_search_lines(fs):
                sys.stdout.write(line + "\n")
            verdict = fleet_verdict(plan)
            if verdict:
                sys.stdout.write(f"lower bound: {verdict}\n")
        if steps == "auto":
            ss = plan.extra.get("steps_search", {})
            tried = ", ".join(f"{t['steps']} {'ok' if t['feasible'] else 'no'}" for t in ss.get("tried", []))
            if plan.feasible:
                sys.stdout.write(f"fewest steps that meet every period: {plan.steps} (tried {tried})\n")
            else:
                why = (
                    "more steps cannot shorten a cycle that is over the endurance"
                    if ss.get("endurance")
                    else f"searched {ss.get('lower_bound')}..{ss.get('upper_bound')}"
                )
                sys.stderr.write(
                    f"no steps per cycle meets every period ({why}; tried {tried}); showing the plan for {plan.steps}\n"
                )
            for line in steps_search_lines(ss):
                sys.stdout.write(line + "\n")
        print_table(plan, scen)
        print_verdict(plan)
        if not plan.feasible and uavs != "auto" and steps != "auto" and any(f.node is not None for f in plan.failures):
            sys.stderr.write(
                f"  hint: late sites need more visits per cycle or more UAVs: `--steps auto` searches up from steps "
                f"= {plan.steps}, `--uavs auto` the fleet size\n"
            )
        print_slack_warnings(result)
        sys.stdout.write(
            f"wrote {outdir / 'plan.json'}" + (f" and {len(written) - 1} mission file(s)" if result.exported else "") + "\n"
        )
    else:
        if not plan.feasible:
            print_verdict(plan)
        print_slack_warnings(result)  # safety warnings: printed even with --quiet
    return EXIT_OK if plan.feasible else EXIT_FAILED


def fleet_search_lines(fs: dict) -> list[str]:
    """Why each smaller size was passed over: the lower bound's reason, and each infeasible size's first failure."""
    out = []
    if fs.get("below_lower_bound"):
        out.append(f"  below {fs['lower_bound']} UAVs: not tried, {fs['below_lower_bound']}")
    for t in fs.get("tried", []):
        if not t["feasible"]:
            late = t.get("late_uavs")
            size = f"{t['uavs']} UAV" + ("s" if t["uavs"] != 1 else "")
            how = " by the screening planner" if t.get("screened") else ""
            out.append(
                f"  {size}: infeasible{how}" + (f" ({late} late)" if late else "") + (f": {t['why']}" if t.get("why") else "")
            )
    if fs.get("not_tried_below"):
        k = fs["not_tried_below"]
        out.append(
            f"  below {k} UAVs: not tried, {k} already missed periods (searched down from PyVRP's fleet of "
            f"{fs.get('pyvrp', {}).get('uavs', '?')}; the lower bound is {fs['lower_bound']})"
        )
    return out


def steps_search_lines(ss: dict) -> list[str]:
    """Why each step count was passed over: below the least that holds the largest share, and each infeasible try's
    first failure."""
    out = []
    if ss.get("lower_bound", 3) > 3:
        out.append(f"  below {ss['lower_bound']} steps: not tried, the largest share does not fit once")
    for t in ss.get("tried", []):
        if not t["feasible"]:
            late = t.get("late_uavs")
            out.append(
                f"  {t['steps']} steps: infeasible"
                + (f" ({late} late)" if late else "")
                + (f": {t['why']}" if t.get("why") else "")
            )
    return out
