"""Field-safety checks: never fly an infeasible plan without a loud word, warn on thin margins.

A plan that misses a period or the battery endurance is still written (so it can be read and
fixed), but its missions are marked: the export manifest records the plan's feasibility, its
failures and each UAV's slack, and ``export``/``upload`` refuse an infeasible plan's missions
unless the caller allows it (``allow_infeasible``; the CLI's ``--allow-infeasible``), and then
they warn on every run. Messages name those choices as ``names`` (an ``OptionNames``) says.

*Slack* means one thing everywhere in uavplan: the largest extra delay at one battery swap a UAV
absorbs with none of its sites going overdue (``uavplan.analysis.simulate.loop_slack_s``). The per-site
``period − longest revisit`` is called the site's *margin*.

Pure. The gates that refuse missions are ``uavplan.missions.gates``; a plan's failures in words,
``uavplan.planning.failures``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np

from uavplan.options import NAMES, OptionNames

SLACK_WARN_S = 30.0  # below this, plan/report/upload warn (a late battery is the usual field problem)


@dataclass(frozen=True)
class UavSlack:
    """One UAV's slack and the site that sets it (the first to go overdue when its swap runs late)."""

    uav: int
    slack_s: float
    node: int
    node_name: str = ""


def plan_slack(plan, scenario) -> tuple[UavSlack, ...]:
    """Each UAV's slack (s) and its tightest site, in plan order."""
    from uavplan.analysis.simulate import build_loops, loop_slack_node, loop_slack_s

    out = []
    for lp in build_loops(plan, scenario):
        nid = loop_slack_node(lp)
        out.append(UavSlack(uav=lp.uav, slack_s=float(loop_slack_s(lp)), node=int(nid), node_name=scenario.node(nid).name))
    return tuple(out)


def _site(node: int, name: str = "") -> str:
    return f"site {node} ({name!r})" if name else f"site {node}"


def slack_warnings(
    slacks: Iterable[UavSlack], threshold_s: float = SLACK_WARN_S, names: OptionNames = NAMES, bar: str = ""
) -> list[str]:
    """One warning per UAV whose slack is below ``threshold_s``, naming the UAV and its tightest site
    (``bar`` says where the threshold comes from, e.g. the crew's swap spread)."""
    lines = []
    for s in slacks:
        if s.slack_s < threshold_s:
            if s.slack_s < 0:
                what = f"UAV {s.uav} has no slack ({s.slack_s:.1f} s): {_site(s.node, s.node_name)} is overdue even with an on-time swap"
            else:
                what = (
                    f"UAV {s.uav} absorbs only {s.slack_s:.1f} s of extra delay at a battery swap (below {threshold_s:g} s{bar}): "
                    f"{_site(s.node, s.node_name)} goes overdue first"
                )
            lines.append(
                what + f"; have its battery ready first, or plan again with {names.min_slack_s} (or [planner] min_slack_s)"
            )
    return lines


def spread_bar(scenario, threshold_s: float = SLACK_WARN_S) -> tuple[float, str]:
    """The slack warnings' threshold for ``scenario`` and where it comes from: ``threshold_s``, or the crew's swap
    spread (``[fleet] swap_spread_s``) when that is larger."""
    spread = getattr(scenario.fleet, "swap_spread_s", None)
    if spread is not None and spread > threshold_s:
        return float(spread), ", the crew's swap spread [fleet] swap_spread_s"
    return threshold_s, ""


def plan_slack_warnings(plan, scenario, threshold_s: float = SLACK_WARN_S, names: OptionNames = NAMES) -> list[str]:
    """``slack_warnings`` for a plan's feasible UAVs (an infeasible UAV's failures are reported already), below
    ``threshold_s`` or the scenario's swap spread, whichever is larger."""
    failing = {f.uav for f in plan.failures}
    bar_s, bar = spread_bar(scenario, threshold_s)
    return slack_warnings([s for s in plan_slack(plan, scenario) if s.uav not in failing], bar_s, names, bar)


# --------------------------------------------------------------------------- conflicts between UAVs

SAME_ALTITUDE_M = 2.0  # two UAVs whose cruise altitudes are this close share a level: their crossing legs warn
LANDING_SEPARATION_M = 10.0  # landings on pads closer than this ...
LANDING_WINDOW_S = 30.0  # ... within this many seconds of each other warn
LANDING_CHECK_CYCLES = 10  # the first cycles of each UAV the landing check looks at


@dataclass(frozen=True)
class Crossing:
    """Two UAVs at one level whose legs cross in plan view: the first crossing pair and how many there are."""

    uavs: tuple[int, int]
    altitudes_m: tuple[float, float]
    legs: tuple[tuple[str, str], tuple[str, str]]  # (from, to) of each UAV's leg: "site 3", "pad 1", "the base"
    count: int


@dataclass(frozen=True)
class LandingClash:
    """Two UAVs landing on pads closer than LANDING_SEPARATION_M within LANDING_WINDOW_S: the first such pair."""

    uavs: tuple[int, int]
    pad_distance_m: float
    times_s: tuple[float, float]
    cycles: tuple[int, int]  # 1-based
    count: int


def _route_points(plan_uav, scenario) -> tuple[np.ndarray, list[str]]:
    """(k+2, 2) points pad, route sites…, pad on the base plane, and their names."""
    xy = scenario.positions_xy(list(plan_uav.route), uav_id=plan_uav.id)
    pts = np.vstack([xy, xy[:1]])
    pad = f"pad {plan_uav.id}" if scenario.pad_layout != "base" else "the base"
    names = [pad] + [f"site {nid}" for nid in plan_uav.route] + [pad]
    legs = scenario.legs_for(list(plan_uav.route), plan_uav.id) if getattr(scenario, "has_zones", False) else None
    if legs is None or not legs.detour.any():
        return pts, names
    # Around zones (issue 25) a leg is the polyline through its corners: each corner is a point of its own.
    rows = [0, *range(1, len(plan_uav.route) + 1), 0]
    out_pts, out_names = [pts[0]], [names[0]]
    for k in range(len(rows) - 1):
        for c in legs.corner_path(rows[k], rows[k + 1]):
            out_pts.append(c)
            out_names.append(f"a zone corner ({names[k]} -> {names[k + 1]})")
        out_pts.append(pts[k + 1])
        out_names.append(names[k + 1])
    return np.asarray(out_pts), out_names


def segment_crossings(a: np.ndarray, b: np.ndarray, tol_m: float = 1e-6) -> np.ndarray:
    """(La, Lb) bool: which legs of polyline ``a`` (La+1, 2) meet which legs of polyline ``b`` in the plane.

    A proper crossing, or an end of one leg on the other (within ``tol_m``); two legs that only share an end
    point (UAVs flying from one base) do not count: the landing check covers that point.
    """
    p1, p2 = a[:-1][:, None, :], a[1:][:, None, :]
    q1, q2 = b[:-1][None, :, :], b[1:][None, :, :]

    def cross(o, u, v):
        return (u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1]) - (u[..., 1] - o[..., 1]) * (v[..., 0] - o[..., 0])

    d1, d2 = cross(q1, q2, p1), cross(q1, q2, p2)  # sides of p1, p2 relative to leg q
    d3, d4 = cross(p1, p2, q1), cross(p1, p2, q2)
    proper = (d1 * d2 < 0) & (d3 * d4 < 0)
    len_p = np.hypot(*(p2 - p1).transpose(2, 0, 1))
    len_q = np.hypot(*(q2 - q1).transpose(2, 0, 1))

    def on(d, length, pt, s1, s2):  # point ``pt`` within tol of the leg s1-s2 (its line and its extent)
        near_line = np.abs(d) <= tol_m * np.maximum(length, 1e-12)
        lo, hi = np.minimum(s1, s2) - tol_m, np.maximum(s1, s2) + tol_m
        inside = ((pt >= lo) & (pt <= hi)).all(axis=-1)
        shared = (np.hypot(*(pt - s1).transpose(2, 0, 1)) <= tol_m) | (np.hypot(*(pt - s2).transpose(2, 0, 1)) <= tol_m)
        return near_line & inside & ~shared

    pb = np.broadcast_shapes(p1.shape, q1.shape)
    P1, P2, Q1, Q2 = (np.broadcast_to(v, pb) for v in (p1, p2, q1, q2))
    touch = on(d1, len_q, P1, Q1, Q2) | on(d2, len_q, P2, Q1, Q2) | on(d3, len_p, Q1, P1, P2) | on(d4, len_p, Q2, P1, P2)
    return proper | touch


def route_crossings(plan, scenario, same_altitude_m: float = SAME_ALTITUDE_M) -> list[Crossing]:
    """Every pair of UAVs within ``same_altitude_m`` of one cruise altitude whose legs cross in plan view."""
    routes = [(u, *_route_points(u, scenario), scenario.fleet.cruise_altitude_m(u.id)) for u in plan.uavs]
    out = []
    for i, (ua, pa, na, ha) in enumerate(routes):
        for ub, pb, nb, hb in routes[i + 1 :]:
            if abs(ha - hb) > same_altitude_m + 1e-9:
                continue
            hit = segment_crossings(pa, pb)
            if not hit.any():
                continue
            la, lb = (int(v) for v in np.argwhere(hit)[0])
            out.append(
                Crossing(
                    uavs=(ua.id, ub.id),
                    altitudes_m=(ha, hb),
                    legs=((na[la], na[la + 1]), (nb[lb], nb[lb + 1])),
                    count=int(hit.sum()),
                )
            )
    return out


def landing_clashes(
    plan,
    scenario,
    separation_m: float = LANDING_SEPARATION_M,
    window_s: float = LANDING_WINDOW_S,
    cycles: int = LANDING_CHECK_CYCLES,
) -> list[LandingClash]:
    """Pairs of UAVs whose pads are closer than ``separation_m`` and whose predicted landings fall within
    ``window_s`` of each other in their first ``cycles`` cycles: every UAV takes off at t = 0 and lands at
    ``S + k (S + Δ)`` (its flight time S, loop period S + Δ, k = 0, 1, …), as ``uavplan simulate`` flies them."""
    k = np.arange(cycles)
    land = {u.id: u.flight_time_s + k * u.loop_period_s for u in plan.uavs}
    pads = {u.id: np.asarray(scenario.pad_xy(u.id)) for u in plan.uavs}
    out = []
    ids = [u.id for u in plan.uavs]
    for i, a in enumerate(ids):
        for b in ids[i + 1 :]:
            dist = float(np.hypot(*(pads[a] - pads[b])))
            if dist >= separation_m - 1e-6:
                continue
            ta, tb = land[a], land[b]
            horizon = min(ta[-1], tb[-1])  # both UAVs' landings up to here are in their first cycles
            near = np.abs(ta[:, None] - tb[None, :]) <= window_s
            near &= (ta[:, None] <= horizon + window_s) & (tb[None, :] <= horizon + window_s)
            if not near.any():
                continue
            idx = np.argwhere(near)
            ka, kb = (int(v) for v in idx[int(np.argmin(np.minimum(ta[idx[:, 0]], tb[idx[:, 1]])))])  # the earliest
            out.append(LandingClash((a, b), dist, (float(ta[ka]), float(tb[kb])), (ka + 1, kb + 1), int(near.sum())))
    return out


def conflict_warnings(plan, scenario) -> list[str]:
    """The warnings of ``route_crossings`` and ``landing_clashes``, one per pair of UAVs."""
    lines = []
    step = scenario.fleet.altitude_step
    for c in route_crossings(plan, scenario):
        (a, b), (la, lb) = c.uavs, c.legs
        more = f" (and {c.count - 1} more crossing leg pair(s))" if c.count > 1 else ""
        level = (
            f"{c.altitudes_m[0]:g} m"
            if c.altitudes_m[0] == c.altitudes_m[1]
            else f"{c.altitudes_m[0]:g} and {c.altitudes_m[1]:g} m"
        )
        lines.append(
            f"UAV {a} and UAV {b} cruise at {level} and their routes cross: UAV {a}'s leg {la[0]} -> {la[1]} crosses "
            f"UAV {b}'s leg {lb[0]} -> {lb[1]}{more}; separate their altitudes with [fleet] altitude_step_m "
            f"(now {step:g} m; more than {SAME_ALTITUDE_M:g} m, e.g. 5 m per UAV)"
        )
    for lc in landing_clashes(plan, scenario):
        (a, b), (ta, tb), (ka, kb) = lc.uavs, lc.times_s, lc.cycles
        where = "the same point" if lc.pad_distance_m < 1e-6 else f"pads {lc.pad_distance_m:.1f} m apart"
        more = f" ({lc.count} landings within {LANDING_WINDOW_S:g} s of each other in their first {LANDING_CHECK_CYCLES} cycles)"
        lines.append(
            f"UAV {a} and UAV {b} land on {where} {abs(ta - tb):.1f} s apart: UAV {a} at {ta:.1f} s (cycle {ka}), "
            f"UAV {b} at {tb:.1f} s (cycle {kb}), all taking off at t = 0{more if lc.count > 1 else ''}; give them pads at "
            f"least {LANDING_SEPARATION_M:g} m apart ([base] pads), or stagger their take-offs by more than {LANDING_WINDOW_S:g} s"
        )
    return lines


def plan_safety_warnings(plan, scenario, threshold_s: float = SLACK_WARN_S, names: OptionNames = NAMES) -> list[str]:
    """What ``plan``, ``replan`` and ``report`` warn about: thin slack (``plan_slack_warnings``), then crossing routes
    at one altitude and close landings (``conflict_warnings``)."""
    return plan_slack_warnings(plan, scenario, threshold_s, names) + conflict_warnings(plan, scenario)


def plan_record(plan, scenario) -> dict[str, Any]:
    """What an export manifest records about its plan: feasibility, failures, slack per UAV."""
    from uavplan.planning.plan import failure_dict

    slacks = plan_slack(plan, scenario)
    return {
        "feasible": plan.feasible,
        "failures": [failure_dict(f) for f in plan.failures],
        "min_slack_s": float(getattr(plan, "min_slack_s", 0.0)),
        "slack": {str(s.uav): {"slack_s": s.slack_s, "node": s.node, "name": s.node_name} for s in slacks},
    }


__all__ = [
    "SLACK_WARN_S",
    "Crossing",
    "LANDING_CHECK_CYCLES",
    "LANDING_SEPARATION_M",
    "LANDING_WINDOW_S",
    "LandingClash",
    "SAME_ALTITUDE_M",
    "UavSlack",
    "conflict_warnings",
    "landing_clashes",
    "plan_record",
    "plan_slack",
    "plan_safety_warnings",
    "plan_slack_warnings",
    "route_crossings",
    "segment_crossings",
    "slack_warnings",
]
