"""Airspace (issue 25): zones read and checked, legs routed around them, timed as flown, flown as passing corners.

What a user relies on: a scenario's zones are read as written (TOML, GeoJSON, KML) and a wrong one is refused with
the file, the zone and the value; no exported straight segment comes closer to a keep-out zone than its margin
(less 1 m) or leaves the keep-in area; the times the plan gives are those of the path the vehicle flies (the
mission's own timeline agrees to the millisecond); the corners are never counted as visits.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from uavplan.errors import ScenarioError
from uavplan.model.airspace import AirspaceGeometry, route_legs
from uavplan.model.scenario import load_scenario, scenario_from_dict
from uavplan.missions.formats import load_export, prepare_export, write_export
from uavplan.missions.items import POSITIONAL_COMMANDS, mavlink
from uavplan.link.flying import mission_timeline, nominal_offsets
from uavplan.analysis.simulate import build_loops
from uavplan.ops.watch import seq_sites, watch_plan
from tests.helpers import MISSIONS

FIELD_ZONES = MISSIONS / "field-zones.toml"


def _data(**over) -> dict:
    d = tomllib.loads(FIELD_ZONES.read_text())
    d.update(over)
    return d


def _scen(data: dict, tmp_path: Path | None = None):
    return scenario_from_dict(data, where="s.toml", base_dir=tmp_path or Path("."))


def _plan(scen, seed: int = 0):
    from uavplan.planning.allocate import balance

    return balance(scen, uavs=scen.fleet.uavs, seed=seed)


# --------------------------------------------------------------------------- reading and refusing


def test_field_zones_reads_every_kind_of_zone():
    scen = load_scenario(FIELD_ZONES)
    a = scen.airspace
    assert [(z.name, z.kind) for z in a.zones] == [("substation", "keep-out"), ("mast", "keep-out"), ("club field", "keep-in")]
    assert a.margin_m == 15.0
    assert a.zones[0].margin_m == 15.0 and a.zones[1].margin_m == 10.0  # the zone's own margin wins
    assert a.zones[1].circle == (-35.36295, 149.163, 30.0)
    assert len(a.zones[0].polygon) == 5
    x, y = scen.plane.to_local(*a.zones[0].polygon[0])
    assert (x, y) == pytest.approx((-10.0, 270.0), abs=1e-6)  # polygon_xy kept to the millimetre
    assert [(r.lat, r.lon, r.alt_m) for r in a.rally] == [(-35.3645, 149.164, 30.0)]


def test_a_scenario_without_zones_has_no_airspace_and_straight_legs():
    scen = load_scenario(MISSIONS / "field-6.toml")
    assert scen.airspace is None and scen.legs() is None
    assert scen.route_corners([1, 2, 3]) == [[], [], [], []]


@pytest.mark.parametrize(
    ("zone", "words"),
    [
        ({"name": "a", "polygon": [[-35.36, 149.16], [-35.361, 149.161]]}, "at least 3 distinct corners"),
        (
            {"name": "bow", "polygon_xy": [[0, 500], [100, 600], [100, 500], [0, 600]]},
            "crosses itself: edge 1-2 crosses edge 3-4",
        ),
        ({"name": "a", "kind": "no-fly", "circle": {"lat": -35.36, "lon": 149.16, "radius_m": 5}}, "kind must be"),
        ({"name": "a", "circle": {"lat": -35.36, "lon": 149.16, "radius_m": 0}}, "radius_m must be > 0"),
        ({"name": "a", "polygon": [[149.16, -35.36], [149.17, -35.36], [149.17, -35.37]]}, "latitude must be in [-90, 90]"),
        ({"name": "a", "colour": "red", "circle": {"lat": -35.36, "lon": 149.16, "radius_m": 5}}, "unknown key 'colour'"),
        ({"polygon_xy": [[0, 500], [100, 600], [100, 500]]}, "a zone needs a name"),
        ({"name": "a", "margin_m": -1, "circle": {"lat": -35.36, "lon": 149.16, "radius_m": 5}}, "margin_m must be"),
    ],
)
def test_a_bad_zone_is_refused_naming_the_zone_and_the_value(zone, words):
    with pytest.raises(ScenarioError) as e:
        _scen(_data(zones=[zone]))
    assert words in str(e.value)
    assert "s.toml: [[zones]] #1" in str(e.value)


def test_a_site_inside_a_zone_or_its_margin_or_outside_the_keep_in_area_is_refused():
    d = _data()
    d["nodes"][2]["x_m"], d["nodes"][2]["y_m"] = 20.0, 320.0  # node 3 inside the substation
    with pytest.raises(ScenarioError, match=r"node 3 is inside keep-out zone 'substation'.*move the site"):
        _scen(d)
    d = _data()
    d["nodes"][2]["x_m"], d["nodes"][2]["y_m"] = 80.0, 320.0  # 14.1 m outside its east edge, margin 15 m
    with pytest.raises(
        ScenarioError,
        match=r"node 3 is 14\.1 m from keep-out zone 'substation', within its 15 m margin.*reduce its margin_m \(15 m\)",
    ):
        _scen(d)
    d = _data()
    d["nodes"][2]["x_m"], d["nodes"][2]["y_m"] = 150.0, 470.0  # 10 m inside the keep-in edge
    with pytest.raises(ScenarioError, match=r"node 3 is 10\.0 m inside the edge of the keep-in zone 'club field'"):
        _scen(d)
    d = _data()
    d["nodes"][2]["x_m"], d["nodes"][2]["y_m"] = 150.0, 500.0
    with pytest.raises(ScenarioError, match=r"node 3 is outside the keep-in zone 'club field'"):
        _scen(d)


def test_the_base_and_a_rally_point_in_a_zone_are_refused():
    with pytest.raises(ScenarioError, match=r"the base is inside keep-out zone 'pad shed'"):
        _scen(_data(zones=[{"name": "pad shed", "polygon_xy": [[-5, -5], [5, -5], [5, 5], [-5, 5]]}]))
    with pytest.raises(ScenarioError, match=r"rally point 1 is inside keep-out zone 'mast'.*move the rally point"):
        _scen(_data(rally=[{"lat": -35.362950, "lon": 149.163000}]))


def test_two_keep_in_areas_and_duplicate_names_are_refused():
    box = {"kind": "keep-in", "polygon_xy": [[-500, -500], [500, -500], [500, 500], [-500, 500]]}
    with pytest.raises(ScenarioError, match="a second keep-in zone"):
        _scen(_data(zones=[{"name": "a", **box}, {"name": "b", **box}]))
    with pytest.raises(ScenarioError, match="zone name 'a' is used twice"):
        _scen(_data(zones=[{"name": "a", **box}, {"name": "a", "polygon_xy": [[200, 200], [210, 200], [210, 210]]}]))


def test_a_site_no_path_reaches_is_refused():
    # Two fields joined by a 20 m neck along the north edge, which a 15 m margin closes: the sites of the east
    # field (nodes 1, 2 and 3) are cut off from the base in the west one.
    dumbbell = [[-420, -300], [100, -300], [100, 460], [130, 460], [130, -300], [450, -300], [450, 480], [-420, 480]]
    with pytest.raises(ScenarioError, match=r"node 1 \(gate\) cannot be reached from the base"):
        _scen(_data(zones=[{"name": "two fields", "kind": "keep-in", "polygon_xy": dumbbell}]))


def test_zones_from_geojson_and_kml_files(tmp_path):
    feats = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {"name": "substation", "kind": "keep-out", "margin_m": 12},
                "geometry": {
                    "type": "Polygon",
                    "coordinates": [[[149.1652, -35.3603], [149.1660, -35.3603], [149.1660, -35.3597], [149.1652, -35.3603]]],
                },
            }
        ],
    }
    (tmp_path / "z.geojson").write_text(json.dumps(feats))
    kml = """<?xml version="1.0" encoding="UTF-8"?>
<kml xmlns="http://www.opengis.net/kml/2.2"><Document><Placemark><name>substation</name>
<ExtendedData><Data name="kind"><value>keep-out</value></Data><Data name="margin_m"><value>12</value></Data></ExtendedData>
<Polygon><outerBoundaryIs><LinearRing><coordinates>149.1652,-35.3603,0 149.1660,-35.3603,0 149.1660,-35.3597,0 149.1652,-35.3603,0
</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark></Document></kml>"""
    (tmp_path / "z.kml").write_text(kml)
    got = []
    for name in ("z.geojson", "z.kml"):
        d = _data(zones=name)
        scen = _scen(d, tmp_path)
        (z,) = scen.airspace.zones
        got.append(z)
        assert (z.name, z.kind, z.margin_m) == ("substation", "keep-out", 12.0)
        assert z.polygon == ((-35.3603, 149.1652), (-35.3603, 149.1660), (-35.3597, 149.1660))  # [lon, lat] read as such
    assert got[0].polygon == got[1].polygon


def test_a_zones_file_is_part_of_the_scenario_hash(tmp_path):
    text = FIELD_ZONES.read_text()
    head, rest = text.split("[[zones]]", 1)
    nodes = "[[nodes]]" + rest.split("[[nodes]]", 1)[1]
    head = head.replace('name = "field-zones"', 'name = "field-zones"\nzones = "z.geojson"', 1)  # before any [table]
    (tmp_path / "s.toml").write_text(head + nodes)
    z = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {"name": "a"}, "geometry": {"type": "Polygon", "coordinates": [[[149.1652, -35.3603], [149.1660, -35.3603], [149.1660, -35.3597]]]}}
        ],
    }  # fmt: skip
    (tmp_path / "z.geojson").write_text(json.dumps(z))
    h1 = load_scenario(tmp_path / "s.toml").source_hash
    z["features"][0]["geometry"]["coordinates"][0][2] = [149.1661, -35.3597]
    (tmp_path / "z.geojson").write_text(json.dumps(z))
    scen = load_scenario(tmp_path / "s.toml")
    assert scen.source_hash != h1
    assert any(p.endswith("z.geojson") for p, _ in scen.source_files)


def test_validate_refuses_a_bad_zone_without_a_traceback(tmp_path, capsys):
    from uavplan.cli import main

    text = FIELD_ZONES.read_text().replace("radius_m = 30 }", "radius_m = -30 }")
    (tmp_path / "bad.toml").write_text(text)
    rc = main(["validate", str(tmp_path / "bad.toml")])
    err = capsys.readouterr().err
    assert rc != 0
    assert "bad.toml: [[zones]] #2 ('mast'): circle.radius_m must be > 0, got -30" in err
    assert "Traceback" not in err


# --------------------------------------------------------------------------- routing


def test_the_shortest_way_round_a_square():
    """A 100 m square (margin 10 m, corners 0.5 m beyond): from 200 m west to 200 m east of its centre the leg
    passes two corners of the grown square, the length the geometry gives."""
    from uavplan.model.airspace import Airspace, Zone
    from uavplan.model.geo import LocalPlane

    plane = LocalPlane(-35.0, 149.0)
    sq = [(-50, -50), (50, -50), (50, 50), (-50, 50)]
    lat, lon = plane.to_geo(np.array([p[0] for p in sq], float), np.array([p[1] for p in sq], float))
    zone = Zone(name="sq", kind="keep-out", margin_m=10.0, polygon=tuple(zip(lat.tolist(), lon.tolist())))
    geom = AirspaceGeometry(Airspace(zones=(zone,)), plane)
    pts = np.array([[-200.0, 0.0], [200.0, 0.0], [-200.0, 300.0]])
    legs = route_legs(geom, pts)
    h = 60.5  # half side + margin + corner clearance
    want = 2 * math.hypot(200 - h, h) + 2 * h
    assert legs.length[0, 1] == pytest.approx(want, abs=0.05)
    assert legs.length[1, 0] == pytest.approx(want, abs=0.05)
    assert len(legs.corner_path(0, 1)) == 2
    assert legs.length[0, 2] == pytest.approx(300.0) and not legs.detour[0, 2]  # a clear leg stays straight


def _exported_segments(mission):
    """The straight segments (local metres) a mission flies between its positional items, take-off to landing."""
    pts = [(it.x_lat, it.y_lon) for it in mission.items if it.command in POSITIONAL_COMMANDS]
    return pts


def test_every_exported_segment_keeps_its_margin(tmp_path):
    """The geometric check of the issue: every straight segment of every exported mission stays at least the margin
    (less 1 m) outside every keep-out zone as drawn and the margin (less 1 m) inside the keep-in area."""
    for seed in range(4):
        scen = load_scenario(FIELD_ZONES)
        plan = _plan(scen, seed=seed)
        files, mans = prepare_export(plan, scen, "ardupilot", swap="continuous", cycles=2)
        out = tmp_path / f"s{seed}"
        write_export(out, files, mans)
        (m,) = load_export(out, "ardupilot")
        geom = scen.airspace_geometry()
        pts = _exported_segments(m)
        xy = np.array([scen.plane.to_local(a, b) for a, b in pts])
        assert len(xy) > 10
        for p, q in zip(xy[:-1], xy[1:]):
            for zone, d in geom.clearance_m(p, q):
                assert d >= zone.margin_m - 1.0, (seed, zone.name, p, q, d)


def test_random_zones_every_leg_is_clear_and_no_longer_than_needed():
    """300 random legs among 40 points and 12 random polygons: each leg's corner path is clear, keeps the margin,
    adds up to its length, and is never shorter than the straight line."""
    from uavplan.model.airspace import Airspace, Zone
    from uavplan.model.geo import LocalPlane
    import shapely

    rng = np.random.default_rng(7)
    plane = LocalPlane(-35.36, 149.16)
    zones, polys = [], []
    while len(zones) < 12:
        c = rng.uniform(-1500, 1500, 2)
        k = int(rng.integers(5, 12))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = rng.uniform(40, 160) * rng.uniform(0.5, 1.0, k)
        xy = np.column_stack([c[0] + rad * np.cos(ang), c[1] + rad * np.sin(ang)])
        p = shapely.Polygon(xy)
        if not p.is_valid or any(p.buffer(40).intersects(q) for q in polys):
            continue
        polys.append(p)
        lat, lon = plane.to_geo(xy[:, 0], xy[:, 1])
        zones.append(Zone(name=f"z{len(zones)}", kind="keep-out", margin_m=12.0, polygon=tuple(zip(lat.tolist(), lon.tolist()))))
    geom = AirspaceGeometry(Airspace(zones=tuple(zones)), plane)
    pts = []
    while len(pts) < 40:
        q = rng.uniform(-1700, 1700, 2)
        if geom.points_free(q[None])[0]:
            pts.append(q)
    pts = np.array(pts)
    legs = route_legs(geom, pts)
    assert legs.detour.sum() > 100  # the zones are in the way of many legs
    for i, j in zip(*np.nonzero(legs.detour)):
        path = np.vstack([pts[i], legs.corner_path(i, j), pts[j]])
        seg = np.hypot(*np.diff(path, axis=0).T)
        assert seg.sum() == pytest.approx(legs.length[i, j], rel=1e-9)
        assert legs.length[i, j] >= math.dist(pts[i], pts[j]) - 1e-9
        assert not geom.blocked(path[:-1], path[1:]).any()
        for p, q in zip(path[:-1], path[1:]):
            assert min(d for _, d in geom.clearance_m(p, q)) >= 12.0 - 1.0


# --------------------------------------------------------------------------- timing and missions


def _walled(timing: str, wind=None):
    d = _data()
    d["fleet"]["timing"] = timing
    if wind:
        d["fleet"]["wind_mps"], d["fleet"]["wind_from_deg"] = wind
    # A keep-out wall between node 6 and the base, and one south-east of the base, so that legs out and home turn too.
    d["zones"].append({"name": "wall", "polygon_xy": [[-120, -60], [-20, -60], [-20, -40], [-120, -40]], "margin_m": 8})
    d["zones"].append({"name": "shed", "polygon_xy": [[60, 10], [120, 10], [120, 40], [60, 40]], "margin_m": 8})
    return _scen(d)


@pytest.mark.parametrize("timing", ["copter", "px4", "paper"])
@pytest.mark.parametrize("wind", [None, (4.0, 250.0), (4.0, "any")])
def test_the_plan_times_each_leg_as_its_corners_flown_as_waypoints(timing, wind):
    """The planner's arrival at every site and its landing equal the same model timing the loop with every corner
    an ordinary waypoint (straight legs between them): lengths, turns at corners and sites, the take-off to the
    first corner and the landing from the last one, and in a wind each segment at its own ground speed."""
    scen = _walled(timing, wind)
    loop = build_loops(_plan(scen), scen)[0]
    corners_xy = scen.legs_for(list(loop.route), 1)
    rows = [0, *range(1, len(loop.route) + 1), 0]
    pos = [scen.pad_xy(1)]
    site_rows = []
    for k in range(len(loop.route) + 1):
        pos += [tuple(c) for c in corners_xy.corner_path(rows[k], rows[k + 1])]
        if k < len(loop.route):
            n = scen.node(loop.route[k])
            pos.append((n.x_m, n.y_m))
            site_rows.append(len(pos) - 1)
    assert len(pos) > len(loop.route) + 3  # corners on the way out, between sites and home
    bound = scen.timing.bind(np.asarray(pos), scen.fleet.speed_mps, scen.fleet.cruise_altitude_m(1), wind=scen.fleet.wind)
    dt = bound.step_times(np.asarray([[0, *range(1, len(pos)), 0]]))[0]
    t = np.concatenate([[0.0], np.cumsum(dt)])
    assert t[site_rows] == pytest.approx(list(loop.arrivals_s), abs=1e-6)
    assert t[-1] == pytest.approx(loop.flight_time_s, abs=1e-6)


@pytest.mark.parametrize("timing", ["copter", "px4", "paper"])
def test_the_plan_times_the_path_the_mission_flies(tmp_path, timing):
    """Every site's arrival and the landing, as the planner times the loop, equal the mission's own timeline (the
    timing model over the exported items, corners included: what the flying mock flies and the watch expects)."""
    scen = _walled(timing)
    plan = _plan(scen)
    fw = "px4" if timing == "px4" else "ardupilot"
    files, mans = prepare_export(plan, scen, fw, swap="continuous", cycles=2)
    write_export(tmp_path, files, mans)
    (m,) = load_export(tmp_path, fw)
    loop = build_loops(plan, scen)[0]
    corners = scen.route_corners(list(loop.route), 1)
    assert sum(map(len, corners)) >= 2
    tl = mission_timeline(m.wire_items(), fw, scen.timing, m.home)
    off = nominal_offsets(tl)
    wp = watch_plan(plan, scen, [m], swap="continuous", cycles=2)
    seqs = sorted(wp.vehicles[1].seq_site)
    assert len(seqs) == 2 * len(loop.route)  # two cycles of sites; the corners are not among them
    got = np.array([off[s] for s in seqs[: len(loop.route)]])
    land = next(r.seq for r in tl if r.kind == "land")
    # From the first site on, to the millisecond (positions travel as degE7, ~1 cm). The first arrival itself too,
    # except on PX4: the timeline times its first take-off as a TAKEOFF item and the leg after it, the planner as
    # the after-swap climb-and-fly it times every cycle with; they differ when the first waypoint (here the first
    # corner) is closer than the take-off's climb.
    assert got - got[0] == pytest.approx(np.asarray(loop.arrivals_s) - loop.arrivals_s[0], abs=0.01)
    assert off[land] - got[0] == pytest.approx(loop.flight_time_s - loop.arrivals_s[0], abs=0.01)
    if timing != "px4":
        assert got[0] == pytest.approx(loop.arrivals_s[0], abs=0.01)


def test_corners_are_passing_waypoints_never_visits_nor_steps(tmp_path):
    scen = load_scenario(FIELD_ZONES)
    plan = _plan(scen)
    uav = plan.uav(1)
    corners = scen.route_corners(list(uav.route), 1)
    n_corners = sum(map(len, corners))
    assert n_corners >= 2
    assert uav.steps == len(uav.route) + 2  # K counts the sites only
    files, mans = prepare_export(plan, scen, "px4", swap="sortie")
    write_export(tmp_path, files, mans)
    (m,) = load_export(tmp_path, "px4")
    wps = [it for it in m.items if it.command == mavlink.MAV_CMD_NAV_WAYPOINT]
    assert len(wps) == len(uav.route) + n_corners
    wire = m.wire_items()
    ss = seq_sites(wire, list(uav.route), "UAV 1", corners=[len(c) for c in corners])
    assert list(ss.values()) == list(uav.route)
    passing = [it for it in wps if it.seq not in ss]
    assert all(it.param1 == 0 for it in passing)  # no hold at a corner
    flat = [c for leg in corners for c in leg]
    got = np.array([(it.x_lat, it.y_lon) for it in passing])
    assert got == pytest.approx(np.array(flat), abs=1e-7)  # degE7


def test_a_mission_that_does_not_turn_at_the_plans_corners_is_refused_by_the_watch(tmp_path):
    from dataclasses import replace

    from uavplan.errors import MissionError

    scen = load_scenario(FIELD_ZONES)
    plan = _plan(scen)
    files, mans = prepare_export(plan, scen, "ardupilot", swap="sortie")
    write_export(tmp_path, files, mans)
    (m,) = load_export(tmp_path, "ardupilot")
    ss = seq_sites(
        m.wire_items(), list(plan.uav(1).route), "UAV 1", corners=[len(c) for c in scen.route_corners(list(plan.uav(1).route), 1)]
    )
    corner = next(it for it in m.items if it.command == mavlink.MAV_CMD_NAV_WAYPOINT and it.seq + 1 not in ss)
    moved = replace(corner, x_lat=corner.x_lat + 0.0002)
    bad = replace(m, items=tuple(moved if it is corner else it for it in m.items))
    with pytest.raises(MissionError, match="from the zone corner the plan's legs turn at"):
        watch_plan(plan, scen, [bad])
    stripped = replace(m, items=tuple(it for it in m.items if it is not corner))
    with pytest.raises(MissionError, match="passing corners"):
        watch_plan(plan, scen, [stripped])


def test_plan_says_how_its_legs_meet_the_zones(tmp_path, capsys):
    from uavplan.cli import main

    rc = main(["plan", str(FIELD_ZONES), "-o", str(tmp_path / "out"), "--workers", "1"])
    out = capsys.readouterr().out
    assert rc == 0
    line = next(ln for ln in out.splitlines() if ln.startswith("airspace: "))
    scen = load_scenario(FIELD_ZONES)
    from uavplan.planning.plan import load_plan

    plan, _ = load_plan(tmp_path / "out" / "plan.json")
    d = scen.route_detours(plan.uav(1).route, 1)
    assert d["around"] >= 1 and d["extra_m"] > 0
    assert f"{d['around']:.0f} of {d['legs']:.0f} legs fly around a zone through {d['corners']:.0f} corner(s)" in line
    assert line.startswith("airspace: 2 keep-out zone(s), a keep-in area; ")


def test_the_crossing_check_sees_the_path_flown_through_the_corners():
    """uavplan.analysis.safety checks two UAVs' legs for crossings at one altitude: around zones a leg is its
    polyline through the corners, not the straight line the zone is in the way of."""
    from uavplan.analysis.safety import _route_points, segment_crossings

    scen = load_scenario(FIELD_ZONES)
    plan = _plan(scen)
    u = plan.uav(1)
    pts, names = _route_points(u, scen)
    corners = scen.legs_for(list(u.route), 1)
    rows = [0, *range(1, len(u.route) + 1), 0]
    want = [scen.positions_xy(list(u.route), uav_id=1)[0]]
    for k in range(len(rows) - 1):
        want += list(corners.corner_path(rows[k], rows[k + 1]))
        want.append(scen.positions_xy(list(u.route), uav_id=1)[rows[k + 1]])
    assert pts == pytest.approx(np.asarray(want))
    assert sum("zone corner" in n for n in names) == sum(map(len, scen.route_corners(list(u.route), 1)))
    # A short probe through a corner crosses the flown polyline and not the straight legs the check used to see.
    k = next(k for k in range(len(rows) - 1) if len(corners.corner_path(rows[k], rows[k + 1])))
    c = corners.corner_path(rows[k], rows[k + 1])[0]
    probe = np.array([[c[0] - 2.0, c[1] - 2.0], [c[0] + 2.0, c[1] + 2.0]])
    straight = np.vstack([scen.positions_xy(list(u.route), uav_id=1), scen.positions_xy(list(u.route), uav_id=1)[:1]])
    assert segment_crossings(pts, probe).any()
    assert not segment_crossings(straight, probe).any()


def test_validate_summarises_the_airspace(capsys):
    from uavplan.cli import main

    assert main(["validate", str(FIELD_ZONES)]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.strip().startswith("airspace"))
    assert "2 keep-out zone(s), keep-in 'club field', margin 15 m, 1 rally point(s)" in line
    assert main(["validate", str(FIELD_ZONES), "--json"]) == 0
    a = json.loads(capsys.readouterr().out)["airspace"]
    assert a["keep_out"] == ["substation", "mast"] and a["legs_around_zones"]["around"] > 0
