"""A mock autopilot: a real MAVLink 2 peer on a UDP socket, in the spirit of QGroundControl's MockLink.

It runs in a thread (``MockAutopilot(...).start()`` in tests, ``uavplan mock-autopilot`` for
operators), sends heartbeats with the autopilot type of its firmware personality, and speaks the
mission protocol from the vehicle's side: upload, download, clear, set-current, parameters.

Personalities (the autopilot facts of docs/FORMATS.md §8):

- ``ardupilot`` (as ArduCopter 4.5.6): asks for items with the legacy MISSION_REQUEST, seq 0 is
  home and is replaced by the vehicle's home, DO_JUMP to 0 or past the end → MAV_MISSION_ERROR,
  the upload is not atomic (a NACK leaves the items received so far), NaN in a parameter
  (other than the yaw of a waypoint, takeoff or land) → MAV_MISSION_INVALID_PARAMn, frames come
  back as the non-INT numbers, MIS_OPTIONS / DISARM_DELAY parameters.
- both: the fence and the rally points (MISSION_TYPE_FENCE / RALLY) are lists of their own, uploaded
  whole (a transfer that fails leaves the old list) and read back as each firmware keeps them
  (``storage``, recorded by tools/record_fence.py); the fence parameters (ArduPilot FENCE_ENABLE,
  FENCE_TYPE, FENCE_RADIUS, FENCE_ALT_MAX; PX4 GF_ACTION) start at the real defaults.
- ``px4`` (as PX4 v1.16): MISSION_REQUEST_INT, no home slot, navigation commands accept frames
  0/3/5/6 only, DO_JUMP / DO_CHANGE_SPEED / NAV_DELAY / RTL … must use MAV_FRAME_MISSION, the
  upload is atomic; CONDITION_YAW → MAV_MISSION_UNSUPPORTED; a NAV_TAKEOFF after the first
  positional item is accepted (real PX4 refuses to arm later) and noted in ``warnings``; integer
  parameters are encoded bytewise.

Faults are injected with ``Failure`` values (``FailureMode`` + knobs); every message received is
recorded in ``received`` for assertions. With a signing key it signs what it sends and ignores
unsigned or wrongly signed messages (counted in ``rejected``).
"""

from __future__ import annotations

import enum
import logging
import math
import select
import socket
import threading
import time
from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np

from uavplan.errors import LinkError, UavplanError
from uavplan.link._mav import (
    decode_param,
    encode_param,
    item_fields,
    item_from_msg,
    mavlink,
    param_id_str,
)
from uavplan.link.storage import stored_item, upload_refusal
from uavplan.missions.items import POSITIONAL_COMMANDS, MissionItem

log = logging.getLogger(__name__)

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY
# What each list takes (issue 25): fence items in the fence, rally points in the rally list; anything else in
# either is refused with MAV_MISSION_UNSUPPORTED (as both firmwares refuse an unknown command).
_FENCE_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT,
    }
)
_TAKES = {FENCE: _FENCE_COMMANDS, RALLY: frozenset({mavlink.MAV_CMD_NAV_RALLY_POINT})}


class FailureMode(enum.Enum):
    """Faults the mock can inject (QGC MockLink style)."""

    NO_COUNT_ANSWER = "no-count-answer"  # ignore MISSION_COUNT
    WRONG_SEQUENCE = "wrong-sequence"  # request an item outside the mission
    ERROR_ACK = "error-ack"  # answer an item with MAV_MISSION_ERROR
    DROP_FIRST_REQUEST = "drop-first-request"  # never send the first request of a transfer
    NO_FINAL_ACK = "no-final-ack"  # store the mission but send no final MISSION_ACK
    CANCEL = "cancel"  # answer an item with OPERATION_CANCELLED
    DUPLICATE = "duplicate"  # every packet it sends goes out twice
    REORDER = "reorder"  # swap consecutive packets it sends
    LINK_LOST = "link-lost"  # go silent (both ways, heartbeats too) at an item
    NO_SPACE_AT_BOOT = "no-space-at-boot"  # answer counts with NO_SPACE for duration_s after start
    RANDOM_LOSS = "random-loss"  # drop loss_pct % of packets each way (seeded)


@dataclass(frozen=True)
class Failure:
    """One injected fault. ``times``: transfers it affects (-1 = every one); ``at_item``: where."""

    mode: FailureMode
    times: int = 1
    at_item: int | None = None
    duration_s: float = 0.5
    loss_pct: float = 0.0
    result: int = mavlink.MAV_MISSION_ERROR  # the MAV_MISSION_RESULT an ERROR_ACK sends

    def __post_init__(self) -> None:
        if not isinstance(self.mode, FailureMode):
            raise UavplanError(f"failure: mode must be a FailureMode, got {self.mode!r}")
        if self.times == 0 or self.times < -1:
            raise UavplanError(f"failure {self.mode.value}: times must be >= 1 or -1 (always), got {self.times}")
        if not 0.0 <= self.loss_pct < 100.0:
            raise UavplanError(f"failure {self.mode.value}: loss_pct must be in [0, 100), got {self.loss_pct}")


# The contract the tests check (tests/link/test_faults.py): what a correct client does with each
# fault, with the client's default retry limits. "recover" = the upload verifies anyway;
# "fail" = a clear UploadError/LinkError within bounded time, never a success.
FAILURE_TABLE: tuple[tuple[Failure, str], ...] = (
    (Failure(FailureMode.NO_COUNT_ANSWER, times=1), "recover"),
    (Failure(FailureMode.NO_COUNT_ANSWER, times=-1), "fail"),
    (Failure(FailureMode.WRONG_SEQUENCE, times=1), "recover"),
    (Failure(FailureMode.WRONG_SEQUENCE, times=-1), "fail"),
    (Failure(FailureMode.ERROR_ACK, times=1, at_item=2), "fail"),
    (Failure(FailureMode.DROP_FIRST_REQUEST, times=1), "recover"),
    (Failure(FailureMode.DROP_FIRST_REQUEST, times=-1), "recover"),
    (Failure(FailureMode.NO_FINAL_ACK, times=1), "recover"),
    (Failure(FailureMode.NO_FINAL_ACK, times=-1), "fail"),
    (Failure(FailureMode.CANCEL, times=1, at_item=3), "recover"),
    (Failure(FailureMode.CANCEL, times=-1, at_item=3), "fail"),
    (Failure(FailureMode.DUPLICATE), "recover"),
    (Failure(FailureMode.REORDER), "recover"),
    (Failure(FailureMode.LINK_LOST, at_item=3), "fail"),
    (Failure(FailureMode.NO_SPACE_AT_BOOT, duration_s=0.4), "recover"),
    (Failure(FailureMode.NO_SPACE_AT_BOOT, duration_s=600.0), "fail"),
    (Failure(FailureMode.RANDOM_LOSS, loss_pct=10.0), "recover"),
)

# PX4 (mavlink_mission.cpp): these commands must use MAV_FRAME_MISSION. Deliberately the mock's
# own copy, not uavplan.missions.items.MISSION_FRAME_COMMANDS: the mock stands for the autopilot, so a
# mistake in the builder's rule list must show up as a rejected upload here, not be shared.
PX4_MISSION_FRAME_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_DO_JUMP,
        mavlink.MAV_CMD_DO_CHANGE_SPEED,
        mavlink.MAV_CMD_DO_LAND_START,
        mavlink.MAV_CMD_NAV_DELAY,
        mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH,
        mavlink.MAV_CMD_CONDITION_DELAY,
    }
)
PX4_NAV_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_GLOBAL,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_GLOBAL_INT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    }
)

DEFAULT_PARAMS = {
    "ardupilot": {
        "MIS_OPTIONS": (0.0, mavlink.MAV_PARAM_TYPE_INT16),
        "DISARM_DELAY": (10.0, mavlink.MAV_PARAM_TYPE_INT8),
        "MIS_RESTART": (0.0, mavlink.MAV_PARAM_TYPE_INT8),
        "WPNAV_SPEED": (1000.0, mavlink.MAV_PARAM_TYPE_REAL32),
        "RTL_ALT": (1500.0, mavlink.MAV_PARAM_TYPE_INT32),
        # The fence (ArduCopter 4.5.6 defaults, read from SITL; tools/record_fence.py)
        "FENCE_ENABLE": (0.0, mavlink.MAV_PARAM_TYPE_INT8),
        "FENCE_TYPE": (7.0, mavlink.MAV_PARAM_TYPE_INT8),
        "FENCE_ACTION": (1.0, mavlink.MAV_PARAM_TYPE_INT8),
        "FENCE_RADIUS": (150.0, mavlink.MAV_PARAM_TYPE_REAL32),
        "FENCE_ALT_MAX": (100.0, mavlink.MAV_PARAM_TYPE_REAL32),
    },
    "px4": {
        "MIS_TAKEOFF_ALT": (2.5, mavlink.MAV_PARAM_TYPE_REAL32),
        "MPC_XY_CRUISE": (5.0, mavlink.MAV_PARAM_TYPE_REAL32),
        "COM_DISARM_LAND": (2.0, mavlink.MAV_PARAM_TYPE_REAL32),
        "NAV_ACC_RAD": (10.0, mavlink.MAV_PARAM_TYPE_REAL32),
        "RTL_RETURN_ALT": (30.0, mavlink.MAV_PARAM_TYPE_REAL32),
        "NAV_DLL_ACT": (0.0, mavlink.MAV_PARAM_TYPE_INT32),
        "GF_ACTION": (2.0, mavlink.MAV_PARAM_TYPE_INT32),  # PX4 1.16's default: hold at a breach
    },
}


@dataclass(frozen=True)
class Received:
    """One message the mock accepted: when (monotonic s), its type, its fields and its sender (sysid, compid)."""

    t: float
    type: str
    fields: dict
    src: tuple[int, int] = (0, 0)


class _Writer:
    """File-like object pymavlink's ``MAVLink.send`` writes packed bytes to."""

    def __init__(self, owner: "MockAutopilot") -> None:
        self.owner = owner

    def write(self, buf: bytes) -> None:
        self.owner._emit(bytes(buf))


def parse_listen(url: str) -> tuple[str, str, int]:
    """(mode, host, port) of a mock listen address ``udpin:HOST:PORT`` or ``udpout:HOST:PORT``;
    ``UavplanError`` naming the address otherwise."""
    for mode in ("udpin", "udpout"):
        if url.startswith(mode + ":"):
            host, sep, port = url[len(mode) + 1 :].rpartition(":")
            if sep and port.isdigit() and host:
                # udpin may bind port 0 (any free one); a udpout peer needs a real port.
                if not (0 if mode == "udpin" else 1) <= int(port) <= 65535:
                    raise UavplanError(
                        f"mock listen address {url!r}: port must be {'0' if mode == 'udpin' else '1'}..65535, got {port}"
                    )
                return mode, host, int(port)
    raise UavplanError(
        f"mock listen address {url!r}: expected udpin:HOST:PORT (wait for a GCS) or udpout:HOST:PORT (send to a GCS)"
    )


class MockAutopilot:
    """A simulated PX4 or ArduPilot vehicle on a loopback UDP socket.

    ``listen='udpin:127.0.0.1:0'`` binds a free port and answers whoever talks to it (connect the
    client with ``mock.url``, a ``udpout:`` string); ``listen='udpout:127.0.0.1:14550'`` sends to a
    GCS listening there (connect the client with ``udpin:127.0.0.1:14550``), like PX4 SITL does.
    """

    def __init__(
        self,
        firmware: str = "px4",
        sysid: int = 1,
        compid: int = 1,
        listen: str = "udpin:127.0.0.1:0",
        capacity: int = 1000,
        failures: tuple[Failure, ...] | list[Failure] = (),
        signing_key: bytes | None = None,
        seed: int = 0,
        heartbeat_hz: float = 1.0,
        retry_s: float = 0.25,
        max_retries: int = 20,
        home: tuple[float, float, float] | None = None,
        request_int: bool | None = None,
    ) -> None:
        if firmware not in ("px4", "ardupilot"):
            raise UavplanError(f"mock autopilot: firmware must be px4 or ardupilot, got {firmware!r}")
        if not 1 <= sysid <= 255:
            raise UavplanError(f"mock autopilot: sysid must be 1..255, got {sysid}")
        if capacity < 1:
            raise UavplanError(f"mock autopilot: capacity must be >= 1, got {capacity}")
        self.firmware = firmware
        self.sysid = sysid
        self.compid = compid
        self.capacity = capacity
        self.failures = list(failures)
        self._left = [f.times for f in self.failures]
        self.heartbeat_hz = heartbeat_hz
        self.retry_s = retry_s
        self.max_retries = max_retries
        self.home = home
        # ArduCopter 4.5.6 asks with the legacy MISSION_REQUEST; PX4 with MISSION_REQUEST_INT.
        self.request_int = (firmware == "px4") if request_int is None else request_int
        self._rng = np.random.default_rng(seed)
        self._mode, host, port = parse_listen(listen)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if self._mode == "udpin":
                # No SO_REUSEADDR: on UDP it lets two processes share a port, so a busy port must fail here.
                self._sock.bind((host, port))
                self._peers: list[tuple[str, int]] = []
            else:
                self._sock.bind(("127.0.0.1" if host in ("127.0.0.1", "localhost") else "0.0.0.0", 0))
                self._peers = [(socket.gethostbyname(host), port)]
        except OSError as exc:
            self._sock.close()
            raise LinkError(f"mock autopilot: cannot bind {listen}: {exc.strerror or exc}") from None
        self._sock.setblocking(False)
        self.mav = mavlink.MAVLink(_Writer(self), srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        if signing_key is not None:
            if len(signing_key) != 32:
                raise UavplanError(f"mock autopilot: signing key must be 32 bytes, got {len(signing_key)}")
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 0
            self.mav.signing.timestamp = int((max(time.time(), 1420070400) - 1420070400) * 100_000)
        self.signed = signing_key is not None
        # state
        self.params: dict[str, tuple[float, int]] = dict(DEFAULT_PARAMS[firmware])
        self._store: list[MissionItem] = self._empty_store()
        self._lists: dict[int, list[MissionItem]] = {FENCE: [], RALLY: []}  # the fence and the rally points
        self.current_seq = 0
        self.received: list[Received] = []
        self.warnings: list[str] = []
        self.rejected = 0  # messages ignored for a missing or bad signature
        self.transfers = 0  # upload transfers started
        self.completed = 0  # upload transfers accepted
        self.downloads = 0  # mission downloads the ground station closed with its MISSION_ACK
        self._read_back = threading.Event()  # set once an accepted mission has been downloaded to the end
        self._rx: dict | None = None
        self._last_done: tuple[tuple[int, int], int, int] | None = None  # (src, count, mission type)
        self._held: bytes | None = None
        self._held_t = 0.0
        self._silent = False
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = time.monotonic()

    # -- public ------------------------------------------------------------------------------
    @property
    def port(self) -> int:
        return self._sock.getsockname()[1]

    @property
    def url(self) -> str:
        """The connection string a client uses to reach this mock (udpin mode)."""
        if self._mode != "udpin":
            raise UavplanError("mock autopilot: in udpout mode the client listens (the udpin:HOST:PORT of listen)")
        host = self._sock.getsockname()[0]
        return f"udpout:{host}:{self.port}"

    @property
    def mission(self) -> list[MissionItem]:
        """The stored mission as a download returns it (wire form)."""
        with self._lock:
            return [self._download_item(i) for i in range(len(self._store))]

    @property
    def fence(self) -> list[MissionItem]:
        """The stored fence as a download returns it."""
        with self._lock:
            return [self._download_item(i, mt=FENCE) for i in range(len(self._lists[FENCE]))]

    @property
    def rally(self) -> list[MissionItem]:
        """The stored rally points as a download returns them."""
        with self._lock:
            return [self._download_item(i, mt=RALLY) for i in range(len(self._lists[RALLY]))]

    def set_list(self, mission_type: int, items: list[MissionItem]) -> None:
        """Preload the fence (``FENCE``) or the rally points (``RALLY``), e.g. a stale fence of another job."""
        with self._lock:
            self._lists[mission_type] = [replace(it, seq=i, mission_type=mission_type) for i, it in enumerate(items)]

    def set_mission(self, items: list[MissionItem]) -> None:
        """Preload the store (wire form), e.g. to check that a failed upload leaves it alone."""
        with self._lock:
            self._store = [replace(it, seq=i) for i, it in enumerate(items)]

    def count(self, mtype: str) -> int:
        """How many messages of type ``mtype`` were received."""
        with self._lock:
            return sum(1 for r in self.received if r.type == mtype)

    def param(self, name: str) -> float:
        return self.params[name][0]

    def wait_verified(self, timeout: float | None = None) -> bool:
        """Wait until a ground station has uploaded a mission and then read it back to the end.

        That is what ``upload_and_verify`` (and ``uavplan upload``) does; the download ends with the
        station's MISSION_ACK. True when it happened, False after ``timeout`` seconds without it.
        Lets a caller stop the vehicle as soon as its job is done instead of after a fixed time.
        """
        return self._read_back.wait(timeout)

    def start(self) -> "MockAutopilot":
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._loop, name=f"mock-{self.firmware}-{self.sysid}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._sock.close()

    def __enter__(self) -> "MockAutopilot":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def serve_forever(self) -> None:
        """Run in the calling thread until KeyboardInterrupt (the CLI)."""
        self._t0 = time.monotonic()
        try:
            self._loop()
        finally:
            self._sock.close()

    # -- faults ------------------------------------------------------------------------------
    def _active(self, mode: FailureMode, item: int | None = None, consume: bool = True) -> Failure | None:
        for i, f in enumerate(self.failures):
            if f.mode != mode or self._left[i] == 0:
                continue
            if item is not None and f.at_item is not None and f.at_item != item:
                continue
            if consume and self._left[i] > 0:
                self._left[i] -= 1
            return f
        return None

    def _loss(self) -> float:
        return sum(f.loss_pct for f in self.failures if f.mode == FailureMode.RANDOM_LOSS) / 100.0

    # -- transport ---------------------------------------------------------------------------
    def _emit(self, buf: bytes) -> None:
        if self._silent or not self._peers:
            return
        loss = self._loss()
        if loss and self._rng.random() < loss:
            return
        copies = 2 if self._active(FailureMode.DUPLICATE, consume=False) else 1
        if self._active(FailureMode.REORDER, consume=False):
            if self._held is None:
                self._held, self._held_t = buf, time.monotonic()
                return
            held, self._held = self._held, None
            self._raw_send(buf, copies)
            self._raw_send(held, copies)
            return
        self._raw_send(buf, copies)

    def _raw_send(self, buf: bytes, copies: int) -> None:
        for _ in range(copies):
            for peer in self._peers:
                try:
                    self._sock.sendto(buf, peer)
                except OSError:
                    pass

    def _send(self, msg) -> None:
        self.mav.send(msg)

    def _loop(self) -> None:
        next_hb = 0.0
        period = 1.0 / self.heartbeat_hz if self.heartbeat_hz > 0 else math.inf
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._sock], [], [], 0.005)
            except (OSError, ValueError):
                return
            if ready:
                while True:
                    try:
                        data, addr = self._sock.recvfrom(65535)
                    except BlockingIOError:
                        break
                    except OSError:
                        break
                    with self._lock:
                        self._on_datagram(data, addr)
            now = time.monotonic()
            with self._lock:
                if now >= next_hb:
                    self._heartbeat()
                    if not self._silent and self._peers:
                        self._mission_current()  # streamed like real autopilots (MAVSDK reads 'total')
                    next_hb = now + period
                if self._held is not None and now - self._held_t > 0.03:
                    held, self._held = self._held, None
                    self._raw_send(held, 1)
                self._tick(now)

    def _on_datagram(self, data: bytes, addr) -> None:
        if self._silent:
            return
        loss = self._loss()
        if loss and self._rng.random() < loss:
            return
        if self._mode == "udpin" and addr not in self._peers:
            self._peers.append(addr)
            self._heartbeat()  # introduce ourselves to a new GCS at once
            self._mission_current()
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - robust parsing should not raise; never kill the vehicle
            return
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                if "signature" in str(getattr(msg, "reason", "")).lower():
                    self.rejected += 1
                continue
            self._handle(msg)

    # -- messages ----------------------------------------------------------------------------
    def _heartbeat(self) -> None:
        if self._silent:
            return
        autopilot = mavlink.MAV_AUTOPILOT_PX4 if self.firmware == "px4" else mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        self._send(
            self.mav.heartbeat_encode(
                type=mavlink.MAV_TYPE_QUADROTOR,
                autopilot=autopilot,
                base_mode=mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                custom_mode=0,
                system_status=mavlink.MAV_STATE_STANDBY,
            )
        )

    def _for_me(self, msg) -> bool:
        ts = getattr(msg, "target_system", None)
        if ts is not None and ts not in (0, self.sysid):
            return False
        tc = getattr(msg, "target_component", None)
        if tc is not None and tc not in (0, self.compid, mavlink.MAV_COMP_ID_ALL):
            return False
        return True

    def _handle(self, msg) -> None:
        mtype = msg.get_type()
        if mtype == "HEARTBEAT":
            return
        if not self._for_me(msg):
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        self.received.append(Received(time.monotonic(), mtype, msg.to_dict(), src))
        handler = getattr(self, "_on_" + mtype.lower(), None)
        if handler is not None:
            handler(msg, src)

    def _ack(self, src, code: int, mission_type: int = MISSION) -> None:
        self._send(
            self.mav.mission_ack_encode(target_system=src[0], target_component=src[1], type=code, mission_type=mission_type)
        )

    def _request(self, src, seq: int, mission_type: int = MISSION) -> None:
        if self.request_int:
            m = self.mav.mission_request_int_encode(
                target_system=src[0], target_component=src[1], seq=seq, mission_type=mission_type
            )
        else:
            m = self.mav.mission_request_encode(target_system=src[0], target_component=src[1], seq=seq, mission_type=mission_type)
        self._send(m)

    # upload ---------------------------------------------------------------------------------
    def _on_mission_count(self, msg, src) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        if mt not in (MISSION, FENCE, RALLY):
            self._ack(src, mavlink.MAV_MISSION_UNSUPPORTED, mt)
            return
        if self._active(FailureMode.NO_COUNT_ANSWER):
            return
        boot = self._active(FailureMode.NO_SPACE_AT_BOOT, consume=False)
        if boot is not None and time.monotonic() - self._t0 < boot.duration_s:
            self._ack(src, mavlink.MAV_MISSION_NO_SPACE, mt)
            return
        if msg.count > self.capacity:
            self._ack(src, mavlink.MAV_MISSION_NO_SPACE, mt)
            return
        self._last_done = None
        if mt != MISSION:
            if msg.count == 0:
                self._lists[mt] = []
                self._rx = None
                self._ack(src, mavlink.MAV_MISSION_ACCEPTED, mt)
                return
        else:
            self.transfers += 1
            if msg.count == 0:
                self._store = self._empty_store()
                self._rx = None
                self.completed += 1
                self._ack(src, mavlink.MAV_MISSION_ACCEPTED)
                return
            if self.firmware == "ardupilot":
                # Not atomic: items are written as they arrive, the old mission is cut to the new count.
                self._store = self._store[: msg.count]
        self._rx = {"src": src, "count": msg.count, "expected": 0, "items": [], "retries": 0, "t": time.monotonic(), "mt": mt}
        if self._active(FailureMode.DROP_FIRST_REQUEST):
            return
        self._ask(0)

    def _ask(self, seq: int) -> None:
        rx = self._rx
        assert rx is not None  # asked only while a transfer is under way
        rx["t"] = time.monotonic()
        if self._active(FailureMode.WRONG_SEQUENCE):
            self._request(rx["src"], rx["count"] + 3, rx["mt"])
            return
        self._request(rx["src"], seq, rx["mt"])

    def _tick(self, now: float) -> None:
        rx = self._rx
        if rx is None or self._silent:
            return
        if now - rx["t"] >= self.retry_s:
            rx["retries"] += 1
            if rx["retries"] > self.max_retries:
                self._rx = None
                self._ack(rx["src"], mavlink.MAV_MISSION_OPERATION_CANCELLED, rx["mt"])
                return
            self._ask(rx["expected"])

    def _on_mission_item_int(self, msg, src) -> None:
        self._on_item(msg, src)

    def _on_mission_item(self, msg, src) -> None:
        self._on_item(msg, src)

    def _on_item(self, msg, src) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        rx = self._rx
        if rx is None or rx["src"] != src or rx["mt"] != mt:
            # A repeat of the last item after the transfer ended: the final ack was lost; ack again.
            if self._last_done is not None and self._last_done[0] == src and self._last_done[2] == mt:
                if msg.seq == self._last_done[1] - 1 and self._active(FailureMode.NO_FINAL_ACK, consume=False) is None:
                    self._ack(src, mavlink.MAV_MISSION_ACCEPTED, mt)
            return
        if msg.seq != rx["expected"]:
            return  # a duplicate or an item from the future: our retry timer asks again
        seq = msg.seq
        try:
            item = item_from_msg(msg)
            code = self._check_item(item, rx["count"]) if mt == MISSION else self._check_listed(item, mt)
        except ValueError:
            code = mavlink.MAV_MISSION_INVALID_PARAM5_X
        if code == mavlink.MAV_MISSION_ACCEPTED:
            err = self._active(FailureMode.ERROR_ACK, item=seq)
            if err is not None:
                code = err.result
        if code == mavlink.MAV_MISSION_ACCEPTED and self._active(FailureMode.CANCEL, item=seq):
            code = mavlink.MAV_MISSION_OPERATION_CANCELLED
        if code != mavlink.MAV_MISSION_ACCEPTED:
            self._rx = None
            self._ack(src, code, mt)
            return
        if self.firmware == "ardupilot" and mt == MISSION:
            # Written as it arrives (no rollback); what a download returns is storage.stored_item.
            if seq == 0:  # the vehicle's home replaces whatever was sent for seq 0
                item = self._home_item()
            if seq < len(self._store):
                self._store[seq] = item
            else:
                self._store.append(item)
        rx["items"].append(item)
        rx["expected"] = seq + 1
        rx["retries"] = 0
        if self._active(FailureMode.LINK_LOST, item=seq):
            self._silent = True
            self._rx = None
            return
        if rx["expected"] < rx["count"]:
            self._ask(rx["expected"])
            return
        # complete
        self._rx = None
        if mt != MISSION:  # the fence and the rally points: the new list replaces the old one whole
            self._lists[mt] = list(rx["items"])
            self._last_done = (src, rx["count"], mt)
            if self._active(FailureMode.NO_FINAL_ACK):
                return
            self._ack(src, mavlink.MAV_MISSION_ACCEPTED, mt)
            return
        if self.firmware == "px4":
            self._store = list(rx["items"])  # atomic switch to the new mission
            self._px4_warnings(self._store)
        self.current_seq = 0
        self.completed += 1
        self._last_done = (src, rx["count"], MISSION)
        self._mission_current()
        if self._active(FailureMode.NO_FINAL_ACK):
            return
        self._ack(src, mavlink.MAV_MISSION_ACCEPTED)

    def _check_item(self, it: MissionItem, count: int) -> int:
        refused = upload_refusal(it, self.firmware)  # recorded: ArduPilot and NaN, PX4 and CONDITION_YAW
        if refused is not None:
            return refused
        if self.firmware == "px4":
            if it.command in PX4_MISSION_FRAME_COMMANDS:
                if it.frame != mavlink.MAV_FRAME_MISSION:
                    return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
                # DO_JUMP repeat -1 is accepted and stored as a uint16 (reads back 65535; recorded).
                return mavlink.MAV_MISSION_ACCEPTED
            if it.command in POSITIONAL_COMMANDS:
                if it.frame not in PX4_NAV_FRAMES:
                    return (
                        mavlink.MAV_MISSION_UNSUPPORTED
                        if it.frame == mavlink.MAV_FRAME_MISSION
                        else mavlink.MAV_MISSION_UNSUPPORTED_FRAME
                    )
                return mavlink.MAV_MISSION_ACCEPTED
            if it.frame not in PX4_NAV_FRAMES and it.frame != mavlink.MAV_FRAME_MISSION:
                return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
            return mavlink.MAV_MISSION_ACCEPTED
        # ArduPilot (AP_Mission): DO_JUMP to 0 (home) or past the end is an error.
        if it.command == mavlink.MAV_CMD_DO_JUMP:
            target = int(it.param1)
            if target <= 0 or target >= count:
                return mavlink.MAV_MISSION_ERROR
        return mavlink.MAV_MISSION_ACCEPTED

    def _check_listed(self, it: MissionItem, mt: int) -> int:
        """A fence or rally item: only its own commands; a polygon vertex needs param1 >= 3 (its polygon's corner
        count), a circle a radius > 0."""
        if it.command not in _TAKES[mt]:
            return mavlink.MAV_MISSION_UNSUPPORTED
        if (
            it.command
            in (
                mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
            )
            and not it.param1 >= 3
        ):
            return mavlink.MAV_MISSION_INVALID_PARAM1
        if (
            it.command in (mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION)
            and not it.param1 > 0
        ):
            return mavlink.MAV_MISSION_INVALID_PARAM1
        return mavlink.MAV_MISSION_ACCEPTED

    def _px4_warnings(self, items: list[MissionItem]) -> None:
        seen_pos = False
        for it in items:
            if it.command == mavlink.MAV_CMD_NAV_TAKEOFF and seen_pos:
                self.warnings.append(
                    f"item {it.seq}: NAV_TAKEOFF after the first positional item; PX4 accepts the upload but "
                    "refuses to arm ('takeoff not first waypoint item')"
                )
            if it.command in POSITIONAL_COMMANDS:
                seen_pos = True

    # download -------------------------------------------------------------------------------
    def _empty_store(self) -> list[MissionItem]:
        return [self._home_item()] if self.firmware == "ardupilot" else []

    def _home_item(self) -> MissionItem:
        lat, lon, alt = self.home if self.home is not None else (0.0, 0.0, 0.0)
        return MissionItem(
            seq=0, command=mavlink.MAV_CMD_NAV_WAYPOINT, frame=mavlink.MAV_FRAME_GLOBAL, x_lat=lat, y_lon=lon, z_m=alt
        )

    def _list(self, mt: int) -> list[MissionItem] | None:
        return self._store if mt == MISSION else self._lists.get(mt)

    def _download_item(self, seq: int, as_int: bool = True, mt: int = MISSION) -> MissionItem:
        if mt != MISSION:
            it = stored_item(self._lists[mt][seq], self.firmware, as_int)
            return replace(it, seq=seq, current=0, mission_type=mt)
        it = self._store[seq]
        if not (self.firmware == "ardupilot" and seq == 0):  # home is the vehicle's own
            it = stored_item(it, self.firmware, as_int)  # what the real firmware keeps (recorded)
        return replace(it, seq=seq, current=1 if seq == self.current_seq else 0)

    def _on_mission_request_list(self, msg, src) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        store = self._list(mt)
        n = 0 if store is None else len(store)
        self._send(self.mav.mission_count_encode(target_system=src[0], target_component=src[1], count=n, mission_type=mt))

    def _on_mission_request_int(self, msg, src) -> None:
        self._send_item(msg, src, as_int=True)

    def _on_mission_request(self, msg, src) -> None:
        self._send_item(msg, src, as_int=False)

    def _send_item(self, msg, src, as_int: bool) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        store = self._list(mt)
        if store is None or not 0 <= msg.seq < len(store):
            self._ack(src, mavlink.MAV_MISSION_INVALID_SEQUENCE, mt)
            return
        it = self._download_item(msg.seq, as_int, mt)
        common = item_fields(it, src, mt)
        if as_int:
            self._send(self.mav.mission_item_int_encode(x=it.x_int, y=it.y_int, **common))
        else:
            self._send(self.mav.mission_item_encode(x=it.x_lat, y=it.y_lon, **common))

    def _on_mission_ack(self, msg, src) -> None:
        # The end of a download (also recorded in ``received``).
        if getattr(msg, "mission_type", MISSION) == MISSION:
            self.downloads += 1
            if self.completed:
                self._read_back.set()

    # clear, current ---------------------------------------------------------------------------
    def _on_mission_clear_all(self, msg, src) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        if mt == MISSION:
            self._store = self._empty_store()
            self._rx = None
            self.current_seq = 0
        elif mt in self._lists:
            self._lists[mt] = []
        elif mt == mavlink.MAV_MISSION_TYPE_ALL:
            self._store = self._empty_store()
            self._lists = {FENCE: [], RALLY: []}
            self._rx = None
            self.current_seq = 0
        self._ack(src, mavlink.MAV_MISSION_ACCEPTED, mt)

    def _mission_current(self) -> None:
        n = len(self._store)
        state = mavlink.MISSION_STATE_NOT_STARTED if n else mavlink.MISSION_STATE_NO_MISSION
        self._send(self.mav.mission_current_encode(seq=self.current_seq, total=n, mission_state=state, mission_mode=0))

    def _on_mission_set_current(self, msg, src) -> None:
        if 0 <= msg.seq < len(self._store):
            self.current_seq = msg.seq
        self._mission_current()

    def _on_command_long(self, msg, src) -> None:
        cmd = msg.command
        result = mavlink.MAV_RESULT_UNSUPPORTED
        if cmd == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            seq = int(msg.param1)
            if 0 <= seq < len(self._store):
                self.current_seq = seq
                result = mavlink.MAV_RESULT_ACCEPTED
            else:
                result = mavlink.MAV_RESULT_DENIED
        elif cmd == mavlink.MAV_CMD_REQUEST_MESSAGE and int(msg.param1) == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            result = mavlink.MAV_RESULT_ACCEPTED
        elif cmd == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result = mavlink.MAV_RESULT_ACCEPTED
        self._send(
            self.mav.command_ack_encode(
                command=cmd, result=result, progress=0, result_param2=0, target_system=src[0], target_component=src[1]
            )
        )
        if result == mavlink.MAV_RESULT_ACCEPTED:
            if cmd == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
                self._mission_current()
            else:
                self._autopilot_version()

    def _autopilot_version(self) -> None:
        caps = (
            mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
            | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
        )
        caps |= (
            mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            if self.firmware == "px4"
            else mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        )
        self._send(
            self.mav.autopilot_version_encode(
                capabilities=caps,
                flight_sw_version=0,
                middleware_sw_version=0,
                os_sw_version=0,
                board_version=0,
                flight_custom_version=b"\0" * 8,
                middleware_custom_version=b"\0" * 8,
                os_custom_version=b"\0" * 8,
                vendor_id=0,
                product_id=0,
                uid=self.sysid,
            )
        )

    # params ---------------------------------------------------------------------------------
    def _bytewise(self) -> bool:
        return self.firmware == "px4"

    def _param_value(self, name: str) -> None:
        names = sorted(self.params)
        value, ptype = self.params[name]
        self._send(
            self.mav.param_value_encode(
                param_id=name.encode("ascii"),
                param_value=encode_param(value, ptype, self._bytewise()),
                param_type=ptype,
                param_count=len(names),
                param_index=names.index(name),
            )
        )

    def _on_param_request_read(self, msg, src) -> None:
        names = sorted(self.params)
        if msg.param_index >= 0:
            if msg.param_index < len(names):
                self._param_value(names[msg.param_index])
            return
        name = param_id_str(msg.param_id)
        if name in self.params:
            self._param_value(name)

    def _on_param_request_list(self, msg, src) -> None:
        for name in sorted(self.params):
            self._param_value(name)

    def _on_param_set(self, msg, src) -> None:
        name = param_id_str(msg.param_id)
        if name not in self.params:
            return  # ArduPilot and PX4 ignore unknown names
        _, ptype = self.params[name]
        value = decode_param(msg.param_value, ptype, self._bytewise())
        if ptype != mavlink.MAV_PARAM_TYPE_REAL32:
            value = float(int(round(value)))
        self.params[name] = (value, ptype)
        self._param_value(name)


def start_mocks(
    listen: str,
    vehicles: int = 1,
    sysid: int = 1,
    seed: int = 0,
    factory: Callable[..., MockAutopilot] | None = None,
    **options: Any,
) -> list[MockAutopilot]:
    """``vehicles`` started mocks with sysids ``sysid``.. and seeds ``seed``..; ``options`` go to each ``MockAutopilot``
    (or to ``factory``, called with the same keywords, e.g. to make flying vehicles: ``uavplan.link.flying``).

    ``udpin:HOST:PORT`` gives vehicle i the port PORT+i (one link each; port 0: any free ones);
    ``udpout:HOST:PORT`` makes every vehicle send to that one port (one shared link). If one
    cannot start, those already started are stopped.
    """
    mode, host, port = parse_listen(listen)
    if vehicles < 1 or not 1 <= sysid <= 255 or sysid + vehicles - 1 > 255:
        raise UavplanError(f"mock sysids {sysid}..{sysid + vehicles - 1}: system ids must be within 1..255")
    if mode == "udpin" and port and port + vehicles - 1 > 65535:
        raise UavplanError(f"mock listen address {listen!r}: ports {port}..{port + vehicles - 1} exceed 65535")
    mocks: list[MockAutopilot] = []
    try:
        for i in range(vehicles):
            at = f"{mode}:{host}:{port + i if (mode == 'udpin' and port) else port}"
            mocks.append((factory or MockAutopilot)(sysid=sysid + i, listen=at, seed=seed + i, **options).start())
    except BaseException:
        for m in mocks:
            m.stop()
        raise
    return mocks
