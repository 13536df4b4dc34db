"""Scale benchmark: the balanced allocator on planted instances, cost growth, and the speed targets.

    python benchmarks/bench_scale.py                    # everything (~15 min, one worker)
    python benchmarks/bench_scale.py --part planted     # planted 40 / 200 / 500 / 1000 sites
    python benchmarks/bench_scale.py --part growth      # 43 / 100 / 200 / 500 / 1000 sites, fitted exponent
    python benchmarks/bench_scale.py --part table6      # Table VI instances, balanced vs improved / ordinary
    python benchmarks/bench_scale.py --part targets     # `uavplan plan paper-43` wall; ACIGA paper-15 K = 22, 20 seeds
    python benchmarks/bench_scale.py --part recipe200   # missions/recipe-200.toml, 10 UAVs: balanced / improved; balanced --uavs auto

Every run uses **one worker process** (``workers = 1``) and runs in its own child process, one
at a time, so its peak memory (``ru_maxrss`` of that child) is its own. Planted instances come
from ``tools/make_planted.py`` (one angular sector per UAV, K = share + 3, every planted period
met with >= 8 % to spare; 20 sites per UAV). Each returned route is re-checked with the scalar
evaluator (``uavplan.model.evaluate.evaluate_path``), not with the plan's own flag.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import statistics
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
PLANTED = ((40, (0, 1, 2, "0:copter")), (200, (0, 1, 2, "0:copter")), (500, (0, 1, 2)), (1000, (0, 1, 2)))
GROWTH = (43, 100, 200, 500, 1000)


def scenario_for(spec: str):
    """'paper-43', 'recipe-200' (missions/), 'recipe:<seed>' (tools/make_paper43.py) or 'planted:<sites>:<seed>[:copter]'."""
    from uavplan.model.scenario import load_scenario, scenario_from_dict

    if spec in ("paper-43", "recipe-200"):
        return load_scenario(ROOT / "missions" / f"{spec}.toml")
    kind, *rest = spec.split(":")
    if kind == "recipe":
        import tomllib

        import make_paper43

        return scenario_from_dict(tomllib.loads(make_paper43.render(int(rest[0]))), where=spec)
    import make_planted

    sites, seed = int(rest[0]), int(rest[1])
    timing = rest[2] if len(rest) > 2 else "paper"
    return make_planted.planted(sites, max(1, sites // SITES_PER_UAV), seed=seed, timing=timing).scenario()


def one(spec: str, allocator: str, uavs: int | str | None) -> dict:
    """Plan one instance in this process (a child of the benchmark) and report its figures (``uavs="auto"``: min_fleet)."""
    from uavplan.planning.allocate import balance, min_fleet
    from uavplan.model.evaluate import RouteProblem, evaluate_path

    scen = scenario_for(spec)
    t0 = time.perf_counter()
    if uavs == "auto":
        plan = min_fleet(scen, allocator=allocator, workers=1)[1]
    else:
        plan = balance(scen, uavs=uavs, allocator=allocator, workers=1)
    wall = time.perf_counter() - t0
    ok = 0
    for u in plan.uavs:
        pr = RouteProblem.from_scenario(scen, u.nodes, steps=len(u.route) + 2, uav_id=u.id)
        ok += bool(evaluate_path(pr, pr.path_from_route(u.route)).feasible)
    fin = lambda v: v if math.isfinite(v) else None  # noqa: E731
    return {
        "spec": spec,
        "allocator": allocator,
        "sites": len(scen.nodes),
        "uavs": len(plan.uavs),
        "steps": plan.steps,
        "feasible": ok,
        "wall_s": wall,
        "dev": fin(plan.max_deviation),
        "cmax": fin(plan.max_difficulty),
        "runs": plan.extra.get("planner_runs", 0),
        "screen_runs": plan.extra.get("screen_runs", 0),
        "warm_runs": plan.extra.get("warm_runs", 0),
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "tried": [(t["uavs"], t["feasible"]) for t in plan.extra.get("fleet_search", {}).get("tried", [])],
    }


def child(spec: str, allocator: str = "balanced", uavs: int | str | None = None) -> dict:
    cmd = [sys.executable, str(Path(__file__)), "--one", spec, "--allocator", allocator] + (["--uavs", str(uavs)] if uavs else [])
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    r = json.loads(out.stdout.strip().splitlines()[-1])
    print("  ", json.dumps(r), flush=True)
    return r


def f(v, nd=3):
    return "inf" if v is None else f"{v:.{nd}f}"


def part_planted(out: list[str], seeds_cap: int) -> None:
    out += [
        "## Planted instances (balanced allocator, 1 worker)",
        "",
        "| sites | UAVs | K | seed | UAVs feasible (scalar) | wall s | full / warm / screening planner runs | dev | peak MB |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for sites, seeds in PLANTED:
        for seed in seeds[:seeds_cap]:
            r = child(f"planted:{sites}:{seed}")
            out.append(
                f"| {sites} | {r['uavs']} | {r['steps']} | {seed} | {r['feasible']}/{r['uavs']} | {r['wall_s']:.1f} | "
                f"{r['runs']} / {r['warm_runs']} / {r['screen_runs']} | {f(r['dev'])} | {r['peak_mb']:.0f} |"
            )
    out.append("")


def part_growth(out: list[str]) -> None:
    out += [
        "## Cost growth (balanced allocator, 1 worker; 43 = missions/paper-43.toml, the rest planted seed 0)",
        "",
        "| sites | UAVs | wall s | full planner runs | warm runs | screening runs | peak MB | UAVs feasible |",
        "|---|---|---|---|---|---|---|---|",
    ]
    rows = []
    for n in GROWTH:
        r = child("paper-43" if n == 43 else f"planted:{n}:0")
        rows.append(r)
        out.append(
            f"| {n} | {r['uavs']} | {r['wall_s']:.1f} | {r['runs']} | {r['warm_runs']} | {r['screen_runs']} | {r['peak_mb']:.0f} | "
            f"{r['feasible']}/{r['uavs']} |"
        )
    for which, sel in (("all rows", rows), ("planted rows only", [r for r in rows if r["spec"] != "paper-43"])):
        x = np.log([r["sites"] for r in sel])
        for key, label in (
            ("wall_s", "wall time"),
            ("runs", "full planner runs"),
            ("warm_runs", "warm runs"),
            ("peak_mb", "peak memory"),
        ):
            y = np.log([max(r[key], 1e-9) for r in sel])
            out.append(
                f"\nfitted exponent of {label} vs sites (least squares on log-log, {which}): **{np.polyfit(x, y, 1)[0]:.2f}**"
            )
    out.append("")


def part_table6(out: list[str]) -> None:
    out += [
        "## Table VI instances: balanced (1 worker)",
        "",
        "| instance | UAVs | balanced dev | balanced C_max | feasible | wall s | full / warm / screening runs |",
        "|---|---|---|---|---|---|---|",
    ]
    for spec in ("paper-43", "recipe:1", "recipe:2", "recipe:3", "recipe:4"):
        for N in (3, 6, 10):
            r = child(spec, "balanced", N)
            out.append(
                f"| {spec} | {N} | {f(r['dev'], 4)} | {f(r['cmax'])} | {r['feasible']}/{N} | {r['wall_s']:.1f} | "
                f"{r['runs']} / {r['warm_runs']} / {r['screen_runs']} |"
            )
    out.append("")


def part_compare(out: list[str]) -> None:
    out += [
        "## Planted instances: balanced against the paper's allocators (1 worker)",
        "",
        "| instance | allocator | UAVs feasible (scalar) | dev | wall s | full planner runs |",
        "|---|---|---|---|---|---|",
    ]
    for spec in ("planted:40:0", "planted:40:1", "planted:40:0:copter", "planted:200:0", "planted:200:1"):
        for alloc in ("balanced", "improved", "kmeans"):
            r = child(spec, alloc)
            out.append(f"| {spec} | {alloc} | {r['feasible']}/{r['uavs']} | {f(r['dev'])} | {r['wall_s']:.1f} | {r['runs']} |")
    out.append("")


def part_recipe200(out: list[str]) -> None:
    out += [
        "## 200-site recipe instance (missions/recipe-200.toml, K = 30, 1 worker)",
        "",
        "| allocator | UAVs | UAVs feasible (scalar) | dev | C_max | wall s | full / warm / screening runs | fleet sizes tried |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for alloc, uavs in (("balanced", 10), ("improved", 10), ("balanced", "auto")):
        r = child("recipe-200", alloc, uavs)
        tried = ", ".join(f"{n}: {'yes' if ok else 'no'}" for n, ok in r["tried"]) or "-"
        out.append(
            f"| {alloc} | {uavs} -> {r['uavs']} | {r['feasible']}/{r['uavs']} | {f(r['dev'], 4)} | {f(r['cmax'])} | "
            f"{r['wall_s']:.1f} | {r['runs']} / {r['warm_runs']} / {r['screen_runs']} | {tried} |"
        )
    out.append("")


def part_targets(out: list[str]) -> None:
    import tempfile

    out += ["## Targets", ""]
    for alloc, workers in (("balanced", None), ("balanced", "1"), ("improved", None), ("improved", "1")):
        walls = []
        for _ in range(3):
            with tempfile.TemporaryDirectory() as d:
                t0 = time.perf_counter()
                subprocess.run(
                    [
                        sys.executable,
                        "-m",
                        "uavplan",
                        "plan",
                        str(ROOT / "missions" / "paper-43.toml"),
                        "-o",
                        d,
                        "--allocator",
                        alloc,
                        "-q",
                    ]
                    + (["--workers", workers] if workers else []),
                    check=False,
                    env={**os.environ, "PYTHONPATH": str(ROOT)},
                )
                walls.append(time.perf_counter() - t0)
        out += [
            f"`uavplan plan missions/paper-43.toml -o DIR --allocator {alloc}{' --workers ' + workers if workers else ''}` "
            f"(export included{'' if workers else ', all cores'}), 3 runs: "
            f"{', '.join(f'{w:.1f}' for w in walls)} s wall (median {statistics.median(walls):.1f} s)",
            "",
        ]
    from uavplan.planning import aciga
    from uavplan.model.evaluate import RouteProblem
    from uavplan.model.scenario import load_scenario

    prob = RouteProblem.from_scenario(load_scenario(ROOT / "missions" / "paper-15.toml"), steps=22)
    ts, cs, J, feas = [], [], [], 0
    for s in range(20):
        t0, c0 = time.perf_counter(), time.process_time()
        sol = aciga.solve(prob, np.random.default_rng(s), pop_size=1000, generations=100)
        ts.append(time.perf_counter() - t0)
        cs.append(time.process_time() - c0)
        J.append(sol.eval.objective)
        feas += bool(sol.eval.feasible)
    out += [
        f"ACIGA paper-15 K = 22, pop 1000, 100 generations, default operators, 20 seeds: median {statistics.median(ts):.3f} s wall "
        f"({statistics.median(cs):.3f} s CPU), max/min J {max(J) / min(J):.5f} (min J {min(J):.5f}), feasible {feas}/20",
        "",
    ]


def part_warm(out: list[str]) -> None:
    """Warm start against a full and a screening ACIGA run on shares one site away from a plan's shares."""
    from uavplan.planning import aciga
    from uavplan.planning.allocate import balance, cluster_entropy
    from uavplan.model.evaluate import RouteProblem
    from uavplan.planning.warm import warm_solve

    out += [
        "## Warm start against full and screening runs (recipe-1, 3 UAVs, improved K-means' plan, K = 30)",
        "",
        "Each share of the plan takes single sites (the 3 of each other share nearest it): each new",
        "share is planned by a full ACIGA run (pop 1000 x 100), a screening run (pop 200 x 30) and a warm start",
        "from the share's route before the move.",
        "",
    ]
    scen = scenario_for("recipe:1")
    plan = balance(scen, uavs=3, allocator="improved", workers=1)
    X = {n.id: np.array(scen.positions_xy((n.id,))[1]) for n in scen.nodes}
    rows = []
    for a in plan.uavs:
        for b in plan.uavs:
            if a.id == b.id:
                continue
            near = sorted(b.nodes, key=lambda v: (min(np.hypot(*(X[v] - X[w])) for w in a.nodes), v))[:3]
            for v in near:
                nodes = tuple(sorted(a.nodes + (v,)))
                pr = RouteProblem.from_scenario(scen, nodes, steps=plan.steps)
                figs, times = [], []
                for pop, gens in ((1000, 100), (200, 30)):
                    rng = np.random.default_rng(np.random.SeedSequence(cluster_entropy(0, 0, nodes)))
                    t0 = time.perf_counter()
                    sol = aciga.solve(pr, rng, pop_size=pop, generations=gens)
                    times.append(time.perf_counter() - t0)
                    figs.append(sol.eval)
                t0 = time.perf_counter()
                _, ev = warm_solve(pr, a.route)
                times.append(time.perf_counter() - t0)
                rows.append((figs[0], figs[1], ev, times))
    fullJ = np.array([r[0].objective for r in rows])
    warmJ = np.array([r[2].objective for r in rows])
    dC_screen = np.array([r[1].difficulty - r[0].difficulty for r in rows])
    dC_warm = np.array([r[2].difficulty - r[0].difficulty for r in rows])
    out += [
        f"- shares compared: {len(rows)}; warm J lower than the full run's on {int((warmJ < fullJ).sum())}, equal on "
        f"{int((warmJ == fullJ).sum())}; warm J / full J: median {np.median(warmJ / fullJ):.4f}, range "
        f"{(warmJ / fullJ).min():.4f}..{(warmJ / fullJ).max():.4f}",
        f"- C of the screening run minus the full run's: median {np.median(dC_screen):+.4f}, range {dC_screen.min():+.4f}..{dC_screen.max():+.4f}",
        f"- C of the warm start minus the full run's: median {np.median(dC_warm):+.4f}, range {dC_warm.min():+.4f}..{dC_warm.max():+.4f}",
        f"- feasible: full {sum(r[0].feasible for r in rows)}, screening {sum(r[1].feasible for r in rows)}, warm {sum(r[2].feasible for r in rows)}",
        "- median seconds per share: full {:.3f}, screening {:.3f}, warm {:.3f}".format(
            *(statistics.median(r[3][i] for r in rows) for i in range(3))
        ),
        "",
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--part", choices=("planted", "growth", "table6", "compare", "targets", "recipe200", "warm", "all"), default="all"
    )
    ap.add_argument("--seeds", type=int, default=4, help="at most this many seeds (or seed:timing) per planted size")
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--allocator", default="balanced", help=argparse.SUPPRESS)
    ap.add_argument("--uavs", type=lambda v: v if v == "auto" else int(v), default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one(args.one, args.allocator, args.uavs)))
        return 0
    out = [
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}; "
        f"one worker; load average at start {os.getloadavg()[0]:.2f}",
        "",
    ]
    t0 = time.perf_counter()
    parts = ("targets", "planted", "growth", "compare", "table6") if args.part == "all" else (args.part,)
    for p in parts:
        {
            "planted": lambda: part_planted(out, args.seeds),
            "growth": lambda: part_growth(out),
            "table6": lambda: part_table6(out),
            "compare": lambda: part_compare(out),
            "targets": lambda: part_targets(out),
            "recipe200": lambda: part_recipe200(out),
            "warm": lambda: part_warm(out),
        }[p]()
    out.append(f"total {time.perf_counter() - t0:.0f} s; load average at end {os.getloadavg()[0]:.2f}")
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
