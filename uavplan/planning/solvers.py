"""One entry point for every single-UAV planner: ``solve(problem, rng, algorithm=...)``.

``algorithm`` picks the planner (docs/MODEL.md §7 and the paper's Table V):

* ``"aciga"`` (the default): ``uavplan.planning.aciga.solve``, the paper's planner;
* ``"ga"``: ``uavplan.planning.baselines.solve_ga``, the GA without the ant colony;
* ``"oaco"``: ``uavplan.planning.baselines.solve_oaco``, the overdue-aware ant colony;
* ``"exact"``: ``uavplan.planning.baselines.solve_exact``, every valid path of a tiny instance.

Settings not given come from ``planner`` (a ``PlannerParams``, e.g. ``scenario.planner``) when
one is passed, else from each algorithm's own defaults; so ``solve(problem, rng)`` is exactly
``uavplan.planning.aciga.solve(problem, rng)``. Every planner returns a ``uavplan.planning.aciga.Solution``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from uavplan.planning import aciga, baselines
from uavplan.planning.aciga import Progress, Solution
from uavplan.errors import RouteError
from uavplan.model.evaluate import RouteProblem

if TYPE_CHECKING:
    from uavplan.model.scenario import PlannerParams

ALGORITHMS = ("aciga", "ga", "oaco", "exact")


def solve(
    problem: RouteProblem,
    rng: np.random.Generator | None = None,
    *,
    algorithm: str = "aciga",
    planner: PlannerParams | None = None,
    pop_size: int | None = None,
    generations: int | None = None,
    operators: str | None = None,
    progress: Progress = None,
    **options: Any,
) -> Solution:
    """Plan one UAV's path over ``problem`` with ``algorithm`` (one of ``ALGORITHMS``).

    ``rng`` is the one source of randomness (every algorithm but "exact" needs it).
    ``pop_size`` and ``generations`` are the population and generation counts of ACIGA and the
    GA, and the ants and iterations of OACO (default 100 each, as in the paper's comparison);
    "exact" has neither. ``operators`` ("default" or "paper") applies to ACIGA and the GA; the GA
    takes "paper" unless told otherwise. With ``planner``, ACIGA also takes its ant-colony
    settings (``aco_alpha``, ``aco_beta``, ``aco_pheromone0``) from it, and OACO its ``alpha``,
    ``beta``, ``evaporation`` and ``pheromone0``. Further keyword ``options`` go to the
    algorithm's own function unchanged (e.g. ``local_search_budget`` for ACIGA, ``chunk`` for
    "exact"). ``progress(done, total)`` is called as the search advances.

    An unknown algorithm, or a missing ``rng``, is a ``RouteError`` naming the value; bad
    settings raise the algorithm's own ``ValueError`` (or ``TypeError`` for an unknown option).
    """
    if algorithm not in ALGORITHMS:
        raise RouteError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
    if algorithm == "exact":
        return baselines.solve_exact(problem, progress=progress, **options)
    if rng is None:
        raise RouteError(f"algorithm {algorithm!r} is randomised: pass rng (e.g. np.random.default_rng(seed))")
    settings: dict[str, Any] = {}
    if algorithm == "oaco":
        if planner is not None:
            settings.update(
                alpha=planner.aco_alpha,
                beta=planner.aco_beta,
                evaporation=planner.aco_evaporation,
                pheromone0=planner.aco_pheromone0,
            )
        return baselines.solve_oaco(
            problem,
            rng,
            ants=100 if pop_size is None else pop_size,
            iterations=100 if generations is None else generations,
            progress=progress,
            **{**settings, **options},
        )
    if planner is not None:
        settings.update(pop_size=planner.pop_size, generations=planner.generations)
        if algorithm == "aciga":
            settings.update(
                operators=planner.operators,
                aco_alpha=planner.aco_alpha,
                aco_beta=planner.aco_beta,
                aco_pheromone0=planner.aco_pheromone0,
            )
    for name, value in (("pop_size", pop_size), ("generations", generations), ("operators", operators)):
        if value is not None:
            settings[name] = value
    if algorithm == "ga":
        return baselines.solve_ga(problem, rng, progress=progress, **{**settings, **options})
    return aciga.solve(problem, rng, progress=progress, **{**settings, **options})
