"""uavplan evaluate: the model's figures (docs/MODEL.md §2–5) for one UAV's route."""

from __future__ import annotations

import math
import sys

from uavplan.cli._common import add_json, add_quiet, collect_warnings, print_json, print_warnings, quiet_verdict
from uavplan.errors import EXIT_FAILED, EXIT_OK, RouteError, ScenarioError
from uavplan.evaluate import PathEval, RouteProblem, check_path, evaluate_path
from uavplan.scenario import load_scenario
from uavplan.timing import summarize

NAME = "evaluate"
ORDER = 20
HELP = "evaluate one UAV's route: flight time, revisits, waiting factors, difficulty, penalty"
DESCRIPTION = """\
Evaluate one UAV's looping route over the nodes it names. The route lists the interior steps
(node ids; the base is implied at both ends); its node set is that UAV's share, and its length
must be steps - 2 (--steps overrides the scenario's K). Exit 0 when the route meets every
period (and the endurance), 1 when it does not, 2 for bad input.

examples:
  uavplan evaluate missions/tiny.toml --route 1,2,3,1
  uavplan evaluate missions/tiny.toml --route 1,3,2,3 --json
"""


def add_arguments(p) -> None:
    p.add_argument("scenario", help="scenario .toml file")
    p.add_argument("--route", required=True, help="interior steps as node ids, comma-separated, e.g. 1,2,3,1")
    p.add_argument(
        "--steps", type=int, default=None, help="K, steps per energy cycle incl. the base at both ends (default: the scenario's)"
    )
    add_json(p)
    add_quiet(p)


def parse_ids(text: str, what: str) -> list[int]:
    """'1,2, 3' -> [1, 2, 3]; a clear error for anything else."""
    out = []
    for k, tok in enumerate(text.split(","), start=1):
        tok = tok.strip()
        try:
            out.append(int(tok))
        except ValueError:
            raise RouteError(f"{what}: item {k} must be a node id (integer), got {tok!r}") from None
    return out


def _num(v: float):
    return None if not math.isfinite(v) else v


def eval_json(problem: RouteProblem, ev: PathEval) -> dict:
    """The ``--json`` object of evaluate (route shares its keys)."""
    ids = problem.node_ids
    return {
        "route": problem.route_from_path(ev.path),
        "flight_time_s": ev.flight_time_s,
        "loop_period_s": ev.loop_period_s,
        "max_revisit_s": {str(i): r for i, r in zip(ids, ev.max_revisit_s)},
        "waiting_factors": {str(i): v for i, v in zip(ids, ev.waiting_factors)},
        "mean_waiting_factor": ev.mean_waiting_factor,
        "variance_waiting_factor": ev.variance_waiting_factor,
        "difficulty": _num(ev.difficulty),
        "overdue_penalty": ev.overdue_penalty,
        "objective": _num(ev.objective),
        "feasible": ev.feasible,
    }


def eval_table(problem: RouteProblem, ev: PathEval) -> str:
    """A readable report of one path: totals, then one row per node."""
    lines = []
    route = problem.route_from_path(ev.path)
    lines.append("route        base " + " ".join(map(str, route)) + " base")
    lines.append(f"flight time  S = {ev.flight_time_s:.1f} s   loop period S + swap = {ev.loop_period_s:.1f} s")
    C = "inf" if math.isinf(ev.difficulty) else f"{ev.difficulty:.6f}"
    lines.append(
        f"waiting      mean V = {ev.mean_waiting_factor:.6f}   variance = {ev.variance_waiting_factor:.6f}   difficulty C = {C}"
    )
    J = "inf" if math.isinf(ev.objective) else f"{ev.objective:.6f}"
    lines.append(f"penalty      W = {ev.overdue_penalty:g}   objective ({problem.objective}) J = {J}")
    lines.append(f"feasible     {'yes' if ev.feasible else 'NO'}")
    lines.append("")
    # "margin": period minus longest revisit, per node. "slack" is kept for the swap delay a UAV absorbs.
    lines.append(f"{'node':>6} {'period s':>9} {'revisit s':>10} {'margin s':>9} {'f_K s':>8} {'V':>9}  ok")
    for j, nid in enumerate(problem.node_ids):
        T = float(problem.period_s[j])
        R = ev.max_revisit_s[j]
        ok = R <= float(problem.deadline_s[j]) + 1e-9
        lines.append(
            f"{nid:>6} {T:>9.1f} {R:>10.1f} {T - R:>9.1f} {ev.f_k_s[j]:>8.1f} {ev.waiting_factors[j]:>9.4f}  {'ok' if ok else 'LATE'}"
        )
    if problem.endurance_s is not None:
        lines.append("")
        lines.append(f"endurance    {ev.flight_time_s:.1f} s of {problem.endurance_s:g} s")
    return "\n".join(lines) + "\n"


def route_verdict(problem, ev) -> str:
    """One line: which nodes' periods (or the endurance) the route misses."""
    late = [nid for j, nid in enumerate(problem.node_ids) if ev.max_revisit_s[j] > problem.deadline_s[j] + 1e-9]
    parts = []
    if late:
        parts.append(f"node(s) {', '.join(map(str, late[:10]))}{' …' if len(late) > 10 else ''} miss their period")
    if problem.endurance_s is not None and ev.flight_time_s > problem.endurance_s + 1e-9:
        parts.append(f"flight time {ev.flight_time_s:.1f} s exceeds the endurance {problem.endurance_s:g} s")
    return "FAILED: the route is infeasible: " + "; ".join(parts or ["see the table without --quiet"])


def run(args) -> int:
    with collect_warnings() as caught:
        scen = load_scenario(args.scenario)
    route = parse_ids(args.route, "--route")
    unknown = [i for i in route if i not in set(scen.node_ids)]
    if unknown:
        raise RouteError(f"--route: node {unknown[0]} is not in scenario {scen.name!r}")
    in_route = set(route)
    nodes = tuple(i for i in scen.node_ids if i in in_route)  # the route's node set, in scenario order
    steps = args.steps if args.steps is not None else scen.fleet.steps
    if steps != len(route) + 2:
        raise RouteError(
            f"--route has {len(route)} interior steps but steps = {steps} needs {steps - 2} "
            f"(give --steps {len(route) + 2} to evaluate it as is)"
        )
    try:
        problem = RouteProblem.from_scenario(scen, nodes, steps=steps)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    path = problem.path_from_route(route)
    check_path(problem, path)
    ev = evaluate_path(problem, path, check=False)
    if args.json:
        print_json(eval_json(problem, ev))
    else:
        print_warnings(caught, quiet=args.quiet)
        if not args.quiet:
            sys.stdout.write(f"scenario {scen.name!r}\ntiming       {summarize(scen.timing.describe())}\n")
            sys.stdout.write(eval_table(problem, ev))
        elif not ev.feasible:
            quiet_verdict(route_verdict(problem, ev))
    # Like every command that judges a plan: 1 when a period (or the endurance) is not met.
    return EXIT_OK if ev.feasible else EXIT_FAILED
