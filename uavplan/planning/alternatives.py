"""What would fit when a replan cannot meet every period: changes tried with the same settings and seed.

After ``allocate.replan`` leaves the survivors late, ``replan_alternatives`` tries the two
changes an operator can make without editing the scenario, and says what each gives:

- more steps per cycle, as many more as the worst UAV has late sites (one more visit each).
  This one is a quick check within a budget: each survivor keeps the share the replan gave it
  and is routed again with the new step count, from its own route (``uavplan.planning.warm``, no random
  numbers); a share the warm start leaves late gets one planner run with the plan's settings.
  So it costs at most one planner run per survivor, not a whole replan: a replan at 19 more
  steps cost 20 s on paper-43 where the plain replan took 8 s. What it proves is that *these
  shares* fit with that many steps; the ``--steps`` replan it suggests plans everything again.
- with several UAVs lost, keeping the last of them flying: a replan with one UAV fewer lost
  (about the cost of the replan itself).

Pure: it plans, reads no file and prints nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from uavplan.errors import UavplanError
from uavplan.options import NAMES, OptionNames
from uavplan.planning.plan import Plan, build_plan
from uavplan.model.scenario import Scenario


# The planner runs of the more-steps check draw from their own seed stream, apart from the allocator's iterations.
REROUTE_ITERATION = 1_000_000


@dataclass(frozen=True)
class Alternative:
    """One change tried after a replan missed periods, and what it gave.

    ``kind`` is ``"more_steps"`` (``steps`` per cycle; ``uav`` has the most late sites,
    ``late_sites`` of them) or ``"keep_flying"`` (only ``lost`` are lost, ``kept`` flies on).
    ``outcome`` says it in words: "would meet every period", "would still miss …", "would not fit (…)".
    ``planner_runs`` counts the full planner runs the check took (warm starts are not counted).
    """

    kind: str
    lost: tuple[int, ...]
    steps: int | None
    feasible: bool
    outcome: str
    uav: int | None = None
    late_sites: int = 0
    kept: int | None = None
    planner_runs: int = 0


def reroute_shares(new: Plan, scenario: Scenario, steps: int, seed: int) -> tuple[Plan, int]:
    """``new``'s shares, each routed again with ``steps`` steps per cycle: warm-started from its own
    route, then (if still late) one run of the plan's planner, the better by J kept. Returns the
    plan so made and the number of planner runs."""
    from uavplan.planning.aciga import solve_params
    from uavplan.planning.allocate import cluster_entropy
    from uavplan.model.evaluate import RouteProblem, evaluate_path
    from uavplan.planning.warm import warm_solve

    from uavplan.planning.allocate import step_ladder

    scen = scenario.replace(fleet=replace(scenario.fleet, steps=steps, uavs=len(new.uavs)))
    runs = 0
    shares = []
    for u in new.uavs:
        problem = RouteProblem.from_scenario(scen, tuple(sorted(u.nodes)), steps=steps, uav_id=u.id)
        rng = np.random.default_rng(np.random.SeedSequence(cluster_entropy(seed, REROUTE_ITERATION, problem.node_ids, u.id)))

        def solve(p, route=u.route, rng=rng):
            nonlocal runs
            try:
                path, ev = warm_solve(p, route)
            except ValueError:  # no valid path from it: the planner alone
                path, ev = None, None
            if ev is None or not ev.feasible:
                sol = solve_params(p, rng, scen.planner)
                runs += 1
                if ev is None or evaluate_path(p, sol.path, check=False).objective < ev.objective:
                    path, ev = np.asarray(sol.path), evaluate_path(p, sol.path, check=False)
            assert path is not None and ev is not None
            return path, ev

        if scen.fleet.per_uav_steps:  # each share its own K, at most ``steps``
            problem, path, _ = step_ladder(problem, solve)
        else:
            path, _ = solve(problem)
        shares.append((problem.node_ids, problem.route_from_path([int(v) for v in path])))
    plan = build_plan(scen, shares, seed=seed, algorithm="reroute", steps=steps, uav_ids=[u.id for u in new.uavs])
    return plan, runs


def replan_alternatives(
    old: Plan,
    scenario: Scenario,
    lost: Sequence[int],
    new: Plan,
    seed: int | None = None,
    allocator: str = "balanced",
    names: OptionNames = NAMES,
) -> list[Alternative]:
    """The alternatives to ``new`` (the replan of ``old`` without ``lost``), each planned with ``seed`` and ``allocator``
    (an outcome that does not fit quotes ``replan``'s message, its choices named as ``names`` says)."""
    from uavplan.planning.allocate import replan

    seed_ = old.seed if seed is None else seed

    def verdict(p: Plan) -> tuple[bool, str]:
        if p.feasible:
            return True, "would meet every period"
        return False, f"would still miss {len(p.failures)} period(s) or the endurance"

    def attempt(lost_: Sequence[int]) -> tuple[bool, str]:
        try:
            p = replan(old, scenario, list(lost_), seed=seed, allocator=allocator, names=names)
        except UavplanError as exc:
            return False, f"would not fit ({exc})"
        return verdict(p)

    late: dict[int, int] = {}
    for f in new.failures:
        if f.node is not None:
            late[f.uav] = late.get(f.uav, 0) + 1
    out: list[Alternative] = []
    if late:
        uid, count = max(late.items(), key=lambda kv: kv[1])
        more = new.steps + count
        try:
            p, runs = reroute_shares(new, scenario, more, seed_)
            ok, outcome = verdict(p)
            outcome += " (their present shares, routed again)"
        except UavplanError as exc:
            ok, outcome, runs = False, f"would not fit ({exc})", 0
        out.append(Alternative("more_steps", tuple(lost), more, ok, outcome, uav=uid, late_sites=count, planner_runs=runs))
    if len(lost) > 1:
        ok, outcome = attempt(lost[:-1])
        out.append(Alternative("keep_flying", tuple(lost[:-1]), None, ok, outcome, kept=lost[-1]))
    return out
