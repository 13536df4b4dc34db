"""The fence and rally points on the vehicle (issue 25): what the real autopilots keep (the recordings of
tools/record_fence.py), the mock held to them, and what ``upload`` does with an airspace.

tests/data/autopilots/{ardupilot,px4}-fence.json were recorded from ArduCopter 4.5.6 and PX4 v1.16.0 SITL
with plain pymavlink; sitl_tests/test_fence.py re-checks uavplan's own client against the live vehicles.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from uavplan.link import _mav  # noqa: F401  (MAVLink 2 before any connection)
from uavplan.cli import main
from uavplan.errors import AirspaceError, UavplanError, UploadError, VerifyError
from uavplan.link import Timeouts, connect, download_mission, mission_differences, upload_and_verify, upload_mission
from uavplan.link._mav import mavlink
from uavplan.link.fence import enable_params
from uavplan.link.mock import DEFAULT_PARAMS, FENCE, RALLY, Failure, FailureMode, MockAutopilot
from uavplan.link.storage import stored_item
from uavplan.missions.fence import RALLY_FRAME, fence_items, rally_items
from uavplan.missions.gates import leg_crossings
from tests.helpers import recorded_item
from uavplan.missions.items import Mission, MissionItem
from uavplan.model.geo import LocalPlane
from uavplan.model.scenario import load_scenario

from tests.helpers import DATA, ROOT

RECORDINGS = DATA / "autopilots"
FIRMWARES = ("ardupilot", "px4")
T = Timeouts(heartbeat_s=5.0)
SCENARIO = ROOT / "missions" / "field-zones.toml"
HOME = (-35.363261, 149.165230, 584.0)


_item = recorded_item  # the recordings' items (tests/helpers.py)


def _fields(it: MissionItem) -> tuple:
    return (it.command, it.frame, it.param1, it.param2, it.param3, it.param4, it.x_int, it.y_int, it.z_m, it.autocontinue)


def _recording(fw: str) -> dict:
    return json.loads((RECORDINGS / f"{fw}-fence.json").read_text())


def _cases():
    for fw in FIRMWARES:
        for case in _recording(fw)["cases"]:
            yield pytest.param(fw, case, id=f"{fw}-{case['name']}")


@pytest.fixture(scope="module")
def scen():
    return load_scenario(SCENARIO)


# -- the recordings ------------------------------------------------------------------------------


def test_fence_recordings_cover_the_field_the_probes_and_a_clear():
    """Both firmwares took the field's fence and rally point as uavplan writes them, the probes (every slot, the
    altitude and the frame varied) and an empty list (a clear), all accepted and read back whole."""
    for fw in FIRMWARES:
        rec = _recording(fw)
        assert rec["firmware"] == fw
        names = {c["name"] for c in rec["cases"]}
        assert names == {"field-zones-fence", "field-zones-rally", "probe-fence", "probe-rally", "cleared-fence", "cleared-rally"}
        for c in rec["cases"]:
            assert c["ack"] == 0 and len(c["sent"]) == len(c["received"])
        frames = {r["frame"] for c in rec["cases"] for r in c["sent"]}
        assert frames == {0, 3, 5, 6}


def test_the_field_fence_recorded_is_what_uavplan_writes_today(scen):
    """The recording's field-zones case is fence_items / rally_items of the bundled scenario (re-record if it changes)."""
    for fw in FIRMWARES:
        rec = {c["name"]: c for c in _recording(fw)["cases"]}
        for name, items in (("field-zones-fence", fence_items(scen.airspace)), ("field-zones-rally", rally_items(scen.airspace))):
            assert [_fields(_item(d)) for d in rec[name]["sent"]] == [_fields(it) for it in items]


@pytest.mark.parametrize("fw, case", list(_cases()))
def test_storage_model_reproduces_the_fence_recording(fw, case):
    """stored_item(sent) equals, field for field, what the real vehicle returned for each fence and rally item."""
    mt = case["mission_type"]
    for s, r in zip(case["sent"], case["received"]):
        want, got = stored_item(_item(s, mt), fw), _item(r, mt)
        assert _fields(want) == _fields(got), f"seq {s['seq']}: model {_fields(want)} != vehicle {_fields(got)}"


@pytest.mark.parametrize("fw, case", list(_cases()))
def test_verify_accepts_every_recorded_fence_readback_and_catches_a_moved_item(fw, case):
    """What the vehicle returned for a faithful upload verifies clean; any one item moved 1e-5° is reported, alone."""
    mt = case["mission_type"]
    sent = [_item(d, mt) for d in case["sent"]]
    got = [_item(d, mt) for d in case["received"]]
    assert mission_differences(sent, got, fw) == []
    for i in range(len(got)):
        bad = replace(got[i], x_lat=got[i].x_lat + 1e-5)
        diffs = mission_differences(sent, got[:i] + [bad] + got[i + 1 :], fw)
        what = "fence item" if mt == FENCE else "rally point"
        assert len(diffs) == 1 and diffs[0].startswith(f"{what} {i} "), diffs


@pytest.mark.parametrize("fw, case", list(_cases()))
def test_mock_fence_download_equals_the_real_download(fw, case):
    """The mock's personality returns, for the recorded upload, exactly what the real vehicle returned."""
    mt = case["mission_type"]
    sent = [_item(d, mt) for d in case["sent"]]
    with MockAutopilot(firmware=fw, home=HOME) as mock, connect(mock.url) as link:
        upload_mission(link, sent, mission_type=mt, timeouts=T)
        got = download_mission(link, mission_type=mt, timeouts=T)
        mission = download_mission(link, timeouts=T)
    assert [_fields(g) for g in got] == [_fields(_item(r)) for r in case["received"]]
    assert len(mission) == (1 if fw == "ardupilot" else 0)  # the mission is a list of its own, untouched


def test_mock_fence_parameters_start_at_the_recorded_defaults():
    """The mock's fence parameters (value and type) are the ones the real vehicles reported at boot."""
    for fw in FIRMWARES:
        before = _recording(fw)["params_before"]
        mine = {k: v for k, v in DEFAULT_PARAMS[fw].items() if k.startswith(("FENCE_", "GF_"))}
        assert mine
        for name, (value, ptype) in mine.items():
            assert before[name] == {"value": value, "type": ptype}, name


def test_enabling_the_fence_as_recorded_turns_it_on():
    """enable_params, applied to the recorded defaults, gives the parameters the vehicles then held, and on ArduPilot
    SYS_STATUS then reported the geofence enabled (it did not before); PX4 1.16's default GF_ACTION 2 already
    enforces a stored fence, so nothing is set there."""
    ap = _recording("ardupilot")
    assert ap["geofence_status_before"]["enabled"] is False and ap["geofence_status_enabled"]["enabled"] is True
    assert ap["params_enabled"]["FENCE_ENABLE"]["value"] == 1 and int(ap["params_enabled"]["FENCE_TYPE"]["value"]) & 4
    px4 = _recording("px4")
    assert px4["params_before"]["GF_ACTION"]["value"] == 2 == px4["params_enabled"]["GF_ACTION"]["value"]
    for fw, rec in (("ardupilot", ap), ("px4", px4)):
        with MockAutopilot(firmware=fw, home=HOME) as mock, connect(mock.url) as link:
            want = enable_params(link, (1, 1), fw, T)
            for name, value in want.items():
                assert rec["params_enabled"][name]["value"] == value
            assert not want if fw == "px4" else set(want) == {"FENCE_TYPE", "FENCE_ENABLE"}


def test_px4_takes_rally_points_in_uavplans_frame_and_complains_of_the_int_frames():
    """PX4 1.16's RTL reads a rally point in frame 3 (what uavplan writes) or 0; in the INT twins 6 and 5 it
    complains "RTL: unsupported MAV_FRAME" over and over on its console (recorded): never send those."""
    assert RALLY_FRAME == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
    by_frame = {f["frame"]: f for f in _recording("px4")["rally_frames"]}
    for fr, f in by_frame.items():
        complains = any("unsupported MAV_FRAME" in ln for ln in f["statustext"])
        assert complains == (fr in (5, 6)), (fr, f["console"])
    assert all(f["ack"] == 0 for f in by_frame.values())


def test_fence_items_put_circles_last_because_px4_discards_areas_after_a_circle(scen):
    """PX4 1.16 given field-zones' areas in the scenario's order (polygon, circle, polygon) reports "Geofence invalid,
    doesn't contain Home position" (home is inside the keep-in area and outside both keep-out zones) and discards
    areas; with the circle last, uavplan's order, it says nothing; in every order it still refuses the mission with a
    waypoint in the substation. ArduPilot indexes the fence in every order (recorded)."""
    kinds = [it.command for it in fence_items(scen.airspace)]
    circles = [
        k
        for k, c in enumerate(kinds)
        if c in (mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION)
    ]
    assert circles and circles == list(range(len(kinds) - len(circles), len(kinds)))
    px4 = {o["name"]: o for o in _recording("px4")["fence_orders"]}
    assert px4["circles-last"]["commands"] == kinds
    home_msgs = {name: sum("doesn't contain Home" in s for s in o["fence_said"]) for name, o in px4.items()}
    assert home_msgs["zone-order"] >= 1 and home_msgs["circles-last"] == 0, home_msgs
    for o in px4.values():
        assert o["ack"] == 0 and o["inside_arm_result"] != 0
        assert any("Geofence violation for waypoint" in s for s in o["inside_said"])
    ap = _recording("ardupilot")["fence_orders"]
    assert all(o["ack"] == 0 and "Fence Indexed OK" in o["fence_said"] for o in ap)


def test_px4_checks_waypoints_against_its_fence_not_legs_so_uavplan_checks_the_legs(scen):
    """PX4 1.16 with the field's fence on board: a mission with a waypoint inside the keep-out zone uploads (ack 0)
    but fails its check ("Geofence violation for waypoint") and arming is denied; a mission whose straight leg
    crosses the zone, every waypoint outside, passes and arms (recorded). uavplan's leg check refuses both;
    ArduCopter 4.5.6 says nothing of either at upload."""
    checks = {c["name"]: c for c in _recording("px4")["mission_checks"]}
    assert checks["inside"]["ack"] == 0 and checks["inside"]["arm_result"] != 0
    assert any("Geofence violation for waypoint" in s for s in checks["inside"]["statustext"])
    assert checks["crossing"]["ack"] == 0 and checks["crossing"]["arm_result"] == 0
    assert not any("Geofence" in s for s in checks["crossing"]["statustext"])
    ap = {c["name"]: c for c in _recording("ardupilot")["mission_checks"]}
    assert all(c["ack"] == 0 and not any("ence" in s for s in c["statustext"]) for c in ap.values())
    for fw, rec in (("px4", checks), ("ardupilot", ap)):
        for name, c in rec.items():
            wire = [_item(d) for d in c["sent"]]
            m = Mission.from_wire(wire, fw, home=HOME if fw == "px4" else None)
            found = leg_crossings(m, scen.airspace)
            assert found and all("substation" in x for x in found), (fw, name, found)


# -- upload with an airspace, against the mock --------------------------------------------------


def _plane(scen) -> LocalPlane:
    return LocalPlane(scen.base.lat, scen.base.lon)


def _mission(scen, fw: str, pts) -> Mission:
    """A take-off at the base, waypoints at (east, north) metres, a landing at the base."""
    pl = _plane(scen)

    def it(cmd, e, n, z=30.0):
        lat, lon = pl.to_geo(e, n)
        return MissionItem(seq=0, command=cmd, frame=3, x_lat=float(lat), y_lon=float(lon), z_m=z)

    items = [it(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0)] + [it(mavlink.MAV_CMD_NAV_WAYPOINT, e, n) for e, n in pts]
    items.append(it(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0.0))
    return Mission(uav_id=1, firmware=fw, home=HOME, items=tuple(replace(x, seq=i) for i, x in enumerate(items)))


def _pts(scen, name: str):
    """Waypoints by the keep-out zone "substation" (tools/record_fence.py): "around" it, "crossing" it straight."""
    from tests.helpers import import_tool

    return import_tool("record_fence").around_and_through(scen, _plane(scen))[name]


def _counts(mock, mission_type: int) -> int:
    return sum(1 for r in mock.received if r.type == "MISSION_COUNT" and r.fields.get("mission_type") == mission_type)


@pytest.mark.parametrize("fw", FIRMWARES)
def test_upload_sends_fence_and_rally_and_reads_them_back(scen, fw):
    """With the scenario's airspace the vehicle ends holding its fence and rally point (as the firmware keeps them),
    the report counts them and says whether the fence is on as the parameters say: ArduPilot off until enabled
    (FENCE_ENABLE 0 by default), PX4 on (GF_ACTION 2 by default)."""
    m = _mission(scen, fw, _pts(scen, "around"))
    with MockAutopilot(firmware=fw, home=HOME) as mock, connect(mock.url) as link:
        rep = upload_and_verify(link, m, timeouts=T, airspace=scen.airspace)
        assert [_fields(x) for x in mock.fence] == [_fields(stored_item(x, fw)) for x in fence_items(scen.airspace)]
        assert [_fields(x) for x in mock.rally] == [_fields(stored_item(x, fw)) for x in rally_items(scen.airspace)]
    assert rep.verified and rep.fence_items == 10 and rep.rally_points == 1
    assert rep.fence_on is (fw == "px4")
    assert ("GF_ACTION 2" if fw == "px4" else "FENCE_ENABLE 0") in rep.fence_text


def test_enable_fence_sets_what_turns_it_on_and_keeps_the_operators_choices(scen):
    """ArduPilot: FENCE_TYPE gains bit 4 (a vehicle holding 3 ends with 7), FENCE_ENABLE 1, reported on. PX4: GF_ACTION
    0 (none) becomes 2 (hold); a GF_ACTION 3 (return) the operator chose stays 3; on either way."""
    with MockAutopilot(firmware="ardupilot", home=HOME) as mock, connect(mock.url) as link:
        mock.params["FENCE_TYPE"] = (3.0, mavlink.MAV_PARAM_TYPE_INT8)
        rep = upload_and_verify(
            link, _mission(scen, "ardupilot", _pts(scen, "around")), timeouts=T, airspace=scen.airspace, enable_fence=True
        )
        assert mock.param("FENCE_TYPE") == 7 and mock.param("FENCE_ENABLE") == 1
    assert rep.fence_on is True and "FENCE_TYPE 7" in rep.fence_text and dict(rep.params)["FENCE_ENABLE"] == 1
    for have, want in ((0.0, 2.0), (1.0, 2.0), (3.0, 3.0)):
        with MockAutopilot(firmware="px4", home=HOME) as mock, connect(mock.url) as link:
            mock.params["GF_ACTION"] = (have, mavlink.MAV_PARAM_TYPE_INT32)
            rep = upload_and_verify(
                link, _mission(scen, "px4", _pts(scen, "around")), timeouts=T, airspace=scen.airspace, enable_fence=True
            )
            assert mock.param("GF_ACTION") == want
        assert rep.fence_on is True and f"GF_ACTION {int(want)}" in rep.fence_text


def test_an_enabled_ardupilot_fence_that_would_cut_the_mission_is_warned_about(scen):
    """ArduPilot's default FENCE_TYPE 7 also keeps a 150 m circle around home and a 100 m ceiling: a waypoint 383 m
    out, with the fence on, is warned about (the vehicle would turn back there), naming the fix."""
    with MockAutopilot(firmware="ardupilot", home=HOME) as mock, connect(mock.url) as link:
        far = _mission(scen, "ardupilot", _pts(scen, "around") + [(300, -200)])
        rep = upload_and_verify(link, far, timeouts=T, airspace=scen.airspace, enable_fence=True)
        assert rep.fence_on and any("FENCE_RADIUS 150 m" in w and "set FENCE_TYPE=5" in w for w in rep.fence_warnings)
        mock.params["FENCE_TYPE"] = (4.0, mavlink.MAV_PARAM_TYPE_INT8)
        rep = upload_and_verify(link, far, timeouts=T, airspace=scen.airspace, enable_fence=True)
    assert rep.fence_on and rep.fence_warnings == ()


@pytest.mark.parametrize("fw", FIRMWARES)
def test_a_mission_whose_leg_crosses_a_keep_out_zone_is_refused_before_anything_is_written(scen, fw):
    """The straight mission (PX4 would take it and hold inside the zone) is refused: AirspaceError naming the leg and
    the zone; the vehicle received no MISSION_COUNT of any kind and holds what it held."""
    with MockAutopilot(firmware=fw, home=HOME) as mock, connect(mock.url) as link:
        with pytest.raises(AirspaceError, match=r"nothing written.*item \d+ to item \d+ crosses keep-out zone 'substation'"):
            upload_and_verify(link, _mission(scen, fw, _pts(scen, "crossing")), timeouts=T, airspace=scen.airspace)
        assert mock.count("MISSION_COUNT") == 0 and mock.fence == [] and mock.count("PARAM_SET") == 0


def test_a_fleet_upload_with_one_crossing_mission_writes_to_no_vehicle(scen):
    """upload_missions checks every mission's legs before any link is opened: UAV 2's leg through the substation
    refuses the whole upload (naming UAV 2), and neither vehicle received anything of a transfer."""
    from uavplan.link import upload_missions

    good = _mission(scen, "px4", _pts(scen, "around"))
    bad = replace(_mission(scen, "px4", _pts(scen, "crossing")), uav_id=2)
    mocks = [MockAutopilot(firmware="px4", sysid=n, home=HOME).start() for n in (1, 2)]
    try:
        with pytest.raises(AirspaceError, match="nothing written to any vehicle.*UAV 2: the leg from item 1 to item 2"):
            upload_missions([good, bad], [mocks[0].url, mocks[1].url], timeouts=T, airspace=scen.airspace)
        assert all(mk.count("MISSION_COUNT") == 0 and mk.count("PARAM_SET") == 0 for mk in mocks)
    finally:
        for mk in mocks:
            mk.stop()


def test_no_airspace_sends_and_clears_nothing_and_names_another_jobs_fence(scen):
    """Without an airspace nothing of the fence or rally points is sent or cleared (as before issue 25); a fence the
    vehicle holds anyway is named in a warning, left as it was; a clean vehicle gives no warning at all."""
    m = _mission(scen, "ardupilot", _pts(scen, "around"))
    stale = fence_items(scen.airspace)[:5]
    with MockAutopilot(firmware="ardupilot", home=HOME) as mock, connect(mock.url) as link:
        rep = upload_and_verify(link, m, timeouts=T)
        assert rep.fence_items is None and rep.fence_warnings == () and rep.fence_text == ""
        mock.set_list(FENCE, stale)
        rep = upload_and_verify(link, m, timeouts=T)
        assert len(mock.fence) == 5 and _counts(mock, FENCE) == 0 and _counts(mock, RALLY) == 0
    assert rep.verified and rep.fence_items is None
    assert len(rep.fence_warnings) == 1 and "holds 5 fence item(s)" in rep.fence_warnings[0]


def test_an_airspace_without_zones_clears_a_stale_fence(scen):
    """A scenario with rally points but no zones: the vehicle's old fence is cleared (the plan's fence is none) and
    read back empty; --enable-fence has nothing to turn on."""
    rally_only = replace(scen.airspace, zones=())
    with MockAutopilot(firmware="px4", home=HOME) as mock, connect(mock.url) as link:
        mock.set_list(FENCE, fence_items(scen.airspace))
        rep = upload_and_verify(link, _mission(scen, "px4", _pts(scen, "crossing")), timeouts=T, airspace=rally_only)
        assert mock.fence == [] and len(mock.rally) == 1
        assert rep.fence_items == 0 and rep.fence_on is None and "no zones" in rep.fence_text
        with pytest.raises(UavplanError, match="no zones, so there is no fence to turn on"):
            upload_and_verify(
                link, _mission(scen, "px4", _pts(scen, "crossing")), timeouts=T, airspace=rally_only, enable_fence=True
            )


def test_verify_only_reads_fence_and_rally_back_and_names_a_changed_one(scen):
    """--verify-only compares the fence and the rally points too: a vertex moved behind uploader's back is named;
    with enable_fence, a fence that is off is a failure, not a verified."""
    m = _mission(scen, "ardupilot", _pts(scen, "around"))
    with MockAutopilot(firmware="ardupilot", home=HOME) as mock, connect(mock.url) as link:
        upload_and_verify(link, m, timeouts=T, airspace=scen.airspace)
        ok = upload_and_verify(link, m, timeouts=T, airspace=scen.airspace, verify_only=True)
        assert ok.verified and ok.fence_items == 10
        with pytest.raises(VerifyError, match="the fence is off"):
            upload_and_verify(link, m, timeouts=T, airspace=scen.airspace, verify_only=True, enable_fence=True)
        fence = fence_items(scen.airspace)
        mock.set_list(FENCE, fence[:3] + [replace(fence[3], x_lat=fence[3].x_lat + 1e-4)] + fence[4:])
        with pytest.raises(VerifyError, match=r"fence item 3 \(MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION\): x/lat"):
            upload_and_verify(link, m, timeouts=T, airspace=scen.airspace, verify_only=True)
        mock.set_list(RALLY, [])
        with pytest.raises(VerifyError, match="rally point count: sent 1, vehicle holds 0"):
            upload_and_verify(link, m, timeouts=T, airspace=scen.airspace, verify_only=True)


def test_a_refused_fence_stops_the_job_before_the_mission(scen):
    """The vehicle refuses the fence's first item: UploadError saying so and that the mission was not sent; the vehicle
    holds no mission (it held none) and no fence."""
    with MockAutopilot(firmware="px4", home=HOME, failures=[Failure(FailureMode.ERROR_ACK, at_item=0)]) as mock:
        with connect(mock.url) as link, pytest.raises(UploadError, match="uploading the fence; the mission was not sent"):
            upload_and_verify(link, _mission(scen, "px4", _pts(scen, "around")), timeouts=T, airspace=scen.airspace)
        assert mock.mission == [] and mock.fence == []


# -- the command line ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def zones_export(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("zones")
    assert main(["plan", str(SCENARIO), "-o", str(out), "-q"]) == 0
    for fw in FIRMWARES:
        assert main(["export", str(out / "plan.json"), "--firmware", fw, "-o", str(out / fw), "-q"]) == 0
    return out


@pytest.mark.parametrize("fw", FIRMWARES)
def test_cli_upload_of_the_field_zones_plan_sends_the_fence_and_says_it_is_on(zones_export, capsys, fw):
    """`uavplan upload out/ --enable-fence` of field-zones: exit 0, the mission, its 10 fence items and rally point on
    board, the summary says the fence is on (as the vehicle's parameters say) and --json carries it."""
    with MockAutopilot(firmware=fw, home=HOME) as mock:
        rc = main(["upload", str(zones_export / fw), "--connect", mock.url, "--timeout", "3", "--enable-fence"])
        out = capsys.readouterr()
        assert rc == 0, out.err
        assert len(mock.fence) == 10 and len(mock.rally) == 1
        assert "UAV 1: fence 10 item(s), 1 rally point(s) read back intact; fence on" in out.out
        if fw == "ardupilot":  # the default FENCE_TYPE 7 keeps a 150 m circle around home: the sites lie beyond it
            assert "FENCE_RADIUS 150 m" in out.err
        rc = main(["upload", str(zones_export / fw), "--connect", mock.url, "--timeout", "3", "--verify-only", "--json"])
        row = json.loads(capsys.readouterr().out)["vehicles"][0]
    assert rc == 0 and row["fence"]["items"] == 10 and row["fence"]["rally_points"] == 1 and row["fence"]["on"] is True


def test_cli_enable_fence_without_zones_is_bad_input_and_sends_nothing(tmp_path, capsys):
    """--enable-fence for a plan whose scenario has no zones: exit 2 naming the flag and the fix, before any link."""
    from tests.helpers import export_paper15

    out = export_paper15(tmp_path, "px4", uavs=1)
    with MockAutopilot(firmware="px4") as mock:
        rc = main(["upload", str(out), "--connect", mock.url, "--timeout", "3", "--enable-fence"])
        err = capsys.readouterr().err
        assert mock.count("MISSION_COUNT") == 0
    assert rc == 2 and "--enable-fence" in err and "no zones" in err and "Traceback" not in err
