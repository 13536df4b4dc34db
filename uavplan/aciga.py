"""ACIGA: the ant-colony initialised genetic algorithm that plans one UAV's loop (SPEC §7).

Paper §4.1, Algorithm 1. An ant colony builds the initial population (one construction pass,
heuristic eq. 15 with SPEC §7's fix for the all-zero waiting times at the first steps); a GA
then improves it for ``generations`` rounds: shuffle, split into groups of four, keep each
group's best ``t0`` and replace the group with ``t0, flip(t0), swap(t0), slide(t0)``.

Everything is vectorised over the population: the ants are built step by step for all ants
at once, the mutations of all groups are index arithmetic on one (G, K) array, and each
generation makes one ``evaluate_population`` call. No Python loop runs over individuals.

``operators="paper"`` is exactly that algorithm. ``operators="default"`` adds two things the
paper lacks (see ``solve``): a *reassign* mutation, which changes which node a repeated visit
goes to (flip/swap/slide only reorder the steps, so the multiset of visits is otherwise frozen
by the initial population), and a best-improvement local search on the final best path.

Durations come only from the problem's timing model through ``evaluate_population``; the ant
heuristic alone uses the plain leg times distance / speed (a guide, not a figure reported).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from uavplan.errors import RouteError
from uavplan.evaluate import PathEval, RouteProblem, evaluate_population, population_row
from uavplan.timing import distance_matrix

Progress = Callable[[int, int], None] | None

# How many times a mutation that put one node on two neighbouring steps is redrawn before the
# offspring is replaced by a copy of its parent t0 (SPEC §7: repaired or discarded).
MUTATION_RETRIES = 4
# A move must beat the current cost by more than this to count as an improvement.
IMPROVE_TOL = 1e-12


@dataclass(frozen=True, eq=False)
class Solution:
    """A planner's answer: the best path (local indices, base at both ends) and its figures."""

    path: np.ndarray  # (K,) int64, read-only
    eval: PathEval
    history: tuple[float, ...]  # best search cost after each generation / iteration
    algorithm: str
    runtime_s: float

    @property
    def cost(self) -> float:
        """The search cost of ``path`` (the objective; see ``PopulationEval.cost``)."""
        return self.history[-1] if self.history else float("nan")


# --------------------------------------------------------------------------- shared helpers


def check_solvable(problem: RouteProblem) -> None:
    """Raise ``RouteError`` when no valid path exists (one node but more than one interior step)."""
    if problem.m == 1 and problem.steps > 3:
        raise RouteError(
            f"route: a UAV with one node (node {problem.node_ids[0]}) can only fly steps = 3 "
            f"(base, node, base); steps = {problem.steps} would put the node on two neighbouring steps"
        )


def leg_times(problem: RouteProblem) -> np.ndarray:
    """(m+1, m+1) plain leg times d_ij / v for the ant heuristic; the diagonal is +inf."""
    leg = distance_matrix(np.asarray(problem.pos_xy, dtype=float)) / problem.speed_mps
    # Two nodes at the same spot would give a zero leg and an infinite heuristic.
    leg = np.maximum(leg, 1e-6)
    np.fill_diagonal(leg, np.inf)
    return leg


def make_solution(problem: RouteProblem, path: np.ndarray, history, algorithm: str, t_start: float) -> Solution:
    path = np.array(path, dtype=np.int64)
    ev = evaluate_population(problem, path[None, :])
    pe = population_row(problem, path[None, :], ev, 0)
    path.setflags(write=False)
    return Solution(path=path, eval=pe, history=tuple(float(h) for h in history), algorithm=algorithm,
                    runtime_s=time.perf_counter() - t_start)


def equal_neighbours(paths: np.ndarray) -> np.ndarray:
    """(P,) bool: rows where some node stands on two neighbouring steps."""
    return (paths[:, 1:] == paths[:, :-1]).any(axis=1)


# --------------------------------------------------------------------------- ant colony


def ant_paths(
    problem: RouteProblem,
    rng: np.random.Generator,
    n_ants: int,
    *,
    alpha: float = 1.0,
    beta: float = 2.0,
    pheromone: np.ndarray | float = 1.0,
    heuristic: str = "aciga",
    wait_floor_s: float | None = None,
) -> np.ndarray:
    """Build ``n_ants`` valid paths (n_ants, K) at once, one step at a time (paper §4.1).

    The probability of moving from ``i`` to ``j`` is proportional to ``τ_ij^α η_ij^β``:

    * ``heuristic="aciga"``: ``η = f_j / (d_ij / v)`` (eq. 15), ``f_j`` the time since node j
      was last visited. **SPEC §7 fix**: at departure every node's waiting time is set as if
      the previous cycle had just ended, ``f_j = d_j0 / v + Δ`` (the node was last seen, at the
      latest, before the flight back to the base and the swap), and ``f_j`` is floored at
      ``wait_floor_s`` (default: the shortest leg time), so ``η`` is never zero.
    * ``heuristic="overdue"`` (the OACO baseline): ``η = ((f_j + d_ij/v) / T_j) / (d_ij / v)``,
      the share of its period node j will have waited on arrival, per second of travel; nodes
      close to or past their deadline are preferred.

    The current node is never chosen at the next step, and once the number of unvisited nodes
    equals the number of interior steps left only unvisited nodes may be chosen, so every path
    is valid. ``pheromone`` is a scalar (uniform trail, as in ACIGA's single pass, where α has
    no effect) or an (m+1, m+1) matrix.
    """
    check_solvable(problem)
    K, m = problem.steps, problem.m
    leg = leg_times(problem)
    tau = np.asarray(pheromone, dtype=float)
    use_tau = tau.ndim == 2 and alpha != 0
    if wait_floor_s is None:
        wait_floor_s = float(np.min(leg[np.isfinite(leg)])) if m > 0 else 1.0
    period = np.asarray(problem.period_s, dtype=float)
    n = int(n_ants)
    rows = np.arange(n)
    f = np.broadcast_to(leg[1:, 0] + problem.swap_s, (n, m)).copy()
    visited = np.zeros((n, m), dtype=bool)
    n_unvisited = np.full(n, m)
    cur = np.zeros(n, dtype=np.int64)
    paths = np.zeros((n, K), dtype=np.int64)
    for k in range(1, K - 1):
        left = K - 1 - k  # interior steps still to fill, this one included
        t_next = leg[cur][:, 1:]  # (n, m); +inf on the current node
        if heuristic == "aciga":
            eta = np.maximum(f, wait_floor_s) / t_next
        elif heuristic == "overdue":
            with np.errstate(invalid="ignore"):  # inf / inf on the current node, zeroed below
                eta = (np.maximum(f + t_next, wait_floor_s) / period) / t_next
        else:
            raise ValueError(f"ant_paths: heuristic must be 'aciga' or 'overdue', got {heuristic!r}")
        w = eta**beta if beta != 1 else eta
        if use_tau:
            w = w * tau[cur][:, 1:] ** alpha
        w[~np.isfinite(t_next)] = 0.0  # never the current node (eta is 0 there already; be explicit)
        forced = n_unvisited == left
        if forced.any():
            w[forced] = np.where(visited[forced], 0.0, w[forced])
        total = w.sum(axis=1)
        bad = ~(total > 0) | ~np.isfinite(total)
        if bad.any():
            # Underflow/overflow of η^β: fall back to a uniform choice among the allowed nodes.
            allowed = np.isfinite(t_next[bad]) & ~(forced[bad, None] & visited[bad])
            w[bad] = allowed.astype(float)
            total[bad] = w[bad].sum(axis=1)
        c = np.cumsum(w, axis=1)
        u = rng.random(n) * total
        j = np.argmax(c > u[:, None], axis=1)  # first node whose cumulative weight passes u
        # Rounding can leave u == c[-1]; take the last allowed node then.
        j = np.where(w[rows, j] > 0, j, m - 1 - np.argmax(w[:, ::-1] > 0, axis=1))
        dt = leg[cur, j + 1]
        f += dt[:, None]
        f[rows, j] = 0.0
        n_unvisited -= ~visited[rows, j]
        visited[rows, j] = True
        cur = j + 1
        paths[:, k] = cur
    return paths


# --------------------------------------------------------------------------- mutations


def _two_points(rng: np.random.Generator, n: int, L: int) -> tuple[np.ndarray, np.ndarray]:
    """Two distinct interior step indices i < j in 1..L for each of n rows."""
    a = rng.integers(1, L + 1, size=n)
    b = rng.integers(1, L, size=n)
    b = b + (b >= a)
    return np.minimum(a, b), np.maximum(a, b)


def _flip_src(idx, i, j):
    """Reverse steps i..j (paper Fig. 4, 'flip')."""
    inside = (idx >= i) & (idx <= j)
    return np.where(inside, i + j - idx, idx)


def _swap_src(idx, i, j):
    """Exchange steps i and j ('swap')."""
    return np.where(idx == i, j, np.where(idx == j, i, idx))


def _slide_src(idx, i, j):
    """Rotate steps i..j left by one: i+1..j move up, step i goes to j ('slide')."""
    return np.where((idx >= i) & (idx < j), idx + 1, np.where(idx == j, i, idx))


_REORDER = {"flip": _flip_src, "swap": _swap_src, "slide": _slide_src}


def reorder(t0: np.ndarray, rng: np.random.Generator, op: str) -> np.ndarray:
    """Apply one reordering mutation to every row of ``t0`` (G, K); base steps never move.

    An offspring with one node on two neighbouring steps is redrawn (new random steps) up to
    ``MUTATION_RETRIES`` times, then replaced by a copy of its parent: never kept invalid.
    """
    G, K = t0.shape
    L = K - 2
    if L < 2 or G == 0:
        return t0.copy()
    src_op = _REORDER[op]
    out = np.empty_like(t0)
    todo = np.arange(G)
    idx = np.arange(K)[None, :]
    for _ in range(MUTATION_RETRIES):
        i, j = _two_points(rng, len(todo), L)
        kid = np.take_along_axis(t0[todo], src_op(idx, i[:, None], j[:, None]), axis=1)
        bad = equal_neighbours(kid)
        out[todo[~bad]] = kid[~bad]
        todo = todo[bad]
        if len(todo) == 0:
            return out
    out[todo] = t0[todo]
    return out


def reassign(t0: np.ndarray, rng: np.random.Generator, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Move one repeated visit of each row to another node (beyond the paper).

    Picks a random interior step whose node is visited more than once and gives it a random
    node that differs from the step's neighbours and from its old node. Coverage holds (the old
    node keeps another visit) and no neighbours become equal, so the result is always valid.
    Returns the offspring and a (G,) bool of rows that changed (rows with no repeated visit,
    or no admissible new node, are returned unchanged).
    """
    G, K = t0.shape
    interior = t0[:, 1:-1]
    L = K - 2
    nodes = np.arange(1, m + 1)
    counts = (interior[:, :, None] == nodes[None, None, :]).sum(axis=1)  # (G, m)
    repeated = np.take_along_axis(counts, interior - 1, axis=1) >= 2  # (G, L)
    keys = rng.random((G, L))
    keys[~repeated] = -1.0
    pos = np.argmax(keys, axis=1)  # interior index 0..L-1, step pos+1
    rows = np.arange(G)
    left = t0[rows, pos]
    right = t0[rows, pos + 2]
    old = interior[rows, pos]
    allowed = (nodes[None, :] != left[:, None]) & (nodes[None, :] != right[:, None]) & (nodes[None, :] != old[:, None])
    keys2 = rng.random((G, m))
    keys2[~allowed] = -1.0
    new = np.argmax(keys2, axis=1) + 1
    changed = repeated.any(axis=1) & allowed.any(axis=1)
    out = t0.copy()
    out[rows[changed], pos[changed] + 1] = new[changed]
    return out, changed


def offspring(t0: np.ndarray, rng: np.random.Generator, operators: str, m: int, reassign_prob: float = 0.5) -> np.ndarray:
    """The three children (G, 3, K) of each group's best: flip, swap, slide (paper Algorithm 1).

    ``operators="default"`` replaces the swap child, with probability ``reassign_prob``, by a
    reassign child (which changes the set of nodes visited twice); rows where reassign is not
    possible keep their swap child.
    """
    t1 = reorder(t0, rng, "flip")
    t2 = reorder(t0, rng, "swap")
    t3 = reorder(t0, rng, "slide")
    if operators == "default" and reassign_prob > 0:
        ra, changed = reassign(t0, rng, m)
        pick = changed & (rng.random(len(t0)) < reassign_prob)
        t2[pick] = ra[pick]
    return np.stack([t1, t2, t3], axis=1)


# --------------------------------------------------------------------------- local search


def _move_tables(K: int) -> np.ndarray:
    """Source-index arrays (N, K) of every 2-opt reversal, swap and single-step move of a path."""
    L = K - 2
    idx = np.arange(K)[None, :]
    ii, jj = np.triu_indices(L, k=1)
    i = ii[:, None] + 1
    j = jj[:, None] + 1
    tabs = [_flip_src(idx, i, j), _swap_src(idx, i, j), _slide_src(idx, i, j)]
    # The reverse move (step j goes to i, i..j-1 shift down): rotate i..j right by one.
    tabs.append(np.where((idx > i) & (idx <= j), idx - 1, np.where(idx == i, j, idx)))
    return np.concatenate(tabs, axis=0)


_MOVE_CACHE: dict[int, np.ndarray] = {}


def _neighbourhood(path: np.ndarray, m: int) -> np.ndarray:
    """Every valid neighbour of ``path``: reversals, swaps, moves and reassignments."""
    K = len(path)
    if K - 2 < 2:
        return np.empty((0, K), dtype=path.dtype)
    if K not in _MOVE_CACHE:
        _MOVE_CACHE[K] = _move_tables(K)
    cand = path[_MOVE_CACHE[K]]
    # Reassign: every interior step of a repeated node, to every other admissible node.
    interior = path[1:-1]
    counts = np.bincount(interior, minlength=m + 1)
    steps = np.flatnonzero(counts[interior] >= 2) + 1
    if len(steps):
        nodes = np.arange(1, m + 1)
        s, nd = np.meshgrid(steps, nodes, indexing="ij")
        s, nd = s.ravel(), nd.ravel()
        ok = (nd != path[s - 1]) & (nd != path[s + 1]) & (nd != path[s])
        s, nd = s[ok], nd[ok]
        ra = np.repeat(path[None, :], len(s), axis=0)
        ra[np.arange(len(s)), s] = nd
        cand = np.concatenate([cand, ra], axis=0)
    return cand[~equal_neighbours(cand)]


def local_search(problem: RouteProblem, path: np.ndarray, cost: float, max_rounds: int = 50) -> tuple[np.ndarray, float, int]:
    """Best-improvement descent from ``path`` over its whole neighbourhood (beyond the paper).

    Each round evaluates every reversal, swap, single-step move and reassignment of the current
    path in one ``evaluate_population`` call and takes the best strict improvement. Returns the
    path, its cost and the number of rounds that improved. Deterministic.
    """
    path = np.array(path, dtype=np.int64)
    rounds = 0
    for _ in range(max_rounds):
        cand = _neighbourhood(path, problem.m)
        if len(cand) == 0:
            break
        c = evaluate_population(problem, cand).cost
        b = int(np.argmin(c))
        if not c[b] < cost - IMPROVE_TOL * max(1.0, abs(cost)):
            break
        path, cost = cand[b].copy(), float(c[b])
        rounds += 1
    return path, cost, rounds


# --------------------------------------------------------------------------- the GA


def genetic_search(
    problem: RouteProblem,
    rng: np.random.Generator,
    pop: np.ndarray,
    generations: int,
    operators: str,
    progress: Progress = None,
    reassign_prob: float = 0.5,
) -> tuple[np.ndarray, float, list[float]]:
    """Algorithm 1, lines 2-12, from the initial population ``pop`` (P, K).

    Returns the best path seen, its cost and the best cost after each generation. Each group's
    best survives unchanged, so the best so far is never lost. When P is not a multiple of 4 the
    last P mod 4 individuals of the shuffled population are carried over unchanged (as the
    paper's loop ``for p = 4:4:pop_size`` leaves them).
    """
    pop = np.array(pop, dtype=np.int64)
    P, K = pop.shape
    cost = evaluate_population(problem, pop).cost
    b = int(np.argmin(cost))
    best_path, best_cost = pop[b].copy(), float(cost[b])
    history: list[float] = []
    G = P // 4
    garange = np.arange(G)
    for g in range(generations):
        perm = rng.permutation(P)
        pop = pop[perm]
        cost = cost[perm]
        grp = pop[: 4 * G].reshape(G, 4, K)
        gcost = cost[: 4 * G].reshape(G, 4)
        w = np.argmin(gcost, axis=1)
        t0 = grp[garange, w]
        t0_cost = gcost[garange, w]
        kids = offspring(t0, rng, operators, problem.m, reassign_prob)  # (G, 3, K)
        kid_cost = evaluate_population(problem, kids.reshape(-1, K)).cost.reshape(G, 3)
        pop[: 4 * G] = np.concatenate([t0[:, None, :], kids], axis=1).reshape(-1, K)
        cost[: 4 * G] = np.concatenate([t0_cost[:, None], kid_cost], axis=1).ravel()
        b = int(np.argmin(cost))
        if cost[b] < best_cost:
            best_path, best_cost = pop[b].copy(), float(cost[b])
        history.append(best_cost)
        if progress is not None:
            progress(g + 1, generations)
    return best_path, best_cost, history


# --------------------------------------------------------------------------- public entry points


def _check_common(pop_size: int, generations: int, operators: str) -> None:
    if operators not in ("default", "paper"):
        raise ValueError(f"aciga: operators must be 'default' or 'paper', got {operators!r}")
    if int(pop_size) < 4:
        raise ValueError(f"aciga: pop_size must be >= 4 (groups of four), got {pop_size}")
    if int(generations) < 0:
        raise ValueError(f"aciga: generations must be >= 0, got {generations}")


# Keyword arguments ``solve`` accepts and ignores, so callers may pass a whole ACO setting.
_IGNORED_KW = {"aco_evaporation"}


def solve(
    problem: RouteProblem,
    rng: np.random.Generator,
    *,
    pop_size: int = 1000,
    generations: int = 100,
    operators: str = "default",
    aco_alpha: float = 1.0,
    aco_beta: float = 2.0,
    aco_pheromone0: float = 1.0,
    wait_floor_s: float | None = None,
    local_search_rounds: int | None = None,
    reassign_prob: float = 0.5,
    progress: Progress = None,
    **kw,
) -> Solution:
    """Plan one UAV's path with ACIGA (SPEC §7). Paper settings: pop_size 1000, 100 generations.

    Ant-colony settings (paper §5.1 takes them from its ref. [14]): ``aco_beta = 2`` weights
    the heuristic η (eq. 15) squared, which sharpens the preference for long-waiting, nearby
    nodes while leaving the population diverse; the trail is uniform at ``aco_pheromone0 = 1``
    because ACIGA builds its ants in a single pass (paper §4.1: the colony is used only to make
    the initial population), so ``aco_alpha`` (default 1) has no effect here. ``wait_floor_s``
    floors the waiting times in η (default: the shortest leg time).

    ``operators="paper"``: flip, swap, slide, nothing else. ``operators="default"``: the swap
    child is replaced with probability ``reassign_prob`` by a *reassign* child (see
    ``reassign``), and the final best path is polished by ``local_search`` for up to
    ``local_search_rounds`` rounds (default 50; 0 turns it off; always 0 for "paper").

    ``progress(done, total)`` is called after each generation. ``aco_evaporation`` is accepted
    and ignored (no trail update in a single pass).
    """
    unknown = sorted(set(kw) - _IGNORED_KW)
    if unknown:
        raise TypeError(f"solve() got unexpected keyword argument(s): {', '.join(unknown)}")
    _check_common(pop_size, generations, operators)
    t_start = time.perf_counter()
    check_solvable(problem)
    pop = ant_paths(problem, rng, int(pop_size), alpha=aco_alpha, beta=aco_beta, pheromone=aco_pheromone0,
                    heuristic="aciga", wait_floor_s=wait_floor_s)
    best, best_cost, history = genetic_search(problem, rng, pop, int(generations), operators, progress, reassign_prob)
    if local_search_rounds is None:
        local_search_rounds = 50 if operators == "default" else 0
    if operators == "default" and local_search_rounds > 0:
        best, best_cost, _ = local_search(problem, best, best_cost, local_search_rounds)
        if history:
            history[-1] = best_cost
    if not history:
        history = [best_cost]
    name = "aciga" if operators == "default" else "aciga-paper"
    return make_solution(problem, best, history, name, t_start)


def solve_params(problem: RouteProblem, rng: np.random.Generator, params, progress: Progress = None) -> Solution:
    """``solve`` with pop_size, generations, operators and the aco_* settings of a ``PlannerParams``."""
    return solve(
        problem,
        rng,
        pop_size=params.pop_size,
        generations=params.generations,
        operators=params.operators,
        aco_alpha=params.aco_alpha,
        aco_beta=params.aco_beta,
        aco_pheromone0=params.aco_pheromone0,
        progress=progress,
    )
