"""Airspace routing speed (issue 25): every leg among N sites around P keep-out polygons of 8-20 corners.

    .venv/bin/python benchmarks/bench_airspace.py           # N = 200, 500, 1000 with P = 50; 3 instances each
    .venv/bin/python benchmarks/bench_airspace.py --quick   # N = 200 and 1000, one instance each

The target (README, "Airspace"): the leg matrix for 1000 sites and 50 polygons in at most 10 s on 2 cores. The
instances are random but seeded: star-shaped polygons 80-300 m across, at least 30 m apart, in a 10 km square with
the sites anywhere outside their 15 m margins. Timed: the zones' geometry (``AirspaceGeometry``) and the routing
(``route_legs`` with the ArduCopter model's corner overheads: lengths, corners, turn times), as ``Scenario.legs``
runs it once per scenario. Also shown: how many legs turn at a corner, and how much longer they are.

Prints a table and (full runs, or with --out) writes benchmarks/RESULTS-airspace.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from uavplan.model.airspace import Airspace, AirspaceGeometry, Zone, route_legs  # noqa: E402
from uavplan.model.geo import LocalPlane  # noqa: E402
from uavplan.model.timing import COPTER  # noqa: E402


def instance(n_sites: int, n_polys: int, seed: int, half_m: float = 5000.0, margin_m: float = 15.0):
    """(plane, airspace, sites (n, 2) metres): ``n_polys`` random polygons and ``n_sites`` sites clear of them."""
    import shapely

    rng = np.random.default_rng(seed)
    plane = LocalPlane(-35.36, 149.16)
    zones: list[Zone] = []
    polys: list = []
    while len(zones) < n_polys:
        c = rng.uniform(-half_m + 500, half_m - 500, 2)
        k = int(rng.integers(8, 21))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = rng.uniform(40, 150) * rng.uniform(0.5, 1.0, k)
        xy = np.column_stack([c[0] + rad * np.cos(ang), c[1] + rad * np.sin(ang)])
        p = shapely.Polygon(xy)
        if not p.is_valid or any(p.buffer(30 + 2 * margin_m).intersects(q) for q in polys):
            continue
        polys.append(p)
        lat, lon = plane.to_geo(xy[:, 0], xy[:, 1])
        zones.append(
            Zone(name=f"z{len(zones)}", kind="keep-out", margin_m=margin_m, polygon=tuple(zip(lat.tolist(), lon.tolist())))
        )
    airspace = Airspace(zones=tuple(zones), margin_m=margin_m)
    geom = AirspaceGeometry(airspace, plane)
    sites: list[np.ndarray] = []
    while len(sites) < n_sites:
        q = rng.uniform(-half_m, half_m, (n_sites, 2))
        sites += list(q[geom.points_free(q)])
    return plane, airspace, np.asarray(sites[:n_sites])


def run(n_sites: int, n_polys: int, seed: int) -> dict:
    plane, airspace, sites = instance(n_sites, n_polys, seed)
    pts = np.vstack([[0.0, 0.0], sites])
    turn, _ = COPTER.leg_functions(10.0)
    t0 = time.perf_counter()
    geom = AirspaceGeometry(airspace, plane)
    t1 = time.perf_counter()
    legs = route_legs(geom, pts, turn_s=turn)
    t2 = time.perf_counter()
    straight = np.hypot(*(pts[None, :, :] - pts[:, None, :]).transpose(2, 0, 1))
    det = legs.detour
    extra = (legs.length[det] / straight[det] - 1.0) if det.any() else np.zeros(1)
    return {
        "sites": n_sites,
        "polygons": n_polys,
        "seed": seed,
        "corners": len(geom.corners),
        "geometry_s": t1 - t0,
        "routing_s": t2 - t1,
        "detour_pct": 100.0 * det.sum() / max(1, det.size - len(pts)),
        "extra_pct": 100.0 * float(np.mean(extra)),
        "extra_max_pct": 100.0 * float(np.max(extra)),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    sizes = [200, 1000] if args.quick else [200, 500, 1000]
    seeds = [0] if args.quick else [0, 1, 2]
    rows = [run(n, 50, s) for n in sizes for s in seeds]
    head = "| sites | polygons | seed | corners | geometry (s) | routing (s) | legs around a zone | mean / max longer |"
    lines = [head, "|" + "---|" * 8]
    for r in rows:
        lines.append(
            f"| {r['sites']} | {r['polygons']} | {r['seed']} | {r['corners']} | {r['geometry_s']:.2f} | {r['routing_s']:.2f} | "
            f"{r['detour_pct']:.1f} % | {r['extra_pct']:.1f} % / {r['extra_max_pct']:.0f} % |"
        )
    table = "\n".join(lines)
    print(table)
    worst = max(r["geometry_s"] + r["routing_s"] for r in rows if r["sites"] == 1000)
    print(f"\n1000 sites, 50 polygons: {worst:.2f} s at worst (target <= 10 s)")
    out = args.out or (None if args.quick else HERE / "RESULTS-airspace.md")
    if out is not None:
        text = (
            "# Airspace routing: legs around keep-out zones\n\n"
            "`benchmarks/bench_airspace.py` (issue 25): every leg among the base and N sites around 50 random "
            "keep-out polygons of 8-20 corners (15 m margins) in a 10 km square; the geometry (zones grown by their "
            "margins, their convex corners) and the routing (visibility graph, shortest paths, per-leg corners and "
            "turn overheads under the ArduCopter model). One process, one thread.\n\n"
            f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}.\n\n"
            f"{table}\n\n"
            f"1000 sites and 50 polygons: {worst:.2f} s at worst, against the 10 s target.\n"
        )
        out.write_text(text)
        print(f"wrote {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
