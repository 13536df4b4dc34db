"""``uavplan patrol``: the watch, plus the actions that keep a sortie patrol flying (docs/PATROL.md).

Each UAV's mission is one sortie: take-off, its sites, LAND. After each sortie the battery is swapped,
and on a real vehicle that is a power cycle: the vehicle goes silent, boots again disarmed, and its
mission's current item is reset. ``Patrol`` is the part of the loop that acts. ``LiveWatch`` calls
``Patrol.tick`` after every watch tick, in the loop's own thread, so the watch's clocks, alarms and
event log are the same as ``uavplan watch``'s. Each UAV goes through these phases:

- ``launch``: the vehicle must be heard, have a position, and have a battery of at least
  ``min_battery_pct`` (a battery that reports nothing is said once and not held against it: the
  autopilot's own pre-arm checks still apply). Its mission is downloaded and compared with its
  UAV's. If it is missing or different, it is uploaded and verified; a vehicle whose mission is
  not verified is never armed. Then the firmware's start sequence runs, each command acknowledged
  (``uavplan.link.commands.start_sortie``). A refusal is retried ``launch_tries`` times,
  ``launch_retry_s`` apart, then raised as a ``launch-failed`` alarm and retried every
  ``launch_retry_s`` after that, never skipped silently;
- ``flying``: until the vehicle has flown and disarmed on the ground;
- ``swap``: the battery swap. ``manual``: the operator says so (``swapped(uav)``), or a power cycle
  (a new boot, after silence) with the battery back at ``min_battery_pct`` counts as one. ``auto``
  (docks, SITL): ``swap_wait_s`` of watch time on the ground, and the vehicle heard again after a
  reboot. The watch does not call a vehicle lost while it is silent on the ground for
  ``swap_silence_s``; after that it does, and ``--replan-on-loss`` works as in ``watch``;
- ``done``: its ``cycles`` sorties are flown, or the patrol is stopping (``stop()``: no new
  sortie starts; a flying UAV finishes its sortie).

Every step is an event: ``sortie`` (``uav``, ``cycle``, ``phase``: ``launched``, ``landed``,
``aborted``, ``swapped``, ``rebooted``) and ``action`` (``uav``, ``command``, ``result``, ``ok``).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

from uavplan.errors import UavplanError

SWAP_MODES = ("manual", "auto")


@dataclass(frozen=True)
class PatrolSettings:
    """How the patrol acts. Times are watch seconds (mission time, ``--speed`` applied) unless said."""

    swap: str = "manual"  # "manual" or "auto"
    swap_wait_s: float = 0.0  # auto: on the ground this long before the next sortie
    min_battery_pct: float = 90.0
    cycles: int | None = None  # sorties per UAV; None: until stopped
    launch_tries: int = 3
    launch_retry_s: float = 5.0  # between launch attempts (watch seconds: 0.5 s of wall time at --speed 10)
    # A launch refused this long (watch seconds) and launch_tries times is alarmed: ArduCopter refuses to arm for
    # about 40 s after a reboot while its EKF settles (docs/PATROL.md), which is no fault.
    launch_alarm_s: float = 90.0
    swap_silence_s: float = 300.0  # silent on the ground this long during a swap before it is lost
    # A launch whose every command was acknowledged, and whose vehicle's next this many heartbeats (received after it)
    # all report it disarmed, flew no sortie (armed and disarmed between two heartbeats, or rebooted): tried again.
    arm_seen_heartbeats: int = 3
    upload_missing: bool = True  # upload (and verify) a mission that is gone or different before a launch

    def __post_init__(self) -> None:
        if self.swap not in SWAP_MODES:
            raise UavplanError(f"patrol: swap must be one of {', '.join(SWAP_MODES)}, got {self.swap!r}")
        for name in ("swap_wait_s", "launch_retry_s", "swap_silence_s", "launch_alarm_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise UavplanError(f"patrol: {name} must be a finite number >= 0, got {v}")
        if not 0 <= self.min_battery_pct <= 100:
            raise UavplanError(f"patrol: min_battery_pct must be 0..100, got {self.min_battery_pct}")
        if self.cycles is not None and self.cycles < 1:
            raise UavplanError(f"patrol: cycles must be >= 1, got {self.cycles}")
        if self.arm_seen_heartbeats < 1:
            raise UavplanError(f"patrol: arm_seen_heartbeats must be >= 1, got {self.arm_seen_heartbeats}")
        if self.launch_tries < 1:
            raise UavplanError(f"patrol: launch_tries must be >= 1, got {self.launch_tries}")
        if self.swap == "auto" and not self.swap_wait_s > 0:
            raise UavplanError(
                "patrol: swap 'auto' needs swap_wait_s > 0, the time on the ground its dock or crew takes "
                "(without it a UAV would be relaunched at once on the battery it landed with)"
            )


@dataclass
class _Uav:
    uav: int
    phase: str = "launch"
    cycle: int = 0  # sorties launched
    tries: int = 0  # launch attempts since the last success
    next_try: float = 0.0  # watch time of the next launch attempt
    landed_t: float | None = None  # watch time it came down
    boot_s: float | None = None  # its boot clock when last seen (a drop is a reboot)
    rebooted: bool = False  # a power cycle since it came down at the end of its sortie
    swapped: bool = False  # the operator said so
    seen_armed: bool = False  # reported armed since this sortie's launch (until then, "disarmed" is the old report)
    seen_air: bool = False  # seen flying since this sortie's launch (an arm that never took off is no sortie)
    down_t: float | None = None  # when it was first seen down at the end of this sortie (a reboot after it is a swap)
    last_seq: int = -1  # the highest mission item it reported reached in this sortie
    arms0: int = 0  # the watch's count of its arms at this sortie's launch (more since: it armed, fed in order)
    arming: float | None = None  # wall time until which an unanswered arm may still show as armed
    why: str = ""  # what holds it (the last refusal)
    refused_since: float | None = None  # watch time of the first refusal of this launch
    alarmed: bool = False
    events: list[dict] = field(default_factory=list)


class Patrol:
    """The actor of a patrol's ``LiveWatch`` (module docstring).

    ``uavs``: the UAV ids it flies. A vehicle whose mission is gone or different gets the mission the
    watch follows for its UAV now (after a replan, the new plan's; never an older one):
    ``upload(link, target, items, firmware)`` uploads and verifies those wire items (returns whether
    verified). ``start(link, target, firmware)`` runs the firmware's start sequence (a list of
    ``CommandResult``). Both default to ``uavplan.link``'s.
    """

    def __init__(
        self,
        settings: PatrolSettings,
        uavs,
        firmware: str,
        upload: Callable[..., bool] | None = None,
        start: Callable[..., list] | None = None,
    ) -> None:
        self.s = settings
        self.firmware = firmware
        self.uavs = {u: _Uav(u) for u in sorted(uavs)}
        self._upload = upload or _upload_and_verify
        self._start = start or _start_sortie
        self._swapped: set[int] = set()
        self._lock = threading.Lock()
        self.stopping = False

    # -- from other threads ---------------------------------------------------------------------
    def swapped(self, uav: int) -> bool:
        """The operator says UAV ``uav``'s battery is swapped. False when it is not waiting for a swap."""
        u = self.uavs.get(uav)
        if u is None or u.phase != "swap":
            return False
        with self._lock:
            self._swapped.add(uav)
        return True

    def stop(self) -> None:
        """Start no new sortie; the ones in the air finish."""
        self.stopping = True

    def waiting_for_swap(self) -> list[int]:
        return [u.uav for u in self.uavs.values() if u.phase == "swap"]

    def done(self) -> bool:
        return all(u.phase == "done" for u in self.uavs.values())

    # -- the loop --------------------------------------------------------------------------------
    def tick(self, lw, now: float) -> None:
        for u in self.uavs.values():
            v = lw.watch.vehicles.get(u.uav)
            if v is None or u.uav not in lw.targets:
                u.phase = "done"  # replanned away
                continue
            if self.stopping and not v.closing:
                lw.watch.repeat(u.uav, False, closing=True)  # its sortie in the air is its last
            if u.phase == "flying":
                self._observe(u, v)
            self._note_boot(lw, u, v, now)
            if u.phase == "launch":
                self._launch(lw, u, v, now)
            elif u.phase == "arming":
                self._arming(lw, u, v, now)
            elif u.phase == "flying":
                self._flying(lw, u, v, now)
            elif u.phase == "swap":
                self._swap(lw, u, v, now)

    def _observe(self, u: _Uav, v) -> None:
        """What this sortie has shown so far: armed, in the air. Also from the watch's counts made as the messages were
        fed (``arms``, ``climbed``): a tick after a backlog sees only how the vehicle is now, not what it did."""
        fresh = v.arms > u.arms0
        u.seen_armed = u.seen_armed or v.armed or fresh
        u.seen_air = u.seen_air or (v.armed and v.state in ("flying", "landing")) or (fresh and v.climbed)

    def _abort(self, lw, u: _Uav, now: float, why: str) -> None:
        """No sortie was flown after this launch: counted back, said, and launched again as a refused launch is."""
        u.cycle -= 1
        lw.event({"event": "sortie", "uav": u.uav, "cycle": u.cycle + 1, "phase": "aborted", "why": why})
        self._refused(lw, u, now, why)
        u.phase = "launch"

    def _flying(self, lw, u: _Uav, v, now: float) -> None:
        self._observe(u, v)
        if v.last_reached is not None:
            u.last_seq = max(u.last_seq, int(v.last_reached))
        if u.seen_armed and not v.armed and not u.seen_air:
            # Armed, then disarmed without taking off (a pre-flight failsafe, a disarm timeout): no sortie was flown.
            self._abort(lw, u, now, f"UAV {u.uav} disarmed on the ground without taking off")
            return
        if not u.seen_armed and v.hb_disarmed >= self.s.arm_seen_heartbeats:
            # Its heartbeats received after the launch (fed in order, however late the tick) say disarmed, never armed.
            n = self.s.arm_seen_heartbeats
            self._abort(lw, u, now, f"UAV {u.uav} was not seen armed: its {n} heartbeats after its launch say disarmed")
            return
        down = u.seen_air and (v.state == "swap" or (not v.armed and v.flown))
        if down and u.down_t is None:
            u.down_t = now
            if not self._last_sortie(u):
                # Down at the end of its sortie: a battery swap may cut it off before its disarm is heard.
                lw.watch.expect_silence(u.uav, now + self.s.swap_silence_s)
        if u.seen_air and v.flown and not v.armed and v.finished:
            with self._lock:
                self._swapped.discard(u.uav)  # a confirmation typed before it landed is not this swap's
            u.landed_t, u.swapped = now, False
            last = max(v.plan.seq_site) if v.plan.seq_site else -1
            complete = u.last_seq >= last
            u.phase = "swap"
            lw.event({"event": "sortie", "uav": u.uav, "cycle": u.cycle, "phase": "landed", "complete": complete})
            if not complete:
                lw.event(
                    {
                        "event": "alarm",
                        "kind": "sortie-incomplete",
                        "uav": u.uav,
                        "message": f"UAV {u.uav} landed before the end of its sortie {u.cycle} (last item reached "
                        f"{u.last_seq}, its last site's item is {last}): check it before it flies again",
                    }
                )
            if self._last_sortie(u):
                self._finish(lw, u)
            else:
                lw.watch.expect_silence(u.uav, now + self.s.swap_silence_s)

    def _arming(self, lw, u: _Uav, v, now: float) -> None:
        """An arm went unanswered: the vehicle may still be taking off (PX4 climbs as soon as it is armed)."""
        if v.armed:
            self._launched(lw, u, now)
        elif time.monotonic() > (u.arming or 0.0):
            u.phase = "launch"
            self._refused(lw, u, now, f"UAV {u.uav} did not answer the arm command and is not armed")

    def _launched(self, lw, u: _Uav, now: float) -> None:
        u.cycle += 1
        w = lw.watch.vehicles[u.uav]
        u.arms0 = w.arms - (1 if w.armed else 0)  # armed already (an arm seen late): that arm is this sortie's
        lw.watch.count_disarmed_from(u.uav, now)
        u.phase, u.tries, u.why, u.refused_since = "flying", 0, "", None
        u.seen_armed = u.seen_air = u.rebooted = False
        u.down_t, u.last_seq, u.arming = None, -1, None
        last = self._last_sortie(u)
        lw.watch.repeat(u.uav, not last, closing=last)
        lw.event({"event": "sortie", "uav": u.uav, "cycle": u.cycle, "phase": "launched"})
        if u.alarmed:
            lw.event({"event": "clear", "kind": "launch-failed", "uav": u.uav, "message": f"UAV {u.uav} launched"})
            u.alarmed = False

    def _last_sortie(self, u: _Uav) -> bool:
        return self.stopping or (self.s.cycles is not None and u.cycle >= self.s.cycles)

    def _finish(self, lw, u: _Uav) -> None:
        u.phase = "done"
        lw.watch.expect_silence(u.uav, None)
        lw.watch.repeat(u.uav, False, closing=True)

    def _note_boot(self, lw, u: _Uav, v, now: float) -> None:
        """A power cycle: a boot clock that starts again. It is a battery swap only once the UAV was down at the end
        of its sortie; a reboot in the air is an alarm."""
        b = v.boot_s
        if b is not None and u.boot_s is not None and b < u.boot_s - 5.0:
            after_landing = u.phase == "swap" or (u.phase == "flying" and u.down_t is not None)
            u.rebooted = u.rebooted or after_landing
            lw.event({"event": "sortie", "uav": u.uav, "cycle": u.cycle, "phase": "rebooted", "boot_s": round(b, 1)})
            if u.phase == "flying" and not after_landing and not u.seen_air:
                # Rebooted after its start sequence was acknowledged, before it was seen flying: no sortie was flown
                # (and "disarmed" after the boot is no disarm it would see as an abort). Launched again, its mission
                # checked again first; a brown-out at arming is worth a word.
                lw.event(
                    {
                        "event": "alarm",
                        "kind": "rebooted-at-launch",
                        "uav": u.uav,
                        "message": f"UAV {u.uav} rebooted after its launch, before it took off (its boot clock started "
                        f"again): check its power; the patrol launches it again",
                    }
                )
                self._abort(lw, u, now, f"UAV {u.uav} rebooted before it took off")
            elif u.phase == "flying" and not after_landing:
                lw.event(
                    {
                        "event": "alarm",
                        "kind": "rebooted-in-flight",
                        "uav": u.uav,
                        "message": f"UAV {u.uav} rebooted during its sortie {u.cycle} (its boot clock started again): "
                        f"check it; the patrol does not count this as a battery swap",
                    }
                )
        if b is not None:
            u.boot_s = b

    def _swap(self, lw, u: _Uav, v, now: float) -> None:
        if self._last_sortie(u):
            self._finish(lw, u)
            return
        heard_now = v.heard is not None and (now - v.heard) / lw.scale < 2.0
        with self._lock:
            told = u.uav in self._swapped
        if self.s.swap == "manual":
            full = v.battery is not None and v.battery >= self.s.min_battery_pct
            ok = told or (u.rebooted and full and heard_now)
        else:
            ok = u.landed_t is not None and now - u.landed_t >= self.s.swap_wait_s and heard_now
        if not ok:
            return
        how = "operator" if told else ("power cycle" if u.rebooted else "wait")
        lw.event(
            {
                "event": "sortie",
                "uav": u.uav,
                "cycle": u.cycle,
                "phase": "swapped",
                "by": how,
                "ground_s": round((now - (u.landed_t or now)) / 1.0, 1),
            }
        )
        lw.watch.expect_silence(u.uav, None)
        u.phase, u.tries, u.next_try = "launch", 0, 0.0

    def _launch(self, lw, u: _Uav, v, now: float) -> None:
        if self._last_sortie(u) and u.cycle > 0:
            self._finish(lw, u)
            return
        if self.stopping:
            self._finish(lw, u)
            return
        if now < u.next_try:
            return
        problem = self._preflight(lw, u, v, now)
        if problem is None:
            problem = self._mission_ready(lw, u)
        if problem is None:
            t = lw.targets[u.uav]
            link, target = lw.links[t.url], (t.sysid, t.vehicle.compid)
            results = self._start(link, target, self.firmware_of(lw, u.uav))
            for r in results:
                lw.event({"event": "action", "uav": u.uav, "command": r.command, "result": r.text, "ok": r.accepted})
            if results and all(r.accepted for r in results):
                self._launched(lw, u, now)
                return
            problem = results[-1].text if results else "no start command was sent"
            armed = [r for r in results if r.command == "arm"]
            if armed and armed[-1].result is None:
                # No answer to the arm: it may be armed and climbing (PX4 takes off on it). Watch before trying again.
                u.phase, u.arming = "arming", time.monotonic() + 3.0
                return
            if armed and armed[-1].accepted:
                # Armed, but the sequence failed after it (ArduCopter: AUTO or MISSION_START refused): never leave it
                # armed on the ground.
                from uavplan.link.commands import arm

                r = arm(link, target, False)
                lw.event({"event": "action", "uav": u.uav, "command": r.command, "result": r.text, "ok": r.accepted})
        self._refused(lw, u, now, problem)

    def _refused(self, lw, u: _Uav, now: float, problem: str) -> None:
        """A launch attempt failed: tried again after launch_retry_s, alarmed once it has failed long enough."""
        u.tries += 1
        u.why = problem
        u.refused_since = now if u.refused_since is None else u.refused_since
        u.next_try = now + self.s.launch_retry_s
        if u.tries >= self.s.launch_tries and now - u.refused_since >= self.s.launch_alarm_s and not u.alarmed:
            u.alarmed = True
            lw.event(
                {
                    "event": "alarm",
                    "kind": "launch-failed",
                    "uav": u.uav,
                    "message": f"UAV {u.uav} will not launch after {u.tries} tries: {problem}; still trying every "
                    f"{self.s.launch_retry_s:g} s",
                }
            )

    def _preflight(self, lw, u: _Uav, v, now: float) -> str | None:
        """Why UAV ``u`` may not launch now (None: it may)."""
        # Strict: the last message fed, not one still queued (Watch.received): a launch judges the vehicle as it is fed.
        if v.heard is None or (now - v.heard) / lw.scale > 2.0:
            return f"UAV {u.uav} not heard"
        if v.gps_fix is not None and v.gps_fix < 3:
            return f"UAV {u.uav} has no 3D GPS fix (GPS_RAW_INT fix_type {v.gps_fix})"
        if not (math.isfinite(v.lat) and math.isfinite(v.lon)) or (v.lat == 0.0 and v.lon == 0.0):
            return f"UAV {u.uav} has no position yet (no GPS fix or no home)"
        if v.armed:
            return f"UAV {u.uav} is armed already"
        if v.battery is not None and v.battery_changed and v.battery < self.s.min_battery_pct:
            return f"UAV {u.uav} battery {v.battery} % is below {self.s.min_battery_pct:g} %"
        if v.battery is not None and v.battery_first is not None and v.battery == v.battery_first and v.battery > 0:
            if v.battery < self.s.min_battery_pct:
                return f"UAV {u.uav} battery {v.battery} % is below {self.s.min_battery_pct:g} %"
        return None

    def firmware_of(self, lw, uav: int) -> str:
        """The firmware UAV ``uav``'s vehicle flies: its mission's (a split export's UAVs differ, issue 27)."""
        return lw.watch.vehicles[uav].plan.firmware if self.firmware == "own" else self.firmware

    def _mission_ready(self, lw, u: _Uav) -> str | None:
        """None when the vehicle holds its UAV's mission (checked now; uploaded and verified first when it does not)."""
        bad = lw.check_missions([u.uav])
        if not bad:
            return None
        if not self.s.upload_missing:
            return f"UAV {u.uav}'s vehicle does not hold its mission"
        t = lw.targets[u.uav]
        vp = lw.watch.vehicles[u.uav].plan  # the mission the watch follows for it now
        ok = self._upload(lw.links[t.url], (t.sysid, t.vehicle.compid), list(vp.items), vp.firmware)
        lw.event({"event": "action", "uav": u.uav, "command": "upload", "result": "verified" if ok else "not verified", "ok": ok})
        if not ok or lw.check_missions([u.uav]):
            return f"UAV {u.uav}'s mission could not be put on board and verified"
        return None

    def table(self) -> list[dict]:
        """One row per UAV: phase, sorties, what holds it."""
        return [{"uav": u.uav, "phase": u.phase, "cycle": u.cycle, "why": u.why} for u in self.uavs.values()]


def _upload_and_verify(link, target, items, firmware: str) -> bool:
    from uavplan.link import upload_and_verify

    try:
        return bool(upload_and_verify(link, items, target=target, firmware=firmware).verified)
    except UavplanError:
        return False


def _start_sortie(link, target, firmware: str) -> list:
    from uavplan.link.commands import start_sortie

    return start_sortie(link, target, firmware)


__all__ = ["Patrol", "PatrolSettings", "SWAP_MODES"]


# --------------------------------------------------------------------------- the whole patrol

STOP_ACTIONS = ("hold", "rtl", "land", "leave")


@dataclass(frozen=True)
class PatrolResult:
    """How a patrol ended: the watch's result, each UAV's sorties, what was done at the stop."""

    overdue: bool
    snapshot: dict
    log_path: Any
    targets: list
    sorties: dict[int, int]
    stop_action: str
    launched: bool  # the operator confirmed the launch (or --yes)


def run_patrol(
    source,
    urls,
    options,
    settings: PatrolSettings,
    sysid_map=None,
    confirm_launch: Callable[[list[dict]], bool] | None = None,
    confirm: Callable[[str], bool] | None = None,
    emit: Callable[[dict], None] = lambda e: None,
    on_targets: Callable[[list, Any], None] | None = None,
    on_patrol: Callable[[Patrol], None] | None = None,
    ask_stop: Callable[[], str] | None = None,
    until_wall: float | None = None,
    view=None,
    names=None,
    on_web: Callable[[str], None] | None = None,
) -> PatrolResult:
    """Fly the export in ``source`` as a patrol (module docstring) until every UAV has flown ``settings.cycles``
    sorties, ``until_wall`` (epoch seconds: no new sortie after it), ``options.seconds``, Ctrl-C or SIGTERM.

    ``options`` is a ``WatchOptions`` (links, speed, alarms, log, replan on loss) and the vehicles are settled as
    ``run_watch`` settles them. The export must pass the upload's gate (``uavplan.missions.gates.upload_gate``:
    not stale, not infeasible unless ``options.allow_infeasible``). ``confirm_launch(rows)`` sees one row per UAV
    (its vehicle, whether it holds its mission, battery, position, what will happen) once every vehicle has been
    heard, and answers whether to launch the fleet (None: launch only with ``options.yes``). ``on_patrol(patrol)``
    gets the actor (an operator's terminal calls ``patrol.swapped(uav)`` and ``patrol.stop()`` from another
    thread). At Ctrl-C, ``ask_stop()`` says what the UAVs in the air do: one of ``STOP_ACTIONS`` (default
    "leave"); a vehicle armed on the ground with no sortie running is disarmed whatever the answer.
    """
    from uavplan.missions.gates import upload_gate
    from uavplan.ops.live import live_fleet, replanner_for, sigterm_ends_watch, watch_setup
    from uavplan.options import NAMES

    names = names or NAMES
    s = watch_setup(source, urls, options, names, sysid_map, log_prefix="patrol")
    fw = s.manifest["firmware"]  # "own": a split export, each UAV in its own firmware (issue 27)
    if s.manifest.get("swap", "sortie") != "sortie":
        raise UavplanError(
            f"{source}: its missions are {s.manifest.get('swap')!r} exports; a patrol flies sortie missions (one cycle, "
            f"ending with LAND): export the plan again as sorties (swap 'sortie', the default)"
        )
    gate_warnings = upload_gate(source, None if fw == "own" else fw, options.allow_infeasible, names=names)
    replanner = replanner_for(s, source, options, confirm, names)
    patrol = Patrol(settings, s.wplan.vehicles, fw)
    overdue = [False]
    asked: dict[str, bool] = {"launch": False, "ok": False}
    since = time.monotonic()

    def emit_and_note(e: dict) -> None:
        if e["event"] == "alarm" and e.get("kind") == "overdue":
            overdue[0] = True
        emit(e)

    with live_fleet(s, sysid_map, options, names, emit_and_note, replanner, on_targets, on_web) as (fleet, watch, lw, clock):
        for w in gate_warnings:
            lw.event({"event": "warning", "message": w})

        def reopen(url: str):
            from uavplan.link import connect

            return connect(url, source_system=s.link_options.source_system, signing_key=s.link_options.signing_key)

        lw.reopen = reopen

        class _Gate:
            """Holds the patrol until the operator confirms the launch, then hands each tick to it."""

            def tick(self, lw_, now: float) -> None:
                if until_wall is not None and time.time() >= until_wall and not patrol.stopping:
                    patrol.stop()
                    lw_.event({"event": "patrol", "message": "the stop time (until) has come: no new sortie starts"})
                if not asked["launch"]:
                    heard = all(v.heard is not None for v in watch.vehicles.values())
                    if not heard and time.monotonic() - since < max(10.0, options.heartbeat_s):
                        return
                    asked["launch"] = True
                    rows = _launch_rows(patrol, lw_, settings)
                    ok = options.yes or (confirm_launch is not None and confirm_launch(rows))
                    asked["ok"] = ok
                    lw_.event({"event": "patrol", "message": "launch confirmed" if ok else "launch not confirmed", "ok": ok})
                    if not ok:
                        patrol.stop()
                        for u in patrol.uavs.values():
                            u.phase = "done"
                        return
                patrol.tick(lw_, now)

        lw.actor = _Gate()
        if on_patrol is not None:
            on_patrol(patrol)
        stop_action = "leave"

        def until(w) -> bool:
            return asked["launch"] and patrol.done()

        try:
            with sigterm_ends_watch():
                try:
                    if view is None:
                        lw.run(seconds=options.seconds, until=until)
                    else:
                        with view(watch.snapshot(clock)) as on_tick:
                            lw.on_tick = on_tick
                            lw.run(seconds=options.seconds, until=until)
                except KeyboardInterrupt:
                    stop_action = (ask_stop() if ask_stop is not None else "leave") or "leave"
                finally:
                    # Whatever ended it (the end, Ctrl-C, an error): the stop's action, and no vehicle left armed on
                    # the ground; from the freshest state (the messages still queued fed first).
                    lw.feed_pending()
                    stop_action = _at_stop(lw, patrol, fw, stop_action)
        finally:
            for url, link in lw.links.items():
                if link is not fleet.links.get(url):
                    link.close()  # links opened again after a reboot (the fleet closes its own)
        snap = watch.snapshot(time.monotonic() * options.speed)
    return PatrolResult(
        overdue=overdue[0],
        snapshot=snap,
        log_path=s.log_path,
        targets=list(fleet.targets),
        sorties={u.uav: u.cycle for u in patrol.uavs.values()},
        stop_action=stop_action,
        launched=asked["ok"],
    )


def _launch_rows(patrol: Patrol, lw, settings: PatrolSettings) -> list[dict]:
    """What the operator confirms: per UAV its vehicle, mission, battery, position and what will happen."""
    lw.check_missions()
    rows = []
    now = lw.now()
    for uid, u in patrol.uavs.items():
        t = lw.targets[uid]
        v = lw.watch.vehicles[uid]
        problem = patrol._preflight(lw, u, v, now)
        sorties = "until stopped" if settings.cycles is None else f"{settings.cycles} sortie(s)"
        rows.append(
            {
                "uav": uid,
                "sysid": t.sysid,
                "url": t.url,
                "mission": "holds its mission" if v.problem is None else "mission missing or different: uploaded first",
                "battery_pct": v.battery,
                "position": None if not math.isfinite(v.lat) else (round(v.lat, 6), round(v.lon, 6)),
                "ready": problem is None,
                "problem": problem or "",
                "plan": f"{sorties}, swap {settings.swap}"
                + (f" ({settings.swap_wait_s:g} s on the ground)" if settings.swap == "auto" else ""),
            }
        )
    return rows


def _at_stop(lw, patrol: Patrol, firmware: str, action: str) -> str:
    """The stop's action for the UAVs in the air, and a disarm for any vehicle armed on the ground (never left so)."""
    from uavplan.link.commands import arm, set_mode

    if action not in STOP_ACTIONS:
        action = "leave"
    mode = {"hold": "HOLD" if firmware == "px4" else "LOITER", "rtl": "RTL", "land": "LAND"}.get(action)
    for uid, v in lw.watch.vehicles.items():
        t = lw.targets.get(uid)
        if t is None or t.url not in lw.links:
            continue
        target = (t.sysid, t.vehicle.compid)
        link = lw.links[t.url]
        u = patrol.uavs.get(uid)
        in_air = v.armed and (
            v.state in ("flying", "landing") or (u is not None and u.phase in ("flying", "arming") and u.seen_air)
        )
        try:
            if in_air and mode is not None:
                r = set_mode(link, target, firmware, mode)
                lw.event({"event": "action", "uav": uid, "command": r.command, "result": r.text, "ok": r.accepted})
            elif v.armed and not in_air:
                r = arm(link, target, False)
                lw.event({"event": "action", "uav": uid, "command": r.command, "result": r.text, "ok": r.accepted})
        except UavplanError as exc:
            lw.event({"event": "action", "uav": uid, "command": action, "result": str(exc), "ok": False})
    return action
