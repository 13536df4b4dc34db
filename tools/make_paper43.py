"""Regenerate missions/paper-43.toml, and the recipe for more instances like it.

43 nodes, periods 1300–1500 s, in three groups of unequal size and density around the base, so
that ordinary K-means (which splits by position only) hands one UAV far more work than the
others and part of it misses its periods, as in the paper's Figure 8.

    .venv/bin/python tools/make_paper43.py > missions/paper-43.toml
    .venv/bin/python tools/make_paper43.py --seed 7   # another instance of the same recipe
"""

from __future__ import annotations

import argparse

import numpy as np

# (count, centre x/y metres, spread metres)
GROUPS = ((8, (-1900.0, 300.0), 450.0), (12, (1200.0, 1900.0), 550.0), (23, (1700.0, -1500.0), 700.0))


def paper43_nodes(seed: int) -> list[tuple[int, float, float, int]]:
    """(id, x_m, y_m, period_s) for the recipe's 43 nodes, drawn with ``seed``."""
    rng = np.random.default_rng(seed)
    pts = []
    for count, (cx, cy), spread in GROUPS:
        for _ in range(count):
            while True:
                p = rng.normal([cx, cy], spread)
                if np.hypot(*p) > 300 and all(np.hypot(*(p - q)) > 120 for q in pts):
                    break
            pts.append(p)
    periods = rng.choice(np.arange(1300, 1501, 50), size=len(pts))
    return [(i + 1, float(x), float(y), int(T)) for i, ((x, y), T) in enumerate(zip(pts, periods))]


def render(seed: int) -> str:
    out = [
        f"# 43 nodes, 3 UAVs, K = 30 (the paper's §5.2 setting), recipe tools/make_paper43.py seed {seed}.",
        "# Three groups of 8, 12 and 23 nodes: ordinary K-means overloads one UAV.",
        "# Base: Canberra Model Aircraft Club field (the ArduPilot SITL default home).",
        f'name = "paper-43{"" if seed == 43 else f"-s{seed}"}"',
        "",
        "[base]\nlat = -35.363261\nlon = 149.165230\nalt_amsl_m = 584.0\n",
        '[fleet]\nuavs = 3\nspeed_mps = 10.0\nswap_s = 60.0\nsteps = 30\naltitude_m = 40.0\ntiming = "paper"\n',
        "[planner]\nbeta = 0.007\ngamma1 = 0.001\ngamma2 = 1000.0\nseed = 0\n",
    ]
    for nid, x, y, T in paper43_nodes(seed):
        out.append(f"[[nodes]]\nid = {nid}\nx_m = {x:.1f}\ny_m = {y:.1f}\nperiod_s = {T}\n")
    return "\n".join(out)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=43)
    print(render(ap.parse_args().seed))
