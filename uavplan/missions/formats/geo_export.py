"""The fleet on a map: one GeoJSON FeatureCollection and one KML document per plan.

GeoJSON (RFC 7946, coordinates [lon, lat]): the base as a Point, every node as a Point with its
id, period_s, the UAV that serves it and its longest revisit, and every UAV's route as a
LineString base -> route steps -> base with its flight time and difficulty level. KML (Google
Earth) shows the same: one style colour per UAV, routes drawn at the UAV's cruise altitude
above ground.

With several bases (issue 27) each base is a Point (GeoJSON ``kind`` "base", ``id``, ``max_uavs``,
``swap_s``, ``uavs``; a KML Placemark "base ID"), and each UAV's pad and route name its base: the
route runs from its pad at its own base and back.

With an airspace (issue 25) both also hold the zones and rally points, and the routes pass
through the corners their legs turn at around the zones (``uavplan.analysis.paths``):

* each zone a Polygon with the properties ``kind``, ``name`` and ``margin_m``, the ones a scenario's
  ``zones = "file.geojson"`` / ``"file.kml"`` reads, so the zones of an export load back as a
  scenario's zones file (fleet.kml as it is; from fleet.geojson, its Polygon features). Corners in
  the scenario's order, the ring closed. A circle becomes the regular ``CIRCLE_SIDES``-gon around
  it (outside it for a keep-out zone, inside it for the keep-in area, so the polygon read back errs
  on the safe side) with ``radius_m`` and ``circle`` ({lat, lon, radius_m}) properties;
* each rally point a Point, ``kind`` "rally", with its altitude above home;
* KML styles: keep-out zones red, filled translucent; the keep-in area a green outline.
"""

from __future__ import annotations

import json
import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

from uavplan.analysis.paths import route_legs_geo
from uavplan.fileio import atomic_write_text
from uavplan.missions.items import cruise_altitude_m

# Colour-blind-safe palette (Okabe-Ito), RGB hex; repeats beyond 8 UAVs.
PALETTE = ("0072B2", "E69F00", "009E73", "D55E00", "CC79A7", "56B4E9", "F0E442", "000000")


CIRCLE_SIDES = 64  # a circular zone on the map: this regular polygon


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


def zone_ring(zone, plane) -> list[tuple[float, float]]:
    """A zone's corners as (lat, lon), open ring: a polygon's own, a circle's ``CIRCLE_SIDES``-gon (around it for
    a keep-out zone, inside it for the keep-in area)."""
    if zone.circle is None:
        return [(float(a), float(b)) for a, b in zone.polygon]
    lat, lon, r = zone.circle
    cx, cy = plane.to_local(lat, lon)
    R = r / math.cos(math.pi / CIRCLE_SIDES) if zone.kind == "keep-out" else r
    out = []
    for k in range(CIRCLE_SIDES):
        a = 2 * math.pi * k / CIRCLE_SIDES
        la, lo = plane.to_geo(float(cx) + R * math.cos(a), float(cy) + R * math.sin(a))
        out.append((float(la), float(lo)))
    return out


def zone_props(zone) -> dict[str, Any]:
    """A zone's GeoJSON / KML properties: kind, name, margin_m (and radius_m, circle for a circle)."""
    props: dict[str, Any] = {"kind": zone.kind, "name": zone.name, "margin_m": zone.margin_m}
    if zone.circle is not None:
        lat, lon, r = zone.circle
        props["radius_m"] = r
        props["circle"] = {"lat": lat, "lon": lon, "radius_m": r}
    return props


def rally_name(k: int, r) -> str:
    return r.name or f"rally point {k}"


def airspace_features(scenario) -> list[dict[str, Any]]:
    """The zones (Polygon features) and rally points (Point features) of ``scenario`` ([] without an airspace)."""
    air = scenario.airspace
    if air is None:
        return []
    feats: list[dict[str, Any]] = []
    for z in air.zones:
        ring = [[lon, lat] for lat, lon in zone_ring(z, scenario.plane)]
        feats.append(
            {
                "type": "Feature",
                "geometry": {"type": "Polygon", "coordinates": [ring + ring[:1]]},
                "properties": zone_props(z),
            }
        )
    for k, r in enumerate(air.rally, start=1):
        feats.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [r.lon, r.lat]},
                "properties": {"kind": "rally", "name": rally_name(k, r), "alt_m": r.alt_m},
            }
        )
    return feats


def _route_geo(scenario, u) -> list[tuple[float, float]]:
    """UAV ``u``'s closed route as flown, (lat, lon): pad, sites and the corners between them, pad."""
    legs = route_legs_geo(scenario, u.id, u.route)
    return [legs[0][0]] + [p for leg in legs for p in leg[1:]]


def geojson_dict(plan, scenario, altitude_step_m: float | None = None) -> dict[str, Any]:
    """The FeatureCollection as a dict (see ``dumps_geojson``)."""
    base = scenario.base
    owner = _owner(plan)
    feats: list[dict[str, Any]] = (
        _base_features(plan, scenario)
        if scenario.multi
        else [
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [base.lon, base.lat]},
                "properties": {"kind": "base", "name": "base", "alt_amsl_m": base.alt_amsl_m, "scenario": scenario.name},
            }
        ]
    )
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
            if scenario.multi:
                feats[-1]["properties"]["base"] = scenario.base_of(u.id).id
        coords = [[lon, lat] for lat, lon in _route_geo(scenario, u)]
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
        if scenario.has_zones:  # where the route turns around the zones (plans without zones: as before)
            feats[-1]["properties"]["corners"] = len(coords) - len(u.route) - 2
        if scenario.multi:  # the base it takes off from, swaps and lands at (issue 27)
            feats[-1]["properties"]["base"] = scenario.base_of(u.id).id
    feats += airspace_features(scenario)
    return {
        "type": "FeatureCollection",
        "name": scenario.name,
        "properties": {"scenario": scenario.name, "seed": plan.seed, "algorithm": plan.algorithm},
        "features": feats,
    }


def _base_features(plan, scenario) -> list[dict[str, Any]]:
    """A roster's bases (issue 27): a Point per base, ``kind`` "base", ``name`` and ``id`` its id, ``alt_amsl_m``,
    ``max_uavs`` (null: not limited), ``swap_s`` and the plan's ``uavs`` there."""
    from uavplan.analysis.bases import base_records

    return [
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [b["lon"], b["lat"]]},
            "properties": {
                "kind": "base",
                "name": b["id"],
                "id": b["id"],
                "alt_amsl_m": b["alt_amsl_m"],
                "max_uavs": b["max_uavs"],
                "swap_s": b["swap_s"],
                "uavs": b["uavs"],
                "scenario": scenario.name,
            },
        }
        for b in base_records(scenario, [u.id for u in plan.uavs])
    ]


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
    air = scenario.airspace
    if air is not None:
        for kind, line, fill in (("keep-out", "ff0000ff", "4d0000ff"), ("keep-in", "ff00a000", None)):
            st = ET.SubElement(doc, q("Style"), id=kind)
            ls = ET.SubElement(st, q("LineStyle"))
            ET.SubElement(ls, q("color")).text = line
            ET.SubElement(ls, q("width")).text = "2"
            ps = ET.SubElement(st, q("PolyStyle"))
            ET.SubElement(ps, q("color")).text = fill or "00000000"
            ET.SubElement(ps, q("fill")).text = "1" if fill else "0"
        st = ET.SubElement(doc, q("Style"), id="rally")
        ic = ET.SubElement(st, q("IconStyle"))
        ET.SubElement(ic, q("color")).text = "ff00a000"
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

    if scenario.multi:
        _kml_bases(doc, q, placemark, plan, scenario)
    else:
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
            at = f" (base {scenario.base_of(u.id).id})" if scenario.multi else ""
            pm = placemark(doc, f"pad {u.id}", f"uav{u.id}", f"UAV {u.id} takes off and lands here{at}")
            pt = ET.SubElement(pm, q("Point"))
            ET.SubElement(pt, q("coordinates")).text = f"{_fmt(pad_lon)},{_fmt(pad_lat)},0"
    for u in plan.uavs:
        alt = cruise_altitude_m(scenario, u.id, altitude_step_m)
        desc = f"flight time {u.flight_time_s:.1f} s; difficulty {u.difficulty:.6g}; route {' '.join(map(str, u.route))}"
        if scenario.multi:
            desc += f"; from base {scenario.base_of(u.id).id}"
        pm = placemark(routes, f"UAV {u.id} route", f"uav{u.id}", desc)
        ls = ET.SubElement(pm, q("LineString"))
        ET.SubElement(ls, q("tessellate")).text = "1"
        ET.SubElement(ls, q("altitudeMode")).text = "relativeToGround"
        path = _route_geo(scenario, u)
        pts = [(lon, lat, 0.0 if k in (0, len(path) - 1) else alt) for k, (lat, lon) in enumerate(path)]
        ET.SubElement(ls, q("coordinates")).text = " ".join(f"{_fmt(x)},{_fmt(y)},{z:g}" for x, y, z in pts)
    if air is not None:
        _kml_airspace(doc, q, placemark, scenario)
    ET.indent(kml, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(kml, encoding="unicode") + "\n"


def _kml_bases(doc, q, placemark, plan, scenario) -> None:
    """A roster's bases (issue 27): a Placemark per base named "base ID", its places, swap time and UAVs in the
    description and as ExtendedData (id, max_uavs, swap_s, uavs)."""
    from uavplan.analysis.bases import base_records

    for b in base_records(scenario, [u.id for u in plan.uavs]):
        places = "places not limited" if b["max_uavs"] is None else f"max {b['max_uavs']} UAV(s)"
        uavs = ", ".join(map(str, b["uavs"])) or "none"
        desc = (
            f"base {b['id']}: home, take-off, landing and battery swap of UAV(s) {uavs}; {b['alt_amsl_m']:g} m AMSL; "
            f"{places}; swap {b['swap_s']:g} s"
        )
        pm = placemark(doc, f"base {b['id']}", "base", desc)
        ed = ET.SubElement(pm, q("ExtendedData"))
        for key, val in (("id", b["id"]), ("max_uavs", b["max_uavs"]), ("swap_s", b["swap_s"]), ("uavs", uavs)):
            d = ET.SubElement(ed, q("Data"), name=key)
            ET.SubElement(d, q("value")).text = "" if val is None else str(val)
        pt = ET.SubElement(pm, q("Point"))
        ET.SubElement(pt, q("coordinates")).text = f"{_fmt(b['lon'])},{_fmt(b['lat'])},0"


def _kml_airspace(doc, q, placemark, scenario) -> None:
    """The zones (Polygon Placemarks: name, ExtendedData kind and margin_m, as a KML zones file gives them) and
    rally points of ``scenario`` in a folder "airspace"."""
    air = scenario.airspace
    folder = ET.SubElement(doc, q("Folder"))
    ET.SubElement(folder, q("name")).text = "airspace"
    for z in air.zones:
        what = f"radius {z.circle[2]:g} m, " if z.circle is not None else ""
        desc = f"{z.kind} zone, {what}margin {z.margin_m:g} m (the fence is the zone as drawn; routes keep the margin)"
        pm = placemark(folder, z.name, z.kind, desc)
        ed = ET.SubElement(pm, q("ExtendedData"))
        props = zone_props(z)
        props.pop("circle", None)
        props.pop("name")  # the Placemark's name
        for key, val in props.items():
            d = ET.SubElement(ed, q("Data"), name=key)
            ET.SubElement(d, q("value")).text = str(val)
        poly = ET.SubElement(pm, q("Polygon"))
        ET.SubElement(poly, q("tessellate")).text = "1"
        ring = zone_ring(z, scenario.plane)
        lr = ET.SubElement(ET.SubElement(poly, q("outerBoundaryIs")), q("LinearRing"))
        ET.SubElement(lr, q("coordinates")).text = " ".join(f"{_fmt(lon)},{_fmt(lat)},0" for lat, lon in ring + ring[:1])
    for k, r in enumerate(air.rally, start=1):
        pm = placemark(folder, rally_name(k, r), "rally", f"rally point, {r.alt_m:g} m above home")
        ed = ET.SubElement(pm, q("ExtendedData"))
        for key, val in (("kind", "rally"), ("alt_m", r.alt_m)):
            d = ET.SubElement(ed, q("Data"), name=key)
            ET.SubElement(d, q("value")).text = str(val)
        pt = ET.SubElement(pm, q("Point"))
        ET.SubElement(pt, q("coordinates")).text = f"{_fmt(r.lon)},{_fmt(r.lat)},0"


def write_kml(path: str | os.PathLike, plan, scenario, altitude_step_m: float | None = None) -> Path:
    return atomic_write_text(path, dumps_kml(plan, scenario, altitude_step_m))


__all__ = ["dumps_geojson", "write_geojson", "dumps_kml", "write_kml", "geojson_dict", "uav_colour"]
