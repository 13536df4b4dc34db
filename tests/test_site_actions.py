"""Site actions (issue 26): dwell, photo or video, gimbal and heading, in the scenario, the model, the missions,
the exports, the watch and the flying mock."""

from __future__ import annotations

import copy
import json
import math
import warnings

import numpy as np
import pytest

from uavplan.errors import ScenarioError
from uavplan.link._mav import mavlink
from uavplan.model.scenario import scenario_from_dict

BASE = {"lat": -35.363261, "lon": 149.165230, "alt_amsl_m": 584.0}
NODES = [
    {"id": 1, "x_m": 80.0, "y_m": 0.0, "period_s": 400},
    {"id": 2, "x_m": 80.0, "y_m": 90.0, "period_s": 400},
    {"id": 3, "x_m": 0.0, "y_m": 100.0, "period_s": 400},
]


def _data(timing: str = "copter", fleet: dict | None = None, nodes: list | None = None, **extra_tables) -> dict:
    d = {
        "name": "actions",
        "base": dict(BASE),
        "fleet": {"uavs": 1, "speed_mps": 8.0, "swap_s": 15.0, "steps": 5, "altitude_m": 20.0, "timing": timing, **(fleet or {})},
        "planner": {"seed": 0},
        "nodes": copy.deepcopy(NODES if nodes is None else nodes),
    }
    d.update(extra_tables)
    return d


def _scen(timing: str = "copter", fleet: dict | None = None, node_extra: dict | None = None, **kw):
    nodes = copy.deepcopy(NODES)
    for n in nodes:
        n.update((node_extra or {}).get(n["id"], {}))
    return scenario_from_dict(_data(timing, fleet, nodes, **kw))


ROUTE = [((1, 2, 3), (1, 2, 3))]


def _plan(scen):
    from uavplan.planning.plan import build_plan

    return build_plan(scen, ROUTE, seed=0, algorithm="manual")


# --------------------------------------------------------------------------- scenario


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        ({"dwell_s": -1.0}, "dwell_s must be a finite number of seconds >= 0, got -1"),
        ({"action": "film"}, "action must be one of 'none', 'photo', 'video', got 'film'"),
        ({"action": "photo", "photos": 0}, "photos must be a whole number >= 1, got 0"),
        ({"photos": 2}, 'photos = 2 needs action = "photo"'),
        ({"gimbal_pitch_deg": -95.0}, "gimbal_pitch_deg must be in [-90, +30] degrees"),
        ({"gimbal_pitch_deg": 31.0}, "got 31"),
        ({"heading_deg": 360.0}, "heading_deg must be in [0, 360) degrees true, got 360"),
        ({"heading_deg": -1.0}, "got -1"),
        ({"face_lat": -35.36}, "give both face_lat and face_lon"),
        ({"heading_deg": 10.0, "face_lat": -35.36, "face_lon": 149.16}, "not both"),
        ({"action": 3}, "action must be a string"),
    ],
)
def test_bad_site_values_are_refused_naming_the_site_and_the_value(extra, needle):
    with pytest.raises(ScenarioError) as exc:
        _scen(node_extra={2: extra})
    msg = str(exc.value)
    assert needle in msg
    assert "node 2" in msg


def test_bad_fleet_defaults_are_refused():
    with pytest.raises(ScenarioError, match="fleet: gimbal_pitch_deg must be in"):
        _scen(fleet={"gimbal_pitch_deg": -100.0})
    with pytest.raises(ScenarioError, match="fleet: dwell_s must be"):
        _scen(fleet={"dwell_s": -2.0})


def test_fleet_defaults_apply_and_a_site_overrides_them():
    s = _scen(fleet={"dwell_s": 10.0, "action": "photo", "photos": 3}, node_extra={3: {"dwell_s": 4.0, "action": "none"}})
    n1, n3 = s.node(1), s.node(3)
    assert (n1.dwell_s, n1.action_kind, n1.photo_count) == (10.0, "photo", 3)
    assert (n3.dwell_s, n3.action_kind, n3.photo_count) == (4.0, "none", 0)
    assert s.has_site_actions


def test_a_point_to_face_becomes_the_heading():
    s = _scen(node_extra={1: {"face_lat": BASE["lat"], "face_lon": BASE["lon"]}})  # site 1 is due east of the base
    assert s.node(1).heading_deg == pytest.approx(270.0, abs=0.01)


def test_csv_and_geojson_nodes_take_the_same_keys(tmp_path):
    (tmp_path / "n.csv").write_text(
        "id,period_s,x_m,y_m,dwell_s,action,photos,gimbal_pitch_deg,heading_deg\n1,400,80,0,10,photo,2,-90,90\n2,400,80,90,,,,,\n"
    )
    d = _data(nodes=None)
    d["nodes"] = "n.csv"
    s = scenario_from_dict(d, base_dir=tmp_path)
    n = s.node(1)
    assert (n.dwell_s, n.action, n.photos, n.gimbal_pitch_deg, n.heading_deg) == (10.0, "photo", 2, -90.0, 90.0)
    assert not s.node(2).has_actions
    (tmp_path / "n.csv").write_text("id,period_s,x_m,y_m,action\n1,400,80,0,snap\n")
    with pytest.raises(ScenarioError, match=r"line 2.*action must be one of"):
        scenario_from_dict(d, base_dir=tmp_path)
    feats = [
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [149.1661, -35.3632]},
            "properties": {"id": 1, "period_s": 400, "dwell_s": 5, "action": "video", "gimbal_pitch_deg": -45},
        }
    ]
    (tmp_path / "n.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    d["nodes"] = "n.geojson"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # none of these properties is "ignored"
        s = scenario_from_dict(d, base_dir=tmp_path)
    n = s.node(1)
    assert (n.dwell_s, n.action, n.gimbal_pitch_deg) == (5.0, "video", -45.0)


# --------------------------------------------------------------------------- model


@pytest.mark.parametrize("timing", ["copter", "px4", "paper"])
def test_a_10_s_dwell_adds_10_s_and_the_stop_overheads_to_that_sites_departure(timing):
    from uavplan.model.evaluate import RouteProblem

    plain = RouteProblem.from_scenario(_scen(timing))
    held = RouteProblem.from_scenario(_scen(timing, node_extra={2: {"dwell_s": 10.0}}))
    path = np.asarray([[0, 1, 2, 3, 0]])
    a, b = plain.timing.step_times(path)[0], held.timing.step_times(path)[0]
    if timing == "paper":
        assert b - a == pytest.approx([0.0, 0.0, 10.0, 0.0])
        return
    bt = held.timing
    # the legs into and out of site 2 have a stop there instead of the turn: a_ss/2 each
    turn = plain.timing.half_turn_s(np.array([1]), np.array([2]), np.array([3]))[0]
    f = bt.model.turn_split
    assert b[0] == pytest.approx(a[0])
    assert b[1] - a[1] == pytest.approx(bt.half_stop_s - 2 * f * turn)
    # and the model's settle after a hold (PX4: 0.5 s measured; ArduCopter: none)
    assert b[2] - a[2] == pytest.approx(10.0 + bt.model.hold_settle_s + bt.half_stop_s - 2 * (1 - f) * turn)
    assert bt.model.hold_settle_s == (0.5 if timing == "px4" else 0.0)
    assert b[3] == pytest.approx(a[3])


def test_a_heading_adds_the_yaw_under_copter_only():
    c = _scen("copter", node_extra={2: {"dwell_s": 10.0, "heading_deg": 90.0}})
    p = _scen("px4", node_extra={2: {"dwell_s": 10.0, "heading_deg": 90.0}})
    assert c.site_hold_s(c.node(2)) == 14.5
    assert p.site_hold_s(p.node(2)) == 10.0


def test_scalar_and_vectorised_evaluators_agree_with_dwell():
    from uavplan.model.evaluate import RouteProblem, evaluate_path, evaluate_population

    s = _scen(node_extra={1: {"dwell_s": 7.0, "action": "photo"}, 3: {"dwell_s": 3.0, "heading_deg": 45.0}})
    pr = RouteProblem.from_scenario(s)
    paths = np.asarray([[0, 1, 2, 3, 0], [0, 3, 2, 1, 0], [0, 2, 1, 3, 0]], dtype=np.int64)
    vec = evaluate_population(pr, paths)
    for k, p in enumerate(paths):
        one = evaluate_path(pr, p)
        assert float(vec.flight_time_s[k]) == pytest.approx(one.flight_time_s, rel=1e-12)
        assert vec.max_revisit_s[k] == pytest.approx(one.max_revisit_s, rel=1e-12)
        assert float(vec.difficulty[k]) == pytest.approx(one.difficulty, rel=1e-12)


def test_simulate_and_the_plan_agree_with_dwell():
    from uavplan.analysis.simulate import build_loops

    s = _scen(node_extra={2: {"dwell_s": 10.0, "action": "photo"}})
    plan = _plan(s)
    loop = build_loops(plan, s)[0]
    assert loop.flight_time_s == pytest.approx(plan.uavs[0].flight_time_s)
    plain = build_loops(_plan(_scen()), _scen())[0]
    assert loop.arrivals_s[1] > plain.arrivals_s[1]  # the stop on arrival at 2
    assert loop.arrivals_s[2] - plain.arrivals_s[2] > 10.0  # and its dwell delays the next arrival


def test_without_the_keys_the_model_binds_as_before():
    s = _scen()
    assert not s.has_site_actions and s.dwell_rows() is None


# --------------------------------------------------------------------------- mission items


def _cmds(items):
    return [it.command for it in items]


C = mavlink


def test_items_for_both_firmwares():
    from uavplan.missions.items import build_mission

    s = _scen(
        node_extra={
            1: {"dwell_s": 10.0, "action": "photo", "gimbal_pitch_deg": -90.0, "heading_deg": 90.0},
            2: {"dwell_s": 5.0, "action": "video"},
            3: {"action": "photo", "photos": 3},
        }
    )
    plan = _plan(s)
    ap = build_mission(plan, s, 1, "ardupilot").items
    assert _cmds(ap) == [
        C.MAV_CMD_DO_CHANGE_SPEED,
        C.MAV_CMD_NAV_TAKEOFF,
        C.MAV_CMD_DO_MOUNT_CONTROL,
        C.MAV_CMD_NAV_WAYPOINT,
        C.MAV_CMD_CONDITION_YAW,
        C.MAV_CMD_IMAGE_START_CAPTURE,
        C.MAV_CMD_VIDEO_START_CAPTURE,
        C.MAV_CMD_NAV_WAYPOINT,
        C.MAV_CMD_VIDEO_STOP_CAPTURE,
        C.MAV_CMD_NAV_WAYPOINT,
        C.MAV_CMD_IMAGE_START_CAPTURE,
        C.MAV_CMD_NAV_LAND,
    ]
    mount, wp1, yaw, cam = ap[2], ap[3], ap[4], ap[5]
    assert (mount.param1, mount.param2, mount.param3) == (-90.0, 0.0, 0.0)
    assert (wp1.param1, wp1.param4) == (10.0, 0.0)
    assert (yaw.param1, yaw.param2, yaw.param3, yaw.param4) == (90.0, 0.0, 0.0, 0.0)
    assert (cam.param1, cam.param2, cam.param3, cam.param4) == (0.0, 0.0, 1.0, 0.0)
    cam3 = ap[10]
    assert (cam3.param2, cam3.param3) == (1.0, 3.0)
    px = build_mission(plan, s, 1, "px4").items
    assert _cmds(px) == [
        C.MAV_CMD_DO_CHANGE_SPEED,
        C.MAV_CMD_NAV_TAKEOFF,
        C.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
        C.MAV_CMD_NAV_WAYPOINT,
        C.MAV_CMD_IMAGE_START_CAPTURE,
        C.MAV_CMD_VIDEO_START_CAPTURE,
        C.MAV_CMD_NAV_WAYPOINT,
        C.MAV_CMD_VIDEO_STOP_CAPTURE,
        C.MAV_CMD_NAV_WAYPOINT,
        C.MAV_CMD_IMAGE_START_CAPTURE,
        C.MAV_CMD_NAV_LAND,
    ]
    g = px[2]
    assert g.param1 == -90.0 and all(math.isnan(v) for v in (g.param2, g.param3, g.param4)) and g.x_lat == 0 and g.z_m == 0
    assert (px[3].param1, px[3].param4) == (10.0, 90.0)
    assert math.isnan(px[8].param4)  # a site without a heading keeps the yaw mode


def test_sites_without_actions_keep_the_single_waypoint():
    from uavplan.missions.items import build_mission

    s = _scen(node_extra={2: {"dwell_s": 10.0}})
    items = build_mission(_plan(s), s, 1, "ardupilot").items
    wps = [it for it in items if it.command == C.MAV_CMD_NAV_WAYPOINT]
    assert len(items) == 6 and [w.param1 for w in wps] == [0.0, 10.0, 0.0]


def test_ardupilot_warns_of_a_fractional_dwell():
    from uavplan.missions.items import build_mission

    s = _scen(node_extra={2: {"dwell_s": 2.5, "action": "photo"}})
    with pytest.warns(UserWarning, match="whole seconds"):
        build_mission(_plan(s), s, 1, "ardupilot")


def _action_scen(timing="copter"):
    return _scen(
        timing,
        node_extra={
            1: {"dwell_s": 10.0, "action": "photo", "gimbal_pitch_deg": -90.0, "heading_deg": 90.0},
            2: {"dwell_s": 4.0, "action": "video", "gimbal_pitch_deg": -30.0},
            3: {"dwell_s": 6.0, "action": "photo", "photos": 2},
        },
    )


@pytest.mark.parametrize("fw", ["ardupilot", "px4"])
def test_export_round_trip(tmp_path, fw):
    from uavplan.missions.formats import load_export, prepare_export, write_export
    from uavplan.missions.items import build_mission, same_items

    s = _action_scen()
    plan = _plan(s)
    m = build_mission(plan, s, 1, fw)
    for fmt in ("plan", "waypoints"):
        out = tmp_path / f"{fw}-{fmt}"
        files, mans = prepare_export(plan, s, fw, formats=fmt)
        write_export(out, files, mans)
        back = load_export(out, fw)[0]
        assert same_items(back.items, m.items), fmt


def test_geojson_and_kml_carry_the_actions():
    from uavplan.missions.formats.geo_export import dumps_kml, geojson_dict

    s = _action_scen()
    plan = _plan(s)
    feats = [f for f in geojson_dict(plan, s)["features"] if f["properties"].get("kind") == "node"]
    p1 = next(f["properties"] for f in feats if f["properties"]["id"] == 1)
    assert (p1["dwell_s"], p1["action"], p1["photos"], p1["gimbal_pitch_deg"], p1["heading_deg"]) == (
        10.0,
        "photo",
        1,
        -90.0,
        90.0,
    )
    kml = dumps_kml(plan, s)
    assert '<Data name="action"><value>video</value>' in kml.replace("\n", "").replace(" ", "").replace("Dataname", "Data name")


@pytest.mark.parametrize("fw", ["ardupilot", "px4"])
def test_upload_and_verify_pass_on_the_mock(fw):
    from uavplan.link import connect, upload_and_verify
    from uavplan.link.mock import MockAutopilot
    from uavplan.missions.items import build_mission

    s = _action_scen()
    m = build_mission(_plan(s), s, 1, fw, swap="continuous", cycles=2)
    with MockAutopilot(firmware=fw, sysid=1, home=m.home).start() as mock, connect(mock.url) as link:
        upload_and_verify(link, m, params=dict(m.params))


# --------------------------------------------------------------------------- timeline, watch, flying mock


@pytest.mark.parametrize("fw", ["ardupilot", "px4"])
def test_timeline_holds_and_reports_as_the_autopilots_do(fw):
    from uavplan.analysis.simulate import build_loops
    from uavplan.link.flying import mission_timeline, nominal_offsets, waypoint_holds
    from uavplan.missions.items import build_mission

    s = _action_scen("px4" if fw == "px4" else "copter")
    plan = _plan(s)
    m = build_mission(plan, s, 1, fw)
    wire = m.wire_items()
    tl = mission_timeline(wire, fw, s.timing, m.home, speed_mps=s.fleet.speed_mps)
    off = nominal_offsets(tl)
    holds = waypoint_holds(wire, fw, s.timing)
    wps = [r.seq for r in tl if r.kind == "waypoint" and not (fw == "ardupilot" and r.seq == 0)]
    loop = build_loops(plan, s)[0]
    # each waypoint completes at the end of its hold: the planned arrival + the hold
    assert [off[w] - holds[w] for w in wps] == pytest.approx(list(loop.arrivals_s), abs=0.02)
    land = next(r.seq for r in tl if r.kind == "land")
    assert off[land] == pytest.approx(loop.flight_time_s, abs=0.02)
    reported = [r.seq for r in tl if r.reached]
    cmd = {it.seq: it.command for it in wire}
    if fw == "px4":  # the last DO item after each waypoint (after site 1: site 2's gimbal and video start)
        assert [cmd[q] for q in reported[2:-1]] == [
            C.MAV_CMD_VIDEO_START_CAPTURE,
            C.MAV_CMD_VIDEO_STOP_CAPTURE,
            C.MAV_CMD_IMAGE_START_CAPTURE,
        ]
    else:  # the last CONDITION_YAW / DO_MOUNT_CONTROL after a waypoint, else the waypoint
        assert [cmd[q] for q in reported[2:]] == [
            C.MAV_CMD_DO_MOUNT_CONTROL,  # after site 1's items: site 2's gimbal, which ArduCopter verifies
            C.MAV_CMD_NAV_WAYPOINT,  # site 2
            C.MAV_CMD_NAV_WAYPOINT,  # site 3
        ]


def test_watch_credits_a_do_seq_report_to_the_site_at_report_minus_hold():
    from types import SimpleNamespace

    from uavplan.missions.items import build_mission
    from uavplan.ops.watch import Watch, watch_plan

    s = _action_scen("px4")
    plan = _plan(s)
    m = build_mission(plan, s, 1, "px4")
    wp_plan = watch_plan(plan, s, [m])
    w = Watch(wp_plan, {1: 1})
    wire = m.wire_items()
    wp1 = next(it.seq for it in wire if it.command == C.MAV_CMD_NAV_WAYPOINT)
    cam1 = wp1 + 1
    assert wire[cam1].command == C.MAV_CMD_IMAGE_START_CAPTURE

    def msg(mtype, **f):
        return SimpleNamespace(get_type=lambda: mtype, **f)

    hb = msg("HEARTBEAT", autopilot=C.MAV_AUTOPILOT_PX4, base_mode=217, custom_mode=(4 << 16) | (4 << 24), system_status=4)
    w.feed(1, hb, 0.0)
    w.feed(1, msg("GLOBAL_POSITION_INT", lat=0, lon=0, relative_alt=0, time_boot_ms=100_000), 0.0)
    ev = w.feed(1, msg("MISSION_ITEM_REACHED", seq=cam1), 0.0)
    visits = [e for e in ev if e["event"] == "visit"]
    assert len(visits) == 1 and visits[0]["site"] == 1 and visits[0]["seq"] == wp1
    assert visits[0]["boot_s"] == pytest.approx(100.0 - 10.0)


def test_watch_counts_one_visit_when_arducopter_reports_a_waypoint_and_then_its_heading_turn():
    """ArduCopter reports a site's waypoint at the end of its hold, and its CONDITION_YAW again after the turn to the
    heading: one visit, at the waypoint's report minus its own hold (the turn is not subtracted from it)."""
    from types import SimpleNamespace

    from uavplan.missions.items import build_mission
    from uavplan.ops.watch import Watch, watch_plan

    s = _action_scen("copter")
    plan = _plan(s)
    m = build_mission(plan, s, 1, "ardupilot")
    wp_plan = watch_plan(plan, s, [m])
    w = Watch(wp_plan, {1: 1})
    wire = m.wire_items()
    site1 = [it.seq for it in wire if it.command == C.MAV_CMD_NAV_WAYPOINT and it.seq > 0]
    wp1 = next(q for k, q in enumerate(site1) if plan.uavs[0].route[k] == 1)
    yaw = next(it.seq for it in wire if it.seq > wp1 and it.command == C.MAV_CMD_CONDITION_YAW)

    def msg(mtype, **f):
        return SimpleNamespace(get_type=lambda: mtype, **f)

    hb = msg("HEARTBEAT", autopilot=C.MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode=217, custom_mode=3, system_status=4)
    w.feed(1, hb, 0.0)
    w.feed(1, msg("GLOBAL_POSITION_INT", lat=0, lon=0, relative_alt=0, time_boot_ms=100_000), 0.0)
    ev = w.feed(1, msg("MISSION_ITEM_REACHED", seq=wp1), 0.0)
    w.feed(1, msg("GLOBAL_POSITION_INT", lat=0, lon=0, relative_alt=0, time_boot_ms=102_500), 0.0)
    ev += w.feed(1, msg("MISSION_ITEM_REACHED", seq=yaw), 0.0)
    visits = [e for e in ev if e["event"] == "visit"]
    assert len(visits) == 1 and visits[0]["site"] == 1 and visits[0]["seq"] == wp1
    assert visits[0]["boot_s"] == pytest.approx(100.0 - 10.0)


def test_flying_mock_hovers_and_sends_one_camera_feedback_per_visit():
    from uavplan.link import connect, upload_and_verify
    from uavplan.link.flying import FlyingAutopilot, wait_until
    from uavplan.missions.items import build_mission

    s = _scen(fleet={"dwell_s": 10.0, "action": "photo"})
    plan = _plan(s)
    m = build_mission(plan, s, 1, "ardupilot", swap="continuous", cycles=2)
    fm = FlyingAutopilot(firmware="ardupilot", sysid=1, home=m.home, speed=100.0, timing=s.timing, autostart=True).start()
    try:
        with connect(fm.url) as link:
            box = link.inbox(1, types=["CAMERA_FEEDBACK"])
            upload_and_verify(link, m, params=dict(m.params))
            assert wait_until(lambda: any(e[1] == "disarmed" for e in fm.events), 60.0)
            got = []
            while (fb := box.get(["CAMERA_FEEDBACK"], 1.0)) is not None:
                got.append(fb)
    finally:
        fm.stop()
    assert [g.img_idx for g in got] == list(range(1, 7))  # 3 sites x 2 cycles, one photo each
    assert [p[0] for p in fm.photo_log] == list(range(1, 7))
    # each photo at the end of a 10 s hover at its site: 10 s after the vehicle got there
    from uavplan.model.geo import distance_m

    sites = [s.node(i) for i in (1, 2, 3, 1, 2, 3)]
    for (_, t, lat, lon), n in zip(fm.photo_log, sites):
        assert distance_m(lat, lon, n.lat, n.lon) < 0.5
    reached = dict((q, t) for q, t in fm.reached_log)
    wire = m.wire_items()
    cams = [it.seq for it in wire if it.command == C.MAV_CMD_IMAGE_START_CAPTURE]
    wps = [it.seq for it in wire if it.command == C.MAV_CMD_NAV_WAYPOINT and it.seq > 0]
    assert all(w in reached for w in wps) and not any(c in reached for c in cams)


# --------------------------------------------------------------------------- report and show


def test_report_lists_dwell_and_action_per_site_and_the_photos_per_hour():
    from uavplan.analysis.report import plot_allocation, report_data, report_markdown

    s = _scen(fleet={"dwell_s": 10.0, "action": "photo"}, node_extra={3: {"action": "photo", "photos": 3}})
    plan = _plan(s)
    data = report_data(plan, s)
    u = plan.uavs[0]
    rows = {r["id"]: r for r in data["sites"]}
    assert (rows[1]["dwell_s"], rows[1]["action"], rows[1]["photos"]) == (10.0, "photo", 1)
    assert rows[3]["photos"] == 3
    want = (1 + 1 + 3) / u.loop_period_s * 3600.0  # each site once per loop
    assert data["fleet"]["photos_per_hour"] == pytest.approx(want)
    md = report_markdown(data)
    assert "## Sites" in md and "photo x3" in md and "photos per hour (fleet)" in md
    assert plot_allocation(plan, s)[:4] == b"\x89PNG"
    plain = report_data(_plan(_scen()), _scen())
    assert "sites" not in plain and "photos_per_hour" not in plain["fleet"]


def test_calibrate_takes_a_do_item_report_as_its_waypoints():
    from uavplan.ops.calibrate import LogItem, _as_waypoints

    cmds = [
        C.MAV_CMD_NAV_TAKEOFF,
        C.MAV_CMD_NAV_WAYPOINT,
        C.MAV_CMD_IMAGE_START_CAPTURE,
        C.MAV_CMD_DO_MOUNT_CONTROL,
        C.MAV_CMD_NAV_WAYPOINT,
        C.MAV_CMD_DO_CHANGE_SPEED,
        C.MAV_CMD_NAV_LAND,
    ]
    by_seq = {k: LogItem(k, c, 0.0, 0.0, 20.0) for k, c in enumerate(cmds)}
    got = _as_waypoints([(1.0, 0), (12.0, 3), (30.0, 4), (31.0, 5), (50.0, 6)], by_seq)
    assert got == [(1.0, 0), (12.0, 1), (30.0, 4), (31.0, 5), (50.0, 6)]  # only site-action items are re-read
