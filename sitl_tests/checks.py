"""Independent checks of the SITL tests: exported files read with pymavlink's own loader,
compared with what a plain pymavlink download returned."""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil, mavwp  # noqa: E402

from uavplan.link.storage import stored_item  # noqa: E402
from uavplan.missions.items import POSITIONAL_COMMANDS, MissionItem  # noqa: E402

m = mavutil.mavlink


def file_items(path: Path, firmware: str) -> list[MissionItem]:
    """A .waypoints file as the vehicle's seq numbering sees it (pymavlink's mavwp loader).

    Line 0 is home: ArduPilot's seq 0 too, on PX4 no item at all.
    """
    wp = mavwp.MAVWPLoader()
    wp.load(str(path))
    out = []
    for i in range(wp.count()):
        w = wp.wp(i)
        out.append(
            MissionItem(
                seq=i,
                command=w.command,
                frame=w.frame,
                param1=w.param1,
                param2=w.param2,
                param3=w.param3,
                param4=w.param4,
                x_lat=w.x,
                y_lon=w.y,
                z_m=w.z,
                autocontinue=w.autocontinue,
            )
        )
    if firmware == "px4":
        out = [MissionItem(**{**it.__dict__, "seq": it.seq - 1}) for it in out[1:]]
    return out


def _num_eq(a: float, b: float, tol: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= tol


def compare_download(file: list[MissionItem], got: list[dict], firmware: str) -> list[str]:
    """Item-by-item differences between an exported file and a plain download (empty = equal).

    Positions to 1e-7°, altitudes to 1 cm; parameters as the firmware keeps them (recorded in
    tests/data/autopilots/, uavplan.link.storage); ArduPilot's seq 0 is the vehicle's own home.
    """
    if len(file) != len(got):
        return [f"count: file {len(file)}, vehicle {len(got)}"]
    out = []
    first = 1 if firmware == "ardupilot" else 0
    for f, g in list(zip(file, got))[first:]:
        want = stored_item(f, firmware)
        bad = []
        if g["command"] != f.command:
            bad.append(f"command {f.command} != {g['command']}")
        if abs(round(f.x_lat * 1e7) - g["x"]) > 1 or abs(round(f.y_lon * 1e7) - g["y"]) > 1:
            bad.append(f"position {f.x_lat:.7f},{f.y_lon:.7f} != {g['x'] / 1e7:.7f},{g['y'] / 1e7:.7f}")
        if not _num_eq(f.z_m, g["z"], 0.01):
            bad.append(f"z {f.z_m} != {g['z']}")
        if f.command in POSITIONAL_COMMANDS and want.frame != g["frame"]:
            bad.append(f"frame {f.frame} (kept as {want.frame}) != {g['frame']}")
        for k in ("param1", "param2", "param3", "param4"):
            if not _num_eq(getattr(want, k), g[k], 1e-5 * max(1.0, abs(g[k]) if math.isfinite(g[k]) else 1.0)):
                bad.append(f"{k} {getattr(f, k)} (kept as {getattr(want, k)}) != {g[k]}")
        if bad:
            out.append(f"seq {f.seq}: " + "; ".join(bad))
    return out


class Telemetry:
    """A plain pymavlink listener: MISSION_ITEM_REACHED stamped with the vehicle's time_boot_ms."""

    def __init__(self, gcs) -> None:
        self.g = gcs
        self.boot_ms = 0
        self.reached: list[tuple[int, float]] = []  # (seq, time_boot_s), de-duplicated
        self.statustext: list[str] = []
        self.armed = False
        self.landed_state = None
        self._hb = 0.0

    def request_streams(self, hz: int = 10) -> None:
        c = self.g.c
        c.mav.request_data_stream_send(*self.g.target, m.MAV_DATA_STREAM_ALL, hz, 1)
        for msg_id in (m.MAVLINK_MSG_ID_SYSTEM_TIME, m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, m.MAVLINK_MSG_ID_EXTENDED_SYS_STATE):
            c.mav.command_long_send(*self.g.target, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 1e6 / hz, 0, 0, 0, 0, 0)

    def pump(self, seconds: float) -> None:
        """Read telemetry for ``seconds``, sending a GCS heartbeat every second as a ground station
        does (PX4 declares the data link lost without one and starts its failsafe)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if time.monotonic() - self._hb >= 1.0:
                self.g.c.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self._hb = time.monotonic()
            msg = self.g.c.recv_match(blocking=True, timeout=0.1)
            if msg is None or msg.get_srcSystem() != self.g.target[0]:
                continue
            self.on(msg)

    def arm(self, prepare, seconds: float, who: str) -> None:
        """Arm, retrying (after ``prepare()``, e.g. a mode change) until the pre-arm checks pass."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            prepare()
            if command(self.g, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED:
                return
            self.pump(1.0)
        raise AssertionError(f"{who} would not arm: " + " | ".join(self.statustext[-5:]))

    def follow(self, wall_limit_s: float, stall_s: float | None = None) -> None:
        """Read telemetry until the vehicle disarms after flying (the final LAND), no item is
        reached for ``stall_s`` simulated seconds, or ``wall_limit_s`` of wall time pass."""
        end = time.monotonic() + wall_limit_s
        seen_air = False
        while time.monotonic() < end:
            self.pump(1.0)
            seen_air = seen_air or len(self.reached) > 1
            if seen_air and not self.armed:
                return
            if stall_s is not None and self.reached and self.boot_ms / 1000.0 - self.reached[-1][1] > stall_s:
                return

    def on(self, msg) -> None:
        t = msg.get_type()
        tb = getattr(msg, "time_boot_ms", None)
        if tb is not None and t != "MISSION_ITEM_REACHED":
            self.boot_ms = max(self.boot_ms, tb)
        if t == "MISSION_ITEM_REACHED":
            # PX4 repeats the last one about once a second: keep only a change of item.
            if not self.reached or self.reached[-1][0] != msg.seq:
                self.reached.append((msg.seq, self.boot_ms / 1000.0))
        elif t == "STATUSTEXT":
            self.statustext.append(msg.text)
        elif t == "HEARTBEAT" and msg.autopilot != m.MAV_AUTOPILOT_INVALID:
            self.armed = bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
        elif t == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state


def command(gcs, cmd: int, *params: float, timeout: float = 3.0) -> int | None:
    """COMMAND_LONG and its COMMAND_ACK result (None when no ack came)."""
    p = list(params) + [0.0] * (7 - len(params))
    gcs.c.mav.command_long_send(*gcs.target, cmd, 0, *p)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        msg = gcs.c.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
        if msg is not None and msg.command == cmd:
            return msg.result
    return None


def revisits(reached: list[tuple[int, float]], seq_site: dict[int, int]) -> dict[int, float]:
    """Each site's longest time between two consecutive visits, from (seq, time) of reached items."""
    visits: dict[int, list[float]] = {}
    for seq, t in reached:
        if seq in seq_site:
            visits.setdefault(seq_site[seq], []).append(t)
    return {site: max(b - a for a, b in zip(ts, ts[1:])) for site, ts in visits.items() if len(ts) > 1}
