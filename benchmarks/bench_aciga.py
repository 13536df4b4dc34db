"""ACIGA against the paper's figures (docs/MODEL.md §9) and against its baselines, on missions/paper-15.toml.

    .venv/bin/python benchmarks/bench_aciga.py           # full: 20 seeds, 50 tiny instances
    .venv/bin/python benchmarks/bench_aciga.py --quick   # 5 seeds, 15 tiny instances

Prints three tables and (full runs, or with --out) writes them to benchmarks/RESULTS-aciga.md:

* Table IV (K = 17): flight time S, mean and variance of the waiting factors, for the
  flight-time-only and the full objective, next to the paper's values.
* Table V (K = 22): max / min / mean objective J over the seeds and the median seconds per
  solve for ACIGA with the paper's operators, ACIGA with the default operators, the plain GA
  and OACO; peak memory of one solve (tracemalloc, measured in a separate untimed run).
* Optimality: random tiny instances (4-7 nodes, K <= 10) where the exhaustive solver gives the
  true optimum: how often the default planner reaches it, and the worst relative gap.

The paper does not publish its coordinates; our paper-15 instance has the same periods and a
shortest loop of 1046 s, so its numbers are shapes to compare, not values to match.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from uavplan.planning import aciga, baselines  # noqa: E402
from uavplan.model.evaluate import RouteProblem, evaluate_population  # noqa: E402
from uavplan.model.scenario import load_scenario  # noqa: E402
from uavplan.model.timing import PaperTiming  # noqa: E402

PAPER_TABLE_IV = {"flight-time": (1046, 5.56, 48), "full": (1065, 6.54, 54)}
PAPER_TABLE_V = {
    "ACIGA": (2.260, 2.257, None, 21.4),
    "GA": (2.331, 2.257, None, 20.9),
    "FA": (3.053, 2.259, None, 60.6),
    "OACO": (3.053, 2.259, None, 922.2),
}


def load() -> float:
    try:
        return os.getloadavg()[0]
    except OSError:  # pragma: no cover
        return float("nan")


def peak_rss_mb() -> float:
    try:
        import resource
    except ImportError:  # pragma: no cover - not on Windows
        return float("nan")
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux reports KiB


def solvers():
    """(label, paper row, function(problem, rng) -> Solution)."""
    return [
        ("ACIGA paper operators", "ACIGA", lambda p, r: aciga.solve(p, r, operators="paper")),
        ("ACIGA default operators", "ACIGA", lambda p, r: aciga.solve(p, r, operators="default")),
        ("GA (random init, paper operators)", "GA", lambda p, r: baselines.solve_ga(p, r)),
        ("OACO (100 ants x 100 iterations)", "OACO", lambda p, r: baselines.solve_oaco(p, r)),
    ]


def peak_memory_mb(fn, problem) -> float:
    tracemalloc.start()
    try:
        fn(problem, np.random.default_rng(12345))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / 2**20


def table_iv(scen, seeds) -> list[str]:
    out = [
        "## Table IV: K = 17, one UAV over the 15 nodes",
        "",
        f"ACIGA, pop 1000, 100 generations; the best of seeds {seeds[0]}..{seeds[-1]} "
        "(the objective's spread over all seeds in the last column).",
        "",
        "| objective | operators | S (s) ours | S paper | mean V ours | mean V paper | var V ours | var V paper | objective min..max over seeds |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    routes = []
    for obj, ops in (("flight-time", "paper"), ("flight-time", "default"), ("full", "paper"), ("full", "default")):
        prob = RouteProblem.from_scenario(scen, steps=17, objective=obj)
        sols = [aciga.solve(prob, np.random.default_rng(s), operators=ops) for s in seeds]
        best = min(sols, key=lambda s: s.history[-1])
        e = best.eval
        js = [s.eval.objective for s in sols]
        S_p, V_p, var_p = PAPER_TABLE_IV[obj]
        out.append(
            f"| {obj} | {ops} | {e.flight_time_s:.1f} | {S_p} | {e.mean_waiting_factor:.2f} | {V_p} | "
            f"{e.variance_waiting_factor:.1f} | {var_p} | {min(js):.5f}..{max(js):.5f} |"
        )
        routes.append(f"- {obj}, {ops}: base {' '.join(map(str, prob.route_from_path(best.path)))} base")
    return out + ["", "Best routes:", ""] + routes


def run_seeds(fn, prob, seeds):
    js, ts, cs, feas = [], [], [], 0
    for s in seeds:
        t, c = time.perf_counter(), time.process_time()
        sol = fn(prob, np.random.default_rng(s))
        ts.append(time.perf_counter() - t)
        cs.append(time.process_time() - c)
        js.append(sol.eval.objective)
        feas += sol.eval.feasible
    return js, ts, cs, feas


def interleaved(planners, prob, seeds) -> dict:
    """Run every planner on every seed, seeds outer and planners inner, so that all of them see
    the same machine load (the 2 cores are shared); returns label -> (J list, wall, CPU, feasible)."""
    runs = {label: ([], [], [], 0) for label, fn in planners}
    for s in seeds:
        for label, fn in planners:
            js, ts, cs, feas = run_seeds(fn, prob, [s])
            a = runs[label]
            runs[label] = (a[0] + js, a[1] + ts, a[2] + cs, a[3] + feas)
    return runs


def table_v(scen, seeds) -> list[str]:
    prob = RouteProblem.from_scenario(scen, steps=22, objective="full")
    out = [
        f"## Table V: K = 22, objective J, {len(seeds)} seeds each",
        "",
        "pop 1000 / 100 generations for ACIGA and GA; 100 ants x 100 iterations for OACO. Wall and CPU "
        "seconds are medians per solve (CPU time is less disturbed by the other jobs on the machine); "
        "peak MB is tracemalloc's peak over one separate solve.",
        "",
        "| planner | max J | min J | mean J | max/min | median wall s | median CPU s | peak MB | feasible | paper max / min / s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    # Seeds outer, planners inner: every planner sees the same machine load (the 2 cores are shared).
    load0 = load()
    runs = interleaved([(label, fn) for label, _, fn in solvers()], prob, seeds)
    print(f"  Table V runs done (load {load0:.2f} -> {load():.2f})", file=sys.stderr, flush=True)
    cpu = {}
    for label, paper, fn in solvers():
        js, ts, cs, feas = runs[label]
        cpu[label] = statistics.median(cs)
        mem = peak_memory_mb(fn, prob)
        pm = PAPER_TABLE_V[paper]
        out.append(
            f"| {label} | {max(js):.5f} | {min(js):.5f} | {statistics.fmean(js):.5f} | {max(js) / min(js):.5f} | "
            f"{statistics.median(ts):.3f} | {cpu[label]:.3f} | {mem:.1f} | {feas}/{len(seeds)} | {pm[0]:.3f} / {pm[1]:.3f} / {pm[3]} |"
        )
    # The paper's operators given the default's CPU time: is the default better at equal time?
    ratio = cpu["ACIGA default operators"] / cpu["ACIGA paper operators"]
    gens = int(round(100 * ratio))
    fn = lambda p, r: aciga.solve(p, r, operators="paper", generations=gens)  # noqa: E731
    js, ts, cs, feas = run_seeds(fn, prob, seeds)
    out.append(
        f"| ACIGA paper operators, {gens} generations (time-matched) | {max(js):.5f} | {min(js):.5f} | "
        f"{statistics.fmean(js):.5f} | {max(js) / min(js):.5f} | {statistics.median(ts):.3f} | "
        f"{statistics.median(cs):.3f} | - | {feas}/{len(seeds)} | - |"
    )
    return out


def table_k30(scen, seeds) -> list[str]:
    """Beyond the paper: the same 15 nodes with K = 30 (13 extra visits), the allocator's K."""
    prob = RouteProblem.from_scenario(scen, steps=30, objective="full")
    out = [
        f"## Beyond the paper: K = 30 on the same 15 nodes, {len(seeds)} seeds",
        "",
        "Thirteen extra visits must be placed almost for free; an infeasible path's J is dominated by gamma2 W (gamma2 = 1000).",
        "",
        "| planner | max J | min J | median J | feasible | median wall s | median CPU s |",
        "|---|---|---|---|---|---|---|",
    ]
    planners = (
        ("ACIGA paper operators", lambda p, r: aciga.solve(p, r, operators="paper")),
        ("ACIGA default operators", lambda p, r: aciga.solve(p, r, operators="default")),
    )
    runs = interleaved(planners, prob, seeds)
    for label, _ in planners:
        js, ts, cs, feas = runs[label]
        out.append(
            f"| {label} | {max(js):.5g} | {min(js):.5g} | {statistics.median(js):.5g} | {feas}/{len(seeds)} | "
            f"{statistics.median(ts):.3f} | {statistics.median(cs):.3f} |"
        )
    return out


def random_tiny(seed: int) -> RouteProblem:
    r = np.random.default_rng(seed)
    m = int(r.integers(4, 8))
    K = int(r.integers(m + 2, 11))
    pos = np.vstack([[0.0, 0.0], r.uniform(-800, 800, size=(m, 2))])
    speed, swap = 10.0, 30.0
    # Periods between the out-and-back bound and about twice a crude loop length, so that some
    # instances are tight (the penalty matters) and some loose.
    d0 = np.hypot(pos[1:, 0], pos[1:, 1])
    loop = (2 * d0.max() + d0.sum()) / speed + swap
    lo = 2 * d0 / speed + swap
    periods = np.maximum(lo * 1.05, r.uniform(0.7, 2.0, size=m) * loop)
    return RouteProblem(
        node_ids=tuple(range(1, m + 1)),
        pos_xy=pos,
        period_s=periods,
        steps=K,
        speed_mps=speed,
        swap_s=swap,
        timing=PaperTiming().bind(pos, speed),
    )


def optimality(n: int) -> list[str]:
    hits, gaps, rows = 0, [], []
    t_exact, t_aciga = [], []
    for i in range(n):
        prob = random_tiny(1000 + i)
        t = time.perf_counter()
        ex = baselines.solve_exact(prob)
        t_exact.append(time.perf_counter() - t)
        t = time.perf_counter()
        sol = aciga.solve(prob, np.random.default_rng(i))
        t_aciga.append(time.perf_counter() - t)
        opt = ex.history[-1]
        got = float(evaluate_population(prob, sol.path[None, :]).cost[0])
        gap = (got - opt) / abs(opt) if opt else got - opt
        hits += gap <= 1e-9
        gaps.append(gap)
        rows.append((prob.m, prob.steps, opt, got, gap, ex.eval.feasible))
    worst = max(gaps)
    feas = sum(r[5] for r in rows)
    out = [
        f"## Optimality on {n} random tiny instances (4-7 nodes, K <= 10)",
        "",
        "ACIGA default operators, pop 1000, 100 generations, against the exhaustive solver.",
        "",
        "| instances | reached the optimum | worst gap | mean gap | optimum feasible | median s exact | median s ACIGA |",
        "|---|---|---|---|---|---|---|",
        f"| {n} | {hits}/{n} ({100 * hits / n:.0f} %) | {100 * worst:.3f} % | {100 * statistics.fmean(gaps):.4f} % | "
        f"{feas}/{n} | {statistics.median(t_exact):.3f} | {statistics.median(t_aciga):.3f} |",
    ]
    misses = [r for r in rows if r[4] > 1e-9]
    if misses:
        out += ["", "Misses (m, K, optimum, ACIGA, gap):", ""]
        out += [f"- m={m}, K={K}: {o:.6f} vs {g:.6f} ({100 * gp:.3f} %)" for m, K, o, g, gp, _ in misses]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5 seeds and 15 tiny instances (for iterating)")
    ap.add_argument("--out", default=None, help="write the tables here (default: benchmarks/RESULTS-aciga.md on full runs)")
    ap.add_argument("--only", choices=("iv", "v", "k30", "opt"), default=None, help="run one table only")
    args = ap.parse_args(argv)
    n_seeds, n_tiny = (5, 15) if args.quick else (20, 50)
    seeds = list(range(n_seeds))
    scen = load_scenario(ROOT / "missions" / "paper-15.toml")
    t0, load0 = time.perf_counter(), load()
    lines = [
        "# ACIGA benchmark (docs/MODEL.md §9)",
        "",
        f"`benchmarks/bench_aciga.py{' --quick' if args.quick else ''}` on missions/paper-15.toml "
        f"(15 nodes, Table III periods, shortest loop about 1046 s). Python {platform.python_version()}, "
        f"numpy {np.__version__}, {os.cpu_count()} cores shared with other jobs; "
        f"1-minute load average at start {load0:.2f}.",
        "",
    ]
    if args.only in (None, "iv"):
        lines += table_iv(scen, seeds) + [""]
        print("\n".join(lines), flush=True)
        lines_printed = len(lines)
    else:
        lines_printed = 0
    if args.only in (None, "v"):
        lines += table_v(scen, seeds) + [""]
    if args.only in (None, "k30"):
        lines += table_k30(scen, seeds) + [""]
    if args.only in (None, "opt"):
        lines += optimality(n_tiny) + [""]
    lines += [
        f"Total benchmark time {time.perf_counter() - t0:.0f} s; load average at end {load():.2f}; "
        f"peak resident memory of the whole benchmark process {peak_rss_mb():.0f} MB."
    ]
    print("\n".join(lines[lines_printed:]))
    out = args.out or (None if args.quick or args.only else str(HERE / "RESULTS-aciga.md"))
    if out:
        from uavplan.fileio import atomic_write_text

        atomic_write_text(out, "\n".join(lines) + "\n")
        print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
