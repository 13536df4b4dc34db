"""Warm-started routes (docs/MODEL.md §10): a share's route built from a neighbouring share's route.

When an allocator moves a site or two between UAVs, each changed share still has a good route:
the route it had before, minus the sites that left, plus the ones that came. ``warm_path`` turns
that old route into a valid K-step path of the new share (docs/MODEL.md §2) and ``warm_solve``
improves it by ACIGA's local search (``aciga.local_search``: a narrow, then a wide descent).

On recipe-1 of the paper-43 recipe with K = 30, for 18 shares one site away from a plan's
shares (benchmarks/RESULTS-scale.md §7), such a route took 1/37 of a full ACIGA run's time, its
objective J was within −5.3 … +1.6 % of the full run's (median equal) and its difficulty C within
−0.20 … +0.08 (median equal), where a screening run (pop 200 × 30) was off by up to +1.23 in C
and missed a period on 5 of the 18. Deterministic: no random numbers.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from uavplan.planning.aciga import equal_neighbours, leg_times, local_search
from uavplan.model.evaluate import PathEval, RouteProblem, evaluate_path, evaluate_population

WARM_BUDGET_ROWS = 20000  # evaluated paths per warm solve (a full ACIGA run at the paper's settings: ~115 000)
WARM_WIDE_NODES = 4  # the wide descent's insertions per slot (as ACIGA's polish)


def _best_body(problem: RouteProblem, bodies: list[list[int]]) -> list[int]:
    """The cheapest of equal-length interiors (each holding every node), by the evaluator's cost."""
    arr = np.array([[0, *b, 0] for b in bodies], dtype=np.int64)
    arr = arr[~equal_neighbours(arr)]
    if not len(arr):
        raise ValueError(f"warm start: no valid {problem.steps}-step path of {problem.m} node(s)")
    cost = evaluate_population(problem, arr).cost
    return [int(v) for v in arr[int(np.argmin(cost))][1:-1]]


def warm_path(problem: RouteProblem, route_ids: Sequence[int]) -> np.ndarray:
    """A valid ``problem.steps``-step path of ``problem``'s nodes, made from another share's route.

    The route's steps at nodes outside the share are dropped (and visits made adjacent by that
    merged), each missing node is inserted where its detour is smallest, then repeated visits are
    removed or added one at a time, each the cheapest by the evaluator, until the path has K steps.
    """
    index = {nid: j for j, nid in enumerate(problem.node_ids, start=1)}
    body: list[int] = []
    for nid in route_ids:
        j = index.get(int(nid))
        if j is not None and (not body or body[-1] != j):
            body.append(j)
    m, L = problem.m, problem.steps - 2
    leg = leg_times(problem)
    for j in range(1, m + 1):
        if j in body:
            continue
        ext = [0, *body, 0]
        detour = [leg[ext[i], j] + leg[j, ext[i + 1]] - leg[ext[i], ext[i + 1]] for i in range(len(ext) - 1)]
        i = int(np.argmin(detour))
        body.insert(i, j)
    while len(body) > L:
        counts = np.bincount(body, minlength=m + 1)
        shorter = []
        for s in range(len(body)):
            if counts[body[s]] >= 2:
                nb = body[:s] + body[s + 1 :]
                if not (0 < s < len(nb) and nb[s - 1] == nb[s]):
                    shorter.append(nb)
        body = _best_body(problem, shorter)
    while len(body) < L:
        body = _best_body(problem, [body[:i] + [j] + body[i:] for i in range(len(body) + 1) for j in range(1, m + 1)])
    return np.array([0, *body, 0], dtype=np.int64)


def warm_solve(
    problem: RouteProblem, route_ids: Sequence[int], budget_rows: int = WARM_BUDGET_ROWS
) -> tuple[np.ndarray, PathEval]:
    """``warm_path``, then a narrow and a wide local-search descent within ``budget_rows`` evaluations."""
    path = warm_path(problem, route_ids)
    cost = float(evaluate_population(problem, path[None, :]).cost[0])
    left = int(budget_rows)
    for q in (0, WARM_WIDE_NODES):
        path, cost, used = local_search(problem, path, cost, 1000, q, left)
        left -= used
        if left <= 0:
            break
    return path, evaluate_path(problem, path)
