"""uavplan route: plan one UAV's looping path over a scenario's nodes (docs/MODEL.md §7)."""

from __future__ import annotations

import sys

import numpy as np

from uavplan.cli._common import (
    add_json,
    add_quiet,
    collect_warnings,
    print_json,
    print_warnings,
    progress_callback,
    quiet_verdict,
)
from uavplan.errors import EXIT_FAILED, RouteError, ScenarioError
from uavplan.model.evaluate import RouteProblem
from uavplan.planning.solvers import solve
from uavplan.model.scenario import load_scenario
from uavplan.model.timing import summarize
from uavplan.cli._routes import eval_json, eval_table, parse_ids, route_verdict  # route --json repeats evaluate --json's keys

NAME = "route"
ORDER = 25
PLANS = True  # runs the planners: kernels.for_command (uavplan/cli/__init__.py)
HELP = "plan one UAV's looping path (ACIGA, or a baseline) over all nodes or a subset"
DESCRIPTION = """\
Plan the looping path of one UAV over all of a scenario's nodes (or the subset --nodes names)
with ACIGA (SPEC §7) or one of its baselines, and print the path with its figures: flight
time, longest revisit per node, waiting factors, difficulty, overdue penalty, objective.

  --algorithm aciga   ant-colony initialised GA (default)
  --algorithm ga      the same GA from a random initial population
  --algorithm oaco    overdue-aware ant colony, 100 ants x 100 iterations
  --algorithm exact   every valid path (tiny instances only: <= 7 nodes, steps <= 10)

Exit 0 when the path meets every period, 1 when the best path found does not, 2 on bad input.

examples:
  uavplan route missions/tiny.toml --algorithm exact
  uavplan route missions/paper-15.toml --seed 3 --operators paper
  uavplan route missions/paper-15.toml --nodes 1,4,7,9 --steps 8 --json
"""

ALGORITHMS = ("aciga", "ga", "oaco", "exact")


def add_arguments(p) -> None:
    p.add_argument("scenario", help="scenario .toml file")
    p.add_argument("--nodes", default=None, help="plan over these node ids only, comma-separated (default: all nodes)")
    p.add_argument(
        "--steps", type=int, default=None, help="K, steps per energy cycle incl. the base at both ends (default: the scenario's)"
    )
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's [planner] seed)")
    p.add_argument("--algorithm", choices=ALGORITHMS, default="aciga", help="planner (default: aciga)")
    p.add_argument(
        "--objective",
        choices=("full", "flight-time"),
        default=None,
        help="full J = C + g1 S + g2 W, or flight-time g1 S + g2 W (default: the scenario's)",
    )
    p.add_argument(
        "--operators",
        choices=("default", "paper"),
        default=None,
        help="default: the paper's ACIGA plus reassign/reinsert mutations, distance-guided ants, islands and a "
        "local search; paper: the paper's algorithm exactly (flip/swap/slide). Default: the scenario's",
    )
    p.add_argument(
        "--pop-size", type=int, default=None, help="population (aciga, ga) or ants (oaco); default: the scenario's / 100 ants"
    )
    p.add_argument(
        "--generations",
        type=int,
        default=None,
        help="generations (aciga, ga) or iterations (oaco); default: the scenario's / 100",
    )
    add_json(p)
    add_quiet(p)


def build_problem(scen, nodes_arg: str | None, steps: int | None, objective: str | None) -> RouteProblem:
    """The RouteProblem the options describe, with input errors as RouteError/ScenarioError."""
    if nodes_arg is None:
        nodes = scen.node_ids
    else:
        ids = parse_ids(nodes_arg, "--nodes")
        known = set(scen.node_ids)
        for i in ids:
            if i not in known:
                raise RouteError(f"--nodes: node {i} is not in scenario {scen.name!r} (its nodes: {_fmt(scen.node_ids)})")
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise RouteError(f"--nodes: node {dup[0]} is named more than once")
        nodes = tuple(ids)
    K = scen.fleet.steps if steps is None else steps
    if K < len(nodes) + 2:
        raise RouteError(
            f"steps = {K} is too small for {len(nodes)} node(s): a path needs steps >= {len(nodes) + 2} "
            f"(base at both ends, every node once); give --steps or fewer --nodes"
        )
    try:
        return RouteProblem.from_scenario(scen, nodes, steps=K, objective=objective)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None


def check_settings(args, planner) -> None:
    """--pop-size and --generations >= 1, and a population of ACIGA or the GA in groups of four (>= 4)."""
    for flag, v in (("--pop-size", args.pop_size), ("--generations", args.generations)):
        if v is not None and v < 1:
            raise RouteError(f"{flag} must be >= 1, got {v}")
    if args.algorithm in ("aciga", "ga"):
        pop = planner.pop_size if args.pop_size is None else args.pop_size
        if pop < 4:
            raise RouteError(f"--pop-size must be >= 4 (groups of four), got {pop}")


def _fmt(ids) -> str:
    ids = list(ids)
    return ", ".join(map(str, ids[:12])) + (" …" if len(ids) > 12 else "")


def run(args) -> int:
    with collect_warnings() as caught:
        scen = load_scenario(args.scenario)
    print_warnings(caught, quiet=args.quiet)
    problem = build_problem(scen, args.nodes, args.steps, args.objective)
    seed = scen.planner.seed if args.seed is None else args.seed
    if args.seed is not None and args.seed < 0:
        raise RouteError(f"--seed must be >= 0, got {args.seed}")
    check_settings(args, scen.planner)
    total = {"oaco": args.generations or 100}.get(args.algorithm, args.generations or scen.planner.generations)
    update, close = progress_callback(total, f"route ({args.algorithm})", quiet=args.quiet)
    progress = None
    if update is not None:
        if args.algorithm == "exact":
            progress = None  # chunk counts are not generations; the exact solver is quick anyway
        else:
            progress = lambda done, _total: update(done)  # noqa: E731
    try:
        sol = solve(
            problem,
            np.random.default_rng(seed),
            algorithm=args.algorithm,
            planner=scen.planner,
            operators=args.operators,
            pop_size=args.pop_size,
            generations=args.generations,
            progress=progress,
        )
    except ValueError as exc:
        if args.algorithm != "exact":
            raise
        raise RouteError(f"{exc}; use --algorithm aciga") from None
    finally:
        close()
    if args.json:
        out = eval_json(problem, sol.eval)
        out.update(
            {
                "algorithm": sol.algorithm,
                "seed": seed,
                "runtime_s": sol.runtime_s,
                "history": list(sol.history),
                "timing": scen.timing.describe(),
            }
        )
        print_json(out)
    else:
        if not args.quiet:
            sys.stdout.write(
                f"scenario {scen.name!r}: {problem.m} node(s), steps = {problem.steps}, algorithm {sol.algorithm}, "
                f"seed {seed}, {sol.runtime_s:.2f} s\n"
                f"timing       {summarize(scen.timing.describe())}\n"
            )
            sys.stdout.write(eval_table(problem, sol.eval))
        elif not sol.eval.feasible:
            quiet_verdict(route_verdict(problem, sol.eval))
    return 0 if sol.eval.feasible else EXIT_FAILED
