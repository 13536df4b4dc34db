"""Every injected fault of the mock: recoverable ones still verify, fatal ones fail loudly and boundedly."""

from __future__ import annotations

from dataclasses import replace

import pytest

from uavplan.errors import LinkError, UploadError
from uavplan.link import Timeouts, connect, download_mission, mission_differences, upload_and_verify
from uavplan.link._mav import mavlink
from uavplan.link.mock import FAILURE_TABLE, Failure, FailureMode, MockAutopilot
from uavplan.missions.items import Mission, MissionItem

REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
# Short timeouts keep the suite fast; the retry limits are the protocol's (5 retries).
FAST = Timeouts(
    count_s=0.1,
    item_s=0.05,
    ack_s=0.1,
    retries=5,
    attempts=2,
    no_space_wait_s=1.0,
    no_space_backoff_s=0.1,
    param_s=0.15,
    heartbeat_s=3.0,
)


def make_mission(firmware: str, n: int, lat0: float = 47.3977419) -> Mission:
    items = [MissionItem(seq=0, command=mavlink.MAV_CMD_NAV_TAKEOFF, frame=REL, x_lat=lat0, y_lon=8.5455938, z_m=20.0)]
    for i in range(1, n):
        items.append(
            MissionItem(
                seq=i,
                command=mavlink.MAV_CMD_NAV_WAYPOINT,
                frame=REL,
                x_lat=lat0 + i * 3.3e-5,
                y_lon=8.5455938 + i * 1.7e-5,
                z_m=20.0 + 0.01 * i,
            )
        )
    return Mission(uav_id=1, firmware=firmware, home=(lat0, 8.5455938, 488.0), items=tuple(items))


def _ids(case):
    f, expect = case
    return f"{f.mode.value}-x{f.times}-{expect}" + (f"-{f.duration_s:g}s" if f.mode == FailureMode.NO_SPACE_AT_BOOT else "")


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
@pytest.mark.parametrize("case", FAILURE_TABLE, ids=_ids)
def test_failure_table(case, firmware):
    """Each FailureMode row: 'recover' rows verify the exact mission; 'fail' rows raise a clear error, never success."""
    failure, expect = case
    mission = make_mission(firmware, 8)
    old = make_mission(firmware, 5, lat0=10.0).wire_items()
    with MockAutopilot(firmware=firmware, failures=[failure], retry_s=0.03, seed=7) as mock, connect(mock.url) as link:
        mock.set_mission(old)
        if expect == "recover":
            rep = upload_and_verify(link, mission, timeouts=FAST)
            assert rep.verified
            assert mission_differences(mission.wire_items(), mock.mission, firmware) == []
            return
        with pytest.raises((UploadError, LinkError)) as exc:
            upload_and_verify(link, mission, timeouts=FAST)
        msg = str(exc.value)
        assert "sysid 1" in msg
        # Bounded: the client gave up after its retry limits, not after an open-ended wait.
        if failure.mode == FailureMode.NO_SPACE_AT_BOOT:
            assert mock.count("MISSION_COUNT") <= FAST.no_space_wait_s / FAST.no_space_backoff_s + 2
            assert "NO_SPACE" in msg
        else:
            assert mock.count("MISSION_COUNT") <= FAST.attempts * (FAST.retries + 1)
        if failure.mode == FailureMode.ERROR_ACK:
            assert "item 2" in msg and "MAV_MISSION_ERROR" in msg
        # What the vehicle holds is not the mission we sent, and we said so.
        if firmware == "px4" and mock.completed == 0:
            assert mission_differences(old, mock.mission, firmware) == []  # PX4 keeps its old mission


def test_failed_partial_upload_is_not_on_board_ardupilot():
    """ArduPilot keeps items of an aborted upload (not atomic): the error stands and a download shows the gap."""
    mission = make_mission("ardupilot", 10)
    with (
        MockAutopilot(firmware="ardupilot", failures=[Failure(FailureMode.ERROR_ACK, at_item=6)], retry_s=0.03) as mock,
        connect(mock.url) as link,
    ):
        with pytest.raises(UploadError, match="item 6"):
            upload_and_verify(link, mission, timeouts=FAST)
        held = download_mission(link, timeouts=FAST)
    assert len(held) == 6  # home + items 1..5: a partial mission
    assert mission_differences(mission.wire_items(), held, "ardupilot")


def test_no_final_ack_always_is_not_success_even_if_stored():
    """A vehicle that stores the mission but never acks it is reported as failed, not as uploaded."""
    mission = make_mission("px4", 6)
    with (
        MockAutopilot(firmware="px4", failures=[Failure(FailureMode.NO_FINAL_ACK, times=-1)], retry_s=0.03) as mock,
        connect(mock.url) as link,
    ):
        with pytest.raises(UploadError, match="no MISSION_ACK after the last item"):
            upload_and_verify(link, mission, timeouts=FAST)
        assert mock.completed >= 1  # it did store it: the client still did not claim success


def test_random_loss_20_percent_300_items():
    """20 % loss each way: a 300-item mission uploads and verifies.

    At 20 % each way a round trip succeeds 64 % of the time, so 5 retries leave 0.36**6 = 0.2 %
    per item: 1 in 2 downloads of 300 items would fail on one item. Lossy links need more
    retries (``Timeouts.retries`` / ``--retries``); 10 give 0.36**11 = 1e-5 per item.
    """
    firmware = "ardupilot"  # legacy MISSION_REQUEST, home slot, non-INT frames on the way back
    mission = make_mission(firmware, 300)
    t = replace(FAST, item_s=0.02, retries=10)
    with (
        MockAutopilot(
            firmware=firmware,
            failures=[Failure(FailureMode.RANDOM_LOSS, loss_pct=20.0)],
            retry_s=0.015,
            seed=20,
            heartbeat_hz=5.0,
        ) as mock,
        connect(mock.url) as link,
    ):
        rep = upload_and_verify(link, mission, timeouts=t)
        assert rep.verified and rep.items == len(mission.wire_items())
        assert mission_differences(mission.wire_items(), mock.mission, firmware) == []
        # The loss really happened: the vehicle had to ask again for items.
        assert mock.count("MISSION_ITEM_INT") > len(mission.wire_items())


RESULTS = [c for c in mavlink.enums["MAV_MISSION_RESULT"] if 0 < c < 16]


@pytest.mark.parametrize("code", RESULTS, ids=lambda c: mavlink.enums["MAV_MISSION_RESULT"][c].name)
def test_every_mission_result_is_a_named_error(code):
    """Each MAV_MISSION_RESULT error answered to an item fails the upload with its name (and the item, when final)."""
    mission = make_mission("px4", 6)
    name = mavlink.enums["MAV_MISSION_RESULT"][code].name
    with (
        MockAutopilot(
            firmware="px4", failures=[Failure(FailureMode.ERROR_ACK, times=-1, at_item=2, result=code)], retry_s=0.03
        ) as mock,
        connect(mock.url) as link,
    ):
        with pytest.raises(UploadError) as exc:
            upload_and_verify(link, mission, timeouts=FAST)
    msg = str(exc.value)
    assert name in msg and "sysid 1" in msg
    if code not in (mavlink.MAV_MISSION_OPERATION_CANCELLED, mavlink.MAV_MISSION_INVALID_SEQUENCE):
        assert "item 2 (MAV_CMD_NAV_WAYPOINT" in msg
        assert mock.count("MISSION_COUNT") == 1  # a real error is not retried
    else:
        assert "after 2 attempts" in msg  # restarted, then given up
