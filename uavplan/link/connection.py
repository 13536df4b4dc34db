"""A MAVLink 2 connection shared by one or more vehicle conversations.

``connect(url)`` opens a pymavlink connection (``udpin:``, ``udpout:``, ``tcp:``, ``tcpin:``,
serial) and starts one reader thread. The reader sends a GCS heartbeat once a second, records
every vehicle it hears and hands each message to the inboxes that want it, so several threads
can talk to several vehicles (sysids) behind one connection at the same time without stealing
each other's messages.
"""

from __future__ import annotations

import logging
import os
import queue
import threading
import time
from dataclasses import dataclass
from typing import Iterable

from uavplan.errors import LinkError, UavplanError
from uavplan.link._mav import AUTOPILOT_FIRMWARE, mavlink, mavutil

log = logging.getLogger(__name__)

GCS_SYSID = 255
GCS_COMPID = mavlink.MAV_COMP_ID_MISSIONPLANNER
_NET_SCHEMES = ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:")


@dataclass(frozen=True)
class VehicleInfo:
    """What a vehicle's heartbeat says about it."""

    sysid: int
    compid: int
    autopilot: int
    mav_type: int

    @property
    def firmware(self) -> str | None:
        """'px4', 'ardupilot', or None for other autopilots."""
        return AUTOPILOT_FIRMWARE.get(self.autopilot)


def _parse_url(url: str) -> tuple[str, int | None]:
    """pymavlink device string and baud rate for ``url``; raises UavplanError for unknown forms."""
    u = url.strip()
    if u.startswith(_NET_SCHEMES):
        head, _, rest = u.partition(":")
        if rest.startswith("//"):
            raise UavplanError(
                f"connection {url!r}: write pymavlink style {head}:HOST:PORT (no '//'), e.g. udpin:127.0.0.1:14550"
            )
        host, sep, port = rest.rpartition(":")
        if not sep or not port.isdigit():
            raise UavplanError(f"connection {url!r}: expected {head}:HOST:PORT, e.g. udpin:127.0.0.1:14550")
        return u, None
    if u.startswith("serial:"):
        rest = u[len("serial:") :]
        dev, sep, baud = rest.rpartition(":")
        if sep and baud.isdigit():
            return dev, int(baud)
        return rest, 57600
    if u.startswith("/dev/") or u.upper().startswith("COM"):
        dev, sep, baud = u.partition(",")
        return dev, int(baud) if sep and baud.isdigit() else 57600
    raise UavplanError(
        f"connection {url!r}: unknown form; use udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
        "tcpin:HOST:PORT or serial:/dev/ttyUSB0:57600"
    )


class Inbox:
    """The messages one conversation wants: from ``sysid`` (and ``compid`` when given), addressed to us."""

    def __init__(self, link: "Link", sysid: int | None, compid: int | None, types: Iterable[str] | None = None) -> None:
        self._link = link
        self.sysid = sysid
        self.compid = compid
        self.types = None if types is None else frozenset(types)  # only these message types (a watch)
        self._q: queue.Queue = queue.Queue()

    def wants(self, msg) -> bool:
        if self.types is not None and msg.get_type() not in self.types:
            return False
        if self.sysid is not None and msg.get_srcSystem() != self.sysid:
            return False
        if self.compid is not None and msg.get_srcComponent() != self.compid:
            return False
        ts = getattr(msg, "target_system", None)
        if ts is not None and ts not in (0, self._link.source_system):
            return False
        tc = getattr(msg, "target_component", None)
        if tc is not None and tc not in (0, self._link.source_component):
            return False
        return True

    def put(self, msg) -> None:
        self._q.put(msg)

    def drain(self) -> int:
        """Forget every message received so far (stale requests of an earlier transfer)."""
        n = 0
        while True:
            try:
                self._q.get_nowait()
                n += 1
            except queue.Empty:
                return n

    def get(self, types: Iterable[str], timeout: float):
        """Next message of one of ``types`` within ``timeout`` seconds, or None."""
        types = set(types)
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                self._link.raise_if_dead()
                return None
            try:
                msg = self._q.get(timeout=min(left, 0.2))
            except queue.Empty:
                self._link.raise_if_dead()
                continue
            if msg.get_type() in types:
                return msg

    def close(self) -> None:
        self._link._remove_inbox(self)

    def __enter__(self) -> "Inbox":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Link:
    """One open MAVLink connection; use ``connect()`` to make one."""

    def __init__(self, conn, url: str, source_system: int, source_component: int, signing_key: bytes | None) -> None:
        self._conn = conn
        self.url = url
        self.source_system = source_system
        self.source_component = source_component
        self.signed = signing_key is not None
        self._send_lock = threading.Lock()
        self._inboxes: list[Inbox] = []
        self._inbox_lock = threading.Lock()
        self._vehicles: dict[tuple[int, int], VehicleInfo] = {}
        self._last_heard: dict[int, float] = {}
        self._hb_cond = threading.Condition()
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self.rejected_signatures = 0
        if signing_key is not None:
            conn.setup_signing(signing_key, sign_outgoing=True, allow_unsigned_callback=None)
        self._reader = threading.Thread(target=self._read_loop, name=f"mavlink-reader {url}", daemon=True)
        self._reader.start()

    # -- sending -----------------------------------------------------------------------------
    @property
    def mav(self):
        """The pymavlink MAVLink object, for ``*_encode`` message builders."""
        return self._conn.mav

    def send(self, msg) -> None:
        """Send one message built with ``link.mav.<name>_encode(**fields)``."""
        self.raise_if_dead()
        with self._send_lock:
            self._conn.mav.send(msg)

    # -- receiving ---------------------------------------------------------------------------
    def inbox(self, sysid: int | None, compid: int | None = None, types: Iterable[str] | None = None) -> Inbox:
        box = Inbox(self, sysid, compid, types)
        with self._inbox_lock:
            self._inboxes.append(box)
        return box

    def _remove_inbox(self, box: Inbox) -> None:
        with self._inbox_lock:
            if box in self._inboxes:
                self._inboxes.remove(box)

    def raise_if_dead(self) -> None:
        if self._error is not None:
            raise LinkError(f"link {self.url}: connection failed: {self._error}")
        if self._stop.is_set():
            raise LinkError(f"link {self.url}: connection closed")

    def _heartbeat(self) -> None:
        msg = self._conn.mav.heartbeat_encode(
            type=mavlink.MAV_TYPE_GCS,
            autopilot=mavlink.MAV_AUTOPILOT_INVALID,
            base_mode=0,
            custom_mode=0,
            system_status=mavlink.MAV_STATE_ACTIVE,
        )
        with self._send_lock:
            self._conn.mav.send(msg)

    def _read_loop(self) -> None:
        next_hb = 0.0
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if now >= next_hb:
                    self._heartbeat()
                    next_hb = now + 1.0
                # pymavlink's udpin adds new peers to the set its write() iterates: one lock for both.
                with self._send_lock:
                    msg = self._conn.recv_msg()
                if msg is None:
                    self._conn.select(0.02)
                    continue
                self._dispatch(msg)
        except BaseException as exc:  # noqa: BLE001 - reported to every waiting conversation
            if not self._stop.is_set():
                self._error = exc
                log.warning("link %s: reader stopped: %s", self.url, exc)

    def _dispatch(self, msg) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            if "signature" in str(getattr(msg, "reason", "")).lower():
                self.rejected_signatures += 1
            return
        self._last_heard[msg.get_srcSystem()] = time.monotonic()
        if mtype == "HEARTBEAT" and msg.type != mavlink.MAV_TYPE_GCS and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID:
            info = VehicleInfo(msg.get_srcSystem(), msg.get_srcComponent(), msg.autopilot, msg.type)
            with self._hb_cond:
                self._vehicles[(info.sysid, info.compid)] = info
                self._hb_cond.notify_all()
        with self._inbox_lock:
            boxes = list(self._inboxes)
        for box in boxes:
            if box.wants(msg):
                box.put(msg)

    # -- vehicles ----------------------------------------------------------------------------
    def vehicles(self) -> list[VehicleInfo]:
        """Every autopilot heard on this link so far."""
        with self._hb_cond:
            return sorted(self._vehicles.values(), key=lambda v: (v.sysid, v.compid))

    def silent_for(self, sysid: int) -> float:
        """Seconds since anything was last heard from ``sysid`` (inf if never)."""
        t = self._last_heard.get(sysid)
        return float("inf") if t is None else time.monotonic() - t

    def _match(self, sysid: int | None, compid: int | None) -> VehicleInfo | None:
        cands = [
            v for v in self._vehicles.values() if (sysid is None or v.sysid == sysid) and (compid is None or v.compid == compid)
        ]
        if not cands:
            return None
        cands.sort(key=lambda v: (v.compid != mavlink.MAV_COMP_ID_AUTOPILOT1, v.sysid, v.compid))
        return cands[0]

    def wait_heartbeat(self, sysid: int | None = None, compid: int | None = None, timeout: float = 5.0) -> VehicleInfo:
        """Wait for an autopilot's heartbeat (any sysid when None); raises LinkError on timeout."""
        deadline = time.monotonic() + timeout
        with self._hb_cond:
            while True:
                self.raise_if_dead()
                found = self._match(sysid, compid)
                if found is not None:
                    return found
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._hb_cond.wait(min(left, 0.2))
        who = "any vehicle" if sysid is None else f"vehicle sysid {sysid}" + ("" if compid is None else f" compid {compid}")
        heard = ", ".join(f"sysid {v.sysid}/comp {v.compid}" for v in self.vehicles()) or "nothing"
        extra = ""
        if self.signed:
            extra = f"; signing is on: {self.rejected_signatures} unsigned or wrongly signed messages were ignored"
        raise LinkError(f"link {self.url}: no heartbeat from {who} within {timeout:g} s (heard: {heard}){extra}")

    # -- lifetime ----------------------------------------------------------------------------
    def close(self) -> None:
        if self._stop.is_set():
            return
        self._stop.set()
        self._reader.join(timeout=2.0)
        try:
            self._conn.close()
        except Exception:  # noqa: BLE001 - closing a dead socket
            pass

    def __enter__(self) -> "Link":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def connect(
    url: str,
    source_system: int = GCS_SYSID,
    source_component: int = GCS_COMPID,
    signing_key: bytes | None = None,
) -> Link:
    """Open ``url`` (pymavlink form: ``udpin:127.0.0.1:14550``, ``udpout:HOST:PORT``, ``tcp:HOST:PORT``,
    ``tcpin:HOST:PORT``, ``serial:/dev/ttyUSB0:57600``) speaking MAVLink 2; signs when a key is given.

    Raises ``UavplanError`` (exit 2) for a malformed URL, ``LinkError`` (exit 3) when it cannot be opened.
    """
    device, baud = _parse_url(url)
    if signing_key is not None and len(signing_key) != 32:
        raise UavplanError(f"signing key: must be 32 bytes, got {len(signing_key)}")
    kwargs = dict(source_system=source_system, source_component=source_component, autoreconnect=False)
    if baud is not None:
        if not os.path.exists(device):
            raise LinkError(f"link {url}: serial device {device} does not exist")
        kwargs["baud"] = baud
    else:
        kwargs["retries"] = 1
    try:
        conn = mavutil.mavlink_connection(device, **kwargs)
    except Exception as exc:  # noqa: BLE001 - socket/serial errors of many kinds
        raise LinkError(f"link {url}: cannot open: {exc}") from None
    if getattr(conn, "WIRE_PROTOCOL_VERSION", "2.0") != "2.0":  # pragma: no cover - guarded by _mav
        conn.close()
        raise LinkError(f"link {url}: pymavlink did not start in MAVLink 2 mode")
    if hasattr(conn, "handle_eof"):
        # pymavlink's TCP link without autoreconnect prints "EOF on TCP socket" on stdout at every read
        # once the vehicle has closed it, in a busy loop; end the link instead (its users see LinkError).
        def _eof() -> None:
            raise ConnectionError("the vehicle closed the TCP connection")

        conn.handle_eof = _eof
    return Link(conn, url, source_system, source_component, signing_key)
