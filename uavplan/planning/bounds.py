"""Lower bounds on the fleet size and on one UAV's loop (docs/MODEL.md §11). Pure: no I/O, deterministic.

Premises (docs/MODEL.md §2). A UAV flies loops pad → sites → pad of ``K`` steps, so one loop visits at most
``K − 2`` sites, and each loop is followed by a battery swap of ``Δ = scen.swap_total_s`` seconds at its pad.
Site ``i`` is feasible when every gap between two consecutive visits is at most ``T'_i = T_i − min_slack_s``.
No leg is flown faster than ``v_max = speed_mps + wind_mps``: the model times a leg of length ``d`` at
``c ≥ d / v_max`` and adds only non-negative take-off, landing, dwell and swap times. Under ``timing = "paper"``
that holds exactly; the copter models add turn overheads that are positive except for a measured
corner-cutting gain of at most 0.2 s at some waypoints (docs/TIMING.md), which the bounds ignore. Distances are
straight lines on the base plane, so they obey the triangle inequality.

**Capacity.** Every site belongs to one UAV's share and a share is flown in one loop of ``K − 2`` interior
steps, so ``M ≥ ⌈n / (K − 2)⌉``.

**Visit rate.** Over a long horizon ``H``, site ``i`` is visited at least ``H / T'_i − 1`` times. Each visit is
reached by a leg from another site or from a pad, so at least ``nn_i`` long: the distance from ``i`` to its
nearest other site or nearest possible pad (the base ``(0, 0)`` under ``timing = "paper"``; the ``[base] pads``
when given; the default ring's radii otherwise). Distinct visits have distinct incoming legs, so the fleet
flies at least ``Σ_i (H / T'_i − 1) nn_i / v_max`` seconds. Each loop holds at most ``K − 2`` visits and is
followed by a swap, so the fleet also spends at least ``Δ (Σ_i (H / T'_i − 1) / (K − 2) − M)`` seconds in
swaps. Both fit in ``M H`` seconds of UAV time; dividing by ``H`` and letting ``H → ∞``:
``M ≥ L = Σ_i (1 / T'_i) (nn_i / v_max + Δ / (K − 2))``, and ``M ≥ ⌈L − 10⁻⁹⌉``.

**Window.** Take a deadline ``τ`` (one of the ``T'_i``) and ``S_τ = {i : T'_i ≤ τ}``. Every closed window of
length ``τ`` holds a visit of every site of ``S_τ``. In that window each UAV flies at most ``v_max τ`` metres,
and the part of its flight from its first to its last visit of ``S_τ`` is at least as long as the straight
lines between the sites in the order it visits them (triangle inequality): a path through those sites. The
``M`` UAVs' paths together join every site of ``S_τ`` in at most ``M`` connected parts, so their total length
is at least the shortest spanning forest of ``S_τ`` with ``M`` components, which (by Kruskal's algorithm) is
the minimum spanning tree ``MST(S_τ)`` less its ``M − 1`` longest edges. So ``M`` UAVs need
``M v_max τ ≥ MST(S_τ) − (M − 1 longest edges)``; the bound is the least such ``M``, maximised over ``τ``.

**One loop.** A loop covering a UAV's sites from its pad is a closed walk through them, at least as long as
the shortest tour visiting each once (shortcutting repeats never lengthens a Euclidean walk), which is at
least the Held–Karp 1-tree bound ``max_π [1-tree(c_ij + π_i + π_j) − 2 Σ π_i]`` (any ``π`` gives a valid bound;
subgradient ascent finds a good one). Its flight time is at least that length over ``v_max``.
``loop_bounds`` also finds a good tour (PyVRP, then 2-opt on the real distances) and times it by the model.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass
from typing import Any, Sequence

import numpy as np

from uavplan.model.evaluate import RouteProblem, evaluate_path
from uavplan.model.scenario import DEFAULT_PAD_RADIUS_M, MAX_PAD_DISTANCE_M, Scenario, default_pad_ring

ROUND_TOL = 1e-9  # subtracted before a ceiling, so that float rounding never raises a bound
OPTIMAL_RTOL = 1e-6  # a tour within this share of its Held–Karp bound is proved optimal
ENUMERATE_MAX = 3  # shares of up to this many sites are solved by enumerating every tour
PYVRP_ITERATIONS = 500
HK_ITERATIONS = 300
PAD_SPACING_M = 10.0  # the default ring's neighbour spacing (uavplan.model.scenario.default_pad_ring)


def v_max(scen: Scenario) -> float:
    """The highest ground speed any leg is flown at: cruise speed plus the design wind (and RTL's speed, if faster);
    with a roster, the fastest UAV's that any plan may fly."""
    if scen.multi and scen.view_of is None:
        return max(v_max(v) for v in _roster_views(scen))
    speed = float(scen.fleet.speed_mps)
    if getattr(scen.timing, "return_mode", None) == "rtl":
        speed = max(speed, float(getattr(scen.timing, "rtl_speed_mps", speed)))
    return speed + float(scen.fleet.wind_mps)


def _fmt_m(x: float) -> str:
    return f"{x:,.0f}".replace(",", " ")


def _fmt_s(x: float) -> str:
    return f"{x:g}" if abs(x - round(x)) < 1e-9 else f"{x:.1f}"


# --------------------------------------------------------------------------- minimum spanning trees


def mst_edges(xy: np.ndarray) -> np.ndarray:
    """The edge lengths of a Euclidean minimum spanning tree of the points ``xy`` (s, 2), in the order Prim's
    algorithm adds them from point 0 (s − 1 of them). O(s²) time, O(s) memory."""
    pts = np.asarray(xy, dtype=float)
    s = len(pts)
    if s <= 1:
        return np.zeros(0)
    in_tree = np.zeros(s, dtype=bool)
    in_tree[0] = True
    best = np.hypot(*(pts - pts[0]).T)
    best[0] = np.inf
    out = np.empty(s - 1)
    for k in range(s - 1):
        j = int(np.argmin(best))
        out[k] = best[j]
        in_tree[j] = True
        best[j] = np.inf
        d = np.hypot(*(pts - pts[j]).T)
        np.minimum(best, np.where(in_tree, np.inf, d), out=best)
    return out


def forest_m(edges: np.ndarray, parts: int) -> float:
    """The shortest spanning forest with ``parts`` components: the MST less its ``parts − 1`` longest edges."""
    e = np.sort(np.asarray(edges, dtype=float))[::-1]
    return float(e[max(parts - 1, 0) :].sum())


def window_uavs(edges: np.ndarray, reach_m: float) -> int:
    """The least ``M`` with ``M · reach_m ≥ forest(M)`` (``reach_m`` = v_max τ), for the MST ``edges`` of S_τ."""
    e = np.sort(np.asarray(edges, dtype=float))[::-1]
    total = float(e.sum())
    tail = total - np.concatenate(([0.0], np.cumsum(e)))  # tail[M − 1] = forest with M parts, M = 1 … s
    for m_minus_1, need in enumerate(tail):
        if (m_minus_1 + 1) * reach_m >= need - ROUND_TOL * max(1.0, total):
            return m_minus_1 + 1
    return len(tail)  # not reached: the last forest is empty


# --------------------------------------------------------------------------- the fleet


def _roster_views(scen: Scenario) -> list[Scenario]:
    """Every UAV any plan of a roster scenario may fly, as its view: the [[uavs]] listed, else one of the [fleet]'s
    kind at each base."""
    if scen.pool is not None:
        crew = scen.with_crew(scen.pool)
        return [crew.for_uav(s.id) for s in scen.pool]
    from uavplan.model.roster import UavSpec

    return [scen.with_crew((UavSpec(id=1, base=b.id),)).for_uav(1) for b in scen.all_bases]


def _pad_distance(scen: Scenario, xy: np.ndarray) -> np.ndarray:
    """(n,) a lower bound on the distance from each site to the pad of any UAV of any plan of this scenario."""
    if scen.multi:  # the nearest base, less the farthest a pad may lie from it
        out = np.full(len(xy), np.inf)
        for b in scen.all_bases:
            bx, by = scen.base_xy(b)
            ring = max(2, b.max_uavs or len(xy))
            reach = max(MAX_PAD_DISTANCE_M, PAD_SPACING_M / (2.0 * math.sin(math.pi / ring)))
            if b.pads is not None:
                reach = max(float(np.hypot(*p)) for p in b.pads)
            out = np.minimum(out, np.maximum(0.0, np.hypot(xy[:, 0] - bx, xy[:, 1] - by) - reach))
        return out
    if scen.base.pads is not None:  # a plan of M UAVs flies from the first M of them
        pads = np.asarray(scen.base.pads, dtype=float)
        return np.min(np.hypot(xy[:, None, 0] - pads[None, :, 0], xy[:, None, 1] - pads[None, :, 1]), axis=1)
    r = np.hypot(xy[:, 0], xy[:, 1])
    if scen.fleet.paper:  # one point: the base
        return r
    if scen.fleet.layout_uavs is not None:  # one fixed ring (or the base for a layout of one)
        pads = np.vstack([np.zeros((1, 2)), np.asarray(default_pad_ring(scen.fleet.layout_uavs), dtype=float)])
        return np.min(np.hypot(xy[:, None, 0] - pads[None, :, 0], xy[:, None, 1] - pads[None, :, 1]), axis=1)
    # The default ring of a plan of M UAVs (2 ≤ M ≤ n) has radius r(M), non-decreasing in M; one UAV flies from
    # the base. A point on a circle of radius ρ is at least |r − ρ| from a site at radius r.
    n = len(xy)
    ms = np.arange(2, max(n, 2) + 1)
    radii = np.maximum(DEFAULT_PAD_RADIUS_M, PAD_SPACING_M / (2.0 * np.sin(np.pi / ms)))
    k = np.clip(np.searchsorted(radii, r), 1, len(radii) - 1) if len(radii) > 1 else np.zeros(n, dtype=int)
    near = np.minimum(np.abs(r - radii[k]), np.abs(r - radii[np.maximum(k - 1, 0)]))
    return np.minimum(r, near)


def _nearest_other(xy: np.ndarray, chunk: int = 512) -> np.ndarray:
    """(n,) the distance from each point to its nearest other point (+inf for a lone point)."""
    n = len(xy)
    out = np.full(n, np.inf)
    for a in range(0, n, chunk):
        d = np.hypot(xy[a : a + chunk, None, 0] - xy[None, :, 0], xy[a : a + chunk, None, 1] - xy[None, :, 1])
        d[np.arange(len(d)), np.arange(a, a + len(d))] = np.inf
        out[a : a + chunk] = d.min(axis=1)
    return out


@dataclass(frozen=True)
class FleetBound:
    """Lower bounds on the number of UAVs any feasible plan of a scenario needs (docs/MODEL.md §11)."""

    min_uavs: int  # the largest of the three
    argument: str  # "capacity", "window" or "visit-rate": the one that gives min_uavs
    text: str  # one line for a user
    capacity: int
    visit_rate: int
    window: int
    sites: int
    steps: int  # K
    per_uav: int  # K − 2
    v_max_mps: float
    swap_s: float
    visit_rate_load: float  # L, the UAVs' worth of time the visits need (visit_rate = ⌈L − 1e-9⌉)
    window_deadline_s: float  # τ of the window bound (0 when no window needs more than one UAV)
    window_sites: int  # |S_τ|
    window_reach_m: float  # v_max τ, how far one UAV flies in the window
    window_forest_m: float  # the shortest spanning forest of S_τ in window − 1 parts (what window − 1 UAVs cannot fly)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def fleet_lower_bound(scen: Scenario) -> FleetBound:
    """Three lower bounds on the fleet size (capacity, visit rate, window) and their max, with a line saying why."""
    ids = scen.node_ids
    n = len(ids)
    K = int(scen.fleet.steps)
    per = K - 2
    if n < 1 or per < 1:
        raise ValueError(f"fleet bound: needs at least one site and steps >= 3 (got {n} sites, steps = {K})")
    v = v_max(scen)
    swap = min(float(w.swap_total_s) for w in _roster_views(scen)) if scen.multi else float(scen.swap_total_s)
    xy = scen.positions_xy(ids)[1:]
    deadline = scen.periods(ids) - float(scen.planner.min_slack_s)
    if not np.all(deadline > 0):
        raise ValueError("fleet bound: a site's period is not longer than [planner] min_slack_s")

    capacity = math.ceil(n / per)

    nn = np.minimum(_nearest_other(xy), _pad_distance(scen, xy))
    load = float(np.sum((nn / v + swap / per) / deadline))
    visit_rate = max(1, math.ceil(load - ROUND_TOL))

    window, tau_best, s_best, forest_best = 1, 0.0, 0, 0.0
    for tau in np.unique(deadline):
        members = deadline <= tau
        edges = mst_edges(xy[members])
        need = window_uavs(edges, v * float(tau))
        if need > window:
            window, tau_best, s_best = need, float(tau), int(members.sum())
            forest_best = forest_m(edges, need - 1)

    ranked = [("capacity", capacity), ("window", window), ("visit-rate", visit_rate)]
    argument, min_uavs = max(ranked, key=lambda kv: kv[1])  # max keeps the first of equals: the tie order
    reach = v * tau_best
    why = {
        "capacity": f"capacity: {n} sites, at most {per} per UAV with steps = {K}",
        "visit-rate": (
            f"visit rate: keeping every site within its period takes {load:.2f} UAVs' worth of time, flying to each "
            f"visit from its nearest site or pad at {v:g} m/s and one {swap:g} s swap per {per} visits"
        ),
        "window": (
            f"window bound: the {s_best} sites due within {_fmt_s(tau_best)} s are all visited in any {_fmt_s(tau_best)} s; "
            + (
                f"one UAV flies at most {_fmt_m(reach)} m in it, less than the {_fmt_m(forest_best)} m of the shortest "
                "spanning tree joining them"
                if min_uavs == 2
                else f"{min_uavs - 1} UAVs fly at most {min_uavs - 1} × {_fmt_m(reach)} m in it, less than the "
                f"{_fmt_m(forest_best)} m of the shortest spanning forest in {min_uavs - 1} parts joining them"
            )
        ),
    }[argument]
    if min_uavs <= 1:
        text = f"one UAV may be enough: no bound rules it out ({why})"
    else:
        text = f"no plan with fewer than {min_uavs} UAVs exists ({why})"
    return FleetBound(
        min_uavs=min_uavs,
        argument=argument,
        text=text,
        capacity=capacity,
        visit_rate=visit_rate,
        window=window,
        sites=n,
        steps=K,
        per_uav=per,
        v_max_mps=v,
        swap_s=swap,
        visit_rate_load=load,
        window_deadline_s=tau_best,
        window_sites=s_best,
        window_reach_m=reach,
        window_forest_m=forest_best,
    )


# --------------------------------------------------------------------------- one loop


def _distances(xy: np.ndarray) -> np.ndarray:
    return np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])


def tour_length(dist: np.ndarray, tour: Sequence[int]) -> float:
    """The length of the closed tour 0, tour…, 0 (local indices, 0 the pad)."""
    t = np.concatenate(([0], np.asarray(tour, dtype=np.int64), [0]))
    return float(dist[t[:-1], t[1:]].sum())


def two_opt(dist: np.ndarray, tour: Sequence[int], tol: float = 1e-9) -> list[int]:
    """Best-improvement 2-opt on the closed tour 0, tour…, 0 until no exchange shortens it by more than ``tol``."""
    t = np.concatenate(([0], np.asarray(tour, dtype=np.int64), [0]))
    n = len(t) - 1  # edges (t[k], t[k+1]), k = 0 … n−1
    if n < 4:
        return [int(x) for x in t[1:-1]]
    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))  # those two edges are neighbours round the cycle
    i, j = i[keep], j[keep]
    while True:
        a, b, c, d = t[i], t[i + 1], t[j], t[j + 1]
        delta = dist[a, c] + dist[b, d] - dist[a, b] - dist[c, d]
        k = int(np.argmin(delta))
        if not delta[k] < -tol:
            break
        t[i[k] + 1 : j[k] + 1] = t[i[k] + 1 : j[k] + 1][::-1]
    return [int(x) for x in t[1:-1]]


def _pyvrp_tour(dist: np.ndarray, xy: np.ndarray, seed: int, iterations: int) -> list[int]:
    try:
        from pyvrp import Model
        from pyvrp.stop import MaxIterations
    except ImportError as e:  # not one of uavplan's dependencies (pyproject.toml): only shares of 4 sites or more need it
        raise RuntimeError(f"loop bound: a share of {len(xy) - 1} sites needs PyVRP (pip install pyvrp==0.14.1)") from e

    n = len(xy)
    model = Model()
    model.add_vehicle_type(num_available=1)
    locs = [model.add_location(float(x), float(y)) for x, y in xy]
    model.add_depot(locs[0])
    for loc in locs[1:]:
        model.add_client(loc)
    cm = np.ceil(dist * 100.0).astype(np.int64)
    for a in range(n):
        for b in range(n):
            if a != b:
                model.add_edge(locs[a], locs[b], distance=int(cm[a, b]))
    result = model.solve(MaxIterations(iterations), seed=seed, display=False)
    routes = result.best.routes()
    if len(routes) != 1:
        raise RuntimeError(f"loop bound: PyVRP returned {len(routes)} routes for one vehicle")
    # ScheduledActivity.idx of a client is its 0-based client index: location idx + 1.
    tour = [int(act.idx) + 1 for act in routes[0].schedule() if act.is_client()]
    if sorted(tour) != list(range(1, n)):
        raise RuntimeError("loop bound: PyVRP's route does not visit every site once")
    return tour


def _one_tree(cost: np.ndarray) -> tuple[float, np.ndarray]:
    """A minimum 1-tree of the complete graph ``cost`` (N ≥ 3): an MST of nodes 1 … N−1 plus node 0's two
    cheapest edges. Returns its cost and every node's degree."""
    N = len(cost)
    deg = np.zeros(N, dtype=np.int64)
    in_tree = np.zeros(N, dtype=bool)
    in_tree[0] = True  # node 0 is outside the MST: mark it so it is never picked
    in_tree[1] = True
    best = cost[1].copy()
    parent = np.ones(N, dtype=np.int64)
    best[in_tree] = np.inf
    total = 0.0
    for _ in range(N - 2):
        j = int(np.argmin(best))
        total += float(best[j])
        deg[j] += 1
        deg[parent[j]] += 1
        in_tree[j] = True
        best[j] = np.inf
        row = cost[j]
        better = (~in_tree) & (row < best)
        best[better] = row[better]
        parent[better] = j
    two = np.argpartition(cost[0, 1:], 1)[:2] + 1
    total += float(cost[0, two].sum())
    deg[0] = 2
    deg[two] += 1
    return total, deg


def held_karp_bound(dist: np.ndarray, upper: float, iterations: int = HK_ITERATIONS) -> float:
    """The Held–Karp 1-tree lower bound on the shortest tour of ``dist`` (N ≥ 3 nodes), by subgradient ascent on
    node penalties (Held & Karp 1971; step (upper − L) / |g|² scaled by λ, halved after 10 steps without a new
    best). Every iterate is a valid bound; the best is returned. Deterministic."""
    N = len(dist)
    pi = np.zeros(N)
    best = -np.inf
    lam, stale = 2.0, 0
    for _ in range(iterations):
        cost = dist + pi[:, None] + pi[None, :]
        np.fill_diagonal(cost, np.inf)
        tree, deg = _one_tree(cost)
        value = tree - 2.0 * float(pi.sum())
        if value > best + 1e-12 * max(1.0, abs(best) if math.isfinite(best) else 1.0):
            best, stale = value, 0
        else:
            stale += 1
            if stale >= 10:
                lam, stale = lam / 2.0, 0
        g = (deg - 2).astype(float)
        norm = float(g @ g)
        if norm == 0.0:  # the 1-tree is a tour: the bound is the optimum
            break
        if upper - value <= 1e-9 * upper or lam < 1e-8:  # proved optimal, or the steps have died out
            break
        pi = pi + lam * (upper - value) / norm * g
    return best


@dataclass(frozen=True)
class LoopBound:
    """One UAV's share flown as one tour from its pad: the best tour found and a certified lower bound."""

    node_ids: tuple[int, ...]
    uav_id: int | None
    tour_route: tuple[int, ...]  # node ids in flying order, each once (the pad at both ends implied)
    tour_m: float  # its length on the plane
    tour_s: float  # its flight time by the scenario's timing model (turns, climbs, wind included)
    hk_m: float  # Held–Karp lower bound on any tour's length (the optimum itself when enumerated)
    lower_s: float  # hk_m / v_max: no loop over these sites flies in less
    v_max_mps: float
    gap: float  # (tour_m − hk_m) / hk_m
    optimal: bool  # tour_m − hk_m ≤ 1e-6 · tour_m: the tour is proved shortest
    method: str  # "enumerated" or "pyvrp+2opt"

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["node_ids"], d["tour_route"] = list(self.node_ids), list(self.tour_route)
        return d


def loop_bounds(
    scen: Scenario,
    node_ids: Sequence[int],
    uav_id: int | None = None,
    seed: int = 0,
    iterations: int = PYVRP_ITERATIONS,
    hk_iterations: int = HK_ITERATIONS,
) -> LoopBound:
    """The shortest single-visit tour found over ``node_ids`` from UAV ``uav_id``'s pad (row 0 of
    ``scen.positions_xy(ids, uav_id=uav_id)``), its model flight time, and a Held–Karp lower bound on any loop."""
    ids = tuple(int(i) for i in node_ids)
    m = len(ids)
    if m < 1:
        raise ValueError("loop bound: needs at least one site")
    if len(set(ids)) != m:
        raise ValueError("loop bound: a site is named twice")
    xy = scen.positions_xy(ids, uav_id=uav_id)
    dist = _distances(xy)
    if m <= ENUMERATE_MAX:
        perms = [list(p) for p in itertools.permutations(range(1, m + 1)) if m < 2 or p[0] < p[-1]]
        lengths = [tour_length(dist, p) for p in perms]
        tour = perms[int(np.argmin(lengths))]
        method = "enumerated"
    else:
        tour = two_opt(dist, _pyvrp_tour(dist, xy, seed, iterations))
        method = "pyvrp+2opt"
    length = tour_length(dist, tour)
    problem = RouteProblem.from_scenario(scen, ids, steps=m + 2, uav_id=uav_id)
    # Length is the same both ways round; the model's time may not be (wind, turns): fly the faster way.
    timed = []
    for t in (tour, tour[::-1]):
        route = [ids[j - 1] for j in t]
        timed.append((evaluate_path(problem, problem.path_from_route(route)).flight_time_s, route))
    tour_s, route = min(timed, key=lambda x: x[0])
    if method == "enumerated":
        hk = length
    else:
        hk = min(held_karp_bound(dist, length, hk_iterations), length)  # float rounding never lifts it above
    v = v_max(scen.for_uav(uav_id))
    return LoopBound(
        node_ids=ids,
        uav_id=uav_id,
        tour_route=tuple(route),
        tour_m=length,
        tour_s=float(tour_s),
        hk_m=float(hk),
        lower_s=float(hk) / v,
        v_max_mps=v,
        gap=(length - hk) / hk if hk > 0 else 0.0,
        optimal=bool(length - hk <= OPTIMAL_RTOL * length),
        method=method,
    )


def with_bounds(plan, scen: Scenario, seed: int | None = None):
    """``plan`` with its lower bounds (plan.json "bounds" and each UAV's "loop_lower_s", "loop_tsp_s"): the
    fleet's (``fleet_lower_bound`` for the plan's K) and, per UAV, the best single tour over its sites and the
    Held–Karp bound under it, from the UAV's pad. ``seed`` defaults to the plan's. Pure: a new Plan."""
    from dataclasses import replace

    try:
        fleet = fleet_lower_bound(scen.replace(fleet=replace(scen.fleet, steps=plan.steps)))
    except ValueError:  # a period within min_slack_s: no bound to give (the plan's failures say why)
        return plan
    loops = {}
    for u in plan.uavs:
        lb = loop_bounds(scen, u.nodes, uav_id=u.id, seed=plan.seed if seed is None else seed)
        loops[u.id] = {"loop_lower_s": lb.lower_s, "loop_tsp_s": lb.tour_s}
    n = len(plan.uavs)
    bounds = {
        "min_uavs": fleet.min_uavs,
        "argument": fleet.argument,
        "text": fleet.text,
        "optimal_fleet": bool(plan.feasible and n == fleet.min_uavs),
        "fleet": fleet.as_dict(),
    }
    return replace(plan, bounds=bounds, loop_bounds=loops)


def fleet_verdict(plan) -> str | None:
    """One line on the plan's fleet against its lower bound ("… optimal: equals the lower bound"), or None."""
    b = plan.bounds
    if not b:
        return None
    n = len(plan.uavs)
    if plan.feasible and n == b["min_uavs"]:
        return f"{n} UAV(s): optimal, it equals the lower bound ({b['text'].split('(', 1)[-1].rstrip(')')})"
    return f"{n} UAV(s); {b['text']}"
