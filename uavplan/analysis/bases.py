"""Several bases and UAVs that differ (issue 27), as the report, ``validate``, the plots and the maps show them.

Pure: each function reads a scenario (its roster, ``Scenario.for_uav``) and returns plain JSON-able values.
``aircraft`` is one UAV with the values it flies with (its own, else the [fleet]'s; its base's swap time);
``base_records`` every base with the UAVs it holds; ``uav_label`` names a UAV with its base ("UAV 3 (south)")
when the scenario has a roster, and as always ("UAV 3") when it has not.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


def uav_label(scenario, uav_id: int) -> str:
    """ "UAV 3 (south)" with a roster, "UAV 3" without."""
    if getattr(scenario, "multi", False):
        return f"UAV {uav_id} ({scenario.base_of(uav_id).id})"
    return f"UAV {uav_id}"


def aircraft(scenario, uav_id: int) -> dict[str, Any]:
    """UAV ``uav_id`` as it flies: its base, speed, endurance (None: not limited), its base's swap time, its timing
    model, firmware and system id as the roster gives them (None: what export/upload are told), cruise altitude."""
    view = scenario.for_uav(uav_id)
    fl = view.fleet
    spec = scenario.spec(uav_id) if scenario.multi else None
    return {
        "uav": uav_id,
        "base": view.base.id if scenario.multi else None,
        "speed_mps": float(fl.speed_mps),
        "endurance_s": float(fl.endurance_s) if fl.endurance_s else None,
        "swap_s": float(fl.swap_s),
        "timing": view.timing.name,
        "firmware": spec.firmware if spec is not None else None,
        "sysid": spec.sysid if spec is not None else None,
        "cruise_altitude_m": float(scenario.fleet.cruise_altitude_m(uav_id)),
    }


def base_records(scenario, uav_ids: Sequence[int] | None = None) -> list[dict[str, Any]]:
    """Every base: id, lat, lon, alt_amsl_m, max_uavs (None: not limited), swap_s (its own, else the [fleet]'s),
    position on the plane (east_m, north_m from the first base) and the UAVs of ``uav_ids`` (default: all) there."""
    ids = list(scenario.uav_ids() if uav_ids is None else uav_ids)
    out = []
    for b in scenario.all_bases:
        e, n = scenario.base_xy(b)
        out.append(
            {
                "id": b.id,
                "lat": b.lat,
                "lon": b.lon,
                "alt_amsl_m": b.alt_amsl_m,
                "max_uavs": b.max_uavs,
                "swap_s": float(scenario.fleet.swap_s if b.swap_s is None else b.swap_s),
                "east_m": round(e, 3),
                "north_m": round(n, 3),
                "uavs": [u for u in ids if scenario.base_of(u).id == b.id],
            }
        )
    return out


def value_range(values: Sequence[float]) -> tuple[float, float]:
    """(smallest, largest) of ``values``."""
    return (min(values), max(values))


def range_text(values: Sequence[float], unit: str) -> str:
    """ "12 m/s" when all are equal, "8-12 m/s" when they differ."""
    lo, hi = value_range(values)
    return f"{lo:g} {unit}" if lo == hi else f"{lo:g}-{hi:g} {unit}"


__all__ = ["aircraft", "base_records", "range_text", "uav_label", "value_range"]
