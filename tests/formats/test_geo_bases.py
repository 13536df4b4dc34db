"""The map exports with several bases (issue 27; tests/data/good-two-bases.toml): a Point per base where it is, with its
id, places and swap time; each UAV's pad and route at its own base; the plan's table names each UAV's base."""

from __future__ import annotations

import io
import json
import xml.etree.ElementTree as ET

import pytest

from uavplan.cli._planning import print_table
from uavplan.missions.formats.geo_export import dumps_geojson, dumps_kml

K = "{http://www.opengis.net/kml/2.2}"


def test_geojson_has_a_point_per_base_at_its_coordinates(two_bases):
    plan, scen = two_bases
    d = json.loads(dumps_geojson(plan, scen))
    bases = [f for f in d["features"] if f["properties"]["kind"] == "base"]
    assert [f["geometry"] for f in bases] == [
        {"type": "Point", "coordinates": [149.1650, -35.3402]},
        {"type": "Point", "coordinates": [149.1650, -35.3672]},
    ]
    props = [{k: f["properties"][k] for k in ("id", "name", "max_uavs", "swap_s", "uavs", "alt_amsl_m")} for f in bases]
    assert props == [
        {"id": "north", "name": "north", "max_uavs": 3, "swap_s": 90.0, "uavs": [1, 2], "alt_amsl_m": 580.0},
        {"id": "south", "name": "south", "max_uavs": None, "swap_s": 60.0, "uavs": [3], "alt_amsl_m": 584.0},
    ]


def test_geojson_routes_fly_from_each_uav_s_own_base(two_bases):
    plan, scen = two_bases
    d = json.loads(dumps_geojson(plan, scen))
    routes = {f["properties"]["uav"]: f for f in d["features"] if f["properties"]["kind"] == "route"}
    pads = {f["properties"]["uav"]: f for f in d["features"] if f["properties"]["kind"] == "pad"}
    assert {u: r["properties"]["base"] for u, r in routes.items()} == {1: "north", 2: "north", 3: "south"}
    assert {u: p["properties"]["base"] for u, p in pads.items()} == {1: "north", 2: "north", 3: "south"}
    for u, r in routes.items():
        lat, lon = scen.pad_geo(u)
        coords = r["geometry"]["coordinates"]
        assert coords[0] == coords[-1] == [lon, lat] == pads[u]["geometry"]["coordinates"]
    assert routes[3]["geometry"]["coordinates"][0] == [149.1650, -35.3672]  # UAV 3 alone at south: its base itself
    assert abs(routes[1]["geometry"]["coordinates"][0][1] - -35.3402) < 1e-4  # UAV 1 on north's ring, metres away


def test_kml_has_a_placemark_per_base(two_bases):
    plan, scen = two_bases
    doc = ET.fromstring(dumps_kml(plan, scen).split("\n", 1)[1])
    marks = {pm.findtext(f"{K}name"): pm for pm in doc.iter(f"{K}Placemark")}
    assert "base" not in marks and {"base north", "base south"} <= set(marks)
    south = marks["base south"]
    assert south.find(f"{K}Point/{K}coordinates").text == "149.165,-35.3672,0"
    data = {d.get("name"): d.findtext(f"{K}value") for d in south.iter(f"{K}Data")}
    assert data == {"id": "south", "max_uavs": "", "swap_s": "60.0", "uavs": "3"}  # max_uavs empty: not limited
    assert "swap 60 s" in south.findtext(f"{K}description")
    assert marks["UAV 3 route"].findtext(f"{K}description").endswith("from base south")
    assert "(base south)" in marks["pad 3"].findtext(f"{K}description")


def test_plan_table_names_each_uav_s_base(two_bases, tiny_plan, tiny_scenario):
    plan, scen = two_bases
    buf = io.StringIO()
    print_table(plan, scen, buf)
    lines = buf.getvalue().splitlines()
    assert lines[0].split()[:3] == ["UAV", "base", "nodes"]
    assert [ln.split()[:2] for ln in lines[1:4]] == [["1", "north"], ["2", "north"], ["3", "south"]]
    one = io.StringIO()
    print_table(tiny_plan, tiny_scenario, one)
    assert "base" not in one.getvalue().splitlines()[0]


@pytest.mark.parametrize("dump", [dumps_geojson, dumps_kml])
def test_one_base_exports_have_one_base(dump, tiny_plan_and_scenario):
    plan, scen = tiny_plan_and_scenario
    text = dump(plan, scen)
    assert '"max_uavs"' not in text and "base north" not in text and '"base":' not in text
