"""Regenerate missions/paper-15.toml: 15 nodes with the paper's Table III periods.

The paper does not publish its coordinates. These are our own: 15 points drawn with a fixed
seed, then scaled so that the shortest closed loop base -> all 15 -> base (2-opt, many restarts)
is 10 460 m, i.e. 1046 s at 10 m/s (the paper's Table IV flight time).

    .venv/bin/python tools/make_paper15.py > missions/paper-15.toml
"""

from __future__ import annotations

import numpy as np

PERIODS = {1300: (1, 5, 8), 1400: (2, 3, 4, 6, 10, 11, 15), 1500: (7, 9, 12, 13, 14)}
TARGET_M = 10_460.0


def tour_length(pts, order):
    p = pts[np.r_[0, order, 0]]
    return float(np.sqrt(((p[1:] - p[:-1]) ** 2).sum(axis=1)).sum())


def two_opt(pts, order):
    best = list(order)
    improved = True
    while improved:
        improved = False
        for i in range(len(best) - 1):
            for j in range(i + 1, len(best)):
                cand = best[:i] + best[i : j + 1][::-1] + best[j + 1 :]
                if tour_length(pts, cand) < tour_length(pts, best) - 1e-9:
                    best, improved = cand, True
    return best


def main() -> None:
    rng = np.random.default_rng(15)
    pts = np.vstack([[0.0, 0.0], rng.uniform(-1.0, 1.0, size=(15, 2)) * [1.0, 0.8] + [0.6, 0.3]])
    best = None
    for _ in range(60):
        order = two_opt(pts, list(rng.permutation(np.arange(1, 16))))
        L = tour_length(pts, order)
        if best is None or L < best[0]:
            best = (L, order)
    pts *= TARGET_M / best[0]
    period = {n: T for T, ids in PERIODS.items() for n in ids}
    print("# 15 nodes with the paper's Table III periods (Balanced multi-UAV path planning, §5.1).")
    print("# Coordinates are ours (tools/make_paper15.py): the shortest loop through all 15 is 1046 s")
    print("# at 10 m/s, the paper's Table IV flight time. Base: Canberra Model Aircraft Club field,")
    print("# the ArduPilot SITL default home.")
    print('name = "paper-15"\n')
    print("[base]\nlat = -35.363261\nlon = 149.165230\nalt_amsl_m = 584.0\n")
    print('[fleet]\nuavs = 1\nspeed_mps = 10.0\nswap_s = 60.0\nsteps = 22\naltitude_m = 40.0\ntiming = "paper"\n')
    print("[planner]\nbeta = 0.007\ngamma1 = 0.001\ngamma2 = 1000.0\nseed = 0\n")
    for n in range(1, 16):
        x, y = pts[n]
        print(f"[[nodes]]\nid = {n}\nx_m = {x:.1f}\ny_m = {y:.1f}\nperiod_s = {period[n]}\n")


if __name__ == "__main__":
    main()
