"""The MAVLink mission protocol, client side: upload, download, clear, set-current.

Follows https://mavlink.io/en/services/mission.html and what real autopilots do
(docs/FORMATS.md §8, "What the autopilots do"):

- upload: MISSION_COUNT → the vehicle asks for each item with MISSION_REQUEST_INT *or the legacy
  MISSION_REQUEST* (ArduCopter 4.5.6) → we always answer MISSION_ITEM_INT → MISSION_ACK;
- timeouts 1500 ms for the count and the final ack, 250 ms per item, 5 retries, then give up;
- NO_SPACE right after boot: wait, drain stale messages, retry the whole transfer;
  OPERATION_CANCELLED / INVALID_SEQUENCE: drain and restart the whole transfer;
- every other MAV_MISSION_RESULT is an ``UploadError`` naming the item.

An upload alone is a step, not a success: only ``uavplan.link.upload.upload_and_verify``
(upload, download, compare) reports a mission as on board. Every wait is bounded, so a transfer
fails with a clear error in bounded time.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

from uavplan.errors import LinkError, UavplanError, UploadError
from uavplan.link import _mav
from uavplan.link._mav import command_name, mavlink, result_name, result_text
from uavplan.link.connection import Inbox, Link
from uavplan.link.options import DEFAULT_TIMEOUTS, Timeouts
from uavplan.link.target import TargetSpec, silence_note, target_pair, vehicle_label
from uavplan.missions.items import MissionItem

log = logging.getLogger(__name__)

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY
_REQUESTS = ("MISSION_REQUEST_INT", "MISSION_REQUEST")
# What a mission transfer reads: its inbox queues only these, not the vehicle's telemetry streams beside them (a box
# that queued every message had to wade through the streams to reach each answer).
_MISSION_MESSAGES = _REQUESTS + ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK", "MISSION_CURRENT")
# Silence (not even a heartbeat, sent at 1 Hz) longer than this means the link is gone.
LINK_LOST_S = 2.5
_RESTARTABLE = {mavlink.MAV_MISSION_OPERATION_CANCELLED, mavlink.MAV_MISSION_INVALID_SEQUENCE}

Progress = Callable[[int, int], None]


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
    # The airspace (issue 25): fence items and rally points sent and read back intact (None: the plan has no
    # airspace, nothing was sent), and the fence's state as read from the vehicle's parameters.
    fence_items: int | None = None
    rally_points: int | None = None
    fence_on: bool | None = None
    fence_text: str = ""
    fence_warnings: tuple[str, ...] = ()  # what an operator must hear: another job's fence left on board, a limit cut


class _Restart(Exception):
    """A transfer attempt ended in a way that allows starting the whole transfer again."""

    def __init__(self, reason: str, no_space: bool = False) -> None:
        super().__init__(reason)
        self.no_space = no_space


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


# ----------------------------------------------------------------------------------------------
# upload


@dataclass
class _Tries:
    """The count of a whole upload over its attempts."""

    attempts: int = 0
    resends: int = 0
    sent_any: bool = False  # an item went out: ArduPilot may hold part of the mission now
    no_space_since: float | None = None
    reasons: list[str] = field(default_factory=list)


def upload_mission(
    link: Link,
    items: Sequence[MissionItem],
    target: TargetSpec = None,
    mission_type: int = MISSION,
    timeouts: Timeouts = DEFAULT_TIMEOUTS,
    progress: Progress | None = None,
) -> UploadReport:
    """Send ``items`` (wire form, seq 0..n-1) and wait for the vehicle's MISSION_ACK ACCEPTED.

    Not a success on its own: the caller verifies by download (``upload_and_verify`` does).
    Raises ``UploadError`` naming the item and result, or ``LinkError`` when the link died.
    An ``UploadError`` carries ``partial``: whether any item was sent (ArduPilot may hold part).
    """
    items = _check_items(items)
    t = timeouts
    tgt = target_pair(link, target, t.heartbeat_s)
    start = time.monotonic()
    tries = _Tries()
    with link.inbox(tgt[0], tgt[1], types=_MISSION_MESSAGES) as box:
        while True:
            tries.attempts += 1
            try:
                tries.resends += _upload_attempt(link, box, items, tgt, mission_type, t, progress, tries)
            except UploadError as exc:
                exc.partial = tries.sent_any
                raise
            except _Restart as r:
                _before_restart(r, tries, tgt, len(items), t)
                box.drain()
                continue
            return UploadReport(
                sysid=tgt[0],
                compid=tgt[1],
                items=len(items),
                attempts=tries.attempts,
                resends=tries.resends,
                seconds=time.monotonic() - start,
            )


def _before_restart(r: _Restart, tries: _Tries, target: tuple[int, int], n: int, t: Timeouts) -> None:
    """Wait before the next attempt, or raise ``UploadError`` when the upload is out of attempts or time."""
    who = vehicle_label(target)
    now = time.monotonic()
    if r.no_space:
        # NO_SPACE to the count right after boot: the vehicle is not ready yet.
        if tries.no_space_since is None:
            tries.no_space_since = now
        if now - tries.no_space_since >= t.no_space_wait_s:
            raise UploadError(
                f"{who}: refused a mission of {n} items with {result_name(mavlink.MAV_MISSION_NO_SPACE)} "
                f"for {now - tries.no_space_since:.1f} s: more items than it can hold (or it never finished booting)",
                partial=tries.sent_any,
            ) from None
        tries.attempts -= 1  # waiting for the vehicle to boot is not a failed attempt
        log.info("%s: NO_SPACE to the count, waiting %.2f s and retrying", who, t.no_space_backoff_s)
        time.sleep(t.no_space_backoff_s)
        return
    tries.reasons.append(str(r))
    if tries.attempts >= t.attempts:
        detail = "; ".join(f"attempt {i}: {x}" for i, x in enumerate(tries.reasons, 1))
        raise UploadError(
            f"{who}: mission upload failed after {tries.attempts} attempts: {detail}", partial=tries.sent_any
        ) from None
    log.info("%s: restarting the upload (%s)", who, r)
    # Let the vehicle's pending requests of the failed transfer arrive, then drop them.
    time.sleep(min(t.item_s, 0.25))


def _upload_attempt(
    link: Link,
    box: Inbox,
    items: list[MissionItem],
    target: tuple[int, int],
    mission_type: int,
    t: Timeouts,
    progress: Progress | None,
    tries: _Tries,
) -> int:
    """One whole transfer: the count, each requested item, the final ack. Returns the resends; raises ``_Restart``."""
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
                _stalled(link, target, t, wait, n, last_sent, highest)
            resends += 1
            link.send(count_msg if last_sent is None else _item_msg(link, items[last_sent], target, mission_type))
            continue
        if getattr(msg, "mission_type", MISSION) != mission_type:
            continue
        if msg.get_type() in _REQUESTS:
            seq = msg.seq
            if not 0 <= seq < n:
                bad_requests += 1
                log.info("%s: ignoring a request for item %d of a %d-item mission", vehicle_label(target), seq, n)
                if bad_requests > t.retries + 1:
                    raise _Restart(f"vehicle requested item {seq}, outside 0..{n - 1}, {bad_requests} times")
                continue
            link.send(_item_msg(link, items[seq], target, mission_type))
            last_sent = seq
            tries.sent_any = True
            if seq > highest:
                highest = seq
                retries = 0
                if progress is not None:
                    progress(seq, n)
            wait = t.ack_s if seq == n - 1 else t.item_s
            continue
        if _ack_ends_upload(msg.type, items, target, highest, last_sent):
            if progress is not None:
                progress(n, n)
            return resends


def _stalled(link: Link, target: tuple[int, int], t: Timeouts, wait: float, n: int, last_sent: int | None, highest: int) -> None:
    """The vehicle stopped answering for ``t.retries`` resends: raise ``LinkError`` (link gone) or ``_Restart`` (why)."""
    silent = link.silent_for(target[0])
    if silent > max(LINK_LOST_S, (t.retries + 1) * wait):
        raise LinkError(
            f"{vehicle_label(target)}: link lost during mission upload: nothing heard for {silent:.1f} s "
            f"({'before the first request' if last_sent is None else f'after item {last_sent} of {n}'})"
        )
    quiet = silence_note(link, target[0])
    if last_sent is None:
        raise _Restart(f"no MISSION_REQUEST after MISSION_COUNT ({n} items), {t.retries} retries{quiet}")
    if last_sent == n - 1:
        raise _Restart(f"no MISSION_ACK after the last item (seq {last_sent}), {t.retries} retries{quiet}")
    raise _Restart(f"no request for item {highest + 1} after item {last_sent}, {t.retries} retries{quiet}")


def _ack_ends_upload(
    code: int, items: Sequence[MissionItem], target: tuple[int, int], highest: int, last_sent: int | None
) -> bool:
    """A MISSION_ACK during an upload: True when it accepts the whole mission, False to ignore it; raises otherwise."""
    n = len(items)
    if code == mavlink.MAV_MISSION_ACCEPTED:
        if highest == n - 1:
            return True
        # An ACCEPTED before we sent every item belongs to an earlier transfer: not ours.
        log.info("%s: ignoring an early ACCEPTED (only %d of %d items requested)", vehicle_label(target), highest + 1, n)
        return False
    if code == mavlink.MAV_MISSION_NO_SPACE and last_sent is None:
        raise _Restart("NO_SPACE to the count", no_space=True)
    if code in _RESTARTABLE:
        raise _Restart(f"vehicle answered {result_name(code)} ({result_text(code)})")
    where = f"the count ({n} items)" if last_sent is None else _item_label(items, last_sent)
    raise UploadError(f"{vehicle_label(target)}: mission rejected at {where}: {result_name(code)}: {result_text(code)}")


# ----------------------------------------------------------------------------------------------
# download


def _to_item(msg) -> MissionItem:
    try:
        return _mav.item_from_msg(msg)
    except ValueError as exc:
        raise UploadError(f"vehicle sysid {msg.get_srcSystem()}: downloaded {exc}") from None


def download_mission(
    link: Link,
    target: TargetSpec = None,
    mission_type: int = MISSION,
    timeouts: Timeouts = DEFAULT_TIMEOUTS,
    progress: Progress | None = None,
) -> list[MissionItem]:
    """Read the vehicle's mission (wire form: ArduPilot's home slot included)."""
    t = timeouts
    tgt = target_pair(link, target, t.heartbeat_s)
    got: dict[int, MissionItem] = {}
    count: int | None = None
    last_reason = ""
    with link.inbox(tgt[0], tgt[1], types=_MISSION_MESSAGES) as box:
        for _attempt in range(1, t.attempts + 1):
            try:
                count = _download_attempt(link, box, tgt, mission_type, t, got, count, progress)
                items = [got[i] for i in range(count)]
                link.send(
                    link.mav.mission_ack_encode(
                        target_system=tgt[0],
                        target_component=tgt[1],
                        type=mavlink.MAV_MISSION_ACCEPTED,
                        mission_type=mission_type,
                    )
                )
                return items
            except _Restart as r:
                last_reason = str(r)
                log.info("%s: restarting the download (%s)", vehicle_label(tgt), last_reason)
                time.sleep(min(t.item_s, 0.25))
                box.drain()
    raise UploadError(f"{vehicle_label(tgt)}: mission download failed after {t.attempts} attempts: {last_reason}")


def _download_attempt(
    link: Link,
    box: Inbox,
    target: tuple[int, int],
    mission_type: int,
    t: Timeouts,
    got: dict[int, MissionItem],
    prev_count: int | None,
    progress: Progress | None,
) -> int:
    """One pass: the count, then every item not yet in ``got``. Returns the count; raises ``_Restart``."""
    box.drain()
    count = _download_count(link, box, target, mission_type, t)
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
            if _receive_item(box, seq, mission_type, t.item_s, got):
                break
        if seq not in got:
            silent = link.silent_for(target[0])
            if silent > max(LINK_LOST_S, (t.retries + 1) * t.item_s):
                raise LinkError(
                    f"{vehicle_label(target)}: link lost: nothing heard for {silent:.1f} s (download, item {seq} of {count})"
                )
            raise _Restart(f"no item {seq} of {count}, {t.retries} retries")
        if progress is not None:
            progress(seq + 1, count)
    return count


def count_items(link: Link, target: TargetSpec = None, mission_type: int = MISSION, timeouts: Timeouts = DEFAULT_TIMEOUTS) -> int:
    """How many items of ``mission_type`` the vehicle holds: its MISSION_COUNT to a MISSION_REQUEST_LIST (with
    ``timeouts.retries`` resends), the transfer then closed with a MISSION_ACK. ``UploadError`` when no count came."""
    t = timeouts
    tgt = target_pair(link, target, t.heartbeat_s)
    with link.inbox(tgt[0], tgt[1], types=_MISSION_MESSAGES) as box:
        box.drain()
        try:
            n = _download_count(link, box, tgt, mission_type, t)
        except _Restart as r:
            raise UploadError(f"{vehicle_label(tgt)}: {r}") from None
        link.send(
            link.mav.mission_ack_encode(
                target_system=tgt[0], target_component=tgt[1], type=mavlink.MAV_MISSION_ACCEPTED, mission_type=mission_type
            )
        )
    return n


def _download_count(link: Link, box: Inbox, target: tuple[int, int], mission_type: int, t: Timeouts) -> int:
    """MISSION_REQUEST_LIST until the vehicle answers with its MISSION_COUNT (retries, then ``_Restart``)."""
    req_list = link.mav.mission_request_list_encode(
        target_system=target[0], target_component=target[1], mission_type=mission_type
    )
    for _ in range(t.retries + 1):
        link.send(req_list)
        deadline = time.monotonic() + t.count_s
        while True:
            msg = box.get(("MISSION_COUNT",), timeout=max(0.0, deadline - time.monotonic()))
            if msg is None:
                break
            if getattr(msg, "mission_type", MISSION) == mission_type:
                return int(msg.count)
    silent = link.silent_for(target[0])
    if silent > max(LINK_LOST_S, (t.retries + 1) * t.count_s):
        raise LinkError(f"{vehicle_label(target)}: link lost: nothing heard for {silent:.1f} s (mission download)")
    raise _Restart(f"no MISSION_COUNT after MISSION_REQUEST_LIST, {t.retries} retries")


def _receive_item(box: Inbox, seq: int, mission_type: int, timeout: float, got: dict[int, MissionItem]) -> bool:
    """Wait up to ``timeout`` for item ``seq`` (stored in ``got``); True once it arrived."""
    deadline = time.monotonic() + timeout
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
    return seq in got


# ----------------------------------------------------------------------------------------------
# clear, set current


def clear_mission(
    link: Link, target: TargetSpec = None, mission_type: int = MISSION, timeouts: Timeouts = DEFAULT_TIMEOUTS
) -> None:
    """MISSION_CLEAR_ALL, waiting for the ACCEPTED ack (with retries)."""
    t = timeouts
    tgt = target_pair(link, target, t.heartbeat_s)
    msg = link.mav.mission_clear_all_encode(target_system=tgt[0], target_component=tgt[1], mission_type=mission_type)
    with link.inbox(tgt[0], tgt[1], types=_MISSION_MESSAGES) as box:
        box.drain()
        for _ in range(t.retries + 1):
            link.send(msg)
            ack = box.get(("MISSION_ACK",), timeout=t.ack_s)
            if ack is None or getattr(ack, "mission_type", MISSION) != mission_type:
                continue
            if ack.type == mavlink.MAV_MISSION_ACCEPTED:
                return
            raise UploadError(f"{vehicle_label(tgt)}: mission clear refused: {result_name(ack.type)}: {result_text(ack.type)}")
    raise UploadError(f"{vehicle_label(tgt)}: no MISSION_ACK to MISSION_CLEAR_ALL after {t.retries} retries")


def set_current(link: Link, seq: int, target: TargetSpec = None, timeouts: Timeouts = DEFAULT_TIMEOUTS) -> None:
    """Make wire item ``seq`` the current one (MISSION_SET_CURRENT, confirmed by MISSION_CURRENT)."""
    t = timeouts
    tgt = target_pair(link, target, t.heartbeat_s)
    msg = link.mav.mission_set_current_encode(target_system=tgt[0], target_component=tgt[1], seq=seq)
    with link.inbox(tgt[0], tgt[1], types=_MISSION_MESSAGES) as box:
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
                    raise UploadError(f"{vehicle_label(tgt)}: set current item {seq} refused: {result_name(m.type)}")
    raise UploadError(f"{vehicle_label(tgt)}: the vehicle did not report item {seq} as current after {t.retries} retries")
