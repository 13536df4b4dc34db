"""uavplan evaluate: the model's figures (docs/MODEL.md §2–5) for one UAV's route."""

from __future__ import annotations

import sys

from uavplan.cli._common import add_json, add_quiet, collect_warnings, print_json, print_warnings, quiet_verdict
from uavplan.cli._routes import eval_json, eval_table, parse_ids, route_verdict
from uavplan.errors import EXIT_FAILED, EXIT_OK, RouteError, ScenarioError
from uavplan.model.evaluate import RouteProblem, check_path, evaluate_path
from uavplan.model.scenario import load_scenario
from uavplan.model.timing import summarize

NAME = "evaluate"
ORDER = 20
HELP = "evaluate one UAV's route: flight time, revisits, waiting factors, difficulty, penalty"
DESCRIPTION = """\
Evaluate one UAV's looping route over the nodes it names. The route lists the interior steps
(node ids; the base is implied at both ends); its node set is that UAV's share. Its length is at
most steps - 2 under [fleet] steps_mode = "per-uav" (the default: the route's own K is its length
+ 2), exactly steps - 2 under "fixed" (--steps overrides the scenario's K). Exit 0 when the route meets every
period (and the endurance), 1 when it does not, 2 for bad input.

examples:
  uavplan evaluate missions/tiny.toml --route 1,2,3,1
  uavplan evaluate missions/tiny.toml --route 1,3,2,3 --json
  uavplan evaluate missions/field-9x3.toml --route 1,2,3 --steps 5 --uav 2   # from UAV 2's pad, at its altitude
"""


def add_arguments(p) -> None:
    p.add_argument("scenario", help="scenario .toml file")
    p.add_argument("--route", required=True, help="interior steps as node ids, comma-separated, e.g. 1,2,3,1")
    p.add_argument(
        "--steps", type=int, default=None, help="K, steps per energy cycle incl. the base at both ends (default: the scenario's)"
    )
    p.add_argument(
        "--uav",
        type=int,
        default=None,
        metavar="N",
        help="time the route as UAV N flies it: from its pad, at its cruise altitude (default: from the base, at altitude_m)",
    )
    add_json(p)
    add_quiet(p)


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
    if args.steps is None and scen.fleet.per_uav_steps and len(route) + 2 <= steps:
        steps = len(route) + 2  # each UAV its own K (docs/MODEL.md §2): a route of up to steps - 2 is flown as it is
    if steps != len(route) + 2:
        raise RouteError(
            f"--route has {len(route)} interior steps but steps = {steps} needs {steps - 2} "
            f"(give --steps {len(route) + 2} to evaluate it as is)"
        )
    if args.uav is not None and args.uav < 1:
        raise ScenarioError(f"--uav must be a UAV number >= 1, got {args.uav}")
    if args.uav is None and scen.multi:  # several bases / UAVs that differ: whose route is it? (issue 27)
        ids = ", ".join(str(u) for u in scen.uav_ids())
        raise ScenarioError(
            f"{args.scenario}: its UAVs fly from their own bases with their own values: name one with --uav N ({ids})"
        )
    try:
        problem = RouteProblem.from_scenario(scen, nodes, steps=steps, uav_id=args.uav)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    path = problem.path_from_route(route).tolist()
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
