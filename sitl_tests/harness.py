"""Start and stop real SITL autopilots for tests and recordings, and talk to them with plain pymavlink.

Nothing here uses uavplan's own MAVLink client: the SITL tests judge that client, so the
vehicles are started, read and tampered with by independent code.

Builds are found through environment variables, so a user can point at their own:

- ``UAVPLAN_SITL_ARDUPILOT``: the ``arducopter`` binary (ArduCopter SITL, ``--board sitl``).
  Its defaults file is ``UAVPLAN_SITL_ARDUPILOT_DEFAULTS`` if set, else ``copter.parm`` beside it.
- ``UAVPLAN_SITL_PX4``: the PX4 SITL folder holding ``bin/px4`` and ``etc/`` (a
  ``px4_sitl_default`` build with the SIH quadrotor).

Every vehicle runs in its own temporary folder, on ports checked free before it starts, and is
stopped by its PID. Its console output is kept in ``console.log`` in that folder;
``SitlVehicle.console_tail()`` returns the end of it for failure messages.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

m = mavutil.mavlink

# Home of the bundled missions: the Canberra Model Aircraft Club field (ArduPilot SITL's default).
HOME = (-35.363261, 149.165230, 584.0)
AP_SPEEDUP = 10
PX4_SPEEDUP = 5
PX4_GCS_PORT = 14550  # PX4 SITL's GCS link sends from UDP 18570 to 127.0.0.1:14550
PX4_LOCK = Path(tempfile.gettempdir()) / "uavplan-px4-sitl.lock"


def ardupilot_binary() -> Path | None:
    p = os.environ.get("UAVPLAN_SITL_ARDUPILOT", "").strip()
    return Path(p) if p else None


def ardupilot_defaults() -> Path | None:
    p = os.environ.get("UAVPLAN_SITL_ARDUPILOT_DEFAULTS", "").strip()
    if p:
        return Path(p)
    b = ardupilot_binary()
    return b.parent / "copter.parm" if b else None


def px4_folder() -> Path | None:
    p = os.environ.get("UAVPLAN_SITL_PX4", "").strip()
    return Path(p) if p else None


def ardupilot_skip_reason() -> str | None:
    """Why ArduPilot SITL tests cannot run here (None when they can)."""
    b = ardupilot_binary()
    if b is None:
        return "UAVPLAN_SITL_ARDUPILOT is not set (the arducopter SITL binary; see docs/LINK.md, 'SITL tests')"
    if not (b.is_file() and os.access(b, os.X_OK)):
        return f"UAVPLAN_SITL_ARDUPILOT={b}: not an executable file"
    d = ardupilot_defaults()
    if d is None or not d.is_file():
        return f"ArduCopter defaults file {d} not found (set UAVPLAN_SITL_ARDUPILOT_DEFAULTS)"
    return None


def px4_skip_reason() -> str | None:
    """Why PX4 SITL tests cannot run here (None when they can)."""
    f = px4_folder()
    if f is None:
        return "UAVPLAN_SITL_PX4 is not set (the PX4 SITL folder with bin/px4 and etc/; see docs/LINK.md, 'SITL tests')"
    if not (f / "bin" / "px4").is_file() or not (f / "etc").is_dir():
        return f"UAVPLAN_SITL_PX4={f}: no bin/px4 and etc/ there"
    return None


def _port_free(port: int, kind: int) -> bool:
    """Whether ``port`` on 127.0.0.1 can be bound (kind: socket.SOCK_STREAM or SOCK_DGRAM)."""
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _tcp_free(port: int) -> bool:
    return _port_free(port, socket.SOCK_STREAM)


def _udp_free(port: int) -> bool:
    return _port_free(port, socket.SOCK_DGRAM)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class SitlVehicle:
    """One running SITL vehicle."""

    kind: str  # "ardupilot" or "px4"
    sysid: int
    url: str  # where a ground station connects (pymavlink form)
    workdir: Path
    proc: subprocess.Popen
    instance: int = 0
    extra_urls: tuple[str, ...] = ()  # ArduPilot: SERIAL1, SERIAL2
    _log: object = field(default=None, repr=False)
    _lock: object = field(default=None, repr=False)
    _own_dir: bool = True

    @property
    def console(self) -> Path:
        return self.workdir / "console.log"

    def console_tail(self, lines: int = 40) -> str:
        try:
            text = self.console.read_text(errors="replace").splitlines()
        except OSError:
            return "(no console log)"
        return f"--- {self.kind} sysid {self.sysid} console ({self.console}), last {lines} lines ---\n" + "\n".join(text[-lines:])

    def alive(self) -> bool:
        return self.proc.poll() is None

    def kill(self) -> None:
        """SIGKILL, as a vehicle that loses power."""
        if self.alive():
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)

    def stop(self, remove: bool = True) -> None:
        if self.alive():
            sig = signal.SIGINT if self.kind == "px4" else signal.SIGTERM
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, sig)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)
        if self._log is not None:
            self._log.close()
            self._log = None
        if self._lock is not None:
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None
        if remove and self.kind == "ardupilot":
            _release(self.instance)  # its final stop (a restart stops with remove=False and keeps the instance)
        if remove and self._own_dir:
            shutil.rmtree(self.workdir, ignore_errors=True)


# ArduPilot instance numbers this process holds (an open, flock'ed file each, in one folder every test process on the
# machine shares). A vehicle restarted after a kill (a power cycle, a lost vehicle brought back) keeps its instance
# and its ports; without the reservation another test process could pick that instance while its ports are free
# between the kill and the restart, and two vehicles would then answer on one port (seen: CI of issue 25's merge).
_RESERVED: dict[int, Any] = {}


def _reserve(i: int) -> bool:
    """Hold ArduPilot instance ``i`` for this process (False: another process, or a vehicle of this one, holds it)."""
    if i in _RESERVED:
        return False
    d = Path(tempfile.gettempdir()) / "uavplan-sitl-instances"
    d.mkdir(exist_ok=True)
    f = open(d / f"ardupilot-{i}.lock", "w")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        return False
    _RESERVED[i] = f
    return True


def _release(i: int) -> None:
    f = _RESERVED.pop(i, None)
    if f is not None:
        fcntl.flock(f, fcntl.LOCK_UN)
        f.close()


def _pick_instance(first: int = 0) -> int:
    """The lowest ArduPilot instance number >= first whose TCP ports (5760 + 10 I ... +3) are all free and that no test
    process holds (``_reserve``); it is then held by this one until its vehicle's final ``stop``."""
    for i in range(first, first + 40):
        if all(_tcp_free(5760 + 10 * i + k) for k in range(4)) and _reserve(i):
            return i
    raise RuntimeError("no free ArduPilot SITL instance (TCP ports 5760 + 10*I are all taken)")


def start_ardupilot(
    sysid: int = 1,
    *,
    instance: int | None = None,
    workdir: Path | None = None,
    wipe: bool = True,
    speedup: int = AP_SPEEDUP,
    home: tuple[float, float, float] = HOME,
    params: dict[str, float] | None = None,
    timeout_s: float = 60.0,
    same_ports: bool = False,
) -> SitlVehicle:
    """Start ArduCopter SITL and wait for its first heartbeat on SERIAL0.

    ``wipe=False`` with the same ``workdir`` restarts a vehicle that keeps its stored parameters
    and mission (eeprom.bin), as a real vehicle does across a reboot. ``params`` go into an extra
    defaults file (e.g. SIM_WIND_SPD). ``same_ports``: use ``instance`` even when its ports look
    taken: a vehicle restarted after a kill, whose old connections are still closing (ArduPilot
    binds with SO_REUSEADDR), keeps the ports its ground stations reconnect to.
    """
    binary, defaults = ardupilot_binary(), ardupilot_defaults()
    if binary is None or defaults is None:
        raise RuntimeError(ardupilot_skip_reason() or "no ArduPilot SITL")
    own = workdir is None
    wd = Path(tempfile.mkdtemp(prefix=f"uavplan-ap{sysid}-")) if workdir is None else Path(workdir)
    wd.mkdir(parents=True, exist_ok=True)
    if same_ports and instance is not None:
        inst = instance  # a restart: the instance (and its reservation, when this process holds it) stays
        if inst not in _RESERVED:
            _reserve(inst)
    elif (
        instance is not None
        and all(_tcp_free(5760 + 10 * instance + k) for k in range(4))
        and (instance in _RESERVED or _reserve(instance))
    ):
        inst = instance  # free, and held by this process already (a vehicle of its own, stopped) or now
    else:
        inst = _pick_instance(0 if instance is None else instance)
    defaults_arg = str(defaults.resolve())
    if params:
        extra = wd / "extra.parm"
        extra.write_text("".join(f"{k} {v:g}\n" for k, v in params.items()))
        defaults_arg += f",{extra}"
    cmd = [
        str(binary.resolve()),
        "-S",
        "--model",
        "quad",
        "--speedup",
        str(speedup),
        "--defaults",
        defaults_arg,
        f"--home={home[0]},{home[1]},{home[2]},0",
        f"-I{inst}",
        "--sysid",
        str(sysid),
    ]
    if wipe:
        cmd.insert(2, "-w")
    log = open(wd / "console.log", "a")
    log.write(f"$ {' '.join(cmd)}\n")
    log.flush()
    proc = subprocess.Popen(cmd, cwd=wd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
    base = 5760 + 10 * inst
    v = SitlVehicle(
        "ardupilot",
        sysid,
        f"tcp:127.0.0.1:{base}",
        wd,
        proc,
        inst,
        (f"tcp:127.0.0.1:{base + 2}", f"tcp:127.0.0.1:{base + 3}"),
        _log=log,
        _own_dir=own,
    )
    try:
        # SERIAL0 waits for a client before the vehicle boots: this first connection starts it.
        deadline = time.monotonic() + timeout_s
        while True:
            if not v.alive():
                raise RuntimeError("ArduCopter SITL exited at start\n" + v.console_tail())
            if time.monotonic() > deadline:
                raise RuntimeError(
                    f"ArduCopter SITL did not accept a connection on {v.url} in {timeout_s:.0f} s\n" + v.console_tail()
                )
            try:
                c = mavutil.mavlink_connection(v.url, source_system=254, autoreconnect=False)
                break
            except OSError:
                time.sleep(0.2)
        try:
            hb = c.wait_heartbeat(timeout=timeout_s)
            if hb is None:
                raise RuntimeError(f"no heartbeat from ArduCopter SITL on {v.url}\n" + v.console_tail())
        finally:
            c.close()
    except BaseException:
        v.stop(remove=own)
        raise
    return v


def _px4_bin(folder: Path, wd: Path) -> Path:
    """A private bin/ with PX4's command links (px4-param, ...) as real symlinks to the binary.

    A PX4 build links every module command to ``px4``; a copy that went through a tool which
    stores links as small text files (e.g. git without symlink support) has files holding the
    word ``px4`` instead, which the start script cannot execute.
    """
    src = folder / "bin"
    dst = wd / "bin"
    dst.mkdir(exist_ok=True)
    real = (src / "px4").resolve()
    for f in src.iterdir():
        link = dst / f.name
        if link.exists() or link.is_symlink():
            continue
        if f.name == "px4":
            link.symlink_to(real)
        elif f.is_symlink() or (f.stat().st_size < 64 and f.read_bytes().strip() == b"px4"):
            link.symlink_to(real)
        else:
            link.symlink_to(f.resolve())
    return dst


def start_px4(
    *,
    workdir: Path | None = None,
    speedup: int = PX4_SPEEDUP,
    home: tuple[float, float, float] = HOME,
    timeout_s: float = 90.0,
    lock_timeout_s: float = 900.0,
    gcs_listening: bool = False,
) -> SitlVehicle:
    """Start PX4 SITL (SIH quadrotor) and wait for its heartbeat on ``udpin:127.0.0.1:14550``.

    PX4's ports are fixed, so only one instance runs on a machine: a file lock serialises the
    tests (and other processes using this harness), and the GCS port is checked free first.
    ``gcs_listening``: a ground station already listens on that port (a vehicle restarted under
    it, with the same ``workdir``: PX4 keeps its parameters and mission there); neither the port
    check nor the heartbeat wait is done, the ground station sees the vehicle come back.
    """
    folder = px4_folder()
    if folder is None:
        raise RuntimeError(px4_skip_reason() or "no PX4 SITL")
    folder = folder.resolve()
    lock = open(PX4_LOCK, "w")
    deadline = time.monotonic() + lock_timeout_s
    while True:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except BlockingIOError:
            if time.monotonic() > deadline:
                lock.close()
                raise RuntimeError(f"another PX4 SITL holds {PX4_LOCK} for more than {lock_timeout_s:.0f} s") from None
            time.sleep(0.5)
    own = workdir is None
    wd = Path(tempfile.mkdtemp(prefix="uavplan-px4-")) if workdir is None else Path(workdir)
    wd.mkdir(parents=True, exist_ok=True)
    for _ in range(50):
        if (gcs_listening or _udp_free(PX4_GCS_PORT)) and _udp_free(18570):
            break
        time.sleep(0.2)
    else:
        fcntl.flock(lock, fcntl.LOCK_UN)
        lock.close()
        raise RuntimeError(f"UDP port {PX4_GCS_PORT} or 18570 is in use: another PX4 SITL or ground station is running")
    env = dict(
        os.environ,
        PX4_SIM_MODEL="sihsim_quadx",
        PX4_SIMULATOR="sihsim",
        PX4_SIM_SPEED_FACTOR=str(speedup),
        PX4_HOME_LAT=str(home[0]),
        PX4_HOME_LON=str(home[1]),
        PX4_HOME_ALT=str(home[2]),
    )
    bindir = _px4_bin(folder, wd)
    env["PATH"] = f"{bindir}{os.pathsep}{env.get('PATH', '')}"
    cmd = [str(bindir / "px4"), "-d", "-w", str(wd), str(folder / "etc")]
    log = open(wd / "console.log", "a")
    log.write(f"$ {' '.join(cmd)}\n")
    log.flush()
    proc = subprocess.Popen(
        cmd, cwd=wd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env, start_new_session=True
    )
    v = SitlVehicle("px4", 1, f"udpin:127.0.0.1:{PX4_GCS_PORT}", wd, proc, 0, _log=log, _lock=lock, _own_dir=own)
    if gcs_listening:
        return v
    try:
        c = mavutil.mavlink_connection(v.url, source_system=254)
        try:
            end = time.monotonic() + timeout_s
            hb = None
            while time.monotonic() < end and v.alive():
                hb = c.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
                if hb is not None and hb.autopilot == m.MAV_AUTOPILOT_PX4:
                    break
                hb = None
            if hb is None:
                raise RuntimeError("no heartbeat from PX4 SITL on udpin:127.0.0.1:14550\n" + v.console_tail())
            v.sysid = hb.get_srcSystem()
        finally:
            c.close()
    except BaseException:
        v.stop(remove=own)
        raise
    return v


# ----------------------------------------------------------------------------------------------
# A plain pymavlink ground station: the independent reader and writer of the tests.


class Gcs:
    """A minimal mission-protocol client written straight from the MAVLink mission protocol."""

    def __init__(self, url: str, sysid: int, compid: int = 1, source_system: int = 245, tries: int = 2) -> None:
        self.url = url
        self.target = (sysid, compid)
        # Two tries of 30 s, each on a new connection: a TCP port of ArduPilot SITL that another client had just
        # left was seen (rarely, on a loaded machine) to send nothing to the next one.
        for attempt in range(tries):
            self.c = mavutil.mavlink_connection(url, source_system=source_system, source_component=190)
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                self.c.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                hb = self.c.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
                if hb is not None and hb.get_srcSystem() == sysid and hb.autopilot != m.MAV_AUTOPILOT_INVALID:
                    self.target = (sysid, hb.get_srcComponent())
                    return
            self.c.close()
            if attempt + 1 < tries:
                print(f"{url}: no heartbeat from sysid {sysid} in 30 s; connecting again")
        raise RuntimeError(f"{url}: no heartbeat from sysid {sysid} in {tries} tr{'y' if tries == 1 else 'ies'} of 30 s")

    def close(self) -> None:
        self.c.close()

    def __enter__(self) -> "Gcs":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _recv(self, types, timeout: float, cond=lambda msg: True):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = self.c.recv_match(type=types, blocking=True, timeout=0.1)
            if msg is not None and msg.get_srcSystem() == self.target[0] and cond(msg):
                return msg
        return None

    def download(self, mission_type: int = m.MAV_MISSION_TYPE_MISSION) -> list[dict]:
        """Every item of ``mission_type`` the vehicle holds (the mission, its fence or its rally points), as
        MISSION_ITEM_INT field dicts (x/y in degE7)."""
        mt = mission_type
        for _attempt in range(5):
            self.c.mav.mission_request_list_send(*self.target, mt)
            cnt = self._recv("MISSION_COUNT", 2.0, lambda msg: getattr(msg, "mission_type", 0) == mt)
            if cnt is None:
                continue
            items: list[dict] = []
            ok = True
            for seq in range(cnt.count):
                it = None
                for _ in range(6):
                    self.c.mav.mission_request_int_send(*self.target, seq, mt)
                    it = self._recv("MISSION_ITEM_INT", 1.0, lambda msg, s=seq: msg.seq == s and msg.mission_type == mt)
                    if it is not None:
                        break
                if it is None:
                    ok = False
                    break
                items.append(item_dict(it))
            if ok:
                self.c.mav.mission_ack_send(*self.target, m.MAV_MISSION_ACCEPTED, mt)
                return items
        raise RuntimeError(f"{self.url}: download failed")

    def upload(self, items: list[dict], mission_type: int = m.MAV_MISSION_TYPE_MISSION) -> int:
        """Upload items of ``mission_type`` (field dicts, x/y in degE7); returns the final MISSION_ACK type."""
        mt = mission_type
        self.c.mav.mission_count_send(*self.target, len(items), mt)
        end = time.monotonic() + 30
        while time.monotonic() < end:
            msg = self._recv(
                ["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], 2.0, lambda x: getattr(x, "mission_type", 0) == mt
            )
            if msg is None:
                raise RuntimeError(f"{self.url}: upload stalled")
            if msg.get_type() == "MISSION_ACK":
                return msg.type
            self._send_item(msg.seq, items[msg.seq], mt)
        raise RuntimeError(f"{self.url}: upload did not end")

    def _send_item(self, seq: int, d: dict, mission_type: int = m.MAV_MISSION_TYPE_MISSION) -> None:
        """One MISSION_ITEM_INT of the mission, from an ``item_dict``."""
        self.c.mav.mission_item_int_send(
            *self.target,
            seq,
            d["frame"],
            d["command"],
            0,
            d["autocontinue"],
            d["param1"],
            d["param2"],
            d["param3"],
            d["param4"],
            d["x"],
            d["y"],
            d["z"],
            mission_type,
        )

    def write_item(self, seq: int, **changes) -> int:
        """Change one stored item behind the uploader's back (partial write of one item)."""
        items = self.download()
        d = dict(items[seq], **changes)
        self.c.mav.mission_write_partial_list_send(*self.target, seq, seq, m.MAV_MISSION_TYPE_MISSION)
        req = self._recv(["MISSION_REQUEST", "MISSION_REQUEST_INT"], 3.0)
        if req is None:
            raise RuntimeError(f"{self.url}: no request after MISSION_WRITE_PARTIAL_LIST")
        self._send_item(seq, d)
        ack = self._recv("MISSION_ACK", 3.0)
        return -1 if ack is None else ack.type

    def param(self, name: str) -> float | None:
        for _ in range(5):
            self.c.mav.param_request_read_send(*self.target, name.encode(), -1)
            msg = self._recv("PARAM_VALUE", 1.0, lambda x: _pid(x.param_id) == name)
            if msg is not None:
                return float(msg.param_value)
        return None

    def set_param(self, name: str, value: float, ptype: int = m.MAV_PARAM_TYPE_REAL32) -> None:
        for _ in range(5):
            self.c.mav.param_set_send(*self.target, name.encode(), value, ptype)
            msg = self._recv("PARAM_VALUE", 1.0, lambda x: _pid(x.param_id) == name)
            if msg is not None and abs(msg.param_value - value) < 1e-4:
                return
        raise RuntimeError(f"{self.url}: {name} not set")


def _pid(p) -> str:
    if isinstance(p, bytes):
        p = p.decode("ascii", "replace")
    return p.split("\x00", 1)[0]


FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3", "param4", "x", "y", "z")


def item_dict(msg) -> dict:
    """A MISSION_ITEM_INT as a plain dict (NaN kept as float NaN)."""
    return {k: getattr(msg, k) for k in FIELDS}
