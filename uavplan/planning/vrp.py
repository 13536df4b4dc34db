"""Routing-grade shares from PyVRP (docs/MODEL.md §10): the seed of the default allocator and of ``--uavs auto``.

The fleet's nodes are given to PyVRP (hybrid genetic search, Wouda et al. 2024) as a
capacitated VRP with a duration limit, the *single-visit* reading of the model: each UAV flies
one loop from the base over its sites, each site once, so each site's revisit is that loop's
flight plus the swap. Every loop must then last at most ``min(T_i − min_slack_s) − Δ`` (the
tightest deadline of the fleet, a conservative bound for sites due less often), and hold at
most ``K − 2`` sites. Leg durations are the planner's plain leg times (``aciga.leg_times``:
distance over the ground speed in the design wind), in centiseconds.

The timing models other than "paper" add turns, climbs and landings to a loop, so a loop within
PyVRP's limit can still be late in the model: every loop is re-checked by the evaluator at its
own K (sites + 2), and while some loop is late the limit is scaled down by the worst ratio of
the evaluated flight to PyVRP's duration and the instance solved again (``RECHECK_ROUNDS``).

Deterministic: PyVRP runs for a fixed number of iterations from the plan's seed (never a time
limit). Pure: no I/O.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from uavplan.model.evaluate import RouteProblem, evaluate_path

SCALE = 100  # PyVRP's integer durations: centiseconds
FLEET_ITERATIONS = 2000  # pyvrp.minimise_fleet's budget (each iteration is a short solve)
SOLVE_ITERATIONS = 3000  # one solve at a fixed fleet size
RECHECK_ROUNDS = 3


@dataclass(frozen=True)
class VrpShares:
    """PyVRP's loops: each a node-id sequence (flown in that order, base at both ends), and whether every one
    passed the evaluator (each site once, K = its sites + 2)."""

    routes: tuple[tuple[int, ...], ...]
    feasible: bool
    limit_s: float  # the loop-duration limit the routes were solved with
    late: tuple[int, ...] = ()  # indices of the loops the evaluator finds late

    @property
    def uavs(self) -> int:
        return len(self.routes)


def _model(leg: np.ndarray, cap: int, limit_s: float, vehicles: int):
    from pyvrp import Model

    m = Model()
    n = leg.shape[0] - 1
    dur = np.ceil(np.where(np.isfinite(leg), leg, 0.0) * SCALE).astype(np.int64)
    locs = [m.add_location(0.0, 0.0) for _ in range(n + 1)]
    m.add_depot(locs[0])
    for j in range(1, n + 1):
        m.add_client(locs[j], delivery=[1])
    m.add_vehicle_type(num_available=vehicles, capacity=[cap], shift_duration=int(limit_s * SCALE), unit_distance_cost=1)
    for a in range(n + 1):
        for b in range(n + 1):
            if a != b:
                m.add_edge(locs[a], locs[b], distance=int(dur[a, b]), duration=int(dur[a, b]))
    return m


def _routes(result, ids: tuple[int, ...]) -> list[tuple[int, ...]]:
    out = []
    for r in result.best.routes():
        seq = tuple(ids[a.idx] for a in r.schedule() if a.is_client())  # a client's idx counts clients, not locations
        if seq:
            out.append(seq)
    return out


def _late(scen, routes: list[tuple[int, ...]]) -> tuple[list[int], float]:
    """Indices of the loops the evaluator finds late (each once, from the base), and the worst ratio of the
    evaluated flight to the plain-leg flight among them."""
    from uavplan.planning.aciga import leg_times

    late, worst = [], 1.0
    for i, seq in enumerate(routes):
        p = RouteProblem.from_scenario(scen, tuple(sorted(seq)), steps=len(seq) + 2)
        path = p.path_from_route(seq)
        ev = evaluate_path(p, path, check=False)
        if not ev.feasible:
            late.append(i)
            leg = leg_times(p)
            plain = float(sum(leg[path[k], path[k + 1]] for k in range(len(path) - 1)))
            worst = max(worst, ev.flight_time_s / max(plain, 1e-9))
    return late, worst


def formulation(scen) -> tuple[tuple[int, ...], np.ndarray, int, float]:
    """The single-visit instance of ``scen``: (node ids, plain leg times (base at 0), sites per loop K − 2, the
    loop-duration limit min(T_i − min_slack_s) − Δ, capped by the endurance)."""
    from uavplan.planning.aciga import leg_times

    ids = tuple(scen.node_ids)
    base = RouteProblem.from_scenario(scen, ids, steps=len(ids) + 2)
    limit = float(base.deadline_s.min()) - float(base.swap_s)
    if scen.fleet.endurance_s is not None:
        limit = min(limit, float(scen.fleet.endurance_s))
    return ids, leg_times(base), scen.fleet.steps - 2, limit


def vrp_shares(scen, vehicles: int | None = None, seed: int = 0) -> VrpShares | None:
    """PyVRP's single-visit loops over all of ``scen``'s nodes: the fewest vehicles it finds
    (``vehicles=None``, ``pyvrp.minimise_fleet``), or at most ``vehicles`` of them.

    None when no single-visit fleet exists under this formulation: the tightest deadline is shorter
    than a swap, or some site's out-and-back flight alone is longer than the loop limit (then
    PyVRP is not run at all), or PyVRP returns no loops. ``feasible`` says whether every loop passed the
    evaluator; the routes are returned either way (a seed that misses is still a good start).
    """
    ids, leg, cap, limit = formulation(scen)
    if not limit > 0:
        return None
    out_back = leg[0, 1:] + leg[1:, 0]
    if float(out_back.max()) > limit:
        # Some site cannot be flown out and back within the tightest deadline: no single-visit fleet exists under this
        # formulation (sites due at very different periods, as on planted instances), so PyVRP is not asked at all.
        return None
    seed = int(seed) % (2**31)
    with warnings.catch_warnings():
        # PyVRP warns when its penalties hit their cap (an instance it finds hard): the evaluator's re-check says
        # what a user needs to know, whether each loop meets its periods.
        warnings.simplefilter("ignore")
        return _solve(scen, ids, leg, cap, limit, vehicles, seed)


def _solve(scen, ids, leg, cap, limit, vehicles, seed) -> VrpShares | None:
    from pyvrp import minimise_fleet
    from pyvrp.stop import MaxIterations

    n = len(ids)
    best: VrpShares | None = None
    for _ in range(RECHECK_ROUNDS):
        fleet = vehicles
        if fleet is None:
            data = _model(leg, cap, limit, n).data()
            fleet = int(minimise_fleet(data, MaxIterations(FLEET_ITERATIONS), seed=seed).num_available)
        res = _model(leg, cap, limit, fleet).solve(MaxIterations(SOLVE_ITERATIONS), seed=seed, display=False)
        routes = _routes(res, ids)
        if not routes or sum(map(len, routes)) != n:
            return best
        if not res.is_feasible():  # PyVRP found no loops within its own limits: a start, never a better limit
            return VrpShares(tuple(routes), False, limit, tuple(range(len(routes))))
        late, worst = _late(scen, routes)
        shares = VrpShares(tuple(routes), not late, limit, tuple(late))
        if best is None or (shares.feasible and not best.feasible):
            best = shares
        if shares.feasible or not late:
            return shares
        limit = limit / worst - 1.0 / SCALE  # the model's loops take ``worst`` times PyVRP's: aim that much shorter
    return best


def vrp_labels(scen, shares: VrpShares, N: int, lo: int, hi: int) -> np.ndarray | None:
    """``shares`` as cluster labels per scenario node (scenario order) for an N-UAV allocation: the loops
    as they are when there are N of them, the longest loops cut in two while there are fewer. None when
    that cannot give N clusters of ``lo``..``hi`` nodes."""
    routes = [list(r) for r in shares.routes]
    if len(routes) > N:
        return None
    while len(routes) < N:
        i = max(range(len(routes)), key=lambda k: (len(routes[k]), -k))
        r = routes[i]
        if len(r) < 2 * lo:
            return None
        half = math.ceil(len(r) / 2)
        routes[i : i + 1] = [r[:half], r[half:]]
    if any(not (lo <= len(r) <= hi) for r in routes):
        return None
    index = {nid: k for k, nid in enumerate(scen.node_ids)}
    labels = np.empty(len(index), dtype=np.int64)
    for c, r in enumerate(routes):
        for nid in r:
            labels[index[nid]] = c
    return labels


def vrp_orders(shares: VrpShares, N: int) -> list[tuple[int, ...]] | None:
    """The loops' flown orders when there are exactly N of them (else None): the routes to start from."""
    return list(shares.routes) if len(shares.routes) == N else None
