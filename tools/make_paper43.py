"""Regenerate missions/paper-43.toml, and the recipe for more instances like it.

43 nodes, periods 1300–1500 s, in three groups of unequal size (8, 12 and 23 nodes) that lie
round the base and touch one another, so that ordinary K-means (which splits by position only)
hands the 23-node group to one UAV, which then misses part of its periods (the paper's
Figure 8), while moving the groups' borders (improved K-means) can give every UAV a feasible,
balanced share. Groups: (count, bearing from east in degrees, distance from the base in
metres, spread in metres); positions are normal round each group's centre.

    .venv/bin/python tools/make_paper43.py > missions/paper-43.toml
    .venv/bin/python tools/make_paper43.py --seed 7   # another instance of the same recipe
    .venv/bin/python tools/make_paper43.py --sites 200 --scale 1.5 --seed 200 --uavs 10 > missions/recipe-200.toml

``--sites N --scale S`` is the recipe scaled as benchmarks/bench_allocate.py scales it: group
sizes x N/43 (rounded, the last group takes the remainder), distances and spreads x S.
"""

from __future__ import annotations

import argparse

import numpy as np

# (count, bearing deg, distance m, spread m)
GROUPS = ((8, 160.0, 1300.0, 460.0), (12, 70.0, 1400.0, 500.0), (23, -40.0, 1500.0, 720.0))
MIN_FROM_BASE_M = 300.0
MIN_APART_M = 120.0


def paper43_nodes(seed: int) -> list[tuple[int, float, float, int]]:
    """(id, x_m, y_m, period_s) for the recipe's 43 nodes, drawn with ``seed``."""
    rng = np.random.default_rng(seed)
    pts = []
    for count, bearing, dist, spread in GROUPS:
        a = np.deg2rad(bearing)
        centre = np.array([dist * np.cos(a), dist * np.sin(a)])
        for _ in range(count):
            while True:
                p = rng.normal(centre, spread)
                if np.hypot(*p) > MIN_FROM_BASE_M and all(np.hypot(*(p - q)) > MIN_APART_M for q in pts):
                    break
            pts.append(p)
    periods = rng.choice(np.arange(1300, 1501, 50), size=len(pts))
    return [(i + 1, float(x), float(y), int(T)) for i, ((x, y), T) in enumerate(zip(pts, periods))]


def scaled_groups(n: int, scale: float) -> tuple[tuple[int, float, float, float], ...]:
    """GROUPS with the counts scaled to ``n`` nodes and distances and spreads x ``scale``."""
    counts = [round(c * n / 43) for c, *_ in GROUPS]
    counts[-1] += n - sum(counts)
    return tuple((k, b, d * scale, s * scale) for k, (_, b, d, s) in zip(counts, GROUPS))


def render_scaled(n: int, scale: float, seed: int, uavs: int) -> str:
    """The recipe with ``n`` nodes (see the module docstring), ``uavs`` UAVs, K = 30, named recipe-<n>."""
    global GROUPS
    saved = GROUPS
    GROUPS = scaled_groups(n, scale)
    try:
        text = render(seed)
    finally:
        GROUPS = saved
    head = [
        f"# {n} nodes, {uavs} UAVs, K = 30: the paper-43 recipe scaled (tools/make_paper43.py --sites {n} --scale {scale:g} "
        f"--seed {seed} --uavs {uavs}):",
        f"# group sizes x {n}/43, distances and spreads x {scale:g}. The benchmarks' large instance.",
    ]
    body = text.split("\n")[3:]  # drop render()'s comment lines and its name line
    body = [ln for ln in body if not ln.startswith("name = ")]
    body[0:0] = [f'name = "recipe-{n}"']
    out = "\n".join(head + body)
    return out.replace("\nuavs = 3\n", f"\nuavs = {uavs}\n", 1)


def render(seed: int) -> str:
    out = [
        f"# 43 nodes, 3 UAVs, K = 30 (the paper's §5.2 setting), recipe tools/make_paper43.py seed {seed}.",
        "# Three touching groups of 8, 12 and 23 nodes: ordinary K-means overloads one UAV.",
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
    ap.add_argument("--sites", type=int, default=None, help="scale the recipe to this many nodes")
    ap.add_argument("--scale", type=float, default=1.0, help="with --sites: distances and spreads x this")
    ap.add_argument("--uavs", type=int, default=3, help="with --sites: the fleet size written")
    a = ap.parse_args()
    print(render(a.seed) if a.sites is None else render_scaled(a.sites, a.scale, a.seed, a.uavs))
