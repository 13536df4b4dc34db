"""QGC WPL 110 ``.waypoints`` files (Mission Planner, MAVProxy, pymavlink's mavwp).

One line per item, 12 fields separated by tabs::

    INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 LAT LON ALT AUTOCONTINUE

after the header line ``QGC WPL 110``. Line 0 is always the home position (frame 0, absolute
altitude), for PX4 too, so the file means the same in every tool; the mission's own items
follow from index 1. Latitude and longitude get 8 decimals (pymavlink's own writer keeps 6,
about 10 cm); other numbers are written exactly. A DO_JUMP's param1 is a line index of this file.

The reader accepts any whitespace between fields, CRLF line ends, blank lines and ``#`` comment
lines, and renumbers items in file order (as mavwp does).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from uavplan.errors import MissionError
from uavplan.fileio import atomic_write_text, read_text
from uavplan.missions.items import FIRMWARES, Mission, MissionItem, mavlink

HEADER = "QGC WPL 110"


def _fmt(v: float) -> str:
    """A float as Mission Planner writes it (6 decimals) when that is exact, else its repr."""
    if math.isnan(v):
        return "NaN"  # the spelling .NET (Mission Planner), Qt (QGC) and Python all parse
    s = f"{v:.6f}"
    return s if float(s) == v else repr(float(v))


def _fmt_deg(v: float) -> str:
    s = f"{v:.8f}"
    return s if float(s) == v else f"{v:.12f}"


def item_line(index: int, it: MissionItem, current: int) -> str:
    """One QGC WPL 110 line: ``index``, ``current`` and the 10 fields of ``it``, tab-separated."""
    fields = [
        str(index),
        str(current),
        str(it.frame),
        str(it.command),
        _fmt(it.param1),
        _fmt(it.param2),
        _fmt(it.param3),
        _fmt(it.param4),
        _fmt_deg(it.x_lat),
        _fmt_deg(it.y_lon),
        _fmt(it.z_m),
        str(it.autocontinue),
    ]
    return "\t".join(fields)


def _jump_shift(firmware: str) -> int:
    """File line index minus vehicle seq: 0 on ArduPilot (home is seq 0 there too), 1 on PX4."""
    return 0 if firmware == "ardupilot" else 1


def dumps_waypoints(mission: Mission) -> str:
    """``mission`` as QGC WPL 110 text with home on line 0 (LF line ends)."""
    lat, lon, alt = mission.home
    home = MissionItem(seq=0, command=mavlink.MAV_CMD_NAV_WAYPOINT, frame=mavlink.MAV_FRAME_GLOBAL, x_lat=lat, y_lon=lon, z_m=alt)
    lines = [HEADER, item_line(0, home, current=1)]  # Mission Planner marks home current
    shift = _jump_shift(mission.firmware)
    for i, it in enumerate(mission.items, start=1):
        if it.command == mavlink.MAV_CMD_DO_JUMP:
            from dataclasses import replace

            it = replace(it, param1=float(it.param1 + shift))
        lines.append(item_line(i, it, current=it.current))
    return "\n".join(lines) + "\n"


def write_waypoints(path: str | os.PathLike, mission: Mission) -> Path:
    """Write ``mission`` to ``path`` atomically as a .waypoints file."""
    return atomic_write_text(path, dumps_waypoints(mission))


def _parse_num(tok: str, where: str, name: str) -> float:
    try:
        return float(tok)
    except ValueError:
        raise MissionError(f"{where}: {name} must be a number, got {tok!r}") from None


def _parse_int(tok: str, where: str, name: str) -> int:
    try:
        v = float(tok)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v.is_integer()):
        raise MissionError(f"{where}: {name} must be an integer, got {tok!r}")
    return int(v)


def loads_waypoints(
    text: str,
    firmware: str = "ardupilot",
    uav_id: int = 1,
    source: str = ".waypoints",
) -> Mission:
    """Parse QGC WPL 110 text into a ``Mission``: line 0 becomes ``home``, the rest ``items``."""
    if firmware not in FIRMWARES:
        raise MissionError(f"{source}: firmware must be one of {', '.join(FIRMWARES)}, got {firmware!r}")
    if text.startswith("\ufeff"):
        text = text[1:]
    lines = text.splitlines()
    rows: list[tuple[int, list[str]]] = []
    header_seen = False
    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if not header_seen:
            if " ".join(line.split()) != HEADER:
                raise MissionError(f"{source}: line {lineno}: expected the header {HEADER!r}, got {line[:40]!r}")
            header_seen = True
            continue
        toks = line.split()
        if len(toks) != 12:
            raise MissionError(f"{source}: line {lineno}: expected 12 fields, got {len(toks)}")
        rows.append((lineno, toks))
    if not header_seen:
        raise MissionError(f"{source}: empty file (expected the header {HEADER!r})")
    if not rows:
        raise MissionError(f"{source}: no home line (line 0 of a QGC WPL 110 file is the home position)")
    items: list[MissionItem] = []
    for lineno, toks in rows:
        where = f"{source}: line {lineno}"
        try:
            items.append(
                MissionItem(
                    seq=len(items),
                    current=_parse_int(toks[1], where, "CURRENT"),
                    frame=_parse_int(toks[2], where, "FRAME"),
                    command=_parse_int(toks[3], where, "COMMAND"),
                    param1=_parse_num(toks[4], where, "P1"),
                    param2=_parse_num(toks[5], where, "P2"),
                    param3=_parse_num(toks[6], where, "P3"),
                    param4=_parse_num(toks[7], where, "P4"),
                    x_lat=_parse_num(toks[8], where, "LAT"),
                    y_lon=_parse_num(toks[9], where, "LON"),
                    z_m=_parse_num(toks[10], where, "ALT"),
                    autocontinue=_parse_int(toks[11], where, "AUTOCONTINUE"),
                )
            )
        except ValueError as exc:
            raise MissionError(f"{where}: {exc}") from None
    home_item, rest = items[0], items[1:]
    shift = _jump_shift(firmware)
    from dataclasses import replace

    out = []
    for i, it in enumerate(rest):
        if it.command == mavlink.MAV_CMD_DO_JUMP:
            it = replace(it, param1=float(it.param1 - shift))
        out.append(replace(it, seq=i))
    return Mission(
        uav_id=uav_id,
        firmware=firmware,
        home=(home_item.x_lat, home_item.y_lon, home_item.z_m),
        items=tuple(out),
    )


def read_waypoints(path: str | os.PathLike, firmware: str = "ardupilot", uav_id: int = 1) -> Mission:
    """Read a .waypoints file (see ``loads_waypoints``)."""
    path = Path(path)
    text = read_text(path, MissionError)
    return loads_waypoints(text, firmware=firmware, uav_id=uav_id, source=str(path))


__all__ = ["dumps_waypoints", "item_line", "loads_waypoints", "read_waypoints", "write_waypoints", "HEADER"]
