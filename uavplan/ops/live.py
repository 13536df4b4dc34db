"""The live loop of ``uavplan watch``: links in, the ``Watch`` fed, events out, a replan on a loss.

``LiveWatch`` owns no connection: it is given open ``uavplan.link.Link`` objects and the
``Target`` of each UAV (``uavplan.link.fleet.assign_targets``, the upload's vehicle mapping).
One reader thread per link moves the messages the watch wants into one queue; the loop feeds
them to the watch, ticks it ``tick_hz`` times a second, hands every event to ``emit`` and writes
it to the event log (JSON lines, always). Before the first message is fed, every vehicle's mission
is downloaded and compared with its UAV's (``check_missions``): a vehicle holding another is not
trusted (a ``wrong-mission`` alarm, none of its visits credited) until a later check passes (when
it starts flying, or after a replan's verified upload). With a ``Replanner``, a vehicle lost for longer than
its threshold triggers: replan for the survivors (``uavplan.planning.allocate.replan``), export into
``OUT/replan-N/``, ask (``confirm``), upload to the survivors and verify, make the new mission's
first item current on the vehicles in the air, and watch the new plan. Every step is an event.
"""

from __future__ import annotations

import json
import logging
import math
import queue
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, ContextManager, Iterator, Mapping, Sequence

from uavplan.link import Timeouts, mavlink
from uavplan.options import NAMES, OptionNames
from uavplan.ops.watch import Watch, watch_plan

log = logging.getLogger(__name__)

# The mission check's download: two whole tries (the watch's loop waits for it), each item waited for 1 s (the
# protocol's 0.25 s, five resends, gave up after 1.5 s without an item: on the 2-core CI host running PX4 SIH beside
# three ArduCopters, the checks of the merged issue-25 SITL runs failed that way, "no item 6 of 19", and a vehicle
# whose mission cannot be read has none of its visits credited). A vehicle that does not answer at all still fails
# within the count's timeouts.
_CHECK_TIMEOUTS = Timeouts(attempts=2, item_s=1.0)


class EventLog:
    """Append-only JSON-lines file; each line flushed at once (a crash loses nothing written)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "a", encoding="utf-8")

    def write(self, event: dict) -> None:
        self._f.write(json.dumps(event, allow_nan=False, default=str) + "\n")
        self._f.flush()

    def close(self) -> None:
        self._f.close()


@dataclass
class Replanner:
    """What a replan after a loss needs: the plan and scenario, export options, where to write."""

    plan: Any  # uavplan.planning.plan.Plan (ops reaches the planners only through allocate.replan)
    scenario: Any  # uavplan.model.scenario.Scenario
    firmware: str
    outdir: Path
    swap: str = "sortie"
    cycles: int = 1
    ret: str | None = None
    after_s: float = 30.0  # wall seconds lost before replanning
    confirm: Callable[[str], bool] = lambda text: False
    allow_infeasible: bool = False
    seed: int | None = None
    names: OptionNames = NAMES  # how messages name the options (the CLI passes its flags)
    done: set = field(default_factory=set)  # UAVs already replanned away
    count: int = 0


BACKLOG_TICKS = 4  # a tick waits at most this many periods for the queued messages to be fed first


class LiveWatch:
    """Run a ``Watch`` over live links (module docstring)."""

    def __init__(
        self,
        watch: Watch,
        links: dict,
        targets: Sequence,
        event_log: EventLog,
        emit: Callable[[dict], None] = lambda e: None,
        on_tick: Callable[[dict], None] | None = None,
        tick_hz: float = 4.0,
        telemetry_hz: float = 10.0,
        replanner: Replanner | None = None,
        check_missions: bool = True,
        names: OptionNames = NAMES,
    ) -> None:
        self.watch = watch
        self.links = links
        self.targets = {t.uav_id: t for t in targets}
        self.log = event_log
        self.emit = emit
        self.on_tick = on_tick
        self.tick_hz = tick_hz
        self.telemetry_hz = telemetry_hz
        self.replanner = replanner
        self.scale = watch.config.time_scale
        self._q: queue.Queue = queue.Queue()
        self._rx: dict[tuple[str, int, int], float] = {}  # (url, sysid, compid) -> when its latest message was queued
        self._boots: dict[int, float] = {}  # UAV -> the boot clock (s) of its last message that carried one
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._lost_since: dict[int, float] = {}
        self._asked: set[int] = set()
        self.check = check_missions
        self.names = names
        self.check_timeouts = _CHECK_TIMEOUTS
        self._rechecked: set[int] = set()  # untrusted UAVs checked again since they last landed
        # What acts on the fleet (``uavplan.ops.patrol``): ``actor.tick(self, now)`` after each watch tick, in the loop's
        # thread. ``reopen(url)`` opens a link again after it failed (a vehicle that rebooted closes its TCP port):
        # tried every ``reopen_every_s`` in the background until it works or the loop stops.
        self.actor: Any = None
        self.reopen: Callable[[str], Any] | None = None
        self.reopen_every_s = 2.0
        self._reopening: set[str] = set()
        # Each tick's snapshot also goes to these (the operator's map), after ``on_tick``.
        self.observers: list[Callable[[dict], None]] = []
        # Told the new plan after a replan's switch (the map redraws its routes).
        self.on_new_plan: Callable[[Any], None] | None = None
        self._lock = threading.Lock()  # the event log and emit, written from the loop and the reopen threads

    def now(self) -> float:
        return time.monotonic() * self.scale

    def _event(self, e: dict) -> None:
        e = dict(e)
        e.setdefault("wall", round(time.time(), 3))
        with self._lock:
            self.log.write(e)
            self.emit(e)

    def event(self, e: dict) -> None:
        """Log and emit an event of the actor's (``t``: the watch clock, unless given)."""
        self._event({"event": e["event"], "t": round(self.now(), 3), **{k: v for k, v in e.items() if k != "event"}})

    def feed_pending(self) -> None:
        """Feed the watch the messages still queued (after the loop ended), so that what follows sees the freshest
        state; their events are logged."""
        while True:
            try:
                kind, url, msg, now = self._q.get_nowait()
            except queue.Empty:
                return
            if kind == "msg":
                for e in self.watch.feed(msg.get_srcSystem(), msg, now):
                    self._event(e)

    def _start_reader(self, url: str, link) -> None:
        th = threading.Thread(target=self._reader, args=(url, link), name=f"watch {url}", daemon=True)
        th.start()
        self._threads.append(th)

    def _reopen_later(self, url: str) -> None:
        """Open ``url`` again in the background (``reopen``), then read it and ask for its telemetry again."""
        if self.reopen is None or url in self._reopening or self._stop.is_set():
            return
        self._reopening.add(url)

        def work() -> None:
            from uavplan.errors import UavplanError

            try:
                while not self._stop.wait(self.reopen_every_s):
                    try:
                        link = self.reopen(url)  # type: ignore[misc]
                    except UavplanError:
                        continue
                    old = self.links.get(url)
                    self.links[url] = link
                    if old is not None:
                        try:
                            old.close()
                        except Exception:  # noqa: BLE001 - already dead
                            pass
                    self._reopening.discard(url)  # before its reader starts: a failure of the new link reopens it again
                    self._start_reader(url, link)
                    for t in self.targets.values():
                        if t.url == url:
                            self.request(t.uav_id)
                    self.event({"event": "link-reopened", "url": url, "message": f"{url}: connected again"})
                    return
            finally:
                self._reopening.discard(url)

        threading.Thread(target=work, name=f"reopen {url}", daemon=True).start()

    def _reader(self, url: str, link) -> None:
        from uavplan.errors import LinkError
        from uavplan.link import WATCH_MESSAGES

        box = link.inbox(None, types=WATCH_MESSAGES)  # the rest never enters a queue
        try:
            while not self._stop.is_set():
                try:
                    msg = box.get(WATCH_MESSAGES, timeout=0.2)
                except LinkError as exc:
                    self._q.put(("error", url, str(exc), self.now()))
                    return
                if msg is not None:
                    now = self.now()
                    self._rx[(url, msg.get_srcSystem(), msg.get_srcComponent())] = now
                    self._q.put(("msg", url, msg, now))
        finally:
            box.close()

    def _rebooted(self, v, msg) -> bool:
        """A boot clock that went back (``time_boot_ms`` more than 5 s below the last one of that vehicle): a new boot."""
        tb = getattr(msg, "time_boot_ms", None)
        if tb is None or msg.get_srcComponent() != v.compid:
            return False
        b, last = tb / 1000.0, self._boots.get(v.uav)
        self._boots[v.uav] = b
        return last is not None and b < last - 5.0

    def request(self, uav: int | None = None) -> None:
        from uavplan.link import request_telemetry

        for t in self.targets.values():
            if uav is None or t.uav_id == uav:
                try:
                    request_telemetry(self.links[t.url], (t.sysid, t.vehicle.compid), self.telemetry_hz)
                except Exception as exc:  # noqa: BLE001 - a dead link shows as a lost vehicle
                    log.warning("UAV %s: telemetry request failed: %s", t.uav_id, exc)

    # -- does each vehicle hold its UAV's mission? ------------------------------------------------
    def check_missions(self, uavs: Sequence[int] | None = None) -> list[int]:
        """Download the mission of each vehicle (``uavs``: every one watched), all at once, and compare it with its
        UAV's mission as upload's verify does (``uavplan.link.mission_differences``). A vehicle that holds it is
        trusted; one that holds another (or none, or cannot be read) is not (``Watch.distrust``: a ``wrong-mission``
        alarm, its visits not credited). A ``mission-check`` event for each. Returns the UAVs not trusted."""
        from concurrent.futures import ThreadPoolExecutor

        todo = [u for u in (sorted(self.targets) if uavs is None else uavs) if u in self.targets and u in self.watch.vehicles]
        if not todo:
            return []
        with ThreadPoolExecutor(max_workers=len(todo)) as pool:
            found = list(pool.map(self._held, todo))
        bad = []
        for u, (problem, n) in zip(todo, found):
            t = self.targets[u]
            if problem is None:
                self.watch.trust(u)
            else:
                self.watch.distrust(u, problem)
                bad.append(u)
            self._event(
                {
                    "event": "mission-check",
                    "t": round(self.now(), 3),
                    "uav": u,
                    "sysid": t.sysid,
                    "ok": problem is None,
                    "items": n,
                    "message": problem or f"UAV {u} (sysid {t.sysid}) holds UAV {u}'s mission ({n} items)",
                }
            )
        return bad

    def _held(self, uav: int) -> tuple[str | None, int]:
        """(None, items) when UAV ``uav``'s vehicle holds its mission, else (what is wrong and the fix, items held)."""
        from uavplan.errors import UavplanError
        from uavplan.link import download_mission, mission_differences

        t = self.targets[uav]
        vp = self.watch.vehicles[uav].plan
        who = f"UAV {uav} (sysid {t.sysid} on {t.url})"
        fix = (
            f"its visits are not credited; upload the export again (uavplan upload) and check the order of "
            f"{self.names.connect} and {self.names.sysid_map}"
        )
        try:
            got = download_mission(self.links[t.url], (t.sysid, t.vehicle.compid), timeouts=self.check_timeouts)
        except UavplanError as exc:
            return f"{who}: its mission could not be read ({exc}), so it is not known to hold UAV {uav}'s; {fix}", 0
        diffs = mission_differences(list(vp.items), got, vp.firmware, limit=3)
        if not diffs:
            return None, len(got)
        if len(got) <= (1 if vp.firmware == "ardupilot" else 0):  # ArduPilot: only its home
            what = "holds no mission"
        else:
            whose = [
                o
                for o, op in sorted(self.watch.plan.vehicles.items())
                if o != uav and not mission_differences(list(op.items), got, op.firmware, limit=1)
            ]
            what = f"holds UAV {whose[0]}'s mission" if whose else "holds another mission"
        return f"{who} {what}, not UAV {uav}'s ({' | '.join(diffs)}); {fix}", len(got)

    def _recheck_before(self, sysid: int, msg) -> None:
        """Check a vehicle that was not trusted again when it starts flying (arms, reaches an item, moves on to another
        item), once per flight, before the message that says so is fed: a mission uploaded after the watch started
        is then credited from its first item."""
        v = self.watch.by_sysid.get(sysid)
        if not self.check or v is None or v.problem is None or v.uav in self._rechecked:
            return
        if hasattr(msg, "get_srcComponent") and msg.get_srcComponent() != v.compid:
            return
        mtype = msg.get_type()
        armed = (
            mtype == "HEARTBEAT"
            and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID
            and bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            and not v.armed
        )
        moved = mtype == "MISSION_CURRENT" and v.cur is not None and int(msg.seq) != v.cur
        if armed or moved or mtype == "MISSION_ITEM_REACHED":
            self._rechecked.add(v.uav)
            self.check_missions([v.uav])

    def start(self) -> None:
        for url, link in self.links.items():
            self._start_reader(url, link)
        self.request()

    def stop(self) -> None:
        self._stop.set()
        for th in self._threads:
            th.join(timeout=2.0)

    def run(self, seconds: float | None = None, until: Callable[[Watch], bool] | None = None) -> None:
        """Watch for ``seconds`` of wall time (None: until ``until(watch)`` or KeyboardInterrupt)."""
        self.start()
        self._event({"event": "start", "t": round(self.now(), 3), "uavs": sorted(self.targets), "source": self.watch.plan.source})
        if self.check:
            # Before any message is fed (the readers queue them meanwhile): no visit of a vehicle holding
            # another UAV's mission is ever credited.
            self._rechecked.clear()
            self.check_missions()
        end = math.inf if seconds is None else time.monotonic() + seconds
        period = 1.0 / self.tick_hz
        next_tick = time.monotonic()
        urls = {t.url for t in self.targets.values()}
        try:
            while time.monotonic() < end:
                timeout = max(0.0, min(next_tick, end) - time.monotonic())
                try:
                    kind, url, msg, now = self._q.get(timeout=timeout)
                    if kind == "msg":
                        sid = msg.get_srcSystem()
                        if url in urls:
                            self._recheck_before(sid, msg)
                            v = self.watch.by_sysid.get(sid)
                            was_armed = v is not None and v.armed
                            for e in self.watch.feed(sid, msg, now):
                                self._event(e)
                            if v is not None and self._rebooted(v, msg):
                                self.request(v.uav)  # ArduPilot keeps its stream groups across a boot, not the intervals
                            if v is not None and was_armed and not v.armed:
                                self._rechecked.discard(v.uav)  # landed: its next flight is checked again
                    else:
                        self._event({"event": "link-error", "t": round(now, 3), "url": url, "message": msg})
                        self._reopen_later(url)
                    if time.monotonic() < next_tick:
                        continue
                    # Messages queued meanwhile (the start's mission checks take seconds on a loaded host) are fed
                    # before the tick judges who is lost, within a few tick periods: a tick over a backlog called a
                    # vehicle lost whose later heartbeats were still in the queue (CI run 36, sitl_tests/test_watch.py).
                    if not self._q.empty() and time.monotonic() < next_tick + BACKLOG_TICKS * period:
                        continue
                except queue.Empty:
                    pass
                now = self.now()
                if not self._q.empty():
                    # A tick over a backlog still left (a loaded host): a vehicle whose messages wait in the queue is
                    # heard, not lost (the CI run on 0b28735: both UAVs called lost for 14 s after one's mission check and launch).
                    for (url, sid, comp), t in self._rx.copy().items():
                        if url in urls:
                            self.watch.received(sid, comp, t)
                for e in self.watch.tick(now):
                    self._event(e)
                    if e["event"] == "clear" and e.get("kind") == "lost":
                        self.request(e.get("uav"))  # heard again: ask for its streams again
                self._check_loss(now)
                if self.actor is not None:
                    self.actor.tick(self, now)
                if self.on_tick is not None or self.observers:
                    snap = self.watch.snapshot(now)
                    if self.on_tick is not None:
                        self.on_tick(snap)
                    for obs in self.observers:
                        obs(snap)
                next_tick = time.monotonic() + period
                if until is not None and until(self.watch):
                    break
        finally:
            self.stop()
            self._event({"event": "stop", "t": round(self.now(), 3)})

    # -- replanning ------------------------------------------------------------------------------
    def _check_loss(self, now: float) -> None:
        rp = self.replanner
        if rp is None:
            return
        lost = [v.uav for v in self.watch.vehicles.values() if v.state == "lost"]
        for u in list(self._lost_since):
            if u not in lost:
                self._lost_since.pop(u)
        for u in lost:
            self._lost_since.setdefault(u, time.monotonic())
        due = [u for u, t0 in self._lost_since.items() if time.monotonic() - t0 >= rp.after_s and u not in rp.done]
        if due and not (set(due) <= self._asked):
            self._asked |= set(due)
            self.replan(sorted(set(due) | rp.done))

    def replan(self, lost: list[int]) -> bool:
        """Replan without ``lost``, export, confirm, upload to the survivors, watch the new plan. True when done."""
        rp = self.replanner
        assert rp is not None
        self._step("start", lost=lost, message=f"replanning without UAV {', '.join(map(str, lost))}")
        planned = self._new_plan(lost)
        if planned is None:
            return False
        new, verdict = planned
        rp.count += 1
        out = rp.outdir / f"replan-{rp.count}"
        if not (self._export(new, out) and self._may_upload(new, out, verdict)):
            return False
        missions = self._upload(out)
        if missions is None:
            return False
        self._switch_to(new, out, missions, lost)
        return True

    def _step(self, step: str, **fields) -> None:
        """One replan event: ``step`` and the watch clock first, then ``fields`` in the order given."""
        self._event({"event": "replan", "step": step, "t": round(self.now(), 3), **fields})

    def _new_plan(self, lost: list[int]):
        """(the plan for the survivors, its verdict), or None when the replan fails (a "failed" event)."""
        from uavplan.planning.allocate import replan
        from uavplan.errors import UavplanError
        from uavplan.planning.failures import failure_summary

        rp = self.replanner
        assert rp is not None
        try:
            new = replan(rp.plan, rp.scenario, lost, seed=rp.seed)
        except UavplanError as exc:
            self._step("failed", message=f"replan failed: {exc}")
            return None
        survivors = [u.id for u in new.uavs]
        verdict = "every period can be met" if new.feasible else f"INFEASIBLE: {failure_summary(new.failures)}"
        self._step(
            "planned",
            survivors=survivors,
            feasible=bool(new.feasible),
            max_deviation=None if not math.isfinite(new.max_deviation) else round(new.max_deviation, 4),
            message=f"new plan for UAV {', '.join(map(str, survivors))}: {verdict}",
        )
        return new, verdict

    def _export(self, new, out: Path) -> bool:
        """The survivors' missions and plan.json written into ``out``; False (a "failed" event) when that fails."""
        from uavplan.errors import UavplanError
        from uavplan.missions.formats import prepare_export, write_export
        from uavplan.planning.plan import save_plan

        rp = self.replanner
        assert rp is not None
        try:
            files, manifests = prepare_export(new, rp.scenario, rp.firmware, swap=rp.swap, cycles=rp.cycles, ret=rp.ret)
            written = write_export(out, files, manifests)
            written.append(save_plan(new, out / "plan.json"))
        except (UavplanError, OSError) as exc:
            self._step("failed", message=f"export failed: {exc}")
            return False
        self._step("exported", outdir=str(out), files=len(written))
        return True

    def _may_upload(self, new, out: Path, verdict: str) -> bool:
        """Whether the new plan goes to the vehicles: feasible (or allowed anyway) and confirmed."""
        rp = self.replanner
        assert rp is not None
        if not new.feasible and not rp.allow_infeasible:
            self._step(
                "refused",
                message=f"not uploaded: the survivors cannot meet every period ({verdict}); "
                f"the plan is in {out} (upload it by hand, or watch with {rp.names.allow_infeasible})",
            )
            return False
        survivors = [u.id for u in new.uavs]
        if not rp.confirm(f"upload the new plan to UAV {', '.join(map(str, survivors))} ({verdict})?"):
            self._step("declined", message=f"not uploaded (declined); the plan is in {out}")
            return False
        return True

    def _upload(self, out: Path) -> list | None:
        """Upload and verify ``out``'s missions on the survivors' vehicles; their missions, or None when one fails."""
        from uavplan.missions.formats import load_export
        from uavplan.link import FleetJob, upload_fleet

        rp = self.replanner
        assert rp is not None
        missions = [m for m in load_export(out, None if rp.firmware == "own" else rp.firmware) if m.uav_id in self.targets]
        jobs = []
        for m in missions:
            tg = self.targets[m.uav_id]
            jobs.append(FleetJob(uav_id=m.uav_id, link=self.links[tg.url], mission=m, target=(tg.sysid, tg.vehicle.compid)))
        results = upload_fleet(jobs)
        try:  # out/replan-N/vehicles-{firmware}.json: a later `uavplan watch OUT/replan-N` reaches the same vehicles
            from uavplan.link.fleet import record_fleet

            record_fleet(out, missions, [self.targets[m.uav_id] for m in missions], results)
        except OSError as exc:
            log.warning("%s: could not record the vehicles: %s", out, exc)
        for r in results:
            self._step(
                "uploaded" if r.ok else "upload-failed",
                uav=r.uav_id,
                items=r.items,
                message=f"UAV {r.uav_id}: " + ("new mission verified on board" if r.ok else f"upload FAILED: {r.error}"),
            )
        return None if any(not r.ok for r in results) else missions

    def _switch_to(self, new, out: Path, missions: list, lost: list[int]) -> None:
        """Fly the new missions from their start on the vehicles in the air, and watch the new plan."""
        from dataclasses import replace

        rp = self.replanner
        assert rp is not None
        wp = watch_plan(new, rp.scenario, missions, swap=rp.swap, cycles=rp.cycles, source=str(out))
        vehicles = dict(wp.vehicles)
        restarted: dict[int, int] = {}
        for m in missions:
            timeline = self._restart_in_air(m, vehicles[m.uav_id], restarted)
            if timeline is not None:
                vehicles[m.uav_id] = replace(vehicles[m.uav_id], timeline=timeline)
        wp = replace(wp, vehicles=vehicles)
        sysids = {u: self.targets[u].sysid for u in wp.vehicles}
        for e in self.watch.replace_plan(wp, sysids, self.now(), restarted=restarted):
            self._event(e)
        if self.on_new_plan is not None:
            self.on_new_plan(new)
        for m in missions:  # verified on board by the upload: its visits count from here
            self.watch.trust(m.uav_id)
            self._rechecked.discard(m.uav_id)
            self._event(
                {
                    "event": "mission-check",
                    "t": round(self.now(), 3),
                    "uav": m.uav_id,
                    "sysid": self.targets[m.uav_id].sysid,
                    "ok": True,
                    "items": len(m.wire_items()),
                    "message": f"UAV {m.uav_id} holds the new mission (verified by the upload)",
                }
            )
        for u in lost:
            self.targets.pop(u, None)
        rp.plan = new
        rp.done |= set(lost)
        self._step("done", outdir=str(out), message=f"watching the new plan ({out})")

    def _restart_in_air(self, m, vplan, restarted: dict[int, int]) -> tuple | None:
        """Make ``m``'s first item current on its vehicle when armed (a TAKEOFF in the air completes at once);
        ``restarted[uav]`` is then that item.

        Returns the new timeline from where the vehicle is when it flies (None: keep the plan's).
        """
        from uavplan.errors import UavplanError
        from uavplan.link import set_current
        from uavplan.link.flying import mission_timeline

        rp = self.replanner
        assert rp is not None
        first = 1 if m.firmware == "ardupilot" else 0
        v = self.watch.vehicles.get(m.uav_id)
        if v is None or not v.armed:
            return None
        tg = self.targets[m.uav_id]
        try:
            set_current(self.links[tg.url], first, (tg.sysid, tg.vehicle.compid))
        except UavplanError as exc:
            self._step("set-current-failed", uav=m.uav_id, message=str(exc))
            return None
        restarted[m.uav_id] = first
        self._step("current", uav=m.uav_id, seq=first, message=f"UAV {m.uav_id}: flying the new mission from item {first}")
        if not (v.state in ("flying", "landing") and math.isfinite(v.lat)):
            return None
        tl = mission_timeline(
            list(vplan.items),
            m.firmware,
            rp.scenario.for_uav(m.uav_id).timing,  # a roster's UAV: its own timing model (issue 27)
            m.home,
            start_seq=first,
            start_pos=(v.lat, v.lon),
        )
        return tuple(tl)


# ------------------------------------------------------------------------------------------------
# the whole watch: check the values, load the export, settle the vehicles, watch, summarise


@dataclass(frozen=True)
class WatchOptions:
    """The values of one watch (``run_watch``); messages name each as ``OptionNames`` says.

    ``heartbeat_s``: the wait for each vehicle's heartbeat; ``speed``: the simulator's time scale;
    ``seconds``: stop after this much wall time (None: until ``until_done``, Ctrl-C or SIGTERM);
    ``until_done``: stop once every vehicle is on the ground, disarmed, after flying; ``log_path``:
    the event log (None: ``OUT/watch-<UTC time>.jsonl``); ``yes``: upload a replan without asking.
    """

    firmware: str | None = None
    signing_key_file: str | Path | None = None
    heartbeat_s: float = 10.0
    source_system: int = 254
    speed: float = 1.0
    seconds: float | None = None
    until_done: bool = False
    lost_after_s: float = 5.0
    battery_low_pct: float = 25.0
    soon_s: float = 60.0
    telemetry_hz: float = 10.0
    log_path: str | Path | None = None
    replan_on_loss: bool = False
    replan_after_s: float = 30.0
    yes: bool = False
    allow_infeasible: bool = False
    # The operator's map (issue 28; uavplan.ops.webmap): served on web_bind:web_port while watching (None: no map;
    # 0: any free port); web_tiles a tile URL template.
    web_port: int | None = None
    web_bind: str = "127.0.0.1"
    web_tiles: str | None = None


@dataclass(frozen=True)
class WatchResult:
    """How a watch ended: whether a site went overdue while watched, the last snapshot, the event log."""

    overdue: bool
    snapshot: dict
    log_path: Path
    targets: list


@dataclass(frozen=True)
class _Setup:
    """What ``run_watch`` settles before it opens a link."""

    wplan: Any  # uavplan.ops.watch.WatchPlan
    plan: Any
    scenario: Any
    manifest: dict
    uav_urls: list[tuple[int, str]]
    config: Any  # WatchConfig
    link_options: Any  # uavplan.link.LinkOptions
    log_path: Path
    recorded: dict[int, int] = field(default_factory=dict)  # the upload's UAV -> sysid (vehicles-{firmware}.json)
    recorded_reason: str = "as uploaded"
    planned: dict[int, int] = field(default_factory=dict)  # the roster's UAV -> sysid ([[uavs]] sysid, the manifest's)


def _check_values(o: WatchOptions, names: OptionNames, patrol: bool = False) -> None:
    """Refuse values no watch can run with, naming each as ``names`` says (a patrol's ``yes`` and
    ``allow_infeasible`` are its own: they launch the fleet and fly an infeasible plan)."""
    from uavplan.errors import UavplanError

    for opt in ("heartbeat_s", "speed", "lost_after_s", "replan_after_s", "telemetry_hz"):
        if not getattr(o, opt) > 0:
            raise UavplanError(f"{getattr(names, opt)} must be > 0, got {getattr(o, opt)}")
    if o.seconds is not None and not o.seconds > 0:
        raise UavplanError(f"{names.seconds} must be > 0, got {o.seconds}")
    if not 1 <= o.source_system <= 255:
        raise UavplanError(f"{names.source_system} must be 1..255, got {o.source_system}")
    if (o.yes or o.allow_infeasible) and not o.replan_on_loss and not patrol:
        raise UavplanError(f"{names.yes} and {names.allow_infeasible} apply to {names.replan_on_loss}; give it too")


def watch_setup(
    source: str | Path,
    urls: Sequence[str],
    o: WatchOptions,
    names: OptionNames,
    sysid_map: Mapping[int, int] | None = None,
    log_prefix: str = "watch",
) -> _Setup:
    """Check the values, load the export's watch plan and pair each UAV with its link; nothing opened yet.

    Without ``sysid_map``, the vehicle record the upload wrote beside the manifest (``vehicles-{firmware}.json``,
    ``uavplan.missions.formats.vehicles``) says which sysid each UAV it names went to."""
    from uavplan.missions.formats.vehicles import read_vehicles, recorded_sysids, vehicles_name

    from uavplan.errors import UavplanError
    from uavplan.link import LinkOptions, load_signing_key
    from uavplan.ops.watch import WatchConfig, load_watch_plan

    _check_values(o, names, patrol=log_prefix == "patrol")
    config = WatchConfig(lost_after_s=o.lost_after_s, battery_low_pct=o.battery_low_pct, soon_s=o.soon_s, time_scale=o.speed)
    out = Path(source)
    wplan, plan, scen, man = load_watch_plan(out, o.firmware)  # both firmwares only when they are one split export
    uavs = sorted(wplan.vehicles)
    urls = list(urls)
    if len(urls) not in (1, len(uavs)):
        raise UavplanError(f"{names.connect} given {len(urls)} times for {len(uavs)} UAVs: give one per UAV, or one shared link")
    uav_urls = [(u, urls[0] if len(urls) == 1 else urls[i]) for i, u in enumerate(uavs)]
    key = load_signing_key(o.signing_key_file) if o.signing_key_file else None
    log_path = Path(o.log_path) if o.log_path else out / time.strftime(f"{log_prefix}-%Y%m%d-%H%M%S.jsonl", time.gmtime())
    if log_path.is_dir():
        raise UavplanError(f"{names.log} {log_path}: is a folder; give a file name")
    link_options = LinkOptions(source_system=o.source_system, signing_key=key, heartbeat_s=o.heartbeat_s)
    recorded: dict[int, int] = {}
    fws = list(man.get("firmwares") or [man["firmware"]])
    if not sysid_map:  # an explicit mapping wins: the record is not read
        for fw in fws:  # a split export: each firmware's record names its own UAVs
            recorded.update({u: sid for u, sid in recorded_sysids(read_vehicles(out, fw)).items() if u in wplan.vehicles})
    planned = {int(u["id"]): int(u["sysid"]) for u in man["uavs"] if "sysid" in u and u["id"] in wplan.vehicles}
    return _Setup(
        wplan,
        plan,
        scen,
        man,
        uav_urls,
        config,
        link_options,
        log_path,
        recorded,
        f"as uploaded ({' / '.join(vehicles_name(fw) for fw in fws)})",
        planned,
    )


def replanner_for(s: _Setup, source: str | Path, o: WatchOptions, confirm: Callable[[str], bool] | None, names: OptionNames):
    """The ``Replanner`` of ``replan_on_loss`` (None without it); ``yes`` answers every question with yes."""
    if not o.replan_on_loss:
        return None
    ask: Callable[[str], bool] = (lambda q: True) if o.yes else (confirm or (lambda q: False))
    return Replanner(
        plan=s.plan,
        scenario=s.scenario,
        firmware=s.manifest["firmware"],
        outdir=Path(source),
        swap=s.manifest.get("swap", "sortie"),
        cycles=int(s.manifest.get("cycles", 1)),
        ret=s.manifest.get("return"),
        after_s=o.replan_after_s,
        confirm=ask,
        allow_infeasible=o.allow_infeasible,
        seed=s.plan.seed,
        names=names,
    )


@contextmanager
def sigterm_ends_watch() -> Iterator[None]:
    """SIGTERM (a service manager, a test harness; a background job that ignores Ctrl-C) ends the watch
    as Ctrl-C does: the stop event logged, the links closed. Only the main thread can set a handler."""
    import signal

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _term(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, _term)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


View = Callable[[dict], ContextManager[Callable[[dict], None]]]


@contextmanager
def live_fleet(
    s,
    sysid_map: Mapping[int, int] | None,
    options,
    names: OptionNames,
    emit: Callable[[dict], None],
    replanner,
    on_targets: Callable[[list, Path], None] | None = None,
    on_web: Callable[[str], None] | None = None,
) -> Iterator[tuple[Any, Watch, "LiveWatch", float]]:
    """What a watch and a patrol share once ``watch_setup`` (``s``) is done: the fleet's links opened and settled
    (``uavplan.link.open_fleet``), ``on_targets(targets, log_path)`` told, the ``Watch`` on the vehicles' clock
    (``options.speed``), the event log and the ``LiveWatch`` that feeds them; yields ``(fleet, watch, live, clock)``.
    The event log is closed and the links with it on the way out, whatever ends the block."""
    from uavplan.link import open_fleet

    with open_fleet(
        s.uav_urls,
        sysid_map,
        s.link_options,
        names,
        recorded=s.recorded,
        recorded_reason=s.recorded_reason,
        planned=s.planned,
    ) as fleet:
        if on_targets is not None:
            on_targets(fleet.targets, s.log_path)
        clock = time.monotonic() * options.speed
        watch = Watch(
            s.wplan,
            {t.uav_id: t.sysid for t in fleet.targets},
            s.config,
            now=clock,
            compids={t.uav_id: t.vehicle.compid for t in fleet.targets},
        )
        event_log = EventLog(s.log_path)
        web = None
        try:
            if getattr(options, "web_port", None) is not None:
                web = _start_map(s, options, on_web)

            def emit_all(e: dict) -> None:
                if web is not None:
                    web.event(e)
                emit(e)

            lw = LiveWatch(
                watch,
                dict(fleet.links),
                fleet.targets,
                event_log,
                emit=emit_all if web is not None else emit,
                telemetry_hz=options.telemetry_hz,
                replanner=replanner,
                names=names,
            )
            if web is not None:
                from uavplan.ops.webmap import map_data

                lw.observers.append(web.update)
                server = web
                lw.on_new_plan = lambda plan: server.set_map(map_data(plan, s.scenario))
            yield fleet, watch, lw, clock
        finally:
            if web is not None:
                web.stop()
            event_log.close()


def _start_map(s, options, on_web: Callable[[str], None] | None):
    """The operator's map of the watched plan, served live (``uavplan.ops.webmap``); its URL to ``on_web``."""
    from uavplan.ops.webmap import MapServer, map_data

    web = MapServer(
        map_data(s.plan, s.scenario), host=options.web_bind, port=int(options.web_port), tiles=options.web_tiles, live=True
    ).start()
    if on_web is not None:
        on_web(web.url)
    return web


def run_watch(
    source: str | Path,
    urls: Sequence[str],
    options: WatchOptions = WatchOptions(),
    sysid_map: Mapping[int, int] | None = None,
    confirm: Callable[[str], bool] | None = None,
    emit: Callable[[dict], None] = lambda e: None,
    on_targets: Callable[[list, Path], None] | None = None,
    view: View | None = None,
    names: OptionNames = NAMES,
    on_web: Callable[[str], None] | None = None,
) -> WatchResult:
    """Watch the fleet flying the export in ``source`` until ``options.seconds``, ``until_done``, Ctrl-C or SIGTERM.

    ``urls``: one link per UAV (in UAV order) or one shared by all; each UAV's vehicle is settled as
    the upload settles it (``uavplan.link.open_fleet``, ``sysid_map``); without ``sysid_map``, as the
    upload recorded it (``vehicles-{firmware}.json`` in ``source``, the targets' reason "as uploaded
    (vehicles-….json)") for the UAVs it names. Before any visit is credited, each vehicle's mission is
    downloaded and compared with its UAV's (``LiveWatch.check_missions``: a ``wrong-mission`` alarm and
    no visits credited for one that holds another). ``on_targets(targets,
    log_path)`` sees the vehicles before the watch starts; ``emit`` every event (also written to
    the event log); ``confirm`` answers a replan's upload question (None: no, unless ``yes``).
    ``view(snapshot)``, when given, is a context manager around the watch that yields the function
    each tick's snapshot goes to (a live table). With ``options.web_port`` the operator's map is served while it
    runs (``uavplan.ops.webmap``), its URL told to ``on_web``. Bad values raise ``UavplanError`` naming them as
    ``names`` says; a link that cannot be opened or a vehicle not heard ``LinkError``.
    """
    s = watch_setup(source, urls, options, names, sysid_map)
    replanner = replanner_for(s, source, options, confirm, names)
    overdue = [False]

    def emit_and_note(e: dict) -> None:
        if e["event"] == "alarm" and e.get("kind") == "overdue":
            overdue[0] = True
        emit(e)

    with live_fleet(s, sysid_map, options, names, emit_and_note, replanner, on_targets, on_web) as (fleet, watch, lw, clock):
        until = (lambda w: w.finished()) if options.until_done else (lambda w: False)
        try:
            with sigterm_ends_watch():
                if view is None:
                    lw.run(seconds=options.seconds, until=until)
                else:
                    with view(watch.snapshot(clock)) as on_tick:
                        lw.on_tick = on_tick
                        lw.run(seconds=options.seconds, until=until)
        except KeyboardInterrupt:
            pass
        snap = watch.snapshot(time.monotonic() * options.speed)
    return WatchResult(overdue=overdue[0], snapshot=snap, log_path=s.log_path, targets=list(fleet.targets))
