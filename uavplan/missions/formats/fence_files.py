"""ArduPilot fence and rally files: ``fence.waypoints`` and ``rally.waypoints`` (issue 25).

Both are QGC WPL 110 text, the format MAVProxy's ``fence load`` / ``rally load`` read (pymavlink's
``MissionItemProtocol_Fence`` / ``_Rally`` loaders) and Mission Planner opens in its plan screen
with FENCE or RALLY chosen. One line per item, the 12 tab-separated fields of a ``.waypoints``
mission (``uavplan.missions.formats.waypoints``)::

    INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 LAT LON ALT AUTOCONTINUE

The items are ``uavplan.missions.fence``'s: MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION/EXCLUSION
(param1 = the polygon's corner count) and MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION/EXCLUSION (param1 =
the radius) in MAV_FRAME_GLOBAL; MAV_CMD_NAV_RALLY_POINT at its altitude above home in
MAV_FRAME_GLOBAL_RELATIVE_ALT. Unlike a mission file there is no home line, and the items are
numbered from 1: a fence or rally list has no home item, MAVProxy numbers what it reads from 0
whatever the file says, and Mission Planner puts a blank home in front of a file whose first line
is not 0 (a line 0 would become its home and drop out of the list).

The reader takes these files and the ones MAVProxy saves (numbered from 0); a leading line 0 that
is a plain NAV_WAYPOINT (a home line, as Mission Planner writes before a mission) is skipped. Any
other command is refused, naming the line.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from uavplan.errors import MissionError
from uavplan.fileio import atomic_write_text, read_text
from uavplan.missions.fence import FENCE, FENCE_COMMANDS, RALLY
from uavplan.missions.formats.waypoints import HEADER, item_line
from uavplan.missions.items import MissionItem, mavlink

FENCE_FILE = "fence.waypoints"
RALLY_FILE = "rally.waypoints"
KINDS = {"fence": FENCE, "rally": RALLY}
_ALLOWED = {FENCE: FENCE_COMMANDS, RALLY: frozenset({mavlink.MAV_CMD_NAV_RALLY_POINT})}


def dumps_items(items: list[MissionItem]) -> str:
    """Fence or rally ``items`` as QGC WPL 110 text, numbered from 1, without a home line (LF line ends)."""
    lines = [HEADER]
    for k, it in enumerate(items, start=1):
        lines.append(item_line(k, it, current=0))
    return "\n".join(lines) + "\n"


def write_items(path: str | os.PathLike, items: list[MissionItem]) -> Path:
    """Write fence or rally ``items`` to ``path`` atomically (see ``dumps_items``)."""
    return atomic_write_text(path, dumps_items(items))


def loads_items(text: str, kind: str, source: str = ".waypoints") -> list[MissionItem]:
    """Parse a fence (``kind`` "fence") or rally ("rally") file into items, seq from 0, with that mission type."""
    if kind not in KINDS:
        raise MissionError(f"{source}: kind must be fence or rally, got {kind!r}")
    mission_type = KINDS[kind]
    if text.startswith("\ufeff"):
        text = text[1:]
    header_seen = False
    out: list[MissionItem] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if not header_seen:
            if " ".join(line.split()) != HEADER:
                raise MissionError(f"{source}: line {lineno}: expected the header {HEADER!r}, got {line[:40]!r}")
            header_seen = True
            continue
        toks = line.split()
        where = f"{source}: line {lineno}"
        if len(toks) != 12:
            raise MissionError(f"{where}: expected 12 fields, got {len(toks)}")
        try:
            index, frame, command = (int(float(toks[k])) for k in (0, 2, 3))
            nums = [float(t) for t in toks[4:11]]
            autocontinue = int(float(toks[11]))
        except ValueError:
            raise MissionError(f"{where}: every field must be a number, got {line[:60]!r}") from None
        if not out and index == 0 and command == mavlink.MAV_CMD_NAV_WAYPOINT:
            continue  # a home line (Mission Planner writes one before a mission): not a fence or rally item
        if command not in _ALLOWED[mission_type]:
            want = "a MAV_CMD_NAV_FENCE_* command (5000..5004)" if kind == "fence" else "MAV_CMD_NAV_RALLY_POINT (5100)"
            raise MissionError(f"{where}: command {command} is not {want}: is this a {kind} file?")
        if not all(math.isfinite(v) for v in nums):
            raise MissionError(f"{where}: P1..P4, LAT, LON and ALT must be finite numbers, got {line[:60]!r}")
        try:
            out.append(
                MissionItem(
                    seq=len(out),
                    command=command,
                    frame=frame,
                    param1=nums[0],
                    param2=nums[1],
                    param3=nums[2],
                    param4=nums[3],
                    x_lat=nums[4],
                    y_lon=nums[5],
                    z_m=nums[6],
                    autocontinue=autocontinue,
                    mission_type=mission_type,
                )
            )
        except ValueError as exc:
            raise MissionError(f"{where}: {exc}") from None
    if not header_seen:
        raise MissionError(f"{source}: empty file (expected the header {HEADER!r})")
    return out


def read_items(path: str | os.PathLike, kind: str) -> list[MissionItem]:
    """Read a fence or rally file (see ``loads_items``)."""
    path = Path(path)
    return loads_items(read_text(path, MissionError), kind, source=str(path))


__all__ = ["FENCE_FILE", "RALLY_FILE", "dumps_items", "loads_items", "read_items", "write_items"]
