"""The MAVLink mission protocol, client side: upload, download, verify, clear, set-current, params.

Follows https://mavlink.io/en/services/mission.html and what real autopilots do
(docs/FORMATS.md §8, "What the autopilots do"):

- upload: MISSION_COUNT → the vehicle asks for each item with MISSION_REQUEST_INT *or the legacy
  MISSION_REQUEST* (ArduCopter 4.5.6) → we always answer MISSION_ITEM_INT → MISSION_ACK;
- timeouts 1500 ms for the count and the final ack, 250 ms per item, 5 retries, then give up;
- NO_SPACE right after boot: wait, drain stale messages, retry the whole transfer;
  OPERATION_CANCELLED / INVALID_SEQUENCE: drain and restart the whole transfer;
- every other MAV_MISSION_RESULT is an ``UploadError`` naming the item;
- an upload is only a success once a download reads back the same items (``upload_and_verify``).

Every wait is bounded, so a transfer fails with a clear error in bounded time; nothing here
ever reports success for a mission the vehicle did not confirm and return intact.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Callable, Iterable, Sequence

from uavplan.errors import LinkError, UavplanError, UploadError, VerifyError
from uavplan.link import _mav
from uavplan.link._mav import command_name, f32, mavlink, normalize_frame, result_name, result_text
from uavplan.link.storage import storage_notes, stored_item
from uavplan.link.connection import Link, VehicleInfo
from uavplan.mission import POSITIONAL_COMMANDS, Mission, MissionItem, required_params

log = logging.getLogger(__name__)

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
_REQUESTS = ("MISSION_REQUEST_INT", "MISSION_REQUEST")
# Silence (not even a heartbeat, sent at 1 Hz) longer than this means the link is gone.
LINK_LOST_S = 2.5
# ArduPilot parameters that are bitmasks: the uploader ORs a mission's bits into the vehicle's value.
BITMASK_PARAMS = ("MIS_OPTIONS",)
_RESTARTABLE = {mavlink.MAV_MISSION_OPERATION_CANCELLED, mavlink.MAV_MISSION_INVALID_SEQUENCE}


@dataclass(frozen=True)
class Timeouts:
    """Protocol timeouts (s) and retry limits; the defaults are the MAVLink mission-protocol ones.

    ``retries``: resends of one message (count, item, request) before a transfer attempt gives up.
    ``attempts``: whole transfers tried (after a cancel, a bad sequence or exhausted retries).
    ``no_space_wait_s``: how long NO_SPACE to a count is taken for "still booting" and retried.
    """

    count_s: float = _mav.COUNT_TIMEOUT_S
    item_s: float = _mav.ITEM_TIMEOUT_S
    ack_s: float = _mav.ACK_TIMEOUT_S
    retries: int = _mav.RETRIES
    attempts: int = 3
    no_space_wait_s: float = 10.0
    no_space_backoff_s: float = 0.5
    param_s: float = 1.0
    heartbeat_s: float = 5.0

    def __post_init__(self) -> None:
        for name in ("count_s", "item_s", "ack_s", "param_s", "heartbeat_s", "no_space_backoff_s"):
            if getattr(self, name) <= 0:
                raise UavplanError(f"timeouts: {name} must be > 0, got {getattr(self, name)}")
        if self.retries < 0 or self.attempts < 1 or self.no_space_wait_s < 0:
            raise UavplanError(
                f"timeouts: need retries >= 0, attempts >= 1, no_space_wait_s >= 0; got {self.retries}, {self.attempts}, {self.no_space_wait_s}"
            )

    def scaled(self, factor: float) -> "Timeouts":
        """Every timeout multiplied by ``factor`` (slow radio links, or fast tests)."""
        return replace(
            self,
            count_s=self.count_s * factor,
            item_s=self.item_s * factor,
            ack_s=self.ack_s * factor,
            param_s=self.param_s * factor,
            no_space_backoff_s=self.no_space_backoff_s * factor,
        )


DEFAULT_TIMEOUTS = Timeouts()


@dataclass(frozen=True)
class UploadReport:
    """What an upload (and its verification) did."""

    sysid: int
    compid: int
    items: int
    attempts: int
    resends: int
    seconds: float
    verified: bool = False
    firmware: str | None = None
    params: tuple[tuple[str, float], ...] = ()
    notes: tuple[str, ...] = ()


class _Restart(Exception):
    """A transfer attempt ended in a way that allows starting the whole transfer again."""

    def __init__(self, reason: str, no_space: bool = False) -> None:
        super().__init__(reason)
        self.no_space = no_space


def _who(target: tuple[int, int]) -> str:
    return f"vehicle sysid {target[0]}"


def _item_label(items: Sequence[MissionItem], seq: int) -> str:
    it = items[seq]
    return f"item {seq} ({command_name(it.command)}, frame {it.frame})"


def _check_items(items: Sequence[MissionItem]) -> list[MissionItem]:
    items = list(items)
    for i, it in enumerate(items):
        if not isinstance(it, MissionItem):
            raise UavplanError(f"mission item {i}: expected MissionItem, got {type(it).__name__}")
        if it.seq != i:
            raise UavplanError(f"mission item {i}: seq must be {i} (wire items are numbered from 0), got {it.seq}")
        for name in ("param1", "param2", "param3", "param4", "z_m"):
            v = getattr(it, name)
            if not math.isnan(v) and not abs(v) <= _mav.FLOAT32_MAX:
                raise UavplanError(f"mission item {i}: {name} {v!r} does not fit the float32 MAVLink carries")
    return items


def _item_msg(link: Link, it: MissionItem, target: tuple[int, int], mission_type: int):
    return link.mav.mission_item_int_encode(x=it.x_int, y=it.y_int, **_mav.item_fields(it, target, mission_type))


def _bounded(t: Timeouts, n: int) -> float:
    """Upper bound of one attempt's duration, a safety net over the per-message retry limits."""
    per = t.retries + 1
    return per * (t.count_s + t.ack_s) + max(n, 1) * per * t.item_s * 2 + 1.0


def resolve_target(link: Link, target: tuple[int, int] | int | None, timeout: float) -> VehicleInfo:
    """The vehicle to talk to: ``(sysid, compid)``, a sysid, or None for the first autopilot heard."""
    if target is None:
        return link.wait_heartbeat(timeout=timeout)
    if isinstance(target, int):
        return link.wait_heartbeat(sysid=target, timeout=timeout)
    return link.wait_heartbeat(sysid=target[0], compid=target[1], timeout=timeout)


def _target_tuple(link: Link, target, t: Timeouts) -> tuple[int, int]:
    if isinstance(target, tuple) and len(target) == 2:
        return int(target[0]), int(target[1])
    v = resolve_target(link, target, t.heartbeat_s)
    return v.sysid, v.compid


# ----------------------------------------------------------------------------------------------
# upload


def upload_mission(
    link: Link,
    items: Sequence[MissionItem],
    target: tuple[int, int] | int | None = None,
    mission_type: int = MISSION,
    timeouts: Timeouts = DEFAULT_TIMEOUTS,
    progress: Callable[[int, int], None] | None = None,
) -> UploadReport:
    """Send ``items`` (wire form, seq 0..n-1) and wait for the vehicle's MISSION_ACK ACCEPTED.

    Not a success on its own: the caller verifies by download (``upload_and_verify`` does).
    Raises ``UploadError`` naming the item and result, or ``LinkError`` when the link died.
    """
    items = _check_items(items)
    t = timeouts
    target = _target_tuple(link, target, t)
    start = time.monotonic()
    attempts = 0
    resends = 0
    no_space_since: float | None = None
    reasons: list[str] = []
    state = {"sent_any": False}
    with link.inbox(target[0], target[1]) as box:
        while True:
            attempts += 1
            try:
                resends += _upload_attempt(link, box, items, target, mission_type, t, progress, state)
                return UploadReport(
                    sysid=target[0],
                    compid=target[1],
                    items=len(items),
                    attempts=attempts,
                    resends=resends,
                    seconds=time.monotonic() - start,
                )
            except UploadError as exc:
                exc.partial = state["sent_any"]  # type: ignore[attr-defined]
                raise
            except _Restart as r:
                now = time.monotonic()
                if r.no_space:
                    # NO_SPACE to the count right after boot: the vehicle is not ready yet.
                    if no_space_since is None:
                        no_space_since = now
                    if now - no_space_since >= t.no_space_wait_s:
                        err = UploadError(
                            f"{_who(target)}: refused a mission of {len(items)} items with {result_name(mavlink.MAV_MISSION_NO_SPACE)} "
                            f"for {now - no_space_since:.1f} s: more items than it can hold (or it never finished booting)"
                        )
                        err.partial = state["sent_any"]  # type: ignore[attr-defined]
                        raise err from None
                    attempts -= 1  # waiting for the vehicle to boot is not a failed attempt
                    log.info("%s: NO_SPACE to the count, waiting %.2f s and retrying", _who(target), t.no_space_backoff_s)
                    time.sleep(t.no_space_backoff_s)
                else:
                    reasons.append(str(r))
                    if attempts >= t.attempts:
                        detail = "; ".join(f"attempt {i}: {x}" for i, x in enumerate(reasons, 1))
                        err = UploadError(f"{_who(target)}: mission upload failed after {attempts} attempts: {detail}")
                        err.partial = state["sent_any"]  # type: ignore[attr-defined]
                        raise err from None
                    log.info("%s: restarting the upload (%s)", _who(target), r)
                    # Let the vehicle's pending requests of the failed transfer arrive, then drop them.
                    time.sleep(min(t.item_s, 0.25))
                box.drain()


def _silence(link: Link, sysid: int) -> str:
    silent = link.silent_for(sysid)
    return f"; nothing at all heard from the vehicle for {silent:.1f} s (link lost?)" if silent > 1.2 else ""


def _upload_attempt(link, box, items, target, mission_type, t: Timeouts, progress, state) -> int:
    n = len(items)
    box.drain()
    count_msg = link.mav.mission_count_encode(
        target_system=target[0], target_component=target[1], count=n, mission_type=mission_type
    )
    link.send(count_msg)
    highest = -1  # highest seq the vehicle asked for
    last_sent: int | None = None
    retries = 0
    resends = 0
    bad_requests = 0
    wait = t.count_s
    hard_deadline = time.monotonic() + _bounded(t, n)
    while True:
        if time.monotonic() > hard_deadline:
            raise _Restart(f"transfer took longer than its bound ({_bounded(t, n):.1f} s), last item sent {last_sent}")
        msg = box.get(_REQUESTS + ("MISSION_ACK",), timeout=wait)
        if msg is None:
            retries += 1
            if retries > t.retries:
                silent = link.silent_for(target[0])
                if silent > max(LINK_LOST_S, (t.retries + 1) * wait):
                    raise LinkError(
                        f"{_who(target)}: link lost during mission upload: nothing heard for {silent:.1f} s "
                        f"({'before the first request' if last_sent is None else f'after item {last_sent} of {n}'})"
                    )
                quiet = _silence(link, target[0])
                if last_sent is None:
                    raise _Restart(f"no MISSION_REQUEST after MISSION_COUNT ({n} items), {t.retries} retries{quiet}")
                if last_sent == n - 1:
                    raise _Restart(f"no MISSION_ACK after the last item (seq {last_sent}), {t.retries} retries{quiet}")
                raise _Restart(f"no request for item {highest + 1} after item {last_sent}, {t.retries} retries{quiet}")
            resends += 1
            if last_sent is None:
                link.send(count_msg)
            else:
                link.send(_item_msg(link, items[last_sent], target, mission_type))
            continue
        if getattr(msg, "mission_type", MISSION) != mission_type:
            continue
        mtype = msg.get_type()
        if mtype in _REQUESTS:
            seq = msg.seq
            if not 0 <= seq < n:
                bad_requests += 1
                log.info("%s: ignoring a request for item %d of a %d-item mission", _who(target), seq, n)
                if bad_requests > t.retries + 1:
                    raise _Restart(f"vehicle requested item {seq}, outside 0..{n - 1}, {bad_requests} times")
                continue
            link.send(_item_msg(link, items[seq], target, mission_type))
            last_sent = seq
            state["sent_any"] = True
            if seq > highest:
                highest = seq
                retries = 0
                if progress is not None:
                    progress(seq, n)
            wait = t.ack_s if seq == n - 1 else t.item_s
            continue
        # MISSION_ACK
        code = msg.type
        if code == mavlink.MAV_MISSION_ACCEPTED:
            if highest == n - 1:
                if progress is not None:
                    progress(n, n)
                return resends
            # An ACCEPTED before we sent every item belongs to an earlier transfer: not ours.
            log.info("%s: ignoring an early ACCEPTED (only %d of %d items requested)", _who(target), highest + 1, n)
            continue
        if code == mavlink.MAV_MISSION_NO_SPACE and last_sent is None:
            raise _Restart("NO_SPACE to the count", no_space=True)
        if code in _RESTARTABLE:
            raise _Restart(f"vehicle answered {result_name(code)} ({result_text(code)})")
        where = f"the count ({n} items)" if last_sent is None else _item_label(items, last_sent)
        raise UploadError(f"{_who(target)}: mission rejected at {where}: {result_name(code)}: {result_text(code)}")


# ----------------------------------------------------------------------------------------------
# download


def _to_item(msg) -> MissionItem:
    try:
        return _mav.item_from_msg(msg)
    except ValueError as exc:
        raise UploadError(f"vehicle sysid {msg.get_srcSystem()}: downloaded {exc}") from None


def download_mission(
    link: Link,
    target: tuple[int, int] | int | None = None,
    mission_type: int = MISSION,
    timeouts: Timeouts = DEFAULT_TIMEOUTS,
    progress: Callable[[int, int], None] | None = None,
) -> list[MissionItem]:
    """Read the vehicle's mission (wire form: ArduPilot's home slot included)."""
    t = timeouts
    target = _target_tuple(link, target, t)
    got: dict[int, MissionItem] = {}
    count: int | None = None
    last_reason = ""
    with link.inbox(target[0], target[1]) as box:
        for attempt in range(1, t.attempts + 1):
            try:
                count = _download_attempt(link, box, target, mission_type, t, got, count, progress)
                items = [got[i] for i in range(count)]
                link.send(
                    link.mav.mission_ack_encode(
                        target_system=target[0],
                        target_component=target[1],
                        type=mavlink.MAV_MISSION_ACCEPTED,
                        mission_type=mission_type,
                    )
                )
                return items
            except _Restart as r:
                last_reason = str(r)
                log.info("%s: restarting the download (%s)", _who(target), last_reason)
                time.sleep(min(t.item_s, 0.25))
                box.drain()
    raise UploadError(f"{_who(target)}: mission download failed after {t.attempts} attempts: {last_reason}")


def _download_attempt(link, box, target, mission_type, t: Timeouts, got, prev_count, progress) -> int:
    box.drain()
    req_list = link.mav.mission_request_list_encode(
        target_system=target[0], target_component=target[1], mission_type=mission_type
    )
    count = None
    for _ in range(t.retries + 1):
        link.send(req_list)
        deadline = time.monotonic() + t.count_s
        while count is None:
            msg = box.get(("MISSION_COUNT",), timeout=max(0.0, deadline - time.monotonic()))
            if msg is None:
                break
            if getattr(msg, "mission_type", MISSION) == mission_type:
                count = msg.count
        if count is not None:
            break
    if count is None:
        silent = link.silent_for(target[0])
        if silent > max(LINK_LOST_S, (t.retries + 1) * t.count_s):
            raise LinkError(f"{_who(target)}: link lost: nothing heard for {silent:.1f} s (mission download)")
        raise _Restart(f"no MISSION_COUNT after MISSION_REQUEST_LIST, {t.retries} retries")
    if prev_count is not None and prev_count != count:
        got.clear()  # the vehicle's mission changed between attempts
    for seq in range(count):
        if seq in got:
            continue
        req = link.mav.mission_request_int_encode(
            target_system=target[0], target_component=target[1], seq=seq, mission_type=mission_type
        )
        for _ in range(t.retries + 1):
            link.send(req)
            deadline = time.monotonic() + t.item_s
            while seq not in got:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                msg = box.get(("MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK"), timeout=left)
                if msg is None:
                    break
                if getattr(msg, "mission_type", MISSION) != mission_type:
                    continue
                if msg.get_type() == "MISSION_ACK":
                    if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                        raise _Restart(f"vehicle answered {result_name(msg.type)} during the download at item {seq}")
                    continue
                if msg.seq == seq:
                    got[seq] = _to_item(msg)
            if seq in got:
                break
        if seq not in got:
            silent = link.silent_for(target[0])
            if silent > max(LINK_LOST_S, (t.retries + 1) * t.item_s):
                raise LinkError(f"{_who(target)}: link lost: nothing heard for {silent:.1f} s (download, item {seq} of {count})")
            raise _Restart(f"no item {seq} of {count}, {t.retries} retries")
        if progress is not None:
            progress(seq + 1, count)
    return count


# ----------------------------------------------------------------------------------------------
# verify


def _close(a: float, b: float, tol: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= tol


def mission_differences(
    sent: Sequence[MissionItem], received: Sequence[MissionItem], firmware: str, limit: int = 10
) -> list[str]:
    """Human-readable differences between two wire lists (empty when they match).

    Each sent item is compared **as the vehicle keeps it** (``storage.stored_item``: the fields
    ArduCopter 4.5.6 and PX4 1.16 drop, round or rewrite, recorded on the real autopilots; see
    docs/LINK.md, "What the autopilots keep"): command, position (1e-7°), altitude (1 cm), the
    four parameters (float32 precision) and autocontinue. Frames are compared for items with a
    position, modulo the INT/non-INT numbering (6 ≡ 3, 5 ≡ 0); for a command without a position
    the frame carries no meaning and ArduPilot reads back 0 whatever was sent. ArduPilot's home
    slot (seq 0) is skipped: the vehicle replaces it with its own home.
    """
    diffs: list[str] = []
    if len(sent) != len(received):
        diffs.append(f"item count: sent {len(sent)}, vehicle holds {len(received)}")
        return diffs
    first = 1 if firmware == "ardupilot" else 0
    for i in range(first, len(sent)):
        a, b = stored_item(sent[i], firmware), received[i]
        fields: list[str] = []
        if a.command != b.command:
            fields.append(f"command {command_name(a.command)} != {command_name(b.command)}")
        elif a.command in POSITIONAL_COMMANDS and normalize_frame(a.frame) != normalize_frame(b.frame):
            fields.append(f"frame {sent[i].frame} != {b.frame}")
        for name in ("param1", "param2", "param3", "param4"):
            va, vb = f32(getattr(a, name)), f32(getattr(b, name))
            if not _close(va, vb, 1e-6 * max(1.0, abs(va))):
                orig = getattr(sent[i], name)
                kept = "" if _close(va, f32(orig), 0.0) else f" (kept as {va!r})"
                fields.append(f"{name} {orig!r}{kept} != {vb!r}")
        if abs(a.x_int - b.x_int) > 1:
            fields.append(f"x/lat {a.x_lat:.7f} != {b.x_lat:.7f}")
        if abs(a.y_int - b.y_int) > 1:
            fields.append(f"y/lon {a.y_lon:.7f} != {b.y_lon:.7f}")
        if not _close(f32(a.z_m), f32(b.z_m), 0.01 + 1e-6 * abs(a.z_m)):
            fields.append(f"z {a.z_m!r} != {b.z_m!r}")
        if int(a.autocontinue) != int(b.autocontinue):
            fields.append(f"autocontinue {a.autocontinue} != {b.autocontinue}")
        if fields:
            diffs.append(f"item {i} ({command_name(a.command)}): " + "; ".join(fields))
            if len(diffs) >= limit:
                diffs.append("…")
                break
    return diffs


def verify_mission(sent: Sequence[MissionItem], received: Sequence[MissionItem], firmware: str, who: str = "vehicle") -> None:
    """Raise ``VerifyError`` listing the differences when the vehicle's mission is not what was sent."""
    diffs = mission_differences(sent, received, firmware)
    if diffs:
        raise VerifyError(f"{who}: the mission read back differs from the one sent: " + " | ".join(diffs))


# ----------------------------------------------------------------------------------------------
# clear, set current


def clear_mission(
    link: Link, target: tuple[int, int] | int | None = None, mission_type: int = MISSION, timeouts: Timeouts = DEFAULT_TIMEOUTS
) -> None:
    """MISSION_CLEAR_ALL, waiting for the ACCEPTED ack (with retries)."""
    t = timeouts
    target = _target_tuple(link, target, t)
    msg = link.mav.mission_clear_all_encode(target_system=target[0], target_component=target[1], mission_type=mission_type)
    with link.inbox(target[0], target[1]) as box:
        box.drain()
        for _ in range(t.retries + 1):
            link.send(msg)
            ack = box.get(("MISSION_ACK",), timeout=t.ack_s)
            if ack is None or getattr(ack, "mission_type", MISSION) != mission_type:
                continue
            if ack.type == mavlink.MAV_MISSION_ACCEPTED:
                return
            raise UploadError(f"{_who(target)}: mission clear refused: {result_name(ack.type)}: {result_text(ack.type)}")
    raise UploadError(f"{_who(target)}: no MISSION_ACK to MISSION_CLEAR_ALL after {t.retries} retries")


def set_current(link: Link, seq: int, target: tuple[int, int] | int | None = None, timeouts: Timeouts = DEFAULT_TIMEOUTS) -> None:
    """Make wire item ``seq`` the current one (MISSION_SET_CURRENT, confirmed by MISSION_CURRENT)."""
    t = timeouts
    target = _target_tuple(link, target, t)
    msg = link.mav.mission_set_current_encode(target_system=target[0], target_component=target[1], seq=seq)
    with link.inbox(target[0], target[1]) as box:
        box.drain()
        for _ in range(t.retries + 1):
            link.send(msg)
            deadline = time.monotonic() + t.ack_s
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                m = box.get(("MISSION_CURRENT", "MISSION_ACK"), timeout=left)
                if m is None:
                    break
                if m.get_type() == "MISSION_CURRENT" and m.seq == seq:
                    return
                if m.get_type() == "MISSION_ACK" and m.type != mavlink.MAV_MISSION_ACCEPTED:
                    raise UploadError(f"{_who(target)}: set current item {seq} refused: {result_name(m.type)}")
    raise UploadError(f"{_who(target)}: the vehicle did not report item {seq} as current after {t.retries} retries")


# ----------------------------------------------------------------------------------------------
# parameters


def _bytewise(link: Link, target: tuple[int, int], firmware: str | None) -> bool:
    if firmware is None:
        for v in link.vehicles():
            if v.sysid == target[0] and v.compid == target[1]:
                firmware = v.firmware
    return firmware == "px4"


def get_param(
    link: Link,
    name: str,
    target: tuple[int, int] | int | None = None,
    firmware: str | None = None,
    timeouts: Timeouts = DEFAULT_TIMEOUTS,
) -> tuple[float, int]:
    """``(value, MAV_PARAM_TYPE)`` of parameter ``name`` (PARAM_REQUEST_READ with retries)."""
    t = timeouts
    target = _target_tuple(link, target, t)
    bytewise = _bytewise(link, target, firmware)
    msg = link.mav.param_request_read_encode(
        target_system=target[0], target_component=target[1], param_id=name.encode("ascii"), param_index=-1
    )
    with link.inbox(target[0], target[1]) as box:
        for _ in range(t.retries + 1):
            link.send(msg)
            pv = _wait_param(box, name, t.param_s)
            if pv is not None:
                return _mav.decode_param(pv.param_value, pv.param_type, bytewise), pv.param_type
    raise UploadError(f"{_who(target)}: has no parameter {name} (no PARAM_VALUE after {t.retries + 1} requests)")


def _wait_param(box, name: str, timeout: float):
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
    target: tuple[int, int] | int | None = None,
    firmware: str | None = None,
    timeouts: Timeouts = DEFAULT_TIMEOUTS,
) -> dict[str, float]:
    """Set each parameter and confirm it from the vehicle's PARAM_VALUE; returns the values read back.

    The type is read from the vehicle first (PARAM_REQUEST_READ), so an unknown name fails
    before anything is written.
    """
    t = timeouts
    target = _target_tuple(link, target, t)
    items = list(params.items()) if isinstance(params, dict) else list(params)
    bytewise = _bytewise(link, target, firmware)
    out: dict[str, float] = {}
    for name, value in items:
        if len(name) > 16:
            raise UavplanError(f"parameter {name}: names have at most 16 characters")
        _, ptype = get_param(link, name, target, firmware, t)
        raw = _mav.encode_param(float(value), ptype, bytewise)
        msg = link.mav.param_set_encode(
            target_system=target[0], target_component=target[1], param_id=name.encode("ascii"), param_value=raw, param_type=ptype
        )
        ok = False
        last: float | None = None
        with link.inbox(target[0], target[1]) as box:
            for _ in range(t.retries + 1):
                link.send(msg)
                pv = _wait_param(box, name, t.param_s)
                if pv is None:
                    continue
                got = _mav.decode_param(pv.param_value, pv.param_type, bytewise)
                if _close(f32(got), f32(float(value)), 1e-6 * max(1.0, abs(value))):
                    out[name] = got
                    ok = True
                    break
                # A PARAM_VALUE with the old value may be a stale answer: send again.
                last = got
        if not ok:
            seen = "" if last is None else f" (it reports {last:g})"
            raise UploadError(f"{_who(target)}: parameter {name} was not set to {value:g} after {t.retries + 1} tries{seen}")
    return out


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


# ----------------------------------------------------------------------------------------------
# the whole job for one vehicle, and for a fleet


def upload_and_verify(
    link: Link,
    mission: Mission | Sequence[MissionItem],
    target: tuple[int, int] | int | None = None,
    firmware: str | None = None,
    params: dict[str, float] | None = None,
    timeouts: Timeouts = DEFAULT_TIMEOUTS,
    progress: Callable[[int, int], None] | None = None,
    verify_only: bool = False,
) -> UploadReport:
    """Set the mission's parameters (and ``params``), upload, download and compare.

    ``verify_only=True`` writes nothing: it reads the parameters the mission needs and the
    vehicle's mission back and raises ``VerifyError`` naming every parameter and item that is
    not what the mission says (an operator's "is the right mission still on board?").

    ``mission`` is a ``Mission`` (its ``wire_items()`` and ``params`` are used) or a wire list.
    Parameters set: ``uavplan.mission.required_params(mission)`` (an ArduPilot LAND → TAKEOFF
    swap needs MIS_OPTIONS bit 2 and DISARM_DELAY=0 even when no manifest says so), updated by
    ``mission.params``; on ArduPilot the bitmask MIS_OPTIONS is read first and the mission's
    bits ORed in (a vehicle holding 1 ends with 5), then ``params`` (explicit, set exactly).
    The firmware the vehicle's heartbeat reports must match the mission's. Returns a report with
    ``verified=True``, or raises: there is no "uploaded but unverified" success.
    """
    t = timeouts
    start = time.monotonic()
    info = resolve_target(link, target, t.heartbeat_s)
    tgt = (info.sysid, info.compid)
    who = _who(tgt)
    all_params: dict[str, float] = {}
    if isinstance(mission, Mission):
        items = mission.wire_items()
        want_fw = mission.firmware
        # What the items themselves need (a .waypoints file has no manifest to say it), then
        # what the file / manifest lists.
        all_params.update(required_params(mission))
        all_params.update({k: float(v) for k, v in mission.params})
    else:
        items = list(mission)
        want_fw = firmware
    if firmware is not None and want_fw is not None and firmware != want_fw:
        raise UavplanError(f"{who}: --firmware {firmware} but the mission was built for {want_fw}")
    fw = info.firmware
    if want_fw is not None and fw is not None and fw != want_fw:
        raise UploadError(
            f"{who}: mission built for {want_fw} but the vehicle's heartbeat says {fw}; give --firmware {fw} "
            f"(or export the mission for {fw})"
        )
    fw = want_fw or fw
    if fw is None:
        raise UavplanError(f"{who}: autopilot type {info.autopilot} is neither PX4 nor ArduPilot; give --firmware")
    if not isinstance(mission, Mission):
        # A bare wire list: its items still say what they need.
        all_params = {**required_params(Mission.from_wire(items, fw)), **all_params}
    if fw == "ardupilot":
        # Bitmasks: set the mission's bits without clearing the ones the vehicle already has.
        for name in BITMASK_PARAMS:
            if name in all_params:
                have, _ = get_param(link, name, tgt, fw, t)
                all_params[name] = float(int(have) | int(all_params[name]))
    if params:
        all_params.update(params)  # explicit values are set exactly as given
    if verify_only:
        return _verify_on_board(link, items, tgt, fw, all_params, t, start)
    set_vals = set_params(link, all_params, tgt, fw, t) if all_params else {}
    try:
        rep = upload_mission(link, items, tgt, timeouts=t, progress=progress)
    except UploadError as exc:
        if fw == "ardupilot" and getattr(exc, "partial", True):
            # AP_Mission writes items as they arrive and does not roll back on a NACK.
            raise type(exc)(f"{exc}; ArduPilot may now hold part of this mission: upload again or clear it") from None
        raise
    got = download_mission(link, tgt, timeouts=t)
    verify_mission(items, got, fw, who=who)
    return replace(
        rep,
        verified=True,
        seconds=time.monotonic() - start,
        firmware=fw,
        params=tuple(sorted(set_vals.items())),
        notes=storage_notes(items, fw),
    )


def _verify_on_board(link: Link, items, tgt, fw: str, want_params: dict[str, float], t: Timeouts, start: float) -> UploadReport:
    """Read the vehicle's parameters and mission and compare them with what the mission needs."""
    who = _who(tgt)
    problems: list[str] = []
    have_params: dict[str, float] = {}
    for name, want in sorted(want_params.items()):
        have, _ = get_param(link, name, tgt, fw, t)
        have_params[name] = have
        ok = (int(have) & int(want)) == int(want) if name in BITMASK_PARAMS else f32(have) == f32(want)
        if not ok:
            problems.append(f"parameter {name} is {have:g}, the mission needs {want:g}")
    got = download_mission(link, tgt, timeouts=t)
    problems += mission_differences(items, got, fw)
    if problems:
        raise VerifyError(f"{who}: the vehicle does not hold this mission: " + " | ".join(problems))
    return UploadReport(
        sysid=tgt[0],
        compid=tgt[1],
        items=len(items),
        attempts=0,
        resends=0,
        verified=True,
        seconds=time.monotonic() - start,
        firmware=fw,
        params=tuple(sorted(have_params.items())),
        notes=storage_notes(items, fw),
    )


@dataclass
class FleetJob:
    """One vehicle's part of a fleet upload."""

    uav_id: int
    link: Link
    mission: Mission | Sequence[MissionItem]
    target: tuple[int, int] | int | None = None
    firmware: str | None = None
    params: dict[str, float] = field(default_factory=dict)
    verify_only: bool = False


@dataclass(frozen=True)
class FleetResult:
    """Outcome for one vehicle: ``report`` when verified, else ``error`` (the exception)."""

    uav_id: int
    sysid: int | None
    items: int
    ok: bool
    seconds: float
    report: UploadReport | None = None
    error: BaseException | None = None

    @property
    def message(self) -> str:
        return "verified" if self.ok else str(self.error)


def upload_fleet(jobs: Sequence[FleetJob], timeouts: Timeouts = DEFAULT_TIMEOUTS) -> list[FleetResult]:
    """``upload_and_verify`` for every job at once, one thread per vehicle; never raises for one vehicle.

    Returns exactly one result per job, in job order; a job that raised is a failed result.
    """
    results: list[FleetResult | None] = [None] * len(jobs)

    def run(i: int, job: FleetJob) -> None:
        # Everything in the try: a vehicle whose job raises is reported failed, never dropped.
        start = time.monotonic()
        n = 0
        sysid = None
        try:
            sysid = job.target if isinstance(job.target, int) else (job.target[0] if job.target else None)
            n = len(job.mission.wire_items()) if isinstance(job.mission, Mission) else len(job.mission)
            rep = upload_and_verify(
                job.link, job.mission, job.target, job.firmware, job.params, timeouts, verify_only=job.verify_only
            )
            results[i] = FleetResult(job.uav_id, rep.sysid, n, True, time.monotonic() - start, report=rep)
        except BaseException as exc:  # noqa: BLE001 - reported per vehicle; bugs keep their type
            results[i] = FleetResult(job.uav_id, sysid, n, False, time.monotonic() - start, error=exc)

    threads = [threading.Thread(target=run, args=(i, j), name=f"upload uav{j.uav_id}", daemon=True) for i, j in enumerate(jobs)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    out: list[FleetResult] = []
    for job, r in zip(jobs, results):
        if r is None:  # cannot happen unless the thread itself failed to run: still never hide the vehicle
            r = FleetResult(
                job.uav_id, None, 0, False, 0.0, error=UavplanError(f"UAV {job.uav_id}: the upload thread ended without a result")
            )
        out.append(r)
    return out
