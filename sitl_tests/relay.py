"""A MAVLink relay the tests own: one TCP port for the ground station, joined to one or more
vehicles' TCP ports, forwarding whole MAVLink frames (so it can drop some, or act on one).

- several vehicles behind one relay = one shared link (a telemetry router);
- ``loss=0.2`` drops 20 % of the frames in each direction (seeded);
- ``on_item=(seq, callback)`` calls ``callback`` once when the ground station sends
  MISSION_ITEM_INT ``seq`` (e.g. to kill the vehicle mid-upload), before forwarding it.

Loopback only.
"""

from __future__ import annotations

import os
import random
import socket
import threading

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink


def _parser():
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    return p


class MavlinkTcpRelay:
    def __init__(self, upstream_urls: list[str], loss: float = 0.0, seed: int = 0, on_item=None) -> None:
        self._rng = random.Random(seed)
        self.loss = loss
        self.on_item = on_item
        self.killed = False
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._server.bind(("127.0.0.1", 0))
        self._server.listen(1)
        self._server.settimeout(0.2)
        self.url = f"tcp:127.0.0.1:{self._server.getsockname()[1]}"
        self._up = []
        for u in upstream_urls:
            host, port = u.split(":")[1:]
            s = socket.create_connection((host, int(port)), timeout=10)
            s.settimeout(0.2)
            self._up.append(s)
        self._client: socket.socket | None = None
        self._threads = [threading.Thread(target=self._accept, daemon=True)]
        self._threads += [threading.Thread(target=self._from_vehicle, args=(s,), daemon=True) for s in self._up]
        for t in self._threads:
            t.start()

    def __enter__(self) -> "MavlinkTcpRelay":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(2)
        for s in self._up + ([self._client] if self._client else []) + [self._server]:
            try:
                s.close()
            except OSError:
                pass

    def _drop(self) -> bool:
        with self._lock:
            return self.loss > 0 and self._rng.random() < self.loss

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                c, _ = self._server.accept()
            except socket.timeout:
                continue
            except OSError:
                return
            c.settimeout(0.2)
            if self._client is not None:
                try:
                    self._client.close()
                except OSError:
                    pass
            self._client = c
            self._from_client(c)

    def _pump(self, src: socket.socket, keep, targets) -> None:
        """Forward whole MAVLink frames read from ``src`` to ``targets()``, those ``keep(msg)`` allows."""
        p = _parser()
        while not self._stop.is_set():
            try:
                data = src.recv(65536)
            except socket.timeout:
                continue
            except OSError:
                return
            if not data:
                return
            for msg in p.parse_buffer(data) or []:
                if msg.get_type() == "BAD_DATA" or not keep(msg):
                    continue
                for s in targets():
                    try:
                        s.sendall(msg.get_msgbuf())
                    except OSError:
                        pass

    def _from_client(self, c: socket.socket) -> None:
        def keep(msg) -> bool:
            if (
                self.on_item is not None
                and not self.killed
                and msg.get_type() == "MISSION_ITEM_INT"
                and msg.seq == self.on_item[0]
            ):
                self.killed = True
                self.on_item[1]()
                return False
            return not self._drop()

        self._pump(c, keep, lambda: self._up)

    def _from_vehicle(self, s: socket.socket) -> None:
        self._pump(s, lambda msg: not self._drop(), lambda: [self._client] if self._client is not None else [])
