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
from uavplan.missions.items import MissionItem

from tests.helpers import DATA

RECORDINGS = DATA / "autopilots"  # recorded from the real autopilots
FIRMWARES = ("ardupilot", "px4")


def _num(v):
    return math.nan if v == "NaN" else float(v)


def _item(d: dict) -> MissionItem:
    return MissionItem(
        seq=d["seq"],
        command=d["command"],
        frame=d["frame"],
        param1=_num(d["param1"]),
        param2=_num(d["param2"]),
        param3=_num(d["param3"]),
        param4=_num(d["param4"]),
        x_lat=d["x"] / 1e7,
        y_lon=d["y"] / 1e7,
        z_m=_num(d["z"]),
        autocontinue=d["autocontinue"],
    )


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
