"""Which vehicle a call talks to: a ``(sysid, compid)`` pair, a sysid, or the first autopilot heard."""

from __future__ import annotations

from uavplan.link.connection import Link, VehicleInfo

# What the protocol functions accept as ``target``.
TargetSpec = tuple[int, int] | int | None


def resolve_target(link: Link, target: TargetSpec, timeout: float) -> VehicleInfo:
    """The vehicle to talk to: ``(sysid, compid)``, a sysid, or None for the first autopilot heard."""
    if target is None:
        return link.wait_heartbeat(timeout=timeout)
    if isinstance(target, int):
        return link.wait_heartbeat(sysid=target, timeout=timeout)
    return link.wait_heartbeat(sysid=target[0], compid=target[1], timeout=timeout)


def target_pair(link: Link, target: TargetSpec, timeout: float) -> tuple[int, int]:
    """``target`` as ``(sysid, compid)``, waiting for the vehicle's heartbeat unless both are given."""
    if isinstance(target, tuple) and len(target) == 2:
        return int(target[0]), int(target[1])
    v = resolve_target(link, target, timeout)
    return v.sysid, v.compid


def vehicle_label(target: tuple[int, int]) -> str:
    """How messages name the vehicle: ``vehicle sysid 2``."""
    return f"vehicle sysid {target[0]}"


def silence_note(link: Link, sysid: int) -> str:
    """``; nothing at all heard from the vehicle for 3.1 s (link lost?)`` when it has been quiet a while, else ''."""
    silent = link.silent_for(sysid)
    return f"; nothing at all heard from the vehicle for {silent:.1f} s (link lost?)" if silent > 1.2 else ""
