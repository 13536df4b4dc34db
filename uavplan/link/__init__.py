"""MAVLink link layer: connect, upload / download / verify missions, parameters, and a mock autopilot.

Typical use::

    from uavplan.link import connect, upload_and_verify
    with connect("udpin:127.0.0.1:14550") as link:
        report = upload_and_verify(link, mission)          # a uavplan.missions.items.Mission
        assert report.verified

``upload_and_verify`` is the only call that reports a mission as on board; ``upload_mission``
alone is a step, not a success. See docs/LINK.md.

Where things live: ``mission_protocol`` (upload, download, clear, set-current), ``verify``
(compare what the vehicle holds), ``params`` (read and set parameters), ``upload`` (the whole
job for one vehicle and for a fleet), ``fleet`` (which vehicle gets which UAV's mission; open a
fleet's links; the whole fleet upload and its vehicle record), ``connection``, ``signing``, ``options`` (timeouts, link
options, how messages name options), ``target``, ``storage`` (what autopilots keep), ``mock``.
"""

from uavplan.link._mav import mavlink, normalize_frame, result_name
from uavplan.link.connection import Inbox, Link, VehicleInfo, connect
from uavplan.link.fleet import (
    FleetLinks,
    Target,
    assign_targets,
    firmware_for_source,
    heard_vehicles,
    mapping_warnings,
    open_fleet,
    record_fleet,
    source_decides_firmware,
    upload_missions,
)
from uavplan.link.signing import key_from_passphrase, load_signing_key, parse_signing_key
from uavplan.link.mission_protocol import UploadReport, clear_mission, download_mission, set_current, upload_mission
from uavplan.link.options import DEFAULT_TIMEOUTS, LinkOptions, OptionNames, Timeouts
from uavplan.link.params import get_param, parse_params, set_params
from uavplan.link.storage import storage_notes
from uavplan.link.target import resolve_target
from uavplan.link.telemetry import WATCH_MESSAGES, request_telemetry
from uavplan.link.tlog import open_tlog
from uavplan.link.upload import Downloaded, FleetJob, FleetResult, download_vehicle_mission, upload_and_verify, upload_fleet
from uavplan.link.verify import mission_differences, verify_mission

__all__ = [
    "DEFAULT_TIMEOUTS",
    "Downloaded",
    "FleetJob",
    "FleetLinks",
    "FleetResult",
    "Inbox",
    "Link",
    "LinkOptions",
    "OptionNames",
    "Target",
    "Timeouts",
    "UploadReport",
    "VehicleInfo",
    "assign_targets",
    "mapping_warnings",
    "clear_mission",
    "connect",
    "download_mission",
    "download_vehicle_mission",
    "firmware_for_source",
    "get_param",
    "heard_vehicles",
    "key_from_passphrase",
    "load_signing_key",
    "mavlink",
    "mission_differences",
    "normalize_frame",
    "open_tlog",
    "open_fleet",
    "parse_params",
    "parse_signing_key",
    "record_fleet",
    "resolve_target",
    "result_name",
    "set_current",
    "set_params",
    "source_decides_firmware",
    "storage_notes",
    "upload_and_verify",
    "upload_fleet",
    "upload_mission",
    "upload_missions",
    "verify_mission",
    # live operations (uavplan watch)
    "WATCH_MESSAGES",
    "request_telemetry",
]
