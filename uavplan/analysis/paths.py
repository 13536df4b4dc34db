"""The routes as they are flown around the zones (issue 25): each leg through the corners it turns at.

A leg whose straight line would enter a keep-out zone (or leave the keep-in area), with their margins, flies the
shortest path through the corners ``Scenario.legs_for(...).corner_path(i, j)`` gives; every other leg is straight.
The maps (``uavplan.missions.formats.geo_export``) and the plots and report (``uavplan.analysis.report``) draw and
count the same paths. Pure: no I/O. A scenario without zones gives straight legs only.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def route_legs_xy(scenario, uav_id: int, route) -> list[np.ndarray]:
    """The legs of UAV ``uav_id``'s closed ``route`` (its pad, the sites in order, its pad) as flown, on the plane:
    leg k is a (c+2, 2) array from its start through its c corners to its end (x east, y north, metres)."""
    xy = scenario.positions_xy(route, uav_id=uav_id)  # row 0: the UAV's pad (the base without pads)
    legs = scenario.legs_for(route, uav_id=uav_id)
    n = len(xy)
    out = []
    for i in range(n):
        j = (i + 1) % n
        corners = legs.corner_path(i, j) if legs is not None else np.zeros((0, 2))
        out.append(np.vstack([xy[i : i + 1], corners, xy[j : j + 1]]))
    return out


def flown_path_xy(scenario, uav_id: int, route) -> np.ndarray:
    """(m, 2) the whole closed route as flown: pad, every leg's corners and sites in order, pad again."""
    legs = route_legs_xy(scenario, uav_id, route)
    return np.vstack([legs[0][:1]] + [leg[1:] for leg in legs])


def route_legs_geo(scenario, uav_id: int, route) -> list[list[tuple[float, float]]]:
    """``route_legs_xy`` as (lat, lon) pairs: the ends are the pad's and the sites' own positions (not converted
    back from the plane), the corners ``Scenario.route_corners``' (the ones the missions fly as passing
    waypoints)."""
    pad = scenario.pad_geo(uav_id)
    ends = [pad] + [(scenario.node(nid).lat, scenario.node(nid).lon) for nid in route] + [pad]
    corners = scenario.route_corners(route, uav_id) if scenario.has_zones else [[] for _ in ends[1:]]
    return [[ends[k], *corners[k], ends[k + 1]] for k in range(len(ends) - 1)]


def zone_outlines(scenario) -> list[tuple[Any, np.ndarray, list[np.ndarray]]]:
    """Per zone of ``scenario`` (none without zones): the zone, its outline as drawn ((k, 2) on the plane; a
    circle as a circle) and the rings of its margin, the outline the routes keep to (a keep-out zone grown by its
    margin, the keep-in area shrunk by its: the obstacles ``AirspaceGeometry`` routes around)."""
    from uavplan.model.airspace import MITRE_LIMIT, zone_polygon_xy

    geom = scenario.airspace_geometry()
    if geom is None:
        return []
    import shapely

    out = []
    for z, drawn in geom.shapes:
        routed = shapely.Polygon(zone_polygon_xy(z, scenario.plane))
        grown = routed.buffer(z.margin_m if z.kind == "keep-out" else -z.margin_m, join_style="mitre", mitre_limit=MITRE_LIMIT)
        parts = [] if grown.is_empty or z.margin_m <= 0 else list(getattr(grown, "geoms", [grown]))
        rings = [np.asarray(g.exterior.coords)[:-1] for g in parts]
        out.append((z, np.asarray(drawn.exterior.coords)[:-1], rings))
    return out


def detour_summary(plan, scenario) -> dict[str, Any] | None:
    """What the airspace does to ``plan`` (None when the scenario has no zones and no rally points): the zones
    and rally points, and over one energy cycle of every UAV the legs that fly around a zone, their extra
    length over the straight line (m) and that as a share of those legs' straight length (%)."""
    air = scenario.airspace
    if air is None or air.empty:
        return None
    legs_total = detours = 0
    extra = straight_detoured = 0.0
    for u in plan.uavs:
        xy = scenario.positions_xy(u.route, uav_id=u.id)
        legs = scenario.legs_for(u.route, uav_id=u.id)
        n = len(xy)
        legs_total += n
        if legs is None:
            continue
        for i in range(n):
            j = (i + 1) % n
            if not legs.detour[i, j]:
                continue
            straight = float(np.hypot(*(xy[j] - xy[i])))
            detours += 1
            extra += float(legs.length[i, j]) - straight
            straight_detoured += straight
    return {
        "zones": len(air.zones),
        "keep_out": len(air.keep_out),
        "keep_in": air.keep_in is not None,
        "rally_points": len(air.rally),
        "margin_m": air.margin_m,
        "legs": legs_total,
        "detour_legs": detours,
        "extra_m": extra,
        "extra_pct": 100.0 * extra / straight_detoured if straight_detoured > 0 else 0.0,
    }


__all__ = ["detour_summary", "flown_path_xy", "route_legs_geo", "route_legs_xy", "zone_outlines"]
