"""The zones, rally points and routes around the zones on the maps (fleet.geojson, fleet.kml; issue 25).

What a user relies on: the exported zones load back as a scenario's zones file (the same zones), the rally
points are there, and the routes drawn are the ones flown: through every corner a leg turns at."""

from __future__ import annotations

import json
import math
import tomllib
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from uavplan.analysis.paths import flown_path_xy, route_legs_xy
from uavplan.missions.formats import export_plan
from uavplan.missions.formats.geo_export import CIRCLE_SIDES, dumps_geojson, dumps_kml
from uavplan.model.scenario import scenario_from_dict

from tests.helpers import FIELD_ZONES, field_zones_plan

KML = {"k": "http://www.opengis.net/kml/2.2"}


@pytest.fixture(scope="module")
def zones():
    return field_zones_plan()


def _with_zones_file(scen, folder, name):
    """field-zones.toml with its [[zones]] replaced by ``zones = name`` (a file in ``folder``)."""
    data = tomllib.loads(FIELD_ZONES.read_text())
    data["zones"] = name
    return scenario_from_dict(data, where=str(folder / "s.toml"), base_dir=folder)


def _check_round_trip(orig, back, plane):
    assert [(z.name, z.kind, z.margin_m) for z in back.zones] == [(z.name, z.kind, z.margin_m) for z in orig.zones]
    for zo, zb in zip(orig.zones, back.zones):
        if zo.circle is None:
            assert zb.polygon == zo.polygon and zb.circle is None  # exactly the same corners
            continue
        # a circle comes back as the polygon drawn: a 64-gon whose edges touch the circle from outside (keep-out)
        lat, lon, r = zo.circle
        cx, cy = plane.to_local(lat, lon)
        x, y = plane.to_local(np.array([p[0] for p in zb.polygon]), np.array([p[1] for p in zb.polygon]))
        assert len(zb.polygon) == CIRCLE_SIDES
        assert np.hypot(x - cx, y - cy) == pytest.approx(r / math.cos(math.pi / CIRCLE_SIDES), abs=1e-3)


def test_geojson_zones_load_back_as_a_zones_file(zones, tmp_path):
    """fleet.geojson's Polygon features, written to a file of their own, are a scenario's zones file that gives
    the same zones (names, kinds, margins, corners; the circle as the polygon drawn around it)."""
    plan, scen = zones
    export_plan(plan, scen, tmp_path, "px4", formats="geojson")
    d = json.loads((tmp_path / "fleet.geojson").read_text())
    polys = [f for f in d["features"] if f["geometry"]["type"] == "Polygon"]
    assert [f["properties"]["kind"] for f in polys] == ["keep-out", "keep-out", "keep-in"]
    lat, lon, r = scen.airspace.zones[1].circle
    mast = polys[1]["properties"]
    assert mast["radius_m"] == r and mast["circle"] == {"lat": lat, "lon": lon, "radius_m": r}
    for f in polys:
        ring = f["geometry"]["coordinates"][0]
        assert ring[0] == ring[-1]  # closed, [lon, lat]
    (tmp_path / "zones.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": polys}))
    back = _with_zones_file(scen, tmp_path, "zones.geojson")
    _check_round_trip(scen.airspace, back.airspace, scen.plane)


def test_kml_zones_load_back_as_a_zones_file(zones, tmp_path):
    """fleet.kml itself is a scenario's zones file (its points and lines are skipped) with the same zones."""
    plan, scen = zones
    export_plan(plan, scen, tmp_path, "px4", formats="kml")
    back = _with_zones_file(scen, tmp_path, "fleet.kml")
    _check_round_trip(scen.airspace, back.airspace, scen.plane)


def test_rally_points_and_zone_styles(zones):
    """The rally point is a Point (kind rally, its altitude); KML draws keep-out zones red and filled, the keep-in
    area as a green outline only."""
    plan, scen = zones
    d = json.loads(dumps_geojson(plan, scen))
    rally = [f for f in d["features"] if f["properties"]["kind"] == "rally"]
    r = scen.airspace.rally[0]
    assert [f["geometry"] for f in rally] == [{"type": "Point", "coordinates": [r.lon, r.lat]}]
    assert rally[0]["properties"]["alt_m"] == 30
    root = ET.fromstring(dumps_kml(plan, scen))
    styles = {s.get("id"): s for s in root.iter("{%s}Style" % KML["k"])}
    out, inn = styles["keep-out"], styles["keep-in"]
    assert out.find("k:LineStyle/k:color", KML).text == "ff0000ff"  # aabbggrr: red
    assert (out.find("k:PolyStyle/k:fill", KML).text, inn.find("k:PolyStyle/k:fill", KML).text) == ("1", "0")
    assert inn.find("k:LineStyle/k:color", KML).text == "ff00a000"  # green
    marks = {pm.find("k:name", KML).text: pm.find("k:styleUrl", KML).text for pm in root.iter("{%s}Placemark" % KML["k"])}
    assert (marks["substation"], marks["mast"], marks["club field"], marks["rally point 1"]) == (
        "#keep-out",
        "#keep-out",
        "#keep-in",
        "#rally",
    )


def _corners_geo(scen, route):
    """Every corner of the closed route from legs_for(...).corner_path, converted here (lat, lon), in order."""
    legs = scen.legs_for(route, uav_id=1)
    n = len(route) + 1
    out = []
    for i in range(n):
        for x, y in legs.corner_path(i, (i + 1) % n):
            lat, lon = scen.plane.to_geo(float(x), float(y))
            out.append((float(lat), float(lon)))
    return out


def test_exported_routes_pass_through_the_corners(zones):
    """The GeoJSON and KML routes are pad, sites and, between them, every corner legs_for(...).corner_path gives,
    in the order flown; the sites keep their own positions."""
    plan, scen = zones
    u = plan.uavs[0]
    corners = _corners_geo(scen, u.route)
    assert corners, "FIELD_ZONES_ROUTE no longer flies around a zone: choose one that does"
    d = json.loads(dumps_geojson(plan, scen))
    route = next(f for f in d["features"] if f["properties"]["kind"] == "route")
    coords = [(lat, lon) for lon, lat in route["geometry"]["coordinates"]]
    assert route["properties"]["corners"] == len(corners) and len(coords) == len(u.route) + 2 + len(corners)
    sites = [(scen.node(n).lat, scen.node(n).lon) for n in u.route]
    assert [c for c in coords[1:-1] if c in sites] == sites
    others = [c for c in coords if c not in sites and c != (scen.base.lat, scen.base.lon)]
    assert len(others) == len(corners) and np.allclose(others, corners, rtol=0, atol=1e-12)
    root = ET.fromstring(dumps_kml(plan, scen))
    ls = next(root.iter("{%s}LineString" % KML["k"]))
    kml = [tuple(map(float, t.split(","))) for t in ls.find("k:coordinates", KML).text.split()]
    assert [(lat, lon) for lon, lat, _ in kml] == coords
    assert {z for _, _, z in kml[1:-1]} == {scen.fleet.altitude_m}  # sites and corners at cruise altitude


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_map_route_is_the_mission_route(zones, firmware):
    """The map shows what the vehicle flies: the route's points after the pad are, to the 1e-7° a mission item
    holds, the mission's waypoints in order (the sites and the passing waypoints at the corners)."""
    from uavplan.missions.items import build_mission, degE7, mavlink

    plan, scen = zones
    m = build_mission(plan, scen, 1, firmware)
    wps = [(it.x_lat, it.y_lon) for it in m.items if it.command == mavlink.MAV_CMD_NAV_WAYPOINT]
    d = json.loads(dumps_geojson(plan, scen))
    route = next(f for f in d["features"] if f["properties"]["kind"] == "route")
    coords = [(degE7(lat), degE7(lon)) for lon, lat in route["geometry"]["coordinates"]]
    assert wps == coords[1:-1]


def test_flown_path_is_the_timed_length(zones):
    """Each drawn leg goes from its start through its corners to its end, and its length is the length the
    timing model flies (legs.length): the map shows the path the plan was timed on."""
    plan, scen = zones
    u = plan.uavs[0]
    legs = scen.legs_for(u.route, uav_id=1)
    xy = scen.positions_xy(u.route, uav_id=1)
    drawn = route_legs_xy(scen, 1, u.route)
    n = len(xy)
    for i, leg in enumerate(drawn):
        j = (i + 1) % n
        assert np.array_equal(leg[0], xy[i]) and np.array_equal(leg[-1], xy[j])
        assert np.array_equal(leg[1:-1], legs.corner_path(i, j))
        assert np.hypot(*np.diff(leg, axis=0).T).sum() == pytest.approx(legs.length[i, j], rel=1e-9)
    path = flown_path_xy(scen, 1, u.route)
    assert len(path) == n + 1 + sum(len(leg) - 2 for leg in drawn) and np.array_equal(path[0], path[-1])
    assert any(len(leg) > 2 for leg in drawn), "FIELD_ZONES_ROUTE no longer flies around a zone: choose one that does"


def test_maps_without_zones_have_no_airspace(tiny_plan_and_scenario):
    """A scenario without zones: straight routes, no zone or rally features, no zone styles (as before)."""
    plan, scen = tiny_plan_and_scenario
    d = json.loads(dumps_geojson(plan, scen))
    assert {f["properties"]["kind"] for f in d["features"]} == {"base", "node", "route"}
    assert "corners" not in d["features"][-1]["properties"]
    assert "keep-out" not in dumps_kml(plan, scen)
