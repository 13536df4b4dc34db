"""Reading MAVLink telemetry logs (.tlog): the one place outside the link that needs pymavlink's parser."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from uavplan.link._mav import mavutil  # MAVLink 2 parser (reads MAVLink 1 frames too)


def open_tlog(path: str | Path) -> Any:
    """A pymavlink reader over the telemetry log ``path``: ``recv_match()`` returns its messages in
    order (each with ``_timestamp``, the log's wall clock), then None; ``close()`` when done.

    pymavlink's .tlog reader, the class ``mavlink_connection(path)`` returns for a log file, made
    directly: ``mavlink_connection`` executes a file whose path holds "/bin/" or ends in ".elf",
    and reads .bin/.log names as dataflash logs. Raises ``OSError`` when the file cannot be read.
    """
    return mavutil.mavlogfile(str(path), robust_parsing=True)
