"""The model's equations (docs/MODEL.md §2–5): one path, or a whole population at once.

A ``RouteProblem`` is one UAV's share: its nodes (local indices 1..m, 0 is the base), their
periods, K, the fleet's speed and swap time, the planner weights and a bound timing model.
Paths are integer arrays of local indices with the base at both ends.

``evaluate_population`` is the vectorised form the planners call (arrays of shape (P, K)); it
has no Python loop over individuals. ``evaluate_path`` is an independent scalar form written
straight from docs/MODEL.md, used as the reference in tests and for reporting one path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence, cast

import numpy as np

from uavplan import kernels
from uavplan.errors import RouteError
from uavplan.model.timing import BoundTiming

# Paths whose difficulty is +inf rank after every finite one (docs/MODEL.md §3 fix): their search cost is
# offset by this much, and ordered among themselves by flight time and overdue penalty.
INFEASIBLE_OFFSET = 1e12
# Revisit gaps may exceed their period by float rounding only.
TIME_TOL_S = 1e-9


@dataclass(frozen=True, eq=False)
class RouteProblem:
    """One UAV's planning problem (docs/MODEL.md §2). ``node_ids[j-1]`` is local index j."""

    node_ids: tuple[int, ...]
    pos_xy: np.ndarray  # (m+1, 2), row 0 = where the UAV takes off and lands (its pad; the base at (0, 0) without one)
    period_s: np.ndarray  # (m,)
    steps: int  # K
    speed_mps: float
    swap_s: float
    timing: BoundTiming
    beta: float = 0.007
    gamma1: float = 0.001
    gamma2: float = 1000.0
    endurance_s: float | None = None
    objective: str = "full"  # "full" = C + γ1 S + γ2 W; "flight-time" = γ1 S + γ2 W
    margin_s: float = 0.0  # [planner] min_slack_s: every revisit must leave this much of its period
    t_is0: np.ndarray = field(init=False)
    deadline_s: np.ndarray = field(init=False)  # period_s − margin_s: what feasibility and W check

    def __post_init__(self) -> None:
        m = len(self.node_ids)
        if m < 1:
            raise ValueError("route problem: needs at least one node")
        if self.steps < m + 2:
            raise ValueError(f"route problem: steps = {self.steps} is too small for {m} nodes (needs >= {m + 2})")
        if self.objective not in ("full", "flight-time"):
            raise ValueError(f"route problem: objective must be 'full' or 'flight-time', got {self.objective!r}")
        if not (math.isfinite(self.margin_s) and self.margin_s >= 0):
            raise ValueError(f"route problem: margin_s must be a finite number >= 0, got {self.margin_s}")
        object.__setattr__(self, "t_is0", np.asarray(self.timing.base_to_node_s(), dtype=float))
        period = np.asarray(self.period_s, dtype=float)
        object.__setattr__(self, "deadline_s", period - self.margin_s if self.margin_s else period)

    @property
    def m(self) -> int:
        return len(self.node_ids)

    @classmethod
    def from_scenario(
        cls,
        scen,
        node_ids: Sequence[int] | None = None,
        steps: int | None = None,
        objective: str | None = None,
        uav_id: int | None = None,
    ) -> "RouteProblem":
        """The problem of one UAV flying ``node_ids`` (default: all nodes) of a ``Scenario``.

        ``uav_id`` (1-based) times the flight from that UAV's pad (row 0 of ``pos_xy`` is the pad,
        docs/MODEL.md §1) at its cruise altitude (``altitude_m + (n - 1) * altitude_step_m``); without
        it, from the base at the fleet's ``altitude_m``.
        """
        ids = tuple(scen.node_ids if node_ids is None else node_ids)
        scen = scen.for_uav(uav_id)  # a roster's UAV: its own speed, endurance, timing and base's swap (issue 27)
        pos = scen.positions_xy(ids, uav_id=uav_id)
        fl, pl = scen.fleet, scen.planner
        return cls(
            node_ids=ids,
            pos_xy=pos,
            period_s=scen.periods(ids),
            steps=fl.steps if steps is None else steps,
            speed_mps=fl.speed_mps,
            swap_s=scen.swap_total_s,
            timing=scen.bind_timing(ids, uav_id=uav_id),
            beta=pl.beta,
            gamma1=pl.gamma1,
            gamma2=pl.gamma2,
            endurance_s=fl.endurance_s,
            objective=pl.objective if objective is None else objective,
            margin_s=pl.min_slack_s,
        )

    # ---- conversions between node ids (what users see) and local indices (what solvers use)

    def path_from_route(self, route_ids: Sequence[int]) -> np.ndarray:
        """Local-index path (base at both ends) for a route of node ids (the interior steps)."""
        index = {nid: j for j, nid in enumerate(self.node_ids, start=1)}
        out = [0]
        for k, nid in enumerate(route_ids, start=1):
            if nid not in index:
                raise RouteError(f"route step {k}: node {nid} is not one of this UAV's nodes ({_fmt_ids(self.node_ids)})")
            out.append(index[nid])
        out.append(0)
        return np.asarray(out, dtype=np.int64)

    def route_from_path(self, path: Sequence[int]) -> list[int]:
        """Node ids of a path's interior steps."""
        return [self.node_ids[int(j) - 1] for j in list(path)[1:-1]]


def _fmt_ids(ids) -> str:
    ids = list(ids)
    return ", ".join(map(str, ids[:12])) + (" …" if len(ids) > 12 else "")


def check_path(problem: RouteProblem, path: Sequence[int] | np.ndarray) -> None:
    """Raise ``RouteError`` unless ``path`` is valid (docs/MODEL.md §2), naming the first broken rule."""
    p = [int(v) for v in path]
    K, m = problem.steps, problem.m
    if len(p) != K:
        raise RouteError(f"route has {len(p) - 2} interior steps, expected {K - 2} (steps = {K})")
    if p[0] != 0 or p[-1] != 0:
        raise RouteError("route must start and end at the base")
    for k in range(1, K - 1):
        if not 1 <= p[k] <= m:
            raise RouteError(f"route step {k}: the base (or an unknown node) cannot stand in the interior")
        if p[k] == p[k - 1]:
            raise RouteError(f"route steps {k - 1} and {k}: node {problem.node_ids[p[k] - 1]} twice in a row")
    missing = sorted(set(range(1, m + 1)) - set(p[1:-1]))
    if missing:
        raise RouteError(f"route does not visit node(s) {_fmt_ids(problem.node_ids[j - 1] for j in missing)}")


def is_valid_population(problem: RouteProblem, paths: np.ndarray) -> np.ndarray:
    """(P,) bool: which rows are valid paths (vectorised ``check_path``)."""
    paths = np.asarray(paths)
    m = problem.m
    ok = (paths.shape[1] == problem.steps) & (paths[:, 0] == 0) & (paths[:, -1] == 0)
    interior = paths[:, 1:-1]
    ok &= ((interior >= 1) & (interior <= m)).all(axis=1)
    ok &= (paths[:, 1:] != paths[:, :-1]).all(axis=1)
    counts = np.zeros((paths.shape[0], m + 1), dtype=np.int64)
    np.add.at(counts, (np.arange(paths.shape[0])[:, None], np.clip(interior, 0, m)), 1)
    ok &= (counts[:, 1:] > 0).all(axis=1)
    return ok


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class PathEval:
    """Every figure of one path (docs/MODEL.md §2–5); per-node arrays are indexed like ``node_ids``."""

    path: tuple[int, ...]  # local indices, base at both ends
    flight_time_s: float  # S
    loop_period_s: float  # S + Δ
    max_revisit_s: tuple[float, ...]  # R_i
    f_k_s: tuple[float, ...]  # f_K,i = S − τ_m
    waiting_factors: tuple[float, ...]  # V_i
    mean_waiting_factor: float
    variance_waiting_factor: float  # population variance
    difficulty: float  # C (+inf when V̄ + βσ² <= 0)
    overdue_penalty: float  # W
    objective: float  # J (per the problem's objective)
    feasible: bool


@dataclass(frozen=True)
class PopulationEval:
    """The same figures for a population, as arrays with a leading (P,) axis."""

    flight_time_s: np.ndarray  # (P,)
    max_revisit_s: np.ndarray  # (P, m)
    f_k_s: np.ndarray  # (P, m)
    waiting_factors: np.ndarray  # (P, m)
    mean_waiting_factor: np.ndarray
    variance_waiting_factor: np.ndarray
    difficulty: np.ndarray
    overdue_penalty: np.ndarray
    objective: np.ndarray
    feasible: np.ndarray
    cost: np.ndarray  # what searches minimise: objective, with +inf C ranked last, endurance enforced


# --------------------------------------------------------------------------- scalar form


def evaluate_path(problem: RouteProblem, path: Sequence[int] | np.ndarray, check: bool = True) -> PathEval:
    """docs/MODEL.md §2–5 for one path, written step by step (the reference the vectorised form must match)."""
    if check:
        check_path(problem, path)
    p = [int(v) for v in path]
    K, m = len(p), problem.m
    dt = [float(v) for v in problem.timing.step_times(np.asarray([p], dtype=np.int64))[0]]
    t = [0.0]
    for d in dt:
        t.append(t[-1] + d)
    S = t[-1]
    P = S + problem.swap_s
    visits: dict[int, list[float]] = {j: [] for j in range(1, m + 1)}
    for k in range(1, K - 1):
        visits[p[k]].append(t[k])
    R, fK, V = [], [], []
    for j in range(1, m + 1):
        tau = visits[j]
        gaps = [tau[i + 1] - tau[i] for i in range(len(tau) - 1)] + [tau[0] + P - tau[-1]]
        R.append(max(gaps))
        fK.append(S - tau[-1])
        T_is0 = float(problem.period_s[j - 1]) - fK[-1] - problem.swap_s
        V.append(T_is0 / float(problem.t_is0[j - 1]))
    vbar = sum(V) / m
    var = sum((v - vbar) ** 2 for v in V) / m
    denom = vbar + problem.beta * var
    C = m / denom if denom > 0 else math.inf

    # W (docs/MODEL.md §4): two cycles, waiting times grow, the overdue is summed, then the visit resets.
    durations = dt + [problem.swap_s] + dt
    seq = p + p
    wait = [0.0] * (m + 1)
    W = 0.0
    for k in range(1, len(seq)):
        for j in range(1, m + 1):
            wait[j] += durations[k - 1]
        W += sum(max(0.0, wait[j] - float(problem.deadline_s[j - 1])) for j in range(1, m + 1))
        if seq[k] != 0:
            wait[seq[k]] = 0.0

    J = (C if problem.objective == "full" else 0.0) + problem.gamma1 * S + problem.gamma2 * W
    feasible = all(R[j] <= problem.deadline_s[j] + TIME_TOL_S for j in range(m))
    if problem.endurance_s is not None:
        feasible = feasible and S <= problem.endurance_s + TIME_TOL_S
    return PathEval(
        path=tuple(p),
        flight_time_s=S,
        loop_period_s=P,
        max_revisit_s=tuple(R),
        f_k_s=tuple(fK),
        waiting_factors=tuple(V),
        mean_waiting_factor=vbar,
        variance_waiting_factor=var,
        difficulty=C,
        overdue_penalty=W,
        objective=J,
        feasible=bool(feasible),
    )


# --------------------------------------------------------------------------- vectorised form


@dataclass(frozen=True)
class _Core:
    """Everything of ``evaluate_population`` but W (which only late rows need)."""

    dt: np.ndarray
    S: np.ndarray
    R: np.ndarray
    fK: np.ndarray
    V: np.ndarray
    vbar: np.ndarray
    var: np.ndarray
    C: np.ndarray
    late: np.ndarray


def _core(problem: RouteProblem, paths: np.ndarray) -> _Core:
    Pn, K = paths.shape
    m = problem.m
    L = K - 2
    dt = problem.timing.step_times(paths)  # (P, K-1)
    t = np.zeros((Pn, K))
    np.cumsum(dt, axis=1, out=t[:, 1:])
    S = t[:, -1]
    loop = S + problem.swap_s

    # Group the interior visits by node, in time order: sorting the keys node * 2^b + step (all
    # distinct, 2^b > L) orders by node and, within a node, by step, i.e. by time.
    b = max(1, (L - 1).bit_length())
    # int32 keys sort about twice as fast as int64 (a node index this large is not a UAV's share).
    key: np.ndarray = paths[:, 1:-1].astype(np.int32 if (m + 1) << b < 2**31 else np.int64)
    key <<= b
    key |= np.arange(L, dtype=key.dtype)
    key.sort(axis=1)
    sl = key >> b
    # Flat positions into t (P, K) of the sorted visits: step = (key & (2^b - 1)) + 1.
    key &= (1 << b) - 1
    st_flat = t.ravel()[key + np.arange(1, K * Pn + 1, K)[:, None]].ravel()
    first = np.ones((Pn, L), dtype=bool)
    np.not_equal(sl[:, 1:], sl[:, :-1], out=first[:, 1:])
    # Each row of a valid path has exactly m groups, so group g of row r is the (r*m + g)-th.
    first_flat = np.flatnonzero(first)
    last_flat = np.empty_like(first_flat)
    last_flat[:-1] = first_flat[1:] - 1
    last_flat[-1:] = Pn * L - 1
    gap_flat = np.empty(Pn * L)
    np.subtract(st_flat[1:], st_flat[:-1], out=gap_flat[1:])
    # Wrap-around gap τ_1 + P − τ_m sits at each group's first element.
    tau_m = st_flat[last_flat].reshape(Pn, m)
    wrap = st_flat[first_flat].reshape(Pn, m)
    wrap += loop[:, None]
    wrap -= tau_m
    gap_flat[first_flat] = wrap.ravel()
    R = np.maximum.reduceat(gap_flat, first_flat).reshape(Pn, m)
    fK = S[:, None] - tau_m

    # V = (T − f_K − Δ) / t_is0, V̄ and σ² as np.mean computes them (sum, then / m).
    V = problem.period_s[None, :] - fK
    V -= problem.swap_s
    V /= problem.t_is0[None, :]
    vbar = np.add.reduce(V, axis=1) / m
    dev = V - vbar[:, None]
    np.square(dev, out=dev)
    var = np.add.reduce(dev, axis=1) / m
    denom = vbar + problem.beta * var
    with np.errstate(divide="ignore"):
        C = np.where(denom > 0, m / np.where(denom > 0, denom, 1.0), np.inf)
    late = cast(np.ndarray, (R > problem.deadline_s[None, :] + TIME_TOL_S).any(axis=1))
    return _Core(dt, S, R, fK, V, vbar, var, C, late)


def _compose(problem: RouteProblem, S: np.ndarray, C: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(fly, J, cost) from S, C and W, element by element (the same numbers for any subset of rows)."""
    fly = problem.gamma1 * S + problem.gamma2 * W
    J = C + fly if problem.objective == "full" else fly
    cost = np.where(np.isfinite(J), J, INFEASIBLE_OFFSET + fly)
    if problem.endurance_s is not None:
        over = np.maximum(0.0, S - problem.endurance_s)
        cost = cost + problem.gamma2 * over
    return fly, J, cost


def evaluate_population(problem: RouteProblem, paths: np.ndarray) -> PopulationEval:
    """docs/MODEL.md §2–5 for every row of ``paths`` (P, K) at once. Rows must be valid paths."""
    paths = np.asarray(paths, dtype=np.int64)
    Pn = paths.shape[0]
    c = _core(problem, paths)
    late = c.late
    W = np.zeros(Pn)
    if late.any():
        W[late] = _overdue_penalty(problem, paths[late], c.dt[late], c.R[late])
    _, J, cost = _compose(problem, c.S, c.C, W)
    feasible = ~late
    if problem.endurance_s is not None:
        feasible &= np.maximum(0.0, c.S - problem.endurance_s) <= TIME_TOL_S
    return PopulationEval(
        flight_time_s=c.S,
        max_revisit_s=c.R,
        f_k_s=c.fK,
        waiting_factors=c.V,
        mean_waiting_factor=c.vbar,
        variance_waiting_factor=c.var,
        difficulty=c.C,
        overdue_penalty=W,
        objective=J,
        feasible=feasible,
        cost=cost,
    )


@dataclass
class SearchCosts:
    """Search costs of a population, W computed lazily (for the planners' comparisons).

    ``cost`` is exact where ``exact`` and a lower bound elsewhere (late rows whose W is not yet
    computed: W is at least the sum over nodes of R − deadline, each node being that late at the
    end of its longest gap). ``resolve`` makes rows exact; an exact cost is bit for bit
    ``evaluate_population(...).cost``.
    """

    paths: np.ndarray
    cost: np.ndarray
    exact: np.ndarray
    S: np.ndarray
    C: np.ndarray
    dt: np.ndarray | None = None  # (P, K-1) the step times, kept by the compiled kernels for ``resolve``

    def resolve(self, problem: RouteProblem, rows: np.ndarray) -> None:
        """Make the given rows' costs exact (rows already exact are skipped)."""
        rows = np.asarray(rows)
        k = kernels.get(problem.m)
        if k is not None and self.dt is not None:
            if rows.dtype == bool:
                rows = np.flatnonzero(rows)
            if len(rows):
                k.resolve(
                    self.paths,
                    self.dt,
                    rows.astype(np.int64, copy=False),
                    self.cost,
                    self.exact,
                    self.S,
                    self.C,
                    *kernel_compose_args(problem),
                )
            return
        if rows.dtype == bool:
            rows = np.flatnonzero(rows & ~self.exact)
        else:
            rows = rows[~self.exact[rows]]
        if len(rows) == 0:
            return
        p = self.paths[rows]
        W = _overdue_penalty(problem, p, problem.timing.step_times(p))
        self.cost[rows] = _compose(problem, self.S[rows], self.C[rows], W)[2]
        self.exact[rows] = True

    def exact_cost(self) -> np.ndarray:
        """The costs with rows not yet exact at +inf."""
        return np.where(self.exact, self.cost, np.inf)


# W's lower bound gives up this much per late node, far above the rounding by which W's two-cycle
# walk and R's one-cycle gaps differ, so the bound never exceeds the computed W.
_LOWER_BOUND_SLACK_S = 1e-7


def _overdue_lower_bound(problem: RouteProblem, c: _Core, late: np.ndarray) -> np.ndarray:
    """A lower bound of W for the ``late`` rows: the sum over nodes of (R − deadline)⁺. W's
    two-cycle walk contains each node's longest gap and ends it on a step where the node has
    waited the whole gap. (Tighter bounds, from more steps and gaps, cost more than the exact W
    they save: the late paths that could win their group need it anyway.)"""
    return np.maximum(c.R[late] - problem.deadline_s[None, :] - _LOWER_BOUND_SLACK_S, 0.0).sum(axis=1)


def search_costs(problem: RouteProblem, paths: np.ndarray) -> SearchCosts:
    """``SearchCosts`` of ``paths`` (P, K): exact for rows that meet every period, a lower bound for the rest."""
    paths = np.asarray(paths, dtype=np.int64)
    k = kernels.get(problem.m)
    if k is not None and len(paths):
        paths = np.ascontiguousarray(paths)
        dt = np.ascontiguousarray(problem.timing.step_times(paths), dtype=float)
        cost, exact, S, C = k.search_costs(
            paths,
            dt,
            np.asarray(problem.period_s, dtype=float),
            problem.deadline_s,
            problem.t_is0,
            float(problem.swap_s),
            float(problem.beta),
            float(problem.gamma1),
            float(problem.gamma2),
            problem.objective == "full",
            _endurance(problem),
            TIME_TOL_S,
            _LOWER_BOUND_SLACK_S,
            INFEASIBLE_OFFSET,
        )
        return SearchCosts(paths, cost, exact, S, C, dt)
    c = _core(problem, paths)
    late = c.late
    lbw = np.zeros(len(paths))
    if late.any():
        lbw[late] = _overdue_lower_bound(problem, c, late)
    cost = _compose(problem, c.S, c.C, lbw)[2]
    return SearchCosts(paths, cost, ~late, c.S, c.C)


def _endurance(problem: RouteProblem) -> float:
    return float("nan") if problem.endurance_s is None else float(problem.endurance_s)


def kernel_compose_args(problem: RouteProblem) -> tuple:
    """The problem's figures ``_kernels.resolve`` takes after the arrays."""
    return (
        float(problem.swap_s),
        problem.deadline_s,
        float(problem.gamma1),
        float(problem.gamma2),
        problem.objective == "full",
        _endurance(problem),
        INFEASIBLE_OFFSET,
    )


# A node can be overdue only inside a gap longer than its deadline, and every gap of the two
# cycles W walks is one of the loop's revisit gaps (R is the longest), recomputed with other
# rounding. Nodes whose R is below the deadline by more than this margin contribute exactly 0.
_OVERDUE_MARGIN_S = 1e-6


def _overdue_penalty(problem: RouteProblem, paths: np.ndarray, dt: np.ndarray, R: np.ndarray | None = None) -> np.ndarray:
    """W of docs/MODEL.md §4 for each row: 2K steps, grow, sum the overdue, then reset the visited node.

    A node's waiting time at step k is t_k minus the time of its last reset, so its overdue is
    max(0, t_k − deadline) with deadline = last reset time + period. Bit for bit the step loop
    ``_overdue_penalty_loop`` (the reference the tests hold it to), computed one of two ways:

    * few rows: per (row, node) pair that can be overdue (``R``, the rows' longest revisit gaps,
      within ``_OVERDUE_MARGIN_S`` of the deadline; every pair without ``R``), the deadlines of
      all 2K steps from one running maximum of the node's visit times and the overdue summed in
      step order (a cumulative sum): a dozen array operations in all;
    * many rows: the step loop with its per-step updates precomputed (one scatter per step).
    """
    Pn, K = paths.shape
    m = problem.m
    durations = np.concatenate([dt, np.full((Pn, 1), problem.swap_s), dt], axis=1)  # (P, 2K-1)
    t = np.zeros((Pn, 2 * K))
    np.cumsum(durations, axis=1, out=t[:, 1:])
    seq = np.concatenate([paths, paths], axis=1)  # (P, 2K): step K and K+1 are both the base
    dl = problem.deadline_s
    acc = np.zeros((Pn, m))
    if Pn <= _OVERDUE_PAIRS_MAX_ROWS:
        if R is None:
            pr, pj = np.nonzero(np.ones((Pn, m), dtype=bool))
        else:
            pr, pj = np.nonzero(R > dl[None, :] - _OVERDUE_MARGIN_S)
        if len(pr):
            tp = t[pr]
            # Visit (reset) times of the pair's node, -inf elsewhere; step 0 counts as a reset at t = 0.
            vt = np.where(seq[pr] == (pj + 1)[:, None], tp, -np.inf)
            vt[:, 0] = 0.0
            last = np.maximum.accumulate(vt, axis=1)  # times never decrease: the latest reset
            over = np.maximum(0.0, tp[:, 1:] - (dl[pj][:, None] + last[:, :-1]))  # (n, 2K-1)
            acc[pr, pj] = np.cumsum(over, axis=1)[:, -1]
        return acc.sum(axis=1)
    # deadline = last reset time + period; column 0 is the base, whose deadline never comes.
    period = np.concatenate([[np.inf], dl])
    deadline = np.broadcast_to(period, (Pn, m + 1)).copy()
    reset_at = np.ascontiguousarray((seq + (m + 1) * np.arange(Pn)[:, None]).T)  # (2K, P) flat index per step
    reset_to = np.ascontiguousarray((period[seq] + t).T)  # (2K, P) the deadline a reset at step k sets
    tT = np.ascontiguousarray(t.T)
    flat = deadline.ravel()
    dv = deadline[:, 1:]
    tmp = np.empty((Pn, m))
    # Until the first step at which some row's clock passes the smallest deadline nothing is overdue.
    k0 = int(np.argmax(tT.max(axis=1) > dl.min())) if len(dl) else 2 * K
    for k in range(1, 2 * K):
        if k >= k0:
            np.subtract(tT[k][:, None], dv, out=tmp)
            np.maximum(tmp, 0.0, out=tmp)
            acc += tmp
        flat[reset_at[k]] = reset_to[k]
    return acc.sum(axis=1)


# Up to this many rows ``_overdue_penalty`` works per (row, node) pair, above it step by step.
_OVERDUE_PAIRS_MAX_ROWS = 12


def _overdue_penalty_loop(problem: RouteProblem, paths: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """W step by step over all nodes: the reference ``_overdue_penalty`` is held to (tests)."""
    Pn, K = paths.shape
    durations = np.concatenate([dt, np.full((Pn, 1), problem.swap_s), dt], axis=1)  # (P, 2K-1)
    seq = np.concatenate([paths, paths], axis=1)  # (P, 2K): step K and K+1 are both the base
    t = np.zeros((Pn, 2 * K))
    np.cumsum(durations, axis=1, out=t[:, 1:])
    # deadline = last reset time + period; column 0 is the base, whose deadline never comes.
    period = np.concatenate([[np.inf], problem.deadline_s])
    deadline = np.broadcast_to(period, (Pn, problem.m + 1)).copy()
    acc = np.zeros((Pn, problem.m))
    rows = np.arange(Pn)
    for k in range(1, 2 * K):
        acc += np.maximum(0.0, t[:, k : k + 1] - deadline[:, 1:])
        node = seq[:, k]
        deadline[rows, node] = period[node] + t[:, k]
    return acc.sum(axis=1)


def population_row(problem: RouteProblem, paths: np.ndarray, ev: PopulationEval, i: int) -> PathEval:
    """Row ``i`` of a population evaluation as a ``PathEval``."""
    S = float(ev.flight_time_s[i])
    return PathEval(
        path=tuple(int(v) for v in paths[i]),
        flight_time_s=S,
        loop_period_s=S + problem.swap_s,
        max_revisit_s=tuple(float(v) for v in ev.max_revisit_s[i]),
        f_k_s=tuple(float(v) for v in ev.f_k_s[i]),
        waiting_factors=tuple(float(v) for v in ev.waiting_factors[i]),
        mean_waiting_factor=float(ev.mean_waiting_factor[i]),
        variance_waiting_factor=float(ev.variance_waiting_factor[i]),
        difficulty=float(ev.difficulty[i]),
        overdue_penalty=float(ev.overdue_penalty[i]),
        objective=float(ev.objective[i]),
        feasible=bool(ev.feasible[i]),
    )
