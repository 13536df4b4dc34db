"""The whole job for one vehicle, and for a fleet: parameters, upload, download, compare.

``upload_and_verify`` is the only call that reports a mission as on board: the protocol steps
(``mission_protocol``), the parameters (``params``) and the comparison (``verify``) are its
parts. There is no "uploaded but unverified" success.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field, replace
from typing import Sequence

from uavplan.errors import AirspaceError, UavplanError, UploadError, VerifyError
from uavplan.link._mav import f32
from uavplan.link.connection import Link, VehicleInfo, connect
from uavplan.link.fence import enable_params, fence_state, limit_warnings, stored_counts
from uavplan.link.mission_protocol import (
    FENCE,
    RALLY,
    Progress,
    UploadReport,
    download_mission,
    upload_mission,
)
from uavplan.link.options import DEFAULT_TIMEOUTS, LinkOptions, OptionNames, Timeouts
from uavplan.link.params import BITMASK_PARAMS, get_param, set_params
from uavplan.link.storage import storage_notes
from uavplan.link.target import TargetSpec, resolve_target, vehicle_label
from uavplan.link.verify import mission_differences, verify_mission
from uavplan.missions.fence import fence_items, rally_items
from uavplan.missions.gates import leg_crossings
from uavplan.missions.items import Mission, MissionItem, required_params
from uavplan.model.airspace import Airspace

NAMES = OptionNames()


def upload_and_verify(
    link: Link,
    mission: Mission | Sequence[MissionItem],
    target: TargetSpec = None,
    firmware: str | None = None,
    params: dict[str, float] | None = None,
    timeouts: Timeouts = DEFAULT_TIMEOUTS,
    progress: Progress | None = None,
    verify_only: bool = False,
    names: OptionNames = NAMES,
    airspace: Airspace | None = None,
    enable_fence: bool = False,
) -> UploadReport:
    """Set the mission's parameters (and ``params``), upload, download and compare.

    ``verify_only=True`` writes nothing: it reads the parameters the mission needs and the
    vehicle's mission back and raises ``VerifyError`` naming every parameter and item that is
    not what the mission says (an operator's "is the right mission still on board?").

    ``mission`` is a ``Mission`` (its ``wire_items()`` and ``params`` are used) or a wire list.
    Parameters set: ``uavplan.missions.items.required_params(mission)`` (an ArduPilot LAND → TAKEOFF
    swap needs MIS_OPTIONS bit 2 and DISARM_DELAY=0 even when no manifest says so), updated by
    ``mission.params``; on ArduPilot the bitmask MIS_OPTIONS is read first and the mission's
    bits ORed in (a vehicle holding 1 ends with 5), then ``params`` (explicit, set exactly).
    The firmware the vehicle's heartbeat reports must match the mission's. Returns a report with
    ``verified=True``, or raises: there is no "uploaded but unverified" success. ``names``
    says how messages name the ``firmware`` choice (the CLI: ``--firmware``).

    ``airspace`` (the scenario's ``Airspace``, issue 25): its fence and rally points
    (``uavplan.missions.fence``) go up first, as MISSION_TYPE_FENCE and MISSION_TYPE_RALLY, each
    replacing the vehicle's list whole (an airspace without zones clears the vehicle's fence, one
    without rally points its rally points), and each is read back and compared item by item as
    the firmware keeps it; then the mission. A mission with a leg into a keep-out zone or out of
    the keep-in area (``uavplan.missions.gates.leg_crossings``) is refused with ``AirspaceError``
    before anything is written. ``enable_fence`` then turns the fence on (``uavplan.link.fence``);
    the report says whether it is on as read from the vehicle's parameters. Without an airspace
    nothing of the fence or rally points is sent or cleared, as before issue 25; the report notes
    a fence or rally points the vehicle holds anyway (another job's).
    """
    t = timeouts
    start = time.monotonic()
    info = resolve_target(link, target, t.heartbeat_s)
    tgt = (info.sysid, info.compid)
    items, fw = _items_for(mission, firmware, info, names)
    who = vehicle_label(tgt)
    fence, rally = fence_items(airspace), rally_items(airspace)
    if enable_fence and not fence:
        raise UavplanError(f"{who}: {names.enable_fence}: the plan's scenario has no zones, so there is no fence to turn on")
    crossing = leg_crossings(mission if isinstance(mission, Mission) else Mission.from_wire(items, fw), airspace)
    want_params = _params_for(link, tgt, mission, items, fw, params, t)
    if verify_only:
        return _verify_on_board(link, items, tgt, fw, want_params, t, start, airspace, enable_fence, crossing)
    if crossing:
        raise AirspaceError(
            f"{who}: refused (nothing written): " + "; ".join(crossing) + ". The fence goes up with this mission and the "
            "vehicle would meet it in flight (PX4 holds inside the zone, ArduPilot takes its fence action); plan and "
            "export again (uavplan routes legs around the zones) or move the waypoints"
        )
    set_vals = set_params(link, want_params, tgt, fw, t) if want_params else {}
    if airspace is not None:
        for what, lst in (("fence", fence), ("rally point list", rally)):
            _upload_list(link, lst, tgt, fw, t, what)
    if enable_fence:
        set_vals.update(set_params(link, enable_params(link, tgt, fw, t), tgt, fw, t))
    # Read before the mission goes up: the mission's read-back is the last word of the job.
    extra = _fence_report(link, tgt, fw, t, airspace, fence, rally, items)
    try:
        rep = upload_mission(link, items, tgt, timeouts=t, progress=progress)
    except UploadError as exc:
        if fw == "ardupilot" and exc.partial:
            # AP_Mission writes items as they arrive and does not roll back on a NACK.
            raise type(exc)(f"{exc}; ArduPilot may now hold part of this mission: upload again or clear it") from None
        raise
    got = download_mission(link, tgt, timeouts=t)
    verify_mission(items, got, fw, who=who)
    return replace(
        rep,
        verified=True,
        seconds=time.monotonic() - start,
        firmware=fw,
        params=tuple(sorted(set_vals.items())),
        notes=storage_notes(items, fw) + storage_notes(fence, fw) + storage_notes(rally, fw),
        **extra,
    )


def _upload_list(link: Link, items: list[MissionItem], tgt: tuple[int, int], fw: str, t: Timeouts, what: str) -> None:
    """Upload the fence or the rally points (an empty list clears the vehicle's), read them back and compare."""
    mt = items[0].mission_type if items else (FENCE if what == "fence" else RALLY)
    try:
        upload_mission(link, items, tgt, mission_type=mt, timeouts=t)  # none: a count of 0 clears the list (recorded)
    except UploadError as exc:
        raise type(exc)(f"{exc} (uploading the {what}; the mission was not sent)", partial=exc.partial) from None
    got = download_mission(link, tgt, mission_type=mt, timeouts=t)
    if items:
        verify_mission(items, got, fw, who=vehicle_label(tgt))
    elif got:
        raise VerifyError(f"{vehicle_label(tgt)}: the {what} was cleared but the vehicle still holds {len(got)} item(s)")


def _fence_report(
    link: Link,
    tgt: tuple[int, int],
    fw: str,
    t: Timeouts,
    airspace: Airspace | None,
    fence: list[MissionItem],
    rally: list[MissionItem],
    items: list[MissionItem],
) -> dict:
    """The report's airspace fields: what was verified and the fence's state as read back (with a warning when an
    ArduPilot's home circle or ceiling, also on, cuts the mission); without an airspace, a warning on any fence or
    rally points the vehicle holds anyway (another job's), else nothing."""
    if airspace is None:
        nf, nr = stored_counts(link, tgt, t)
        held = [f"{n} fence item(s)" for n in (nf,) if n] + [f"{n} rally point(s)" for n in (nr,) if n]
        if not held:
            return {}
        return {
            "fence_warnings": (
                f"the vehicle holds {' and '.join(held)} that this plan did not send (its scenario has no zones or rally "
                f"points); left as they were: another job's fence may stop this mission, its rally points draw a return",
            ),
        }
    state = fence_state(link, tgt, fw, t) if fence else None
    return {
        "fence_items": len(fence),
        "rally_points": len(rally),
        "fence_on": None if state is None else state.on,
        "fence_text": "no fence (the scenario has no zones)" if state is None else state.text,
        "fence_warnings": () if state is None else limit_warnings(state, items, fw),
    }


def _items_for(
    mission: Mission | Sequence[MissionItem], firmware: str | None, info: VehicleInfo, names: OptionNames
) -> tuple[list[MissionItem], str]:
    """The wire items to send and the firmware they are for, checked against the vehicle's heartbeat."""
    who = vehicle_label((info.sysid, info.compid))
    want_fw: str | None
    if isinstance(mission, Mission):
        items, want_fw = mission.wire_items(), mission.firmware
    else:
        items, want_fw = list(mission), firmware
    if firmware is not None and want_fw is not None and firmware != want_fw:
        raise UavplanError(f"{who}: {names.firmware} {firmware} but the mission was built for {want_fw}")
    heard = info.firmware
    if want_fw is not None and heard is not None and heard != want_fw:
        raise UploadError(
            f"{who}: mission built for {want_fw} but the vehicle's heartbeat says {heard}; give {names.firmware} {heard} "
            f"(or export the mission for {heard})"
        )
    fw = want_fw or heard
    if fw is None:
        raise UavplanError(f"{who}: autopilot type {info.autopilot} is neither PX4 nor ArduPilot; give {names.firmware}")
    return items, fw


def _params_for(
    link: Link,
    tgt: tuple[int, int],
    mission: Mission | Sequence[MissionItem],
    items: list[MissionItem],
    fw: str,
    explicit: dict[str, float] | None,
    t: Timeouts,
) -> dict[str, float]:
    """The parameter values the vehicle must hold for this mission (see ``upload_and_verify``)."""
    if isinstance(mission, Mission):
        # What the items themselves need (a .waypoints file has no manifest to say it), then
        # what the file / manifest lists.
        want = dict(required_params(mission))
        want.update({k: float(v) for k, v in mission.params})
    else:
        # A bare wire list: its items still say what they need.
        want = dict(required_params(Mission.from_wire(items, fw)))
    if fw == "ardupilot":
        # Bitmasks: set the mission's bits without clearing the ones the vehicle already has.
        for name in BITMASK_PARAMS:
            if name in want:
                have, _ = get_param(link, name, tgt, fw, t)
                want[name] = float(int(have) | int(want[name]))
    if explicit:
        want.update(explicit)  # explicit values are set exactly as given
    return want


def _verify_on_board(
    link: Link,
    items: list[MissionItem],
    tgt: tuple[int, int],
    fw: str,
    want_params: dict[str, float],
    t: Timeouts,
    start: float,
    airspace: Airspace | None = None,
    enable_fence: bool = False,
    crossing: Sequence[str] = (),
) -> UploadReport:
    """Read the vehicle's parameters, mission (and with an airspace its fence and rally points) and compare them with
    what the plan needs."""
    problems: list[str] = []
    have_params: dict[str, float] = {}
    for name, want in sorted(want_params.items()):
        have, _ = get_param(link, name, tgt, fw, t)
        have_params[name] = have
        ok = (int(have) & int(want)) == int(want) if name in BITMASK_PARAMS else f32(have) == f32(want)
        if not ok:
            problems.append(f"parameter {name} is {have:g}, the mission needs {want:g}")
    fence, rally = fence_items(airspace), rally_items(airspace)
    if airspace is not None:
        for what, lst, mt in (("fence", fence, FENCE), ("rally points", rally, RALLY)):
            held = download_mission(link, tgt, mission_type=mt, timeouts=t)
            if lst:
                problems += mission_differences(lst, held, fw)
            elif held:
                problems.append(f"the plan has no {what} but the vehicle holds {len(held)} item(s)")
    problems += [f"{c} (the uploaded fence would stop it)" for c in crossing]
    extra = _fence_report(link, tgt, fw, t, airspace, fence, rally, items)
    if enable_fence and extra.get("fence_on") is False:
        problems.append(f"the fence is {extra['fence_text']}")
    got = download_mission(link, tgt, timeouts=t)  # last: the mission's read-back ends the job
    problems += mission_differences(items, got, fw)
    if problems:
        raise VerifyError(f"{vehicle_label(tgt)}: the vehicle does not hold this mission: " + " | ".join(problems))
    return UploadReport(
        sysid=tgt[0],
        compid=tgt[1],
        items=len(items),
        attempts=0,
        resends=0,
        verified=True,
        seconds=time.monotonic() - start,
        firmware=fw,
        params=tuple(sorted(have_params.items())),
        notes=storage_notes(items, fw),
        **extra,
    )


@dataclass(frozen=True)
class Downloaded:
    """A vehicle's mission as read back: the vehicle, its firmware, the wire items and the ``Mission`` they make."""

    vehicle: VehicleInfo
    firmware: str
    items: list[MissionItem]
    mission: Mission


def download_vehicle_mission(
    url: str,
    sysid: int | None = None,
    firmware: str | None = None,
    uav_id: int | None = None,
    options: LinkOptions = LinkOptions(),
    timeouts: Timeouts = DEFAULT_TIMEOUTS,
    names: OptionNames = NAMES,
) -> Downloaded:
    """Connect to ``url``, read the mission of vehicle ``sysid`` (None: the first autopilot heard) and close the link.

    The firmware is the heartbeat's; ``firmware`` is used when the heartbeat does not say and
    must agree when it does. ``uav_id`` is recorded in the ``Mission`` (default: the sysid).
    """
    with connect(url, source_system=options.source_system, signing_key=options.signing_key) as link:
        info = link.wait_heartbeat(sysid=sysid, timeout=options.heartbeat_s)
        fw = info.firmware or firmware
        if firmware and info.firmware and firmware != info.firmware:
            raise UavplanError(f"{names.firmware} {firmware}, but vehicle sysid {info.sysid} reports {info.firmware}")
        if fw is None:
            raise UavplanError(
                f"vehicle sysid {info.sysid}: autopilot type {info.autopilot} is neither PX4 nor ArduPilot; give {names.firmware}"
            )
        items = download_mission(link, (info.sysid, info.compid), timeouts=timeouts)
    mission = Mission.from_wire(items, fw, uav_id=uav_id if uav_id is not None else info.sysid)
    return Downloaded(info, fw, items, mission)


# ----------------------------------------------------------------------------------------------
# a fleet at once


@dataclass
class FleetJob:
    """One vehicle's part of a fleet upload."""

    uav_id: int
    link: Link
    mission: Mission | Sequence[MissionItem]
    target: TargetSpec = None
    firmware: str | None = None
    params: dict[str, float] = field(default_factory=dict)
    verify_only: bool = False
    airspace: Airspace | None = None  # the scenario's: its fence and rally points go up with the mission
    enable_fence: bool = False


@dataclass(frozen=True)
class FleetResult:
    """Outcome for one vehicle: ``report`` when verified, else ``error`` (the exception); ``url`` its link."""

    uav_id: int
    sysid: int | None
    items: int
    ok: bool
    seconds: float
    report: UploadReport | None = None
    error: BaseException | None = None
    url: str | None = None

    @property
    def message(self) -> str:
        return "verified" if self.ok else str(self.error)


def upload_fleet(
    jobs: Sequence[FleetJob], timeouts: Timeouts = DEFAULT_TIMEOUTS, names: OptionNames = NAMES
) -> list[FleetResult]:
    """``upload_and_verify`` for every job at once, one thread per vehicle; never raises for one vehicle.

    Returns exactly one result per job, in job order; a job that raised is a failed result.
    """
    results: list[FleetResult | None] = [None] * len(jobs)

    def run(i: int, job: FleetJob) -> None:
        # Everything in the try: a vehicle whose job raises is reported failed, never dropped.
        start = time.monotonic()
        n = 0
        sysid = None
        url = job.link.url
        try:
            sysid = job.target if isinstance(job.target, int) else (job.target[0] if job.target else None)
            n = len(job.mission.wire_items()) if isinstance(job.mission, Mission) else len(job.mission)
            rep = upload_and_verify(
                job.link,
                job.mission,
                job.target,
                job.firmware,
                job.params,
                timeouts,
                verify_only=job.verify_only,
                names=names,
                airspace=job.airspace,
                enable_fence=job.enable_fence,
            )
            results[i] = FleetResult(job.uav_id, rep.sysid, n, True, time.monotonic() - start, report=rep, url=url)
        except BaseException as exc:  # noqa: BLE001 - reported per vehicle; bugs keep their type
            results[i] = FleetResult(job.uav_id, sysid, n, False, time.monotonic() - start, error=exc, url=url)

    threads = [threading.Thread(target=run, args=(i, j), name=f"upload uav{j.uav_id}", daemon=True) for i, j in enumerate(jobs)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    out: list[FleetResult] = []
    for job, r in zip(jobs, results):
        if r is None:  # cannot happen unless the thread itself failed to run: still never hide the vehicle
            r = FleetResult(
                job.uav_id, None, 0, False, 0.0, error=UavplanError(f"UAV {job.uav_id}: the upload thread ended without a result")
            )
        out.append(r)
    return out
