"""MAVLink link layer: connect, upload / download / verify missions, parameters, and a mock autopilot.

Typical use::

    from uavplan.link import connect, upload_and_verify
    with connect("udpin:127.0.0.1:14550") as link:
        report = upload_and_verify(link, mission)          # a uavplan.mission.Mission
        assert report.verified

``upload_and_verify`` is the only call that reports a mission as on board; ``upload_mission``
alone is a step, not a success. See docs/LINK.md.
"""

from uavplan.link._mav import normalize_frame, result_name
from uavplan.link.connection import Inbox, Link, VehicleInfo, connect
from uavplan.link.telemetry import WATCH_MESSAGES, request_telemetry
from uavplan.link.signing import key_from_passphrase, load_signing_key, parse_signing_key
from uavplan.link.upload import (
    DEFAULT_TIMEOUTS,
    FleetJob,
    FleetResult,
    Timeouts,
    UploadReport,
    clear_mission,
    download_mission,
    get_param,
    mission_differences,
    parse_params,
    resolve_target,
    set_current,
    set_params,
    storage_notes,
    upload_and_verify,
    upload_fleet,
    upload_mission,
    verify_mission,
)

__all__ = [
    "DEFAULT_TIMEOUTS",
    "FleetJob",
    "FleetResult",
    "Inbox",
    "Link",
    "Timeouts",
    "UploadReport",
    "VehicleInfo",
    "clear_mission",
    "connect",
    "download_mission",
    "get_param",
    "key_from_passphrase",
    "load_signing_key",
    "mission_differences",
    "normalize_frame",
    "parse_params",
    "parse_signing_key",
    "resolve_target",
    "result_name",
    "set_current",
    "set_params",
    "storage_notes",
    "upload_and_verify",
    "upload_fleet",
    "upload_mission",
    "verify_mission",
    # live operations (uavplan watch)
    "WATCH_MESSAGES",
    "request_telemetry",
]
