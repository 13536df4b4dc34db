"""Which vehicle gets which UAV's mission: heartbeat discovery and the UAV → sysid mapping.

The rule, settled before anything is written to any vehicle:

- ``sysid_map`` (``{2: 12}``; the CLI's ``--sysid-map 2=12``) decides where it names a UAV;
- otherwise a ``recorded`` mapping (the vehicles an upload verified, ``uavplan.missions.formats.vehicles``;
  ``uavplan watch`` passes it when no sysid map is given) decides where it names a UAV: UAV n
  goes to its recorded sysid, heard on any of the links given, and nowhere else;
- otherwise the ``planned`` sysid (the scenario's ``[[uavs]] sysid``, which the export's manifests record;
  issue 27) decides where it names a UAV, the same way: that sysid, heard on any link, and nowhere else;
- otherwise UAV n goes to sysid n, whatever subset of UAVs is uploaded, and whatever the order
  of the links: a vehicle with sysid n heard on another of the links given is UAV n's (links
  given in the wrong order cannot swap two missions when the sysids say which is which);
- only when no vehicle with sysid n is heard on any link: on a link that carries exactly one
  UAV's mission and exactly one vehicle, that vehicle is the target whatever its sysid (a radio
  to one aircraft), unless another UAV's sysid rule already took it.

Every UAV n sent to a vehicle whose sysid is not n, or over a link other than the one given for
it, is said by ``mapping_warnings`` (the CLI prints it as a warning).

A target that was not heard, or a link of its own with several vehicles and none of them sysid n,
is refused with the sysids that were heard, so the operator can fix the mapping. Messages name
the mapping as ``names.sysid_map`` says (the library: ``sysid_map``; the CLI: ``--sysid-map``).

``open_fleet`` opens the links and settles the targets (what any command talking to a fleet
needs first); ``upload_missions`` is the whole fleet upload on top of it, and
``firmware_for_source`` picks the export a vehicle needs when the files do not say.
"""

from __future__ import annotations

import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Iterator, Mapping, Sequence

from uavplan.errors import AirspaceError, LinkError, UavplanError, UploadError, VerifyError
from uavplan.link.connection import Link, VehicleInfo, connect
from uavplan.link.options import DEFAULT_TIMEOUTS, LinkOptions, OptionNames, Timeouts
from uavplan.link.upload import FleetJob, FleetResult, upload_fleet
from uavplan.missions.gates import leg_crossings
from uavplan.missions.items import Mission
from uavplan.model.airspace import Airspace

# Autopilots send HEARTBEAT at 1 Hz: after the first one, listen this long for the others.
SETTLE_S = 1.2


@dataclass(frozen=True)
class Target:
    """Where one UAV's mission goes, and why."""

    uav_id: int
    url: str
    vehicle: VehicleInfo
    reason: str  # the sysid map's name ("--sysid-map" in the CLI), "UAV n = sysid n", "the only vehicle on its link"
    planned: bool = False  # the sysid is the one the plan's roster gives the UAV ([[uavs]] sysid)

    @property
    def sysid(self) -> int:
        return self.vehicle.sysid


def heard_vehicles(link: Link, timeout_s: float, settle_s: float = SETTLE_S) -> list[VehicleInfo]:
    """Every autopilot on ``link``, one per sysid (its autopilot component first).

    Waits up to ``timeout_s`` for the first heartbeat (``LinkError`` naming the URL otherwise),
    then ``settle_s`` more so that every vehicle behind a shared link is heard.
    """
    link.wait_heartbeat(timeout=timeout_s)
    time.sleep(settle_s)
    by_sysid: dict[int, VehicleInfo] = {}
    for v in link.vehicles():
        cur = by_sysid.get(v.sysid)
        if cur is None or (v.compid == 1 and cur.compid != 1):
            by_sysid[v.sysid] = v
    return [by_sysid[s] for s in sorted(by_sysid)]


def _heard_text(vs: Sequence[VehicleInfo]) -> str:
    return ", ".join(f"{v.sysid} ({v.firmware or 'autopilot ' + str(v.autopilot)})" for v in vs) or "none"


NAMES = OptionNames()


def assign_targets(
    uav_urls: Sequence[tuple[int, str]],
    links: Mapping[str, Link],
    sysid_map: Mapping[int, int] | None = None,
    timeout_s: float = 10.0,
    settle_s: float = SETTLE_S,
    names: OptionNames = NAMES,
    recorded: Mapping[int, int] | None = None,
    recorded_reason: str = "as uploaded",
    planned: Mapping[int, int] | None = None,
) -> list[Target]:
    """The vehicle of each (uav_id, url), by the rule in this module's docstring.

    ``recorded`` (UAV id -> sysid, e.g. ``uavplan.missions.formats.vehicles.recorded_sysids`` of the upload's
    record) applies to the UAVs ``sysid_map`` does not name; its targets give ``recorded_reason`` as
    their reason. ``planned`` (UAV id -> the roster's sysid, ``uavplan.missions.formats.export_sysids``) applies to
    the UAVs neither names, the same way (reason "[[uavs]] sysid S"; ``Target.planned``). Without them the rule is
    the one above, unchanged.

    Raises ``LinkError`` when a link hears no vehicle or the UAV's sysid is not among those
    heard, ``UavplanError`` when two UAVs would go to one vehicle or the target is ambiguous.
    """
    sysid_map = dict(sysid_map or {})
    recorded = {u: s for u, s in (recorded or {}).items() if u not in sysid_map}
    roster = {u: s for u, s in (planned or {}).items() if u not in sysid_map and u not in recorded}
    fixed = {u: (s, recorded_reason) for u, s in recorded.items()}
    fixed.update({u: (s, planned_reason(s)) for u, s in roster.items()})
    recorded = {u: s for u, (s, _) in fixed.items()}  # a UAV's sysid before the UAV n = sysid n rule
    # The sysid each UAV not in sysid_map looks for on every link: its recorded one, else its own id.
    want = {uav: recorded.get(uav, uav) for uav, _ in uav_urls if uav not in sysid_map}
    per_url: dict[str, int] = {}
    for _, url in uav_urls:
        per_url[url] = per_url.get(url, 0) + 1
    mapped: dict[tuple[str, int], int] = {}
    for uav, url in uav_urls:  # a mapping that sends two UAVs to one vehicle is refused before any wait
        if uav in sysid_map:
            _claim(mapped, url, sysid_map[uav], uav, names)
    heard = _listen(uav_urls, links, sysid_map, per_url, timeout_s, settle_s, want)
    # Where each sysid was heard, over all links: UAV n's vehicle may be on another link than the one given.
    where: dict[int, list[str]] = {}
    for url, vs in heard.items():
        for v in vs:
            where.setdefault(v.sysid, []).append(url)
    by_rule = {uav for uav in want if where.get(want[uav])}
    ruled = {want[u] for u in by_rule}
    out: list[Target] = []
    taken: dict[tuple[str, int], int] = {}
    for uav, url in uav_urls:
        if uav in by_rule and url not in where[want[uav]]:
            others = where[want[uav]]
            if len(others) > 1:
                raise UavplanError(
                    f"UAV {uav}: sysid {want[uav]} is not on {url}, the link given for it, but on {len(others)} other links "
                    f"({', '.join(others)}); say which with {names.sysid_map} or give the links in UAV order"
                )
            target = _pick(uav, others[0], heard[others[0]], sysid_map, False, names, fixed)
            why = fixed[uav][1] if uav in fixed else f"UAV {uav} = sysid {uav}"
            target = replace(target, reason=f"{why}, heard on {others[0]} (not on {url}, the link given for it)")
        else:
            # The own-link rule only for a vehicle no other UAV's sysid rule claims, and never for a recorded UAV.
            free = [v for v in heard[url] if not (v.sysid in ruled and v.sysid != want.get(uav, uav))]
            own = per_url[url] == 1 and uav not in by_rule and uav not in recorded
            target = _pick(uav, url, free if own else heard[url], sysid_map, own, names, fixed)
        _claim(taken, target.url, target.sysid, uav, names)
        out.append(replace(target, planned=uav in roster))
    return out


def planned_reason(sysid: int) -> str:
    """A target's reason when the plan's roster gives the UAV its sysid."""
    return f"[[uavs]] sysid {sysid}"


def mapping_warnings(targets: Sequence[Target]) -> list[str]:
    """One line for each UAV that goes to a vehicle whose sysid is not its id, or over another link than the one
    given for it: what an operator must confirm before flying (an aircraft with another UAV's sysid would fly,
    and be watched as, the wrong route)."""
    out = []
    for t in targets:
        if t.sysid != t.uav_id and not t.planned:  # the roster's sysid is what the plan says the aircraft is
            out.append(
                f"UAV {t.uav_id} -> sysid {t.sysid} on {t.url} ({t.reason}), not sysid {t.uav_id}: make sure that vehicle is "
                f"UAV {t.uav_id}'s aircraft, or give it sysid {t.uav_id} (SYSID_THISMAV / MAV_SYS_ID)"
            )
        elif "not on" in t.reason:
            out.append(f"UAV {t.uav_id} -> sysid {t.sysid}: {t.reason.split(', ', 1)[1]}; the links were given out of UAV order")
    return out


def _claim(taken: dict[tuple[str, int], int], url: str, sysid: int, uav: int, names: OptionNames) -> None:
    """Record that ``uav`` goes to ``sysid`` on ``url``; refuse a second UAV for the same vehicle."""
    other = taken.setdefault((url, sysid), uav)
    if other != uav:
        raise UavplanError(f"UAV {other} and UAV {uav} would both go to sysid {sysid} on {url}; fix {names.sysid_map}")


def _listen(
    uav_urls: Sequence[tuple[int, str]],
    links: Mapping[str, Link],
    sysid_map: Mapping[int, int],
    per_url: Mapping[str, int],
    timeout_s: float,
    settle_s: float,
    want: Mapping[int, int],
) -> dict[str, list[VehicleInfo]]:
    """The vehicles heard on each link, all links at once.

    Only a link of its own with an unmapped UAV needs to hear *every* vehicle on it (is there
    exactly one?); elsewhere the wanted sysids are known and waited for by name.
    """
    wanted: dict[str, set[int]] = {}
    settle: dict[str, bool] = {}
    for uav, url in uav_urls:
        if uav in sysid_map:
            wanted.setdefault(url, set()).add(sysid_map[uav])
        elif per_url[url] == 1:
            settle[url] = True
        else:
            wanted.setdefault(url, set()).add(want[uav])

    def listen(url: str) -> list[VehicleInfo]:
        if settle.get(url):
            return heard_vehicles(links[url], timeout_s, settle_s)
        for sid in sorted(wanted.get(url, ())):
            try:
                links[url].wait_heartbeat(sysid=sid, timeout=timeout_s)
            except LinkError:
                pass  # reported by the caller with what was heard
        return heard_vehicles(links[url], timeout_s, 0.0)

    urls = list(dict.fromkeys(u for _, u in uav_urls))
    with ThreadPoolExecutor(max_workers=max(1, len(urls))) as pool:
        return dict(zip(urls, pool.map(listen, urls)))


def _pick(
    uav: int,
    url: str,
    vs: Sequence[VehicleInfo],
    sysid_map: Mapping[int, int],
    own_link: bool,
    names: OptionNames,
    fixed: Mapping[int, tuple[int, str]],
) -> Target:
    """UAV ``uav``'s vehicle among ``vs`` (those heard on ``url``), or the error that says how to fix the mapping.
    ``fixed``: UAV id -> (sysid, reason) of the recorded and planned sysids."""
    by_id = {v.sysid: v for v in vs}
    if uav in sysid_map:
        want, reason = sysid_map[uav], names.sysid_map
    elif uav in fixed:
        want, reason = fixed[uav]
    elif own_link and len(vs) == 1:
        want, reason = vs[0].sysid, "the only vehicle on its link"
    else:
        want, reason = uav, f"UAV {uav} = sysid {uav}"
    if want in by_id:
        return Target(uav, url, by_id[want], reason)
    if own_link and len(vs) > 1 and uav not in sysid_map:
        raise UavplanError(
            f"UAV {uav}: {len(vs)} vehicles on {url} (sysids heard: {_heard_text(vs)}) and none is sysid {uav}; "
            f"say which one with {names.sysid_map} {uav}=SYSID"
        )
    if uav in fixed and reason == planned_reason(want):
        raise LinkError(
            f"UAV {uav}: no vehicle with sysid {want} (the scenario's [[uavs]] sysid) on any link given; sysids heard on "
            f"{url}: {_heard_text(vs)}; check the vehicle is on and its SYSID_THISMAV / MAV_SYS_ID is {want}, or say which "
            f"vehicle is UAV {uav} with {names.sysid_map} {uav}=SYSID"
        )
    if uav in fixed:
        raise LinkError(
            f"UAV {uav}: no vehicle with sysid {want} ({reason}) on any link given; sysids heard on {url}: {_heard_text(vs)}; "
            f"check the vehicle is on, or say which vehicle is UAV {uav} with {names.sysid_map} (then upload again)"
        )
    raise LinkError(
        f"UAV {uav}: no vehicle with sysid {want} ({reason}) on {url}; sysids heard there: {_heard_text(vs)}; "
        f"fix {names.sysid_map} (e.g. {names.sysid_map} {uav}={vs[0].sysid if vs else 'N'}) or check the vehicle's SYSID"
    )


# ----------------------------------------------------------------------------------------------
# a fleet's links, and the whole fleet upload


@dataclass(frozen=True)
class FleetLinks:
    """The open links of a fleet (one per distinct URL) and each UAV's vehicle on them."""

    links: Mapping[str, Link]
    targets: list[Target]


@contextmanager
def open_fleet(
    uav_urls: Sequence[tuple[int, str]],
    sysid_map: Mapping[int, int] | None = None,
    options: LinkOptions = LinkOptions(),
    names: OptionNames = NAMES,
    settle_s: float = SETTLE_S,
    recorded: Mapping[int, int] | None = None,
    recorded_reason: str = "as uploaded",
    planned: Mapping[int, int] | None = None,
) -> Iterator[FleetLinks]:
    """Open one link per distinct URL and settle every UAV's vehicle (``assign_targets``); the links close on exit.

    ``uav_urls`` pairs each UAV id with the URL of its link (several UAVs may share one). Every
    target is settled before the caller writes anything to any vehicle. ``recorded`` and
    ``recorded_reason``: the mapping an upload recorded; ``planned``: the roster's sysids (``assign_targets``). ``LinkError`` names a
    URL that cannot be opened or a vehicle that is not heard.
    """
    links: dict[str, Link] = {}
    try:
        for url in dict.fromkeys(u for _, u in uav_urls):
            links[url] = connect(url, source_system=options.source_system, signing_key=options.signing_key)
        targets = assign_targets(
            uav_urls,
            links,
            sysid_map,
            timeout_s=options.heartbeat_s,
            settle_s=settle_s,
            names=names,
            recorded=recorded,
            recorded_reason=recorded_reason,
            planned=planned,
        )
        yield FleetLinks(links, targets)
    finally:
        for link in links.values():
            link.close()


def upload_missions(
    missions: Sequence[Mission],
    urls: Sequence[str],
    sysid_map: Mapping[int, int] | None = None,
    options: LinkOptions = LinkOptions(),
    timeouts: Timeouts = DEFAULT_TIMEOUTS,
    params: Mapping[str, float] | None = None,
    verify_only: bool = False,
    names: OptionNames = NAMES,
    on_targets: Callable[[list[Target]], None] | None = None,
    record_dir: str | Path | None = None,
    airspace: Airspace | None = None,
    enable_fence: bool = False,
    planned: Mapping[int, int] | None = None,
) -> list[FleetResult]:
    """Upload (or with ``verify_only`` only read back and compare) each UAV's mission on its own vehicle, all at once.

    ``urls[i]`` is the link of ``missions[i]``'s UAV. The targets are settled first (``open_fleet``;
    ``on_targets`` sees them before anything is written), then ``upload_fleet`` runs with
    ``params`` set exactly on every vehicle. Returns one result per mission, in order, with its URL.

    ``record_dir`` (the export folder the missions came from): the vehicles that verified their
    mission are recorded there (``record_fleet``: ``vehicles-{firmware}.json``), so ``uavplan watch``
    reaches the same vehicles; a record that cannot be written is a warning (the missions are on board).

    ``airspace`` (the scenario's, ``uavplan.missions.gates.export_airspace``): its fence and rally points go to every
    vehicle with its mission, and ``enable_fence`` turns the fence on (``upload_and_verify``). Before any link is
    opened, every mission's legs are checked against the zones: one that enters a keep-out zone or leaves the
    keep-in area refuses the whole upload (``AirspaceError``, nothing written to any vehicle).

    ``planned``: each UAV's sysid as the plan's roster gives it (``[[uavs]] sysid``; ``assign_targets``). The missions
    may be of both firmwares (a split export, ``uavplan.missions.formats.export_manifests``): once the targets are
    settled, a vehicle whose heartbeat's autopilot is not the firmware of the mission meant for it refuses the whole
    upload (``UploadError``, nothing written to any vehicle): with several vehicles of two firmwares, it is the sign
    of a vehicle taken for another.
    """
    if len(urls) != len(missions):
        raise UavplanError(f"upload_missions: {len(urls)} URLs for {len(missions)} missions; give one URL per mission")
    if enable_fence and (airspace is None or not airspace.zones):
        raise UavplanError(f"{names.enable_fence}: the plan's scenario has no zones, so there is no fence to turn on")
    if not verify_only:
        bad = [f"UAV {m.uav_id}: {c}" for m in missions for c in leg_crossings(m, airspace)]
        if bad:
            raise AirspaceError(
                "refused (nothing written to any vehicle): "
                + "; ".join(bad)
                + ". The fence goes up with these missions and the vehicles would meet it in flight (PX4 holds inside the "
                "zone, ArduPilot takes its fence action); plan and export again (uavplan routes legs around the zones)"
            )
    with open_fleet([(m.uav_id, url) for m, url in zip(missions, urls)], sysid_map, options, names, planned=planned) as fleet:
        if on_targets is not None:
            on_targets(fleet.targets)
        wrong = firmware_mismatches(missions, fleet.targets, names)
        if wrong:
            heard = {t.vehicle.firmware for t in fleet.targets if t.vehicle.firmware is not None}
            if len({m.firmware for m in missions}) == 1 and len(heard) == 1:  # one firmware's export, the other's fleet
                fix = f"give {names.firmware} {heard.pop()} (or export the missions for it)"
            else:
                fix = "export each UAV for the autopilot it flies ([[uavs]] firmware)"
            raise UploadError(
                "refused (nothing written to any vehicle): " + "; ".join(wrong) + f"; to fix it, {fix}, or check which "
                f"vehicle is which UAV ({names.sysid_map}, the vehicles' SYSID_THISMAV / MAV_SYS_ID)",
                partial=False,
            )
        jobs = [
            FleetJob(
                uav_id=m.uav_id,
                link=fleet.links[t.url],
                mission=m,
                target=(t.sysid, t.vehicle.compid),
                params=dict(params or {}),
                verify_only=verify_only,
                airspace=airspace,
                enable_fence=enable_fence,
            )
            for m, t in zip(missions, fleet.targets)
        ]
        results = upload_fleet(jobs, timeouts, names)
    if len(results) != len(jobs):  # upload_fleet promises one result per job; never report fewer as success
        raise RuntimeError(f"upload_fleet returned {len(results)} results for {len(jobs)} vehicles")
    if any(r.uav_id != job.uav_id for job, r in zip(jobs, results)):  # results come in job order
        raise RuntimeError("upload_fleet results are not in the order of the jobs")
    if record_dir is not None:
        try:
            record_fleet(record_dir, missions, fleet.targets, results, "verify-only" if verify_only else "upload")
        except OSError as exc:
            warnings.warn(
                f"{record_dir}: could not record which vehicle holds which mission ({exc}); "
                f"watch will not know this mapping: give it {names.sysid_map}",
                UserWarning,
                stacklevel=2,
            )
    return results


def firmware_mismatches(missions: Sequence[Mission], targets: Sequence[Target], names: OptionNames = NAMES) -> list[str]:
    """One line for each UAV whose target's heartbeat reports an autopilot (PX4, ArduPilot) other than its mission's
    firmware. An autopilot that is neither is left to the job (``upload_and_verify`` asks for ``names.firmware``)."""
    out = []
    for m, t in zip(missions, targets):
        heard = t.vehicle.firmware
        if heard is not None and heard != m.firmware:
            out.append(
                f"UAV {m.uav_id}'s mission is for {m.firmware} but its vehicle, sysid {t.sysid} on {t.url} ({t.reason}), "
                f"reports {heard} in its heartbeat"
            )
    return out


def record_fleet(
    folder: str | Path,
    missions: Sequence[Mission],
    targets: Sequence[Target],
    results: Sequence[FleetResult],
    checked: str = "upload",
) -> Path | None:
    """Record in ``folder`` (``uavplan.missions.formats.vehicles.update_vehicles``, one file per firmware) each vehicle whose
    result is verified: its UAV, sysid, compid, link, the target's reason, the item count and the digest of the items
    read back intact. A UAV whose upload failed, or whose vehicle was read back holding something else, is removed
    from the record (a ``verify-only`` check that could not read the vehicle leaves its entry); the other UAVs'
    entries are kept.

    ``missions``, ``targets`` and ``results`` are in the same order (as ``upload_missions`` has them). Returns the
    record's path (None when nothing was recorded).
    """
    from uavplan.missions.formats.vehicles import update_vehicles, vehicle_entry

    by_fw: dict[str, tuple[list[dict], list[int]]] = {}
    for m, t, r in zip(missions, targets, results):
        entries, drop = by_fw.setdefault(m.firmware, ([], []))
        if r.ok and r.report is not None and r.report.verified:
            entries.append(vehicle_entry(m.uav_id, t.sysid, t.vehicle.compid, t.url, t.reason, m.wire_items(), checked))
        elif checked == "upload" or isinstance(r.error, VerifyError):
            drop.append(m.uav_id)  # its vehicle may hold part of a mission, or holds another one
        # else: a check that wrote nothing and could not read the vehicle: its entry stays as it was
    path = None
    for fw, (entries, drop) in by_fw.items():
        path = update_vehicles(folder, fw, entries, drop) or path
    return path


# ----------------------------------------------------------------------------------------------
# which export a vehicle needs


def source_decides_firmware(source: str | Path) -> bool:
    """Whether an export source says its firmware itself: a folder with one firmware's manifest, a .plan,
    or a .waypoints named ``…-px4`` / ``…-ardupilot``."""
    from uavplan.missions.formats import firmware_from_name, manifest_name

    src = Path(source)
    if src.is_dir():
        both = all((src / manifest_name(fw)).is_file() for fw in ("px4", "ardupilot"))
        return not both or is_split_export(src)
    return not (src.is_file() and src.suffix.lower() in (".waypoints", ".txt") and firmware_from_name(src) is None)


def is_split_export(folder: str | Path) -> bool:
    """Whether an export folder's manifests say they are a split export (``fleet_firmwares``: each UAV in its own
    firmware, issue 27), read loosely: ``uavplan.missions.formats.export_manifests`` checks them."""
    import json

    from uavplan.missions.formats import manifest_name

    for fw in ("px4", "ardupilot"):
        try:
            data = json.loads((Path(folder) / manifest_name(fw)).read_text(encoding="utf-8-sig"))
        except (OSError, ValueError):
            continue
        if isinstance(data, dict) and data.get("fleet_firmwares"):
            return True
    return False


def firmware_for_source(
    source: str | Path, url: str, options: LinkOptions = LinkOptions(), names: OptionNames = NAMES
) -> str | None:
    """The firmware whose missions to take from ``source``: ``None`` when the source decides it itself,
    else the firmware of the first vehicle heard on ``url`` (its heartbeat's autopilot type).

    So ``uavplan plan -o out/ && uavplan upload out/ --connect …`` uploads the right export of a
    folder that holds both. Raises ``LinkError`` (no vehicle heard) or ``UavplanError`` (neither
    PX4 nor ArduPilot), each saying why the vehicle was asked and that ``names.firmware`` decides.
    """
    if source_decides_firmware(source):
        return None
    why = (
        "holds px4 and ardupilot missions"
        if Path(source).is_dir()
        else "does not say its firmware (no -px4 / -ardupilot in its name)"
    )
    link = connect(url, source_system=options.source_system, signing_key=options.signing_key)
    try:
        info = link.wait_heartbeat(timeout=options.heartbeat_s)
    except LinkError as exc:
        raise LinkError(f"{exc}; {source} {why}: the vehicle's heartbeat picks one, or choose it with {names.firmware}") from None
    finally:
        link.close()
    if info.firmware not in ("px4", "ardupilot"):
        raise UavplanError(
            f"{source}: {why} and the vehicle on {url} (sysid {info.sysid}) is neither; choose one with {names.firmware}"
        )
    return info.firmware
