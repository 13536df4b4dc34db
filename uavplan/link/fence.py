"""The geofence on the vehicle (issue 25): upload and verify it and the rally points, enable it, say whether it is on.

The fence and rally items come from the scenario's airspace (``uavplan.missions.fence``); they go up
with the mission protocol as MISSION_TYPE_FENCE and MISSION_TYPE_RALLY and are read back and compared
item by item as each firmware keeps them (``storage``; recorded by tools/record_fence.py).

Whether the fence is on is read from the vehicle's parameters, never assumed (recorded defaults in
tests/data/autopilots/*-fence.json):

- ArduPilot: on when ``FENCE_ENABLE`` is 1 and ``FENCE_TYPE`` has bit 4 (the polygons and circles
  uploaded with the mission protocol). ``enable_params`` ORs bit 4 into the vehicle's FENCE_TYPE (the
  default 7 also keeps a circle of FENCE_RADIUS around home and a ceiling of FENCE_ALT_MAX, which stay
  as the operator set them) and sets FENCE_ENABLE 1 (SYS_STATUS then reports the geofence enabled).
- PX4: a fence that is stored is in force unless ``GF_ACTION`` is 0 (none) or 1 (warning only); 1.16's
  default is 2 (hold). ``enable_params`` sets GF_ACTION 2 only when it is 0 or 1, else keeps the
  operator's action (3 return, 4 terminate, 5 land).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from uavplan.errors import UploadError
from uavplan.link.connection import Link
from uavplan.link.mission_protocol import FENCE, RALLY, count_items
from uavplan.link.options import Timeouts
from uavplan.link.params import get_param
from uavplan.missions.items import POSITIONAL_COMMANDS

AP_POLYGON_BIT = 4  # FENCE_TYPE bit of the polygon and circle fences uploaded with the mission protocol
AP_ALT_BIT, AP_CIRCLE_BIT = 1, 2
PX4_ACTIONS = {0: "none", 1: "warning only", 2: "hold", 3: "return", 4: "terminate", 5: "land"}
PX4_ENFORCING = (2, 3, 4, 5)


@dataclass(frozen=True)
class FenceState:
    """Whether the vehicle's fence is on, as read from its parameters; ``text`` says it for an operator."""

    on: bool
    text: str
    params: tuple[tuple[str, float], ...] = ()


def enable_params(link: Link, tgt: tuple[int, int], firmware: str, t: Timeouts) -> dict[str, float]:
    """The parameter values that turn the uploaded fence on (see the module docstring), read from the vehicle first."""
    if firmware == "ardupilot":
        have, _ = get_param(link, "FENCE_TYPE", tgt, firmware, t)
        return {"FENCE_TYPE": float(int(have) | AP_POLYGON_BIT), "FENCE_ENABLE": 1.0}
    action, _ = get_param(link, "GF_ACTION", tgt, firmware, t)
    return {} if int(action) in PX4_ENFORCING else {"GF_ACTION": 2.0}


def fence_state(link: Link, tgt: tuple[int, int], firmware: str, t: Timeouts) -> FenceState:
    """Read the fence parameters and say whether the fence is on (ArduPilot: FENCE_ENABLE, FENCE_TYPE and the limits
    its other bits add; PX4: GF_ACTION)."""
    if firmware == "ardupilot":
        enable = int(get_param(link, "FENCE_ENABLE", tgt, firmware, t)[0])
        ftype = int(get_param(link, "FENCE_TYPE", tgt, firmware, t)[0])
        params: list[tuple[str, float]] = [("FENCE_ENABLE", float(enable)), ("FENCE_TYPE", float(ftype))]
        parts = []
        if ftype & AP_POLYGON_BIT:
            parts.append("the uploaded zones")
        if ftype & AP_CIRCLE_BIT:
            r = get_param(link, "FENCE_RADIUS", tgt, firmware, t)[0]
            params.append(("FENCE_RADIUS", r))
            parts.append(f"a {r:g} m circle around home")
        if ftype & AP_ALT_BIT:
            a = get_param(link, "FENCE_ALT_MAX", tgt, firmware, t)[0]
            params.append(("FENCE_ALT_MAX", a))
            parts.append(f"a {a:g} m ceiling")
        what = ", ".join(parts) or "nothing"
        if enable != 1:
            return FenceState(False, f"off (FENCE_ENABLE {enable})", tuple(params))
        if not ftype & AP_POLYGON_BIT:
            return FenceState(
                False,
                f"off for the uploaded zones (FENCE_ENABLE 1 but FENCE_TYPE {ftype} lacks bit 4; it guards {what})",
                tuple(params),
            )
        return FenceState(True, f"on (FENCE_ENABLE 1, FENCE_TYPE {ftype}: {what})", tuple(params))
    action = int(get_param(link, "GF_ACTION", tgt, firmware, t)[0])
    name = PX4_ACTIONS.get(action, f"action {action}")
    params = [("GF_ACTION", float(action))]
    if action in PX4_ENFORCING:
        return FenceState(True, f"on (GF_ACTION {action}: {name} at a breach)", tuple(params))
    return FenceState(False, f"off (GF_ACTION {action}: {name})", tuple(params))


def stored_counts(link: Link, tgt: tuple[int, int], t: Timeouts) -> tuple[int | None, int | None]:
    """How many fence items and rally points the vehicle holds (one MISSION_REQUEST_LIST each; None when it did not
    say): a cheap look for a fence left by another job when the plan sends none."""
    out: list[int | None] = []
    quick = replace(t, retries=min(t.retries, 1))
    for mt in (FENCE, RALLY):
        try:
            out.append(count_items(link, tgt, mt, quick))
        except UploadError:
            out.append(None)
    return out[0], out[1]


def limit_warnings(state: FenceState, items, firmware: str) -> tuple[str, ...]:
    """ArduPilot's other fences, on with the uploaded zones: a FENCE_RADIUS circle around home that a waypoint lies
    beyond, or a FENCE_ALT_MAX ceiling a waypoint's altitude above home reaches (``items``: the wire mission, seq 0
    home). The vehicle would take its fence action there."""
    if not state.on or firmware != "ardupilot":
        return ()
    from uavplan.model.geo import distance_m

    p = dict(state.params)
    home = items[0] if items else None
    out = []
    located = [it for it in items[1:] if it.command in POSITIONAL_COMMANDS and not (it.x_lat == 0.0 and it.y_lon == 0.0)]
    if "FENCE_RADIUS" in p and home is not None and located:
        far = max(located, key=lambda it: distance_m(home.x_lat, home.y_lon, it.x_lat, it.y_lon))
        d = distance_m(home.x_lat, home.y_lon, far.x_lat, far.y_lon)
        if d > p["FENCE_RADIUS"]:
            out.append(
                f"FENCE_TYPE {int(p['FENCE_TYPE'])} also keeps the vehicle within FENCE_RADIUS {p['FENCE_RADIUS']:g} m of home, "
                f"but item {far.seq} is {d:.0f} m away: the fence will stop the mission there (raise FENCE_RADIUS, or "
                f"set FENCE_TYPE={int(p['FENCE_TYPE']) & ~AP_CIRCLE_BIT})"
            )
    rel = [it for it in located if it.frame in (3, 6)]
    if "FENCE_ALT_MAX" in p and rel:
        high = max(rel, key=lambda it: it.z_m)
        if high.z_m >= p["FENCE_ALT_MAX"]:
            out.append(
                f"FENCE_TYPE {int(p['FENCE_TYPE'])} also holds a ceiling of FENCE_ALT_MAX {p['FENCE_ALT_MAX']:g} m, but item "
                f"{high.seq} flies at {high.z_m:g} m: the fence will stop the mission there (raise FENCE_ALT_MAX)"
            )
    return tuple(out)
