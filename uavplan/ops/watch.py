"""The watch: per-site revisit clocks, vehicle states and early alarms from MAVLink telemetry.

``Watch`` is a pure state machine: ``feed(sysid, msg, now)`` with each message a vehicle sends
and ``tick(now)`` a few times a second; both return the events they cause (JSON-ready dicts:
``visit``, ``alarm``, ``clear``, ``state``). ``now`` is the watch's clock in seconds (monotonic
time times ``WatchConfig.time_scale``, so a simulator at 10x speed-up is watched in its own
seconds); it never reads a clock, a socket or a file, so tests drive it with any clock.

A visit is a MISSION_ITEM_REACHED of a mission item that visits a site, stamped with the
vehicle's latest ``time_boot_ms`` (what the SITL tests take as the truth); when the autopilot
reports none for that item, the closest approach within ``visit_radius_m`` while it was the
current item, taken when the vehicle moves on. Predictions come from the plan's timing model:
each vehicle's mission timeline (``uavplan.link.flying.mission_timeline``, the same durations
the planner used) anchored at the last item the vehicle completed, pushed back by however long
the current item has overrun.

A vehicle not known to hold its UAV's mission (``distrust``: the live loop's download at the start
found another) raises a ``wrong-mission`` alarm; none of its visits are credited and it predicts
none, until ``trust``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping

from uavplan.errors import MissionError, UavplanError
from uavplan.link import mavlink
from uavplan.link.flying import ItemTime, mission_timeline, mode_name, nominal_offsets, report_waypoints, waypoint_holds
from uavplan.missions.items import MissionItem

# A position visit waits this long (wall seconds) for the autopilot's own report of the item.
POSITION_CONFIRM_S = 2.0

CLIMBED_M = 2.0  # above home while armed: it took off (a patrol's sortie was flown, not only armed)
STATES = ("waiting", "flying", "landing", "swap", "ground", "lost")


@dataclass(frozen=True)
class SiteInfo:
    id: int
    name: str
    period_s: float
    lat: float
    lon: float

    @property
    def label(self) -> str:
        return f"site {self.id} ({self.name})" if self.name else f"site {self.id}"


@dataclass(frozen=True)
class VehiclePlan:
    """One UAV's mission as the watch follows it."""

    uav_id: int
    firmware: str
    items: tuple[MissionItem, ...]  # wire items (ArduPilot: home at seq 0)
    seq_site: dict[int, int]  # wire seq of a NAV_WAYPOINT -> the site it visits
    timeline: tuple[ItemTime, ...]
    home: tuple[float, float, float]
    swap_s: float
    sortie: bool  # one cycle per mission: the operator swaps and restarts it
    # wire seq of a NAV_WAYPOINT -> its time at the site after the arrival (hold, heading turn); None: from the items
    holds: dict[int, float] | None = None

    @property
    def offsets(self) -> dict[int, float]:
        return nominal_offsets(list(self.timeline))

    @cached_property
    def seq_wp(self) -> dict[int, int]:
        """Wire seq -> the NAV_WAYPOINT a MISSION_ITEM_REACHED of it reports (``report_waypoints``): a waypoint's
        DO items up to the next NAV item count as the waypoint."""
        return report_waypoints(list(self.items), self.firmware)

    @cached_property
    def _holds(self) -> dict[int, float]:
        return waypoint_holds(list(self.items), self.firmware) if self.holds is None else dict(self.holds)

    def hold_s(self, seq: int) -> float:
        """A waypoint's time at its site between the arrival (the visit) and its last report (0 for other items):
        its hold, and the turn to a heading when one follows (ArduCopter's CONDITION_YAW runs after the hold)."""
        return float(self._holds.get(seq, 0.0))

    def plain_hold_s(self, seq: int) -> float:
        """A waypoint's own hold (param1, as its firmware keeps it): the time between its arrival and its own report."""
        it = next((i for i in self.items if i.seq == seq), None)
        if it is None or not math.isfinite(it.param1):
            return 0.0
        h = max(float(it.param1), 0.0)
        return float(int(h)) if self.firmware == "ardupilot" else h


@dataclass(frozen=True)
class WatchPlan:
    """What the watch knows about a plan: its sites and each UAV's mission."""

    sites: dict[int, SiteInfo]
    vehicles: dict[int, VehiclePlan]
    source: str = ""
    swap: str = "sortie"
    cycles: int = 1
    feasible: bool = True


OFFSET_WINDOW_S = 2.0  # wall seconds of messages over which the vehicle clock's offset is the smallest seen


@dataclass(frozen=True)
class WatchConfig:
    """Thresholds. ``lost_after_s`` is wall-clock seconds (a link property); the others are in the
    watch's clock (mission seconds)."""

    lost_after_s: float = 5.0
    battery_low_pct: float = 25.0
    soon_s: float = 60.0
    swap_grace_s: float = 2.0
    visit_radius_m: float = 3.0
    time_scale: float = 1.0
    late_tol_s: float = 0.5
    # A late swap is raised only once it has stood this long (mission seconds): ArduCopter's take-off after
    # NAV_DELAY spends a few seconds on the ground spinning up, which raised and cleared the alarm within 5 s.
    late_swap_confirm_s: float = 10.0
    # A vehicle whose battery reading has not changed after this long armed reports no real battery data
    # (SITL without a battery monitor reads 0 %): one "no battery data" alarm, never "battery 0 %" per take-off.
    battery_static_s: float = 120.0

    def __post_init__(self) -> None:
        for f in (
            "lost_after_s",
            "soon_s",
            "swap_grace_s",
            "visit_radius_m",
            "time_scale",
            "late_tol_s",
            "late_swap_confirm_s",
            "battery_static_s",
        ):
            v = getattr(self, f)
            if not (math.isfinite(v) and v >= 0) or (f in ("time_scale", "lost_after_s") and v <= 0):
                raise UavplanError(
                    f"watch: {f} must be a finite number {'> 0' if f in ('time_scale', 'lost_after_s') else '>= 0'}, got {v}"
                )
        if not 0 <= self.battery_low_pct <= 100:
            raise UavplanError(f"watch: battery_low_pct must be 0..100, got {self.battery_low_pct}")


# --------------------------------------------------------------------------- building a WatchPlan


def seq_sites(items: list[MissionItem], route: list[int], where: str, corners: list[int] | None = None) -> dict[int, int]:
    """Wire seq of each NAV_WAYPOINT that visits a site -> that site: each cycle's waypoints visit route[0],
    route[1], … in order (how ``uavplan.missions.items.build_mission`` lays out every cycle). ``corners[k]``
    (issue 25): how many passing waypoints (a leg's corners around a zone) come before route[k], the last entry
    those on the way home; they are never visits. A report of any seq after a waypoint up to the next NAV item (a
    site's DO items, issue 26) is credited to that waypoint's site: ``VehiclePlan.seq_wp``."""
    wps = [it.seq for it in items if it.command == mavlink.MAV_CMD_NAV_WAYPOINT and not (it.seq == 0 and _has_home(items))]
    if not route:
        raise MissionError(f"{where}: the plan gives this UAV no route")
    cycle: list[int | None] = []
    for k in range(len(route) + 1):
        cycle += [None] * (corners[k] if corners else 0)
        if k < len(route):
            cycle.append(route[k])
    if len(wps) % len(cycle):
        passing = len(cycle) - len(route)
        what = (
            f"{len(cycle)} waypoints ({len(route)} sites and {passing} passing corners)"
            if passing
            else f"{len(route)}-site route"
        )
        raise MissionError(
            f"{where}: the mission has {len(wps)} waypoints, not a whole number of cycles of its {what}; "
            f"export the plan again (was the mission file edited?)"
        )
    out: dict[int, int] = {}
    for k, seq in enumerate(wps):
        site = cycle[k % len(cycle)]
        if site is not None:
            out[seq] = site
    return out


def _check_corners(
    wire: list[MissionItem], ss: dict[int, int], legs: list[list[tuple[float, float]]], where: str, check_m: float
) -> None:
    """Every passing waypoint lies within ``check_m`` of the corner the plan's legs turn at (issue 25): a mission whose
    corners are not these flies another path than the one planned around the zones."""
    from uavplan.model.geo import distance_m

    expected = [c for leg in legs for c in leg]
    passing = [
        it
        for it in wire
        if it.command == mavlink.MAV_CMD_NAV_WAYPOINT and it.seq not in ss and not (it.seq == 0 and _has_home(wire))
    ]
    # Each cycle's passing waypoints in order: the corners of leg 0 (before the first site) … and those home.
    for k, it in enumerate(passing):
        lat, lon = expected[k % len(expected)]
        d = distance_m(it.x_lat, it.y_lon, lat, lon)
        if d > check_m:
            raise MissionError(
                f"{where}: mission item {it.seq} is {d:.1f} m from the zone corner the plan's legs turn at; "
                f"the missions do not fly this plan's path around the zones (export it again)"
            )


def _has_home(items) -> bool:
    return bool(items) and items[0].seq == 0 and items[0].frame == mavlink.MAV_FRAME_GLOBAL


def watch_plan(
    plan, scenario, missions, *, swap: str = "sortie", cycles: int = 1, source: str = "", check_m: float = 1.0
) -> WatchPlan:
    """A ``WatchPlan`` from a Plan, its Scenario and the Missions flown (``uavplan.missions.items.Mission``).

    Every waypoint must lie within ``check_m`` of the site the layout says it visits, else
    ``MissionError``: a watch that credits visits to the wrong sites is worse than none.
    """
    from uavplan.model.geo import distance_m

    sites = {n.id: SiteInfo(n.id, n.name, float(n.period_s), n.lat, n.lon) for n in scenario.nodes}
    vehicles: dict[int, VehiclePlan] = {}
    for m in missions:
        where = f"UAV {m.uav_id}"
        try:
            route = list(plan.uav(m.uav_id).route)
        except UavplanError:
            raise MissionError(f"{where}: has a mission but is not in the plan ({source or 'plan.json'})") from None
        wire = m.wire_items()
        legs = scenario.route_corners(route, m.uav_id) if getattr(scenario, "has_zones", False) else None
        ss = seq_sites(wire, route, where, corners=[len(c) for c in legs] if legs else None)
        for seq, site in ss.items():
            it = wire[seq]
            s = sites[site]
            d = distance_m(it.x_lat, it.y_lon, s.lat, s.lon)
            if d > check_m:
                raise MissionError(
                    f"{where}: mission item {seq} is {d:.1f} m from {s.label}, which the plan says it visits; "
                    f"the missions do not belong to this plan.json (export it again)"
                )
        if legs:
            _check_corners(wire, ss, legs, where, check_m)
        own = scenario.for_uav(m.uav_id)  # a roster's UAV: its own timing model and its base's swap (issue 27)
        tl = mission_timeline(wire, m.firmware, own.timing, m.home)
        vehicles[m.uav_id] = VehiclePlan(
            holds=waypoint_holds(wire, m.firmware, own.timing),
            uav_id=m.uav_id,
            firmware=m.firmware,
            items=tuple(wire),
            seq_site=ss,
            timeline=tuple(tl),
            home=m.home,
            swap_s=float(own.swap_total_s),
            sortie=swap == "sortie",
        )
    return WatchPlan(sites, vehicles, source, swap, cycles, bool(plan.feasible))


def load_watch_plan(outdir: str | Path, firmware: str | None = None):
    """(WatchPlan, plan, scenario, manifest) from an export folder holding plan.json and a manifest.

    A split export (each UAV in its own firmware, issue 27) is watched whole without ``firmware``: the manifest
    returned is the two merged, its "firmware" "own", "firmwares" the firmwares it holds, "uavs" every UAV's."""
    from uavplan.missions.formats import export_manifests, load_export
    from uavplan.planning.plan import load_plan

    outdir = Path(outdir)
    if not outdir.is_dir():
        raise MissionError(f"{outdir}: not a folder (watch needs the export folder with plan.json and missions-*.json)")
    found = export_manifests(outdir, firmware)
    man = dict(found[0][2])
    if len(found) > 1:
        man["firmware"] = "own"
        man["uavs"] = sorted((u for _, _, m in found for u in m["uavs"]), key=lambda u: u["id"])
    man["firmwares"] = [fw for fw, _, _ in found]
    plan_json = _plan_of_export(outdir, man)
    plan, scen = load_plan(plan_json)
    for _, mpath, m in found:
        _check_exported_from(plan, m, plan_json, mpath)
    missions = load_export(outdir, firmware)
    wp = watch_plan(plan, scen, missions, swap=man.get("swap", "sortie"), cycles=int(man.get("cycles", 1)), source=str(outdir))
    return wp, plan, scen, man


def _plan_of_export(outdir: Path, man: dict) -> Path:
    """The plan.json the export's missions come from: the one in the folder, else where the manifest says
    (``plan_path``, relative to the folder: ``export … -o elsewhere/`` records it)."""
    here = outdir / "plan.json"
    if here.is_file():
        return here
    rec = man.get("plan_path")
    if not rec:
        raise MissionError(
            f"{outdir}: no plan.json, and its manifest does not say where its plan is (an export of an older uavplan); "
            f"export again (`uavplan export PLAN.json -o {outdir}`) or copy the plan.json into the folder"
        )
    path = (outdir / rec).resolve()
    if not path.is_file():
        raise MissionError(f"{outdir}: its plan {rec!r} is not there (looked for {path}); put it back, or export again")
    return path


def _check_exported_from(plan, man: dict, plan_json: Path, mpath: Path) -> None:
    """Refuse a plan whose routes are not the manifest's: the visits would be credited to the wrong sites."""
    routes = {u.id: list(u.route) for u in plan.uavs}
    for u in man.get("uavs", []):
        if "route" in u and routes.get(u["id"]) != list(u["route"]):
            raise MissionError(
                f"{mpath}: UAV {u['id']}'s missions were not exported from {plan_json} (their routes differ); "
                f"export that plan again, or watch the folder of the plan they came from"
            )


# --------------------------------------------------------------------------- runtime state


@dataclass
class _Site:
    info: SiteInfo
    last_t: float | None = None
    last_uav: int | None = None
    last_boot: float | None = None
    visits: int = 0
    next_t: float | None = None
    next_uav: int | None = None


@dataclass
class _Vehicle:
    uav: int
    sysid: int
    plan: VehiclePlan
    offsets: dict[int, float] = field(default_factory=dict)
    compid: int = mavlink.MAV_COMP_ID_AUTOPILOT1  # only the autopilot's messages count
    heard: float | None = None
    received: float | None = None  # its latest message at the ground station, fed or still queued (Watch.received)
    boot_s: float | None = None
    offset: float = 0.0  # watch time - vehicle boot time (the smallest seen lately: see Watch._offset)
    offsets_seen: deque = field(default_factory=deque)  # (watch time, watch time - boot time) of recent messages
    armed: bool = False
    mode: str = "?"
    cur: int | None = None
    battery: int | None = None
    gps_fix: int | None = None  # GPS_RAW_INT fix_type (3 = 3D); None until the vehicle reports one
    battery_first: int | None = None  # the first reading: a battery that never leaves it gives no data
    battery_changed: bool = False
    armed_s: float = 0.0  # mission seconds armed so far (for the battery's no-data test)
    armed_since: float | None = None
    late_since: float | None = None  # when the swap overrun first passed the grace (for the hysteresis)
    lat: float = math.nan
    lon: float = math.nan
    alt_m: float = math.nan
    heading_deg: float = math.nan  # GLOBAL_POSITION_INT hdg
    anchor: tuple[int, float] | None = None  # (seq, watch time) of the last completed item
    start_t: float | None = None  # the mission's planned start as first seen (for the lag)
    last_reached: int | None = None
    landed_t: float | None = None  # when it last came down (for the swap)
    flown: bool = False
    # Counted as the messages are fed, not at ticks (a tick may come after a whole flight's backlog): how many times
    # it was seen to arm, and whether it has been CLIMBED_M above home while armed since its last arm.
    arms: int = 0
    climbed: bool = False
    hb_from: float | None = None  # count_disarmed_from: its HEARTBEATs received from this watch time on ...
    hb_disarmed: int = 0  # ... that reported it disarmed
    finished: bool = False  # disarmed after flying (the mission's end, or a landing the operator ended)
    ended: bool = False  # the mission pointer went back to its start: the mission is over until re-armed
    # After a replan switched it to a new mission in the air: the highest item seq that shows it flies the new
    # one from its start. Until a MISSION_CURRENT or MISSION_ITEM_REACHED at or below it, its reports may still be
    # the old mission's (queued while the replan uploaded), numbered differently: none of them is credited.
    await_start: int | None = None
    near: tuple[int, float, float, float] | None = None  # (seq, distance, watch time, boot s) closest approach
    pending: tuple[int, int, float, float, float] | None = None  # (seq, site, t, boot, since) position visit to confirm
    state: str = "waiting"
    lag_s: float | None = None
    next_site: int | None = None
    next_eta: float | None = None
    # Silent on the ground until then (watch time): a battery swap that power-cycles it (``Watch.expect_silence``).
    quiet_until: float | None = None
    repeats: bool = False  # its sortie is flown again after each swap (``Watch.repeat``: a patrol relaunches it)
    closing: bool = False  # its last sortie by design (a patrol's last cycle, or a stop): its sites' end is no alarm
    problem: str | None = None  # why the vehicle is not known to hold its mission (None: trusted, its visits count)
    uncredited: int = 0  # its visits not credited while it was not trusted


def _f(x: float | None, nd: int = 1) -> float | None:
    return None if x is None or not math.isfinite(x) else round(float(x), nd)


class Watch:
    """The state machine (module docstring). ``sysids``: UAV id -> the vehicle's system id; ``compids``:
    UAV id -> its autopilot's component id (default 1). Messages of other components of the vehicle
    (PX4 SITL sends heartbeats from several) are ignored."""

    def __init__(
        self,
        plan: WatchPlan,
        sysids: dict[int, int],
        config: WatchConfig | None = None,
        now: float = 0.0,
        compids: dict[int, int] | None = None,
    ) -> None:
        self._compids = dict(compids or {})
        self.config = config or WatchConfig()
        self.plan = plan
        self.start_t = now
        self.sites: dict[int, _Site] = {sid: _Site(info) for sid, info in plan.sites.items()}
        self.vehicles: dict[int, _Vehicle] = {}
        self.by_sysid: dict[int, _Vehicle] = {}
        self.alarms: dict[tuple, dict] = {}  # active alarms by key
        self.lost: set[int] = set()
        self._set_vehicles(plan, sysids)

    def _set_vehicles(self, plan: WatchPlan, sysids: dict[int, int]) -> None:
        missing = sorted(set(plan.vehicles) - set(sysids))
        if missing:
            raise UavplanError(f"watch: no vehicle (sysid) for UAV {', '.join(map(str, missing))}")
        old = self.vehicles
        self.vehicles = {}
        for uid, vp in plan.vehicles.items():
            v = old.get(uid)
            if v is None:
                v = _Vehicle(uid, sysids[uid], vp, vp.offsets, self._compids.get(uid, mavlink.MAV_COMP_ID_AUTOPILOT1))
            else:
                v.plan, v.offsets = vp, vp.offsets
                v.anchor, v.start_t, v.last_reached, v.near = None, None, None, None
            self.vehicles[uid] = v
        self.by_sysid = {v.sysid: v for v in self.vehicles.values()}

    # -- input ---------------------------------------------------------------------------------
    def received(self, sysid: int, compid: int, t: float) -> None:
        """A message of vehicle ``sysid`` (component ``compid``) reached the ground station at ``t`` and is not fed
        yet: a loop behind on its messages (``uavplan.ops.live``) does not call a vehicle lost that it has heard."""
        v = self.by_sysid.get(sysid)
        if v is not None and compid == v.compid and (v.received is None or t > v.received):
            v.received = t

    def count_disarmed_from(self, uav: int, t: float) -> None:
        """Count UAV ``uav``'s HEARTBEATs received from watch time ``t`` on that report it disarmed (``hb_disarmed``):
        after a launch whose arm was accepted at ``t``, those say it is not armed now, whatever the loop's backlog."""
        v = self.vehicles[uav]
        v.hb_from, v.hb_disarmed = t, 0

    def feed(self, sysid: int, msg: Any, now: float) -> list[dict]:
        """One message from vehicle ``sysid``; ``msg`` is a pymavlink message (or anything with
        ``get_type()`` and its fields as attributes)."""
        v = self.by_sysid.get(sysid)
        if v is None:
            return []
        comp = msg.get_srcComponent() if hasattr(msg, "get_srcComponent") else None
        if comp is not None and comp != v.compid:
            return []
        ev: list[dict] = []
        v.heard = now
        mtype = msg.get_type()
        tb = getattr(msg, "time_boot_ms", None)
        if tb is not None:
            b = tb / 1000.0
            if v.boot_s is not None and b < v.boot_s - 60.0:  # a reboot resets the clock
                v.offsets_seen.clear()
                v.boot_s = None
            if v.boot_s is None or b >= v.boot_s:
                v.boot_s = b
                v.offset = self._offset(v, now - b, now)
        if mtype == "HEARTBEAT":
            if msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
                return ev
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if not armed and v.hb_from is not None and now >= v.hb_from:
                v.hb_disarmed += 1
            if armed and not v.armed:
                v.ended = v.finished = False  # (re)armed: a new run of the mission starts from its first report
                v.anchor, v.last_reached, v.near = None, None, None
                v.arms, v.climbed = v.arms + 1, False
            if v.armed and not armed and v.flown:
                v.landed_t = now  # disarmed after the flight: on the ground from here
                v.finished = True
            if armed and v.armed_since is None:
                v.armed_since = now
            elif not armed and v.armed_since is not None:
                v.armed_s += now - v.armed_since
                v.armed_since = None
            v.armed = armed
            v.mode = mode_name(v.plan.firmware, msg.custom_mode)
        elif mtype in ("MISSION_ITEM_REACHED", "MISSION_CURRENT") and v.await_start is not None and int(msg.seq) > v.await_start:
            pass  # the old mission's numbering, or not yet restarted: never credited to the new mission's sites
        elif mtype == "MISSION_ITEM_REACHED":
            v.await_start = None
            ev += self._reached(v, int(msg.seq), now)
        elif mtype == "MISSION_CURRENT":
            v.await_start = None
            ev += self._current(v, int(msg.seq), now)
        elif mtype == "GLOBAL_POSITION_INT":
            v.lat, v.lon, v.alt_m = msg.lat / 1e7, msg.lon / 1e7, msg.relative_alt / 1000.0
            v.climbed = v.climbed or (v.armed and v.alt_m >= CLIMBED_M)
            hdg = getattr(msg, "hdg", 65535)
            v.heading_deg = hdg / 100.0 if hdg != 65535 else math.nan  # UINT16_MAX: not known
            if v.await_start is None:
                self._approach(v, now)
        elif mtype == "GPS_RAW_INT":
            v.gps_fix = int(msg.fix_type)
        elif mtype == "SYS_STATUS":
            v.battery = None if msg.battery_remaining < 0 else int(msg.battery_remaining)  # -1: not known
            if v.battery is not None:
                if v.battery_first is None:
                    v.battery_first = v.battery
                elif v.battery != v.battery_first:
                    v.battery_changed = True
        return ev

    def _offset(self, v: _Vehicle, cand: float, now: float) -> float:
        """Watch time - vehicle boot time, as the smallest (arrival - stamp) over the last ``OFFSET_WINDOW_S`` of
        wall time: a message delayed on the link or by a busy host only ever arrives late, so the least delayed
        one is the best estimate (a stall of 10 ms at 100x speed was a second of error), while the window still
        follows a simulator that runs slower than its nominal speed."""
        seen = v.offsets_seen
        seen.append((now, cand))
        horizon = now - OFFSET_WINDOW_S * self.config.time_scale
        while seen and seen[0][0] < horizon:
            seen.popleft()
        return min(c for _, c in seen)

    def _stamp(self, v: _Vehicle, now: float) -> tuple[float, float | None]:
        """(watch time, vehicle boot s) of something that happens now on ``v``."""
        if v.boot_s is None:
            return now, None
        return v.boot_s + v.offset, v.boot_s

    def _reached(self, v: _Vehicle, seq: int, now: float) -> list[dict]:
        # A site's DO item reported at the end of its hold (PX4: the last one after the waypoint; ArduCopter: a
        # CONDITION_YAW or DO_MOUNT_CONTROL) is the waypoint's report. ArduCopter can report both the waypoint and,
        # after the turn to a heading, its CONDITION_YAW: one visit, so repeats are judged on the waypoint.
        raw = seq
        seq = v.plan.seq_wp.get(seq, seq)
        if seq == v.last_reached:
            return []  # PX4 repeats the last one about once a second
        v.last_reached = seq
        t, boot = self._stamp(v, now)
        ev: list[dict] = []
        r = self._item(v, seq)
        if v.anchor is not None and seq < v.anchor[0]:
            # ArduCopter after the final LAND: disarms, the pointer goes back to item 1 (reached again).
            v.ended = True
            return ev
        if r is not None:
            self._anchor(v, seq, t)
            if r.kind in ("land", "rtl"):
                v.landed_t = t
        site = v.plan.seq_site.get(seq)
        if v.pending is not None and v.pending[0] == seq:
            v.pending = None  # the autopilot reported it after moving on (PX4): the report is the visit
        elif v.pending is not None:
            ev += self._commit(v)
        if site is not None and v.problem is None:
            # reported when the hold ends (the waypoint itself) or after the turn to its heading too (a DO item after
            # it): the visit is the arrival
            hold = v.plan.hold_s(seq) if raw != seq else v.plan.plain_hold_s(seq)
            ev.append(self._visit(v, site, seq, t - hold, None if boot is None else boot - hold, "reached"))
        elif site is not None:
            v.uncredited += 1  # a vehicle that does not hold its UAV's mission visits other sites than these
        if v.near is not None and v.near[0] == seq:
            v.near = None
        return ev

    def _current(self, v: _Vehicle, seq: int, now: float) -> list[dict]:
        ev: list[dict] = []
        if seq == v.cur:
            return ev
        prev, v.cur = v.cur, seq
        if prev is None:
            return ev
        t, boot = self._stamp(v, now)
        # Moved on from a waypoint the autopilot has not reported: the closest approach counts, unless
        # the report comes soon after (PX4 may advance its current item first).
        if v.near is not None and v.near[0] == prev and prev != v.last_reached:
            site = v.plan.seq_site.get(prev)
            if site is not None:
                if v.pending is not None:
                    ev += self._commit(v)
                v.pending = (prev, site, v.near[2], v.near[3], now)
        v.near = None
        if seq == prev + 1 and (v.anchor is None or v.anchor[0] < prev) and prev in v.offsets:
            self._anchor(v, prev, t)  # completed without a MISSION_ITEM_REACHED (e.g. a command)
            r = self._item(v, prev)
            if r is not None and r.kind in ("land", "rtl"):
                v.landed_t = t
        return ev

    def _commit(self, v: _Vehicle) -> list[dict]:
        """Count a pending position visit (no report came for it)."""
        if v.pending is None:
            return []
        seq, site, t, boot, _ = v.pending
        v.pending = None
        if v.problem is not None:
            v.uncredited += 1
            return []
        return [self._visit(v, site, seq, t, boot, "position")]

    def _approach(self, v: _Vehicle, now: float) -> None:
        if v.cur is None or v.cur not in v.plan.seq_site or not v.armed:
            return
        s = self.plan.sites.get(v.plan.seq_site[v.cur])
        if s is None:
            return
        # Small distances: an equirectangular approximation is exact to millimetres here.
        dy = (v.lat - s.lat) * 111_320.0
        dx = (v.lon - s.lon) * 111_320.0 * math.cos(math.radians(s.lat))
        d = math.hypot(dx, dy)
        if d <= self.config.visit_radius_m and (v.near is None or v.near[0] != v.cur or d < v.near[1]):
            t, boot = self._stamp(v, now)
            v.near = (v.cur, d, t, boot if boot is not None else math.nan)

    def _item(self, v: _Vehicle, seq: int) -> ItemTime | None:
        for r in v.plan.timeline:
            if r.seq == seq:
                return r
        return None

    def _anchor(self, v: _Vehicle, seq: int, t: float) -> None:
        if seq not in v.offsets:
            return
        v.anchor = (seq, t)
        v.flown = True
        start = t - v.offsets[seq]
        if v.start_t is None:
            v.start_t = start

    def _visit(self, v: _Vehicle, site: int, seq: int, t: float, boot: float | None, source: str) -> dict:
        s = self.sites.get(site)
        gap = None
        if s is None:
            return {"event": "visit", "t": _f(t, 3), "site": site, "uav": v.uav, "seq": seq, "source": source}
        if s.last_t is not None:
            gap = t - s.last_t
            if s.last_uav == v.uav and s.last_boot is not None and boot is not None and 0 <= boot - s.last_boot < 2 * gap + 10:
                gap = boot - s.last_boot  # the same vehicle's own clock: exact, whatever the link's latency
        s.last_t, s.last_uav = t, v.uav
        s.last_boot = boot if boot is not None and math.isfinite(boot) else None
        s.visits += 1
        late = None if gap is None else max(0.0, gap - s.info.period_s)
        return {
            "event": "visit",
            "t": _f(t, 3),
            "site": site,
            "name": s.info.name,
            "uav": v.uav,
            "sysid": v.sysid,
            "seq": seq,
            "boot_s": None if boot is None or not math.isfinite(boot) else round(boot, 3),
            "source": source,
            "gap_s": _f(gap, 3),
            "period_s": s.info.period_s,
            "late_s": _f(late, 3),
        }

    # -- predictions ---------------------------------------------------------------------------
    def _predictions(self, v: _Vehicle, now: float) -> list[tuple[int, int, float]]:
        """(seq, site, predicted watch time) of the vehicle's coming visits, soonest first."""
        if v.state == "lost" or v.problem is not None:
            return []
        tl = v.plan.timeline
        if v.ended and v.armed:
            if not (v.repeats and v.plan.sortie):
                return []
            # The sortie is over but it is still armed (about to disarm): the next sortie after the swap.
            return [
                (r.seq, v.plan.seq_site[r.seq], now + v.plan.swap_s + v.offsets[r.seq] - v.plan.hold_s(r.seq))
                for r in tl
                if r.seq in v.plan.seq_site
            ]
        off = v.offsets
        if v.armed and v.anchor is not None:
            a_seq, a_t = v.anchor
            cur = v.cur if v.cur is not None and v.cur > a_seq else a_seq + 1
            exp_cur = a_t + off.get(cur, off[a_seq]) - off[a_seq]
            over = max(0.0, now - exp_cur)
            out = [
                (r.seq, v.plan.seq_site[r.seq], a_t + off[r.seq] - v.plan.hold_s(r.seq) - off[a_seq] + over)
                for r in tl
                if r.seq >= cur and r.seq in v.plan.seq_site
            ]
            if v.repeats and v.plan.sortie and tl:
                # Relaunched after the swap: the next sortie's visits follow this one's landing and the swap.
                restart = a_t + off[tl[-1].seq] - off[a_seq] + over + v.plan.swap_s
                out += [
                    (r.seq, v.plan.seq_site[r.seq], restart + off[r.seq] - v.plan.hold_s(r.seq))
                    for r in tl
                    if r.seq in v.plan.seq_site
                ]
            return out
        if not v.armed and v.plan.sortie and v.flown and v.landed_t is not None:
            # A sortie: the operator swaps the battery and restarts the mission from its start.
            restart = max(now, v.landed_t + v.plan.swap_s)
            return [
                (r.seq, v.plan.seq_site[r.seq], restart + off[r.seq] - v.plan.hold_s(r.seq))
                for r in tl
                if r.seq in v.plan.seq_site
            ]
        return []

    @staticmethod
    def _last_heard(v: _Vehicle) -> float:
        """When the ground station last got a message of it: fed, or received and still waiting to be fed."""
        h = v.heard if v.heard is not None else -math.inf
        return max(h, v.received) if v.received is not None else h

    def _overrun(self, v: _Vehicle, now: float) -> float:
        """How long the vehicle has been on the ground beyond its swap (0 when it is not on the ground for one)."""
        if v.state != "swap" or v.landed_t is None:
            return 0.0
        return max(0.0, now - (v.landed_t + v.plan.swap_s))

    def _state(self, v: _Vehicle, now: float) -> str:
        if v.heard is None:
            return "waiting"
        if (now - self._last_heard(v)) / self.config.time_scale > self.config.lost_after_s:
            if v.quiet_until is not None and now <= v.quiet_until and (not v.armed or v.state == "swap"):
                return "swap"  # a swap that power-cycles it: silent on the ground, not lost (until quiet_until)
            return "lost"
        r = self._item(v, v.cur) if v.cur is not None else None
        if v.armed and not v.ended:
            if r is not None and r.kind == "delay":
                return "swap"
            if r is not None and r.kind in ("land", "rtl"):
                on_ground = (
                    v.anchor is not None and self._item(v, v.anchor[0]) is not None and v.alt_m == v.alt_m and v.alt_m < 0.5
                )
                if on_ground and r.duration_s == 0.0:
                    return "swap"  # PX4's second LAND after the delay: on the ground, about to climb
                return "landing"
            if v.anchor is None and (v.alt_m != v.alt_m or v.alt_m < 0.5):
                return "ground"
            return "flying"
        if v.flown and v.plan.sortie:
            return "swap"
        return "ground"

    # -- the clock -----------------------------------------------------------------------------
    def tick(self, now: float) -> list[dict]:
        """Recompute states, predictions and alarms at ``now``; the events they cause."""
        ev = self._update_states(now)
        self._update_predictions(now)
        want = self._site_alarms(now) | self._vehicle_alarms(now)
        return ev + self._raise_and_clear(want, now)

    def _update_states(self, now: float) -> list[dict]:
        """Commit position visits held long enough, and each vehicle's state; the events of the changes."""
        ev: list[dict] = []
        for v in self.vehicles.values():
            if v.pending is not None and (now - v.pending[4]) / self.config.time_scale > POSITION_CONFIRM_S:
                ev += self._commit(v)
            st = self._state(v, now)
            if st != v.state:
                ev.append({"event": "state", "t": _f(now, 3), "uav": v.uav, "sysid": v.sysid, "state": st, "previous": v.state})
                v.state = st
        return ev

    def _update_predictions(self, now: float) -> None:
        """Each site's next visit (the soonest any vehicle predicts), each vehicle's next site, ETA and lag."""
        for s in self.sites.values():
            s.next_t, s.next_uav = None, None
        for v in self.vehicles.values():
            preds = self._predictions(v, now)
            seen: set[int] = set()
            v.next_site, v.next_eta = (preds[0][1], preds[0][2] - now) if preds else (None, None)
            for _seq, site, t in preds:
                if site in seen:
                    continue
                seen.add(site)
                site_state = self.sites.get(site)
                if site_state is not None and (site_state.next_t is None or t < site_state.next_t):
                    site_state.next_t, site_state.next_uav = t, v.uav
            if v.anchor is not None and v.start_t is not None and v.armed:
                a_seq, a_t = v.anchor
                cur = v.cur if v.cur is not None and v.cur > a_seq else a_seq + 1
                exp_cur = a_t + v.offsets.get(cur, v.offsets[a_seq]) - v.offsets[a_seq]
                v.lag_s = (a_t - v.offsets[a_seq]) - v.start_t + max(0.0, now - exp_cur)

    def _site_alarms(self, now: float) -> dict[tuple, dict]:
        """The site alarms that stand at ``now``: overdue, unserved, predicted overdue (by key)."""
        want: dict[tuple, dict] = {}
        tol = self.config.late_tol_s
        ending: dict[int, list[tuple[float, _Site]]] = {}  # UAV -> its sites left unserved by the end of its mission
        for s in self.sites.values():
            if s.last_t is None:
                continue
            deadline = s.last_t + s.info.period_s
            if now > deadline + tol:
                want[("overdue", s.info.id)] = {
                    "kind": "overdue",
                    "site": s.info.id,
                    "message": f"{s.info.label} OVERDUE: last visit {now - s.last_t:.0f} s ago, period {s.info.period_s:.0f} s",
                }
            elif s.next_t is None and self._closing(s.info.id):
                continue  # the patrol ends this UAV's service on purpose (its last sortie): no alarm for it
            elif s.next_t is None and (owner := self._ended_owner(s.info.id)) is not None:
                ending.setdefault(owner, []).append((deadline - now, s))
            elif s.next_t is None:
                why = self._why_unserved(s.info.id)
                want[("unserved", s.info.id)] = {
                    "kind": "unserved",
                    "site": s.info.id,
                    "lead_s": _f(deadline - now),
                    "message": f"{s.info.label}: no vehicle is due to visit it{why}; overdue in {deadline - now:.0f} s",
                }
            elif s.next_t > deadline + tol:
                want[("predicted-overdue", s.info.id)] = {
                    "kind": "predicted-overdue",
                    "site": s.info.id,
                    "uav": s.next_uav,
                    "lead_s": _f(deadline - now),
                    "late_s": _f(s.next_t - deadline),
                    "message": f"{s.info.label} will be overdue in {deadline - now:.0f} s: UAV {s.next_uav}'s next visit "
                    f"is {s.next_t - deadline:.0f} s after its deadline",
                }
        for uav, rows in ending.items():  # one alarm per UAV whose mission has ended, not one per site
            rows.sort(key=lambda r: (r[0], r[1].info.id))
            lead, first = rows[0]
            want[("mission-ending", uav)] = {
                "kind": "mission-ending",
                "uav": uav,
                "site": first.info.id,
                "sites": [r[1].info.id for r in rows],
                "lead_s": _f(lead),
                "message": f"UAV {uav}'s mission has ended: {len(rows)} of its sites get no more visits; "
                f"{first.info.label} goes overdue first, in {lead:.0f} s (upload the next cycles, or restart its mission)",
            }
        return want

    def _closing(self, site: int) -> bool:
        """The UAV whose mission visits ``site`` flies its last sortie by design (``Watch.repeat(closing=True)``)."""
        return any(v.closing and site in v.plan.seq_site.values() for v in self.vehicles.values())

    def _ended_owner(self, site: int) -> int | None:
        """The UAV whose mission visits ``site`` and has ended (heard, holding its mission, not lost), else None."""
        for v in self.vehicles.values():
            if site in v.plan.seq_site.values():
                return v.uav if v.state != "lost" and v.problem is None and v.heard is not None else None
        return None

    def _vehicle_alarms(self, now: float) -> dict[tuple, dict]:
        """The vehicle alarms that stand at ``now``: lost, late swap, low battery (by key)."""
        want: dict[tuple, dict] = {}
        cfg = self.config
        for v in self.vehicles.values():
            if v.problem is not None:
                want[("wrong-mission", v.uav)] = {"kind": "wrong-mission", "uav": v.uav, "sysid": v.sysid, "message": v.problem}
            if v.state == "lost":
                want[("lost", v.uav)] = {
                    "kind": "lost",
                    "uav": v.uav,
                    "message": f"UAV {v.uav} (sysid {v.sysid}) not heard for {(now - self._last_heard(v)) / cfg.time_scale:.0f} s"
                    f" (last seen: item {v.cur}, {'armed' if v.armed else 'disarmed'})",
                }
                continue
            over = self._overrun(v, now)
            # A UAV down after its last sortie by design (closing) waits for no swap: its sites' end is no alarm either.
            late = v.state == "swap" and over > cfg.swap_grace_s and not v.closing
            if not late:
                v.late_since = None
            elif v.late_since is None:
                v.late_since = now
            if late and (("late-swap", v.uav) in self.alarms or now - (v.late_since or now) >= cfg.late_swap_confirm_s):
                want[("late-swap", v.uav)] = self._late_swap_alarm(v, now, over)
            armed_s = v.armed_s + (now - v.armed_since if v.armed_since is not None else 0.0)
            # A battery that has never changed and reads 0 % (no monitor: ArduPilot SITL) or has stood still for
            # battery_static_s armed gives no data: said once, and never "battery 0 %" at each take-off.
            static = (
                v.battery is not None
                and not v.battery_changed
                and armed_s > 0
                and (v.battery == 0 or armed_s >= cfg.battery_static_s)
            )
            if static:
                want[("no-battery-data", v.uav)] = {
                    "kind": "no-battery-data",
                    "uav": v.uav,
                    "message": f"UAV {v.uav}: no battery data (its battery has read {v.battery} % since it was first heard, "
                    f"{armed_s:.0f} s armed); watch its battery on the ground station",
                }
            elif (
                v.battery is not None
                and v.battery < cfg.battery_low_pct
                and ((v.armed and v.state in ("flying", "landing")) or ("battery", v.uav) in self.alarms)
            ):
                # Raised in flight; it stands until the battery reads above the threshold again (a swap), not
                # merely until the landing.
                want[("battery", v.uav)] = {
                    "kind": "battery",
                    "uav": v.uav,
                    "battery_pct": v.battery,
                    "message": f"UAV {v.uav} battery {v.battery} % (below {cfg.battery_low_pct:.0f} %)",
                }
        return want

    def _late_swap_alarm(self, v: _Vehicle, now: float, over: float) -> dict:
        """A vehicle ``over`` seconds past its swap: how long it may still wait before a site goes overdue."""
        within, first = self._launch_within(v, now)
        if math.isfinite(within):
            within = round(within, 1)  # the message says what lead_s records (195.46 read "195" beside 195.5)
        msg = f"UAV {v.uav} on the ground {over:.0f} s longer than its {v.plan.swap_s:.0f} s swap allows"
        if first is not None:
            label = self.plan.sites[first].label
            msg += (
                f": launch UAV {v.uav} within {within:.0f} s or {label} goes overdue"
                if within > 0
                else f": {label} goes overdue even if it launches now ({-within:.0f} s late)"
            )
        return {
            "kind": "late-swap",
            "uav": v.uav,
            "site": first,
            "lead_s": _f(within) if first is not None else None,
            "overrun_s": _f(over),
            "message": msg,
        }

    def _raise_and_clear(self, want: dict[tuple, dict], now: float) -> list[dict]:
        """An alarm event for each new alarm in ``want``, a clear for each standing one no longer in it."""
        ev: list[dict] = []
        for key, a in want.items():
            if key in self.alarms:
                self.alarms[key]["now"] = a["message"]  # the table shows the alarm as it stands now
            else:
                a = {"event": "alarm", "t": _f(now, 3), **a}
                self.alarms[key] = dict(a)  # a copy: the emitted event stays as it was
                ev.append(a)
        for key in [k for k in self.alarms if k not in want]:
            a = self.alarms.pop(key)
            ev.append({"event": "clear", "t": _f(now, 3), "kind": a["kind"], "message": f"resolved: {a['message']}"} | _ids(a))
        return ev

    def _why_unserved(self, site: int) -> str:
        lost = [v.uav for v in self.vehicles.values() if v.state == "lost" and site in v.plan.seq_site.values()]
        if lost:
            return f" (UAV {', '.join(map(str, lost))} lost)"
        wrong = [v.uav for v in self.vehicles.values() if v.problem is not None and site in v.plan.seq_site.values()]
        if wrong:
            return f" (UAV {', '.join(map(str, wrong))} does not hold its mission)"
        if not any(site in v.plan.seq_site.values() for v in self.vehicles.values()):
            return " (no mission visits it)"
        return " (its mission has ended)"

    def _launch_within(self, v: _Vehicle, now: float) -> tuple[float, int | None]:
        """How long the vehicle can stay down before the first of its sites goes overdue, and that site."""
        best: tuple[float, int | None] = (math.inf, None)
        seen: set[int] = set()
        for _seq, site, t in self._predictions(v, now):
            if site in seen:
                continue
            seen.add(site)
            s = self.sites.get(site)
            if s is None or s.last_t is None:
                continue
            room = s.last_t + s.info.period_s - t
            if room < best[0]:
                best = (room, site)
        return best

    def repeat(self, uav: int, on: bool = True, closing: bool = False) -> None:
        """UAV ``uav``'s sortie mission is flown again after each swap (``on``: a patrol relaunches it), so its
        predictions go on into the next sortie and the end of a sortie is not "its mission has ended". ``closing``:
        this sortie is its last by design (the patrol's last cycle, or a stop), so the end of its sites' service
        raises no alarm (an overdue site still does)."""
        v = self.vehicles[uav]
        v.repeats, v.closing = on, closing

    def expect_silence(self, uav: int, until: float | None) -> None:
        """UAV ``uav`` may be silent on the ground until watch time ``until`` (None: no more) without being lost: its
        battery is being swapped, which powers it off. Past ``until`` a silent vehicle is lost as any other."""
        self.vehicles[uav].quiet_until = until

    def distrust(self, uav: int, problem: str) -> None:
        """UAV ``uav``'s vehicle is not known to hold its mission (``problem`` says why, and is the ``wrong-mission``
        alarm's message, raised at the next tick): its visits are not credited and it predicts none, until ``trust``."""
        self.vehicles[uav].problem = problem

    def trust(self, uav: int) -> None:
        """UAV ``uav``'s vehicle holds its mission (a check passed): its visits count again; the alarm clears."""
        self.vehicles[uav].problem = None

    def trusted(self, uav: int) -> bool:
        """Whether UAV ``uav``'s visits are credited (every vehicle is, until ``distrust``)."""
        return self.vehicles[uav].problem is None

    def finished(self) -> bool:
        """Every vehicle that is not lost has flown and disarmed since (the missions are over)."""
        vs = [v for v in self.vehicles.values() if v.state != "lost"]
        return bool(vs) and all(v.finished for v in vs)

    # -- output --------------------------------------------------------------------------------
    def snapshot(self, now: float) -> dict:
        """Everything a table shows: sites, vehicles, active alarms (JSON-ready)."""
        sites = []
        for s in sorted(self.sites.values(), key=lambda s: s.info.id):
            since = None if s.last_t is None else now - s.last_t
            left = None if since is None else s.info.period_s - since
            if s.last_t is None:
                status = "waiting"
            elif left is not None and left < -self.config.late_tol_s:
                status = "overdue"
            elif left is not None and left < self.config.soon_s:
                status = "soon"  # its deadline is near
            elif s.next_t is None:
                status = "no visit due"  # no vehicle is due to visit it (its mission ended, or its UAV is lost)
            elif s.next_t > s.last_t + s.info.period_s + self.config.late_tol_s:
                status = "will be late"  # the next visit is predicted after its deadline
            else:
                status = "ok"
            sites.append(
                {
                    "site": s.info.id,
                    "name": s.info.name,
                    "period_s": s.info.period_s,
                    "last_visit_t": _f(s.last_t),
                    "since_s": _f(since),
                    "left_s": _f(left),
                    "next_in_s": _f(None if s.next_t is None else s.next_t - now),
                    "next_uav": s.next_uav,
                    "visits": s.visits,
                    "status": status,
                }
            )
        vehicles = []
        for v in sorted(self.vehicles.values(), key=lambda v: v.uav):
            vehicles.append(
                {
                    "uav": v.uav,
                    "sysid": v.sysid,
                    "heard_s": _f(None if v.heard is None else (now - v.heard) / self.config.time_scale),
                    "armed": v.armed,
                    "mode": v.mode,
                    "item": v.cur,
                    "items": len(v.plan.items),
                    "state": v.state,
                    "battery_pct": v.battery,
                    "lag_s": _f(v.lag_s),
                    "next_site": v.next_site,
                    "eta_s": _f(v.next_eta),
                    "mission_ok": v.problem is None,
                    # Where it is (GLOBAL_POSITION_INT; None until heard): the operator's map (uavplan.ops.webmap).
                    "lat": None if math.isnan(v.lat) else round(v.lat, 7),
                    "lon": None if math.isnan(v.lon) else round(v.lon, 7),
                    "alt_m": _f(None if math.isnan(v.alt_m) else v.alt_m),
                    "heading_deg": _f(None if math.isnan(v.heading_deg) else v.heading_deg),
                }
            )
        return {
            "t": _f(now, 3),
            "sites": sites,
            "vehicles": vehicles,
            "alarms": [{**a, "message": a.get("now", a["message"])} for a in self.alarms.values()],
        }

    def replace_plan(
        self, plan: WatchPlan, sysids: dict[int, int], now: float, restarted: Mapping[int, int] | None = None
    ) -> list[dict]:
        """Watch a new plan (after a replan): sites keep their last visits; vehicles not in it are dropped.

        ``restarted``: UAV -> the item it was told to fly the new mission from, in the air. Until that vehicle
        reports an item at or below the new mission's first waypoint, its reports are not credited (they may be the
        old mission's, queued meanwhile and numbered differently), and its current item is unknown."""
        self.plan = plan
        for sid, info in plan.sites.items():
            self.sites.setdefault(sid, _Site(info))
        self._set_vehicles(plan, sysids)
        for uav, start in (restarted or {}).items():
            v = self.vehicles.get(uav)
            if v is None:
                continue
            wps = [seq for seq in v.plan.seq_site]
            v.await_start = max(start, min(wps)) if wps else start
            v.cur, v.near, v.pending = None, None, None
        for v in self.vehicles.values():
            v.state = "waiting" if v.heard is None else v.state
        ev = [{"event": "plan", "t": _f(now, 3), "uavs": sorted(plan.vehicles), "source": plan.source, "feasible": plan.feasible}]
        # Alarms of vehicles no longer watched are resolved by the new plan.
        for key in [
            k
            for k in self.alarms
            if k[0] in ("lost", "late-swap", "battery", "no-battery-data", "wrong-mission", "mission-ending")
            and k[1] not in self.vehicles
        ]:
            a = self.alarms.pop(key)
            ev.append(
                {"event": "clear", "t": _f(now, 3), "kind": a["kind"], "message": f"resolved by the new plan: {a['message']}"}
                | _ids(a)
            )
        return ev


def _ids(a: dict) -> dict:
    return {k: a[k] for k in ("site", "uav") if k in a}
