"""The fleet on a map: one GeoJSON FeatureCollection and one KML document per plan.

GeoJSON (RFC 7946, coordinates [lon, lat]): the base as a Point, every node as a Point with its
id, period_s, the UAV that serves it and its longest revisit, and every UAV's route as a
LineString base -> route steps -> base with its flight time and difficulty level. KML (Google
Earth) shows the same: one style colour per UAV, routes drawn at the UAV's cruise altitude
above ground.
"""

from __future__ import annotations

import json
import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

from uavplan.fileio import atomic_write_text
from uavplan.missions.items import cruise_altitude_m

# Colour-blind-safe palette (Okabe-Ito), RGB hex; repeats beyond 8 UAVs.
PALETTE = ("0072B2", "E69F00", "009E73", "D55E00", "CC79A7", "56B4E9", "F0E442", "000000")


def uav_colour(uav_id: int) -> str:
    """#RRGGBB colour of UAV ``uav_id`` (1-based)."""
    return "#" + PALETTE[(uav_id - 1) % len(PALETTE)]


def _num(v: float) -> float | None:
    return None if isinstance(v, float) and not math.isfinite(v) else v


def _owner(plan) -> dict[int, Any]:
    return {nid: u for u in plan.uavs for nid in u.nodes}


def site_action_props(node, scenario) -> dict[str, Any]:
    """A site's actions as GeoJSON/KML properties (``Scenario.site_action_record``); empty without actions."""
    return scenario.site_action_record(node)


def site_action_text(node, scenario) -> str:
    """A site's actions in words: "dwell 10 s, photo x2, gimbal -90°, heading 90°" ("" without actions)."""
    a = site_action_props(node, scenario)
    if not a:
        return ""
    parts = [f"dwell {a['dwell_s']:g} s"]
    if a["action"] != "none":
        parts.append(a["action"] + (f" x{a['photos']}" if a.get("photos", 1) > 1 else ""))
    if "gimbal_pitch_deg" in a:
        parts.append(f"gimbal {a['gimbal_pitch_deg']:g}°")
    if "heading_deg" in a:
        parts.append(f"heading {a['heading_deg']:g}°")
    return ", ".join(parts)


def geojson_dict(plan, scenario, altitude_step_m: float | None = None) -> dict[str, Any]:
    """The FeatureCollection as a dict (see ``dumps_geojson``)."""
    base = scenario.base
    owner = _owner(plan)
    feats: list[dict[str, Any]] = [
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [base.lon, base.lat]},
            "properties": {"kind": "base", "name": "base", "alt_amsl_m": base.alt_amsl_m, "scenario": scenario.name},
        }
    ]
    for n in scenario.nodes:
        u = owner.get(n.id)
        props: dict[str, Any] = {
            "kind": "node",
            "id": n.id,
            "name": n.name or f"node {n.id}",
            "period_s": n.period_s,
            "uav": u.id if u else None,
            "max_revisit_s": _num(u.max_revisit_s[n.id]) if u else None,
        }
        if u:
            props["colour"] = uav_colour(u.id)
        props.update(site_action_props(n, scenario))
        feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": [n.lon, n.lat]}, "properties": props})
    padded = scenario.pad_layout != "base"
    for u in plan.uavs:
        pad_lat, pad_lon = scenario.pad_geo(u.id)  # the base itself without pads
        if padded:
            feats.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Point", "coordinates": [pad_lon, pad_lat]},
                    "properties": {"kind": "pad", "name": f"pad {u.id}", "uav": u.id, "colour": uav_colour(u.id)},
                }
            )
        coords = [[pad_lon, pad_lat]]
        coords += [[scenario.node(nid).lon, scenario.node(nid).lat] for nid in u.route]
        coords.append([pad_lon, pad_lat])
        feats.append(
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": coords},
                "properties": {
                    "kind": "route",
                    "uav": u.id,
                    "route": list(u.route),
                    "flight_time_s": _num(u.flight_time_s),
                    "loop_period_s": _num(u.loop_period_s),
                    "difficulty": _num(u.difficulty),
                    "feasible": u.feasible,
                    "cruise_altitude_m": cruise_altitude_m(scenario, u.id, altitude_step_m),
                    "colour": uav_colour(u.id),
                },
            }
        )
    return {
        "type": "FeatureCollection",
        "name": scenario.name,
        "properties": {"scenario": scenario.name, "seed": plan.seed, "algorithm": plan.algorithm},
        "features": feats,
    }


def dumps_geojson(plan, scenario, altitude_step_m: float | None = None) -> str:
    """The fleet as GeoJSON text: base, nodes (id, period_s, uav, max_revisit_s), route LineStrings."""
    return json.dumps(geojson_dict(plan, scenario, altitude_step_m), indent=2, allow_nan=False) + "\n"


def write_geojson(path: str | os.PathLike, plan, scenario, altitude_step_m: float | None = None) -> Path:
    return atomic_write_text(path, dumps_geojson(plan, scenario, altitude_step_m))


KML_NS = "http://www.opengis.net/kml/2.2"


def _kml_colour(uav_id: int, alpha: str = "ff") -> str:
    rgb = PALETTE[(uav_id - 1) % len(PALETTE)]
    return (alpha + rgb[4:6] + rgb[2:4] + rgb[0:2]).lower()  # KML is aabbggrr


def _fmt(v: float) -> str:
    return repr(float(v))


def dumps_kml(plan, scenario, altitude_step_m: float | None = None) -> str:
    """The fleet as KML 2.2 text for Google Earth (one style per UAV, routes at cruise altitude)."""
    ET.register_namespace("", KML_NS)
    q = lambda tag: f"{{{KML_NS}}}{tag}"  # noqa: E731
    kml = ET.Element(q("kml"))
    doc = ET.SubElement(kml, q("Document"))
    ET.SubElement(doc, q("name")).text = f"uavplan: {scenario.name}"
    ET.SubElement(
        doc, q("description")
    ).text = f"{len(plan.uavs)} UAV(s), {len(scenario.nodes)} nodes, algorithm {plan.algorithm}, seed {plan.seed}"
    base_style = ET.SubElement(doc, q("Style"), id="base")
    ic = ET.SubElement(base_style, q("IconStyle"))
    ET.SubElement(ic, q("color")).text = "ff0000ff"
    ET.SubElement(ic, q("scale")).text = "1.3"
    for u in plan.uavs:
        st = ET.SubElement(doc, q("Style"), id=f"uav{u.id}")
        ls = ET.SubElement(st, q("LineStyle"))
        ET.SubElement(ls, q("color")).text = _kml_colour(u.id)
        ET.SubElement(ls, q("width")).text = "3"
        ics = ET.SubElement(st, q("IconStyle"))
        ET.SubElement(ics, q("color")).text = _kml_colour(u.id)
    base = scenario.base

    def placemark(parent, name: str, style: str, desc: str) -> ET.Element:
        pm = ET.SubElement(parent, q("Placemark"))
        ET.SubElement(pm, q("name")).text = name
        ET.SubElement(pm, q("description")).text = desc
        ET.SubElement(pm, q("styleUrl")).text = f"#{style}"
        return pm

    pm = placemark(doc, "base", "base", f"home, take-off, landing and battery swap; {base.alt_amsl_m:g} m AMSL")
    pt = ET.SubElement(pm, q("Point"))
    ET.SubElement(pt, q("coordinates")).text = f"{_fmt(base.lon)},{_fmt(base.lat)},0"
    owner = _owner(plan)
    nodes_folder = ET.SubElement(doc, q("Folder"))
    ET.SubElement(nodes_folder, q("name")).text = "nodes"
    for n in scenario.nodes:
        u = owner.get(n.id)
        desc = f"period {n.period_s:g} s"
        if u:
            R = u.max_revisit_s[n.id]
            desc += f"; UAV {u.id}; longest revisit {R:.1f} s" if math.isfinite(R) else f"; UAV {u.id}"
        acts = site_action_props(n, scenario)
        if acts:
            desc += "; " + site_action_text(n, scenario)
        pm = placemark(nodes_folder, n.name or f"node {n.id}", f"uav{u.id}" if u else "base", desc)
        ed = ET.SubElement(pm, q("ExtendedData"))
        for key, val in (("id", n.id), ("period_s", n.period_s), ("uav", u.id if u else ""), *acts.items()):
            d = ET.SubElement(ed, q("Data"), name=key)
            ET.SubElement(d, q("value")).text = str(val)
        pt = ET.SubElement(pm, q("Point"))
        ET.SubElement(pt, q("coordinates")).text = f"{_fmt(n.lon)},{_fmt(n.lat)},0"
    routes = ET.SubElement(doc, q("Folder"))
    ET.SubElement(routes, q("name")).text = "routes"
    if scenario.pad_layout != "base":
        for u in plan.uavs:
            pad_lat, pad_lon = scenario.pad_geo(u.id)
            pm = placemark(doc, f"pad {u.id}", f"uav{u.id}", f"UAV {u.id} takes off and lands here")
            pt = ET.SubElement(pm, q("Point"))
            ET.SubElement(pt, q("coordinates")).text = f"{_fmt(pad_lon)},{_fmt(pad_lat)},0"
    for u in plan.uavs:
        alt = cruise_altitude_m(scenario, u.id, altitude_step_m)
        pad_lat, pad_lon = scenario.pad_geo(u.id)
        desc = f"flight time {u.flight_time_s:.1f} s; difficulty {u.difficulty:.6g}; route {' '.join(map(str, u.route))}"
        pm = placemark(routes, f"UAV {u.id} route", f"uav{u.id}", desc)
        ls = ET.SubElement(pm, q("LineString"))
        ET.SubElement(ls, q("tessellate")).text = "1"
        ET.SubElement(ls, q("altitudeMode")).text = "relativeToGround"
        pts = [(pad_lon, pad_lat, 0.0)]
        pts += [(scenario.node(nid).lon, scenario.node(nid).lat, alt) for nid in u.route]
        pts.append((pad_lon, pad_lat, 0.0))
        ET.SubElement(ls, q("coordinates")).text = " ".join(f"{_fmt(x)},{_fmt(y)},{z:g}" for x, y, z in pts)
    ET.indent(kml, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(kml, encoding="unicode") + "\n"


def write_kml(path: str | os.PathLike, plan, scenario, altitude_step_m: float | None = None) -> Path:
    return atomic_write_text(path, dumps_kml(plan, scenario, altitude_step_m))


__all__ = ["dumps_geojson", "write_geojson", "dumps_kml", "write_kml", "geojson_dict", "uav_colour"]
