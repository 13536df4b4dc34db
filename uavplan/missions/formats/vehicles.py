"""Which vehicle holds which UAV's mission: ``vehicles-{firmware}.json``, written by an upload beside its manifest.

``uavplan upload OUT/`` (``uavplan.link.upload_missions(..., record_dir=OUT)``) records, for each
vehicle that verified the export's mission on board, the UAV, the vehicle (sysid, compid), the
link, why that vehicle was chosen, the item count and a digest of the items; ``uavplan watch``
reaches the same vehicles through it when no sysid map is given. One file per firmware, as the
manifests (``missions-{firmware}.json``); layout in docs/FORMATS.md, "Vehicle record".

The file is only ever replaced whole (``uavplan.fileio.atomic_write_json``): an upload of some
UAVs updates their entries and keeps the others'; a UAV whose upload (or ``verify_only`` check)
failed is removed, since its vehicle may hold part of a mission.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import warnings
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from uavplan.errors import MissionError
from uavplan.fileio import atomic_write_json

VEHICLES_FORMAT = "uavplan-vehicles"
VEHICLES_VERSION = 1
_TOP_KEYS = {"format", "version", "firmware", "updated_utc", "vehicles"}
_ENTRY_KEYS = {"uav", "sysid", "compid", "url", "reason", "verified", "items", "mission_sha256", "checked", "time_utc"}


def vehicles_name(firmware: str) -> str:
    """File name of the vehicle record for ``firmware``: ``vehicles-{firmware}.json``."""
    return f"vehicles-{firmware}.json"


def utc_stamp(t: float | None = None) -> str:
    """``2026-12-18T11:08:44Z``: a UTC time stamp as the record writes it."""
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(time.time() if t is None else t))


def mission_sha256(items: Sequence[Any]) -> str:
    """SHA-256 (hex) of a mission's wire items as sent: one line per item,
    ``seq,frame,command,param1,param2,param3,param4,x_int,y_int,z_m,autocontinue`` (floats as Python's
    ``repr``, ``nan`` for an unused slot; latitude and longitude in degE7 as MISSION_ITEM_INT carries them).

    The same export gives the same digest; any change of an item changes it.
    """
    h = hashlib.sha256()
    for it in items:
        line = (
            f"{it.seq},{it.frame},{it.command},{float(it.param1)!r},{float(it.param2)!r},{float(it.param3)!r},"
            f"{float(it.param4)!r},{it.x_int},{it.y_int},{float(it.z_m)!r},{int(it.autocontinue)}\n"
        )
        h.update(line.encode("ascii"))
    return h.hexdigest()


def vehicle_entry(
    uav: int,
    sysid: int,
    compid: int,
    url: str,
    reason: str,
    items: Sequence[Any],
    checked: str = "upload",
    t: float | None = None,
) -> dict[str, Any]:
    """One verified vehicle's entry: ``items`` are the mission's wire items that were read back intact."""
    return {
        "uav": int(uav),
        "sysid": int(sysid),
        "compid": int(compid),
        "url": str(url),
        "reason": str(reason),
        "verified": True,
        "items": len(items),
        "mission_sha256": mission_sha256(items),
        "checked": checked,
        "time_utc": utc_stamp(t),
    }


def read_vehicles(folder: str | os.PathLike, firmware: str) -> dict[str, Any] | None:
    """The vehicle record of ``folder`` for ``firmware``, checked key by key; None when there is none.

    ``MissionError`` names the file and the key when it is damaged (not JSON, unknown keys, a UAV
    listed twice, ...).
    """
    from uavplan.jsoncheck import Schema, is_int

    path = Path(folder) / vehicles_name(firmware)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise MissionError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        data = json.loads(raw.decode("utf-8-sig"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise MissionError(f"{path}: not a JSON vehicle record ({exc}); upload again to rewrite it, or delete it") from None
    c = Schema(path, MissionError)
    if not isinstance(data, dict) or data.get("format") != VEHICLES_FORMAT:
        raise MissionError(f'{path}: not a uavplan vehicle record (missing "format": "{VEHICLES_FORMAT}")')
    c.keys(data, "", _TOP_KEYS, ("format", "version", "firmware", "vehicles"))
    if data["version"] != VEHICLES_VERSION:
        raise MissionError(f"{path}: vehicle record version {data['version']!r} is not supported (expected {VEHICLES_VERSION})")
    if data["firmware"] != firmware:
        c.fail("firmware", firmware, data["firmware"])
    if not isinstance(data["vehicles"], list):
        c.fail("vehicles", "a list of vehicle objects", data["vehicles"])
    seen: set[int] = set()
    for i, e in enumerate(data["vehicles"]):
        key = f"vehicles[{i}]"
        c.keys(e, key, _ENTRY_KEYS, ("uav", "sysid"))
        c.int_(e, "uav", f"{key}.uav", lo=1)
        if not (is_int(e["sysid"]) and 1 <= e["sysid"] <= 255):
            c.fail(f"{key}.sysid", "a MAVLink system id 1..255", e["sysid"])
        c.int_(e, "compid", f"{key}.compid", lo=0)
        c.int_(e, "items", f"{key}.items", lo=0)
        for k in ("url", "reason", "mission_sha256", "checked", "time_utc"):
            c.type_(e, k, f"{key}.{k}", str, "a string")
        c.type_(e, "verified", f"{key}.verified", bool, "true or false")
        if e["uav"] in seen:
            raise MissionError(f"{path}: key '{key}.uav': UAV {e['uav']} is listed twice")
        seen.add(e["uav"])
    return data


def recorded_sysids(record: Mapping[str, Any] | None) -> dict[int, int]:
    """UAV id -> sysid of the record's verified vehicles (empty for None)."""
    if not record:
        return {}
    return {int(e["uav"]): int(e["sysid"]) for e in record["vehicles"] if e.get("verified", True)}


def update_vehicles(
    folder: str | os.PathLike,
    firmware: str,
    entries: Iterable[Mapping[str, Any]],
    drop: Iterable[int] = (),
    t: float | None = None,
) -> Path | None:
    """Put ``entries`` (``vehicle_entry``) into ``folder``'s record for ``firmware``, replacing those UAVs' entries and
    removing the UAVs in ``drop``; the other entries are kept. Written atomically; returns its path (None when there
    was no record and there is nothing to record).

    A damaged record is replaced by the new entries, with a warning naming it.
    """
    path = Path(folder) / vehicles_name(firmware)
    entries = [dict(e) for e in entries]
    try:
        old = read_vehicles(folder, firmware)
    except MissionError as exc:
        warnings.warn(f"{exc}; replaced by this upload's vehicles", UserWarning, stacklevel=2)
        old = {"vehicles": []}
    if old is None and not entries:
        return None
    gone = set(drop) | {e["uav"] for e in entries}
    kept = [e for e in (old or {"vehicles": []})["vehicles"] if e["uav"] not in gone]
    data = {
        "format": VEHICLES_FORMAT,
        "version": VEHICLES_VERSION,
        "firmware": firmware,
        "updated_utc": utc_stamp(t),
        "vehicles": sorted(kept + entries, key=lambda e: e["uav"]),
    }
    return atomic_write_json(path, data)


__all__ = [
    "VEHICLES_FORMAT",
    "VEHICLES_VERSION",
    "mission_sha256",
    "read_vehicles",
    "recorded_sysids",
    "update_vehicles",
    "vehicle_entry",
    "vehicles_name",
]
