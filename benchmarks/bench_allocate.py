"""Balanced allocation against the paper's Table VI (docs/MODEL.md §9), plus a 200-node / 10-UAV run.

    .venv/bin/python benchmarks/bench_allocate.py            # paper ACIGA settings (pop 1000, 100 gen)
    .venv/bin/python benchmarks/bench_allocate.py --quick    # pop 200, 30 generations, paper-43 only
    .venv/bin/python benchmarks/bench_allocate.py --only large

Instances: missions/paper-43.toml and four more from the same recipe (tools/make_paper43.py,
seeds 1-4), each for 3, 6 and 10 UAVs, K = 30, planner seed 0. For each: ordinary K-means
(+ ACIGA per cluster) against improved K-means (docs/MODEL.md §8): maximum deviation C_max − C_min, C_max,
how many UAVs meet every period, wall time. Then 200 nodes / 10 UAVs (the same recipe scaled:
counts x 200/43, distances and spreads x 1.5), improved K-means, wall time and peak
memory (ru_maxrss of this process and of its worker processes).

Every scenario is loaded with ``steps_mode="fixed"`` (the paper's one K for every UAV, as Table VI
has it; the default since 2790408 is "per-uav"), so these figures stay those of
benchmarks/RESULTS-allocate.md.

Targets (issue 4): improved deviation <= 0.2 x ordinary and <= 0.5 at every fleet size (the
paper: 0.1486, 0.0750, 0.3674); every UAV feasible on paper-43 with 3 UAVs; a 43-node / 3-UAV
plan in <= 20 s wall on 2 cores; 200 nodes / 10 UAVs in <= 120 s and <= 1 GB.
Wall times depend on the machine's load: the script prints the load average before and after.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
import resource
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import make_paper43  # noqa: E402
from uavplan.planning.allocate import balance, resolve_workers  # noqa: E402
from uavplan.model.scenario import load_scenario, scenario_from_dict  # noqa: E402

PAPER_TABLE_VI = {3: (6.6327, 0.1486), 6: (3.4628, 0.0750), 10: (4.2047, 0.3674)}
FLEETS = (3, 6, 10)
SEEDS = (1, 2, 3, 4)
# 200 nodes over 10 UAVs is 20 per UAV (43 / 3 is ~14): the area grows by 1.5² so that a UAV's
# share stays comparable; the group sizes scale with the node count.
LARGE_SCALE = 1.5


def instance(seed: int):
    if seed == 43:
        return load_scenario(ROOT / "missions" / "paper-43.toml", steps_mode="fixed")
    return scenario_from_dict(tomllib.loads(make_paper43.render(seed)), where=f"recipe seed {seed}", steps_mode="fixed")


def large_instance(n: int = 200, seed: int = 200, scale: float = LARGE_SCALE):
    """The recipe with ``n`` nodes: group sizes x n/43, distances and spreads x ``scale``."""
    f = n / 43
    counts = [round(c * f) for c, *_ in make_paper43.GROUPS]
    counts[-1] += n - sum(counts)
    saved = make_paper43.GROUPS
    make_paper43.GROUPS = tuple((k, b, d * scale, s * scale) for k, (_, b, d, s) in zip(counts, saved))
    try:
        text = make_paper43.render(seed)
    finally:
        make_paper43.GROUPS = saved
    data = tomllib.loads(text)
    data["name"] = f"recipe-{n}"
    data["fleet"]["uavs"] = 10
    return scenario_from_dict(data, where=f"recipe {n} nodes", steps_mode="fixed")


def with_aciga(scen, pop: int, gens: int):
    return scen.replace(planner=dataclasses.replace(scen.planner, pop_size=pop, generations=gens))


def fmt(v: float, nd: int = 4) -> str:
    return "inf" if math.isinf(v) else f"{v:.{nd}f}"


def run_one(scen, N: int, allocator: str, workers: int):
    t0 = time.perf_counter()
    plan = balance(scen, uavs=N, allocator=allocator, workers=workers)
    wall = time.perf_counter() - t0
    return plan, wall


def maxrss_mb() -> tuple[float, float]:
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return own, kids


def table_vi(seeds, fleets, pop, gens, workers, out):
    out.append(
        "| instance | UAVs | ordinary dev | improved dev | ratio | ordinary C_max | improved C_max | feasible UAVs ord / imp | wall s ord / imp | planner runs imp |"
    )
    out.append("|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for seed in seeds:
        scen = with_aciga(instance(seed), pop, gens)
        for N in fleets:
            o, to = run_one(scen, N, "kmeans", workers)
            i, ti = run_one(scen, N, "improved", workers)
            ratio = i.max_deviation / o.max_deviation if math.isfinite(o.max_deviation) and o.max_deviation > 0 else float("nan")
            fo, fi = sum(u.feasible for u in o.uavs), sum(u.feasible for u in i.uavs)
            line = (
                f"| {scen.name} | {N} | {fmt(o.max_deviation)} | {fmt(i.max_deviation)} | {ratio:.3f} | {fmt(o.max_difficulty, 3)} | "
                f"{fmt(i.max_difficulty, 3)} | {fo}/{N} / {fi}/{N} | {to:.1f} / {ti:.1f} | {i.extra['planner_runs']} |"
            )
            out.append(line)
            print(line, flush=True)
            rows.append((scen.name, N, o, i, to, ti, ratio))
    return rows


def summary(rows, out):
    out.append("")
    out.append(
        "| UAVs | paper ordinary -> improved | ours: mean ordinary -> mean improved | worst ratio | worst improved dev | all UAVs feasible (improved) |"
    )
    out.append("|---|---|---|---|---|---|")
    for N in sorted({r[1] for r in rows}):
        rs = [r for r in rows if r[1] == N]
        po, pi = PAPER_TABLE_VI[N]
        mo = np.mean([r[2].max_deviation for r in rs])
        mi = np.mean([r[3].max_deviation for r in rs])
        worst_ratio = max(r[6] for r in rs)
        worst = max(r[3].max_deviation for r in rs)
        feas = sum(r[3].feasible for r in rs)
        out.append(
            f"| {N} | {po} -> {pi} | {mo:.4f} -> {mi:.4f} | {worst_ratio:.3f} | {worst:.4f} | {feas}/{len(rs)} instances |"
        )


def large(pop, gens, workers, out):
    scen = with_aciga(large_instance(), pop, gens)
    o, to = run_one(scen, 10, "kmeans", workers)
    t0 = time.perf_counter()
    plan = balance(scen, uavs=10, allocator="improved", workers=workers)
    wall = time.perf_counter() - t0
    own, kids = maxrss_mb()
    out.append("")
    out.append(
        "| instance | UAVs | ordinary dev | improved dev | ordinary C_max | improved C_max | feasible UAVs ord / imp "
        "| wall s ord / imp | planner runs imp | max RSS MB (main / largest worker) |"
    )
    out.append("|---|---|---|---|---|---|---|---|---|---|")
    line = (
        f"| {scen.name} ({len(scen.nodes)} nodes) | 10 | {fmt(o.max_deviation)} | {fmt(plan.max_deviation)} | "
        f"{fmt(o.max_difficulty, 3)} | {fmt(plan.max_difficulty, 3)} | {sum(u.feasible for u in o.uavs)}/10 / "
        f"{sum(u.feasible for u in plan.uavs)}/10 | {to:.1f} / {wall:.1f} | {plan.extra['planner_runs']} | {own:.0f} / {kids:.0f} |"
    )
    out.append(line)
    print(line, flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="pop 200, 30 generations, paper-43 only")
    ap.add_argument("--pop", type=int, default=None)
    ap.add_argument("--gens", type=int, default=None)
    ap.add_argument("--workers", type=int, default=0, help="0 = all cores (default)")
    ap.add_argument("--only", choices=("table", "large"), default=None)
    ap.add_argument("--seeds", default=None, help="comma list of recipe seeds (43 = missions/paper-43.toml)")
    ap.add_argument("--uavs", default=None, help="comma list of fleet sizes (default 3,6,10)")
    args = ap.parse_args()
    pop = args.pop or (200 if args.quick else 1000)
    gens = args.gens or (30 if args.quick else 100)
    seeds = tuple(int(s) for s in args.seeds.split(",")) if args.seeds else ((43,) if args.quick else (43, *SEEDS))
    fleets = tuple(int(s) for s in args.uavs.split(",")) if args.uavs else FLEETS
    workers = resolve_workers(args.workers, instance(43))
    out = [
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"numpy {np.__version__}; workers {workers}; ACIGA pop {pop}, {gens} generations; "
        f"load average at start {os.getloadavg()[0]:.2f}",
        "",
    ]
    print(out[0], flush=True)
    t0 = time.perf_counter()
    if args.only in (None, "table"):
        rows = table_vi(seeds, fleets, pop, gens, workers, out)
        summary(rows, out)
    if args.only in (None, "large"):
        large(pop, gens, workers, out)
    out.append("")
    out.append(f"total {time.perf_counter() - t0:.0f} s; load average at end {os.getloadavg()[0]:.2f}")
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
