"""Vehicle parameters over MAVLink: read, set and confirm (PARAM_REQUEST_READ / PARAM_SET / PARAM_VALUE)."""

from __future__ import annotations

import time
from typing import Iterable

from uavplan.errors import UavplanError, UploadError
from uavplan.link import _mav
from uavplan.link._mav import f32
from uavplan.link.connection import Inbox, Link
from uavplan.link.options import DEFAULT_TIMEOUTS, Timeouts
from uavplan.link.target import TargetSpec, target_pair, vehicle_label
from uavplan.link.verify import values_close

# ArduPilot parameters that are bitmasks: the uploader ORs a mission's bits into the vehicle's value.
BITMASK_PARAMS = ("MIS_OPTIONS",)


def _bytewise(link: Link, target: tuple[int, int], firmware: str | None) -> bool:
    """PX4 sends integer parameters bytewise in the float field (ArduPilot casts them)."""
    if firmware is None:
        for v in link.vehicles():
            if v.sysid == target[0] and v.compid == target[1]:
                firmware = v.firmware
    return firmware == "px4"


def get_param(
    link: Link,
    name: str,
    target: TargetSpec = None,
    firmware: str | None = None,
    timeouts: Timeouts = DEFAULT_TIMEOUTS,
) -> tuple[float, int]:
    """``(value, MAV_PARAM_TYPE)`` of parameter ``name`` (PARAM_REQUEST_READ with retries)."""
    t = timeouts
    tgt = target_pair(link, target, t.heartbeat_s)
    bytewise = _bytewise(link, tgt, firmware)
    msg = link.mav.param_request_read_encode(
        target_system=tgt[0], target_component=tgt[1], param_id=name.encode("ascii"), param_index=-1
    )
    with link.inbox(tgt[0], tgt[1], types=("PARAM_VALUE",)) as box:
        for _ in range(t.retries + 1):
            link.send(msg)
            pv = _wait_param(box, name, t.param_s)
            if pv is not None:
                return _mav.decode_param(pv.param_value, pv.param_type, bytewise), pv.param_type
    raise UploadError(f"{vehicle_label(tgt)}: has no parameter {name} (no PARAM_VALUE after {t.retries + 1} requests)")


def _wait_param(box: Inbox, name: str, timeout: float):
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        pv = box.get(("PARAM_VALUE",), timeout=left)
        if pv is None:
            return None
        if _mav.param_id_str(pv.param_id) == name:
            return pv


def set_params(
    link: Link,
    params: dict[str, float] | Iterable[tuple[str, float]],
    target: TargetSpec = None,
    firmware: str | None = None,
    timeouts: Timeouts = DEFAULT_TIMEOUTS,
) -> dict[str, float]:
    """Set each parameter and confirm it from the vehicle's PARAM_VALUE; returns the values read back.

    The type is read from the vehicle first (PARAM_REQUEST_READ), so an unknown name fails
    before anything is written.
    """
    t = timeouts
    tgt = target_pair(link, target, t.heartbeat_s)
    items = list(params.items()) if isinstance(params, dict) else list(params)
    bytewise = _bytewise(link, tgt, firmware)
    out: dict[str, float] = {}
    for name, value in items:
        if len(name) > 16:
            raise UavplanError(f"parameter {name}: names have at most 16 characters")
        _, ptype = get_param(link, name, tgt, firmware, t)
        out[name] = _set_one(link, tgt, name, value, ptype, bytewise, t)
    return out


def _set_one(link: Link, tgt: tuple[int, int], name: str, value: float, ptype: int, bytewise: bool, t: Timeouts) -> float:
    """PARAM_SET until the vehicle's PARAM_VALUE reports ``value``; returns it as read back."""
    raw = _mav.encode_param(float(value), ptype, bytewise)
    msg = link.mav.param_set_encode(
        target_system=tgt[0], target_component=tgt[1], param_id=name.encode("ascii"), param_value=raw, param_type=ptype
    )
    last: float | None = None
    with link.inbox(tgt[0], tgt[1], types=("PARAM_VALUE",)) as box:
        for _ in range(t.retries + 1):
            link.send(msg)
            pv = _wait_param(box, name, t.param_s)
            if pv is None:
                continue
            got = _mav.decode_param(pv.param_value, pv.param_type, bytewise)
            if values_close(f32(got), f32(float(value)), 1e-6 * max(1.0, abs(value))):
                return got
            # A PARAM_VALUE with the old value may be a stale answer: send again.
            last = got
    seen = "" if last is None else f" (it reports {last:g})"
    raise UploadError(f"{vehicle_label(tgt)}: parameter {name} was not set to {value:g} after {t.retries + 1} tries{seen}")


def parse_params(text: str) -> dict[str, float]:
    """``MIS_OPTIONS=4,DISARM_DELAY=0`` → {'MIS_OPTIONS': 4.0, 'DISARM_DELAY': 0.0}."""
    out: dict[str, float] = {}
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        name, sep, val = part.partition("=")
        name = name.strip()
        if not sep or not name:
            raise UavplanError(f"parameter {part!r}: expected NAME=VALUE")
        try:
            out[name] = float(val)
        except ValueError:
            raise UavplanError(f"parameter {name}: value must be a number, got {val.strip()!r}") from None
    return out
