"""Planted instances: scenarios built round a known allocation that meets every period with a stated slack.

Each UAV n gets one angular sector round the base (widths and radial extents drawn unequal, so
that clusters by position alone cut across the sectors) holding ``per_uav`` sites. The planted
route of a sector visits its sites once in a short loop (nearest neighbour + 2-opt from the
base) and fills the ``spare`` remaining steps by revisiting the sites with the cheapest detour
at the end of the loop. The routes are timed with the scenario's own timing model
(``"paper"`` or ``"copter"``) through the scalar evaluator, and each site's period is then set to
``R_i / (1 − slack)`` times a random factor in [1, 1 + spread] (never below the shortest
possible revisit, so validation accepts every site): the planted allocation meets every
period with at least ``slack`` of it to spare. K = per_uav + 2 + spare, so the capacity is
tight (a UAV can take at most ``spare`` sites more than its planted share). Site ids are shuffled.

    python tools/make_planted.py --sites 200 --uavs 10 --seed 1 > planted-200.toml
    python tools/make_planted.py --sites 40 --uavs 2 --timing copter -o planted-40.toml

``planted(sites, uavs, seed=…)`` returns a ``Planted`` (the TOML text, the parsed dictionary and
the planted routes); ``verify(planted)`` checks the planted solution with the scalar evaluator.
No I/O happens outside ``main``.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from uavplan.model.evaluate import RouteProblem, evaluate_path  # noqa: E402
from uavplan.model.scenario import Scenario, scenario_from_dict  # noqa: E402

BASE = (-35.363261, 149.165230)  # the Canberra Model Aircraft Club field, ArduPilot SITL's home
MIN_FROM_BASE_M = 300.0
MIN_APART_M = 25.0


@dataclass(frozen=True)
class Planted:
    """A planted instance: its scenario as TOML text and dictionary, and the allocation it was built round."""

    toml: str
    data: dict
    routes: tuple[tuple[int, ...], ...]  # planted route of UAV n (interior steps, site ids)
    slack: float  # every planted revisit R_i <= (1 − slack) T_i

    def scenario(self) -> Scenario:
        return scenario_from_dict(self.data, where=self.data["name"])

    @property
    def assignments(self) -> list[tuple[tuple[int, ...], tuple[int, ...]]]:
        """(nodes, route) per UAV, as ``uavplan.planning.plan.build_plan`` takes them."""
        return [(tuple(sorted(set(r))), r) for r in self.routes]


def _loop(pts: np.ndarray) -> list[int]:
    """A short closed loop base -> every point -> base: nearest neighbour, then 2-opt (indices into pts)."""
    n = len(pts)
    P = np.vstack([[0.0, 0.0], pts])
    D = np.sqrt(((P[:, None, :] - P[None, :, :]) ** 2).sum(axis=-1))
    order, cur, left = [], 0, set(range(1, n + 1))
    while left:
        nxt = min(left, key=lambda j: (D[cur, j], j))
        order.append(nxt)
        left.remove(nxt)
        cur = nxt
    tour = [0, *order, 0]
    improved = True
    while improved:
        improved = False
        for i in range(1, len(tour) - 2):
            for j in range(i + 1, len(tour) - 1):
                a, b, c, d = tour[i - 1], tour[i], tour[j], tour[j + 1]
                if D[a, c] + D[b, d] < D[a, b] + D[c, d] - 1e-9:
                    tour[i : j + 1] = tour[i : j + 1][::-1]
                    improved = True
    order = tour[1:-1]
    # Spare steps: revisit, after the loop, the site with the cheapest detour last -> site -> base.
    return [j - 1 for j in order], D


def _fill(order: list[int], D: np.ndarray, spare: int) -> list[int]:
    route = list(order)
    for _ in range(spare):
        last = route[-1] + 1
        cands = [j for j in range(1, len(D)) if j != last]
        j = min(cands, key=lambda j: (D[last, j] + D[j, 0] - D[last, 0], j))
        route.append(j - 1)
    return route


def planted(
    sites: int,
    uavs: int,
    *,
    seed: int = 0,
    spare: int = 1,
    slack: float = 0.08,
    spread: float = 0.25,
    timing: str = "paper",
    speed_mps: float = 10.0,
    swap_s: float = 60.0,
    r_max_m: float = 3500.0,
) -> Planted:
    """A planted instance of ``sites`` sites for ``uavs`` UAVs (see the module docstring)."""
    if uavs < 1 or sites < 2 * uavs:
        raise ValueError(f"planted: need at least 2 sites per UAV, got {sites} sites for {uavs} UAVs")
    if not 0.08 <= slack < 1:
        raise ValueError(f"planted: slack must be in [0.08, 1), got {slack}")
    rng = np.random.default_rng(seed)
    shares = [sites // uavs + (1 if n < sites % uavs else 0) for n in range(uavs)]
    steps = max(shares) + 2 + spare
    widths = rng.uniform(0.5, 2.0, size=uavs)
    widths = 2 * math.pi * widths / widths.sum()
    start = rng.uniform(0, 2 * math.pi)
    edges = start + np.concatenate([[0.0], np.cumsum(widths)])
    pts_by_uav = []
    placed: list[np.ndarray] = []
    for n in range(uavs):
        r_out = rng.uniform(0.45, 1.0) * r_max_m
        r_in = max(MIN_FROM_BASE_M, r_out * rng.uniform(0.1, 0.5))
        gap = 0.08 * widths[n]  # keep sectors apart, so the planted borders are clean
        pts = []
        while len(pts) < shares[n]:
            a = rng.uniform(edges[n] + gap, edges[n + 1] - gap)
            r = math.sqrt(rng.uniform(r_in**2, r_out**2))
            p = np.array([r * math.cos(a), r * math.sin(a)])
            if all(np.hypot(*(p - q)) > MIN_APART_M for q in placed[-200:] + pts):
                pts.append(p)
        placed += pts
        pts_by_uav.append(np.array(pts))
    ids = rng.permutation(sites) + 1
    nodes, routes, k = [], [], 0
    for n, pts in enumerate(pts_by_uav):
        order, D = _loop(pts)
        route_local = _fill(order, D, steps - 2 - len(pts))
        sid = ids[k : k + len(pts)]
        k += len(pts)
        routes.append(tuple(int(sid[j]) for j in route_local))
        for j, (x, y) in enumerate(pts):
            nodes.append({"id": int(sid[j]), "x_m": round(float(x), 1), "y_m": round(float(y), 1), "period_s": 1.0e6})
    nodes.sort(key=lambda d: d["id"])
    name = f"planted-{sites}-{uavs}-s{seed}" + ("" if timing == "paper" else f"-{timing}")
    data = {
        "name": name,
        "base": {"lat": BASE[0], "lon": BASE[1], "alt_amsl_m": 584.0},
        "fleet": {"uavs": uavs, "speed_mps": speed_mps, "swap_s": swap_s, "steps": steps, "altitude_m": 40.0, "timing": timing},
        "planner": {"beta": 0.007, "gamma1": 0.001, "gamma2": 1000.0, "seed": 0},
        "nodes": nodes,
    }
    # Time the planted routes with the scenario's own model (the periods do not enter R), then set the periods.
    scen = scenario_from_dict(data, where=name)
    period = {}
    lower = dict(zip(scen.node_ids, _round_trip(scen)))
    for n, route in enumerate(routes):
        nodes_n = tuple(sorted(set(route)))
        prob = RouteProblem.from_scenario(scen, nodes_n, steps=steps, uav_id=n + 1)
        ev = evaluate_path(prob, prob.path_from_route(route))
        for nid, R in zip(nodes_n, ev.max_revisit_s):
            T = R / (1 - slack) * rng.uniform(1.0, 1.0 + spread)
            period[nid] = math.ceil(max(T, 1.05 * lower[nid]))
    for d in nodes:
        d["period_s"] = period[d["id"]]
    return Planted(toml=render(data, slack, seed), data=data, routes=tuple(routes), slack=slack)


def _round_trip(scen: Scenario) -> np.ndarray:
    pos = scen.positions_xy()
    bound = scen.timing.bind(pos, scen.fleet.speed_mps, scen.fleet.altitude_m, wind=scen.fleet.wind)
    return np.asarray(bound.round_trip_lower_bound_s(), dtype=float) + scen.fleet.swap_s


def render(data: dict, slack: float, seed: int) -> str:
    fl = data["fleet"]
    out = [
        f"# Planted instance (tools/make_planted.py, seed {seed}): {len(data['nodes'])} sites, {fl['uavs']} UAVs, K = {fl['steps']}.",
        f"# Built round one angular sector per UAV whose route meets every period with >= {slack:.0%} of it to spare.",
        f'name = "{data["name"]}"',
        "",
        "[base]",
        *(f"{k} = {v}" for k, v in data["base"].items()),
        "",
        "[fleet]",
        *(f'{k} = "{v}"' if isinstance(v, str) else f"{k} = {v}" for k, v in fl.items()),
        "",
        "[planner]",
        *(f"{k} = {v}" for k, v in data["planner"].items()),
        "",
    ]
    for d in data["nodes"]:
        out.append(f"[[nodes]]\nid = {d['id']}\nx_m = {d['x_m']}\ny_m = {d['y_m']}\nperiod_s = {d['period_s']}\n")
    return "\n".join(out)


def verify(p: Planted) -> float:
    """Check the planted allocation with the scalar evaluator; returns the smallest 1 − R_i / T_i.

    Raises ``AssertionError`` when a planted route is invalid, misses a period or leaves less than
    ``p.slack`` of some period.
    """
    scen = p.scenario()
    K = scen.fleet.steps
    seen: set[int] = set()
    worst = 1.0
    for n, (nodes, route) in enumerate(p.assignments, start=1):
        assert not seen & set(nodes), f"UAV {n}: a site is planted on two UAVs"
        seen |= set(nodes)
        prob = RouteProblem.from_scenario(scen, nodes, steps=K, uav_id=n)
        ev = evaluate_path(prob, prob.path_from_route(route))  # checks the path's validity too
        assert ev.feasible, f"UAV {n}: the planted route misses a period"
        for nid, R in zip(nodes, ev.max_revisit_s):
            worst = min(worst, 1 - R / scen.node(nid).period_s)
    assert seen == set(scen.node_ids), "the planted routes do not cover every site"
    assert worst >= p.slack - 1e-9, f"planted slack {worst:.4f} < {p.slack}"
    return worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sites", type=int, required=True)
    ap.add_argument("--uavs", type=int, required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--spare", type=int, default=1, help="steps beyond one visit per planted site (K = share + 2 + spare)")
    ap.add_argument("--slack", type=float, default=0.08, help="share of every period the planted routes leave free (>= 0.08)")
    ap.add_argument("--timing", choices=("paper", "copter"), default="paper")
    ap.add_argument("-o", "--output", default=None, help="write the TOML here (default: stdout)")
    args = ap.parse_args(argv)
    p = planted(args.sites, args.uavs, seed=args.seed, spare=args.spare, slack=args.slack, timing=args.timing)
    worst = verify(p)
    if args.output:
        Path(args.output).write_text(p.toml)
    else:
        sys.stdout.write(p.toml)
    sys.stderr.write(
        f"planted: {args.sites} sites, {args.uavs} UAVs, K = {p.data['fleet']['steps']}, smallest planted slack {worst:.1%}\n"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
