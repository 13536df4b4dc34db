"""uavplan simulate: fly the whole fleet's loops for many cycles; revisits, violations, slack, Monte Carlo."""

from __future__ import annotations

import math
import sys

import numpy as np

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
from uavplan.errors import EXIT_FAILED, EXIT_OK

NAME = "simulate"
ORDER = 50
HELP = "simulate the fleet flying its loops: observed revisits, violations, per-UAV slack, swap-delay Monte Carlo"
DESCRIPTION = """\
An event simulation of every UAV flying its route for --cycles energy cycles, with the battery
swap between cycles, on one clock from t = 0 (every node's waiting clock starts at 0 then). It
is computed independently of the planner's evaluator, from the scenario's timing model.

Per node: its longest and mean observed revisit against its period; every violation with the
time the node went overdue and for how long. Per UAV: its slack, the largest extra delay at a
battery swap it absorbs with no node overdue.

--swap-delay-s adds an extra delay at every swap: const:D, uniform:A:B or exp:MEAN (seconds).
The main run uses one draw of it (seeded by --seed); --trials M adds a Monte Carlo of M draws
giving, per node and per UAV, the probability of at least one violation over the --cycles.

Exit 0 no violation in the main run, 1 a violation (the plan does not hold), 2 bad input.

examples:
  uavplan simulate out/plan.json --cycles 20
  uavplan simulate out/plan.json --swap-delay-s const:30
  uavplan simulate out/plan.json --swap-delay-s uniform:0:120 --trials 1000 --seed 1 --json
"""


def add_arguments(p) -> None:
    p.add_argument("plan", help="plan.json written by `uavplan plan`")
    p.add_argument("--cycles", type=int, default=20, help="energy cycles each UAV flies (default 20)")
    p.add_argument(
        "--swap-delay-s",
        default=None,
        metavar="SPEC",
        help="extra delay at each battery swap: const:D, uniform:A:B or exp:MEAN seconds (default: none)",
    )
    p.add_argument(
        "--trials", type=int, default=None, metavar="M", help="Monte Carlo trials over random swap delays (needs --swap-delay-s)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the swap-delay draws (default 0)")
    p.add_argument(
        "--max-violations",
        type=int,
        default=20,
        metavar="N",
        help="violations listed in the table output (default 20; --json lists all)",
    )
    add_json(p)
    add_quiet(p)


def check_args(args):
    """Validate the options before any work; returns the parsed delay spec (or None)."""
    from uavplan.analysis.simulate import SimulationError, parse_delay_spec

    if args.cycles < 1:
        raise SimulationError(f"--cycles must be >= 1, got {args.cycles}")
    spec = parse_delay_spec(args.swap_delay_s, FLAGS) if args.swap_delay_s is not None else None
    if args.trials is not None:
        if args.trials < 1:
            raise SimulationError(f"--trials must be >= 1, got {args.trials}")
        if spec is None:
            raise SimulationError("--trials needs --swap-delay-s (e.g. uniform:0:120): the trials draw random swap delays")
    return spec


def _s(v: float) -> str:
    return "   n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:8.1f}"


def run(args) -> int:
    from uavplan.analysis.simulate import monte_carlo, simulate

    spec = check_args(args)
    with collect_warnings() as caught:
        plan, scen = load_plan_arg(args.plan)
    rng = np.random.default_rng(args.seed)
    sim = simulate(plan, scen, cycles=args.cycles, swap_delay=spec, rng=rng)
    mc = monte_carlo(plan, scen, spec, args.trials, cycles=args.cycles, rng=rng) if args.trials else None
    code = EXIT_OK if sim.ok else EXIT_FAILED
    if args.json:
        out = sim.to_dict()
        out["seed"] = args.seed
        out["ok"] = sim.ok
        if mc is not None:
            out["monte_carlo"] = mc.to_dict()
        print_json(out)
        return code
    print_warnings(caught, args.quiet)
    if not args.quiet:
        _print_tables(plan, sim, mc, args)
    delay = "" if spec is None else f" with swap delay {spec.text}" + (" (one draw)" if spec.random else "")
    verdict = (
        "no violation"
        if sim.ok
        else f"{len(sim.violations)} violation(s): the plan does not hold over {args.cycles} cycles{delay}"
    )
    need = None if sim.ok else sim.needed_slack_s()
    if need is not None:
        verdict += (
            f"; plan again with {FLAGS.min_slack_s} {math.ceil(need)} (every UAV then absorbs the largest swap delay "
            f"drawn here, {need:.1f} s), or set [fleet] swap_spread_s to the crew's spread"
        )
    if not args.quiet:
        sys.stdout.write(f"{'ok' if sim.ok else 'FAILED'}: {verdict}\n")
    elif not sim.ok:
        quiet_verdict(f"FAILED: {verdict}")
    return code


def _print_tables(plan, sim, mc, args) -> None:
    """Per node its revisits, per UAV its slack and violations, the violations, and the Monte Carlo if run."""
    w = sys.stdout
    w.write(
        f"scenario {plan.scenario_name!r}: {len(plan.uavs)} UAV(s), {args.cycles} cycles, "
        f"swap delay {sim.swap_delay}, timing model {plan.timing.get('model', '?')}\n\n"
    )
    w.write(f"{'uav':>4} {'node':>5} {'period':>8} {'longest':>8} {'mean':>8} {'first':>8}  ok\n")
    for u in plan.uavs:
        for nid in u.nodes:
            late = any(v.node == nid for v in sim.violations)
            w.write(
                f"{u.id:>4} {nid:>5} {sim.period_s[nid]:8.1f} {_s(sim.max_revisit_s[nid])} "
                f"{_s(sim.mean_revisit_s[nid])} {sim.first_visit_s[nid]:8.1f}  {'LATE' if late else 'ok'}\n"
            )
    w.write("\n")
    w.write(f"{'uav':>4} {'nodes':>5} {'S s':>8} {'loop s':>8} {'slack s':>8}  violations\n")
    for us in sim.uavs:
        nv = sum(1 for v in sim.violations if v.uav == us.id)
        w.write(f"{us.id:>4} {len(us.nodes):>5} {us.flight_time_s:8.1f} {us.loop_period_s:8.1f} {us.slack_s:8.1f}  {nv}\n")
    if sim.violations:
        w.write(f"\n{len(sim.violations)} violation(s) (node overdue from time_s for overdue_s):\n")
        w.write(f"{'uav':>4} {'node':>5} {'time s':>10} {'overdue s':>10}\n")
        for v in sim.violations[: max(0, args.max_violations)]:
            w.write(f"{v.uav:>4} {v.node:>5} {v.time_s:10.1f} {v.overdue_s:10.1f}\n")
        if len(sim.violations) > args.max_violations:
            w.write(f"  … {len(sim.violations) - args.max_violations} more (--json lists all)\n")
    if mc is not None:
        w.write(f"\nMonte Carlo: {mc.trials} trials, swap delay {mc.swap_delay}, {mc.cycles} cycles, seed {args.seed}\n")
        w.write(f"{'uav':>4} {'P(violation)':>13}\n")
        for uid, pr in mc.uav_violation_probability.items():
            w.write(f"{uid:>4} {pr:13.3f}\n")
        worst = sorted(mc.node_violation_probability.items(), key=lambda kv: -kv[1])[:10]
        w.write(
            "most fragile nodes: " + ", ".join(f"{n} ({p:.3f})" for n, p in worst if p > 0) + "\n"
            if any(p > 0 for _, p in worst)
            else "no node went overdue in any trial\n"
        )
