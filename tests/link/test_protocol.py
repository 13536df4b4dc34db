"""The mission-protocol client against the in-process mock autopilot (both personalities)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from uavplan.errors import LinkError, UavplanError, UploadError, VerifyError
from uavplan.link import (
    Timeouts,
    FleetJob,
    clear_mission,
    connect,
    download_mission,
    get_param,
    mission_differences,
    parse_params,
    set_current,
    set_params,
    upload_and_verify,
    upload_fleet,
    upload_mission,
    verify_mission,
)
from uavplan.link._mav import mavlink
from uavplan.link.mock import MockAutopilot
from uavplan.missions.items import Mission, MissionItem

from tests.helpers import mission_of_commands, TINY

FAST = Timeouts(
    count_s=0.3,
    item_s=0.1,
    ack_s=0.3,
    retries=5,
    attempts=2,
    no_space_wait_s=1.0,
    no_space_backoff_s=0.1,
    param_s=0.2,
    heartbeat_s=3.0,
)
REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
T, W, L, D = (mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_DELAY)


def make_mission(firmware: str, n: int = 6, uav_id: int = 1, lat0: float = 47.3977419) -> Mission:
    """A take-off, n-2 waypoints with awkward decimals, and a landing."""
    items = [MissionItem(seq=0, command=mavlink.MAV_CMD_NAV_TAKEOFF, frame=REL, x_lat=lat0, y_lon=8.5455938, z_m=20.0)]
    for i in range(1, n - 1):
        items.append(
            MissionItem(
                seq=i,
                command=mavlink.MAV_CMD_NAV_WAYPOINT,
                frame=REL,
                x_lat=lat0 + i * 1.234567e-4,
                y_lon=8.5455938 - i * 7.654321e-5,
                z_m=20.0 + 0.37 * i,
            )
        )
    items.append(MissionItem(seq=n - 1, command=mavlink.MAV_CMD_NAV_LAND, frame=REL, x_lat=lat0, y_lon=8.5455938))
    params = (("MIS_OPTIONS", 4.0), ("DISARM_DELAY", 0.0)) if firmware == "ardupilot" else ()
    return Mission(uav_id=uav_id, firmware=firmware, home=(lat0, 8.5455938, 488.0), items=tuple(items), params=params)


@pytest.fixture(params=["px4", "ardupilot"])
def firmware(request):
    return request.param


def test_upload_download_verify_roundtrip(firmware):
    """A mission uploads, reads back identical (within 1e-7 deg / 1 cm) and the report says verified."""
    mission = make_mission(firmware, 12)
    with MockAutopilot(firmware=firmware, sysid=3) as mock, connect(mock.url) as link:
        rep = upload_and_verify(link, mission, target=3, timeouts=FAST)
        assert rep.verified and rep.sysid == 3 and rep.firmware == firmware
        assert rep.items == len(mission.wire_items())
        got = download_mission(link, 3, timeouts=FAST)
    assert mission_differences(mission.wire_items(), got, firmware) == []
    back = Mission.from_wire(got, firmware)
    assert [it.command for it in back.items] == [it.command for it in mission.items]


def test_mock_knows_when_its_mission_was_read_back():
    """wait_verified: not after the upload alone, yes once the ground station downloaded it to the end."""
    mission = make_mission("px4", 5)
    with MockAutopilot(firmware="px4") as mock, connect(mock.url) as link:
        assert mock.wait_verified(0) is False
        upload_mission(link, mission.wire_items(), timeouts=FAST)
        assert mock.completed == 1 and mock.wait_verified(0.2) is False
        download_mission(link, timeouts=FAST)
        assert mock.wait_verified(2.0) is True and mock.downloads == 1


def test_ardupilot_mock_asks_with_legacy_request_and_client_answers_int():
    """ArduPilot personality asks with MISSION_REQUEST (like 4.5.6); the client still sends MISSION_ITEM_INT."""
    mission = make_mission("ardupilot", 5)
    with MockAutopilot(firmware="ardupilot") as mock, connect(mock.url) as link:
        upload_mission(link, mission.wire_items(), timeouts=FAST)
        assert mock.count("MISSION_ITEM_INT") >= 6
        assert mock.count("MISSION_ITEM") == 0


def test_ardupilot_home_slot_replaced_and_frames_non_int():
    """ArduPilot replaces seq 0 with its home and reports non-INT frames; verify accepts both facts."""
    mission = make_mission("ardupilot", 5)
    with MockAutopilot(firmware="ardupilot", home=(1.0, 2.0, 3.0)) as mock, connect(mock.url) as link:
        upload_and_verify(link, mission, timeouts=FAST)
        got = download_mission(link, timeouts=FAST)
    assert (got[0].x_lat, got[0].y_lon) == (1.0, 2.0)
    assert {it.frame for it in got[1:]} == {mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT}
    # The home slot is only ignored for ArduPilot.
    assert mission_differences(mission.wire_items(), got, "px4")


def test_frames_compare_modulo_int_numbers():
    """PX4 reports frame 3 items as 6 to MISSION_REQUEST_INT; both firmwares compare them equal, 2 vs 3 differs."""
    m = make_mission("px4", 4)
    m = replace(m, items=tuple(replace(it, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT) for it in m.items))
    with MockAutopilot(firmware="px4") as mock, connect(mock.url) as link:
        upload_and_verify(link, m, timeouts=FAST)
        got = download_mission(link, timeouts=FAST)
    assert {it.frame for it in got} == {REL}
    assert mission_differences(m.wire_items(), got, "px4") == []
    wrong = [replace(it, frame=mavlink.MAV_FRAME_MISSION) for it in got]
    assert mission_differences(m.wire_items(), wrong, "px4")


def test_ardupilot_drops_waypoint_params_and_says_so():
    """ArduCopter keeps only NAV_WAYPOINT's hold time: verify compares what it stores and notes the dropped radius."""
    m = make_mission("ardupilot", 5)
    m = replace(m, items=tuple(replace(it, param2=2.0) if it.command == mavlink.MAV_CMD_NAV_WAYPOINT else it for it in m.items))
    with MockAutopilot(firmware="ardupilot") as mock, connect(mock.url) as link:
        rep = upload_and_verify(link, m, timeouts=FAST)
        got = download_mission(link, timeouts=FAST)
    assert rep.verified
    assert {it.param2 for it in got if it.command == mavlink.MAV_CMD_NAV_WAYPOINT} == {0.0}
    assert any("param2 of MAV_CMD_NAV_WAYPOINT" in n for n in rep.notes)
    # A change ArduPilot does keep (the hold time) is still caught.
    bad = [replace(it, param1=9.0) if it.command == mavlink.MAV_CMD_NAV_WAYPOINT else it for it in got]
    assert mission_differences(m.wire_items(), bad, "ardupilot")


@pytest.mark.parametrize("swap", ["sortie", "continuous"])
def test_builder_missions_verify(firmware, swap):
    """Missions from uavplan.missions.items.build_mission (tiny.toml) upload and verify on both personalities."""

    from uavplan.missions.items import build_mission
    from uavplan.planning.plan import build_plan
    from uavplan.model.scenario import load_scenario

    scen = load_scenario(TINY)
    plan = build_plan(scen, [((1, 2, 3), (1, 2, 3, 1))], seed=0, algorithm="given")
    m = build_mission(plan, scen, 1, firmware, swap=swap, cycles=2 if swap == "continuous" else 1)
    with MockAutopilot(firmware=firmware, home=m.home) as mock, connect(mock.url) as link:
        rep = upload_and_verify(link, m, timeouts=FAST)
        assert rep.verified and rep.items == len(m.wire_items())
        assert not mock.warnings  # PX4: no NAV_TAKEOFF after the first positional item
        if firmware == "ardupilot" and swap == "continuous":
            assert mock.param("MIS_OPTIONS") == 4 and mock.param("DISARM_DELAY") == 0


def test_verify_tolerances_and_differences():
    """Verify allows 1e-7 deg and 1 cm, and names the item and field of a real difference."""
    sent = make_mission("px4", 4).wire_items()
    close = [replace(it, x_lat=it.x_lat + 0.6e-7, z_m=it.z_m + 0.009) for it in sent]
    verify_mission(sent, close, "px4")
    far = list(sent)
    far[2] = replace(far[2], y_lon=far[2].y_lon + 3e-7)
    with pytest.raises(VerifyError, match=r"item 2 .*y/lon"):
        verify_mission(sent, far, "px4")
    high = list(sent)
    high[1] = replace(high[1], z_m=high[1].z_m + 0.05)
    assert any("item 1" in d and "z" in d for d in mission_differences(sent, high, "px4"))
    with pytest.raises(VerifyError, match="item count"):
        verify_mission(sent, sent[:-1], "px4")
    nan = [replace(it, param4=math.nan) for it in sent]
    verify_mission(nan, nan, "px4")
    assert mission_differences(sent, nan, "px4")


def test_clear_and_set_current(firmware):
    """Clear-all empties the store (ArduPilot keeps its home slot); set-current is confirmed by MISSION_CURRENT."""
    mission = make_mission(firmware, 6)
    with MockAutopilot(firmware=firmware) as mock, connect(mock.url) as link:
        upload_and_verify(link, mission, timeouts=FAST)
        set_current(link, 3, timeouts=FAST)
        assert mock.current_seq == 3
        clear_mission(link, timeouts=FAST)
        assert len(download_mission(link, timeouts=FAST)) == (1 if firmware == "ardupilot" else 0)


def test_set_current_out_of_range_fails():
    """Asking for a current item the vehicle does not have fails instead of pretending."""
    with MockAutopilot(firmware="px4") as mock, connect(mock.url) as link:
        upload_and_verify(link, make_mission("px4", 4), timeouts=FAST)
        with pytest.raises(UploadError, match="item 9"):
            set_current(link, 9, timeouts=replace(FAST, retries=1, ack_s=0.1))


def test_ardupilot_params_set_before_upload():
    """The mission's MIS_OPTIONS=4 / DISARM_DELAY=0 are set on the vehicle and read back."""
    with MockAutopilot(firmware="ardupilot") as mock, connect(mock.url) as link:
        assert mock.param("DISARM_DELAY") == 10
        rep = upload_and_verify(link, make_mission("ardupilot"), timeouts=FAST)
        assert dict(rep.params) == {"MIS_OPTIONS": 4.0, "DISARM_DELAY": 0.0}
        assert mock.param("MIS_OPTIONS") == 4 and mock.param("DISARM_DELAY") == 0
        assert get_param(link, "MIS_OPTIONS", timeouts=FAST) == (4.0, mavlink.MAV_PARAM_TYPE_INT16)


def test_px4_params_bytewise_int_and_float():
    """PX4 encodes integer parameters bytewise; the client writes and reads both kinds correctly."""
    with MockAutopilot(firmware="px4") as mock, connect(mock.url) as link:
        link.wait_heartbeat(timeout=3)
        out = set_params(link, {"NAV_DLL_ACT": 2, "MPC_XY_CRUISE": 7.5}, timeouts=FAST)
        assert out == {"NAV_DLL_ACT": 2.0, "MPC_XY_CRUISE": 7.5}
        assert mock.param("NAV_DLL_ACT") == 2 and mock.param("MPC_XY_CRUISE") == 7.5


def test_unknown_param_fails_naming_it():
    """Setting a parameter the vehicle does not have fails with its name, before any upload."""
    with MockAutopilot(firmware="ardupilot") as mock, connect(mock.url) as link:
        with pytest.raises(UploadError, match="NO_SUCH_PARAM"):
            upload_and_verify(link, make_mission("ardupilot"), params={"NO_SUCH_PARAM": 1}, timeouts=replace(FAST, retries=1))
        assert mock.transfers == 0


def test_parse_params():
    """--set-params text parses to names and floats; junk is rejected with the offending part."""
    assert parse_params("MIS_OPTIONS=4, DISARM_DELAY=0") == {"MIS_OPTIONS": 4.0, "DISARM_DELAY": 0.0}
    with pytest.raises(UavplanError, match="NAME=VALUE"):
        parse_params("MIS_OPTIONS")
    with pytest.raises(UavplanError, match="number"):
        parse_params("MIS_OPTIONS=four")


def test_px4_frame_rules_name_the_item():
    """PX4 refuses NAV_DELAY outside MAV_FRAME_MISSION with UNSUPPORTED_FRAME; the error names the item."""
    m = make_mission("px4", 5)
    bad = list(m.items)
    bad.insert(3, MissionItem(seq=3, command=mavlink.MAV_CMD_NAV_DELAY, frame=REL, param1=15))
    m = replace(m, items=tuple(replace(it, seq=i) for i, it in enumerate(bad)))
    with MockAutopilot(firmware="px4") as mock, connect(mock.url) as link:
        with pytest.raises(UploadError, match=r"item 3 \(MAV_CMD_NAV_DELAY.*UNSUPPORTED_FRAME"):
            upload_and_verify(link, m, timeouts=FAST)
        assert mock.mission == []  # PX4 is atomic: nothing stored


def test_px4_takeoff_after_waypoint_is_accepted_with_warning():
    """A second NAV_TAKEOFF is accepted at upload (as real PX4 does) but recorded as a mock warning."""
    m = make_mission("px4", 4)
    items = list(m.items) + [MissionItem(seq=4, command=mavlink.MAV_CMD_NAV_TAKEOFF, frame=REL, x_lat=47.4, y_lon=8.5, z_m=20)]
    m = replace(m, items=tuple(items))
    with MockAutopilot(firmware="px4") as mock, connect(mock.url) as link:
        assert upload_and_verify(link, m, timeouts=FAST).verified
        assert any("item 4" in w and "TAKEOFF" in w for w in mock.warnings)


@pytest.mark.parametrize("target", [0, 99])
def test_ardupilot_do_jump_target_rules(target):
    """ArduPilot answers a DO_JUMP to home (0) or past the end with MAV_MISSION_ERROR naming the item."""
    m = make_mission("ardupilot", 5)
    items = list(m.items) + [
        MissionItem(seq=5, command=mavlink.MAV_CMD_DO_JUMP, frame=mavlink.MAV_FRAME_MISSION, param1=target, param2=-1)
    ]
    m = replace(m, items=tuple(items))
    with MockAutopilot(firmware="ardupilot") as mock, connect(mock.url) as link:
        with pytest.raises(UploadError, match=r"item 6 \(MAV_CMD_DO_JUMP.*MAV_MISSION_ERROR"):
            upload_and_verify(link, m, timeouts=FAST)


def test_ardupilot_do_jump_valid_target_accepted():
    """A DO_JUMP back to item 2 with repeat -1 (forever) is accepted by ArduPilot."""
    m = make_mission("ardupilot", 5)
    items = list(m.items) + [
        MissionItem(seq=5, command=mavlink.MAV_CMD_DO_JUMP, frame=mavlink.MAV_FRAME_MISSION, param1=2, param2=-1)
    ]
    with MockAutopilot(firmware="ardupilot") as mock, connect(mock.url) as link:
        assert upload_and_verify(link, replace(m, items=tuple(items)), timeouts=FAST).verified


def test_capacity_no_space_fails():
    """A mission larger than the vehicle's store fails with NO_SPACE and the item count, in bounded retries."""
    with MockAutopilot(firmware="px4", capacity=10) as mock, connect(mock.url) as link:
        with pytest.raises(UploadError, match=r"NO_SPACE.*20 items|20 items.*NO_SPACE"):
            upload_mission(link, make_mission("px4", 20).wire_items(), timeouts=replace(FAST, no_space_wait_s=0.3))
        assert mock.mission == []
        assert mock.count("MISSION_COUNT") <= 0.3 / FAST.no_space_backoff_s + 2


def test_firmware_mismatch_refused():
    """A PX4 mission is not sent to a vehicle whose heartbeat says ArduPilot (the home slot would shift)."""
    with MockAutopilot(firmware="ardupilot") as mock, connect(mock.url) as link:
        with pytest.raises(UploadError, match="built for px4.*ardupilot"):
            upload_and_verify(link, make_mission("px4"), timeouts=FAST)
        assert mock.transfers == 0


def test_no_heartbeat_is_link_error():
    """Nobody at the other end: LinkError (exit 3) naming the sysid, after the heartbeat timeout."""
    with MockAutopilot(firmware="px4", sysid=1) as mock, connect(mock.url) as link:
        with pytest.raises(LinkError, match="sysid 7") as exc:
            upload_and_verify(link, make_mission("px4"), target=7, timeouts=replace(FAST, heartbeat_s=0.5))
        assert exc.value.exit_code == 3


@pytest.mark.parametrize("url", ["udp://:14540", "foo", "udpin:127.0.0.1"])
def test_bad_url_is_input_error(url):
    """A connection string pymavlink would misread is refused with the expected form (exit 2)."""
    with pytest.raises(UavplanError, match="udpin:") as exc:
        connect(url)
    assert exc.value.exit_code == 2


def test_unusable_url_is_link_error():
    """A URL that cannot be opened (UDP port taken, TCP refused) is a LinkError (exit 3)."""
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    try:
        with pytest.raises(LinkError, match="cannot open") as exc:
            connect(f"udpin:127.0.0.1:{s.getsockname()[1]}")
        assert exc.value.exit_code == 3
    finally:
        s.close()
    with pytest.raises(LinkError, match="cannot open"):
        connect("tcp:127.0.0.1:1")


def test_stale_messages_from_an_earlier_transfer_are_ignored():
    """Requests and ACKs left over from an earlier transfer do not confuse a new upload."""
    with MockAutopilot(firmware="px4") as mock, connect(mock.url) as link:
        upload_and_verify(link, make_mission("px4", 8), timeouts=FAST)
        # A duplicate stale ACCEPTED before the next upload's items are sent must not end it early.
        with mock._lock:
            mock._ack((255, 190), mavlink.MAV_MISSION_ACCEPTED)
        m2 = make_mission("px4", 10, lat0=46.0)
        rep = upload_and_verify(link, m2, timeouts=FAST)
        assert rep.verified and mission_differences(m2.wire_items(), mock.mission, "px4") == []


def test_several_vehicles_on_separate_links_concurrently():
    """Three vehicles, three links, one thread each: every mission verified on its own vehicle."""
    mocks = [MockAutopilot(firmware="px4", sysid=i + 1).start() for i in range(3)]
    links = [connect(m.url) for m in mocks]
    try:
        jobs = [
            FleetJob(uav_id=i + 1, link=links[i], mission=make_mission("px4", 30 + i, uav_id=i + 1, lat0=47 + i), target=i + 1)
            for i in range(3)
        ]
        results = upload_fleet(jobs, timeouts=FAST)
        assert [r.ok for r in results] == [True, True, True]
        for i, m in enumerate(mocks):
            assert mission_differences(jobs[i].mission.wire_items(), m.mission, "px4") == []
    finally:
        for x in links:
            x.close()
        for m in mocks:
            m.stop()


def test_several_sysids_behind_one_connection():
    """Two vehicles sending to one GCS port (like two SITLs to 14550) upload concurrently over one link."""
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    with connect(f"udpin:127.0.0.1:{port}") as link:
        mocks = [
            MockAutopilot(firmware=fw, sysid=sid, listen=f"udpout:127.0.0.1:{port}").start()
            for fw, sid in (("px4", 1), ("ardupilot", 2))
        ]
        try:
            link.wait_heartbeat(sysid=1, timeout=3)
            link.wait_heartbeat(sysid=2, timeout=3)
            m1, m2 = make_mission("px4", 40), make_mission("ardupilot", 40, uav_id=2, lat0=46.5)
            res = upload_fleet([FleetJob(1, link, m1, target=1), FleetJob(2, link, m2, target=2)], timeouts=FAST)
            assert [r.ok for r in res] == [True, True], [r.message for r in res]
            assert mission_differences(m1.wire_items(), mocks[0].mission, "px4") == []
            assert mission_differences(m2.wire_items(), mocks[1].mission, "ardupilot") == []
        finally:
            for m in mocks:
                m.stop()


def test_fleet_reports_failing_vehicle_without_hiding_others():
    """One vehicle refusing its mission fails alone; the others still verify, and the failure names its error."""
    good = MockAutopilot(firmware="px4", sysid=1).start()
    small = MockAutopilot(firmware="px4", sysid=2, capacity=3).start()
    la, lb = connect(good.url), connect(small.url)
    try:
        res = upload_fleet(
            [FleetJob(1, la, make_mission("px4", 6), target=1), FleetJob(2, lb, make_mission("px4", 6, uav_id=2), target=2)],
            timeouts=replace(FAST, no_space_wait_s=0.2),
        )
        assert res[0].ok and not res[1].ok
        assert "NO_SPACE" in res[1].message and res[1].report is None
    finally:
        la.close()
        lb.close()
        good.stop()
        small.stop()


def test_wire_items_must_be_numbered():
    """A wire list with a gap in seq is refused before anything is sent."""
    items = make_mission("px4", 4).wire_items()
    items[2] = replace(items[2], seq=7)
    with MockAutopilot(firmware="px4") as mock, connect(mock.url) as link:
        with pytest.raises(UavplanError, match="seq must be 2"):
            upload_mission(link, items, timeouts=FAST)
        assert mock.transfers == 0


from hypothesis import given, settings, strategies as st  # noqa: E402

_coord = st.tuples(st.floats(-89.9, 89.9, allow_nan=False), st.floats(-179.9, 179.9, allow_nan=False))
_param = st.floats(-1e6, 1e6, allow_nan=False, width=64)
_item = st.tuples(_coord, st.floats(-100, 5000, allow_nan=False), _param, _param, _param, _param)


@pytest.fixture(scope="module")
def px4_vehicle():
    mock = MockAutopilot(firmware="px4").start()
    link = connect(mock.url)
    yield mock, link
    link.close()
    mock.stop()


@settings(max_examples=20, deadline=None)
@given(st.lists(_item, min_size=1, max_size=12))
def test_any_mission_roundtrips_within_tolerance(px4_vehicle, raw):
    """Any positions/params survive upload + download within verify's tolerances (degE7 and float32 quantisation)."""
    mock, link = px4_vehicle
    items = [
        MissionItem(
            seq=i,
            command=mavlink.MAV_CMD_NAV_WAYPOINT,
            frame=REL,
            x_lat=lat,
            y_lon=lon,
            z_m=z,
            param1=p1,
            param2=p2,
            param3=p3,
            param4=p4,
        )
        for i, ((lat, lon), z, p1, p2, p3, p4) in enumerate(raw)
    ]
    upload_mission(link, items, timeouts=FAST)
    got = download_mission(link, timeouts=FAST)
    assert mission_differences(items, got, "px4") == []


class _BrokenMission(Mission):
    """A Mission whose wire_items raises, like one with a NaN home did."""

    def wire_items(self):
        raise ValueError("broken on purpose")


def test_fleet_job_raising_in_wire_items_is_a_failed_result_not_dropped():
    """upload_fleet returns one result per job: a job whose mission raises before the upload is ok=False."""
    bad = _BrokenMission(uav_id=7, firmware="ardupilot", home=(47.0, 8.0, 400.0), items=())
    with MockAutopilot(firmware="px4", sysid=1) as mock:
        from uavplan.link import connect

        link = connect(mock.url)
        try:
            good = Mission(
                uav_id=1,
                firmware="px4",
                home=(47.0, 8.0, 400.0),
                items=(MissionItem(seq=0, command=mavlink.MAV_CMD_NAV_TAKEOFF, frame=3, x_lat=47.0, y_lon=8.0, z_m=20.0),),
            )
            res = upload_fleet(
                [FleetJob(uav_id=7, link=link, mission=bad, target=1), FleetJob(uav_id=1, link=link, mission=good, target=1)]
            )
        finally:
            link.close()
    assert [(r.uav_id, r.ok) for r in res] == [(7, False), (1, True)]
    assert "broken on purpose" in str(res[0].error)


def test_wire_list_upload_also_sets_required_params():
    """upload_and_verify of a bare ArduPilot wire list with a LAND -> TAKEOFF swap sets MIS_OPTIONS and DISARM_DELAY."""
    from uavplan.link import Timeouts, connect, upload_and_verify

    m = mission_of_commands("ardupilot", [T, W, L, D, T, W, L])
    with MockAutopilot(firmware="ardupilot") as mock:
        link = connect(mock.url)
        try:
            rep = upload_and_verify(link, m.wire_items(), firmware="ardupilot", timeouts=Timeouts().scaled(0.3))
        finally:
            link.close()
        assert rep.verified and mock.param("MIS_OPTIONS") == 4 and mock.param("DISARM_DELAY") == 0


def test_the_watch_asks_for_the_messages_it_reads_and_never_for_every_stream():
    """ArduCopter streams 27 message types at the asked rate with MAV_DATA_STREAM_ALL (95 kB/s at 10 Hz and a 10x
    speed-up, more than a 57600-baud radio carries at 1x; docs/WATCH.md "Cost"). The watch asks for its four messages
    by SET_MESSAGE_INTERVAL at its rate (GPS at 1 Hz), and for the two ArduPilot stream groups that hold them at 2 Hz
    at most, as a fallback for a firmware without intervals."""
    from types import SimpleNamespace

    from uavplan.link import request_telemetry

    sent: list = []
    link = SimpleNamespace(mav=mavlink.MAVLink(None, srcSystem=255, srcComponent=190), send=sent.append)
    request_telemetry(link, (3, 1), 10.0)
    streams = {(m.req_stream_id, m.req_message_rate) for m in sent if m.get_type() == "REQUEST_DATA_STREAM"}
    assert streams == {(mavlink.MAV_DATA_STREAM_POSITION, 2), (mavlink.MAV_DATA_STREAM_EXTENDED_STATUS, 2)}
    intervals = {
        int(m.param1): m.param2
        for m in sent
        if m.get_type() == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    }
    assert intervals == {
        mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 1e5,
        mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1e5,
        mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1e5,
        mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 1e6,
    }
    assert all((m.target_system, m.target_component) == (3, 1) for m in sent)
    # the groups come first: on ArduPilot a later REQUEST_DATA_STREAM would set these messages' rates again
    assert [m.get_type() for m in sent][:2] == ["REQUEST_DATA_STREAM", "REQUEST_DATA_STREAM"]
    sent.clear()
    request_telemetry(link, (3, 1), 1.0)
    assert {m.req_message_rate for m in sent if m.get_type() == "REQUEST_DATA_STREAM"} == {1}
