"""The airspace in the ground-station files (issue 25): the .plan's geoFence and rallyPoints, the ArduPilot
fence.waypoints / rally.waypoints, the manifest's record of them, and stale fence files.

The bundled field-zones.toml has a keep-out polygon (substation), a keep-out circle (mast), a keep-in polygon
(club field) and one rally point."""

from __future__ import annotations

import json

import pytest

from uavplan.errors import MissionError
from uavplan.missions.fence import fence_items, rally_items
from uavplan.missions.formats import export_plan, load_export, read_manifest, stale_files
from uavplan.missions.formats.fence_files import dumps_items, loads_items, read_items
from uavplan.missions.formats.qgc_plan import dumps_plan, loads_plan, loads_plan_airspace, read_plan_airspace
from uavplan.missions.items import build_mission, degE7, mavlink, same_items

from tests.helpers import GOLDEN, field_zones_plan


@pytest.fixture(scope="module")
def zones():
    return field_zones_plan()


CIRCLES = (mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION)


def _polygons_then_circles(items):
    """``items`` as a .plan keeps them: every polygon vertex in order, then the circles, renumbered from 0."""
    from dataclasses import replace

    order = [it for it in items if it.command not in CIRCLES] + [it for it in items if it.command in CIRCLES]
    return [replace(it, seq=k) for k, it in enumerate(order)]


# --------------------------------------------------------------------------- .plan


def test_plan_geofence_and_rally_layout_for_field_zones(zones):
    """Each UAV's .plan carries the zones as QGC 4.x saves them: polygons with inclusion (keep-in) or exclusion
    (keep-out) and their corners, the circle with centre and radius, the rally point with its altitude."""
    plan, scen = zones
    d = json.loads(dumps_plan(build_mission(plan, scen, 1, "ardupilot"), airspace=scen.airspace))
    sub, mast, field = scen.airspace.zones
    gf = d["geoFence"]
    assert set(gf) == {"circles", "polygons", "version"} and gf["version"] == 2
    assert gf["polygons"] == [
        {"inclusion": False, "polygon": [[degE7(a), degE7(b)] for a, b in sub.polygon], "version": 1},
        {"inclusion": True, "polygon": [[degE7(a), degE7(b)] for a, b in field.polygon], "version": 1},
    ]
    lat, lon, r = mast.circle
    assert gf["circles"] == [{"circle": {"center": [lat, lon], "radius": r}, "inclusion": False, "version": 1}]
    rp = scen.airspace.rally[0]
    assert d["rallyPoints"] == {"points": [[rp.lat, rp.lon, rp.alt_m]], "version": 2}
    # the mission itself is unchanged by the fence
    m = loads_plan(json.dumps(d))
    assert same_items(m.items, build_mission(plan, scen, 1, "ardupilot").items)


def test_plan_fence_reads_back_as_the_fence_items(zones, tmp_path):
    """The exported .plan's geoFence and rallyPoints read back into the items `upload` sends (polygons and circles
    come in two lists in a .plan: polygons first, then circles)."""
    plan, scen = zones
    export_plan(plan, scen, tmp_path, "px4", formats="plan")
    fence, rally = read_plan_airspace(tmp_path / "uav1-px4.plan")
    assert same_items(fence, _polygons_then_circles(fence_items(scen.airspace)))
    assert [(it.command, it.x_lat, it.y_lon, it.z_m, it.mission_type) for it in rally] == [
        (it.command, it.x_lat, it.y_lon, it.z_m, it.mission_type) for it in rally_items(scen.airspace)
    ]


def test_plan_without_zones_is_unchanged(tiny_plan_and_scenario, tmp_path):
    """A scenario without zones writes the empty geoFence and rallyPoints: the export's .plan is the golden copy
    made before the airspace existed, byte for byte."""
    plan, scen = tiny_plan_and_scenario
    assert scen.airspace is None
    export_plan(plan, scen, tmp_path, "px4", formats="plan")
    text = (tmp_path / "uav1-px4.plan").read_text()
    assert text == (GOLDEN / "tiny-sortie" / "uav1-px4.plan").read_text()
    d = json.loads(text)
    assert d["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert d["rallyPoints"] == {"points": [], "version": 2}
    assert loads_plan_airspace(text) == ([], [])


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda d: d["geoFence"].update(version=1), "geoFence version 1 is not supported"),
        (lambda d: d["geoFence"]["polygons"][0].update(polygon=[[1.0, 2.0], [1.0, 3.0]]), r"polygons\[0\]: polygon must"),
        (lambda d: d["geoFence"]["polygons"][0].pop("inclusion"), r"polygons\[0\]: inclusion must be true or false"),
        (lambda d: d["geoFence"]["circles"][0]["circle"].update(radius=0), "radius must be a number of metres > 0"),
        (lambda d: d["geoFence"]["circles"][0]["circle"].update(center=[95.0, 1.0]), r"center: latitude in -90..90"),
        (lambda d: d["rallyPoints"]["points"][0].pop(), r"rallyPoints.points\[0\]: expected \[lat, lon, alt\]"),
    ],
)
def test_plan_fence_reader_names_the_bad_key(zones, edit, match):
    """A malformed geoFence or rallyPoints is refused with the file and the key, not half read."""
    plan, scen = zones
    d = json.loads(dumps_plan(build_mission(plan, scen, 1, "px4"), airspace=scen.airspace))
    edit(d)
    with pytest.raises(MissionError, match=match) as exc:
        loads_plan_airspace(json.dumps(d), source="x.plan")
    assert str(exc.value).startswith("x.plan: ")


# --------------------------------------------------------------------------- ArduPilot fence and rally files


def test_ardupilot_export_writes_one_fence_and_one_rally_file(zones, tmp_path):
    """An ArduPilot export writes fence.waypoints and rally.waypoints once for the folder, names them in the
    manifest, and they read back into exactly the items of fence_items / rally_items."""
    plan, scen = zones
    written = [p.name for p in export_plan(plan, scen, tmp_path, "both")]
    assert written.count("fence.waypoints") == 1 and written.count("rally.waypoints") == 1
    assert written.index("fence.waypoints") < written.index("missions-ardupilot.json")  # manifest last
    ap, px4 = read_manifest(tmp_path, "ardupilot"), read_manifest(tmp_path, "px4")
    assert ap["airspace"] == {
        "zones": 3,
        "rally_points": 1,
        "fence_items": len(fence_items(scen.airspace)),
        "files": {"fence": "fence.waypoints", "rally": "rally.waypoints"},
    }
    assert px4["airspace"]["files"] == {}  # PX4 takes the fence from the .plan
    assert same_items(read_items(tmp_path / "fence.waypoints", "fence"), fence_items(scen.airspace))
    assert same_items(read_items(tmp_path / "rally.waypoints", "rally"), rally_items(scen.airspace))


def test_fence_file_layout_is_what_mavproxy_and_mission_planner_load(zones, tmp_path):
    """QGC WPL 110, no home line, numbered from 1 (Mission Planner adds its own home), frames and commands of
    the fence protocol; pymavlink's fence and rally loaders (what MAVProxy's `fence load` / `rally load` use)
    read the same items."""
    from uavplan.link._mav import mavutil  # MAVLink 2, which the loaders require

    from pymavlink import mavwp

    plan, scen = zones
    export_plan(plan, scen, tmp_path, "ardupilot", formats="waypoints")
    lines = (tmp_path / "fence.waypoints").read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    rows = [ln.split("\t") for ln in lines[1:]]
    sub, mast, field = scen.airspace.zones
    n_sub, n_field = len(sub.polygon), len(field.polygon)
    assert [r[0] for r in rows] == [str(k) for k in range(1, n_sub + n_field + 2)]
    assert {r[2] for r in rows} == {str(mavlink.MAV_FRAME_GLOBAL)}
    exclusion, circle, inclusion = (
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    )
    # Polygons first, circles after them (PX4 1.16 drops areas when a polygon follows a circle: recorded, docs/LINK.md)
    assert [int(r[3]) for r in rows] == [exclusion] * n_sub + [inclusion] * n_field + [circle]
    assert float(rows[-1][4]) == mast.circle[2] and {float(r[4]) for r in rows[:n_sub]} == {n_sub}
    for kind, loader, want in (
        ("fence", mavwp.MissionItemProtocol_Fence(), fence_items(scen.airspace)),
        ("rally", mavwp.MissionItemProtocol_Rally(), rally_items(scen.airspace)),
    ):
        assert mavutil.mavlink20()
        loader.load(str(tmp_path / f"{kind}.waypoints"))
        got = [loader.item(k) for k in range(loader.count())]
        assert [(w.seq, w.command, w.frame, w.param1, w.x, w.y, w.z, w.mission_type) for w in got] == [
            (it.seq, it.command, it.frame, it.param1, it.x_lat, it.y_lon, it.z_m, it.mission_type) for it in want
        ]


def test_fence_reader_takes_mavproxy_saves_and_refuses_mission_files(zones):
    """A file numbered from 0 (as MAVProxy saves) or with a home line reads to the same items; a mission's
    commands are refused, naming the line."""
    _, scen = zones
    items = fence_items(scen.airspace)
    text = dumps_items(items)
    lines = text.splitlines()
    from0 = "\n".join([lines[0]] + ["\t".join([str(k)] + ln.split("\t")[1:]) for k, ln in enumerate(lines[1:])])
    with_home = "\n".join([lines[0], "0\t1\t0\t16\t0\t0\t0\t0\t-35.36\t149.16\t584\t1"] + lines[1:])
    for t in (text, from0, with_home):
        assert same_items(loads_items(t, "fence"), items)
    with pytest.raises(MissionError, match=r"f.waypoints: line 3: command 16 is not a MAV_CMD_NAV_FENCE_\* command"):
        loads_items(lines[0] + "\n" + lines[1] + "\n2\t0\t3\t16\t0\t0\t0\t0\t-35.36\t149.16\t30\t1\n", "fence", "f.waypoints")
    with pytest.raises(MissionError, match="is not MAV_CMD_NAV_RALLY_POINT"):
        loads_items(text, "rally")


def test_fence_file_is_not_taken_for_a_mission(zones, tmp_path):
    """`upload fence.waypoints` would fly the fence as a mission: the loader refuses it and says what to give."""
    plan, scen = zones
    export_plan(plan, scen, tmp_path, "ardupilot", formats="waypoints")
    with pytest.raises(MissionError, match="is an export's fence file, not a mission"):
        load_export(tmp_path / "fence.waypoints", firmware="ardupilot")


# --------------------------------------------------------------------------- no zones: no fence files, stale ones go


def test_export_without_zones_writes_no_fence_files_and_removes_stale_ones(zones, tiny_plan_and_scenario, tmp_path):
    """An ArduPilot export of a plan without zones writes no fence or rally file and no manifest airspace; the
    fence and rally files of an earlier plan count as stale. A PX4-only export leaves them to ArduPilot's."""
    from uavplan.missions.formats import remove_stale

    zplan, zscen = zones
    export_plan(zplan, zscen, tmp_path, "ardupilot")
    assert (tmp_path / "fence.waypoints").is_file() and (tmp_path / "rally.waypoints").is_file()
    plan, scen = tiny_plan_and_scenario
    px4 = export_plan(plan, scen, tmp_path, "px4")
    assert stale_files(tmp_path, px4, firmwares=["px4"]) == []  # not PX4's to remove
    written = export_plan(plan, scen, tmp_path, "ardupilot")
    assert not {"fence.waypoints", "rally.waypoints"} & {p.name for p in written}
    assert "airspace" not in read_manifest(tmp_path, "ardupilot")
    gone = remove_stale(tmp_path, written + px4, firmwares=["ardupilot"])
    assert sorted(p.name for p in gone) == ["fence.waypoints", "rally.waypoints"]
    assert not (tmp_path / "fence.waypoints").exists() and not (tmp_path / "rally.waypoints").exists()


def test_cli_export_removes_an_old_fence_file(zones, tiny_plan_and_scenario, tmp_path, capsys):
    """`uavplan export` of a plan without zones into a folder holding an older fence file removes it and says so."""
    from uavplan.cli import main
    from uavplan.planning.plan import save_plan

    plan, scen = tiny_plan_and_scenario
    (tmp_path / "fence.waypoints").write_text("QGC WPL 110\n")
    save_plan(plan, tmp_path / "plan.json")
    assert main(["export", str(tmp_path / "plan.json"), "--firmware", "ardupilot", "-o", str(tmp_path)]) == 0
    assert not (tmp_path / "fence.waypoints").exists()
    assert "fence.waypoints" in capsys.readouterr().err


def test_rally_points_without_zones(tmp_path):
    """Rally points alone: the .plan's rallyPoints and rally.waypoints carry them, no fence file, an empty
    geoFence; the maps show the point and the report says there are no zones."""
    import tomllib

    from uavplan.analysis.report import report_data, report_markdown
    from uavplan.model.scenario import scenario_from_dict
    from uavplan.planning.plan import build_plan

    from tests.helpers import FIELD_ZONES

    data = tomllib.loads(FIELD_ZONES.read_text())
    del data["zones"], data["airspace"]
    scen = scenario_from_dict(data)
    assert not scen.has_zones and len(scen.airspace.rally) == 1
    plan = build_plan(scen, [((1, 2, 3, 4, 5, 6), (1, 2, 3, 4, 5, 6, 1))], seed=0, algorithm="manual")
    names = {p.name for p in export_plan(plan, scen, tmp_path, "ardupilot")}
    assert "rally.waypoints" in names and "fence.waypoints" not in names
    assert read_manifest(tmp_path, "ardupilot")["airspace"]["files"] == {"rally": "rally.waypoints"}
    fence, rally = read_plan_airspace(tmp_path / "uav1-ardupilot.plan")
    assert fence == [] and len(rally) == 1
    geo = json.loads((tmp_path / "fleet.geojson").read_text())
    assert [f["properties"]["kind"] for f in geo["features"]].count("rally") == 1
    row = next(ln for ln in report_markdown(report_data(plan, scen)).splitlines() if ln.startswith("| airspace |"))
    assert row == "| airspace | no zones, 1 rally point |"


def test_fuzz_plan_fence_and_manifest_airspace(zones, tmp_path):
    """Damaged .plan fences and manifest airspace records are one MissionError naming the file, never a crash."""
    import random

    from tests.test_fuzz_files import _mutate

    plan, scen = zones
    export_plan(plan, scen, tmp_path, "ardupilot")
    docs = {
        "uav1-ardupilot.plan": json.loads((tmp_path / "uav1-ardupilot.plan").read_text()),
        "missions-ardupilot.json": json.loads((tmp_path / "missions-ardupilot.json").read_text()),
    }
    # the edits aim at the airspace: the .plan keeps only what its reader reads, the manifest's airspace is edited alone
    docs["uav1-ardupilot.plan"] = {k: docs["uav1-ardupilot.plan"][k] for k in ("fileType", "geoFence", "rallyPoints")}
    man = docs["missions-ardupilot.json"]
    rng = random.Random(25)
    for run in range(120):
        name = "uav1-ardupilot.plan" if run % 2 else "missions-ardupilot.json"
        bad = tmp_path / "bad" / name
        bad.parent.mkdir(exist_ok=True)
        if name.endswith(".plan"):
            raw = _mutate(docs[name], rng)
        else:
            raw = _mutate({"airspace": man["airspace"]}, rng)
            try:
                raw = json.dumps({**man, **json.loads(raw)}).encode()
            except (ValueError, TypeError):
                pass  # damaged bytes: written as they are
        bad.write_bytes(raw)
        try:
            read_plan_airspace(bad) if name.endswith(".plan") else read_manifest(bad.parent, "ardupilot")
        except MissionError as exc:
            assert str(bad) in str(exc)
