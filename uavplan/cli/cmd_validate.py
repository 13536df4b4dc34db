"""uavplan validate: load a scenario, report what it holds and anything odd."""

from __future__ import annotations

import math
import sys

from uavplan.cli._common import add_json, add_quiet, collect_warnings, print_json, print_warnings
from uavplan.model.scenario import load_scenario
from uavplan.model.timing import summarize

NAME = "validate"
ORDER = 10
HELP = "check a scenario file and print a short summary"
DESCRIPTION = """\
Load and validate a scenario (TOML, with its CSV/GeoJSON node file if it names one) and print
its nodes, fleet, base and any warnings. Exit 0 when valid, 2 with an error message otherwise.

example:
  uavplan validate missions/paper-43.toml
"""


def add_arguments(p) -> None:
    p.add_argument("scenario", help="scenario .toml file")
    add_json(p)
    add_quiet(p)


def summary(scen) -> dict:
    import numpy as np

    xy = np.asarray([(n.x_m, n.y_m) for n in scen.nodes], dtype=float)
    if scen.multi:  # several bases (issue 27): each site from the nearest
        bxy = np.asarray([scen.base_xy(b) for b in scen.all_bases], dtype=float)
        d = np.hypot(*(xy[:, None, :] - bxy[None, :, :]).transpose(2, 0, 1)).min(axis=1)
    else:
        d = np.hypot(xy[:, 0], xy[:, 1])
    periods = [n.period_s for n in scen.nodes]
    out = {
        "name": scen.name,
        "file": scen.source,
        "sha256": scen.source_hash,
        "base": {"lat": scen.base.lat, "lon": scen.base.lon, "alt_amsl_m": scen.base.alt_amsl_m},
        "fleet": {
            "uavs": scen.fleet.uavs,
            "speed_mps": scen.fleet.speed_mps,
            "swap_s": scen.fleet.swap_s,
            "steps": scen.fleet.steps,
            "altitude_m": scen.fleet.altitude_m,
            "endurance_s": scen.fleet.endurance_s,
        },
        "timing": scen.timing.describe(),
        **({} if scen.fleet.wind.calm else {"wind": scen.fleet.wind.describe()}),
        **(
            {}
            if not scen.has_layout()
            else {
                "layout": scen.layout_record(),
                "pads": [
                    {"uav": n, "cruise_altitude_m": scen.fleet.cruise_altitude_m(n), **scen.pad_record(n)} for n in scen.uav_ids()
                ],
            }
        ),
        **({} if scen.airspace is None else {"airspace": _airspace_summary(scen)}),
        "nodes": len(scen.nodes),
        "node_distance_m": {"min": float(d.min()), "max": float(d.max())},
        "period_s": {"min": min(periods), "max": max(periods)},
        "seed": scen.planner.seed,
    }
    if scen.multi:
        _roster_summary(scen, out)
    return out


def _roster_summary(scen, out: dict) -> None:
    """Several bases, UAVs that differ (issue 27): every base (id, position, max_uavs, swap) and every UAV (its
    base, speed, endurance, swap, timing, firmware, sysid, cruise altitude, pad); the fleet's speed and swap are
    the UAVs' one value, or None with their range; node distances are from the nearest base."""
    from uavplan.analysis.bases import aircraft, base_records, value_range

    out["bases"] = base_records(scen)
    uavs = []
    for u in scen.uav_ids():
        a = aircraft(scen, u)
        pad = scen.pad_record(u)
        bx, by = scen.base_xy(scen.base_of(u))
        pad["from_base_east_m"], pad["from_base_north_m"] = round(pad["east_m"] - bx, 3), round(pad["north_m"] - by, 3)
        uavs.append({**a, "pad": pad})
    out["uavs"] = uavs
    f = out["fleet"]
    for key, rng, vals in (
        ("speed_mps", "speed_range_mps", [a["speed_mps"] for a in uavs]),
        ("swap_s", "swap_range_s", [a["swap_s"] for a in uavs]),
        ("altitude_m", "altitude_range_m", [a["cruise_altitude_m"] for a in uavs]),
    ):
        lo, hi = value_range(vals)
        if key != "altitude_m":
            f[key] = lo if lo == hi else None
        f[rng] = [lo, hi]
    f["base_count"] = len(out["bases"])
    out["node_distance_m"]["from"] = "the nearest base"


def _write_roster(s: dict, out) -> None:
    """The bases and the fleet of a roster (issue 27): a line per base, the fleet's ranges."""
    from uavplan.analysis.bases import range_text

    f = s["fleet"]
    first = s["bases"][0]["id"]
    for b in s["bases"]:
        where = "" if b["id"] == first else f" ({b['east_m']:+.0f} m E, {b['north_m']:+.0f} m N of {first})"
        places = f"max {b['max_uavs']} UAV(s)" if b["max_uavs"] is not None else "places not limited"
        out.write(
            f"  base      {b['id']}: {b['lat']:.7f}, {b['lon']:.7f}, {b['alt_amsl_m']:g} m AMSL{where}, {places}, "
            f"swap {b['swap_s']:g} s, UAV(s) {', '.join(map(str, b['uavs'])) or 'none'}\n"
        )
    out.write(
        f"  fleet     {f['uavs']} UAV(s) at {f['base_count']} base(s), {range_text(f['speed_range_mps'], 'm/s')}, "
        f"swap {range_text(f['swap_range_s'], 's')}, K = {f['steps']} steps, "
        f"cruise {range_text(f['altitude_range_m'], 'm')} (each UAV's own below)\n"
    )


def _airspace_summary(scen) -> dict:
    """The zones, rally points and how many of the legs between the base and the sites fly round a zone."""
    a = scen.airspace
    legs = scen.legs()
    out = {
        "margin_m": a.margin_m,
        "keep_out": [z.name for z in a.keep_out],
        "keep_in": None if a.keep_in is None else a.keep_in.name,
        "rally_points": len(a.rally),
    }
    if legs is not None:
        n = len(legs.length)
        out["legs_around_zones"] = {"around": int(legs.detour.sum()), "of": n * (n - 1), "corners": len(legs.corners)}
    return out


def run(args) -> int:
    with collect_warnings() as caught:
        scen = load_scenario(args.scenario)
    s = summary(scen)
    if args.json:
        s["warnings"] = [str(w.message) for w in caught]
        print_json(s)
        return 0
    print_warnings(caught, quiet=args.quiet)
    if args.quiet:
        return 0
    f = s["fleet"]
    out = sys.stdout
    out.write(f"scenario {s['name']!r} ({s['file']}) is valid\n")
    if "bases" in s:
        _write_roster(s, out)
    else:
        out.write(f"  base      {s['base']['lat']:.7f}, {s['base']['lon']:.7f}, {s['base']['alt_amsl_m']:g} m AMSL\n")
        out.write(
            f"  fleet     {f['uavs']} UAV(s), {f['speed_mps']:g} m/s, swap {f['swap_s']:g} s, K = {f['steps']} steps, "
            f"cruise {f['altitude_m']:g} m" + (f", endurance {f['endurance_s']:g} s" if f["endurance_s"] else "") + "\n"
        )
    out.write(
        f"  nodes     {s['nodes']} at {s['node_distance_m']['min']:.0f}-{s['node_distance_m']['max']:.0f} m from the "
        f"{'nearest ' if 'bases' in s else ''}base, periods {s['period_s']['min']:g}-{s['period_s']['max']:g} s\n"
    )
    out.write(f"  timing    {summarize(s['timing'])}\n")
    for p in s.get("pads", []) if "bases" not in s else []:
        where = "the base" if s["layout"]["pads"] == "base" else f"pad {p['east_m']:+.1f} m E, {p['north_m']:+.1f} m N"
        out.write(f"  UAV {p['uav']:<5} {where} ({p['lat']:.7f}, {p['lon']:.7f}), cruise {p['cruise_altitude_m']:g} m\n")
    for a in s.get("uavs", []):
        p = a["pad"]
        end = f"endurance {a['endurance_s']:g} s" if a["endurance_s"] else "endurance not limited"
        given = ", ".join(
            f"{k} {a[k] if a[k] is not None else '– (' + why + ')'}"
            for k, why in (("firmware", "--firmware"), ("sysid", "upload's vehicle"))
        )
        out.write(
            f"  UAV {a['uav']:<5} base {a['base']}, pad {p['from_base_east_m']:+.1f} m E, {p['from_base_north_m']:+.1f} m N "
            f"of it ({p['lat']:.7f}, {p['lon']:.7f}); {a['speed_mps']:g} m/s, {end}, swap {a['swap_s']:g} s, "
            f"timing {a['timing']}, {given}, cruise {a['cruise_altitude_m']:g} m\n"
        )
    if not scen.fleet.wind.calm:
        out.write(f"  wind      {scen.fleet.wind.summary()} at cruise altitude (legs timed at their ground speeds)\n")
    if "airspace" in s:
        a = s["airspace"]
        zones = f"{len(a['keep_out'])} keep-out zone(s)" + (f", keep-in {a['keep_in']!r}" if a["keep_in"] else "")
        legs = a.get("legs_around_zones")
        around = f"; {legs['around']} of {legs['of']} possible legs fly round a zone" if legs else ""
        out.write(f"  airspace  {zones}, margin {a['margin_m']:g} m, {a['rally_points']} rally point(s){around}\n")
    per_uav = math.ceil(s["nodes"] / f["uavs"])
    out.write(f"  share     up to {per_uav} node(s) per UAV of {f['steps'] - 2} interior steps\n")
    return 0
