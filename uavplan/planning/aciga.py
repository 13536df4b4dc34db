"""ACIGA: the ant-colony initialised genetic algorithm that plans one UAV's loop (docs/MODEL.md §7).

Paper §4.1, Algorithm 1. An ant colony builds the initial population (one construction pass,
heuristic eq. 15 with docs/MODEL.md §7's fix for the all-zero waiting times at the first steps); a GA
then improves it for ``generations`` rounds: shuffle, split into groups of four, keep each
group's best ``t0`` and replace the group with ``t0, flip(t0), swap(t0), slide(t0)``.

Everything is vectorised over the population: the ants are built step by step for all ants
at once, the mutations of all groups are index arithmetic on one (G, K) array, and each
generation makes one ``evaluate_population`` call. No Python loop runs over individuals.

``operators="paper"`` is exactly that algorithm. ``operators="default"`` adds what the paper
lacks (details in ``solve``): *reassign* and *reinsert* mutations, which change which nodes are
visited more than once (flip/swap/slide only reorder the steps, so the multiset of visits is
otherwise frozen by the initial population); half of the ants guided by distance alone; island
sub-populations; and a budgeted best-improvement local search on the islands' best paths.

Durations come only from the problem's timing model through ``evaluate_population``; the ant
heuristic alone uses the plain leg times distance / speed (a guide, not a figure reported).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from uavplan import kernels
from uavplan.errors import RouteError
from uavplan.model.evaluate import (
    PathEval,
    RouteProblem,
    SearchCosts,
    evaluate_population,
    kernel_compose_args,
    population_row,
    search_costs,
)
from uavplan.model.timing import distance_matrix

Progress = Callable[[int, int], None] | None

# How many times a mutation that put one node on two neighbouring steps is redrawn before the
# offspring is replaced by a copy of its parent t0 (docs/MODEL.md §7: repaired or discarded).
MUTATION_RETRIES = 4
# A move must beat the current cost by more than this to count as an improvement.
IMPROVE_TOL = 1e-12


@dataclass(frozen=True, eq=False)
class Solution:
    """A planner's answer: the best path (local indices, base at both ends) and its figures."""

    path: np.ndarray  # (K,) int64, read-only
    eval: PathEval
    history: tuple[float, ...]  # best search cost after each generation / iteration (the last
    # entry includes any final local search)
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
    """(m+1, m+1) plain leg times d_ij / v for the ant heuristic; the diagonal is +inf (around zones, d_ij is the
    length of the path flown).

    In a design wind the timing model's ground speeds replace v: ``leg[i, j]`` is the flight
    from i to j, which differs from j to i (every use below indexes it in the direction flown).
    """
    g = getattr(problem.timing, "ground_speed_mps", None)
    legs = getattr(problem.timing, "legs", None)  # around zones (issue 25): each leg's path length
    dist = distance_matrix(np.asarray(problem.pos_xy, dtype=float)) if legs is None else legs.length
    leg = dist / (problem.speed_mps if g is None else g)
    # Two nodes at the same spot would give a zero leg and an infinite heuristic.
    leg = np.maximum(leg, 1e-6)
    np.fill_diagonal(leg, np.inf)
    return leg


def make_solution(problem: RouteProblem, path: np.ndarray, history, algorithm: str, t_start: float) -> Solution:
    path = np.array(path, dtype=np.int64)
    ev = evaluate_population(problem, path[None, :])
    pe = population_row(problem, path[None, :], ev, 0)
    path.setflags(write=False)
    return Solution(
        path=path, eval=pe, history=tuple(float(h) for h in history), algorithm=algorithm, runtime_s=time.perf_counter() - t_start
    )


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
      was last visited. **docs/MODEL.md §7 fix**: at departure every node's waiting time is set as if
      the previous cycle had just ended, ``f_j = d_j0 / v + Δ`` (the node was last seen, at the
      latest, before the flight back to the base and the swap), and ``f_j`` is floored at
      ``wait_floor_s`` (default: the shortest leg time), so ``η`` is never zero.
    * ``heuristic="nearest"`` (half of the default's ants): ``η = 1 / (d_ij / v)``, the classic
      ant-colony distance heuristic.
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
    period = np.asarray(problem.deadline_s, dtype=float)  # the period less any min_slack_s margin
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
        elif heuristic == "nearest":
            eta = 1.0 / t_next
        elif heuristic == "overdue":
            with np.errstate(invalid="ignore"):  # inf / inf on the current node, zeroed below
                eta = (np.maximum(f + t_next, wait_floor_s) / period) / t_next
        else:
            raise ValueError(f"ant_paths: heuristic must be 'aciga', 'nearest' or 'overdue', got {heuristic!r}")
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
_REORDER_TABLES: dict[tuple[str, int], np.ndarray] = {}


def _reorder_table(op: str, K: int) -> np.ndarray:
    """(K * K, K) source indices of ``op`` for every (i, j), row i * K + j: one gather per mutation."""
    key = (op, K)
    if key not in _REORDER_TABLES:
        i, j = np.divmod(np.arange(K * K), K)
        _REORDER_TABLES[key] = _REORDER[op](np.arange(K)[None, :], i[:, None], j[:, None])
    return _REORDER_TABLES[key]


def _gather_rows(rows: np.ndarray, src: np.ndarray) -> np.ndarray:
    """``np.take_along_axis(rows, src, axis=1)`` for (n, w) arrays, as one flat gather (``src`` is modified)."""
    n, w = rows.shape
    src += np.arange(0, n * w, w)[:, None]
    return rows.ravel()[src]


def reorder(t0: np.ndarray, rng: np.random.Generator, op: str) -> np.ndarray:
    """Apply one reordering mutation to every row of ``t0`` (G, K); base steps never move.

    An offspring with one node on two neighbouring steps is redrawn (new random steps) up to
    ``MUTATION_RETRIES`` times, then replaced by a copy of its parent: never kept invalid.
    """
    G, K = t0.shape
    L = K - 2
    if L < 2 or G == 0:
        return t0.copy()
    table = _reorder_table(op, K)
    t0 = np.ascontiguousarray(t0)
    out = np.empty_like(t0)
    todo = np.arange(G)
    for _ in range(MUTATION_RETRIES):
        i, j = _two_points(rng, len(todo), L)
        par = t0 if len(todo) == G else t0[todo]
        kid = _gather_rows(par, table[i * K + j])
        bad = equal_neighbours(kid)
        if not bad.any():
            out[todo] = kid
            return out
        out[todo[~bad]] = kid[~bad]
        todo = todo[bad]
    out[todo] = t0[todo]
    return out


def repeated_steps(interior: np.ndarray, m: int) -> np.ndarray:
    """(G, L) bool: which interior steps hold a node that the row visits more than once."""
    G, L = interior.shape
    flat = interior + (m + 1) * np.arange(G)[:, None]
    counts = np.bincount(flat.ravel(), minlength=G * (m + 1))
    return counts[flat] >= 2


GUIDE_NODES = 3


def _near_node(
    rng: np.random.Generator,
    leg: np.ndarray,
    prev: np.ndarray,
    nxt: np.ndarray,
    exclude: np.ndarray | None = None,
    q: int = GUIDE_NODES,
) -> tuple[np.ndarray, np.ndarray]:
    """A random node among the ``q`` with the smallest detour prev -> node -> nxt, per row.

    Returns (node ids, ok): ``ok`` is False where the pick equals a neighbour (or ``exclude``).
    """
    to_node = leg[:, 1:]
    detour = to_node[prev]  # prev -> node
    detour += leg[1:, nxt].T  # node -> nxt; +inf where the node is prev or nxt
    rows = np.arange(len(prev))
    if exclude is not None:
        detour[rows, exclude - 1] = np.inf
    m = detour.shape[1]
    q = max(1, min(q, m))
    best = np.argpartition(detour, q - 1, axis=1)[:, :q]
    k = rng.integers(0, q, size=len(prev))
    pick = best[rows, k]
    ok = np.isfinite(detour[rows, pick])
    return pick + 1, ok


def reassign(t0: np.ndarray, rng: np.random.Generator, m: int, leg: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Move one repeated visit of each row to another node (beyond the paper).

    Picks a random interior step whose node is visited more than once and gives it a random
    node that differs from the step's neighbours and from its old node (with ``leg``, one of the
    ``GUIDE_NODES`` nodes with the shortest detour between the neighbours). Coverage holds (the old
    node keeps another visit) and no neighbours become equal, so the result is always valid.
    Returns the offspring and a (G,) bool of rows that changed (rows with no repeated visit,
    or no admissible new node, are returned unchanged).
    """
    G, K = t0.shape
    interior = t0[:, 1:-1]
    L = K - 2
    nodes = np.arange(1, m + 1)
    repeated = repeated_steps(interior, m)  # (G, L)
    keys = rng.random((G, L))
    keys[~repeated] = -1.0
    pos = np.argmax(keys, axis=1)  # interior index 0..L-1, step pos+1
    rows = np.arange(G)
    left = t0[rows, pos]
    right = t0[rows, pos + 2]
    old = interior[rows, pos]
    if leg is None:
        allowed = (nodes[None, :] != left[:, None]) & (nodes[None, :] != right[:, None]) & (nodes[None, :] != old[:, None])
        keys2 = rng.random((G, m))
        keys2[~allowed] = -1.0
        new = np.argmax(keys2, axis=1) + 1
        ok = allowed.any(axis=1)
    else:
        new, ok = _near_node(rng, leg, left, right, exclude=old)
    changed = repeated.any(axis=1) & ok
    out = t0.copy()
    out[rows[changed], pos[changed] + 1] = new[changed]
    return out, changed


_REINSERT_SRC: dict[int, np.ndarray] = {}


def _reinsert_src(L: int) -> np.ndarray:
    """(L * L, L) steps of the parent each result step takes when interior index i is deleted and a
    node inserted at interior position j (row i * L + j; the inserted slot holds a placeholder)."""
    if L not in _REINSERT_SRC:
        i, j = np.divmod(np.arange(L * L), L)
        pos = np.arange(L)[None, :]
        # Result position p takes: p < j -> kept[p]; p == j -> new; p > j -> kept[p - 1], where
        # kept[q] = interior[q + (q >= i)] is the interior without index i.
        q = pos - (pos >= j[:, None])
        src = q + (q >= i[:, None])
        _REINSERT_SRC[L] = np.clip(src, 0, L - 1) + 1  # interior index -> step
    return _REINSERT_SRC[L]


def reinsert(t0: np.ndarray, rng: np.random.Generator, m: int, leg: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Delete one repeated visit and insert a random node at a random interior step (beyond the paper).

    Changes both which node is visited twice and where: a relocation and a reassignment at
    once; with ``leg`` the inserted node is one of the ``GUIDE_NODES`` with the shortest detour
    between its new neighbours. Coverage holds (the deleted node keeps another visit); an offspring with equal
    neighbours is redrawn up to ``MUTATION_RETRIES`` times, else returned unchanged. Returns the
    offspring and a (G,) bool of rows that changed.
    """
    G, K = t0.shape
    L = K - 2
    t0 = np.ascontiguousarray(t0)
    out = t0.copy()
    changed = np.zeros(G, dtype=bool)
    if L < 2 or G == 0:
        return out, changed
    interior = t0[:, 1:-1]
    repeated = repeated_steps(interior, m)  # (G, L)
    todo = np.flatnonzero(repeated.any(axis=1))
    table = _reinsert_src(L)
    for _ in range(MUTATION_RETRIES):
        if len(todo) == 0:
            break
        n = len(todo)
        keys = rng.random((n, L))
        keys[~repeated[todo]] = -1.0
        i = np.argmax(keys, axis=1)[:, None]  # the deleted interior index
        j = rng.integers(0, L, size=n)[:, None]  # where the new node goes in the result
        # Result position p takes: p < j -> kept[p]; p == j -> new; p > j -> kept[p - 1], where
        # kept[q] = interior[q + (q >= i)] is the interior without index i.
        par = t0 if n == G else t0[todo]
        full = np.zeros((n, K), dtype=t0.dtype)
        full[:, 1:-1] = _gather_rows(par, table[i[:, 0] * L + j[:, 0]])
        r = np.arange(n)
        if leg is None:
            new = rng.integers(1, m + 1, size=n)
        else:
            jj = j[:, 0]
            # In ``full`` the slot is step jj + 1; its neighbours are steps jj and jj + 2.
            prev = np.where(jj == 0, 0, full[r, jj])
            nxt = np.where(jj == L - 1, 0, full[r, np.minimum(jj + 2, K - 1)])
            new, _ = _near_node(rng, leg, prev, nxt)
        full[r, j[:, 0] + 1] = new
        bad = equal_neighbours(full) | (full == par).all(axis=1)
        good = todo[~bad]
        out[good] = full[~bad]
        changed[good] = True
        todo = todo[bad]
    return out, changed


def offspring(
    t0: np.ndarray,
    rng: np.random.Generator,
    operators: str,
    m: int,
    reassign_prob: float = 0.5,
    reinsert_prob: float = 0.5,
    leg: np.ndarray | None = None,
) -> np.ndarray:
    """The three children (G, 3, K) of each group's best: flip, swap, slide (paper Algorithm 1).

    ``operators="default"`` replaces the swap child, with probability ``reassign_prob``, by a
    reassign child and the slide child, with probability ``reinsert_prob``, by a reinsert
    child (both change the set of nodes visited twice); rows where the new operator cannot
    apply keep their paper child.
    """
    k = kernels.get(m)
    if k is not None and t0.shape[1] >= 4 and len(t0) and (operators != "default" or leg is not None):
        return _offspring_kernels(k, t0, rng, operators, m, reassign_prob, reinsert_prob, leg)
    t1 = reorder(t0, rng, "flip")
    if operators != "default":
        return np.stack([t1, reorder(t0, rng, "swap"), reorder(t0, rng, "slide")], axis=1)
    children = []
    for paper_op, new_op, prob in (("swap", reassign, reassign_prob), ("slide", reinsert, reinsert_prob)):
        # Draw which rows get the new operator first, so that each row's child is computed once.
        use = rng.random(len(t0)) < prob
        child = np.empty_like(t0)
        if use.any():
            kid, changed = new_op(t0[use], rng, m, leg)
            idx = np.flatnonzero(use)
            child[idx[changed]] = kid[changed]
            use[idx[~changed]] = False  # the new operator cannot apply there: paper child instead
        if (~use).any():
            child[~use] = reorder(t0[~use], rng, paper_op)
        children.append(child)
    return np.stack([t1, *children], axis=1)


def _reorder_kernels(k, t0: np.ndarray, rows: np.ndarray, rng: np.random.Generator, op: int, out: np.ndarray) -> None:
    """``reorder`` of the rows ``rows`` of ``t0`` into the same rows of ``out``, with the kernels."""
    L = t0.shape[1] - 2
    todo = rows
    for _ in range(MUTATION_RETRIES):
        n = len(todo)
        a = rng.integers(1, L + 1, size=n)  # the draws of _two_points
        b = rng.integers(1, L, size=n)
        todo = k.reorder_try(t0, out, todo, a, b, op)
        if len(todo) == 0:
            return
    out[todo] = t0[todo]


def _offspring_kernels(
    k,
    t0: np.ndarray,
    rng: np.random.Generator,
    operators: str,
    m: int,
    reassign_prob: float,
    reinsert_prob: float,
    leg: np.ndarray | None,
) -> np.ndarray:
    """``offspring`` with the compiled kernels (``uavplan._kernels``): the same random draws in
    the same order and sizes, the same ``np.argpartition`` for the guided picks, so the same
    children bit for bit (tests/test_kernels.py); K >= 4, and ``leg`` with the default operators."""
    G, K = t0.shape
    L = K - 2
    t0 = np.ascontiguousarray(t0, dtype=np.int64)
    rows = np.arange(G)
    t1 = np.empty_like(t0)
    _reorder_kernels(k, t0, rows, rng, k.FLIP, t1)
    if operators != "default":
        t2 = np.empty_like(t0)
        _reorder_kernels(k, t0, rows, rng, k.SWAP, t2)
        t3 = np.empty_like(t0)
        _reorder_kernels(k, t0, rows, rng, k.SLIDE, t3)
        return np.stack([t1, t2, t3], axis=1)
    assert leg is not None
    q = max(1, min(GUIDE_NODES, m))
    children = [t1]
    for paper_op, prob in ((k.SWAP, reassign_prob), (k.SLIDE, reinsert_prob)):
        use = rng.random(G) < prob
        child = np.empty_like(t0)
        changed = np.zeros(G, dtype=bool)
        idx = np.flatnonzero(use)
        if len(idx) and paper_op == k.SWAP:  # reassign
            keys = rng.random((len(idx), L))
            pos, rep, detour = k.reassign_a(t0, idx, keys, m, leg)
            best = np.argpartition(detour, q - 1, axis=1)[:, :q]
            pick = rng.integers(0, q, size=len(idx))
            k.reassign_c(t0, idx, pos, rep, detour, best, pick, child, changed)
        elif len(idx):  # reinsert
            if L not in _REINSERT_SRC:
                _reinsert_src(L)
            table = _REINSERT_SRC[L]
            todo = k.reinsert_rows(t0, idx, m)
            for _ in range(MUTATION_RETRIES):
                if len(todo) == 0:
                    break
                n = len(todo)
                keys = rng.random((n, L))
                j = rng.integers(0, L, size=n)
                full, detour = k.reinsert_a(t0, todo, keys, j, table, m, leg)
                best = np.argpartition(detour, q - 1, axis=1)[:, :q]
                pick = rng.integers(0, q, size=n)
                todo = k.reinsert_c(t0, todo, full, j, best, pick, child, changed)
        rest = np.flatnonzero(~changed)  # the new operator did not apply: the paper child
        if len(rest):
            _reorder_kernels(k, t0, rest, rng, paper_op, child)
        children.append(child)
    return np.stack(children, axis=1)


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


def _reinsert_table(K: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For every (deleted interior index i, inserted position j): the source index array (L,)
    into the interior (the inserted slot marked -1), with i and j alongside."""
    L = K - 2
    i, j = np.meshgrid(np.arange(L), np.arange(L), indexing="ij")
    i, j = i.ravel()[:, None], j.ravel()[:, None]
    pos = np.arange(L)[None, :]
    q = np.where(pos < j, pos, pos - 1)
    src = np.where(pos == j, -1, q + (q >= i))
    return src, i.ravel(), j.ravel()


_MOVE_CACHE: dict[int, np.ndarray] = {}
_REINSERT_CACHE: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _neighbourhood(path: np.ndarray, m: int, leg: np.ndarray | None = None, wide_nodes: int = 0) -> np.ndarray:
    """The valid neighbours of ``path``: every reversal, swap, single-step move and reassignment;
    with ``wide_nodes = q > 0`` also every deletion of a repeated visit combined with an insertion
    elsewhere of each of the ``q`` nodes with the smallest detour (``leg``: plain leg times)."""
    K = len(path)
    if K - 2 < 2:
        return np.empty((0, K), dtype=path.dtype)
    if K not in _MOVE_CACHE:
        _MOVE_CACHE[K] = _move_tables(K)
    parts = [path[_MOVE_CACHE[K]]]
    interior = path[1:-1]
    counts = np.bincount(interior, minlength=m + 1)
    # Reassign: every interior step of a repeated node, to every other admissible node.
    steps = np.flatnonzero(counts[interior] >= 2) + 1
    if len(steps):
        nodes = np.arange(1, m + 1)
        s: np.ndarray
        nd: np.ndarray
        s, nd = np.meshgrid(steps, nodes, indexing="ij")
        s, nd = s.ravel(), nd.ravel()
        ok = (nd != path[s - 1]) & (nd != path[s + 1]) & (nd != path[s])
        s, nd = s[ok], nd[ok]
        ra = np.repeat(path[None, :], len(s), axis=0)
        ra[np.arange(len(s)), s] = nd
        parts.append(ra)
    if wide_nodes > 0 and len(steps) and leg is not None:
        if K not in _REINSERT_CACHE:
            _REINSERT_CACHE[K] = _reinsert_table(K)
        src, di, dj = _REINSERT_CACHE[K]
        keep = counts[interior[di]] >= 2
        src, dj = src[keep], dj[keep]
        body = interior[np.maximum(src, 0)]  # the slot holds a placeholder for now
        # Neighbours of the inserted slot in the result (the base beyond either end).
        full = np.zeros((len(body), K), dtype=path.dtype)
        full[:, 1:-1] = body
        rows = np.arange(len(body))
        prev, nxt = full[rows, dj], full[rows, dj + 2]
        detour = leg[prev][:, 1:] + leg[1:, nxt].T  # (n, m) prev -> node -> nxt; +inf where a node equals a neighbour
        q = min(int(wide_nodes), m)
        pick = np.argpartition(detour, q - 1, axis=1)[:, :q] + 1  # (n, q) node ids
        full = np.repeat(full, q, axis=0)
        full[np.arange(len(full)), np.repeat(dj, q) + 1] = pick.ravel()
        parts.append(full)
    cand = np.concatenate(parts, axis=0)
    return cand[~equal_neighbours(cand)]


def local_search(
    problem: RouteProblem,
    path: np.ndarray,
    cost: float,
    max_rounds: int = 50,
    wide_nodes: int = 0,
    budget_rows: int | None = None,
) -> tuple[np.ndarray, float, int]:
    """Best-improvement descent from ``path`` (beyond the paper).

    Each round evaluates the whole neighbourhood of the current path (``_neighbourhood``) in one
    ``evaluate_population`` call and takes the best strict improvement. It stops after
    ``max_rounds`` rounds, at a local optimum, or before a round would take the evaluated rows
    past ``budget_rows``. Returns the path, its cost and the rows evaluated. Deterministic.
    """
    path = np.array(path, dtype=np.int64)
    leg = leg_times(problem) if wide_nodes > 0 else None
    used = 0
    for _ in range(max_rounds):
        cand = _neighbourhood(path, problem.m, leg, wide_nodes)
        if len(cand) == 0 or (budget_rows is not None and used + len(cand) > budget_rows):
            break
        used += len(cand)
        sc = search_costs(problem, cand)
        b = int(resolve_min(problem, sc, np.arange(len(cand))[None, :])[0])
        if not sc.cost[b] < cost - IMPROVE_TOL * max(1.0, abs(cost)):
            break
        path, cost = cand[b].copy(), float(sc.cost[b])
    return path, cost, used


# --------------------------------------------------------------------------- the GA


def resolve_min(problem: RouteProblem, sc: SearchCosts, groups: np.ndarray) -> np.ndarray:
    """Index into each row of ``groups`` (G, n) (row indices of ``sc``) of the group's cheapest member.

    The same member ``np.argmin`` of the exact costs would give (the first of equal costs):
    every member whose lower bound does not exceed the group's cheapest exact cost is made
    exact first (a group with no exact member starts from its smallest bound), so W is only
    computed for late paths that could win.
    """
    k = kernels.get(problem.m)
    if k is not None and sc.dt is not None:
        groups = np.ascontiguousarray(groups, dtype=np.int64)
        return k.resolve_min(groups, sc.paths, sc.dt, sc.cost, sc.exact, sc.S, sc.C, *kernel_compose_args(problem))
    G = len(groups)
    rows = np.arange(G)
    while True:
        c = sc.cost[groups]
        ex = sc.exact[groups]
        ec = np.where(ex, c, np.inf)
        emin = ec.min(axis=1)
        need = ~ex & (c <= emin[:, None])
        noex = ~ex.any(axis=1)
        if noex.any():
            need[noex] = False
            need[rows[noex], np.argmin(c[noex], axis=1)] = True
        todo = groups[need]
        if len(todo) == 0:
            return np.argmin(ec, axis=1)
        sc.resolve(problem, todo)


def _improves(problem: RouteProblem, sc: SearchCosts, best_cost: float) -> int | None:
    """Row of the population's first cheapest path when it beats ``best_cost`` (as ``np.argmin`` of
    the exact costs would find it), else None; W is computed only for late paths that could."""
    k = kernels.get(problem.m)
    if k is not None and sc.dt is not None:
        b = int(k.improves(sc.paths, sc.dt, sc.cost, sc.exact, sc.S, sc.C, float(best_cost), *kernel_compose_args(problem)))
        return b if b >= 0 else None
    ec = sc.exact_cost()
    thr = min(float(ec.min()), best_cost)
    sc.resolve(problem, ~sc.exact & (sc.cost <= thr))
    ec = sc.exact_cost()
    b = int(np.argmin(ec))
    return b if ec[b] < best_cost else None


def genetic_search(
    problem: RouteProblem,
    rng: np.random.Generator,
    pop: np.ndarray,
    generations: int,
    operators: str,
    progress: Progress = None,
    reassign_prob: float = 0.5,
    reinsert_prob: float = 0.5,
    islands: int = 1,
    guided: bool = True,
) -> tuple[np.ndarray, float, list[float], np.ndarray]:
    """Algorithm 1, lines 2-12, from the initial population ``pop`` (P, K).

    Returns the best path seen, its cost, the best cost after each generation and the best
    path of each island (islands, K). Each group's best survives unchanged, so the best so far
    is never lost. When P is not a multiple of 4 the last P mod 4 individuals of the shuffled
    population are carried over unchanged (as the paper's loop ``for p = 4:4:pop_size`` leaves
    them).

    ``islands > 1`` (beyond the paper) shuffles within equal blocks of the population only, so
    the blocks evolve as separate populations (in the same vectorised arrays) and one basin
    cannot take over the whole population; ``islands = 1`` is the paper's single shuffle.

    Costs are kept as ``SearchCosts``: a late path's overdue penalty W is computed only when
    the path could be its group's best (or the best so far); every decision is the one exact
    costs would give, so the result is the same as evaluating every path in full.
    """
    pop = np.array(pop, dtype=np.int64)
    P, K = pop.shape
    sc = search_costs(problem, pop)
    b = int(resolve_min(problem, sc, np.arange(P)[None, :])[0])
    best_path, best_cost = sc.paths[b].copy(), float(sc.cost[b])
    history: list[float] = []
    islands = max(1, min(int(islands), P // 4))
    isl = (P // 4 // islands) * 4  # individuals per island
    G = isl * islands // 4
    garange = np.arange(G)
    tail = np.arange(isl * islands, P)
    leg = leg_times(problem) if guided and operators == "default" else None
    for g in range(generations):
        if islands == 1:
            perm = rng.permutation(P)
        else:
            perm = np.concatenate(
                [(np.argsort(rng.random((islands, isl)), axis=1) + isl * np.arange(islands)[:, None]).ravel(), tail]
            )
        # Groups of four consecutive rows of the shuffled population, as indices into ``sc``.
        grp = perm[: 4 * G].reshape(G, 4)
        win = grp[garange, resolve_min(problem, sc, grp)]
        t0 = sc.paths[win]
        kids = offspring(t0, rng, operators, problem.m, reassign_prob, reinsert_prob, leg)  # (G, 3, K)
        kc = search_costs(problem, kids.reshape(-1, K))
        # The next population: each group's best and its three children, then the carried-over tail.
        rest = perm[4 * G :]
        nxt = SearchCosts(
            np.concatenate([np.concatenate([t0[:, None, :], kids], axis=1).reshape(-1, K), sc.paths[rest]]),
            *(
                np.concatenate(
                    [
                        np.concatenate([getattr(sc, f)[win][:, None], getattr(kc, f).reshape(G, 3)], axis=1).ravel(),
                        getattr(sc, f)[rest],
                    ]
                )
                for f in ("cost", "exact", "S", "C")
            ),
        )
        if sc.dt is not None and kc.dt is not None:
            nxt.dt = np.concatenate(
                [np.concatenate([sc.dt[win][:, None, :], kc.dt.reshape(G, 3, K - 1)], axis=1).reshape(-1, K - 1), sc.dt[rest]]
            )
        sc = nxt
        better = _improves(problem, sc, best_cost)
        if better is not None:
            best_path, best_cost = sc.paths[better].copy(), float(sc.cost[better])
        history.append(best_cost)
        if progress is not None:
            progress(g + 1, generations)
    if islands == 1:
        elites = best_path[None, :]
    else:
        blocks = np.arange(isl * islands).reshape(islands, isl)
        elites = sc.paths[blocks[np.arange(islands), resolve_min(problem, sc, blocks)]]
    return best_path, best_cost, history, elites


def polish(
    problem: RouteProblem, elites: np.ndarray, best: np.ndarray, best_cost: float, budget_rows: int, wide_nodes: int = 4
) -> tuple[np.ndarray, float]:
    """Local search on the GA's elites within ``budget_rows`` evaluations (beyond the paper).

    From each island's best, in order of cost: a narrow descent (reversals, swaps, moves,
    reassignments), then a wide one (adding delete-and-insert moves), until the budget is spent.
    """
    ecost = evaluate_population(problem, elites).cost
    left = int(budget_rows)
    for k in np.argsort(ecost, kind="stable"):
        p, c = elites[k], float(ecost[k])
        for q in (0, wide_nodes) if wide_nodes > 0 else (0,):
            p, c, used = local_search(problem, p, c, 1000, q, left)
            left -= used
        if c < best_cost:
            best, best_cost = p, c
        if left <= 0:
            break
    return best, best_cost


# --------------------------------------------------------------------------- public entry points


def check_settings(pop_size: int, generations: int, operators: str) -> None:
    """``ValueError`` unless the GA settings are usable (shared by the planners that take them)."""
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
    local_search_budget: float | None = None,
    wide_nodes: int = 4,
    islands: int | None = None,
    reassign_prob: float = 0.5,
    reinsert_prob: float = 0.5,
    guided: bool = True,
    nearest_share: float = 0.5,
    nearest_beta: float = 4.0,
    progress: Progress = None,
    **kw,
) -> Solution:
    """Plan one UAV's path with ACIGA (docs/MODEL.md §7). Paper settings: pop_size 1000, 100 generations.

    Ant-colony settings (paper §5.1 takes them from its ref. [14]): ``aco_beta = 2`` weights
    the heuristic η (eq. 15) squared, which sharpens the preference for long-waiting, nearby
    nodes while leaving the population diverse; the trail is uniform at ``aco_pheromone0 = 1``
    because ACIGA builds its ants in a single pass (paper §4.1: the colony is used only to make
    the initial population), so ``aco_alpha`` (default 1) has no effect here. ``wait_floor_s``
    floors the waiting times in η (default: the shortest leg time).

    ``operators="paper"``: flip, swap, slide, one shuffled population, nothing else.
    ``operators="default"`` (beyond the paper):

    * the swap child is replaced with probability ``reassign_prob`` by a *reassign* child and
      the slide child with probability ``reinsert_prob`` by a *reinsert* child, which change
      which nodes are visited more than once;
    * a share ``nearest_share`` (default 0.5) of the ants uses the classic ant-colony distance
      heuristic ``η = 1 / (d_ij / v)`` with exponent ``nearest_beta = 4`` instead of eq. 15
      (same forcing rule); eq. 15 favours long-waiting nodes and so never makes the cheap
      back-and-forth visits between close nodes that good paths use for their extra steps,
      which leaves the paper's initial population far from feasible when K > m + 2;
    * the population evolves as ``islands`` (default 4) blocks shuffled separately, so one
      basin cannot take over the whole population (the eq. 15 ants fill the first blocks and
      the distance-guided ants the last, so by default two islands start from each kind);
    * the islands' best paths are polished by ``polish`` (local search) within
      ``local_search_budget`` × pop_size × generations evaluated rows (default 0.15, i.e. at
      most 15 % more evaluations than the GA; 0 turns it off), the wide moves trying the
      ``wide_nodes`` cheapest insertions.

    ``progress(done, total)`` is called after each generation. ``aco_evaporation`` is accepted
    and ignored (no trail update in a single pass).
    """
    unknown = sorted(set(kw) - _IGNORED_KW)
    if unknown:
        raise TypeError(f"solve() got unexpected keyword argument(s): {', '.join(unknown)}")
    check_settings(pop_size, generations, operators)
    t_start = time.perf_counter()
    check_solvable(problem)
    n_near = int(round(nearest_share * int(pop_size))) if operators == "default" else 0
    pop = ant_paths(
        problem,
        rng,
        int(pop_size) - n_near,
        alpha=aco_alpha,
        beta=aco_beta,
        pheromone=aco_pheromone0,
        heuristic="aciga",
        wait_floor_s=wait_floor_s,
    )
    if n_near:
        near = ant_paths(problem, rng, n_near, beta=nearest_beta, heuristic="nearest")
        pop = np.concatenate([pop, near], axis=0)
    if islands is None:
        islands = 4 if operators == "default" else 1
    best, best_cost, history, elites = genetic_search(
        problem,
        rng,
        pop,
        int(generations),
        operators,
        progress,
        reassign_prob,
        reinsert_prob,
        islands if operators == "default" else 1,
        guided,
    )
    if local_search_budget is None:
        local_search_budget = 0.15 if operators == "default" else 0.0
    budget = int(local_search_budget * int(pop_size) * max(int(generations), 1))
    if operators == "default" and budget > 0:
        best, best_cost = polish(problem, elites, best, best_cost, budget, wide_nodes)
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
