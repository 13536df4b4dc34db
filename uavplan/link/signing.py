"""MAVLink 2 signing keys: the key file format and loading it.

A key file holds the 32-byte secret shared with the vehicle, either as **32 raw bytes** or as
**64 hexadecimal characters** (surrounding whitespace and a trailing newline allowed). The same
key must be set on the vehicle (ArduPilot: Mission Planner's signing page or MAVProxy
``signing setup``; PX4: ``MAV_x_SIGNING`` / the key installed with SETUP_SIGNING).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from uavplan.errors import UavplanError

KEY_BYTES = 32
_HEX = re.compile(r"^[0-9a-fA-F]{64}$")


def parse_signing_key(data: bytes, where: str = "signing key") -> bytes:
    """The 32-byte secret from a key file's content (32 raw bytes or 64 hex characters)."""
    text = data.strip()
    if len(data) == KEY_BYTES:
        return bytes(data)
    try:
        s = text.decode("ascii")
    except UnicodeDecodeError:
        s = ""
    if _HEX.match(s):
        return bytes.fromhex(s)
    raise UavplanError(f"{where}: expected 32 raw bytes or 64 hex characters, got {len(data)} bytes")


def load_signing_key(path: str | os.PathLike) -> bytes:
    """Read a signing key file; raises ``UavplanError`` (exit 2) naming the file when it is unusable."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise UavplanError(f"signing key {p}: cannot read ({exc.strerror or exc})") from None
    return parse_signing_key(data, where=f"signing key {p}")


def key_from_passphrase(passphrase: str) -> bytes:
    """MAVProxy's ``signing setup PASSPHRASE`` convention: SHA-256 of the passphrase."""
    import hashlib

    return hashlib.sha256(passphrase.encode("utf-8")).digest()
