"""Balanced allocation of the nodes to a fleet (docs/MODEL.md §8, paper §4.2 and Algorithm 2), and replanning.

``balance`` splits a scenario's nodes among N UAVs and gives each UAV its path:

* ``allocator="kmeans"``: ordinary K-means (seeded k-means++ on the nodes' plane positions) and
  one planner run (ACIGA by default) per cluster. The baseline of the paper's Figure 8 / Table VI.
* ``allocator="balanced"`` (default): feasibility first (``_Balanced``, docs/MODEL.md §10):
  equal-count angular sectors (and, on small instances, capacity-aware K-means) screened by a
  cheap planner, screened repairs that move sites from late UAVs to their nearest UAVs, the full
  planner on the result, then the paper's transfer rule with each candidate judged on
  warm-started routes (``uavplan.planning.warm``), and a polish by the full planner.
* ``allocator="improved"``: the improved K-means of docs/MODEL.md §8, as published. From the ordinary
  clustering, while ``C_max − C_min ≥ ε``, update the weights by eq. (16c)
  ``ω_n ← ω_n + p (1/C_n − mean(1/C))`` (``1/C = 0`` for ``C = +∞``), re-cluster with the
  scaled distance of eq. (16a) ``d* = d / ω_n`` (one K-means step from the current centres), and
  re-plan; at most ``planner.max_reweight`` times. Then up to ``planner.max_iter2`` transfer
  rounds between the hardest and the easiest cluster, both directions tried (docs/MODEL.md §8 fix), a
  move kept only when no feasible UAV becomes infeasible and the maximum deviation improves (or
  fewer UAVs miss periods). UAVs missing periods count as the hardest.

``plan.history`` (the paper's Figure 10): the maximum deviation of the ordinary clustering, then
of each ε-loop iteration's allocation, then of the best allocation so far after each transfer
round (ranked as below, so it can rise when the ε loop's lowest deviation missed a period); the
last entry is always the returned plan's.

The best allocation seen is kept, ranked by: every UAV feasible first, then the maximum
deviation, then ``C_max`` (docs/MODEL.md §5). Clusters always hold between ``min_size`` and ``K − 2``
nodes (the assignment step is capacity-aware); ``min_size`` is 2 when ``K > 3``, because a path
over one node would put that node on two neighbouring steps (docs/MODEL.md §2).

Determinism: each planner run draws its generator from ``SeedSequence([seed, iteration,
|G_n|, *sorted(G_n)])``; results are cached per node set, and worker processes only compute
those runs, so the plan is the same for any worker count (``workers=1`` runs in-process).

``min_fleet`` finds the smallest fleet with a feasible plan; ``replan`` rebalances the nodes of
lost UAVs over the survivors. Survivors keep their UAV ids in the replanned plan.

Everything here is pure: no file access, no printing. Progress goes through an optional
``progress(done, total)`` callback, called from the calling process only; a new run of the
loop always starts with ``progress(0, total)``.
"""

from __future__ import annotations

import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Any, Callable, Sequence

import numpy as np

from uavplan.errors import InfeasibleError, PlanError, ScenarioError
from uavplan.model.evaluate import TIME_TOL_S, PathEval, RouteProblem, evaluate_path
from uavplan.options import NAMES, OptionNames
from uavplan.planning.plan import Plan, build_plan
from uavplan.planning.failures import failure_summary
from uavplan.model.scenario import Scenario, check_fleet_fits, min_steps

ALLOCATORS = ("balanced", "improved", "kmeans")
KMEANS_INITS = 10  # k-means++ restarts for the ordinary clustering; the lowest inertia wins
LLOYD_MAX_ITER = 100
IMPROVE_TOL = 1e-9  # a transfer must lower the maximum deviation by more than this
OMEGA_FLOOR = 1e-3  # ω never drops below this fraction of ω0 (eq. 16a divides by it)
TRANSFER_PAIRS = 3  # (hard, easy) cluster pairs a transfer round may try, most promising first

LADDER_RUNGS = 3  # planner runs at most per share under per-UAV steps (step_ladder)
_REPLANNED = ("warm", "pyvrp")  # routes the polish plans again with the full planner, keeping the lower J

Progress = Callable[[int, int], None]
Planner = Callable[..., Any]  # planner(problem, rng, params) -> object with .path, .eval, .algorithm


# --------------------------------------------------------------------------- cluster sizes


def size_bounds(steps: int, per_uav: bool = False) -> tuple[int, int]:
    """(min, max) nodes one UAV can fly in a path of ``steps`` steps (docs/MODEL.md §2); with per-UAV steps
    (``per_uav``, ``steps`` the most a UAV may fly) one node is enough: that UAV flies K = 3."""
    cap = steps - 2
    return (1 if steps == 3 or per_uav else 2), cap


def _check_fleet(scen: Scenario, uavs: int, where: str) -> None:
    check_fleet_fits(scen, where, uavs=uavs)
    lo, _ = size_bounds(scen.fleet.steps, scen.fleet.per_uav_steps)
    n = len(scen.nodes)
    if n < lo * uavs:
        raise ScenarioError(
            f"{where}: {n} nodes cannot be split over {uavs} UAVs with [fleet] steps = {scen.fleet.steps}: "
            f"a path of more than 3 steps needs at least 2 nodes (one node cannot fill neighbouring steps), "
            f"so at most {n // lo} UAVs"
        )


# --------------------------------------------------------------------------- clustering (pure numpy)


def _distances(X: np.ndarray, centres: np.ndarray) -> np.ndarray:
    return np.sqrt(((X[:, None, :] - centres[None, :, :]) ** 2).sum(axis=-1))


def assign_capacity(
    X: np.ndarray,
    centres: np.ndarray,
    omega: np.ndarray,
    lo: int,
    hi: int,
    fixed: np.ndarray | None = None,
) -> np.ndarray:
    """Labels (n,) giving each point a centre by the scaled distance d / ω (eq. 16a), with sizes in [lo, hi].

    Pairs (point, centre) are taken in increasing scaled distance; a point goes to the first centre
    that still has room. Centres left below ``lo`` then take the points that cost them least to move
    (the smallest increase of scaled distance) from centres above ``lo``. ``fixed`` (labels, −1 = free)
    pins points to centres; pinned points are never moved.
    """
    n, N = len(X), len(centres)
    D = _distances(X, centres) / omega[None, :]
    labels = np.full(n, -1, dtype=np.int64) if fixed is None else np.asarray(fixed, dtype=np.int64).copy()
    pinned = labels >= 0
    counts = np.bincount(labels[pinned], minlength=N)
    flat = D.ravel()
    # lexsort: last key first; ties broken by point then centre index, so the result is deterministic.
    order = np.lexsort((np.tile(np.arange(N), n), np.repeat(np.arange(n), N), flat))
    for f in order:
        j, c = divmod(int(f), N)
        if labels[j] < 0 and counts[c] < hi:
            labels[j] = c
            counts[c] += 1
    if (labels < 0).any():  # pragma: no cover - guarded by the callers' size checks
        raise ScenarioError(f"{n} nodes do not fit {N} UAVs of at most {hi} nodes")
    for c in range(N):
        while counts[c] < lo:
            donors = (labels != c) & ~pinned & (counts[labels] > lo)
            if not donors.any():  # pragma: no cover - guarded by the callers' size checks
                raise ScenarioError(f"{n} nodes cannot give each of {N} UAVs at least {lo} nodes")
            cost = np.where(donors, D[:, c] - D[np.arange(n), labels], np.inf)
            j = int(np.argmin(cost))
            counts[labels[j]] -= 1
            labels[j] = c
            counts[c] += 1
    return labels


def update_weights(omega: np.ndarray, C: np.ndarray, p: float, floor: float) -> np.ndarray:
    """Eq. (16b, 16c): ω_n ← ω_n + p (1/C_n − mean(1/C)), with 1/C = 0 for C = +∞, kept >= ``floor``.

    A UAV with a lower difficulty gets a larger ω, so its centre attracts more nodes (eq. 16a).
    """
    C = np.asarray(C, dtype=float)
    inv = np.zeros_like(C)
    ok = np.isfinite(C) & (C > 0)
    inv[ok] = 1.0 / C[ok]
    return np.maximum(np.asarray(omega, dtype=float) + p * (inv - inv.mean()), floor)


def _centroids(X: np.ndarray, labels: np.ndarray, N: int) -> np.ndarray:
    return np.array([X[labels == c].mean(axis=0) for c in range(N)])


def lloyd(
    X: np.ndarray,
    centres: np.ndarray,
    omega: np.ndarray,
    lo: int,
    hi: int,
    fixed: np.ndarray | None = None,
    max_iter: int = LLOYD_MAX_ITER,
) -> tuple[np.ndarray, np.ndarray]:
    """K-means iterations (capacity-aware assignment, centres at the means) until the labels settle."""
    labels: np.ndarray | None = None
    for _ in range(max_iter):
        new = assign_capacity(X, centres, omega, lo, hi, fixed)
        if labels is not None and np.array_equal(new, labels):
            break
        labels = new
        centres = _centroids(X, labels, len(centres))
    assert labels is not None, "lloyd: max_iter must be >= 1"
    return labels, centres


def kmeans_pp(X: np.ndarray, N: int, rng: np.random.Generator) -> np.ndarray:
    """k-means++ seeding: the first centre uniformly, each next one with probability ∝ D²."""
    n = len(X)
    idx = [int(rng.integers(n))]
    d2 = ((X - X[idx[0]]) ** 2).sum(axis=1)
    for _ in range(1, N):
        total = d2.sum()
        j = int(rng.choice(n, p=d2 / total)) if total > 0 else int(rng.integers(n))
        idx.append(j)
        d2 = np.minimum(d2, ((X - X[j]) ** 2).sum(axis=1))
    return X[idx].copy()


def ordinary_kmeans(X: np.ndarray, N: int, lo: int, hi: int, rng: np.random.Generator, inits: int = KMEANS_INITS):
    """Seeded k-means++ + Lloyd, ``inits`` restarts, the lowest inertia kept. Returns (labels, centres)."""
    omega = np.ones(N)
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for _ in range(inits):
        labels, centres = lloyd(X, kmeans_pp(X, N, rng), omega, lo, hi)
        inertia = float(((X - centres[labels]) ** 2).sum())
        if best is None or inertia < best[0] - 1e-9:
            best = (inertia, labels, centres)
    assert best is not None, "ordinary_kmeans: inits must be >= 1"
    return best[1], best[2]


# --------------------------------------------------------------------------- planning clusters


@dataclass(frozen=True)
class ClusterResult:
    """One UAV's share planned: its node set (sorted), route (interior node ids), C and feasibility."""

    nodes: tuple[int, ...]
    route: tuple[int, ...]
    difficulty: float
    feasible: bool
    algorithm: str
    iteration: int  # the iteration whose seed produced it (-1: an existing route, kept)
    overdue: float = 0.0  # W of the route (docs/MODEL.md §4): how late a late UAV is


def cluster_entropy(seed: int, iteration: int, nodes: Sequence[int], uav_id: int | None = None) -> list[int]:
    """SeedSequence entropy of one planner run: (seed, iteration, sorted node ids) — never the worker.

    ``uav_id`` joins in only when the UAVs' shares differ by UAV (stacked cruise altitudes).
    """
    ids = sorted(int(v) for v in nodes)
    return [int(seed), int(iteration), len(ids), *ids] + ([] if uav_id is None else [int(uav_id)])


def step_ladder(
    problem: RouteProblem, solve: Callable[[RouteProblem], tuple[np.ndarray, PathEval]]
) -> tuple[RouteProblem, np.ndarray, PathEval]:
    """One share's own steps per cycle (``[fleet] steps_mode = "per-uav"``, docs/MODEL.md §2): the fewest K
    at which ``solve`` meets every period, with ``problem.steps`` the most allowed.

    Starts at one visit each (K = m + 2; K = 3 for one node). After a route that misses periods, K
    grows by as many steps as it has late sites (one more visit for each); a third try, if that is
    still late, takes ``problem.steps`` itself (at most ``LADDER_RUNGS`` planner runs a share: a share
    no K can make feasible costs three runs, not one per step). More steps cannot shorten the
    endurance, so a route late only on it ends the climb. When no K
    meets every period, the route with the least overdue penalty W is returned (on a tie, the
    larger K). ``solve(problem) -> (path, eval)`` is deterministic for the caller's generator, so
    the ladder is too. Returns the problem at the K chosen, its path and evaluation.
    """
    k_max = problem.steps
    K = 3 if problem.m == 1 else problem.m + 2
    best: tuple[tuple[float, int], RouteProblem, np.ndarray, PathEval] | None = None
    rungs = 0
    while True:
        p = problem if K == k_max else replace(problem, steps=K)
        path, ev = solve(p)
        if ev.feasible:
            return p, path, ev
        key = (float(ev.overdue_penalty), -K)
        if best is None or key < best[0]:
            best = (key, p, path, ev)
        late = int((np.asarray(ev.max_revisit_s) > p.deadline_s + TIME_TOL_S).sum())
        rungs += 1
        if K >= k_max or late == 0 or problem.m == 1:
            break
        K = min(k_max, K + late) if rungs < LADDER_RUNGS - 1 else k_max
    return best[1], best[2], best[3]


def _plan_one(job) -> tuple[tuple[int, ...], float, bool, str, float]:
    """Worker entry point: run the planner for one cluster (at each K of ``step_ladder`` when the
    fleet's steps are per UAV). Module-level so it pickles."""
    planner, problem, params, entropy, per_uav = job
    rng = np.random.default_rng(np.random.SeedSequence(entropy))
    algorithm: list[str] = []

    def solve(p: RouteProblem) -> tuple[np.ndarray, PathEval]:
        sol = planner(p, rng, params)
        algorithm.append(str(getattr(sol, "algorithm", "") or getattr(planner, "__name__", "planner")))
        return np.asarray(sol.path), sol.eval

    if per_uav:
        problem, path, ev = step_ladder(problem, solve)
    else:
        path, ev = solve(problem)
    return (
        tuple(problem.route_from_path(path)),
        float(ev.difficulty),
        bool(ev.feasible),
        algorithm[-1],
        float(ev.overdue_penalty),
    )


def _warm_one(job) -> tuple[tuple[int, ...], float, bool, str, float] | None:
    """Worker entry point: a warm-started route for one share (``uavplan.planning.warm``; at each K of
    ``step_ladder`` when the fleet's steps are per UAV), or None when the warm start finds no valid path
    (the share is then planned in full). Module-level so it pickles."""
    from uavplan.planning.warm import warm_solve

    problem, start, per_uav = job
    try:
        if per_uav:
            problem, path, ev = step_ladder(problem, lambda p: warm_solve(p, start))
        else:
            path, ev = warm_solve(problem, start)
    except ValueError:
        return None
    return (tuple(problem.route_from_path(path)), float(ev.difficulty), bool(ev.feasible), "warm", float(ev.overdue_penalty))


def _default_planner() -> Planner:
    from uavplan.planning import aciga  # looked up at call time: the allocator does not depend on one planner

    return aciga.solve_params


def resolve_workers(workers: int | None, scen: Scenario) -> int:
    w = scen.planner.workers if workers is None else int(workers)
    if w < 0:
        raise ScenarioError(f"workers must be >= 0 (0 = all cores), got {w}")
    if w == 0:
        try:
            w = len(os.sched_getaffinity(0))
        except AttributeError:  # pragma: no cover - not Linux
            w = os.cpu_count() or 1
    return max(1, w)


def _quiet_pool_manager() -> None:
    """Keep a stopped pool's manager thread from printing a traceback on Ctrl-C.

    Python 3.11's ``ProcessPoolExecutor`` marks every pending future broken when its workers are
    terminated; a future that Ctrl-C already cancelled (``Executor.map`` cancels the rest) raises
    ``InvalidStateError`` in that thread, which Python prints (later versions ignore it). This
    hook drops exactly that exception from the pool's manager thread and passes on every other.
    """
    import threading
    from concurrent.futures import InvalidStateError

    previous = threading.excepthook
    if getattr(previous, "_uavplan_quiet", False):
        return

    def hook(args) -> None:
        if isinstance(args.exc_value, InvalidStateError) and type(args.thread).__name__ == "_ExecutorManagerThread":
            return
        previous(args)

    hook._uavplan_quiet = True  # type: ignore[attr-defined]
    threading.excepthook = hook


def _ignore_sigint() -> None:
    """Planner workers ignore Ctrl-C: the parent stops them, so the terminal shows one line, no worker tracebacks."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


class _Engine:
    """Plans node sets with the planner, in worker processes, caching one result per node set.

    Cluster ``c`` is flown by UAV ``uav_ids[c]``. When UAVs cruise at different altitudes
    (``altitude_step_m`` > 0) or fly from pads of their own, a share's figures depend on which UAV
    flies it, so the cache key and the seed then include the UAV id; otherwise one result serves
    every UAV.
    """

    def __init__(self, scen: Scenario, seed: int, workers: int, planner: Planner | None, uav_ids: Sequence[int]) -> None:
        self.scen = scen
        self.seed = seed
        self.workers = workers
        self.planner = planner if planner is not None else _default_planner()
        self.params = scen.planner
        self.steps = scen.fleet.steps
        self.per_uav_steps = scen.fleet.per_uav_steps
        self.uav_ids = [int(v) for v in uav_ids]
        self.per_uav = scen.fleet.altitude_step > 0 or scen.pad_layout != "base" or scen.multi
        self.cache: dict[tuple[int, tuple[int, ...]], ClusterResult] = {}
        self.runs = 0
        self.warm_runs = 0
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> "_Engine":
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if self._pool is not None:
            if exc_type is not None and not issubclass(exc_type, Exception):  # Ctrl-C: stop now, not after the batch
                _quiet_pool_manager()
                for proc in list(getattr(self._pool, "_processes", {}).values()):
                    proc.terminate()
                self._pool.shutdown(wait=False, cancel_futures=True)
            else:
                self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def _key(self, c: int, nodes: Sequence[int]) -> tuple[int, tuple[int, ...]]:
        return (self.uav_ids[c] if self.per_uav else 0, tuple(sorted(int(v) for v in nodes)))

    def problem(self, c: int, nodes: Sequence[int], steps: int | None = None) -> RouteProblem:
        """Cluster ``c``'s problem over ``nodes`` at ``steps`` (default the fleet's K: with per-UAV steps, the most
        a share may fly, which ``step_ladder`` lowers)."""
        K = self.steps if steps is None else steps
        return RouteProblem.from_scenario(self.scen, tuple(sorted(nodes)), steps=K, uav_id=self.uav_ids[c])

    def keep_route(self, c: int, nodes: Sequence[int], route: Sequence[int], algorithm: str = "kept") -> ClusterResult:
        """Put cluster ``c``'s existing route into the cache (replanning keeps survivors' routes; the PyVRP seed's
        loops enter as ``algorithm="pyvrp"``, which the polish plans again as it does warm starts)."""
        key = self._key(c, nodes)
        problem = self.problem(c, key[1], len(route) + 2)
        ev = evaluate_path(problem, problem.path_from_route(route))
        res = ClusterResult(
            key[1], tuple(route), float(ev.difficulty), bool(ev.feasible), algorithm, -1, float(ev.overdue_penalty)
        )
        self.cache[key] = res
        return res

    def objective(self, c: int, res: ClusterResult) -> float:
        """The planner's objective J of a cached result's route (docs/MODEL.md §5)."""
        problem = self.problem(c, res.nodes, len(res.route) + 2)
        return float(evaluate_path(problem, problem.path_from_route(res.route), check=False).objective)

    def plan(self, items: Sequence[tuple[int, Sequence[int]]], iteration: int, over_warm: bool = False) -> list[ClusterResult]:
        """Results for (cluster index, node set) pairs; the uncached ones are planned in one parallel batch.

        ``over_warm``: node sets whose cached route is warm-started are planned too, and the route
        with the lower objective J is kept."""
        keys = [self._key(c, nodes) for c, nodes in items]
        todo: dict[tuple[int, tuple[int, ...]], int] = {}
        for (c, _), k in zip(items, keys):
            cached = self.cache.get(k)
            if (cached is None or (over_warm and cached.algorithm in _REPLANNED)) and k not in todo:
                todo[k] = c
        if todo:
            # Largest shares first: workers pull jobs in order, so this shortens the batch's makespan.
            # Each job's result depends only on its own seed, never on the order or the worker.
            order = sorted(todo, key=lambda k: (-len(k[1]), k))
            jobs = [
                (
                    self.planner,
                    self.problem(todo[k], k[1]),
                    self.params,
                    cluster_entropy(self.seed, iteration, k[1], k[0] or None),
                    self.per_uav_steps,
                )
                for k in order
            ]
            outs = self._map(_plan_one, jobs)
            self.runs += len(jobs)
            for k, (route, C, feas, alg, W) in zip(order, outs):
                res = ClusterResult(k[1], route, C, feas, alg, iteration, W)
                old = self.cache.get(k)
                if old is None or self.objective(todo[k], res) < self.objective(todo[k], old):
                    self.cache[k] = res
        return [self.cache[k] for k in keys]

    def _map(self, fn, jobs: list) -> list:
        if self.workers > 1 and len(jobs) > 1:
            if self._pool is None:
                from uavplan import kernels

                kernels.preload()  # loaded once here, inherited by the forked workers
                self._pool = ProcessPoolExecutor(max_workers=self.workers, initializer=_ignore_sigint)
            return list(self._pool.map(fn, jobs))
        return [fn(j) for j in jobs]

    def warm(self, items: Sequence[tuple[int, Sequence[int], Sequence[int]]], iteration: int) -> list[ClusterResult]:
        """Results for (cluster index, node set, start route) triples: a node set already planned is read
        from the cache, the others get a warm-started route (``uavplan.planning.warm``) from their start route,
        in one parallel batch (the first start listed for a node set is the one used)."""
        keys = [self._key(c, nodes) for c, nodes, _ in items]
        todo: dict[tuple[int, tuple[int, ...]], tuple[int, tuple[int, ...]]] = {}
        for (c, _, start), k in zip(items, keys):
            if k not in self.cache and k not in todo:
                todo[k] = (c, tuple(int(v) for v in start))
        if todo:
            order = list(todo)
            outs = self._map(_warm_one, [(self.problem(todo[k][0], k[1]), todo[k][1], self.per_uav_steps) for k in order])
            self.warm_runs += len(order)
            for k, out in zip(order, outs):
                if out is not None:
                    route, C, feas, alg, W = out
                    self.cache[k] = ClusterResult(k[1], route, C, feas, alg, iteration, W)
            self.plan([(todo[k][0], k[1]) for k, out in zip(order, outs) if out is None], iteration)
        return [self.cache[k] for k in keys]


# --------------------------------------------------------------------------- allocations


@dataclass(frozen=True)
class _Alloc:
    labels: np.ndarray  # (n,) cluster index per scenario node (scenario order)
    results: tuple[ClusterResult, ...]

    @property
    def C(self) -> np.ndarray:
        return np.array([r.difficulty for r in self.results])

    @property
    def feasible(self) -> np.ndarray:
        return np.array([r.feasible for r in self.results])

    @property
    def max_deviation(self) -> float:
        C = self.C
        return math.inf if np.isinf(C).any() else float(C.max() - C.min())

    @property
    def key(self) -> tuple[bool, float, float]:
        """Ranking (smaller is better): every UAV feasible first, then C_max − C_min, then C_max."""
        return (not bool(self.feasible.all()), self.max_deviation, float(self.C.max()))


def _sets(ids: np.ndarray, labels: np.ndarray, N: int) -> list[tuple[int, ...]]:
    return [tuple(sorted(int(v) for v in ids[labels == c])) for c in range(N)]


class _Search:
    """State of one allocation search over ``N`` clusters (the improved loop of Algorithm 2)."""

    def __init__(self, engine: _Engine, N: int, progress: Progress | None, total: int) -> None:
        scen = engine.scen
        self.engine = engine
        self.N = N
        self.ids = np.array(scen.node_ids)
        self.X = scen.positions_xy()[1:]
        self.lo, self.hi = size_bounds(scen.fleet.steps, scen.fleet.per_uav_steps)
        self.pl = scen.planner
        self.iteration = 0
        self.history: list[float] = []
        self._best: _Alloc | None = None
        # How the best allocation is chosen: ``_Alloc.key`` for the paper's allocators; the balanced
        # allocator ranks fewer late UAVs first (``_fleet_key``).
        self.rank: Callable[[_Alloc], tuple] = lambda a: a.key
        self.progress = progress
        self.total = total
        self.done = 0
        self.stats = {
            "reweight_iterations": 0,
            "transfer_rounds": 0,
            "transfers_kept": 0,
            "planner_runs_reweight": 0,
            "planner_runs_transfer": 0,
        }
        if progress:
            progress(0, total)

    def tick(self) -> None:
        self.done = min(self.done + 1, self.total)
        if self.progress:
            self.progress(self.done, self.total)

    def evaluate(self, labels: np.ndarray) -> _Alloc:
        res = self.engine.plan(list(enumerate(_sets(self.ids, labels, self.N))), self.iteration)
        return _Alloc(labels.copy(), tuple(res))

    @property
    def best(self) -> _Alloc:
        """The best allocation considered so far (the search considers one before anything reads it)."""
        assert self._best is not None, "no allocation considered yet"
        return self._best

    def consider(self, alloc: _Alloc) -> None:
        if self._best is None or self.rank(alloc) < self.rank(self._best):
            self._best = alloc

    def reweight(self, alloc: _Alloc, centres: np.ndarray, omega: np.ndarray) -> _Alloc:
        """The ε loop (docs/MODEL.md §8 step 2): eq. (16c) weights, eq. (16a) re-clustering, re-planning."""
        eps = self.pl.epsilon
        floor = OMEGA_FLOOR * self.pl.omega0
        for _ in range(self.pl.max_reweight if self.N > 1 else 0):
            if alloc.max_deviation < eps:  # Algorithm 2, line 2; feasibility is the transfer phase's job
                break
            new = update_weights(omega, alloc.C, self.pl.p, floor)
            if np.array_equal(new, omega):  # every 1/C equal (e.g. all C = +inf): nothing would move
                break
            omega = new
            self.iteration += 1
            self.stats["reweight_iterations"] += 1
            # Re-cluster (eq. 16a): one K-means step with the scaled distance from the current
            # centres, then the centres move to their clusters' means. A full Lloyd run per weight
            # update lets the centres drift across the gaps between groups and oscillate.
            labels = assign_capacity(self.X, centres, omega, self.lo, self.hi)
            centres = _centroids(self.X, labels, self.N)
            runs = self.engine.runs
            alloc = self.evaluate(labels)
            self.stats["planner_runs_reweight"] += self.engine.runs - runs
            self.consider(alloc)
            self.history.append(alloc.max_deviation)
            self.tick()
        self.omega = omega
        return alloc

    def _move(self, alloc: _Alloc, donor: int, receiver: int, q: int) -> np.ndarray | None:
        labels = alloc.labels
        members = np.flatnonzero(labels == donor)
        room = self.hi - int((labels == receiver).sum())
        q = min(q, len(members) - self.lo, room)
        if q <= 0:
            return None
        centre = self.X[labels == receiver].mean(axis=0)
        d = np.sqrt(((self.X[members] - centre) ** 2).sum(axis=1))
        pick = members[np.lexsort((members, d))[:q]]  # nearest the receiving centre, ties by node order
        new = labels.copy()
        new[pick] = receiver
        return new

    def _candidates(self, alloc: _Alloc, hard: int, easy: int, size: int, both: bool) -> list[np.ndarray]:
        """Moves of ``size`` nodes from ``hard`` to ``easy`` and, when ``both``, back (docs/MODEL.md §8 fix)."""
        out: list[np.ndarray] = []
        for donor, receiver in ((hard, easy), (easy, hard))[: 2 if both else 1]:
            lab = self._move(alloc, donor, receiver, size)
            if lab is not None and not any(np.array_equal(lab, c) for c in out):
                out.append(lab)
        return out

    def _pairs(self, alloc: _Alloc) -> list[tuple[int, int]]:
        """(hard, easy) cluster pairs to try, best first: infeasible or high-C UAVs with feasible low-C ones."""
        C = np.where(np.isfinite(alloc.C), alloc.C, np.finfo(float).max)
        feas = alloc.feasible
        hard = sorted(range(self.N), key=lambda c: (bool(feas[c]), -C[c], c))
        easy = sorted(range(self.N), key=lambda c: (not feas[c], C[c], c))
        pairs = [(h, e) for i, h in enumerate(hard[:TRANSFER_PAIRS]) for e in easy[: TRANSFER_PAIRS - i] if h != e]
        return sorted(pairs, key=lambda he: (hard.index(he[0]) + easy.index(he[1]), hard.index(he[0])))[:TRANSFER_PAIRS]

    def transfer(self, alloc: _Alloc) -> _Alloc:
        """docs/MODEL.md §8 step 3: ``max_iter2`` rounds of moves between the hardest and the easiest cluster.

        A move is kept only when no feasible UAV becomes infeasible and it lowers the maximum
        deviation (or, our addition, leaves fewer UAVs missing periods: meeting every period
        comes first, docs/MODEL.md §8). The hardest cluster is the one missing periods, if any, else the
        one with the highest C; the easiest the feasible one with the lowest C. Each batch (planned in parallel) is one pair and one move size, both
        directions: first ``transfer_nodes`` nodes, then a single node. When no move between the
        hardest and the easiest cluster qualifies, the round tries the next pairs by difficulty
        gap (hardest with the second easiest, second hardest with the easiest), up to
        ``TRANSFER_PAIRS`` pairs; a round with no kept move ends the phase.
        """
        for _ in range(self.pl.max_iter2):
            pairs = self._pairs(alloc)
            self.iteration += 1
            self.stats["transfer_rounds"] += 1
            kept = None
            tried: list[np.ndarray] = []
            sizes = tuple(dict.fromkeys((self.pl.transfer_nodes, 1)))
            batches = [(h, e, size, i == 0 and size == sizes[0]) for i, (h, e) in enumerate(pairs) for size in sizes]
            for hard, easy, size, both in batches:
                cands = [
                    c for c in self._candidates(alloc, hard, easy, size, both) if not any(np.array_equal(c, t) for t in tried)
                ]
                tried += cands
                if not cands:
                    continue
                # Plan every candidate's clusters in one parallel batch.
                runs = self.engine.runs
                self.engine.plan([cs for lab in cands for cs in enumerate(_sets(self.ids, lab, self.N))], self.iteration)
                self.stats["planner_runs_transfer"] += self.engine.runs - runs
                for lab in cands:
                    cand = self.evaluate(lab)  # cached now
                    self.consider(cand)
                    if (alloc.feasible & ~cand.feasible).any():  # a feasible UAV would become infeasible
                        continue
                    fewer_late = int((~cand.feasible).sum()) < int((~alloc.feasible).sum())
                    if not (fewer_late or cand.max_deviation < alloc.max_deviation - IMPROVE_TOL):
                        continue
                    if kept is None or cand.key < kept.key:
                        kept = cand
                if kept is not None:
                    break
            self.history.append(self.best.max_deviation)  # transfer rounds record the best so far
            self.tick()
            if kept is None:
                break  # the next round would try the same moves again
            alloc = kept
            self.stats["transfers_kept"] += 1
        return alloc


# --------------------------------------------------------------------------- the balanced (feasibility-first) allocator

SCREEN_POP = 200  # the screening planner: ACIGA with this population ...
SCREEN_GENERATIONS = 30  # ... and generations (about 1/16 of the paper's evaluations)
SWEEP_ROTATIONS = 4  # equal-count angular sweeps tried, rotations spread over one share
KMEANS_SCREEN_MAX = 5000  # nodes x UAVs up to which capacity-aware K-means is also screened
REPAIR_ROUNDS = 30  # repair rounds (each may apply one move per late UAV)
REPAIR_NEIGHBOURS = 3  # receivers tried per late UAV: the nearest by centroid
REFINE_ROUNDS = 30  # refine rounds (each keeps at most one move)
REFINE_BORDER = 3  # the first pair's wide moves: single moves of this many border nodes, exchanges of two


def _fleet_key(a: _Alloc) -> tuple[int, float, float]:
    """The balanced allocator's ranking (smaller is better): UAVs missing periods, then §5's figures."""
    return (int((~a.feasible).sum()), a.max_deviation, float(a.C.max()))


def _late_key(a: _Alloc) -> tuple[int, float, float, float]:
    """Repair ranking (smaller is better): UAVs missing periods, their total overdue W, then §5's figures."""
    late = ~a.feasible
    W = float(sum(r.overdue for r, bad in zip(a.results, late) if bad))
    return (int(late.sum()), W, a.max_deviation, float(np.where(np.isfinite(a.C), a.C, np.finfo(float).max).max()))


def sweep_labels(X: np.ndarray, N: int, lo: int, hi: int, rotations: int = SWEEP_ROTATIONS) -> list[np.ndarray]:
    """Equal-count angular sectors round the base: the nodes sorted by bearing, cut into N runs.

    One cut set starts at the widest angular gap between neighbouring nodes (where a border
    costs nothing), the others at ``rotations`` offsets spread over one share. Sizes differ by
    at most one and stay within [lo, hi].
    """
    n = len(X)
    theta = np.arctan2(X[:, 1], X[:, 0])
    order = np.lexsort((np.arange(n), theta))
    sizes = np.full(N, n // N)
    sizes[: n % N] += 1
    sizes = np.clip(sizes, lo, hi)
    seg = np.repeat(np.arange(N), sizes)[:n]
    gaps = np.diff(np.concatenate([theta[order], [theta[order[0]] + 2 * np.pi]]))
    share = max(1, n // N)
    starts = [int((np.argmax(gaps) + 1) % n)] + [int(round(i * share / rotations)) for i in range(min(rotations, share))]
    out: list[np.ndarray] = []
    for s0 in dict.fromkeys(starts):
        lab = np.empty(n, dtype=np.int64)
        lab[order[(np.arange(n) + s0) % n]] = seg
        out.append(lab)
    return out


def _assign_groups(X: np.ndarray, centres: np.ndarray, weight: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Each point to a group (centre ``g``), nearest by distance / weight first, every group within [lo[g], hi[g]]:
    the groups below their least first take their cheapest points, then the rest go greedily."""
    n, G = len(X), len(centres)
    D = _distances(X, centres) / weight[None, :]
    labels = np.full(n, -1, dtype=np.int64)
    counts = np.zeros(G, dtype=np.int64)
    for g in range(G):  # each group's least: the points nearest it that are not yet taken
        for j in np.lexsort((np.arange(n), D[:, g])):
            if counts[g] >= lo[g]:
                break
            if labels[j] < 0:
                labels[j] = g
                counts[g] += 1
    order = np.lexsort((np.tile(np.arange(G), n), np.repeat(np.arange(n), G), D.ravel()))
    for f in order:
        j, g = divmod(int(f), G)
        if labels[j] < 0 and counts[g] < hi[g]:
            labels[j] = g
            counts[g] += 1
    if (labels < 0).any():
        raise ScenarioError(f"{n} nodes do not fit the bases' UAVs")
    return labels


def _transport_groups(X: np.ndarray, centres: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    """Each point to a group (centre ``g``), every group within [lo[g], hi[g]] points, the total distance least: the
    transportation problem, solved exactly as a linear programme (its vertices are whole: dual simplex). Unlike the
    greedy ``_assign_groups`` it weighs where the points it pushes out of a full group go. None if it fails."""
    from scipy.optimize import linprog
    from scipy.sparse import coo_matrix, vstack

    n, G = len(X), len(centres)
    cols = np.arange(n * G)
    one = np.ones(n * G)
    A_eq = coo_matrix((one, (np.repeat(np.arange(n), G), cols)), shape=(n, n * G))
    by_group = coo_matrix((one, (np.tile(np.arange(G), n), cols)), shape=(G, n * G))
    A_ub = vstack([by_group, -by_group])
    b_ub = np.concatenate([np.asarray(hi, dtype=float), -np.asarray(lo, dtype=float)])
    res = linprog(
        _distances(X, centres).ravel(), A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=np.ones(n), bounds=(0, 1), method="highs-ds"
    )
    if res.status != 0 or res.x is None:
        return None
    x = res.x.reshape(n, G)
    labels = np.argmax(x, axis=1)
    if not np.allclose(x[np.arange(n), labels], 1.0, atol=1e-6):
        return None
    return labels.astype(np.int64)


def _shares(n: int, w: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``n`` split in proportion to ``w``, each part within [lo, hi]: a part past its bound is held there and the rest
    is split again over the others (water filling). The parts sum to ``n`` when the bounds allow it."""
    w = np.asarray(w, dtype=float)
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    held = np.zeros(len(w), dtype=bool)
    out = np.zeros(len(w))
    for _ in range(len(w) + 1):
        free = ~held
        left = n - out[held].sum()
        out[free] = left * w[free] / w[free].sum() if w[free].sum() > 0 else 0.0
        past = free & ((out > hi) | (out < lo))
        if not past.any():
            break
        out[past] = np.clip(out[past], lo[past], hi[past])
        held |= past
        if held.all():
            break
    return out


LOOP_OVERHEAD_S = 30.0  # a start's loop estimate: take-off, landing and turns, beyond the tour at cruise speed
SITE_OVERHEAD_S = 3.0  # ... and per site


def _tour_m(xy: np.ndarray, start: np.ndarray) -> float:
    """A nearest-neighbour tour's length from ``start`` over the points ``xy`` and back (a start's estimate)."""
    if not len(xy):
        return 0.0
    left = list(range(len(xy)))
    at, total = np.asarray(start, dtype=float), 0.0
    while left:
        d = np.hypot(*(xy[left] - at).T)
        k = int(np.argmin(d))
        total += float(d[k])
        at = xy[left.pop(k)]
    return total + float(np.hypot(*(at - start)))


def _bottleneck_pairing(R: np.ndarray) -> np.ndarray:
    """Segment j -> UAV column ``out[j]`` minimising the largest R[j, c], then the sum of R^8 (threshold search, each
    threshold checked with the Hungarian method)."""
    from scipy.optimize import linear_sum_assignment

    vals = np.unique(R)
    lo, hi = 0, len(vals) - 1
    while lo < hi:
        mid = (lo + hi) // 2
        cost = np.where(R <= vals[mid], 0.0, 1.0)
        r, c = linear_sum_assignment(cost)
        if cost[r, c].sum() == 0:
            hi = mid
        else:
            lo = mid + 1
    # Under the least threshold, the sum of R^8: every segment's ratio counts, the larger ones far more (a sum of R
    # alone leaves the pairs below the worst one to chance).
    scale = float(vals[lo]) if vals[lo] > 0 else 1.0
    cost = np.where(R <= vals[lo], (R / scale) ** 8, 1e12)
    r, c = linear_sum_assignment(cost)
    out = np.empty(len(r), dtype=np.int64)
    out[r] = c
    return out


def _weighted_sweep(X: np.ndarray, weights: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """One angular sweep round the origin cut into runs whose sizes are in proportion to ``weights`` (a faster UAV's
    run holds more sites), within [lo, hi], starting at the widest angular gap."""
    n, N = len(X), len(weights)
    theta = np.arctan2(X[:, 1], X[:, 0])
    order = np.lexsort((np.arange(n), theta))
    raw = weights / weights.sum() * n
    sizes = np.clip(np.floor(raw).astype(np.int64), lo, hi)
    while sizes.sum() < n:  # largest remainders, within hi
        room = np.flatnonzero(sizes < hi)
        sizes[room[np.argmax((raw - sizes)[room])]] += 1
    while sizes.sum() > n:
        room = np.flatnonzero(sizes > lo)
        sizes[room[np.argmin((raw - sizes)[room])]] -= 1
    gaps = np.diff(np.concatenate([theta[order], [theta[order[0]] + 2 * np.pi]]))
    s0 = int((np.argmax(gaps) + 1) % n)
    lab = np.empty(n, dtype=np.int64)
    lab[order[(np.arange(n) + s0) % n]] = np.repeat(np.arange(N), sizes)
    return lab


def _paired(
    scen: Scenario, X: np.ndarray, per: np.ndarray, local: np.ndarray, members: list[int], uav_ids: Sequence[int], origin
) -> np.ndarray:
    """A base's segments (``local`` labels 0..k-1 over ``X``, its sites) dealt to its UAVs (``members``, clusters) so
    that the largest estimated loop-to-period ratio is least: each segment's nearest-neighbour tour from the base at
    the UAV's speed, plus overheads and its base's swap, over the segment's median period (``per``: X's periods)."""
    k = len(members)
    views = [scen.for_uav(uav_ids[c]) for c in members]
    R = np.empty((k, k))
    for j in range(k):
        sel = np.flatnonzero(local == j)
        tour = _tour_m(X[sel], np.asarray(origin, dtype=float))
        # the median period: the minimum is often a site visited twice a loop, which says little of the loop
        tmed = float(np.median(per[sel])) if len(sel) else np.inf
        for i, v in enumerate(views):
            R[j, i] = (tour / v.fleet.speed_mps + LOOP_OVERHEAD_S + SITE_OVERHEAD_S * len(sel) + v.swap_total_s) / tmed
    deal = _bottleneck_pairing(R)
    return np.asarray(members)[deal][local]


ARC_STARTS = 3  # the loop-time cuts round one base: circular orders tried, from its widest angular gaps
ARC_POWER = 8  # the loop-time cuts minimise the sum of (estimated loop / period)^ARC_POWER: the worst arc far first


def _arc_ratios(
    X: np.ndarray, per: np.ndarray, order: np.ndarray, sizes: np.ndarray, origin: np.ndarray, kinds: list[tuple]
) -> np.ndarray:
    """R[s, a, t]: the estimated loop-to-period ratio of the arc of ``sizes[a]`` sites starting at position ``s`` of the
    circular ``order`` (X's sites round the base at ``origin``), flown by a UAV of kind t = (speed, swap, endurance,
    steps). The loop: a nearest-neighbour tour from the base at that speed, plus overheads and the swap; the period
    the loop must hold: the arc's (K − 1 − m)-th smallest (m sites in K − 2 steps leave K − 2 − m spare steps to
    revisit the tightest ones twice); the flight over the endurance counts too. Every start at once, per size."""
    n = len(order)
    P = X[order]
    d0 = np.hypot(*(P - origin).T)
    pr = per[order]
    R = np.full((n, len(sizes), len(kinds)), np.inf)
    rows = np.arange(n)
    for a, m in enumerate(sizes):
        m = int(m)
        idx = (rows[:, None] + np.arange(m)[None, :]) % n  # arc s: positions s .. s+m-1
        seen = np.zeros((n, m), dtype=bool)
        dist = d0[idx]
        tour = np.zeros(n)
        at = np.zeros(n, dtype=np.int64)
        for _ in range(m):  # nearest neighbour from the base, every arc together
            k = np.argmin(np.where(seen, np.inf, dist), axis=1)
            tour += dist[rows, k]
            seen[rows, k] = True
            at = idx[rows, k]
            dist = np.hypot(*(P[idx] - P[at][:, None, :]).transpose(2, 0, 1))
        tour += d0[at]
        ps = np.sort(pr[idx], axis=1)
        for t, (v, swap, endurance, steps) in enumerate(kinds):
            flight = tour / v + LOOP_OVERHEAD_S + SITE_OVERHEAD_S * m
            hold = ps[:, min(max(steps - 2 - m, 0), m - 1)]
            R[:, a, t] = np.maximum((flight + swap) / hold, flight / endurance)
    return R


def _endurance(view: Scenario) -> float:
    """A UAV's endurance in seconds, +inf when it has none."""
    e = view.fleet.endurance_s
    return math.inf if e is None else float(e)


ESTIMATED_COMBOS = 2  # starts that join each base's best (then second best) cut by the estimate


def _share_ratio(X: np.ndarray, per: np.ndarray, origin: np.ndarray, view: Scenario) -> float:
    """The estimate of ``_arc_ratios`` for one share (sites X, periods ``per``) flown from ``origin`` by the UAV whose
    view is ``view``: a nearest-neighbour loop from the base at its speed, the overheads and its base's swap, over the
    share's (K − 1 − m)-th smallest period; or the flight over its endurance, if that is larger."""
    m = len(X)
    flight = _tour_m(X, origin) / view.fleet.speed_mps + LOOP_OVERHEAD_S + SITE_OVERHEAD_S * m
    hold = np.sort(per)[min(max(view.fleet.steps - 2 - m, 0), m - 1)]
    return max((flight + view.swap_total_s) / hold, flight / _endurance(view))


def _estimate(
    scen: Scenario, X: np.ndarray, per: np.ndarray, lab: np.ndarray, uav_ids: Sequence[int], origin
) -> tuple[float, float]:
    """A base's cut (``lab``: clusters over X, its sites, periods ``per``), each share flown by its own UAV
    (``_share_ratio``): (the largest ratio, the sum of ratio^ARC_POWER over the largest)."""
    origin = np.asarray(origin, dtype=float)
    r = np.asarray([_share_ratio(X[lab == c], per[lab == c], origin, scen.for_uav(uav_ids[int(c)])) for c in np.unique(lab)])
    top = float(r.max())
    return top, float(((r / top) ** ARC_POWER).sum()) if top > 0 else 0.0


ARC_STATES = 4096  # the loop-time cuts' states per position (UAVs of each kind used) at most: kinds join beyond
ARC_WORK = 2e8  # ... and sites x arc sizes x states x kinds at most (each circular start's work): kinds join beyond


def _arc_kinds(views: list[Scenario], budget: float = math.inf) -> tuple[list[int], list[tuple]]:
    """The kinds of a base's UAVs for the loop-time cuts, as ``_arc_ratios`` takes them: (speed, swap, endurance, K).
    UAVs alike in all four are one kind. While the kinds would make more than ARC_STATES states (the product of each
    kind's count + 1), or states x kinds above ``budget``, two kinds become one: first the two of one speed, swap and
    K whose endurances are closest, then the two of closest speeds; a joined kind flies as the slower, with the
    longer swap, the lesser endurance and K, so a cut never counts on more than its UAVs have. Each kind's arcs then
    go to its UAVs by their own values (``_arc_cuts``). Returns each UAV's kind and the kinds."""
    keys = [(float(v.fleet.speed_mps), float(v.swap_total_s), int(v.fleet.steps), _endurance(v)) for v in views]
    # kinds: ((speed, swap, K), endurance, members), sorted
    subs: list[tuple[tuple[float, float, int], float, list[int]]] = [
        (k, e, [q for q, kk in enumerate(keys) if kk == (*k, e)])
        for k, e in sorted({((kk[0], kk[1], kk[2]), kk[3]) for kk in keys})
    ]

    def states() -> int:
        return math.prod(len(m) + 1 for _, _, m in subs)

    while len(subs) > 1 and (states() > ARC_STATES or states() * len(subs) > budget):
        pairs = []
        for i in range(len(subs) - 1):
            (g, e, _), (h, f, _) = subs[i], subs[i + 1]
            if g == h:  # one speed, swap and K: the closest endurances
                pairs.append((0, f / e if e > 0 else math.inf, i))
            else:  # the closest speeds
                pairs.append((1, max(g[0], h[0]) / min(g[0], h[0]), i))
        _, _, i = min(pairs)
        (g, e, m), (h, f, n) = subs[i], subs[i + 1]
        subs[i] = ((min(g[0], h[0]), max(g[1], h[1]), min(g[2], h[2])), min(e, f), m + n)
        del subs[i + 1]
        subs.sort(key=lambda t: (t[0], t[1]))
    of = [0] * len(views)
    for t, (_, _, members) in enumerate(subs):
        for q in members:
            of[q] = t
    return of, [(g[0], g[1], e, g[2]) for g, e, _ in subs]


def _arc_cuts(
    scen: Scenario, X: np.ndarray, per: np.ndarray, members: list[int], uav_ids: Sequence[int], origin, lo: int, hi: int
) -> list[np.ndarray]:
    """A base's sites (``X``, periods ``per``) cut into arcs round it, one per UAV of ``members`` (clusters), sizes free
    within [lo, hi] and the arcs' estimated loops against their periods (``_arc_ratios``) as even as they go: a dynamic
    programme over the angular order that deals each arc to a kind of UAV (``_arc_kinds``) as it cuts, minimising the
    sum of ratio^ARC_POWER; each kind's arcs then go to its UAVs by their own values (``_share_ratio``, the least
    worst). Equal-count sweeps shift every later cut by one where a base's group holds a rim site of a neighbour;
    these cuts go where the loops say. One labelling per circular start (the widest gaps)."""
    n, k = len(X), len(members)
    origin = np.asarray(origin, dtype=float)
    views = [scen.for_uav(uav_ids[c]) for c in members]
    share = n / k
    smin, smax = max(lo, int(share // 2), 1), min(hi, int(math.ceil(share * 1.5)), n)
    if smin * k > n or smax * k < n:
        return []
    sizes = np.arange(smin, smax + 1)
    of, kinds = _arc_kinds(views, ARC_WORK / (n * len(sizes)))
    avail = np.bincount(of, minlength=len(kinds))
    rel = X - origin
    theta = np.arctan2(rel[:, 1], rel[:, 0])
    order = np.lexsort((np.arange(n), theta))
    R = _arc_ratios(X, per, order, sizes, origin, kinds)
    worst = float(np.nanmax(R[np.isfinite(R)])) if np.isfinite(R).any() else 1.0
    C = (R / max(worst, 1e-9)) ** ARC_POWER  # scaled: no overflow at the power
    gaps = np.diff(np.concatenate([theta[order], [theta[order[0]] + 2 * np.pi]]))
    shape = tuple(int(a) + 1 for a in avail)
    out: list[np.ndarray] = []
    for g0 in np.argsort(-gaps, kind="stable")[:ARC_STARTS]:
        s0 = int((g0 + 1) % n)
        # best[i][counts]: least cost covering the first i sites of the order (from s0) with arcs of those kinds;
        # came[i][counts]: the (start of the last arc, its kind) that got there
        best = np.full((n + 1,) + shape, np.inf)
        came_i = np.zeros((n + 1,) + shape, dtype=np.int64)
        came_t = np.zeros((n + 1,) + shape, dtype=np.int64)
        best[(0,) + (0,) * len(kinds)] = 0.0
        for i in range(n):
            cur = best[i]
            if not np.isfinite(cur).any():
                continue
            s = (s0 + i) % n
            for a, m in enumerate(sizes):
                j = i + int(m)
                if j > n:
                    break
                for t in range(len(kinds)):
                    if not np.isfinite(C[s, a, t]):
                        continue
                    src = [slice(None)] * len(kinds)
                    dst = [slice(None)] * len(kinds)
                    src[t], dst[t] = slice(0, shape[t] - 1), slice(1, shape[t])
                    cand = cur[tuple(src)] + C[s, a, t]
                    tgt = best[j][tuple(dst)]
                    better = cand < tgt
                    if better.any():
                        tgt[better] = cand[better]
                        came_i[j][tuple(dst)][better] = i
                        came_t[j][tuple(dst)][better] = t
        full = tuple(int(a) for a in avail)
        if not np.isfinite(best[(n,) + full]):
            continue
        arcs: list[list[np.ndarray]] = [[] for _ in kinds]  # each kind's arcs, as sites of X
        j, state = n, list(full)
        while j > 0:
            i, t = int(came_i[(j,) + tuple(state)]), int(came_t[(j,) + tuple(state)])
            arcs[t].append(order[(s0 + np.arange(i, j)) % n])
            state[t] -= 1
            j = i
        lab = np.empty(n, dtype=np.int64)
        for t, got in enumerate(arcs):
            mine = [q for q, o in enumerate(of) if o == t]
            if len(mine) == 1:
                lab[got[0]] = members[mine[0]]
                continue
            Rk = np.asarray([[_share_ratio(X[sel], per[sel], origin, views[q]) for q in mine] for sel in got])
            for sel, q in zip(got, _bottleneck_pairing(Rk)):
                lab[sel] = members[mine[int(q)]]
        if not any(np.array_equal(lab, o) for o in out):
            out.append(lab)
    return out


def base_start_labels(
    scen: Scenario, X: np.ndarray, uav_ids: Sequence[int], lo: int, hi: int, rng: np.random.Generator
) -> list[np.ndarray]:
    """Starts for a fleet at several bases (issue 27, docs/MODEL.md §13): every site to a base, five ways (the nearest
    by distance over the base's UAVs' speeds together, over its fastest, and alone, each base within its UAVs'
    capacity; and the least total distance with each base's share of the sites fixed by its share of the UAVs, then of
    their speeds: ``_transport_groups``), then each base's sites cut among its UAVs by the angular sweeps round it
    (``sweep_labels``), by capacity-aware K-means and, with mixed speeds, by a sweep in proportion to them, each cut
    given to the UAVs in roster order and dealt by the estimated loops (``_paired``), and by the arcs whose estimated
    loops are most even (``_arc_cuts``). The bases' cuts are joined r-th with r-th, and each base's best by the
    estimate (``_estimate``) with each other's. Last, a K-means of all sites with its clusters matched to the UAVs by
    the distance from each cluster's centre to each UAV's pad (Hungarian)."""
    from scipy.optimize import linear_sum_assignment

    N = len(uav_ids)
    bases = [b.id for b in scen.all_bases]
    of = [bases.index(scen.spec(u).base) for u in uav_ids]
    used = sorted(set(of))
    bxy = np.asarray([scen.base_xy(scen.all_bases[b]) for b in used], dtype=float)
    members = [[c for c in range(N) if of[c] == b] for b in used]
    speed = np.asarray([sum(scen.for_uav(uav_ids[c]).fleet.speed_mps for c in m) for m in members], dtype=float)
    glo = np.asarray([lo * len(m) for m in members])
    ghi = np.asarray([hi * len(m) for m in members])
    fastest = np.asarray([max(scen.for_uav(uav_ids[c]).fleet.speed_mps for c in m) for m in members], dtype=float)
    periods = scen.periods()
    out: list[np.ndarray] = []
    # Sites to bases three ways (the rim between two bases is where they differ): by distance over the base's UAVs'
    # speeds together, over its fastest UAV's speed, and by distance alone; the first with every cut, the others with
    # the cuts dealt by the estimated loops only.
    groupings: list[np.ndarray] = []
    arcs: dict[tuple[int, bytes], list[np.ndarray]] = {}
    for w in (speed / speed.mean(), fastest / fastest.mean(), np.ones(len(members))):
        grp = _assign_groups(X, bxy, w, glo, ghi)
        if not any(np.array_equal(grp, o) for o in groupings):
            groupings.append(grp)
    # ... and by the least total distance with each base's share of the sites fixed (its share of the UAVs, then of
    # their speeds): the greedy ways above fill the nearer base first and leave a rim site there that belongs to the
    # other, which a base cut to K − 2 sites a UAV has no room for.
    for w in (np.asarray([len(m) for m in members], dtype=float), speed):
        share = _shares(len(X), w, glo, ghi)
        fixed = _transport_groups(X, bxy, np.floor(share), np.ceil(share))
        if fixed is not None and not any(np.array_equal(fixed, o) for o in groupings):
            groupings.append(fixed)
    for k, group in enumerate(groupings):
        per_group: list[list[np.ndarray]] = []  # each base's candidate cuts, as clusters (its UAVs dealt to them)
        for g, m in enumerate(members):
            idx = np.flatnonzero(group == g)
            Xg = X[idx] - bxy[g]
            if len(m) == 1:
                per_group.append([np.full(len(idx), m[0], dtype=np.int64)])
                continue
            cuts = sweep_labels(Xg, len(m), lo, hi) + [ordinary_kmeans(Xg, len(m), lo, hi, rng)[0]]
            v = np.asarray([scen.for_uav(uav_ids[c]).fleet.speed_mps for c in m], dtype=float)
            if np.ptp(v) > 0:  # mixed speeds: runs in proportion to them
                cuts.append(_weighted_sweep(Xg, v, lo, hi))
            # Each cut dealt in roster order, and dealt by the estimated loops (a far or tight segment to a fast UAV).
            cands: list[np.ndarray] = []
            for cut in cuts:
                paired = _paired(scen, X[idx], periods[idx], cut, m, uav_ids, bxy[g])
                for lab in (np.asarray(m)[cut], paired) if k == 0 else (paired,):
                    if not any(np.array_equal(lab, o) for o in cands):
                        cands.append(lab)
            key = (g, idx.tobytes())  # groupings that agree on a base's sites share its loop-time cuts
            if key not in arcs:
                arcs[key] = _arc_cuts(scen, X[idx], periods[idx], m, uav_ids, bxy[g], lo, hi)
            for lab in arcs[key]:
                if not any(np.array_equal(lab, o) for o in cands):
                    cands.append(lab)
            per_group.append(cands)
        combos = [[min(r, len(c) - 1) for c in per_group] for r in range(max(len(c) for c in per_group))]
        # ... and each base's cuts by their estimate (the bases are cut independently, so the r-th cut of one base
        # and the r-th of another need not belong together): each base's best, then its second best
        ranked = []
        for g, m in enumerate(members):
            idx = np.flatnonzero(group == g)
            ranked.append(
                sorted(
                    range(len(per_group[g])),
                    key=lambda i: (_estimate(scen, X[idx], periods[idx], per_group[g][i], uav_ids, bxy[g]), i),
                )
            )
        combos += [[r[min(q, len(r) - 1)] for r in ranked] for q in range(ESTIMATED_COMBOS)]
        for combo in combos:
            lab = np.empty(len(X), dtype=np.int64)
            for g, m in enumerate(members):
                lab[group == g] = per_group[g][combo[g]]
            if not any(np.array_equal(lab, o) for o in out):
                out.append(lab)
    if len(X) * N <= KMEANS_SCREEN_MAX:
        labels, centres = ordinary_kmeans(X, N, lo, hi, rng)
        pads = np.asarray([scen.pad_xy(u) for u in uav_ids], dtype=float)
        rows, cols = linear_sum_assignment(_distances(centres, pads))
        to_uav = np.empty(N, dtype=np.int64)
        to_uav[rows] = cols
        lab = to_uav[labels]
        if not any(np.array_equal(lab, o) for o in out):
            out.append(lab)
    return out


class _Balanced:
    """The feasibility-first allocator (``allocator="balanced"``).

    1. **Start**: equal-count angular sweeps (``sweep_labels``) and, on small instances, the
       capacity-aware K-means of the paper's first step, each planned by a cheap *screening*
       planner (ACIGA with ``SCREEN_POP`` x ``SCREEN_GENERATIONS``); the best by ``_late_key`` is kept.
    2. **Repair** (screened): while UAVs miss periods, move one node (or exchange two, when the
       receiver is full) from each late UAV to one of its ``REPAIR_NEIGHBOURS`` nearest UAVs;
       moves on disjoint UAV pairs are applied together when each lowers the pair's
       (late count, overdue W) and no feasible UAV becomes late.
    3. **Full plan**: every share is planned with the full planner (the scenario's settings);
       if some UAV is still late, the repair runs again with the full planner.
    4. **Refine** (the paper's transfer rule, docs/MODEL.md §8 step 3, judged on warm-started
       routes): candidate moves between the hardest and the easiest UAVs (``_pairs``: the
       transfer moves, and for the first pair single moves of border nodes and exchanges) give
       each changed share a route warm-started from its current one (``uavplan.planning.warm``: about
       1/37 of a full planner run's time), so every candidate's figures are exact; a move is kept
       by the paper's rule (no feasible UAV becomes infeasible; the maximum deviation falls, or fewer
       UAVs are late), the best of the first pair that has one, one move a round.
    5. **Polish**: every share whose route is warm-started is planned by the full planner as well
       and the route with the lower objective J is kept; then step 4 again.

    Every figure of the returned plan is the evaluator's on the returned routes. A share's route
    is the full planner's, or a warm start's where that is lower by J (step 5), or, for a share
    changed by step 4's second pass, a warm start's; the screening planner only ranks starts
    and repairs. Results are cached per node set.
    """

    def __init__(self, full: _Search, screen: _Search, seed_shares=None) -> None:
        self.full, self.screen = full, screen
        self.seed_shares = seed_shares  # PyVRP's loops (``uavplan.planning.vrp``), or None
        full.rank = screen.rank = _fleet_key
        self.N, self.X, self.ids = full.N, full.X, full.ids
        self.lo, self.hi = full.lo, full.hi
        self.stats = {
            "start_candidates": 0,
            "repair_moves": 0,
            "repair_rounds": 0,
            "screen_runs": 0,
            "refine_rounds": 0,
            "refine_kept": 0,
        }

    def _eval(self, search: _Search, labels_list: list[np.ndarray]) -> list[_Alloc]:
        """Plan every allocation's clusters in one batch, then read them from the cache."""
        search.engine.plan([cs for lab in labels_list for cs in enumerate(_sets(self.ids, lab, self.N))], search.iteration)
        return [search.evaluate(lab) for lab in labels_list]

    def start(self, rng: np.random.Generator) -> _Alloc:
        scen = self.full.engine.scen
        if scen.multi:
            cands = base_start_labels(scen, self.X, self.full.engine.uav_ids, self.lo, self.hi, rng)
        else:
            cands = sweep_labels(self.X, self.N, self.lo, self.hi)
        if len(self.X) * self.N <= KMEANS_SCREEN_MAX and not scen.multi:
            cands.append(ordinary_kmeans(self.X, self.N, self.lo, self.hi, rng)[0])
        if self.seed_shares is not None:
            from uavplan.planning.vrp import crew_labels, crew_split, vrp_labels, vrp_orders

            shares = self.seed_shares
            if scen.multi:  # one loop per UAV, from its own base (vrp_crew_shares)
                shares = crew_split(scen, shares, self.lo)
                lab = None if shares is None else crew_labels(scen, shares, self.lo, self.hi)
            else:
                lab = vrp_labels(scen, shares, self.N, self.lo, self.hi)
            if lab is not None and shares is not None:
                orders = vrp_orders(shares, self.N)
                if orders is not None:  # PyVRP's own loops (loop c is cluster c): both planners start from them as they are
                    sets = _sets(self.ids, lab, self.N)
                    for c, order in enumerate(orders):
                        for search in (self.full, self.screen):
                            search.engine.keep_route(c, sets[c], order, algorithm="pyvrp")
                cands.append(lab)
                self.stats["pyvrp_seed"] = 1
        self.stats["start_candidates"] = len(cands)
        allocs = self._eval(self.screen, cands)
        return min(allocs, key=_late_key)

    def _centres(self, labels: np.ndarray) -> np.ndarray:
        return _centroids(self.X, labels, self.N)

    def _repair_moves(self, alloc: _Alloc) -> list[tuple[int, int, np.ndarray]]:
        labels = alloc.labels
        centres = self._centres(labels)
        counts = np.bincount(labels, minlength=self.N)
        out = []
        late = [c for c in range(self.N) if not alloc.feasible[c]]
        for h in sorted(late, key=lambda c: (-alloc.results[c].overdue, c)):
            d = np.sqrt(((centres - centres[h]) ** 2).sum(axis=1))
            d[h] = np.inf
            near = [int(v) for v in np.argsort(d, kind="stable")[:REPAIR_NEIGHBOURS] if np.isfinite(d[v])]
            for e in near + [v for v in self._other_bases(h, d) if v not in near]:
                if counts[h] > self.lo and counts[e] < self.hi:
                    lab = self.full._move(alloc, h, e, 1)
                    if lab is not None:
                        out.append((h, e, lab))
                # An exchange keeps both sizes: h's node nearest e's centre for e's node nearest h's centre.
                mh = np.flatnonzero(labels == h)
                me = np.flatnonzero(labels == e)
                if len(mh) and len(me):
                    a = mh[np.argmin(((self.X[mh] - centres[e]) ** 2).sum(axis=1))]
                    b = me[np.argmin(((self.X[me] - centres[h]) ** 2).sum(axis=1))]
                    lab = labels.copy()
                    lab[a], lab[b] = e, h
                    out.append((h, e, lab))
            for e in self._share_swaps(h):  # several bases (issue 27): h's whole share for a faster UAV's at its base
                lab = labels.copy()
                lab[labels == h], lab[labels == e] = e, h
                out.append((h, e, lab))
        return out

    def _other_bases(self, h: int, d: np.ndarray) -> list[int]:
        """With a roster: for each base other than cluster ``h``'s, its cluster nearest ``h``'s (``d``: centroid
        distances), so a late UAV's rim sites may go to another base's UAV; [] without a roster."""
        scen = self.full.engine.scen
        if not scen.multi:
            return []
        ids = self.full.engine.uav_ids
        base = [scen.spec(u).base for u in ids]
        best: dict[str, int] = {}
        for e in np.argsort(d, kind="stable"):
            e = int(e)
            if e != h and np.isfinite(d[e]) and base[e] != base[h] and base[e] not in best:
                best[base[e]] = e
        return list(best.values())

    def _share_swaps(self, h: int) -> list[int]:
        """The clusters whose UAV flies from cluster ``h``'s base with other values (speed, swap, timing): with a roster,
        a late share may fit a faster UAV there; [] without a roster."""
        scen = self.full.engine.scen
        if not scen.multi:
            return []
        ids = self.full.engine.uav_ids
        me = scen.for_uav(ids[h])
        key = (me.fleet.speed_mps, me.swap_total_s, me.fleet.endurance_s, me.timing.name)
        out = []
        for e in range(self.N):
            v = scen.for_uav(ids[e])
            if (
                e != h
                and v.base.id == me.base.id
                and (v.fleet.speed_mps, v.swap_total_s, v.fleet.endurance_s, v.timing.name) != key
            ):
                out.append(e)
        return out

    def repair(self, search: _Search, alloc: _Alloc, rounds: int) -> _Alloc:
        """Screened (or, after the full plan, full) repair rounds; returns the best allocation by ``_late_key``."""
        for _ in range(rounds):
            if alloc.feasible.all():
                break
            moves = self._repair_moves(alloc)
            if not moves:
                break
            search.iteration += 1
            self.stats["repair_rounds"] += 1
            cands = self._eval(search, [lab for _, _, lab in moves])
            scored = []
            for (h, e, lab), cand in zip(moves, cands):
                if (alloc.feasible & ~cand.feasible).any() and cand.feasible[[h, e]].sum() <= alloc.feasible[[h, e]].sum():
                    continue  # a feasible UAV becomes late and the pair gains nothing
                before = (int((~alloc.feasible[[h, e]]).sum()), alloc.results[h].overdue + alloc.results[e].overdue)
                after = (int((~cand.feasible[[h, e]]).sum()), cand.results[h].overdue + cand.results[e].overdue)
                if after < before and not (alloc.feasible & ~cand.feasible)[[c for c in range(self.N) if c not in (h, e)]].any():
                    scored.append((after[0] - before[0], after[1] - before[1], h, e, lab))
            scored.sort(key=lambda t: (t[0], t[1], t[2], t[3]))
            used: set[int] = set()
            labels = alloc.labels.copy()
            applied = 0
            for _, _, h, e, lab in scored:
                if h in used or e in used:
                    continue
                changed = np.flatnonzero(lab != alloc.labels)
                labels[changed] = lab[changed]
                used |= {h, e}
                applied += 1
            if not applied:
                break
            new = self._eval(search, [labels])[0]
            if _late_key(new) >= _late_key(alloc):  # the moves together did not help: take the best single one
                new = self._eval(search, [scored[0][4]])[0]
                applied = 1
                if _late_key(new) >= _late_key(alloc):
                    break
            self.stats["repair_moves"] += applied
            alloc = new
            search.consider(alloc)
        return alloc

    def _refine_candidates(self, alloc: _Alloc, hard: int, easy: int, first: bool) -> list[np.ndarray]:
        """Moves between ``hard`` and ``easy``: the paper's transfer moves (``transfer_nodes`` nodes,
        then one, both directions) and, for the first pair, single moves of the donor's
        ``REFINE_BORDER`` nodes nearest the receiver and exchanges of border nodes."""
        full = self.full
        out: list[np.ndarray] = []

        def add(lab: np.ndarray | None) -> None:
            if lab is not None and not np.array_equal(lab, alloc.labels) and not any(np.array_equal(lab, c) for c in out):
                out.append(lab)

        for size in dict.fromkeys((full.pl.transfer_nodes, 1)):
            for lab in full._candidates(alloc, hard, easy, size, True):
                add(lab)
        if not first:
            return out
        labels = alloc.labels
        counts = np.bincount(labels, minlength=self.N)
        border = {}
        for a, b in ((hard, easy), (easy, hard)):
            ma, mb = np.flatnonzero(labels == a), np.flatnonzero(labels == b)
            if not len(ma) or not len(mb):
                return out
            # distance of each of a's nodes to b's nearest node
            d = np.sqrt(((self.X[ma][:, None, :] - self.X[mb][None, :, :]) ** 2).sum(axis=2)).min(axis=1)
            border[a] = ma[np.lexsort((ma, d))[:REFINE_BORDER]]
        for a, b in ((hard, easy), (easy, hard)):
            if counts[a] > self.lo and counts[b] < self.hi:
                for v in border[a]:
                    lab = labels.copy()
                    lab[v] = b
                    add(lab)
        for u in border[hard][:2]:
            for v in border[easy][:2]:
                lab = labels.copy()
                lab[u], lab[v] = easy, hard
                add(lab)
        return out

    def refine(self, alloc: _Alloc, rounds: int) -> _Alloc:
        """Balance by warm-started routes: the paper's transfer rule (no feasible UAV becomes late;
        the maximum deviation falls, or fewer UAVs are late), each candidate's changed shares given
        a warm-started route from their current ones (``uavplan.planning.warm``), so every candidate's figures
        are exact; pairs tried in ``_pairs`` order, the first pair with a kept move ends the round."""
        full = self.full
        for _ in range(rounds):
            self.stats["refine_rounds"] += 1
            full.iteration += 1
            kept = None
            pairs = full._pairs(alloc)
            # The narrow moves of every pair, the first pair's wide moves first; then the others' wide moves.
            tries = [(h, e, i == 0) for i, (h, e) in enumerate(pairs)] + [(h, e, True) for h, e in pairs[1:]]
            for h, e, wide in tries:
                cands = self._refine_candidates(alloc, h, e, wide)
                if not cands:
                    continue
                items: list[tuple[int, tuple[int, ...], tuple[int, ...]]] = []
                slots: list[tuple[np.ndarray, list[int], int]] = []
                for lab in cands:
                    sets = _sets(self.ids, lab, self.N)
                    changed = [c for c in range(self.N) if sets[c] != alloc.results[c].nodes]
                    slots.append((lab, changed, len(items)))
                    items += [(c, sets[c], alloc.results[c].route) for c in changed]
                res = full.engine.warm(items, full.iteration)
                if not alloc.feasible.all():
                    # A UAV is late: a share the warm start leaves late gets a full planner run as well
                    # (the lower J kept), since meeting every period comes first.
                    late = [(c, nodes) for (c, nodes, _), r in zip(items, res) if not r.feasible]
                    if late:
                        full.engine.plan(late, full.iteration, over_warm=True)
                        res = full.engine.warm(items, full.iteration)
                for lab, changed, at in slots:
                    results = list(alloc.results)
                    for j, c in enumerate(changed):
                        results[c] = res[at + j]
                    cand = _Alloc(lab.copy(), tuple(results))
                    full.consider(cand)
                    if (alloc.feasible & ~cand.feasible).any():
                        continue
                    fewer_late = int((~cand.feasible).sum()) < int((~alloc.feasible).sum())
                    if fewer_late or cand.max_deviation < alloc.max_deviation - IMPROVE_TOL:
                        if kept is None or cand.key < kept.key:
                            kept = cand
                if kept is not None:
                    break
            full.history.append(full.best.max_deviation)
            full.tick()
            if kept is None:
                break
            alloc = kept
            self.stats["refine_kept"] += 1
        return alloc

    def finish(self, alloc: _Alloc) -> _Alloc:
        """Refine, polish, refine: ``refine`` rounds; then every share whose route is warm-started is
        also planned by the full planner and the route with the lower objective J kept; then
        ``refine`` again from there (the polish moves C, so a move may pay again)."""
        full = self.full
        alloc = self.refine(alloc, REFINE_ROUNDS)
        if not any(r.algorithm in _REPLANNED for r in alloc.results):
            return alloc
        full.iteration += 1
        res = full.engine.plan(list(enumerate(_sets(self.ids, alloc.labels, self.N))), full.iteration, over_warm=True)
        alloc = _Alloc(alloc.labels, tuple(res))
        full.consider(alloc)
        return self.refine(alloc, REFINE_ROUNDS)

    def run(self, rng: np.random.Generator, probe: bool = False) -> _Alloc | None:
        """The search; ``probe``: stop after the screened start and repair when they leave a UAV late (None)."""
        full, screen = self.full, self.screen
        alloc = self.start(rng)
        alloc = self.repair(screen, alloc, REPAIR_ROUNDS)
        if probe and not alloc.feasible.all():
            screen.consider(alloc)
            return None
        full.tick()
        falloc = full.evaluate(alloc.labels)
        full.consider(falloc)
        full.history.append(falloc.max_deviation)
        if not falloc.feasible.all():
            falloc = self.repair(full, falloc, REPAIR_ROUNDS)
        full.tick()
        if self.N > 1:
            self.finish(full.best)
        self.stats["screen_runs"] = screen.engine.runs
        self.stats["warm_runs"] = full.engine.warm_runs
        full.stats.update(self.stats)
        return full.best


def _screen_scenario(scen: Scenario) -> Scenario:
    pl = scen.planner
    return scen.replace(
        planner=replace(pl, pop_size=min(pl.pop_size, SCREEN_POP), generations=min(pl.generations, SCREEN_GENERATIONS))
    )


def _total_ticks(pl, allocator: str) -> int:
    if allocator == "balanced":
        return 2 + 2 * REFINE_ROUNDS
    return 1 + (pl.max_reweight + pl.max_iter2 if allocator == "improved" else 0)


def _finish(scen: Scenario, search: _Search, seed: int, allocator: str, t0: float, extra: dict[str, Any]) -> Plan:
    best = search.best
    alg = next((r.algorithm for r in best.results if r.algorithm not in ("kept", "warm")), "aciga")
    name = {"improved": "improved-kmeans", "kmeans": "kmeans", "balanced": "balanced"}[allocator] + "+" + alg
    if not search.history or search.history[-1] != best.max_deviation:
        search.history.append(best.max_deviation)  # the last entry is always the plan's own
    if search.progress and search.done < search.total:
        search.progress(search.total, search.total)
    info = {
        "allocator": allocator,
        "uavs": search.N,
        "iterations": search.iteration + 1,
        **search.stats,
        "planner_runs": search.engine.runs,
        "omega": [float(v) for v in getattr(search, "omega", np.full(search.N, scen.planner.omega0))],
        "planner": {
            "pop_size": scen.planner.pop_size,
            "generations": scen.planner.generations,
            "operators": scen.planner.operators,
        },
        **extra,
    }
    if scen.multi:  # how many UAVs each base flies (issue 27)
        info["bases"] = {b.id: sum(1 for s in scen.roster if s.base == b.id) for b in scen.all_bases}
    return build_plan(
        scen,
        [(r.nodes, r.route) for r in best.results],
        seed=seed,
        algorithm=name,
        history=search.history,
        runtime_s=time.perf_counter() - t0,
        steps=scen.fleet.steps,
        extra=info,
        uav_ids=search.engine.uav_ids,
    )


# --------------------------------------------------------------------------- public API


def balance(
    scenario: Scenario,
    *,
    uavs: int | None = None,
    allocator: str = "balanced",
    seed: int | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
    planner: Planner | None = None,
    _seed_shares: Any = None,
    _probe: bool = False,
) -> Plan:
    """Split the scenario's nodes over ``uavs`` UAVs (default: ``[fleet] uavs``) and plan each UAV's path.

    ``allocator``: ``"balanced"`` (default: the feasibility-first allocator, ``_Balanced``,
    docs/MODEL.md §10), ``"improved"`` (docs/MODEL.md §8, as published) or ``"kmeans"`` (the
    ordinary baseline). ``seed``
    defaults to ``[planner] seed``; ``workers`` to ``[planner] workers`` (0 = all cores, 1 =
    in-process). ``planner(problem, rng, params)`` plans one cluster (default
    ``uavplan.planning.aciga.solve_params``). The returned plan may be infeasible: ``plan.feasible`` and
    ``plan.failures`` say which UAVs miss which periods by how much. Raises ``ScenarioError`` when no
    partition can exist (too many UAVs for the nodes, or too few for ``K − 2`` nodes each).
    """
    if allocator not in ALLOCATORS:
        raise ScenarioError(f"allocator must be one of {', '.join(ALLOCATORS)}, got {allocator!r}")
    t0 = time.perf_counter()
    N = scenario.fleet.uavs if uavs is None else int(uavs)
    if N <= 0:
        raise ScenarioError(f"uavs must be > 0, got {N}")
    scen = scenario if N == scenario.fleet.uavs else scenario.replace(fleet=replace(scenario.fleet, uavs=N))
    if scenario.multi and (N != len(scenario.roster)):  # a fleet of another size: spread over the bases (issue 27)
        from uavplan.model.scenario import choose_crew

        scen = scenario.with_crew(choose_crew(scenario, N))
    ids = scen.uav_ids()
    _check_fleet(scen, N, scen.source or scen.name)
    seed = _check_seed(scen.planner.seed if seed is None else seed)
    if allocator == "balanced":
        w = resolve_workers(workers, scen)
        shares = _seed_shares
        if shares is None and scen.fleet.per_uav_steps and N > 1:
            from uavplan.planning.vrp import vrp_crew_shares, vrp_shares

            shares = vrp_crew_shares(scen, seed=seed) if scen.multi else vrp_shares(scen, vehicles=N, seed=seed)
        with (
            _Engine(scen, seed, w, planner, ids) as engine,
            _Engine(_screen_scenario(scen), seed, w, planner, ids) as cheap,
        ):
            search = _Search(engine, N, progress, _total_ticks(scen.planner, allocator))
            screen = _Search(cheap, N, None, 0)
            if _Balanced(search, screen, shares).run(np.random.default_rng(seed), probe=_probe) is None:
                # ``_probe`` (min_fleet's sizes below a feasible one): the screened search left a UAV late, so the full
                # search is not run; the plan is the screening planner's (its figures are exact for its routes).
                return _finish(scen, screen, seed, allocator, t0, {"screened": True})
            return _finish(scen, search, seed, allocator, t0, {})
    with _Engine(scen, seed, resolve_workers(workers, scen), planner, ids) as engine:
        search = _Search(engine, N, progress, _total_ticks(scen.planner, allocator))
        rng = np.random.default_rng(seed)
        labels, centres = ordinary_kmeans(search.X, N, search.lo, search.hi, rng)
        alloc = search.evaluate(labels)
        search.consider(alloc)
        search.history.append(alloc.max_deviation)
        search.tick()
        if allocator == "improved":
            omega = np.full(N, scen.planner.omega0)
            alloc = search.reweight(alloc, centres, omega)
            search.transfer(search.best)
        return _finish(scen, search, seed, allocator, t0, {})


def _check_seed(seed) -> int:
    seed = int(seed)
    if seed < 0:
        raise ScenarioError(f"seed must be >= 0, got {seed}")
    return seed


def fleet_bounds(scenario: Scenario) -> tuple[int, int]:
    """(lower, upper) fleet sizes worth trying: ``ceil(n / (K − 2))`` .. ``n // min_size``."""
    lo, hi = size_bounds(scenario.fleet.steps, scenario.fleet.per_uav_steps)
    n = len(scenario.nodes)
    return max(1, math.ceil(n / hi)), max(1, n // lo)


def min_fleet(
    scenario: Scenario,
    *,
    allocator: str = "balanced",
    seed: int | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
    planner: Planner | None = None,
    max_uavs: int | None = None,
) -> tuple[int, Plan]:
    """The smallest fleet size with a feasible plan, and that plan (for ``--uavs auto``).

    The lower bound is the larger of ``ceil(n / (K − 2))`` and the proved bound of
    ``uavplan.planning.bounds.fleet_lower_bound`` (docs/MODEL.md §11). Under per-UAV steps with the
    balanced allocator, PyVRP's single-visit fleet (``uavplan.planning.vrp``) is asked first: when
    it is feasible and above the bound, its size is tried first (from its loops) and then smaller
    sizes downwards until one misses periods (``not_tried_below``). Otherwise it tries N from the
    lower bound upward (to ``max_uavs``, default the most UAVs the nodes can fill). When no size gives a feasible plan, returns the largest size tried
    and its (infeasible) plan: check ``plan.feasible``. ``plan.extra["fleet_search"]`` lists each
    attempt (``tried``), the bounds and whether a feasible size was ``found``.
    """
    from uavplan.planning.bounds import fleet_lower_bound

    lo, hi = fleet_bounds(scenario)
    try:
        proved = fleet_lower_bound(scenario)  # docs/MODEL.md §11: no size below it can be feasible
    except ValueError:  # a period within min_slack_s: nothing to prove; the search itself says what fails
        proved = None
    if proved is not None:
        lo = max(lo, min(proved.min_uavs, hi))
    if max_uavs is not None:
        hi = min(hi, int(max_uavs))
    if scenario.multi:  # the bases hold at most their max_uavs (and, with [[uavs]], the UAVs listed there)
        from uavplan.model.scenario import base_caps

        hi = min(hi, sum(base_caps(scenario)))
    if hi < lo:
        raise ScenarioError(
            f"{scenario.source or scenario.name}: no fleet size fits {len(scenario.nodes)} nodes with steps = {scenario.fleet.steps}"
        )
    vrp = None
    if allocator == "balanced" and scenario.fleet.per_uav_steps and not scenario.multi:
        from uavplan.planning.vrp import vrp_shares

        vrp = vrp_shares(scenario, seed=_check_seed(scenario.planner.seed if seed is None else seed))
    # With PyVRP's feasible single-visit fleet N_vrp above the bound, its size is tried first (its loops are a
    # feasible start), then smaller sizes downwards until one fails: searching upwards from the bound would plan every
    # hopeless size in full first (recipe-200 at K = 40: 6 and 7 before 8, 12 minutes). Otherwise upwards from the bound.
    down = vrp is not None and vrp.feasible and lo < vrp.uavs <= hi
    order = list(range(vrp.uavs, lo - 1, -1)) if down and vrp is not None else list(range(lo, hi + 1))
    tried = []
    plan = None
    best = None
    for n in order:
        shares = vrp if vrp is not None and vrp.uavs == n else None
        for crew in _spreads(scenario, n) if scenario.multi else [None]:
            if crew is not None and plan is not None and plan.feasible:
                break
            if crew is not None:
                crew = crew(plan)  # the next spread over the bases, from the last one's late UAVs
                if crew is None:
                    break
            plan = balance(
                scenario if crew is None else scenario.with_crew(crew),
                uavs=n,
                allocator=allocator,
                seed=seed,
                workers=workers,
                progress=progress,
                planner=planner,
                _seed_shares=shares,
                _probe=down and n < order[0],  # below PyVRP's feasible fleet: screened first, in full only if that works
            )
            tried.append(
                {
                    "uavs": n,
                    "feasible": plan.feasible,
                    "max_deviation": _fin(plan.max_deviation),
                    "max_difficulty": _fin(plan.max_difficulty),
                    "late_uavs": len({f.uav for f in plan.failures}),
                    "why": "" if plan.feasible else failure_summary(plan.failures, limit=1),
                }
                | ({"screened": True} if plan.extra.get("screened") else {})
                | ({"bases": plan.extra["bases"]} if "bases" in plan.extra else {})
            )
        assert plan is not None  # every size plans at least its first spread
        if down:
            if not plan.feasible:
                break
            best = (n, plan)
        elif plan.feasible:
            break
    if down and best is not None:
        n, plan = best
    assert plan is not None  # lo <= hi: at least one size was tried
    K = scenario.fleet.steps
    below = ""
    if lo > 1:
        below = (
            proved.text  # "no plan with fewer than N UAVs exists (window bound: …)"
            if proved is not None and proved.min_uavs >= lo and proved.argument != "capacity"
            else f"fewer than {lo} UAVs cannot carry {len(scenario.nodes)} nodes with steps = {K} (at most {K - 2} nodes each)"
        )
    search = {
        "lower_bound": lo,
        "lower_bound_argument": proved.argument if proved is not None and proved.min_uavs >= lo else "capacity",
        "upper_bound": hi,
        "below_lower_bound": below,
        "tried": tried,
        "found": plan.feasible,
        "order": "down from PyVRP's fleet" if down else "up from the lower bound",
    }
    last = int(tried[-1]["uavs"])  # type: ignore[arg-type]
    if down and not tried[-1]["feasible"] and last > lo:
        search["not_tried_below"] = last  # a smaller fleet than a failed one was not searched
    if vrp is not None:  # PyVRP's single-visit fleet: the seed of that size's search
        search["pyvrp"] = {"uavs": vrp.uavs, "feasible": vrp.feasible, "loop_limit_s": vrp.limit_s}
    return n, replace(plan, extra={**plan.extra, "fleet_search": search})


SPREAD_TRIES = 3  # spreads of one fleet size over the bases tried by ``min_fleet``: the work's, then moves


def _spreads(scenario: Scenario, n: int):
    """The spreads of ``n`` UAVs over a roster's bases that ``min_fleet`` tries, each a function of the last plan
    (None before the first): the bases' work (``choose_crew``); then, while the last plan leaves UAVs late, one UAV
    moved to the base with the most late UAVs from the base whose UAVs have the most slack (within its places)."""
    from uavplan.model.scenario import base_caps, base_demand, crew_of
    from uavplan.model.roster import spread

    caps = base_caps(scenario)
    ids = [b.id for b in scenario.all_bases]
    state: dict[str, Any] = {"counts": None, "seen": []}

    def first(_plan):
        counts = spread(base_demand(scenario), n, caps, scenario.source or scenario.name)
        state["counts"] = counts
        state["seen"].append(tuple(counts))
        return crew_of(scenario, counts)

    def moved(plan):
        if plan is None or plan.feasible or state["counts"] is None:
            return None
        base_of = {u.id: ids.index(plan.aircraft[u.id]["base"]) for u in plan.uavs if u.id in plan.aircraft}
        late: dict[int, int] = {}
        for f in plan.failures:
            b = base_of.get(f.uav)
            if b is not None:
                late[b] = late.get(b, 0) + 1
        if not late:
            return None
        to = max(late, key=lambda b: (late[b], -b))
        counts = list(state["counts"])
        C = {b: [u.difficulty for u in plan.uavs if base_of.get(u.id) == b] for b in range(len(ids))}
        donors = [b for b in range(len(ids)) if b != to and counts[b] > 1 and b not in late]
        if counts[to] >= caps[to] or not donors:
            return None
        frm = min(donors, key=lambda b: (max(C[b]) if C[b] else 0.0, b))
        counts[frm] -= 1
        counts[to] += 1
        if tuple(counts) in state["seen"]:
            return None
        state["counts"] = counts
        state["seen"].append(tuple(counts))
        return crew_of(scenario, counts)

    return [first] + [moved] * (SPREAD_TRIES - 1)


def least_steps(
    scenario: Scenario,
    *,
    uavs: int | None = None,
    allocator: str = "balanced",
    seed: int | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
    planner: Planner | None = None,
    max_steps: int | None = None,
) -> tuple[int, Plan]:
    """The least steps per cycle K with a feasible plan for ``uavs`` UAVs, and that plan (``plan --steps auto``).

    Starts at the least K that holds the largest share once (``scenario.min_steps``) and plans the
    whole fleet at each K tried. A plan that misses periods is tried again with as many more steps
    as its worst UAV has late sites (one more visit for each), up to ``max_steps`` (default: room
    for every site of the largest share three times); when that jump finds a feasible K, the ones
    it jumped over are tried downwards, so the K returned is the least that worked. More steps cannot help a cycle over the
    endurance, so the search stops at the first plan whose only misses are endurance ones. When no
    K gives a feasible plan, returns the last K tried and its (infeasible) plan: check
    ``plan.feasible``. ``plan.extra["steps_search"]`` lists each attempt (``tried``), the bounds
    and whether a feasible K was ``found``.
    """
    N = scenario.fleet.uavs if uavs is None else int(uavs)
    n = len(scenario.nodes)
    lo = min_steps(n, N)
    share = math.ceil(n / max(1, N))
    hi = 3 * share + 2 if max_steps is None else max(lo, int(max_steps))
    tried = []
    K = lo
    while True:
        scen = scenario.replace(fleet=replace(scenario.fleet, steps=K))
        plan = balance(scen, uavs=N, allocator=allocator, seed=seed, workers=workers, progress=progress, planner=planner)
        late: dict[int, set[int]] = {}
        for f in plan.failures:
            if f.node is not None:
                late.setdefault(f.uav, set()).add(f.node)
        tried.append(
            {
                "steps": K,
                "feasible": plan.feasible,
                "max_deviation": _fin(plan.max_deviation),
                "late_uavs": len({f.uav for f in plan.failures}),
                "why": "" if plan.feasible else failure_summary(plan.failures, limit=1),
            }
        )
        if plan.feasible or not late or K >= hi:
            break
        K = min(hi, K + max(len(v) for v in late.values()))
    below = int(tried[-2]["steps"]) if len(tried) > 1 else K  # type: ignore[arg-type]
    if plan.feasible and K - below > 1:
        # The jump may have passed a smaller K that also works: try those below it, down to the last infeasible one.
        best_K, best = K, plan
        for k in range(K - 1, below, -1):
            scen = scenario.replace(fleet=replace(scenario.fleet, steps=k))
            p = balance(scen, uavs=N, allocator=allocator, seed=seed, workers=workers, progress=progress, planner=planner)
            tried.append(
                {
                    "steps": k,
                    "feasible": p.feasible,
                    "max_deviation": _fin(p.max_deviation),
                    "late_uavs": len({f.uav for f in p.failures}),
                    "why": "" if p.feasible else failure_summary(p.failures, limit=1),
                }
            )
            if not p.feasible:
                break
            best_K, best = k, p
        K, plan = best_K, best
    search = {
        "lower_bound": lo,
        "upper_bound": hi,
        "tried": tried,
        "found": plan.feasible,
        "endurance": not plan.feasible and not late,
    }
    return K, replace(plan, extra={**plan.extra, "steps_search": search})


def _fin(v: float) -> float | None:
    return v if math.isfinite(v) else None


def replan(
    plan: Plan,
    scenario: Scenario,
    lost: Sequence[int],
    *,
    seed: int | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
    planner: Planner | None = None,
    steps: int | None = None,
    allocator: str = "balanced",
    names: OptionNames = NAMES,
) -> Plan:
    """Rebalance the nodes of the ``lost`` UAVs over the survivors.

    ``allocator="balanced"`` (default) follows the assignment below with the balanced allocator's
    screened repair, refine and polish (``_Balanced``, phase "balanced"); ``"improved"`` with the
    paper's transfer rounds and improved loop (the phases below).

    ``steps`` (K) replaces the plan's for the new plan (more steps let a UAV revisit its tightest
    nodes); the survivors' routes are then planned again rather than kept.

    Phase "assign": the lost nodes go to the survivors (nearest centre, scaled by eq. 16a with
    weights from the survivors' difficulty levels, capacity-aware) while every survivor keeps its
    nodes; UAVs whose node set does not change keep their route exactly. If that meets every
    period with a maximum deviation below ε, it stands. Otherwise phase "transfer" runs the
    transfer rounds from there (each move touches two UAVs only), and if that is still not
    balanced, phase "full" runs the whole improved loop; the best allocation seen is kept.

    Survivors keep their ids from ``plan`` (so UAV 3 stays UAV 3 when UAV 2 is lost).
    ``plan.feasible`` says whether every period can still be met; ``plan.extra`` records the lost
    UAVs, the kept routes and where each lost node went. Messages name the steps choice as
    ``names.steps`` says (the CLI: ``--steps``).
    """
    if allocator not in ("balanced", "improved"):
        raise ScenarioError(f"replan: allocator must be 'balanced' or 'improved', got {allocator!r}")
    t0 = time.perf_counter()
    lost, survivors, scen = _replan_fleet(plan, scenario, lost, steps, names)
    M = len(survivors)
    seed = _check_seed(plan.seed if seed is None else seed)
    pl = scen.planner
    ids = [u.id for u in survivors]
    with _Engine(scen, seed, resolve_workers(workers, scen), planner, ids) as engine:
        search = _Search(engine, M, progress, 1 + 2 * pl.max_iter2 + pl.max_reweight)
        index = {nid: j for j, nid in enumerate(scen.node_ids)}
        alloc, omega = _assign_lost(engine, search, survivors, scen, index)
        balanced = lambda a: bool(a.feasible.all()) and a.max_deviation < pl.epsilon  # noqa: E731
        phase = "assign"
        if allocator == "balanced" and not balanced(alloc):
            phase = "balanced"
            _replan_balanced(search, alloc, scen, seed, engine.workers, planner, ids)
        elif allocator != "balanced" and not balanced(alloc):
            phase = "transfer"
            search.transfer(alloc)
            if not balanced(search.best):
                phase = "full"
                search.reweight(search.best, _centroids(search.X, search.best.labels, M), omega)
                search.transfer(search.best)
        best = search.best
        new_plan = _finish(scen, search, seed, "balanced" if allocator == "balanced" else "improved", t0, {})
    # Cluster c is survivor c throughout the search, and the plan carries the survivors' ids.
    kept = [u.id for c, u in enumerate(survivors) if best.results[c].iteration == -1]
    lost_nodes = sorted(nid for u in plan.uavs if u.id in lost for nid in u.nodes)
    where = {str(nid): survivors[int(best.labels[index[nid]])].id for nid in lost_nodes}
    extra = {
        **new_plan.extra,
        "replan": {
            "from_algorithm": plan.algorithm,
            "lost": lost,
            "survivors": [u.id for u in survivors],
            "kept_routes": kept,
            "lost_nodes_to": where,
            "phase": phase,
        },
    }
    return replace(new_plan, extra=extra, algorithm="replan+" + new_plan.algorithm)


def _replan_fleet(
    plan: Plan, scenario: Scenario, lost: Sequence[int], steps: int | None, names: OptionNames
) -> tuple[list[int], list, Scenario]:
    """The lost ids (sorted, checked), the surviving UAVs, and the scenario for them (their count, K)."""
    ids = [u.id for u in plan.uavs]
    lost = sorted(set(int(v) for v in lost))
    if not lost:
        raise PlanError("replan: name at least one lost UAV")
    unknown = [v for v in lost if v not in ids]
    if unknown:
        raise PlanError(f"replan: the plan has no UAV {unknown[0]} (UAVs: {', '.join(map(str, ids))})")
    survivors = [u for u in plan.uavs if u.id not in lost]
    if not survivors:
        raise InfeasibleError(f"replan: every UAV of the plan is lost ({', '.join(map(str, lost))}); nothing can fly the nodes")
    M = len(survivors)
    K = int(steps) if steps is not None else (plan.steps or scenario.fleet.steps)
    if K < 3:
        raise ScenarioError(f"replan: steps must be >= 3, got {K}")
    if K != scenario.fleet.steps:
        scenario = scenario.replace(fleet=replace(scenario.fleet, steps=K))
    if scenario.multi:  # the survivors at their own bases, on their own pads (issue 27)
        alive = {u.id for u in survivors}
        scen = scenario.with_crew([s for s in scenario.roster if s.id in alive])
        scen = scen.replace(fleet=replace(scen.fleet, layout_uavs=scenario.fleet.layout_uavs))
    else:
        scen = scenario.replace(fleet=replace(scenario.fleet, uavs=M))
    lo, hi = size_bounds(scen.fleet.steps, scen.fleet.per_uav_steps)
    n = len(scen.nodes)
    if n > M * hi:
        raise InfeasibleError(
            f"replan: {M} surviving UAV(s) cannot carry {n} nodes: with steps = {scen.fleet.steps} one UAV flies at most {hi} nodes; "
            f"try {names.steps} {math.ceil(n / M) + 2} or more (no scenario edit needed), or keep more UAVs flying"
        )
    if n < M * lo:  # pragma: no cover - survivors held >= lo nodes each before
        raise InfeasibleError(f"replan: {n} nodes cannot give each of {M} UAVs {lo} nodes")
    return lost, survivors, scen


def _assign_lost(engine: "_Engine", search: "_Search", survivors: list, scen: Scenario, index: dict[int, int]):
    """Phase "assign": every survivor keeps its nodes (and its route when K is unchanged); the lost
    nodes go to the nearest survivor centre, scaled by eq. 16a, capacity-aware. Returns that
    allocation (already considered by ``search``) and the weights ω it used."""
    pl = scen.planner
    M, n = len(survivors), len(scen.nodes)
    lo, hi = size_bounds(scen.fleet.steps, scen.fleet.per_uav_steps)
    fixed = np.full(n, -1, dtype=np.int64)
    kept_res = []
    for c, u in enumerate(survivors):
        for nid in u.nodes:
            fixed[index[nid]] = c
        if len(u.route) == scen.fleet.steps - 2 or (scen.fleet.per_uav_steps and len(u.route) <= scen.fleet.steps - 2):
            kept_res.append(engine.keep_route(c, u.nodes, u.route))
        else:  # --steps changed K (below this route's, when per UAV): the survivor's own nodes are planned again
            kept_res.append(engine.plan([(c, u.nodes)], 0)[0])
    C = np.array([r.difficulty for r in kept_res])
    omega = update_weights(np.full(M, pl.omega0), C, pl.p, OMEGA_FLOOR * pl.omega0)
    centres = np.array([search.X[fixed == c].mean(axis=0) for c in range(M)])  # the survivors' own nodes
    labels = assign_capacity(search.X, centres, omega, lo, hi, fixed=fixed)
    alloc = search.evaluate(labels)
    search.consider(alloc)
    search.history.append(alloc.max_deviation)
    search.tick()
    return alloc, omega


def _replan_balanced(search: "_Search", alloc, scen: Scenario, seed: int, workers: int, planner, ids: list[int]) -> None:
    """Phase "balanced": the balanced allocator's screened repairs (when a survivor is late) and balance rounds."""
    M = len(ids)
    with _Engine(_screen_scenario(scen), seed, workers, planner, ids) as cheap:
        bal = _Balanced(search, _Search(cheap, M, None, 0))
        if not alloc.feasible.all():
            search.iteration += 1
            rep = bal.repair(bal.screen, bal.screen.evaluate(alloc.labels), REPAIR_ROUNDS)
            full = search.evaluate(rep.labels)
            search.consider(full)
            if not full.feasible.all():
                bal.repair(search, full, REPAIR_ROUNDS)
        if M > 1:
            bal.finish(search.best)
        bal.stats["screen_runs"] = cheap.runs
        search.stats.update(bal.stats)
