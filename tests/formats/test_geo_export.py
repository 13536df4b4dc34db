"""The map exports (uavplan/missions/formats/geo_export.py): the fleet GeoJSON and KML."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import pytest

from uavplan.missions.formats.geo_export import dumps_geojson, dumps_kml
from uavplan.planning.plan import build_plan


def test_geojson_fleet(tiny_plan_and_scenario):
    """GeoJSON: base Point, node Points (id, period_s, uav, max_revisit_s), one LineString per UAV base->...->base."""
    plan, scen = tiny_plan_and_scenario
    d = json.loads(dumps_geojson(plan, scen))
    assert d["type"] == "FeatureCollection"
    kinds = [f["properties"]["kind"] for f in d["features"]]
    assert kinds == ["base", "node", "node", "node", "route"]
    nodes = [f for f in d["features"] if f["properties"]["kind"] == "node"]
    for f in nodes:
        p = f["properties"]
        n = scen.node(p["id"])
        assert f["geometry"] == {"type": "Point", "coordinates": [n.lon, n.lat]}
        assert (p["period_s"], p["uav"]) == (n.period_s, 1)
        assert p["max_revisit_s"] == plan.uavs[0].max_revisit_s[n.id]
    route = d["features"][-1]
    coords = route["geometry"]["coordinates"]
    b = [scen.base.lon, scen.base.lat]
    assert coords[0] == b and coords[-1] == b
    assert coords[1:-1] == [[scen.node(i).lon, scen.node(i).lat] for i in (1, 2, 3, 1)]
    assert route["properties"]["flight_time_s"] == pytest.approx(180.0)
    assert route["properties"]["difficulty"] == pytest.approx(0.754578, abs=1e-6)


def test_kml_is_valid_xml_with_one_style_per_uav():
    """KML parses as XML, has one style colour per UAV, node Placemarks and one route LineString per UAV."""
    from uavplan.model.scenario import scenario_from_dict

    scen = scenario_from_dict(
        {
            "name": "two & <more>",
            "base": {"lat": 47.39, "lon": 8.54},
            "fleet": {"uavs": 2, "speed_mps": 10.0, "swap_s": 30.0, "steps": 4, "altitude_step_m": 5.0},
            "nodes": [
                {"id": i + 1, "x_m": x, "y_m": y, "period_s": 900.0}
                for i, (x, y) in enumerate([(300, 0), (0, 300), (-300, 0), (0, -300)])
            ],
        }
    )
    plan = build_plan(scen, [((1, 2), (1, 2)), ((3, 4), (3, 4))], seed=0, algorithm="manual")
    root = ET.fromstring(dumps_kml(plan, scen))
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    assert root.find("k:Document/k:name", ns).text == "uavplan: two & <more>"
    colours = {
        s.get("id"): s.find("k:LineStyle/k:color", ns).text
        for s in root.iter("{%s}Style" % ns["k"])
        if s.get("id", "").startswith("uav")
    }
    assert set(colours) == {"uav1", "uav2"} and len(set(colours.values())) == 2
    lines = root.findall(".//k:LineString", ns)
    assert len(lines) == 2
    pts = lines[1].find("k:coordinates", ns).text.split()
    assert len(pts) == 4  # pad, 2 nodes, pad
    assert pts[1].endswith(",45") and pts[0].endswith(",0")  # UAV 2 cruises at 40 (default) + 5 m
    placemarks = root.findall(".//k:Placemark", ns)
    assert len(placemarks) == 1 + 4 + 2 + 2  # base, nodes, a pad per UAV (the default ring), routes
    pad2 = next(p for p in placemarks if p.find("k:name", ns).text == "pad 2")
    assert pad2.find("k:Point/k:coordinates", ns).text == pts[0]  # UAV 2's route starts and ends on its pad
