"""Our planner against peers and bounds: fleet size vs PyVRP, monotonicity in K, loops vs TSP tours, balance.

    python benchmarks/bench_peers.py                  # every part (about 1 h serially on 2 busy cores: fleet 13 min, steps 16, balance 27)
    python benchmarks/bench_peers.py --quick          # paper-43 only in fleet/steps/loops; 3 + 1 random instances
    python benchmarks/bench_peers.py --only fleet     # fleet | steps | loops | balance
    python benchmarks/bench_peers.py --only balance --budget 900   # stop starting random instances after 900 s

Parts:

- **fleet**: ``min_fleet(scen, seed=0)`` on missions/paper-43.toml, missions/recipe-200.toml and the
  planted 200 / 500 / 1000-site instances of benchmarks/bench_scale.py (``planted(sites, sites // 20,
  seed=0)``, timing "paper") against PyVRP given a real budget on the same single-visit formulation
  as ``uavplan/planning/vrp.py`` (one loop per UAV from the base, at most K − 2 sites, loop duration
  at most min(T_i − min_slack_s) − swap; ``pyvrp.minimise_fleet(data, MaxRuntime(10))``, then one
  solve at that fleet with ``MaxRuntime(20)``, seed 0), and ``fleet_lower_bound(scen).min_uavs``.
  Every UAV of ours and every PyVRP loop is re-checked by the scalar evaluator (a PyVRP loop at
  K = its sites + 2).
- **steps**: ``min_fleet`` on paper-43 and recipe-200 at steps 24, 30, 40 (per-uav), and at K = 30
  in fixed mode (the paper's one K).
- **loops**: for each UAV of the per-uav K = 30 auto plans (default objective, and
  ``[planner] objective = "flight-time"``): ``loop_bounds`` tour_s / lower_s, and for single-visit
  routes our flight_time_s / tour_s.
- **balance**: random instances of the paper's kind (43 sites uniform in a 5 km square round the
  base, periods from {1300, 1400, 1500} s, 3 UAVs, K = 30, timing "paper", 10 m/s, swap 60 s, seeds
  0..19; and 200 sites / 10 UAVs in a 7.5 km square, seeds 0..9): ``balance(allocator="balanced")``
  vs ``allocator="improved"`` (per-uav), and improved in fixed mode (the paper).

Every plan uses ``--workers`` worker processes (default 1: PyVRP is single-threaded too). Pure
measurement: prints the tables (Markdown) and writes nothing. Wall times depend on the load: the
load average is printed at the start and end.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
import statistics
import sys
import time
import tomllib
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from uavplan.model.evaluate import RouteProblem, evaluate_path  # noqa: E402
from uavplan.model.scenario import load_scenario, scenario_from_dict  # noqa: E402
from uavplan.planning.allocate import balance, min_fleet  # noqa: E402

SITES_PER_UAV = 20  # as benchmarks/bench_scale.py
PLANTED_SIZES = (200, 500, 1000)
PLANTED_SEED = 0
FLEET_TARGETS = {"paper-43": 2, "recipe-200": 8, "planted-200": 10, "planted-500": 25, "planted-1000": 50}
WALL_TARGETS = {"paper-43": 10.0, "recipe-200": 60.0, "planted-1000": 300.0}
STEPS = (24, 30, 40)
PEER_FLEET_S, PEER_SOLVE_S = 10, 20
PERIODS = (1300.0, 1400.0, 1500.0)


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def load(spec: str, steps_mode: str | None = None):
    """'paper-43' / 'recipe-200' (missions/) or 'planted-<sites>' (bench_scale's seed-0 planted instance)."""
    if spec in ("paper-43", "recipe-200"):
        return load_scenario(ROOT / "missions" / f"{spec}.toml", steps_mode=steps_mode)
    import make_planted

    sites = int(spec.split("-")[1])
    scen = make_planted.planted(sites, max(1, sites // SITES_PER_UAV), seed=PLANTED_SEED).scenario()
    if steps_mode is not None:
        scen = scen.replace(fleet=dataclasses.replace(scen.fleet, steps_mode=steps_mode))
    return scen


def with_fleet(scen, **kw):
    return scen.replace(fleet=dataclasses.replace(scen.fleet, **kw))


def recheck(scen, plan) -> int:
    """How many of the plan's UAVs the scalar evaluator finds feasible (each at its own K)."""
    ok = 0
    for u in plan.uavs:
        p = RouteProblem.from_scenario(scen, u.nodes, steps=len(u.route) + 2, uav_id=u.id)
        ok += bool(evaluate_path(p, p.path_from_route(u.route)).feasible)
    return ok


_AUTO: dict = {}


def auto(spec: str, scen, key, workers: int):
    """``min_fleet(scen, seed=0)``, its wall time and its re-check; cached by ``key`` within this run."""
    if key not in _AUTO:
        log(f"min_fleet {spec} {key} ...")
        t0 = time.perf_counter()
        n, plan = min_fleet(scen, seed=0, workers=workers)
        wall = time.perf_counter() - t0
        _AUTO[key] = (n, plan, wall, recheck(scen, plan))
        log(f"  -> {n} UAVs, feasible {plan.feasible}, {wall:.1f} s")
    return _AUTO[key]


def peer(scen) -> dict:
    """PyVRP with a real time budget on vrp.py's single-visit formulation; its loops re-checked by the evaluator."""
    from pyvrp import minimise_fleet
    from pyvrp.stop import MaxRuntime

    from uavplan.planning.vrp import _model, _routes, formulation

    t0 = time.perf_counter()
    ids, leg, cap, limit = formulation(scen)
    n = len(ids)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        data = _model(leg, cap, limit, n).data()
        fleet = int(minimise_fleet(data, MaxRuntime(PEER_FLEET_S), seed=0).num_available)
        res = _model(leg, cap, limit, fleet).solve(MaxRuntime(PEER_SOLVE_S), seed=0, display=False)
    routes = _routes(res, ids)
    wall = time.perf_counter() - t0
    ok = 0
    for seq in routes:
        p = RouteProblem.from_scenario(scen, tuple(sorted(seq)), steps=len(seq) + 2)
        ok += bool(evaluate_path(p, p.path_from_route(seq)).feasible)
    return {
        "fleet": fleet,
        "loops": len(routes),
        "covered": sum(map(len, routes)) == n,
        "pyvrp_feasible": bool(res.is_feasible()),
        "ok": ok,
        "wall": wall,
        "limit": limit,
    }


def part_fleet(out: list[str], specs, workers: int) -> None:
    from uavplan.planning.bounds import fleet_lower_bound

    out += [
        "## Fleet size: ours (`min_fleet`) vs PyVRP (same single-visit formulation, 10 s + 20 s) vs the lower bound",
        "",
        "| instance | sites | K | lower bound (argument) | ours: UAVs | ours: feasible (scalar) | ours: wall s | "
        "PyVRP: fleet / loops | PyVRP: loops feasible (scalar) | PyVRP: own feasibility | PyVRP: wall s | loop limit s | "
        "target fleet | ours ≤ PyVRP |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for spec in specs:
        scen = load(spec)
        lb = fleet_lower_bound(scen)
        n, plan, wall, ok = auto(spec, scen, (spec, scen.fleet.steps, "per-uav", "full"), workers)
        log(f"PyVRP peer {spec} ...")
        r = peer(scen)
        log(f"  -> {r}")
        valid = r["covered"] and r["pyvrp_feasible"] and r["ok"] == r["loops"]
        vs = ("yes" if n <= r["loops"] else f"no ({n} > {r['loops']})") + ("" if valid else "; PyVRP's loops no valid plan")
        out.append(
            f"| {spec} | {len(scen.nodes)} | {scen.fleet.steps} | {lb.min_uavs} ({lb.argument}) | {n} | {ok}/{len(plan.uavs)} | "
            f"{wall:.1f} | {r['fleet']} / {r['loops']} | {r['ok']}/{r['loops']}{'' if r['covered'] else ' (sites left out)'} | "
            f"{'yes' if r['pyvrp_feasible'] else 'no'} | {r['wall']:.1f} | {r['limit']:.0f} | ≤ {FLEET_TARGETS[spec]} | {vs} |"
        )
        print(out[-1], flush=True)
    out.append("")


def part_steps(out: list[str], specs, workers: int) -> None:
    out += [
        "## Fleet size against K (`min_fleet`, seed 0)",
        "",
        "| instance | mode | K | UAVs | feasible (scalar) | per-UAV K | wall s | fleet sizes tried |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for spec in specs:
        for mode, ks in (("per-uav", STEPS), ("fixed", (30,))):
            for K in ks:
                scen = with_fleet(load(spec), steps=K, steps_mode=mode)
                n, plan, wall, ok = auto(spec, scen, (spec, K, mode, "full"), workers)
                tried = ", ".join(
                    f"{t['uavs']}: {'yes' if t['feasible'] else 'no'}"
                    for t in plan.extra.get("fleet_search", {}).get("tried", [])
                )
                ks_ = ", ".join(str(u.steps or len(u.route) + 2) for u in plan.uavs)
                out.append(f"| {spec} | {mode} | {K} | {n} | {ok}/{len(plan.uavs)} | {ks_} | {wall:.1f} | {tried} |")
                print(out[-1], flush=True)
    out.append("")


def part_loops(out: list[str], specs, workers: int) -> None:
    from uavplan.planning.bounds import loop_bounds

    out += [
        "## Loops vs TSP tours (per-uav K = 30 auto plans)",
        "",
        "| instance | objective | UAV | sites | route steps | single-visit | flight s | tour_s | lower_s | flight / tour | tour optimal |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    summary = []
    for spec in specs:
        for objective in ("full", "flight-time"):
            scen = load(spec)
            scen = scen.replace(planner=dataclasses.replace(scen.planner, objective=objective))
            n, plan, wall, ok = auto(spec, scen, (spec, scen.fleet.steps, "per-uav", objective), workers)
            ratios = []
            for u in plan.uavs:
                lb = loop_bounds(scen, u.nodes, uav_id=u.id, seed=0)
                single = len(u.route) == len(u.nodes)
                ratio = u.flight_time_s / lb.tour_s if single else None
                if single:
                    ratios.append(ratio)
                out.append(
                    f"| {spec} | {objective} | {u.id} | {len(u.nodes)} | {len(u.route)} | {'yes' if single else 'no'} | "
                    f"{u.flight_time_s:.1f} | {lb.tour_s:.1f} | {lb.lower_s:.1f} | {'-' if ratio is None else f'{ratio:.4f}'} | "
                    f"{'yes' if lb.optimal else f'no (gap {lb.gap:.2%})'} |"
                )
                print(out[-1], flush=True)
            summary.append((spec, objective, n, ok, len(plan.uavs), wall, ratios))
    out += [
        "",
        "| instance | objective | UAVs (feasible, scalar) | wall s | single-visit UAVs | flight / tour: median | worst (farthest from 1) | within 1.000 ± 1 % |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for spec, objective, n, ok, N, wall, ratios in summary:
        if ratios:
            worst = max(ratios, key=lambda r: abs(r - 1))
            within = sum(abs(r - 1) <= 0.01 for r in ratios)
            med = f"{statistics.median(ratios):.4f}"
            w = f"{worst:.4f}"
        else:
            within, med, w = 0, "-", "-"
        out.append(
            f"| {spec} | {objective} | {n} ({ok}/{N}) | {wall:.1f} | {len(ratios)}/{N} | {med} | {w} | {within}/{len(ratios)} |"
        )
    out.append("")


def random_instance(sites: int, uavs: int, seed: int, side_m: float):
    """``sites`` uniform in a ``side_m`` square centred on the base, periods from {1300, 1400, 1500} s (paper-43's base and planner)."""
    paper = tomllib.loads((ROOT / "missions" / "paper-43.toml").read_text())
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-side_m / 2, side_m / 2, size=(sites, 2))
    T = rng.choice(PERIODS, size=sites)
    data = {
        "name": f"random-{sites}-s{seed}",
        "base": dict(paper["base"]),
        "fleet": {"uavs": uavs, "speed_mps": 10.0, "swap_s": 60.0, "steps": 30, "altitude_m": 40.0, "timing": "paper"},
        "planner": dict(paper["planner"]),
        "nodes": [
            {"id": i + 1, "x_m": round(float(x), 1), "y_m": round(float(y), 1), "period_s": float(t)}
            for i, ((x, y), t) in enumerate(zip(xy, T))
        ],
    }
    return scenario_from_dict(data, where=data["name"])


def fdev(v: float) -> str:
    return "inf" if not math.isfinite(v) else f"{v:.4f}"


def part_balance(out: list[str], sets, workers: int, budget_s: float | None) -> None:
    t_start = time.perf_counter()
    out += [
        "## Balance on random instances of the paper's kind (K = 30)",
        "",
        "| instance | UAVs | balanced dev | improved dev | improved (fixed) dev | feasible (scalar) bal / imp / imp fixed | "
        "wall s bal / imp / imp fixed | bal ≤ imp, all feasible |",
        "|---|---|---|---|---|---|---|---|",
    ]
    tally = {}
    for sites, uavs, side, seeds in sets:
        met, done = 0, 0
        for seed in seeds:
            if budget_s is not None and time.perf_counter() - t_start > budget_s:
                log(f"budget reached: {sites}-site instances from seed {seed} on not run")
                break
            scen = random_instance(sites, uavs, seed, side)
            rows = []
            for alloc, mode in (("balanced", "per-uav"), ("improved", "per-uav"), ("improved", "fixed")):
                s = with_fleet(scen, steps_mode=mode)
                log(f"{scen.name} {alloc} {mode} ...")
                t0 = time.perf_counter()
                plan = balance(s, uavs=uavs, allocator=alloc, seed=0, workers=workers)
                rows.append((plan, time.perf_counter() - t0, recheck(s, plan)))
                log(f"  -> dev {plan.max_deviation:.4f}, {rows[-1][2]}/{uavs}, {rows[-1][1]:.1f} s")
            (b, tb, fb), (i, ti, fi), (x, tx, fx) = rows
            ok = fb == uavs and b.max_deviation <= i.max_deviation
            met += ok
            done += 1
            out.append(
                f"| {scen.name} | {uavs} | {fdev(b.max_deviation)} | {fdev(i.max_deviation)} | {fdev(x.max_deviation)} | "
                f"{fb}/{uavs} / {fi}/{uavs} / {fx}/{uavs} | {tb:.1f} / {ti:.1f} / {tx:.1f} | {'yes' if ok else 'no'} |"
            )
            print(out[-1], flush=True)
        tally[sites] = (met, done, len(seeds))
    out.append("")
    for sites, (met, done, planned) in tally.items():
        out.append(f"- {sites} sites: target met on {met}/{done} instances run ({done} of {planned} planned run)")
    out.append("")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="paper-43 only; 3 random 43-site and 1 200-site instances")
    ap.add_argument("--only", choices=("fleet", "steps", "loops", "balance"), default=None)
    ap.add_argument("--instances", default=None, help="fleet / steps / loops: comma list of instances (e.g. planted-1000)")
    ap.add_argument("--workers", type=int, default=1, help="worker processes per plan (default 1)")
    ap.add_argument("--budget", type=float, default=None, help="balance: start no new instance after this many seconds")
    ap.add_argument("--small", type=int, default=None, help="balance: this many 43-site instances (default 20)")
    ap.add_argument("--large", type=int, default=None, help="balance: this many 200-site instances (default 10)")
    args = ap.parse_args()
    fleet_specs = ("paper-43",) if args.quick else ("paper-43", "recipe-200", *(f"planted-{s}" for s in PLANTED_SIZES))
    two = ("paper-43",) if args.quick else ("paper-43", "recipe-200")
    if args.instances:
        fleet_specs = two = tuple(args.instances.split(","))
    small = args.small if args.small is not None else (3 if args.quick else 20)
    large = args.large if args.large is not None else (1 if args.quick else 10)
    sets = ((43, 3, 5000.0, range(small)), (200, 10, 7500.0, range(large)))
    out = [
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}; "
        f"workers {args.workers}; load average at start {tuple(round(v, 2) for v in os.getloadavg())}",
        "",
    ]
    print(out[0], flush=True)
    t0 = time.perf_counter()
    parts = ("fleet", "steps", "loops", "balance") if args.only is None else (args.only,)
    for p in parts:
        if p == "fleet":
            part_fleet(out, fleet_specs, args.workers)
        elif p == "steps":
            part_steps(out, two, args.workers)
        elif p == "loops":
            part_loops(out, two, args.workers)
        else:
            part_balance(out, sets, args.workers, args.budget)
    out.append(f"total {time.perf_counter() - t0:.0f} s; load average at end {tuple(round(v, 2) for v in os.getloadavg())}")
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
