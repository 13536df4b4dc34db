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


def _late(scen, routes: list[tuple[int, ...]], uav_ids: list[int] | None = None) -> tuple[list[int], float]:
    """Indices of the loops the evaluator finds late (each once, from the base, or with ``uav_ids`` from loop i's
    UAV's own pad at its own values), and the worst ratio of the evaluated flight to the plain-leg flight among them."""
    from uavplan.planning.aciga import leg_times

    late, worst = [], 1.0
    for i, seq in enumerate(routes):
        if not seq:  # a UAV PyVRP left idle (``vrp_crew_shares``)
            continue
        p = RouteProblem.from_scenario(
            scen, tuple(sorted(seq)), steps=len(seq) + 2, uav_id=None if uav_ids is None else uav_ids[i]
        )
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


# --------------------------------------------------------------------------- several bases (issue 27)

CREW_MAX_CELLS = 12_000_000  # profiles x locations²: above it the multi-depot instance is not built (memory, time)


def _crew_limits(scen, ids: tuple[int, ...], uav_ids: list[int]) -> tuple[list[np.ndarray], list[float]]:
    """Each UAV's plain leg times over all sites (row 0 its own pad) and its loop limit: the tightest deadline less
    its base's swap, capped by its endurance."""
    from uavplan.planning.aciga import leg_times

    legs, limits = [], []
    for u in uav_ids:
        p = RouteProblem.from_scenario(scen, ids, steps=len(ids) + 2, uav_id=u)
        limit = float(p.deadline_s.min()) - float(p.swap_s)
        if p.endurance_s is not None:
            limit = min(limit, float(p.endurance_s))
        legs.append(leg_times(p))
        limits.append(limit)
    return legs, limits


def _crew_data(legs: list[np.ndarray], limits: list[float], cap: int):
    """The multi-depot instance: one depot per UAV (its pad), the sites as clients, one vehicle type per UAV (one
    vehicle, from and back to its own depot, its own duration profile and loop limit, ``cap`` sites)."""
    from pyvrp import Client, Depot, Location, ProblemData, VehicleType

    N, n = len(legs), legs[0].shape[0] - 1
    L = N + n
    big = np.int64(10**12)
    dur = []
    for k, leg in enumerate(legs):
        d = np.full((L, L), big, dtype=np.int64)
        t = np.ceil(np.where(np.isfinite(leg), leg, 1e10) * SCALE).astype(np.int64)
        d[N:, N:] = t[1:, 1:]
        d[k, N:] = t[0, 1:]
        d[N:, k] = t[1:, 0]
        np.fill_diagonal(d, 0)
        dur.append(d)
    locations = [Location(0.0, 0.0) for _ in range(L)]
    depots = [Depot(k) for k in range(N)]
    clients = [Client(N + j, delivery=[1]) for j in range(n)]
    vtypes = [
        VehicleType(1, capacity=[cap], start_depot=k, end_depot=k, shift_duration=max(0, int(limits[k] * SCALE)), profile=k)
        for k in range(N)
    ]
    return ProblemData(locations, clients, depots, vtypes, dur, dur)


def vrp_crew_shares(scen, seed: int = 0) -> VrpShares | None:
    """PyVRP's single-visit loops for a fleet at several bases: a multi-depot VRP with one vehicle per UAV, each from
    its own pad, timed at its own speed, within its own loop limit. ``routes[c]`` is UAV ``scen.uav_ids()[c]``'s
    loop (possibly empty). None when the instance is too large to build (``CREW_MAX_CELLS``), a UAV's limit is not
    positive, or PyVRP returns no complete solution; ``feasible`` as ``vrp_shares``'."""
    from pyvrp import Model
    from pyvrp.stop import MaxIterations

    ids = tuple(scen.node_ids)
    uav_ids = scen.uav_ids()
    N, n = len(uav_ids), len(ids)
    if N * (N + n) ** 2 > CREW_MAX_CELLS:
        return None
    legs, limits = _crew_limits(scen, ids, uav_ids)
    if not min(limits) > 0:
        return None
    cap = scen.fleet.steps - 2
    best: VrpShares | None = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for _ in range(RECHECK_ROUNDS):
            res = Model.from_data(_crew_data(legs, limits, cap)).solve(
                MaxIterations(SOLVE_ITERATIONS), seed=int(seed) % (2**31), display=False
            )
            routes: list[tuple[int, ...]] = [() for _ in range(N)]
            for r in res.best.routes():
                routes[r.vehicle_type()] = tuple(ids[a.idx] for a in r.schedule() if a.is_client())
            if sum(map(len, routes)) != n:
                return best
            if not res.is_feasible():
                return VrpShares(tuple(routes), False, min(limits), tuple(c for c in range(N) if routes[c]))
            late, worst = _late(scen, routes, uav_ids)
            shares = VrpShares(tuple(routes), not late, min(limits), tuple(late))
            if best is None or (shares.feasible and not best.feasible):
                best = shares
            if not late:
                return shares
            limits = [lim / worst - 1.0 / SCALE for lim in limits]
    return best


def crew_split(scen, shares: VrpShares, lo: int) -> VrpShares | None:
    """``vrp_crew_shares``' loops with every UAV flying: PyVRP leaves a UAV idle when fewer loops are shorter, so an idle
    UAV takes the second half of the longest loop at its own base (else of any), while that loop can spare
    ``lo`` sites. None when some UAV still has none."""
    from dataclasses import replace as _replace

    routes = [list(r) for r in shares.routes]
    base = [scen.spec(u).base for u in scen.uav_ids()]
    for c in range(len(routes)):
        if routes[c]:
            continue
        same = [k for k in range(len(routes)) if base[k] == base[c] and len(routes[k]) >= 2 * lo]
        pool = same or [k for k in range(len(routes)) if len(routes[k]) >= 2 * lo]
        if not pool:
            return None
        k = max(pool, key=lambda i: (len(routes[i]), -i))
        half = math.ceil(len(routes[k]) / 2)
        routes[k], routes[c] = routes[k][:half], routes[k][half:]
    return _replace(shares, routes=tuple(tuple(r) for r in routes))


def crew_labels(scen, shares: VrpShares, lo: int, hi: int) -> np.ndarray | None:
    """``vrp_crew_shares``' loops as cluster labels (loop c is cluster c, UAV ``scen.uav_ids()[c]``), None when a loop
    holds fewer than ``lo`` or more than ``hi`` sites."""
    if any(not (lo <= len(r) <= hi) for r in shares.routes):
        return None
    index = {nid: k for k, nid in enumerate(scen.node_ids)}
    labels = np.empty(len(index), dtype=np.int64)
    for c, r in enumerate(shares.routes):
        for nid in r:
            labels[index[nid]] = c
    return labels
