"""``python -m uavplan.planning.compile_kernels [MARKER]``: compile the planners' kernels once per install.

Runs every compiled kernel (``uavplan._kernels``) once through the code paths that call them, so
numba caches them on disk, then writes the marker that tells the next command they are compiled
(``uavplan.kernels.compile_and_mark``). ``./run`` runs it at install; a planning command starts it
in the background at the lowest priority when the kernels are not compiled yet
(``uavplan.kernels.for_command``). It lives here, not in ``uavplan.kernels``, because it calls the
planners, and the kernels' switch sits below them.
"""

from __future__ import annotations

import os
import signal
import sys

import numpy as np

from uavplan import kernels
from uavplan.model import evaluate
from uavplan.model.timing import PaperTiming
from uavplan.planning import aciga

MODULE = "uavplan.planning.compile_kernels"  # what ``kernels.for_command`` starts


def warm() -> None:
    """Compile every kernel (numba caches them on disk) by running the code paths that call them."""
    k = kernels._import()
    if k is None:
        return
    # Four nodes: more than aciga.GUIDE_NODES, so the guided picks' arrays have the layout of real runs.
    pos = np.array([[0.0, 0.0], [300.0, 0.0], [0.0, 400.0], [-200.0, -100.0], [100.0, -300.0]])
    pr = evaluate.RouteProblem(
        node_ids=(1, 2, 3, 4),
        pos_xy=pos,
        period_s=np.array([120.0, 400.0, 400.0, 400.0]),
        steps=8,
        speed_mps=10.0,
        swap_s=10.0,
        timing=PaperTiming().bind(pos, 10.0, 0.0),
    )
    paths = np.array([[0, 1, 2, 1, 3, 4, 2, 0], [0, 2, 1, 3, 1, 4, 1, 0], [0, 3, 1, 2, 4, 3, 1, 0]], dtype=np.int64)
    with kernels.forced(True):
        sc = evaluate.search_costs(pr, paths)
        aciga.resolve_min(pr, sc, np.arange(len(paths))[None, :])
        aciga._improves(pr, sc, 1e300)
        sc.resolve(pr, np.arange(len(paths)))
        leg = aciga.leg_times(pr)
        rng = np.random.default_rng(0)
        for _ in range(3):
            aciga._offspring_kernels(k, paths, rng, "default", pr.m, 1.0, 1.0, leg)
        aciga._offspring_kernels(k, paths, rng, "paper", pr.m, 0.5, 0.5, None)


def main(argv: list[str]) -> int:
    """Compile the kernels, then write the marker file (``argv``: [MARKER], default the install's)."""
    return kernels.compile_and_mark(warm, argv)


if __name__ == "__main__":  # pragma: no cover
    try:
        os.nice(19)  # the lowest priority: the planning command that started it comes first
        signal.signal(signal.SIGHUP, signal.SIG_IGN)  # outlive the terminal of the command
    except (OSError, AttributeError, ValueError):
        pass
    sys.exit(main(sys.argv[1:]))
