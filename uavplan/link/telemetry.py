"""Telemetry a ground station asks for: ArduPilot streams nothing on a new link until asked (measured)."""

from __future__ import annotations

from uavplan.link._mav import mavlink
from uavplan.link.connection import Link

# What `uavplan watch` reads (docs/WATCH.md).
WATCH_MESSAGES = ("HEARTBEAT", "MISSION_CURRENT", "MISSION_ITEM_REACHED", "GLOBAL_POSITION_INT", "SYS_STATUS", "GPS_RAW_INT")
GPS_HZ = 1.0  # GPS_RAW_INT (the fix a patrol checks before a launch): once a second is enough
FALLBACK_HZ = 2.0  # ArduPilot's stream groups, for a firmware without SET_MESSAGE_INTERVAL (the intervals override them)


def request_telemetry(link: Link, target: tuple[int, int], hz: float = 10.0) -> None:
    """Ask vehicle ``target`` (sysid, compid) to stream position, status and mission progress at ``hz``.

    SET_MESSAGE_INTERVAL for each message the watch reads (PX4 and ArduPilot), after ArduPilot's two stream groups
    that hold them (REQUEST_DATA_STREAM POSITION and EXTENDED_STATUS) at FALLBACK_HZ at most, for a firmware that
    ignores the interval. Never MAV_DATA_STREAM_ALL: on ArduCopter 4.5.6 SITL that is 27 message types at ``hz``
    (95 kB/s at 10 Hz and a 10x speed-up, against 15 kB/s for these), more than a 57600-baud radio carries, and
    parsing it took 21 % of a core per link where these take 8 % (docs/WATCH.md, "Cost"). Fire and forget: a vehicle
    that ignores it is seen as not heard by the watch.
    """
    sysid, compid = target
    for stream in (mavlink.MAV_DATA_STREAM_POSITION, mavlink.MAV_DATA_STREAM_EXTENDED_STATUS):
        link.send(
            link.mav.request_data_stream_encode(
                target_system=sysid,
                target_component=compid,
                req_stream_id=stream,
                req_message_rate=max(1, int(round(min(hz, FALLBACK_HZ)))),
                start_stop=1,
            )
        )
    for msg_id, rate_hz in (
        (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, hz),
        (mavlink.MAVLINK_MSG_ID_SYS_STATUS, hz),
        (mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, hz),
        (mavlink.MAVLINK_MSG_ID_GPS_RAW_INT, min(hz, GPS_HZ)),
    ):
        link.send(
            link.mav.command_long_encode(
                target_system=sysid,
                target_component=compid,
                command=mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                confirmation=0,
                param1=msg_id,
                param2=1e6 / rate_hz,
                param3=0,
                param4=0,
                param5=0,
                param6=0,
                param7=0,
            )
        )
