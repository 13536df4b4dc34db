"""The planners ACIGA is compared with (paper §5.1, Table V): plain GA, OACO, exhaustive search.

* ``solve_ga``: the GA of Algorithm 1 from a random valid initial population (paper §4.1's
  encoding: a random permutation of the nodes, then random fills with no equal neighbours).
* ``solve_oaco``: an ant colony iterated with pheromone updates (100 ants, 100 iterations as in
  the paper's comparison) and an overdue-aware heuristic.
* ``solve_exact``: every valid path of a tiny instance (≤ 7 nodes, K ≤ 10), evaluated in
  vectorised chunks; the true optimum of the search cost.

All return ``uavplan.planning.aciga.Solution`` and take randomness only from ``rng``.
"""

from __future__ import annotations

import time
import numpy as np

from uavplan.planning.aciga import (
    Progress,
    Solution,
    ant_paths,
    check_settings,
    check_solvable,
    genetic_search,
    make_solution,
    polish,
)
from uavplan.model.evaluate import RouteProblem, evaluate_population

EXACT_MAX_NODES = 7
EXACT_MAX_STEPS = 10


def random_paths(problem: RouteProblem, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` random valid paths (n, K): a random order of all nodes, then random fills.

    Paper §4.1: the first m interior steps are a random permutation (so every node is
    visited); each remaining step is a random node other than the one before it.
    """
    check_solvable(problem)
    K, m = problem.steps, problem.m
    paths = np.zeros((n, K), dtype=np.int64)
    paths[:, 1 : m + 1] = np.argsort(rng.random((n, m)), axis=1) + 1
    for k in range(m + 1, K - 1):
        # A uniform node other than the previous one: draw from m-1 values and skip it.
        r = rng.integers(1, m, size=n)
        paths[:, k] = r + (r >= paths[:, k - 1])
    return paths


def solve_ga(
    problem: RouteProblem,
    rng: np.random.Generator,
    *,
    pop_size: int = 1000,
    generations: int = 100,
    operators: str = "paper",
    progress: Progress = None,
) -> Solution:
    """Plain GA: Algorithm 1 without the ant colony (random valid initial population).

    ``operators`` defaults to "paper" (flip/swap/slide), the GA of the paper's Table V;
    "default" adds the reassign/reinsert mutations, islands and the budgeted local search of
    ``aciga.solve`` (everything but the ant colony).
    """
    check_settings(pop_size, generations, operators)
    t_start = time.perf_counter()
    pop = random_paths(problem, rng, int(pop_size))
    islands = 4 if operators == "default" else 1
    best, best_cost, history, elites = genetic_search(problem, rng, pop, int(generations), operators, progress, islands=islands)
    if operators == "default":
        budget = int(0.15 * int(pop_size) * max(int(generations), 1))
        best, best_cost = polish(problem, elites, best, best_cost, budget)
        if history:
            history[-1] = best_cost
    return make_solution(problem, best, history or [best_cost], "ga" if operators == "paper" else "ga-default", t_start)


def solve_oaco(
    problem: RouteProblem,
    rng: np.random.Generator,
    ants: int = 100,
    iterations: int = 100,
    *,
    alpha: float = 1.0,
    beta: float = 2.0,
    evaporation: float = 0.1,
    pheromone0: float = 1.0,
    progress: Progress = None,
) -> Solution:
    """Overdue-aware ant colony optimisation (the paper's ref. [14], as its Table V runs it).

    Each iteration ``ants`` ants build paths with ``p_ij ∝ τ_ij^α η_ij^β`` and the overdue-aware
    heuristic of ``ant_paths(heuristic="overdue")``. Then the trail evaporates,
    ``τ ← (1 − ρ) τ``, and the edges of the iteration's best and of the best so far each receive
    ``Q / cost``, with ``Q`` the best cost of the first iteration (so a first deposit is about
    ``pheromone0``). The trail is clamped to [0.01, 10] × ``pheromone0`` (max-min ant system)
    so that a very good path cannot freeze the colony. No local search.
    """
    if ants < 1 or iterations < 1:
        raise ValueError(f"oaco: ants and iterations must be >= 1, got {ants} and {iterations}")
    if not 0 <= evaporation <= 1:
        raise ValueError(f"oaco: evaporation must be in [0, 1], got {evaporation}")
    t_start = time.perf_counter()
    check_solvable(problem)
    n = problem.m + 1
    tau0 = float(pheromone0) if pheromone0 > 0 else 1.0
    tau = np.full((n, n), tau0)
    lo, hi = 0.01 * tau0, 10.0 * tau0
    best_path, best_cost, Q = None, np.inf, None
    history: list[float] = []
    for it in range(int(iterations)):
        paths = ant_paths(problem, rng, int(ants), alpha=alpha, beta=beta, pheromone=tau, heuristic="overdue")
        cost = evaluate_population(problem, paths).cost
        b = int(np.argmin(cost))
        if cost[b] < best_cost:
            best_path, best_cost = paths[b].copy(), float(cost[b])
        assert best_path is not None  # costs are finite: the first iteration sets it
        if Q is None:
            Q = max(float(cost[b]), 1e-9)
        tau *= 1.0 - evaporation
        for p, c in ((paths[b], float(cost[b])), (best_path, best_cost)):
            np.add.at(tau, (p[:-1], p[1:]), Q / max(c, 1e-12))
        np.clip(tau, lo, hi, out=tau)
        history.append(best_cost)
        if progress is not None:
            progress(it + 1, int(iterations))
    assert best_path is not None  # iterations >= 1
    return make_solution(problem, best_path, history, "oaco", t_start)


def count_valid_sequences(m: int, steps: int) -> int:
    """How many interior sequences have no equal neighbours: m (m−1)^(L−1), L = steps − 2."""
    L = steps - 2
    return m * (m - 1) ** (L - 1) if L >= 1 else 0


def solve_exact(problem: RouteProblem, chunk: int = 100_000, progress: Progress = None) -> Solution:
    """The true optimum of the search cost over every valid path (≤ 7 nodes, K ≤ 10).

    The interior sequences with no equal neighbours are numbered in mixed radix (first step:
    m choices, each later step: the m−1 nodes other than the previous one), decoded in chunks,
    filtered for coverage and evaluated with ``evaluate_population``. Ties go to the first path
    in that numbering, so the answer is deterministic. Raises ``ValueError`` above the limits.
    """
    m, K = problem.m, problem.steps
    if m > EXACT_MAX_NODES or K > EXACT_MAX_STEPS:
        raise ValueError(
            f"exact: only for tiny instances (at most {EXACT_MAX_NODES} nodes and steps <= {EXACT_MAX_STEPS}), "
            f"got {m} nodes and steps = {K}"
        )
    t_start = time.perf_counter()
    check_solvable(problem)
    L = K - 2
    total = count_valid_sequences(m, K)
    radix = max(m - 1, 1)
    best_path, best_cost = None, np.inf
    n_chunks = -(-total // chunk)
    for ci, start in enumerate(range(0, total, chunk)):
        codes = np.arange(start, min(start + chunk, total), dtype=np.int64)
        seq = np.empty((len(codes), L), dtype=np.int64)
        rest = codes.copy()
        # Digits from the last step back to the second; what remains is the first step.
        digits = np.empty((len(codes), max(L - 1, 0)), dtype=np.int64)
        for pos in range(L - 2, -1, -1):
            digits[:, pos] = rest % radix
            rest //= radix
        seq[:, 0] = rest
        for pos in range(1, L):
            seq[:, pos] = (seq[:, pos - 1] + 1 + digits[:, pos - 1]) % m
        seq += 1
        covered = np.ones(len(codes), dtype=bool)
        for j in range(1, m + 1):
            covered &= (seq == j).any(axis=1)
        seq = seq[covered]
        if len(seq):
            paths = np.zeros((len(seq), K), dtype=np.int64)
            paths[:, 1:-1] = seq
            cost = evaluate_population(problem, paths).cost
            b = int(np.argmin(cost))
            if cost[b] < best_cost:
                best_path, best_cost = paths[b].copy(), float(cost[b])
        if progress is not None:
            progress(ci + 1, n_chunks)
    assert best_path is not None  # check_solvable: some sequence covers every node
    return make_solution(problem, best_path, [best_cost], "exact", t_start)
