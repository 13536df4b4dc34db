"""uavplan's model of what real autopilots keep, and the mock autopilot, held to recordings of them.

tests/data/autopilots/*.json were recorded from ArduCopter 4.5.6 and PX4 v1.16.0 SITL by
tools/record_autopilots.py: each case is a mission uploaded with plain pymavlink and what a
download returned. These tests are the fast, offline half of "the real autopilot is the judge";
sitl_tests/ re-checks the mock against the live vehicles.
"""

from __future__ import annotations

import json
import math

import pytest

from uavplan.link import _mav  # noqa: F401  (MAVLink 2 before any connection)
from uavplan.errors import UploadError
from uavplan.link import Timeouts, connect, download_mission, mission_differences, upload_mission
from uavplan.link._mav import mavlink
from uavplan.link.mock import MockAutopilot
from uavplan.link.storage import stored_item, upload_refusal
from tests.helpers import recorded_item
from uavplan.missions.items import MissionItem

from tests.helpers import DATA

RECORDINGS = DATA / "autopilots"  # recorded from the real autopilots
FIRMWARES = ("ardupilot", "px4")


_item = recorded_item  # the recordings' items (tests/helpers.py)


def _recording(fw: str) -> dict:
    return json.loads((RECORDINGS / f"{fw}.json").read_text())


def _cases(refused: bool = False):
    """The accepted cases (or, with ``refused``, those the vehicle refused: "refused-COMMAND")."""
    for fw in FIRMWARES:
        for case in _recording(fw)["cases"]:
            if case["name"].startswith("refused-") == refused:
                yield pytest.param(fw, case, id=f"{fw}-{case['name']}")


# What uavplan writes at a site visit (issue 26): each was recorded on both firmwares.
SITE_ACTIONS = {
    mavlink.MAV_CMD_NAV_WAYPOINT,  # hold time (param1), yaw (param4)
    mavlink.MAV_CMD_NAV_LOITER_TIME,
    mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
    mavlink.MAV_CMD_DO_MOUNT_CONTROL,
    mavlink.MAV_CMD_IMAGE_START_CAPTURE,
    mavlink.MAV_CMD_DO_DIGICAM_CONTROL,
    mavlink.MAV_CMD_VIDEO_START_CAPTURE,
    mavlink.MAV_CMD_VIDEO_STOP_CAPTURE,
    mavlink.MAV_CMD_CONDITION_YAW,
}


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def _fields(it: MissionItem) -> tuple:
    return (it.command, it.frame, it.param1, it.param2, it.param3, it.param4, it.x_int, it.y_int, it.z_m, it.autocontinue)


def _equal(a: MissionItem, b: MissionItem) -> bool:
    return all(_same(x, y) if isinstance(x, float) else x == y for x, y in zip(_fields(a), _fields(b)))


def test_recordings_cover_every_export_style_and_a_probe():
    """Both firmwares were recorded for the probe mission, the site actions and all four export styles,
    all accepted; an action a firmware refused is its own case with the vehicle's error."""
    for fw in FIRMWARES:
        rec = _recording(fw)
        assert rec["firmware"] == fw
        accepted = [c for c in rec["cases"] if not c["name"].startswith("refused-")]
        refused = [c for c in rec["cases"] if c["name"].startswith("refused-")]
        names = {c["name"] for c in accepted}
        assert names == {"probe", "actions", "sortie-land", "sortie-rtl", "continuous-land", "continuous-rtl"}
        assert all(c["ack"] == 0 for c in accepted)
        assert all(len(c["sent"]) == len(c["received"]) for c in accepted)
        assert all(c["ack"] != 0 for c in refused)


def test_recordings_cover_every_site_action_on_both_firmwares():
    """Each site-action command was sent to each firmware, in the probe, the actions or a refused case,
    with every parameter slot varied across its samples (the probe's rule)."""
    for fw in FIRMWARES:
        rec = _recording(fw)
        sent = [
            d for c in rec["cases"] if c["name"] in ("probe", "actions") or c["name"].startswith("refused-") for d in c["sent"]
        ]
        for cmd in SITE_ACTIONS:
            mine = [d for d in sent if d["command"] == cmd]
            assert mine, f"{fw}: command {cmd} not recorded"
            for slot in ("param1", "param2", "param3", "param4"):
                assert len({str(d[slot]) for d in mine}) > 1, f"{fw}: command {cmd}: {slot} never varied"


@pytest.mark.parametrize("fw, case", list(_cases(refused=True)))
def test_refusals_are_modelled_and_the_mock_refuses_alike(fw, case):
    """upload_refusal names the vehicle's recorded error for the refused item, the mock answers the
    same upload with it, and then holds what the vehicle held (ArduPilot: the items before it)."""
    rec = _recording(fw)
    sent = [_item(d) for d in case["sent"]]
    assert [upload_refusal(it, fw) for it in sent[:-1]] == [None] * (len(sent) - 1)
    assert upload_refusal(sent[-1], fw) == case["ack"]
    name = mavlink.enums["MAV_MISSION_RESULT"][case["ack"]].name
    with MockAutopilot(firmware=fw, home=tuple(rec["home"])) as mock, connect(mock.url) as link:
        t = Timeouts(heartbeat_s=5.0)
        with pytest.raises(UploadError, match=name):
            upload_mission(link, sent, timeouts=t)
        got = download_mission(link, timeouts=t)
    assert len(got) == len(case["received"])
    first = 1 if fw == "ardupilot" else 0
    for g, r in list(zip(got, case["received"]))[first:]:
        assert _equal(g, _item(r)), f"seq {r['seq']}: mock {_fields(g)} != vehicle {_fields(_item(r))}"


@pytest.mark.parametrize("fw, case", list(_cases()))
def test_storage_model_reproduces_the_recording(fw, case):
    """stored_item(sent) equals, field for field, what the real vehicle returned (ArduPilot's home slot aside)."""
    first = 1 if fw == "ardupilot" else 0
    for s, r in list(zip(case["sent"], case["received"]))[first:]:
        want, got = stored_item(_item(s), fw), _item(r)
        assert _equal(want, got), f"seq {s['seq']}: model {_fields(want)} != vehicle {_fields(got)}"


@pytest.mark.parametrize("fw, case", list(_cases()))
def test_verify_accepts_every_recorded_readback(fw, case):
    """What the real vehicle returned for a faithful upload verifies clean (no false failure)."""
    sent = [_item(d) for d in case["sent"]]
    got = [_item(d) for d in case["received"]]
    assert mission_differences(sent, got, fw) == []


@pytest.mark.parametrize("fw, case", list(_cases()))
def test_verify_catches_a_changed_item_in_every_recording(fw, case):
    """Changing any one kept field of any one read-back item makes verify report exactly that item."""
    sent = [_item(d) for d in case["sent"]]
    got = [_item(d) for d in case["received"]]
    first = 1 if fw == "ardupilot" else 0
    for i in range(first, len(got)):
        b = got[i]
        bad = (
            MissionItem(**{**b.__dict__, "z_m": b.z_m + 5.0})
            if b.z_m and math.isfinite(b.z_m)
            else MissionItem(**{**b.__dict__, "command": 19})
        )
        diffs = mission_differences(sent, got[:i] + [bad] + got[i + 1 :], fw)
        assert len(diffs) == 1 and diffs[0].startswith(f"item {i} "), diffs


@pytest.mark.parametrize("fw, case", list(_cases()))
def test_mock_download_equals_the_real_download(fw, case):
    """The mock's personality returns, for the recorded upload, exactly what the real vehicle returned."""
    rec = _recording(fw)
    sent = [_item(d) for d in case["sent"]]
    with MockAutopilot(firmware=fw, home=tuple(rec["home"])) as mock, connect(mock.url) as link:
        t = Timeouts(heartbeat_s=5.0)
        upload_mission(link, sent, timeouts=t)
        got = download_mission(link, timeouts=t)
    first = 1 if fw == "ardupilot" else 0
    assert len(got) == len(case["received"])
    for g, r in list(zip(got, case["received"]))[first:]:
        assert _equal(g, _item(r)), f"seq {r['seq']}: mock {_fields(g)} != vehicle {_fields(_item(r))}"


def test_upload_notes_name_what_the_vehicle_changes_of_the_site_actions():
    """storage_notes says which site-action parameters come back changed, and how (recorded)."""
    from uavplan.link.storage import storage_notes

    ap = storage_notes([_item(d) for d in _case("ardupilot", "actions")["sent"]], "ardupilot")
    assert any("param1 of MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW" in n and "towards zero" in n for n in ap)
    assert any("param4 of MAV_CMD_NAV_WAYPOINT" in n and "reads back 0" in n for n in ap)
    assert any("param7 of MAV_CMD_DO_DIGICAM_CONTROL" in n for n in ap)
    px4 = storage_notes([_item(d) for d in _case("px4", "actions")["sent"]], "px4")
    assert any("param4 of MAV_CMD_NAV_WAYPOINT" in n and "[0, 360)" in n for n in px4)
    assert not any("GIMBAL" in n or "CAPTURE" in n or "DIGICAM" in n or "MOUNT" in n for n in px4)


def _case(fw: str, name: str) -> dict:
    return next(c for c in _recording(fw)["cases"] if c["name"] == name)


# -- site actions flown on SITL (tools/fly_site_actions.py) ---------------------------------------
_NAV = {
    mavlink.MAV_CMD_NAV_WAYPOINT,
    mavlink.MAV_CMD_NAV_TAKEOFF,
    mavlink.MAV_CMD_NAV_LOITER_TIME,
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH,
}


def _flight(fw: str) -> dict:
    return json.loads((RECORDINGS / f"{fw}-actions-flight.json").read_text())


def _near_m(pos: dict, item: dict) -> float:
    dn = (pos["lat"] - item["x"]) * 1e-7 * 111_320.0
    de = (pos["lon"] - item["y"]) * 1e-7 * 111_320.0 * math.cos(math.radians(-35.363261))
    return math.hypot(dn, de)


def _reached(rec: dict) -> list[int]:
    """MISSION_ITEM_REACHED seqs in order, repeats (PX4 sends the last one every second) removed."""
    out: list[int] = []
    for e in rec["events"]:
        if e["type"] == "MISSION_ITEM_REACHED" and (not out or out[-1] != e["seq"]):
            out.append(e["seq"])
    return out


@pytest.mark.parametrize("fw", FIRMWARES)
def test_site_action_flights_mission_current_shows_only_nav_items(fw):
    """MISSION_CURRENT never names a DO item: it jumps from one NAV item to the next (both firmwares)."""
    rec = _flight(fw)
    nav = {d["seq"] for d in rec["mission"] if d["command"] in _NAV}
    seqs = [e["seq"] for e in rec["events"] if e["type"] == "MISSION_CURRENT"]
    assert set(seqs) <= nav | {0} and len(set(seqs)) >= 6


def test_ardupilot_flight_one_camera_feedback_per_photo_visit():
    """ArduCopter with a servo camera (CAM1_TYPE 1) sends one CAMERA_FEEDBACK per site, at the site; a second
    photo command at the same site (site C: IMAGE_START_CAPTURE then DO_DIGICAM_CONTROL) gives no second
    photo; no CAMERA_IMAGE_CAPTURED is sent."""
    rec = _flight("ardupilot")
    assert rec["params"]["CAM1_TYPE"] == 1
    sites = [d for d in rec["mission"] if d["command"] == mavlink.MAV_CMD_NAV_WAYPOINT and d["seq"] > 0]
    pos = [e for e in rec["events"] if e["type"] == "GLOBAL_POSITION_INT"]
    fb = [e for e in rec["events"] if e["type"] == "CAMERA_FEEDBACK"]
    assert [e["img_idx"] for e in fb] == [1, 2, 3, 4]
    near = []
    for e in fb:
        p = [q for q in pos if q["t"] <= e["t"]][-1]
        d = min(sites, key=lambda s: _near_m(p, s))
        assert _near_m(p, d) < 1.0
        near.append(d["seq"])
    assert near == [s["seq"] for s in sites]
    assert not [e for e in rec["events"] if e["type"] == "CAMERA_IMAGE_CAPTURED"]


def test_ardupilot_flight_reached_comes_after_the_hold_and_a_do_item_can_hide_it():
    """ArduCopter sends MISSION_ITEM_REACHED for a waypoint when its hold ends (about 12 s after coming
    within 1 m for a 10 s hold, 2 s for hold 0), and also for DO items it verifies itself (DO_MOUNT_CONTROL,
    CONDITION_YAW): one completed in the same loop replaces the waypoint's seq (2 → 3, 8 → 9)."""
    rec = _flight("ardupilot")
    assert _reached(rec) == [1, 3, 5, 9, 12, 13, 14, 16, 17]
    by_seq = {h["seq"]: h for h in rec["summary"]["holds"]}
    for seq in (2, 5, 8):
        assert by_seq[seq]["hold_s"] == 10.0 and 11.5 <= by_seq[seq]["arrival_to_reached_s"] <= 12.5
        assert by_seq[seq]["reached_to_next_s"] <= 0.2
    assert 1.5 <= by_seq[12]["arrival_to_reached_s"] <= 2.5  # hold 0
    assert 9.5 <= by_seq[16]["arrival_to_reached_s"] <= 10.2  # LOITER_TIME 10 s at the same place


def test_px4_flight_camera_items_become_commands_and_reached_names_the_last_do_item():
    """PX4 SIH has no camera: each IMAGE_START_CAPTURE goes out as one COMMAND_LONG DO_DIGICAM_CONTROL (shutter)
    to the camera component (100), no camera message comes back; MISSION_ITEM_REACHED, sent when the hold
    ends, names the last DO item after the waypoint (3, 6, 10, 13), not the waypoint."""
    rec = _flight("px4")
    cmds = [e for e in rec["events"] if e["type"] == "COMMAND_LONG"]
    to_camera = [e for e in cmds if e["command"] == mavlink.MAV_CMD_DO_DIGICAM_CONTROL and e["target_component"] == 100]
    n_isc = sum(1 for d in rec["mission"] if d["command"] == mavlink.MAV_CMD_IMAGE_START_CAPTURE)
    assert len(to_camera) == n_isc == 3 and all(e["param5"] == 1.0 for e in to_camera)
    assert not [e for e in rec["events"] if e["type"] in ("CAMERA_FEEDBACK", "CAMERA_IMAGE_CAPTURED")]
    assert _reached(rec) == [0, 3, 6, 10, 13, 14]
    for h in rec["summary"]["holds"]:
        if h["command"] == mavlink.MAV_CMD_NAV_WAYPOINT and h["hold_s"] == 10.0:
            assert 9.0 <= h["arrival_to_reached_s"] <= 10.0
