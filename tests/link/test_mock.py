"""The mock autopilot seen through plain pymavlink (not uavplan's client): the behaviour real vehicles show."""

from __future__ import annotations

import time

import pytest

from uavplan.link import _mav  # noqa: F401  (MAVLink 2 before mavutil connections are made)
from uavplan.link.mock import MockAutopilot
from pymavlink import mavutil

m = mavutil.mavlink


@pytest.fixture
def gcs():
    conns = []

    def make(mock):
        c = mavutil.mavlink_connection(mock.url, source_system=250, source_component=190)
        conns.append(c)
        c.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        return c

    yield make
    for c in conns:
        c.close()


def _recv(c, types, timeout=2.0, cond=lambda msg: True):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = c.recv_match(type=types, blocking=True, timeout=0.1)
        if msg is not None and cond(msg):
            return msg
    return None


@pytest.mark.parametrize(
    "firmware, autopilot, req_type",
    [
        ("px4", m.MAV_AUTOPILOT_PX4, "MISSION_REQUEST_INT"),
        ("ardupilot", m.MAV_AUTOPILOT_ARDUPILOTMEGA, "MISSION_REQUEST"),
    ],
)
def test_heartbeat_and_request_kind(gcs, firmware, autopilot, req_type):
    """Heartbeat says quadrotor + the firmware's autopilot; a count is answered with its request message for seq 0."""
    with MockAutopilot(firmware=firmware, sysid=5) as mock:
        c = gcs(mock)
        hb = _recv(c, "HEARTBEAT")
        assert hb is not None and hb.type == m.MAV_TYPE_QUADROTOR and hb.autopilot == autopilot
        assert hb.get_srcSystem() == 5
        c.mav.mission_count_send(5, 1, 3, m.MAV_MISSION_TYPE_MISSION)
        req = _recv(c, ["MISSION_REQUEST", "MISSION_REQUEST_INT"])
        assert req is not None and req.get_type() == req_type and req.seq == 0
        assert req.target_system == 250  # answers the sender


def test_vehicle_rerequests_after_timeout(gcs):
    """A vehicle asks again for an item that does not come (its own retry timer)."""
    with MockAutopilot(firmware="px4", retry_s=0.05) as mock:
        c = gcs(mock)
        c.mav.mission_count_send(1, 1, 2, m.MAV_MISSION_TYPE_MISSION)
        seen = 0
        deadline = time.monotonic() + 1.0
        while seen < 3 and time.monotonic() < deadline:
            if _recv(c, "MISSION_REQUEST_INT", timeout=0.3, cond=lambda r: r.seq == 0) is not None:
                seen += 1
        assert seen >= 3


def test_capacity_and_download_of_empty_ardupilot(gcs):
    """Too many items: NO_SPACE; an empty ArduPilot still reports its home slot (count 1, at 0,0,0)."""
    with MockAutopilot(firmware="ardupilot", capacity=5) as mock:
        c = gcs(mock)
        c.mav.mission_count_send(1, 1, 6, m.MAV_MISSION_TYPE_MISSION)
        ack = _recv(c, "MISSION_ACK")
        assert ack is not None and ack.type == m.MAV_MISSION_NO_SPACE
        c.mav.mission_request_list_send(1, 1, m.MAV_MISSION_TYPE_MISSION)
        cnt = _recv(c, "MISSION_COUNT")
        assert cnt is not None and cnt.count == 1
        c.mav.mission_request_int_send(1, 1, 0, m.MAV_MISSION_TYPE_MISSION)
        it = _recv(c, "MISSION_ITEM_INT")
        assert it is not None and (it.x, it.y, it.z) == (0, 0, 0)


def test_param_list_and_set(gcs):
    """PARAM_REQUEST_LIST returns every parameter with its count and index; PARAM_SET answers with PARAM_VALUE."""
    with MockAutopilot(firmware="ardupilot") as mock:
        c = gcs(mock)
        c.mav.param_request_list_send(1, 1)
        names = set()
        total = None
        while True:
            pv = _recv(c, "PARAM_VALUE", timeout=0.5)
            if pv is None:
                break
            names.add(pv.param_id if isinstance(pv.param_id, str) else pv.param_id.decode())
            total = pv.param_count
        assert {"MIS_OPTIONS", "DISARM_DELAY"} <= names and total == len(names)
        c.mav.param_set_send(1, 1, b"MIS_OPTIONS", 4.0, m.MAV_PARAM_TYPE_INT16)
        pv = _recv(c, "PARAM_VALUE", cond=lambda p: "MIS_OPTIONS" in str(p.param_id))
        assert pv is not None and pv.param_value == 4.0
        assert mock.param("MIS_OPTIONS") == 4
        c.mav.param_set_send(1, 1, b"NO_SUCH", 1.0, m.MAV_PARAM_TYPE_REAL32)
        assert _recv(c, "PARAM_VALUE", timeout=0.3, cond=lambda p: "NO_SUCH" in str(p.param_id)) is None


def test_messages_for_other_systems_are_ignored(gcs):
    """A count addressed to another sysid is not acted on (several vehicles share a link)."""
    with MockAutopilot(firmware="px4", sysid=1) as mock:
        c = gcs(mock)
        c.mav.mission_count_send(2, 1, 3, m.MAV_MISSION_TYPE_MISSION)
        assert _recv(c, ["MISSION_REQUEST_INT", "MISSION_ACK"], timeout=0.3) is None
        assert mock.transfers == 0 and mock.count("MISSION_COUNT") == 0


def test_records_what_it_received(gcs):
    """Every accepted message is recorded with its type, fields and sender."""
    with MockAutopilot(firmware="px4") as mock:
        c = gcs(mock)
        c.mav.mission_clear_all_send(1, 1, m.MAV_MISSION_TYPE_MISSION)
        assert _recv(c, "MISSION_ACK") is not None
        rec = [r for r in mock.received if r.type == "MISSION_CLEAR_ALL"]
        assert len(rec) == 1 and rec[0].src == (250, 190) and rec[0].fields["target_system"] == 1
