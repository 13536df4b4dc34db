"""Several bases, UAVs that differ (issue 27): the balanced allocator on planted multi-base instances.

    python benchmarks/bench_multibase.py                   # everything (~11 min, one worker)
    python benchmarks/bench_multibase.py --part planted    # 2-4 bases, 40-1000 sites, mixed speeds
    python benchmarks/bench_multibase.py --part heldout    # 12 more planted instances, not used while tuning (~6 min)
    python benchmarks/bench_multibase.py --part fleet      # --uavs auto (min_fleet) on the small instances
    python benchmarks/bench_multibase.py --seeds 1         # seed 0 only

Instances come from ``tools/make_planted.py --bases`` (``planted_bases``): 20 sites per UAV, the UAVs
dealt to the bases in turn with speeds 8, 10, 12 m/s in turn and the bases' swap times 60, 90 s in
turn, bases 6 km apart, one sector per UAV round its own base (radial extent scaled by its speed),
K = share + 3, each UAV's endurance its planted flight time + 25 %, every planted period met with
>= 8 % to spare. The planted allocation's own figures (``build_plan`` on the planted routes) are
printed beside the allocator's.

Every run uses **one worker process** (``workers = 1``) and runs in its own child process, one at
a time, so its peak memory is its own. ACIGA keeps the scenario's settings (the paper's: pop 1000,
100 generations), as bench_scale.py's planted instances do. Each returned route is re-checked
with the scalar evaluator (``evaluate_path``, as that UAV: its speed, base, swap, endurance), not
with the plan's own flag. "cross" counts the sites the plan gives to a UAV of another base than
the one whose UAV they were planted on.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

SITES_PER_UAV = 20
# (bases, sites, seeds)
PLANTED = ((2, 40, (0, 1, 2)), (2, 100, (0, 1, 2)), (3, 200, (0, 1, 2)), (3, 500, (0, 1)), (4, 500, (0,)), (4, 1000, (0,)))
# Instances not used to develop the multi-base starts, to check that they generalise (benchmarks/RESULTS-multibase.md
# says which set saw which change): other seeds, two bases with many sites, three bases at 1000 sites; then five more
# run once, after the last change.
HELD_OUT = (
    (2, 100, (3, 4)),
    (3, 200, (3, 4)),
    (2, 500, (0,)),
    (3, 1000, (0,)),
    (4, 1000, (1,)),
    (2, 200, (5,)),
    (4, 200, (5,)),
    (3, 300, (5,)),
    (4, 800, (2,)),
    (2, 1000, (0,)),
)
FLEET = ((2, 40, (0, 1, 2)), (2, 100, (0,)))


def instance(spec: str):
    """'<bases>:<sites>:<seed>' -> the ``Planted`` of tools/make_planted.py --bases."""
    import make_planted

    bases, sites, seed = (int(v) for v in spec.split(":"))
    return make_planted.planted_bases(sites, max(bases, sites // SITES_PER_UAV), bases, seed=seed)


def one(spec: str, uavs: str | None) -> dict:
    """Plan one instance in this process (a child of the benchmark) and report its figures (``uavs="auto"``: min_fleet)."""
    import warnings

    import make_planted

    from uavplan.model.evaluate import RouteProblem, evaluate_path
    from uavplan.planning.allocate import balance, min_fleet

    warnings.simplefilter("ignore", UserWarning)
    p = instance(spec)
    scen = p.scenario()
    planted = make_planted.planted_plan(p, scen)
    planted_base = {nid: scen.spec(uid).base for uid, (nodes, _) in zip(p.uav_ids, p.assignments) for nid in nodes}
    t0 = time.perf_counter()
    if uavs == "auto":
        plan = min_fleet(scen, workers=1, max_uavs=len(scen.roster))[1]
    else:
        plan = balance(scen, workers=1)
    wall = time.perf_counter() - t0
    ok, late, cross = 0, [], 0
    for u in plan.uavs:
        pr = RouteProblem.from_scenario(scen, u.nodes, steps=len(u.route) + 2, uav_id=u.id)
        good = bool(evaluate_path(pr, pr.path_from_route(u.route)).feasible)
        ok += good
        base = plan.aircraft[u.id]["base"]
        if not good:
            late.append(f"{u.id}@{base}")
        cross += sum(planted_base[n] != base for n in u.nodes)
    fin = lambda v: v if math.isfinite(v) else None  # noqa: E731
    return {
        "spec": spec,
        "bases": len(scen.all_bases),
        "sites": len(scen.nodes),
        "pool": len(scen.roster),
        "uavs": len(plan.uavs),
        "steps": plan.steps,
        "feasible": ok,
        "late": late,
        "cross": cross,
        "wall_s": wall,
        "dev": fin(plan.max_deviation),
        "cmax": fin(plan.max_difficulty),
        "planted_dev": fin(planted.max_deviation),
        "planted_cmax": fin(planted.max_difficulty),
        "planted_feasible": sum(u.feasible for u in planted.uavs),
        "runs": plan.extra.get("planner_runs", 0),
        "screen_runs": plan.extra.get("screen_runs", 0),
        "warm_runs": plan.extra.get("warm_runs", 0),
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "tried": [(t["uavs"], t["feasible"]) for t in plan.extra.get("fleet_search", {}).get("tried", [])],
    }


def child(spec: str, uavs: str | None = None) -> dict:
    cmd = [sys.executable, str(Path(__file__)), "--one", spec] + (["--uavs", uavs] if uavs else [])
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    r = json.loads(out.stdout.strip().splitlines()[-1])
    print("  ", json.dumps(r), flush=True)
    return r


def f(v, nd=3):
    return "inf" if v is None else f"{v:.{nd}f}"


def part_planted(out: list[str], seeds_cap: int, instances=PLANTED, title: str = "Planted multi-base instances") -> None:
    out += [
        f"## {title} (balanced allocator, 1 worker)",
        "",
        "| bases | sites | UAVs | K | seed | UAVs feasible (scalar) | late UAV@base | dev | C_max | planted dev | planted C_max "
        "| planted feasible | cross | wall s | full / warm / screening runs | peak MB |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for bases, sites, seeds in instances:
        for seed in seeds[:seeds_cap]:
            r = child(f"{bases}:{sites}:{seed}")
            out.append(
                f"| {bases} | {sites} | {r['uavs']} | {r['steps']} | {seed} | {r['feasible']}/{r['uavs']} | "
                f"{', '.join(r['late']) or '-'} | {f(r['dev'])} | {f(r['cmax'])} | {f(r['planted_dev'])} | "
                f"{f(r['planted_cmax'])} | {r['planted_feasible']}/{r['pool']} | {r['cross']} | {r['wall_s']:.1f} | "
                f"{r['runs']} / {r['warm_runs']} / {r['screen_runs']} | {r['peak_mb']:.0f} |"
            )
    out.append("")


def part_fleet(out: list[str], seeds_cap: int) -> None:
    out += [
        "## --uavs auto (min_fleet, balanced, 1 worker; at most the roster's UAVs)",
        "",
        "| bases | sites | roster | seed | fleet found | UAVs feasible (scalar) | dev | planted dev | sizes tried | wall s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for bases, sites, seeds in FLEET:
        for seed in seeds[:seeds_cap]:
            r = child(f"{bases}:{sites}:{seed}", "auto")
            tried = ", ".join(f"{n}: {'yes' if ok else 'no'}" for n, ok in r["tried"]) or "-"
            out.append(
                f"| {bases} | {sites} | {r['pool']} | {seed} | {r['uavs']} | {r['feasible']}/{r['uavs']} | {f(r['dev'])} | "
                f"{f(r['planted_dev'])} | {tried} | {r['wall_s']:.1f} |"
            )
    out.append("")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--part", choices=("planted", "heldout", "fleet", "all"), default="all")
    ap.add_argument("--seeds", type=int, default=3, help="at most this many seeds per instance size")
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--uavs", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one(args.one, args.uavs)))
        return 0
    out = [
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}; "
        f"one worker; load average at start {os.getloadavg()[0]:.2f}",
        "",
    ]
    t0 = time.perf_counter()
    parts = ("planted", "heldout", "fleet") if args.part == "all" else (args.part,)
    run = {
        "planted": lambda: part_planted(out, args.seeds),
        "heldout": lambda: part_planted(out, args.seeds, HELD_OUT, "Held-out planted multi-base instances"),
        "fleet": lambda: part_fleet(out, args.seeds),
    }
    for p in parts:
        run[p]()
    out.append(f"total {time.perf_counter() - t0:.0f} s; load average at end {os.getloadavg()[0]:.2f}")
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
