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

Several bases (issue 27): ``--bases B`` places B bases ``--spacing-m`` apart (6 km; the corners
of a regular polygon), deals the UAVs to them in turn with speeds ``--speeds`` (8,10,12 m/s, in
turn) and the bases' swap times ``--swaps`` (60,90 s, in turn), and plants for each UAV one sector
round ITS base, timed as that UAV flies it (its speed, its pad at its base, its base's swap):
``planted_bases``. Each UAV's endurance is its planted flight time + 25 %. It writes the TOML
([[bases]], [[uavs]]), its node CSV beside it and the planted allocation as a plan.json built
and checked by ``uavplan.planning.plan.build_plan`` (``verify_bases``: feasible, every period
met with the slack, every UAV at its own base):

    python tools/make_planted.py --sites 200 --uavs 10 --bases 3 --seed 1 -o planted-200-b3.toml
    # -> planted-200-b3.toml, planted-200-b3.csv, planted-200-b3-planted.json

No I/O happens outside ``main`` and ``write_bases``.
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
from uavplan.model.geo import LocalPlane  # noqa: E402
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
    # Several bases (``planted_bases``): the UAV flying each planted route, and the node file the TOML names.
    uav_ids: tuple[int, ...] = ()
    csv: str = ""  # the node CSV text ("" for a single base: its TOML holds [[nodes]])
    csv_name: str = ""

    @property
    def multi(self) -> bool:
        return bool(self.uav_ids)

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


# --------------------------------------------------------------------------- several bases, mixed speeds (issue 27)


def base_offsets(bases: int, spacing_m: float, rng: np.random.Generator) -> list[tuple[float, float]]:
    """(east, north) metres of ``bases`` bases from the first: the corners of a regular polygon with sides
    ``spacing_m`` (two bases: ``spacing_m`` apart), turned by a random angle, the first at (0, 0)."""
    if bases == 1:
        return [(0.0, 0.0)]
    turn = rng.uniform(0, 2 * math.pi)
    if bases == 2:
        return [(0.0, 0.0), (spacing_m * math.cos(turn), spacing_m * math.sin(turn))]
    R = spacing_m / (2 * math.sin(math.pi / bases))
    corners = [(R * math.cos(turn + 2 * math.pi * b / bases), R * math.sin(turn + 2 * math.pi * b / bases)) for b in range(bases)]
    x0, y0 = corners[0]
    return [(x - x0, y - y0) for x, y in corners]


def planted_bases(
    sites: int,
    uavs: int,
    bases: int,
    *,
    seed: int = 0,
    speeds: tuple[float, ...] = (8.0, 10.0, 12.0),
    swaps: tuple[float, ...] = (60.0, 90.0),
    spare: int = 1,
    slack: float = 0.08,
    spread: float = 0.25,
    timing: str = "paper",
    spacing_m: float = 6000.0,
    r_max_m: float = 3500.0,
    endurance_margin: float | None = 0.25,
) -> Planted:
    """A planted instance flown from ``bases`` bases (see ``main``'s ``--bases``).

    The ``uavs`` UAVs are dealt to the bases in turn (base b gets ``uavs // bases``, one more for
    the first ``uavs % bases``), UAV k (1-based, base by base) flies at ``speeds[(k − 1) % len]``
    and base b swaps in ``swaps[b % len]`` seconds. Every UAV gets one angular sector round ITS
    base (sectors dealt to a base's UAVs in a random order, radial extent scaled by the UAV's
    speed over the fastest), ``sites // uavs`` sites (one more for the first), a planted loop from
    its base as in ``planted``, and each of its sites the period ``R_i / (1 − slack)`` times a
    random factor in [1, 1 + spread]; R_i is timed by the scenario's own evaluator for that UAV
    (its speed, its pad at its base, its base's swap). A base's UAVs cruise 5 m apart from 40 m. Its endurance is its planted flight time
    S times ``1 + endurance_margin`` rounded up to 10 s (None: no endurance). Bases are
    ``spacing_m`` apart; with the default 6 km and sectors out to 3.5 km, the outer rims of two
    bases' areas may overlap.
    """
    if bases < 1:
        raise ValueError(f"planted: need at least one base, got {bases}")
    if uavs < bases:
        raise ValueError(f"planted: need at least one UAV per base, got {uavs} UAVs for {bases} bases")
    if sites < 2 * uavs:
        raise ValueError(f"planted: need at least 2 sites per UAV, got {sites} sites for {uavs} UAVs")
    if not 0.08 <= slack < 1:
        raise ValueError(f"planted: slack must be in [0.08, 1), got {slack}")
    if not speeds or min(speeds) <= 0:
        raise ValueError(f"planted: speeds must be > 0, got {speeds}")
    if not swaps or min(swaps) < 0:
        raise ValueError(f"planted: swap times must be >= 0, got {swaps}")
    rng = np.random.default_rng(seed)
    offsets = base_offsets(bases, spacing_m, rng)
    plane = LocalPlane(*BASE)
    base_rows = []
    for b, (e, n) in enumerate(offsets):
        lat, lon = BASE if b == 0 else tuple(round(float(v), 7) for v in plane.to_geo(e, n))
        base_rows.append({"id": f"b{b + 1}", "lat": lat, "lon": lon, "alt_amsl_m": 584.0})
    bxy = [(0.0, 0.0)] + [tuple(float(v) for v in plane.to_local(r["lat"], r["lon"])) for r in base_rows[1:]]
    per_base = [uavs // bases + (1 if b < uavs % bases else 0) for b in range(bases)]
    of_base = [b for b in range(bases) for _ in range(per_base[b])]  # UAV k's base (0-based k)
    speed = [float(speeds[k % len(speeds)]) for k in range(uavs)]
    for b, row in enumerate(base_rows):
        row["max_uavs"] = per_base[b]
        row["swap_s"] = float(swaps[b % len(swaps)])
    shares = [sites // uavs + (1 if k < sites % uavs else 0) for k in range(uavs)]
    steps = max(shares) + 2 + spare
    fastest = max(speed)
    pts_by_uav: list[np.ndarray] = [np.zeros((0, 2))] * uavs
    placed = np.zeros((0, 2))
    for b in range(bases):
        members = [k for k in range(uavs) if of_base[k] == b]
        order = [members[int(i)] for i in rng.permutation(len(members))]  # sector s of the base goes to UAV order[s]
        widths = rng.uniform(0.5, 2.0, size=len(order))
        widths = 2 * math.pi * widths / widths.sum()
        start = rng.uniform(0, 2 * math.pi)
        edges = start + np.concatenate([[0.0], np.cumsum(widths)])
        for s, k in enumerate(order):
            r_out = max(2.0 * MIN_FROM_BASE_M, rng.uniform(0.45, 1.0) * r_max_m * speed[k] / fastest)
            r_in = max(MIN_FROM_BASE_M, r_out * rng.uniform(0.1, 0.5))
            gap = 0.08 * widths[s] if len(order) > 1 else 0.0
            pts: list[np.ndarray] = []
            while len(pts) < shares[k]:
                a = rng.uniform(edges[s] + gap, edges[s + 1] - gap)
                r = math.sqrt(rng.uniform(r_in**2, r_out**2))
                p = np.array([bxy[b][0] + r * math.cos(a), bxy[b][1] + r * math.sin(a)])
                near = np.vstack([placed, *pts]) if pts else placed
                far_from_bases = all(math.hypot(p[0] - x, p[1] - y) > MIN_FROM_BASE_M for x, y in bxy)
                if far_from_bases and (not len(near) or np.hypot(*(near - p).T).min() > MIN_APART_M):
                    pts.append(p)
            placed = np.vstack([placed, *pts])
            pts_by_uav[k] = np.array(pts)
    ids = rng.permutation(sites) + 1
    nodes, routes, k0 = [], [], 0
    for k, pts in enumerate(pts_by_uav):
        order_k, D = _loop(pts - np.asarray(bxy[of_base[k]]))
        route_local = _fill(order_k, D, steps - 2 - len(pts))
        sid = ids[k0 : k0 + len(pts)]
        k0 += len(pts)
        routes.append(tuple(int(sid[j]) for j in route_local))
        for j, (x, y) in enumerate(pts):
            nodes.append({"id": int(sid[j]), "x_m": round(float(x), 1), "y_m": round(float(y), 1), "period_s": 1.0e6})
    nodes.sort(key=lambda d: d["id"])
    # Cruise altitudes 5 m apart among a base's UAVs (they share its pads); bases are kilometres apart.
    alt = [40.0 + 5.0 * of_base[:k].count(of_base[k]) for k in range(uavs)]
    uav_rows = [
        {"id": k + 1, "base": base_rows[of_base[k]]["id"], "speed_mps": speed[k], "altitude_m": alt[k]} for k in range(uavs)
    ]
    tag = "-".join(f"{v:g}" for v in speeds)
    name = f"planted-{sites}-{uavs}-b{bases}-v{tag}-s{seed}" + ("" if timing == "paper" else f"-{timing}")
    data = {
        "name": name,
        "fleet": {"steps": steps, "altitude_m": 40.0, "timing": timing},
        "planner": {"beta": 0.007, "gamma1": 0.001, "gamma2": 1000.0, "seed": 0},
        "bases": base_rows,
        "uavs": uav_rows,
        "nodes": nodes,
    }
    # Time each planted route as its own UAV flies it (periods do not enter R, S), then set periods and endurances.
    scen = scenario_from_dict(data, where=name)
    period = {}
    for k, route in enumerate(routes):
        uid = k + 1
        nodes_k = tuple(sorted(set(route)))
        prob = RouteProblem.from_scenario(scen, nodes_k, steps=steps, uav_id=uid)
        ev = evaluate_path(prob, prob.path_from_route(route))
        view = scen.for_uav(uid)
        lower = np.asarray(view.bind_timing(nodes_k, uav_id=uid).round_trip_lower_bound_s(), dtype=float) + view.swap_total_s
        for nid, R, lo in zip(nodes_k, ev.max_revisit_s, lower):
            T = R / (1 - slack) * rng.uniform(1.0, 1.0 + spread)
            period[nid] = math.ceil(max(T, 1.05 * lo))
        if endurance_margin is not None:
            uav_rows[k]["endurance_s"] = float(10 * math.ceil(ev.flight_time_s * (1 + endurance_margin) / 10))
    for d in nodes:
        d["period_s"] = period[d["id"]]
    csv_name = f"{name}-nodes.csv"
    csv = "id,period_s,x_m,y_m\n" + "".join(f"{d['id']},{d['period_s']},{d['x_m']},{d['y_m']}\n" for d in nodes)
    return Planted(
        toml=render_bases(data, slack, seed, csv_name),
        data=data,
        routes=tuple(routes),
        slack=slack,
        uav_ids=tuple(range(1, uavs + 1)),
        csv=csv,
        csv_name=csv_name,
    )


def _value(v) -> str:
    return f'"{v}"' if isinstance(v, str) else f"{v}"


def render_bases(data: dict, slack: float, seed: int, csv_name: str) -> str:
    """The TOML of a several-base planted instance: its sites in the node file ``csv_name`` beside it."""
    fl, bases, uavs = data["fleet"], data["bases"], data["uavs"]
    speeds = sorted({u["speed_mps"] for u in uavs})
    out = [
        f"# Planted instance (tools/make_planted.py --bases {len(bases)}, seed {seed}): {len(data['nodes'])} sites, "
        f"{len(uavs)} UAVs at {len(bases)} bases, speeds {', '.join(f'{v:g}' for v in speeds)} m/s, K = {fl['steps']}.",
        f"# Built round one angular sector per UAV round its own base whose route meets every period with >= {slack:.0%} "
        "of it to spare.",
        f'name = "{data["name"]}"',
        f'nodes = "{csv_name}"',
        "",
        "[fleet]",
        *(f"{k} = {_value(v)}" for k, v in fl.items()),
        "",
        "[planner]",
        *(f"{k} = {v}" for k, v in data["planner"].items()),
        "",
    ]
    for b in bases:
        out += ["[[bases]]", *(f"{k} = {_value(v)}" for k, v in b.items()), ""]
    for u in uavs:
        out += ["[[uavs]]", *(f"{k} = {_value(v)}" for k, v in u.items()), ""]
    return "\n".join(out)


def planted_plan(p: Planted, scen: Scenario | None = None):
    """The planted allocation as a ``Plan`` evaluated by ``uavplan.planning.plan.build_plan`` (each route flown by
    its planted UAV, ``p.uav_ids``), on ``scen`` (default: ``p.scenario()``)."""
    from uavplan.planning.plan import build_plan

    scen = p.scenario() if scen is None else scen
    return build_plan(scen, p.assignments, seed=0, algorithm="planted", uav_ids=list(p.uav_ids))


def verify_bases(p: Planted, scen: Scenario | None = None) -> float:
    """Check a several-base planted allocation with uavplan's evaluator (``build_plan``); returns the smallest
    1 − R_i / T_i. Raises ``AssertionError`` when the plan is not feasible, a UAV's route is not timed from its own
    base (its pad there) or leaves less than ``p.slack`` of some period."""
    scen = p.scenario() if scen is None else scen
    plan = planted_plan(p, scen)
    assert plan.feasible, f"the planted plan is not feasible: {[f for f in plan.failures][:3]}"
    spec = {u["id"]: u for u in p.data["uavs"]}
    worst = 1.0
    for u in plan.uavs:
        assert u.feasible, f"UAV {u.id}: the planted route misses a period or its endurance"
        base = scen.base_of(u.id)
        assert base.id == spec[u.id]["base"] == plan.aircraft[u.id]["base"], f"UAV {u.id}: not at its planted base"
        pad = np.asarray(scen.pad_xy(u.id))
        assert np.hypot(*(pad - np.asarray(scen.base_xy(base)))) <= 200.0, f"UAV {u.id}: its pad is not at its base"
        for nid, R in u.max_revisit_s.items():
            worst = min(worst, 1 - R / scen.node(nid).period_s)
    assert worst >= p.slack - 1e-9, f"planted slack {worst:.4f} < {p.slack}"
    return worst


def write_bases(p: Planted, path: Path) -> tuple[Path, Path, Path]:
    """Write a several-base instance: the TOML at ``path``, its node CSV beside it (``<stem>.csv``), and the planted allocation as a
    plan.json (``<stem>-planted.json``, evaluated on the scenario as loaded from those files: ``uavplan report``
    and ``uavplan export`` read it). Returns the three paths."""
    from uavplan.model.scenario import load_scenario
    from uavplan.planning.plan import save_plan

    path = Path(path)
    csv_path = path.with_suffix(".csv")
    path.write_text(p.toml.replace(f'nodes = "{p.csv_name}"', f'nodes = "{csv_path.name}"'))
    csv_path.write_text(p.csv)
    scen = load_scenario(path)
    verify_bases(p, scen)
    plan_path = save_plan(planted_plan(p, scen), path.with_name(f"{path.stem}-planted.json"))
    return path, csv_path, plan_path


def _numbers(text: str) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not out:
        raise argparse.ArgumentTypeError("expected at least one number")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sites", type=int, required=True)
    ap.add_argument("--uavs", type=int, required=True, help="UAVs in all (with --bases: dealt to the bases in turn)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--spare", type=int, default=1, help="steps beyond one visit per planted site (K = share + 2 + spare)")
    ap.add_argument("--slack", type=float, default=0.08, help="share of every period the planted routes leave free (>= 0.08)")
    ap.add_argument("--timing", choices=("paper", "copter"), default="paper")
    ap.add_argument("-o", "--output", default=None, help="write the TOML here (default: stdout)")
    multi = ap.add_argument_group("several bases (issue 27): [[bases]], [[uavs]] and a node CSV; needs -o")
    multi.add_argument("--bases", type=int, default=None, help="this many bases, each with its own UAVs")
    multi.add_argument("--speeds", type=_numbers, default=(8.0, 10.0, 12.0), help="UAV speeds in m/s, dealt in turn (8,10,12)")
    multi.add_argument("--swaps", type=_numbers, default=(60.0, 90.0), help="bases' swap_s, dealt in turn (60,90)")
    multi.add_argument("--spacing-m", type=float, default=6000.0, help="distance between neighbouring bases (6000)")
    multi.add_argument(
        "--endurance-margin", type=float, default=0.25, help="each UAV's endurance_s: its planted flight time x (1 + this)"
    )
    args = ap.parse_args(argv)
    if args.bases is not None:
        if not args.output:
            ap.error("--bases writes a TOML, its node CSV and the planted plan: give -o FILE.toml")
        p = planted_bases(
            args.sites,
            args.uavs,
            args.bases,
            seed=args.seed,
            speeds=args.speeds,
            swaps=args.swaps,
            spare=args.spare,
            slack=args.slack,
            timing=args.timing,
            spacing_m=args.spacing_m,
            endurance_margin=args.endurance_margin,
        )
        worst = verify_bases(p)
        paths = write_bases(p, Path(args.output))
        sys.stderr.write(
            f"planted: {args.sites} sites, {args.uavs} UAVs at {args.bases} bases, K = {p.data['fleet']['steps']}, smallest "
            f"planted slack {worst:.1%} (uavplan's evaluator); wrote {', '.join(str(v) for v in paths)}\n"
        )
        return 0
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
