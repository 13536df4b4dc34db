"""Speed before/after (issue 13): the same measurements for one or more source trees, interleaved.

    .venv/bin/python benchmarks/bench_speed.py                           # this checkout only
    .venv/bin/python benchmarks/bench_speed.py --tree OLD --tree .        # OLD (e.g. a checkout of main) against this one
    .venv/bin/python benchmarks/bench_speed.py --tree OLD --tree . --rounds 3 --only aciga

Each tree's code runs in its own child process (``PYTHONPATH`` = the tree), the trees taking
turns, round after round, so that they share the machine's load; medians are over the rounds.
The instances are this checkout's missions/ files for every tree.

* ``aciga``: ACIGA on missions/paper-15.toml, K = 22, pop 1000 x 100 generations, seeds 0..N-1,
  default and paper operators: median wall and CPU seconds per solve, max/min J, and a digest of
  every best path and cost (equal digests: the trees return the same paths bit for bit).
* ``plan``: ``uavplan plan missions/paper-43.toml`` (3 UAVs, improved K-means, all cores), then
  ``uavplan replan <plan> --lost 2`` and ``uavplan plan missions/paper-43.toml --uavs auto``:
  wall seconds, CPU seconds of all processes (the planner workers included), the deviation,
  and a digest of plan.json without its runtime (equal digests: the same plan).

The 1-minute load average is printed with every row: on a shared machine, compare trees only
within one run of this script.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

ACIGA_CHILD = r"""
import hashlib, json, sys, time
import numpy as np
try:  # the layout of docs/ARCHITECTURE.md; an older tree (before the subpackages) has the flat modules
    from uavplan.planning import aciga
    from uavplan.model.evaluate import RouteProblem
    from uavplan.model.scenario import load_scenario
except ImportError:
    from uavplan import aciga
    from uavplan.evaluate import RouteProblem
    from uavplan.scenario import load_scenario
mission, seeds, ops = sys.argv[1], int(sys.argv[2]), sys.argv[3]
prob = RouteProblem.from_scenario(load_scenario(mission), steps=22)
wall, cpu, cost, h = [], [], [], hashlib.sha1()
for s in range(seeds):
    t0, c0 = time.perf_counter(), time.process_time()
    sol = aciga.solve(prob, np.random.default_rng(s), pop_size=1000, generations=100, operators=ops)
    wall.append(time.perf_counter() - t0)
    cpu.append(time.process_time() - c0)
    cost.append(float(sol.cost))
    h.update(np.asarray(sol.path, dtype=np.int64).tobytes())
    h.update(np.float64(sol.cost).tobytes())
import uavplan
print(json.dumps({"wall": wall, "cpu": cpu, "cost": cost, "digest": h.hexdigest()[:12], "module": uavplan.__file__}))
"""


def load() -> float:
    return os.getloadavg()[0]


def env_for(tree: Path) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(tree)}


# Children run in an empty folder: ``python -c`` and ``python -m`` put the working directory first
# on sys.path, so run from a checkout they would import that checkout's uavplan, whatever PYTHONPATH says.
NEUTRAL = tempfile.mkdtemp(prefix="bench_speed_")


def run_aciga(tree: Path, seeds: int, ops: str) -> dict:
    mission = str(ROOT / "missions" / "paper-15.toml")
    out = subprocess.run(
        [sys.executable, "-c", ACIGA_CHILD, mission, str(seeds), ops],
        capture_output=True,
        text=True,
        check=True,
        env=env_for(tree),
        cwd=NEUTRAL,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def plan_digest(path: Path) -> str:
    text = re.sub(r'"runtime_s": [-0-9.eE+]+', "", path.read_text())
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def run_cli(tree: Path, args: list[str], outdir: Path) -> dict:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-m", "uavplan", *args, "-o", str(outdir)],
        capture_output=True,
        text=True,
        env=env_for(tree),
        cwd=NEUTRAL,
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode not in (0, 1) or not (outdir / "plan.json").exists():  # 1 = written but some period missed
        raise RuntimeError(f"{args}: exit {out.returncode}\n{out.stderr}")
    m = re.search(r"C_max - C_min = ([0-9.]+)", out.stdout)
    return {
        "wall": wall,
        "cpu": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
        "dev": m.group(1) if m else "?",
        "digest": plan_digest(outdir / "plan.json"),
    }


def med(v) -> float:
    return statistics.median(v)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tree", action="append", default=None, help="a source tree (repeat; default: this checkout)")
    ap.add_argument("--rounds", type=int, default=2, help="rounds of interleaved runs (default 2)")
    ap.add_argument("--seeds", type=int, default=20, help="ACIGA seeds per round (default 20)")
    ap.add_argument("--only", choices=("aciga", "plan"), default=None)
    ap.add_argument("--no-fleet", action="store_true", help="plan only: no replan, no --uavs auto")
    a = ap.parse_args()
    trees = [Path(t).resolve() for t in (a.tree or [str(ROOT)])]
    names = [t.name if t != ROOT else "this checkout" for t in trees]
    print(f"# bench_speed: {', '.join(f'{n} = {t}' for n, t in zip(names, trees))}; load {load():.2f}", flush=True)

    if a.only in (None, "aciga"):
        rows: dict[tuple[int, str], list[dict]] = {}
        for r in range(a.rounds):
            for i, t in enumerate(trees):
                for ops in ("default", "paper"):
                    res = run_aciga(t, a.seeds, ops)
                    if not res["module"].startswith(str(t)):
                        raise RuntimeError(f"{t}: the child imported {res['module']}")
                    res["load"] = load()
                    rows.setdefault((i, ops), []).append(res)
                    print(
                        f"  round {r + 1} {names[i]} {ops}: median wall {med(res['wall']):.3f} s, CPU {med(res['cpu']):.3f} s, "
                        f"load {res['load']:.2f}, digest {res['digest']}",
                        flush=True,
                    )
        print("\n| tree | operators | median wall s / solve | median CPU s / solve | max/min J | max J | digest | load |")
        print("|---|---|---|---|---|---|---|---|")
        for (i, ops), rs in rows.items():
            wall = med([w for res in rs for w in res["wall"]])
            cpu = med([c for res in rs for c in res["cpu"]])
            cost = rs[0]["cost"]
            digests = sorted({res["digest"] for res in rs})
            loads = [res["load"] for res in rs]
            print(
                f"| {names[i]} | {ops} | {wall:.3f} | {cpu:.3f} | {max(cost) / min(cost):.5f} | {max(cost):.5f} | "
                f"{', '.join(digests)} | {min(loads):.1f}-{max(loads):.1f} |"
            )
        print(flush=True)

    if a.only in (None, "plan"):
        mission = str(ROOT / "missions" / "paper-43.toml")
        rows2: dict[tuple[int, str], list[dict]] = {}
        with tempfile.TemporaryDirectory() as tmp:
            base = Path(tmp) / "base"
            for r in range(a.rounds):
                for i, t in enumerate(trees):
                    jobs = [
                        ("plan", ["plan", mission]),
                        ("replan --lost 2", None),
                        ("plan --uavs auto", ["plan", mission, "--uavs", "auto"]),
                    ][: 1 if a.no_fleet else 3]
                    for name, args in jobs:
                        outdir = Path(tmp) / f"{i}-{name.replace(' ', '_')}-{r}"
                        if args is None:  # replan the first tree's plan, so every tree starts from the same plan
                            args = ["replan", str(base / "plan.json"), "--lost", "2"]
                        res = run_cli(t, args, outdir)
                        if name == "plan" and not base.exists():
                            base.symlink_to(outdir)
                        res["load"] = load()
                        rows2.setdefault((i, name), []).append(res)
                        print(
                            f"  round {r + 1} {names[i]} {name}: wall {res['wall']:.1f} s, CPU {res['cpu']:.1f} s, dev {res['dev']}, "
                            f"load {res['load']:.2f}, digest {res['digest']}",
                            flush=True,
                        )
        print("\n| tree | command (paper-43) | median wall s | median CPU s (all processes) | deviation | plan digest | load |")
        print("|---|---|---|---|---|---|---|")
        for (i, name), rs in rows2.items():
            loads = [res["load"] for res in rs]
            print(
                f"| {names[i]} | {name} | {med([res['wall'] for res in rs]):.1f} | {med([res['cpu'] for res in rs]):.1f} | "
                f"{rs[0]['dev']} | {', '.join(sorted({res['digest'] for res in rs}))} | {min(loads):.1f}-{max(loads):.1f} |"
            )
    print(f"\nload at the end {load():.2f}")


if __name__ == "__main__":
    main()
