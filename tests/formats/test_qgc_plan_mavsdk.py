"""Independent reader: MAVSDK (PyPI mavsdk 4.x, bundled libcmavsdk) imports our .plan files to the same items.

MAVSDK's importer needs a discovered autopilot, so each test runs a tiny heartbeat sender
(pymavlink, loopback UDP) with the autopilot type of the firmware. MAVSDK's own quirks are
asserted as such (docs/FORMATS.md lists them): the heartbeat's autopilot type, not the file,
decides whether a home item is inserted; the home it inserts uses MAV_FRAME_GLOBAL_INT; the
first item comes back with current = 1; and a DO_JUMP's param1 is copied raw from the file
(a QGC doJumpId), which is one more than the PX4 sequence number it means.
"""

from __future__ import annotations

import asyncio
import math
import socket
import threading
from dataclasses import replace
from pathlib import Path

import pytest

mavsdk_asyncio = pytest.importorskip("mavsdk.asyncio")

from pymavlink import mavutil  # noqa: E402

from uavplan.missions.formats.qgc_plan import write_plan  # noqa: E402
from uavplan.missions.items import Mission, MissionItem, build_mission  # noqa: E402

from tests.helpers import GOLDEN

M = mavutil.mavlink
AUTOPILOT = {"px4": M.MAV_AUTOPILOT_PX4, "ardupilot": M.MAV_AUTOPILOT_ARDUPILOTMEGA}


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Heartbeats:
    """Send HEARTBEATs of one autopilot type to 127.0.0.1:port every 50 ms until stopped."""

    def __init__(self, port: int, autopilot: int):
        self.port, self.autopilot = port, autopilot
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{self.port}", source_system=1, source_component=1)
        try:
            while not self._stop.is_set():
                conn.mav.heartbeat_send(M.MAV_TYPE_QUADROTOR, self.autopilot, 0, 0, M.MAV_STATE_STANDBY)
                self._stop.wait(0.05)
        finally:
            conn.close()

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(timeout=2)


def mavsdk_import(paths: list[Path], autopilot: str) -> list[list]:
    """Import each .plan with MAVSDK connected to a fake ``autopilot``; return its mission items."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync

    port = _free_udp_port()

    async def run() -> list[list]:
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(cfg) as sdk:
            await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = await sdk.first_autopilot(timeout_s=10.0)
            assert system is not None, "MAVSDK discovered no autopilot on loopback"
            mr = MissionRawAsync(system)
            return [list((await mr.import_qgroundcontrol_mission(str(p))).mission_items) for p in paths]

    with Heartbeats(port, AUTOPILOT[autopilot]):
        return asyncio.run(asyncio.wait_for(run(), timeout=30))


def _f32_eq(got: float, want: float) -> bool:
    if math.isnan(want):
        return math.isnan(got)
    return abs(got - want) <= 1e-6 * max(1.0, abs(want))


def assert_same(sdk_items: list, ours: list[MissionItem], skip_current_of_first: bool = True) -> None:
    assert len(sdk_items) == len(ours)
    for k, (s, o) in enumerate(zip(sdk_items, ours)):
        assert (s.seq, s.command, s.frame, s.autocontinue, s.mission_type) == (
            o.seq,
            o.command,
            o.frame,
            o.autocontinue,
            o.mission_type,
        ), k
        for got, want in zip((s.param1, s.param2, s.param3, s.param4), (o.param1, o.param2, o.param3, o.param4)):
            assert _f32_eq(got, want), (k, got, want)
        if o.frame == M.MAV_FRAME_MISSION:
            assert (s.x, s.y) == (0, 0)
        else:
            assert (s.x, s.y) == (o.x_int, o.y_int), k  # degE7: exact, i.e. within 1e-7 deg
        assert _f32_eq(s.z, o.z_m)


VARIANTS = [({}, "sortie"), ({"swap": "continuous", "cycles": 2}, "continuous"), ({"ret": "rtl", "hold_s": 2.0}, "rtl")]


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_mavsdk_imports_our_plans_to_the_same_items(tiny_plan_and_scenario, tmp_path, firmware):
    """MAVSDK reads our .plan files (fresh and golden) to our wire items: commands, frames, params, degE7 positions."""
    plan, scen = tiny_plan_and_scenario
    missions = [build_mission(plan, scen, 1, firmware, **kw) for kw, _ in VARIANTS]
    paths = [write_plan(tmp_path / f"{name}.plan", m) for m, (_, name) in zip(missions, VARIANTS)]
    paths.append(GOLDEN / "tiny-sortie" / f"uav1-{firmware}.plan")
    missions.append(missions[0])
    for sdk, m in zip(mavsdk_import(paths, firmware), missions):
        wire = m.wire_items()
        if firmware == "ardupilot":
            # quirk: MAVSDK inserts home itself (from plannedHomePosition) in MAV_FRAME_GLOBAL_INT
            home = sdk[0]
            assert (home.seq, home.command, home.frame) == (0, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_INT)
            assert (home.x, home.y) == (wire[0].x_int, wire[0].y_int) and _f32_eq(home.z, m.home[2])
            sdk, wire = sdk[1:], wire[1:]
        # quirk: MAVSDK marks the first mission item current
        assert sdk[0].current == 1 and all(s.current == 0 for s in sdk[1:])
        assert_same(sdk, wire)


def _with_jump(m: Mission) -> tuple[Mission, int, int]:
    off = 1 if m.firmware == "ardupilot" else 0
    target = next(i for i, it in enumerate(m.items) if it.command == M.MAV_CMD_NAV_WAYPOINT)
    jump = MissionItem(seq=0, command=M.MAV_CMD_DO_JUMP, frame=M.MAV_FRAME_MISSION, param1=float(target + off), param2=3.0)
    items = list(m.items)
    items.insert(len(items) - 1, jump)
    jm = replace(m, items=tuple(replace(it, seq=i) for i, it in enumerate(items)))
    return jm, len(items) - 2 + off, target + off  # wire seq of the jump, of its target


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_mavsdk_do_jump_index_quirk(tiny_plan_and_scenario, tmp_path, firmware):
    """MAVSDK copies a DO_JUMP's doJumpId raw: right for ArduPilot (home shifts by one), one too high on PX4."""
    plan, scen = tiny_plan_and_scenario
    m, jump_seq, target_seq = _with_jump(build_mission(plan, scen, 1, firmware))
    (sdk,) = mavsdk_import([write_plan(tmp_path / "jump.plan", m)], firmware)
    jump = sdk[jump_seq]
    assert jump.command == M.MAV_CMD_DO_JUMP and jump.param2 == 3.0
    if firmware == "px4":
        assert jump.param1 == target_seq + 1  # the quirk: a PX4 upload via MAVSDK would jump one item late
    else:
        assert jump.param1 == target_seq


def test_mavsdk_home_follows_the_heartbeat_not_the_file(tiny_plan_and_scenario, tmp_path):
    """A PX4 .plan (firmwareType 12) imported while an ArduPilot heartbeat is seen still gets a home at seq 0."""
    plan, scen = tiny_plan_and_scenario
    m = build_mission(plan, scen, 1, "px4")
    (sdk,) = mavsdk_import([write_plan(tmp_path / "px4.plan", m)], "ardupilot")
    assert len(sdk) == len(m.items) + 1 and sdk[0].frame == M.MAV_FRAME_GLOBAL_INT
