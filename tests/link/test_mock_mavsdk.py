"""The mock is faithful enough for MAVSDK (Python mavsdk 4.x, C++ core): its mission_raw uploads and downloads work."""

from __future__ import annotations

import asyncio

import pytest

mavsdk = pytest.importorskip("mavsdk", reason="mavsdk 4.x (test extra) is not installed")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync  # noqa: E402
from mavsdk.plugins.mission_raw import mission_raw as mr  # noqa: E402

from uavplan.link import Timeouts, connect, download_mission, mission_differences, upload_and_verify  # noqa: E402
from uavplan.link._mav import mavlink  # noqa: E402
from uavplan.link.mock import MockAutopilot  # noqa: E402
from uavplan.missions.items import Mission, MissionItem  # noqa: E402

FAST = Timeouts(count_s=0.3, item_s=0.1, ack_s=0.3, attempts=2, param_s=0.2, heartbeat_s=3.0)
REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def mission(firmware: str) -> Mission:
    items = [MissionItem(seq=0, command=mavlink.MAV_CMD_NAV_TAKEOFF, frame=REL, x_lat=47.3977419, y_lon=8.5455938, z_m=20)]
    for i in range(1, 9):
        items.append(
            MissionItem(
                seq=i,
                command=mavlink.MAV_CMD_NAV_WAYPOINT,
                frame=REL,
                x_lat=47.3977419 + i * 1.1111e-4,
                y_lon=8.5455938 - i * 2.2222e-5,
                z_m=20 + 0.25 * i,
            )
        )
    items.append(
        MissionItem(
            seq=9, command=mavlink.MAV_CMD_NAV_DELAY, frame=mavlink.MAV_FRAME_MISSION, param1=15, param2=-1, param3=-1, param4=-1
        )
    )
    items.append(MissionItem(seq=10, command=mavlink.MAV_CMD_NAV_LAND, frame=REL, x_lat=47.3977419, y_lon=8.5455938))
    return Mission(uav_id=1, firmware=firmware, home=(47.3977419, 8.5455938, 488.0), items=tuple(items))


def to_raw(it: MissionItem):
    return mr.MissionItem(
        seq=it.seq,
        frame=it.frame,
        command=it.command,
        current=1 if it.seq == 0 else 0,
        autocontinue=it.autocontinue,
        param1=it.param1,
        param2=it.param2,
        param3=it.param3,
        param4=it.param4,
        x=it.x_int,
        y=it.y_int,
        z=it.z_m,
        mission_type=it.mission_type,
    )


def from_raw(r) -> MissionItem:
    return MissionItem(
        seq=r.seq,
        command=r.command,
        frame=r.frame,
        param1=r.param1,
        param2=r.param2,
        param3=r.param3,
        param4=r.param4,
        x_lat=r.x / 1e7,
        y_lon=r.y / 1e7,
        z_m=r.z,
        autocontinue=r.autocontinue,
        current=r.current,
        mission_type=r.mission_type,
    )


async def _with_mavsdk(port: int, job):
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as sdk:
        await sdk.add_any_connection(f"udpout://127.0.0.1:{port}")
        system = await sdk.first_autopilot(timeout_s=5.0)
        assert system is not None, "MAVSDK discovered no autopilot on the mock"
        return await job(MissionRawAsync(system))


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_mavsdk_uploads_uavplan_downloads(firmware):
    """MAVSDK's mission_raw upload lands in the mock; uavplan's download reads back the same items."""
    m = mission(firmware)
    wire = m.wire_items()
    with MockAutopilot(firmware=firmware) as mock:

        async def job(raw):
            await raw.upload_mission([to_raw(it) for it in wire])

        asyncio.run(_with_mavsdk(mock.port, job))
        assert mock.completed == 1
        with connect(mock.url) as link:
            got = download_mission(link, timeouts=FAST)
    assert mission_differences(wire, got, firmware) == []


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_uavplan_uploads_mavsdk_downloads(firmware):
    """uavplan uploads and verifies; MAVSDK's mission_raw download of the mock returns the same items."""
    m = mission(firmware)
    wire = m.wire_items()
    with MockAutopilot(firmware=firmware, home=m.home) as mock:
        with connect(mock.url) as link:
            assert upload_and_verify(link, m, timeouts=FAST).verified

        async def job(raw):
            return await raw.download_mission()

        got = [from_raw(r) for r in asyncio.run(_with_mavsdk(mock.port, job))]
    assert len(got) == len(wire)
    assert mission_differences(wire, got, firmware) == []
    if firmware == "ardupilot":
        assert (got[0].x_lat, got[0].y_lon) == pytest.approx(m.home[:2])  # the vehicle's home at seq 0


def test_mavsdk_clear_and_set_current():
    """MAVSDK's clear and set-current work against the mock (the commands real GCSs send)."""
    m = mission("px4")
    with MockAutopilot(firmware="px4") as mock:
        with connect(mock.url) as link:
            upload_and_verify(link, m, timeouts=FAST)

        async def job(raw):
            await raw.download_mission()  # MAVSDK only accepts indices of a mission it knows
            await raw.set_current_mission_item(4)
            cur = mock.current_seq
            await raw.clear_mission()
            return cur

        assert asyncio.run(_with_mavsdk(mock.port, job)) == 4
        assert mock.mission == []
