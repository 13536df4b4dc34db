"""File formats: round trips through our readers and pymavlink's mavwp, reader robustness, maps, export folder."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink import mavutil, mavwp

from uavplan.errors import MissionError
from uavplan.formats import export_plan, manifest_name, parse_firmwares, parse_formats, read_manifest
from uavplan.formats.geo_export import dumps_geojson, dumps_kml
from uavplan.formats.qgc_plan import dumps_plan, loads_plan, read_plan, write_plan
from uavplan.formats.waypoints import dumps_waypoints, loads_waypoints, read_waypoints, write_waypoints
from uavplan.mission import Mission, MissionItem, build_mission, build_missions, same_items
from uavplan.plan import build_plan, save_plan


M = mavutil.mavlink
TOL_DEG = 1e-7
VARIANTS = [
    ("px4", {}),
    ("ardupilot", {}),
    ("px4", {"ret": "rtl"}),
    ("ardupilot", {"swap": "continuous", "cycles": 3}),
    ("px4", {"swap": "continuous", "cycles": 3, "hold_s": 1.5, "acceptance_radius_m": 2.5}),
]


def with_jump(m: Mission) -> Mission:
    """``m`` with a DO_JUMP (to the first waypoint, repeat 2) before its last item; param1 = wire seq."""
    off = 1 if m.firmware == "ardupilot" else 0
    first_wp = next(i for i, it in enumerate(m.items) if it.command == M.MAV_CMD_NAV_WAYPOINT)
    jump = MissionItem(seq=0, command=M.MAV_CMD_DO_JUMP, frame=M.MAV_FRAME_MISSION, param1=float(first_wp + off), param2=2.0)
    items = list(m.items)
    items.insert(len(items) - 1, jump)
    return replace(m, items=tuple(replace(it, seq=i) for i, it in enumerate(items)))


# --------------------------------------------------------------------------- our readers


@pytest.mark.parametrize("firmware, kw", VARIANTS)
def test_plan_round_trip_is_identical(tiny_plan_and_scenario, tmp_path, firmware, kw):
    """Our .plan reader reads our .plan back to the identical mission (items, home, params, UAV id)."""
    plan, scen = tiny_plan_and_scenario
    m = build_mission(plan, scen, 1, firmware, **kw)
    path = write_plan(tmp_path / f"uav1-{firmware}.plan", m)
    back = read_plan(path)
    assert same_items(back.items, m.items)
    assert (back.firmware, back.home, back.params, back.uav_id) == (m.firmware, m.home, m.params, m.uav_id)
    assert same_items(back.wire_items(), m.wire_items())


@pytest.mark.parametrize("firmware, kw", VARIANTS)
def test_waypoints_round_trip_is_identical(tiny_plan_and_scenario, tmp_path, firmware, kw):
    """Our .waypoints reader reads our .waypoints back to the identical items and home."""
    plan, scen = tiny_plan_and_scenario
    m = build_mission(plan, scen, 1, firmware, **kw)
    path = write_waypoints(tmp_path / "m.waypoints", m)
    back = read_waypoints(path, firmware=firmware, uav_id=1)
    assert same_items(back.items, m.items)
    assert back.home == m.home


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_do_jump_targets_survive_both_formats(tiny_plan_and_scenario, firmware):
    """A DO_JUMP keeps its target: doJumpId in .plan (QGC), line index in .waypoints, wire seq inside."""
    plan, scen = tiny_plan_and_scenario
    m = with_jump(build_mission(plan, scen, 1, firmware))
    jump_idx = next(i for i, it in enumerate(m.items) if it.command == M.MAV_CMD_DO_JUMP)
    first_wp = next(i for i, it in enumerate(m.items) if it.command == M.MAV_CMD_NAV_WAYPOINT)
    d = json.loads(dumps_plan(m))
    qgc_jump = d["mission"]["items"][jump_idx]
    target = next(x for x in d["mission"]["items"] if x["doJumpId"] == qgc_jump["params"][0])
    assert d["mission"]["items"].index(target) == first_wp  # QGC: param1 is the target's doJumpId
    assert same_items(loads_plan(dumps_plan(m)).items, m.items)
    text = dumps_waypoints(m)
    rows = [ln.split("\t") for ln in text.splitlines()[1:]]
    assert int(float(rows[jump_idx + 1][4])) == first_wp + 1  # the target's line in the file
    assert same_items(loads_waypoints(text, firmware=firmware).items, m.items)


def test_jump_outside_the_mission_is_refused(tiny_plan_and_scenario):
    """A DO_JUMP whose target is not an item of the mission cannot be written as a .plan."""
    plan, scen = tiny_plan_and_scenario
    m = build_mission(plan, scen, 1, "px4")
    bad = replace(m, items=m.items + (MissionItem(seq=len(m.items), command=M.MAV_CMD_DO_JUMP, frame=2, param1=99.0),))
    with pytest.raises(MissionError, match="DO_JUMP to seq 99"):
        dumps_plan(bad)


def test_plan_file_structure(tiny_plan_and_scenario):
    """The .plan has QGC's structure: versions, firmwareType, vehicleType, home, 7-param SimpleItems, no home item."""
    plan, scen = tiny_plan_and_scenario
    for fw, ftype in (("px4", 12), ("ardupilot", 3)):
        m = build_mission(plan, scen, 1, fw)
        d = json.loads(dumps_plan(m))
        assert (d["fileType"], d["version"], d["groundStation"]) == ("Plan", 1, "uavplan")
        assert d["geoFence"] == {"circles": [], "polygons": [], "version": 2}
        assert d["rallyPoints"] == {"points": [], "version": 2}
        mi = d["mission"]
        assert (mi["version"], mi["firmwareType"], mi["vehicleType"]) == (2, ftype, 2)
        assert mi["plannedHomePosition"] == [scen.base.lat, scen.base.lon, scen.base.alt_amsl_m]
        assert mi["cruiseSpeed"] == 10.0 and mi["hoverSpeed"] == 10.0
        assert len(mi["items"]) == len(m.items)  # home is never an item
        for k, it in enumerate(mi["items"]):
            assert it["type"] == "SimpleItem" and it["doJumpId"] == k + 1 and len(it["params"]) == 7
            assert it["autoContinue"] is True
            if it["command"] in (M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LAND):
                assert it["AltitudeMode"] == 1 and it["AMSLAltAboveTerrain"] is None
                assert it["Altitude"] == it["params"][6]
        yaw = mi["items"][1]["params"][3]
        assert (yaw is None) if fw == "px4" else (yaw == 0.0)  # NaN is written as null
    assert json.loads(dumps_plan(m, cruise_speed_mps=12.0, hover_speed_mps=4.0))["mission"]["cruiseSpeed"] == 12.0


def test_waypoints_file_layout(tiny_plan_and_scenario):
    """.waypoints: header, home on line 0 (frame 0, AMSL), 12 tab-separated fields, >= 8 decimals, LF only."""
    plan, scen = tiny_plan_and_scenario
    for fw in ("px4", "ardupilot"):
        m = build_mission(plan, scen, 1, fw)
        text = dumps_waypoints(m)
        assert "\r" not in text and text.endswith("\n")
        lines = text.splitlines()
        assert lines[0] == "QGC WPL 110"
        assert len(lines) == len(m.items) + 2
        for k, ln in enumerate(lines[1:]):
            f = ln.split("\t")
            assert len(f) == 12 and int(f[0]) == k
            assert len(f[8].split(".")[1]) >= 8 and len(f[9].split(".")[1]) >= 8
        home = lines[1].split("\t")
        assert (home[2], home[3], float(home[8]), float(home[9]), float(home[10])) == (
            "0",
            "16",
            scen.base.lat,
            scen.base.lon,
            584.0,
        )


def test_waypoints_reader_accepts_crlf_comments_and_spaces(tiny_plan_and_scenario):
    """The .waypoints reader takes CRLF, # comments, blank lines and any whitespace, to the same mission."""
    plan, scen = tiny_plan_and_scenario
    m = build_mission(plan, scen, 1, "ardupilot")
    text = dumps_waypoints(m)
    lines = text.splitlines()
    messy = "\r\n".join([lines[0], "# made by hand", ""] + ["   ".join(ln.split("\t")) for ln in lines[1:]]) + "\r\n"
    back = loads_waypoints(messy, firmware="ardupilot")
    assert same_items(back.items, m.items) and back.home == m.home


@pytest.mark.parametrize(
    "text, msg",
    [
        ("", "empty file"),
        ("QGC WPL 100\n", "expected the header"),
        ("QGC WPL 110\n", "no home line"),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\n", "line 2: expected 12 fields, got 11"),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tx\t2\t3\t1\n", "line 2: LAT must be a number"),
        ("QGC WPL 110\n0\t1\t0\t16.5\t0\t0\t0\t0\t1\t2\t3\t1\n", "COMMAND must be an integer"),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t95\t2\t3\t1\n", "latitude out of range"),
    ],
)
def test_waypoints_reader_errors_name_the_line(text, msg):
    """Malformed .waypoints text is a MissionError naming the line and the field."""
    with pytest.raises(MissionError, match=msg):
        loads_waypoints(text)


@pytest.mark.parametrize(
    "mutate, msg",
    [
        (lambda d: d.update(fileType="Mission"), "not a QGroundControl plan"),
        (lambda d: d.update(version=2), "plan version 2"),
        (lambda d: d["mission"].update(version=1), "mission version 1"),
        (lambda d: d["mission"].update(firmwareType=0), "firmwareType 0"),
        (lambda d: d["mission"]["items"][0].update(type="ComplexItem"), "only SimpleItem"),
        (lambda d: d["mission"]["items"][0].update(params=[0, 0]), "7 values"),
        (lambda d: d["mission"]["items"][1].pop("frame"), "missing 'frame'"),
    ],
)
def test_plan_reader_errors(tiny_plan_and_scenario, mutate, msg):
    """A malformed .plan is a MissionError naming what is wrong."""
    plan, scen = tiny_plan_and_scenario
    d = json.loads(dumps_plan(build_mission(plan, scen, 1, "px4")))
    mutate(d)
    with pytest.raises(MissionError, match=msg):
        loads_plan(json.dumps(d))
    with pytest.raises(MissionError, match="not valid JSON"):
        loads_plan("{")


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
@pytest.mark.parametrize(
    "home",
    [[None, None, None], [None, 8.5, 400], [47.3, None, 400], [91.0, 8.5, 400], [47.3, -181.0, 400], [47.3, 8.5, 1e400]],
)
def test_plan_reader_refuses_a_home_that_is_no_place(tiny_plan_and_scenario, firmware, home):
    """plannedHomePosition needs a finite lat in -90..90 and lon in -180..180: else a MissionError naming the file."""
    plan, scen = tiny_plan_and_scenario
    d = json.loads(dumps_plan(build_mission(plan, scen, 1, firmware)))
    d["mission"]["plannedHomePosition"] = home
    with pytest.raises(MissionError, match=r"bad\.plan: plannedHomePosition"):
        loads_plan(json.dumps(d), source="bad.plan")


@pytest.mark.parametrize("param1", [None, 0, -3])
def test_plan_reader_do_jump_without_a_target_names_the_item(tiny_plan_and_scenario, param1):
    """A DO_JUMP whose param1 (target doJumpId) is null or < 1 is a MissionError naming the item, not a ValueError."""
    plan, scen = tiny_plan_and_scenario
    m = with_jump(build_mission(plan, scen, 1, "ardupilot"))
    d = json.loads(dumps_plan(m))
    k = next(i for i, it in enumerate(d["mission"]["items"]) if it["command"] == M.MAV_CMD_DO_JUMP)
    d["mission"]["items"][k]["params"][0] = param1
    with pytest.raises(MissionError, match=rf"x\.plan: mission item {k + 1}: DO_JUMP param1"):
        loads_plan(json.dumps(d), source="x.plan")


# --------------------------------------------------------------------------- pymavlink's mavwp


def assert_mavwp_matches(path: Path, m: Mission) -> None:
    """pymavlink's loader reads ``path`` to m's home + items: same commands, frames, coordinates."""
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(path))
    assert n == len(m.items) + 1
    want = [(M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, *m.home)] + [
        (it.command, it.frame, it.x_lat, it.y_lon, it.z_m) for it in m.items
    ]
    for k in range(n):
        w = loader.wp(k)
        cmd, frame, lat, lon, alt = want[k]
        assert (w.seq, w.command, w.frame) == (k, cmd, frame)
        assert abs(w.x - lat) <= TOL_DEG and abs(w.y - lon) <= TOL_DEG
        assert abs(w.z - alt) <= 1e-6
        if k:
            it = m.items[k - 1]
            for got, exp in zip((w.param1, w.param2, w.param3, w.param4), (it.param1, it.param2, it.param3, it.param4)):
                assert (math.isnan(got) and math.isnan(exp)) or got == exp


@pytest.mark.parametrize("firmware, kw", VARIANTS)
def test_mavwp_reads_our_waypoints(tiny_plan_and_scenario, tmp_path, firmware, kw):
    """pymavlink's mavwp loader reads our .waypoints to the same commands, frames and coordinates (1e-7 deg)."""
    plan, scen = tiny_plan_and_scenario
    m = build_mission(plan, scen, 1, firmware, **kw)
    assert_mavwp_matches(write_waypoints(tmp_path / "m.waypoints", m), m)


def test_mavwp_ardupilot_file_is_the_wire_list(tiny_plan_and_scenario, tmp_path):
    """For ArduPilot the file's lines are exactly the wire items (home at seq 0) an upload sends."""
    plan, scen = tiny_plan_and_scenario
    m = build_mission(plan, scen, 1, "ardupilot", swap="continuous", cycles=2)
    loader = mavwp.MAVWPLoader()
    loader.load(str(write_waypoints(tmp_path / "m.waypoints", m)))
    wire = m.wire_items()
    assert [(loader.wp(i).command, loader.wp(i).frame) for i in range(loader.count())] == [(w.command, w.frame) for w in wire]


@st.composite
def scenarios_and_plans(draw):
    from uavplan.scenario import scenario_from_dict

    n = draw(st.integers(1, 4))
    coord = st.floats(-1500, 1500, allow_nan=False).filter(lambda v: abs(v) > 5)
    pts = draw(st.lists(st.tuples(coord, coord), min_size=n, max_size=n, unique=True))
    lat = draw(st.floats(-60, 60))
    lon = draw(st.floats(-179, 179))
    route = list(draw(st.permutations(list(range(1, n + 1)))))
    if n > 1 and draw(st.booleans()):
        route.append(route[0])
    scen = scenario_from_dict(
        {
            "name": "prop",
            "base": {"lat": lat, "lon": lon, "alt_amsl_m": draw(st.floats(0, 3000))},
            "fleet": {
                "uavs": 1,
                "speed_mps": draw(st.floats(1, 20)),
                "swap_s": 30.0,
                "steps": len(route) + 2,
                "altitude_m": draw(st.floats(5, 119)),
            },
            "nodes": [{"id": i + 1, "x_m": x, "y_m": y, "period_s": 5000.0} for i, (x, y) in enumerate(pts)],
        }
    )
    return build_plan(scen, [(tuple(range(1, n + 1)), tuple(route))], seed=0, algorithm="manual"), scen


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(scenarios_and_plans(), st.sampled_from(["px4", "ardupilot"]), st.sampled_from([1, 2]))
def test_property_export_round_trips_through_mavwp(tmp_path, pc, firmware, cycles):
    """Property: every exported .waypoints reads back through pymavlink's loader and our reader unchanged."""
    plan, scen = pc
    swap = "continuous" if cycles > 1 else "sortie"
    paths = export_plan(plan, scen, tmp_path, firmware, formats=("waypoints", "plan"), swap=swap, cycles=cycles)
    (m,) = build_missions(plan, scen, firmware, swap=swap, cycles=cycles)
    wpath = next(p for p in paths if p.suffix == ".waypoints")
    assert_mavwp_matches(wpath, m)
    assert same_items(read_waypoints(wpath, firmware=firmware).items, m.items)
    assert same_items(read_plan(next(p for p in paths if p.suffix == ".plan")).items, m.items)


# --------------------------------------------------------------------------- maps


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
    from uavplan.scenario import scenario_from_dict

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
    assert len(pts) == 4  # base, 2 nodes, base
    assert pts[1].endswith(",45") and pts[0].endswith(",0")  # UAV 2 cruises at 40 (default) + 5 m
    placemarks = root.findall(".//k:Placemark", ns)
    assert len(placemarks) == 1 + 4 + 2


# --------------------------------------------------------------------------- export folder


def test_export_both_firmwares_into_one_folder(tiny_plan_and_scenario, tmp_path):
    """Both firmwares export into one folder: per-firmware files and manifests, shared maps."""
    plan, scen = tiny_plan_and_scenario
    export_plan(plan, scen, tmp_path, "px4", swap="continuous", cycles=2)
    export_plan(plan, scen, tmp_path, "ardupilot", swap="continuous", cycles=2)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(
        [
            "fleet.geojson",
            "fleet.kml",
            "missions-ardupilot.json",
            "missions-px4.json",
            "uav1-ardupilot.plan",
            "uav1-ardupilot.waypoints",
            "uav1-px4.plan",
            "uav1-px4.waypoints",
        ]
    )
    px4, ap = read_manifest(tmp_path, "px4"), read_manifest(tmp_path, "ardupilot")
    assert px4["uavs"][0]["params"] == {} and px4["uavs"][0]["files"]["plan"] == "uav1-px4.plan"
    assert ap["uavs"][0]["params"] == {"MIS_OPTIONS": 4, "DISARM_DELAY": 0}
    assert (ap["firmware"], ap["swap"], ap["scenario"]) == ("ardupilot", "continuous", "tiny")
    for man in (px4, ap):
        u = man["uavs"][0]
        m = read_plan(tmp_path / u["files"]["plan"])
        assert u["items"] == len(m.wire_items())
        assert same_items(read_waypoints(tmp_path / u["files"]["waypoints"], firmware=man["firmware"]).items, m.items)
    assert any("MIS_OPTIONS=4" in n for n in ap["uavs"][0]["notes"])


def test_export_sortie_manifest_has_no_params(tiny_plan_and_scenario, tmp_path):
    """A sortie export needs no vehicle parameters; formats can be chosen; 'both' gives two manifests."""
    plan, scen = tiny_plan_and_scenario
    paths = export_plan(plan, scen, tmp_path, "both", formats="plan")
    assert sorted(p.name for p in paths) == sorted(
        ["uav1-px4.plan", "uav1-ardupilot.plan", "missions-px4.json", "missions-ardupilot.json"]
    )
    for fw in ("px4", "ardupilot"):
        u = read_manifest(tmp_path, fw)["uavs"][0]
        assert u["params"] == {} and list(u["files"]) == ["plan"]


def test_failed_export_writes_nothing(tiny_plan_and_scenario, tmp_path):
    """An export that fails (here: the second firmware's mission is too long) leaves the folder untouched."""
    plan, scen = tiny_plan_and_scenario
    out = tmp_path / "out"
    with pytest.raises(MissionError, match="more than the 500"):
        # 84 cycles fit ArduPilot (650) but not PX4 (500): px4 is built second, nothing may be written
        export_plan(plan, scen, out, ["ardupilot", "px4"], swap="continuous", cycles=84)
    assert not out.exists() or not any(out.iterdir())


def test_manifest_is_written_after_its_files(tiny_plan_and_scenario, tmp_path):
    """The returned paths list every mission file before the manifest that names it."""
    plan, scen = tiny_plan_and_scenario
    paths = [p.name for p in export_plan(plan, scen, tmp_path, "px4")]
    assert paths.index(manifest_name("px4")) == len(paths) - 1


def test_parse_firmwares_and_formats():
    """--firmware and --format parsing: both, comma lists, duplicates, unknown names."""
    assert parse_firmwares("both") == ("px4", "ardupilot")
    assert parse_firmwares("ardupilot,px4,px4") == ("ardupilot", "px4")
    assert parse_formats("plan, .kml") == ("plan", "kml")
    with pytest.raises(MissionError, match="firmware must be"):
        parse_firmwares("betaflight")
    with pytest.raises(MissionError, match="format must be one of"):
        parse_formats("kmz")


def test_read_manifest_errors(tmp_path):
    """A missing or foreign manifest is a MissionError."""
    with pytest.raises(MissionError, match="no such file"):
        read_manifest(tmp_path, "px4")
    (tmp_path / "missions-px4.json").write_text("{}")
    with pytest.raises(MissionError, match="not a uavplan missions manifest"):
        read_manifest(tmp_path, "px4")


# --------------------------------------------------------------------------- CLI


def test_cli_export(tiny_plan_and_scenario, tmp_path, capsys):
    """uavplan export writes the folder and prints items, files and required params per UAV."""
    from uavplan.cli import main

    plan, scen = tiny_plan_and_scenario
    pj = save_plan(plan, tmp_path / "plan.json")
    out = tmp_path / "out"
    rc = main(["export", str(pj), "--firmware", "ardupilot", "--swap", "continuous", "--cycles", "2", "-o", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "uav 1: 15 items at 30 m -> uav1-ardupilot.plan, uav1-ardupilot.waypoints" in text
    assert "requires: MIS_OPTIONS=4 DISARM_DELAY=0" in text
    assert (out / "missions-ardupilot.json").is_file()
    rc = main(["export", str(pj), "--firmware", "both", "--format", "plan", "-o", str(out), "--json"])
    data = json.loads(capsys.readouterr().out)
    assert rc == 0 and set(data["manifests"]) == {"px4", "ardupilot"}
    rc = main(["export", str(pj), "--altitude-step-m", "5", "--return", "rtl"])  # default outdir: plan's folder
    assert rc == 0 and (tmp_path / "uav1-px4.plan").is_file()
    capsys.readouterr()


def test_cli_export_errors(tiny_plan_and_scenario, tmp_path, capsys):
    """Bad input exits 2 with an error line and no traceback: missing plan, bad firmware, bad option."""
    from uavplan.cli import main

    plan, scen = tiny_plan_and_scenario
    pj = save_plan(plan, tmp_path / "plan.json")
    assert main(["export", str(tmp_path / "none.json")]) == 2
    assert "error:" in capsys.readouterr().err
    assert main(["export", str(pj), "--firmware", "inav"]) == 2
    assert "firmware must be px4, ardupilot or both" in capsys.readouterr().err
    assert main(["export", str(pj), "--cycles", "2"]) == 2
    err = capsys.readouterr().err
    assert "cycles must be 1" in err and "Traceback" not in err
    assert not (tmp_path / "uav1-px4.plan").exists()
