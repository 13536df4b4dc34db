"""Commands to a vehicle, each acknowledged: arm, disarm, a flight mode, start the mission.

``command`` sends one COMMAND_LONG and waits for the vehicle's COMMAND_ACK of that command. It
resends on silence (with the ``confirmation`` field counted up, as MAVLink asks), waits on
``MAV_RESULT_IN_PROGRESS``, and retries ``TEMPORARILY_REJECTED`` after a pause. A DENIED, FAILED or
UNSUPPORTED answer ends it. It returns a ``CommandResult`` and never raises for a refusal: the
caller decides, and the patrol reports every result.

The flight modes are the firmwares' own numbers. ArduCopter's ``custom_mode`` is the mode number
(GUIDED 4, AUTO 3, LOITER 5, RTL 6, LAND 9, BRAKE 17). PX4's is a main mode and a sub mode; AUTO
(4) has MISSION 4, LOITER ("Hold") 3, RTL 5 and LAND 6. Both are set with MAV_CMD_DO_SET_MODE
(param1 MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), which ArduCopter 4.5 and PX4 1.16 both acknowledge.
How each firmware starts a mission from the ground is in ``start_sortie``; docs/PATROL.md says
what was measured on the SITL builds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from uavplan.errors import LinkError
from uavplan.link._mav import mavlink
from uavplan.link.connection import Link

ARDUPILOT_MODES = {"STABILIZE": 0, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9, "BRAKE": 17}
PX4_MODES = {"MISSION": (4, 4), "HOLD": (4, 3), "RTL": (4, 5), "LAND": (4, 6), "TAKEOFF": (4, 2)}


@dataclass(frozen=True)
class CommandResult:
    """What the vehicle answered: ``result`` a MAV_RESULT (None: no answer), after ``tries`` sends."""

    command: str
    result: int | None
    tries: int
    seconds: float

    @property
    def accepted(self) -> bool:
        return self.result == mavlink.MAV_RESULT_ACCEPTED

    @property
    def text(self) -> str:
        if self.result is None:
            return f"{self.command}: no answer after {self.tries} tries ({self.seconds:.1f} s)"
        entry = mavlink.enums["MAV_RESULT"].get(self.result)
        name = entry.name.removeprefix("MAV_RESULT_") if entry is not None else f"result {self.result}"
        return f"{self.command}: {name}" + (f" after {self.tries} tries" if self.tries > 1 else "")


def command_name(cmd: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(cmd)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else f"command {cmd}"


def command(
    link: Link,
    target: tuple[int, int],
    cmd: int,
    *params: float,
    tries: int = 3,
    ack_s: float = 1.5,
    busy_s: float = 10.0,
    rejected_pause_s: float = 1.0,
    name: str | None = None,
    total_s: float = 30.0,
) -> CommandResult:
    """Send COMMAND_LONG ``cmd`` with ``params`` (up to 7) to ``target`` and wait for its COMMAND_ACK (module docstring).

    Never longer than ``total_s`` in all (a vehicle answering IN_PROGRESS forever); a link that fails is no answer."""
    p = [float(x) for x in params] + [0.0] * (7 - len(params))
    label = name or command_name(cmd)
    t0 = time.monotonic()
    sent = 0
    result: int | None = None
    end = t0 + total_s
    with link.inbox(target[0], target[1], types=("COMMAND_ACK",)) as box:
        box.drain()
        while sent < tries and time.monotonic() < end:
            try:
                link.send(
                    link.mav.command_long_encode(
                        target[0], target[1], cmd, min(sent, 255), p[0], p[1], p[2], p[3], p[4], p[5], p[6]
                    )
                )
            except LinkError:
                return CommandResult(label, None, sent + 1, time.monotonic() - t0)
            sent += 1
            deadline = min(end, time.monotonic() + ack_s)
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                try:
                    msg = box.get(("COMMAND_ACK",), timeout=left)
                except LinkError:
                    return CommandResult(label, None, sent, time.monotonic() - t0)
                if msg is None:
                    break
                if msg.command != cmd:
                    continue
                result = int(msg.result)
                if result == mavlink.MAV_RESULT_IN_PROGRESS:
                    deadline = min(end, time.monotonic() + busy_s)
                    continue
                break
            if result is None:
                continue  # silence: send again
            if result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED and sent < tries:
                time.sleep(rejected_pause_s)
                result = None
                continue
            break
    return CommandResult(label, result, sent, time.monotonic() - t0)


def mode_numbers(firmware: str, mode: str) -> tuple[float, float]:
    """(param2, param3) of MAV_CMD_DO_SET_MODE for ``mode`` on ``firmware``."""
    m = mode.upper()
    if firmware == "px4":
        if m not in PX4_MODES:
            raise LinkError(f"PX4 mode {mode!r} is not one uavplan sets (known: {', '.join(PX4_MODES)})")
        return float(PX4_MODES[m][0]), float(PX4_MODES[m][1])
    if m not in ARDUPILOT_MODES:
        raise LinkError(f"ArduCopter mode {mode!r} is not one uavplan sets (known: {', '.join(ARDUPILOT_MODES)})")
    return float(ARDUPILOT_MODES[m]), 0.0


def set_mode(link: Link, target: tuple[int, int], firmware: str, mode: str, **kw) -> CommandResult:
    """Switch to flight mode ``mode`` (e.g. "AUTO", "GUIDED" on ArduCopter; "MISSION", "HOLD" on PX4)."""
    a, b = mode_numbers(firmware, mode)
    return command(
        link,
        target,
        mavlink.MAV_CMD_DO_SET_MODE,
        mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        a,
        b,
        name=f"mode {mode.upper()}",
        **kw,
    )


def arm(link: Link, target: tuple[int, int], on: bool = True, **kw) -> CommandResult:
    """Arm (``on``) or disarm. A refusal (pre-arm checks) comes back as DENIED or FAILED, not raised."""
    return command(link, target, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if on else 0.0, name="arm" if on else "disarm", **kw)


def mission_start(link: Link, target: tuple[int, int], first: int = 0, last: int = 0, **kw) -> CommandResult:
    """MAV_CMD_MISSION_START from item ``first`` (0 and 0: the whole mission, from its current item on PX4)."""
    return command(link, target, mavlink.MAV_CMD_MISSION_START, float(first), float(last), name="mission start", **kw)


def set_current_item(link: Link, target: tuple[int, int], seq: int) -> CommandResult:
    """MISSION_SET_CURRENT ``seq``, confirmed by the vehicle's MISSION_CURRENT (``uavplan.link.set_current``), as a
    ``CommandResult`` (ACCEPTED, or FAILED with no answer)."""
    from uavplan.errors import UavplanError
    from uavplan.link.mission_protocol import set_current

    t0 = time.monotonic()
    try:
        set_current(link, seq, target)
        return CommandResult(f"current item {seq}", mavlink.MAV_RESULT_ACCEPTED, 1, time.monotonic() - t0)
    except UavplanError:
        return CommandResult(f"current item {seq}", None, 1, time.monotonic() - t0)


def start_sortie(link: Link, target: tuple[int, int], firmware: str, **kw) -> list[CommandResult]:
    """Take off on the mission from the ground, from its first item, each step acknowledged; the results in order
    (the last one failed when the list stops short of the end).

    Measured on the SITL builds (docs/PATROL.md, "What the autopilots do"):

    - ArduCopter 4.5.6: GUIDED, current item 1, arm, AUTO, MISSION_START. It does not arm in AUTO
      with the default AUTO_OPTIONS. After a landing it rewinds its mission to the take-off (item 2),
      so without "current item 1" a relaunch skips the DO_CHANGE_SPEED and flies at WPNAV_SPEED.
      After a reboot, arming is refused ("Need Position Estimate") for about 40 s while the EKF
      settles; the patrol retries.
    - PX4 1.16: current item 0, MISSION, arm. Armed in mission mode, it takes off on the mission.
      After a reboot its current item is still the final LAND, so without "current item 0" it
      arms, finishes at once ("Mission finished, landed") and disarms on the ground.
    """
    steps = (
        [
            lambda: set_current_item(link, target, 0),
            lambda: set_mode(link, target, firmware, "MISSION", **kw),
            lambda: arm(link, target, True, **kw),
        ]
        if firmware == "px4"
        else [
            lambda: set_mode(link, target, firmware, "GUIDED", **kw),
            lambda: set_current_item(link, target, 1),
            lambda: arm(link, target, True, **kw),
            lambda: set_mode(link, target, firmware, "AUTO", **kw),
            lambda: mission_start(link, target, 0, 0, **kw),
        ]
    )
    out: list[CommandResult] = []
    for step in steps:
        r = step()
        out.append(r)
        if not r.accepted:
            break
    return out


__all__ = [
    "ARDUPILOT_MODES",
    "CommandResult",
    "PX4_MODES",
    "arm",
    "command",
    "command_name",
    "mission_start",
    "mode_numbers",
    "set_current_item",
    "set_mode",
    "start_sortie",
]
