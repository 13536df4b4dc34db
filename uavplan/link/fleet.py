"""Which vehicle gets which UAV's mission: heartbeat discovery and the UAV → sysid mapping.

The rule, settled before anything is written to any vehicle:

- ``sysid_map`` (``--sysid-map 2=12``) decides where it names a UAV;
- otherwise UAV n goes to sysid n, whatever subset of UAVs is uploaded;
- except on a link that carries exactly one UAV's mission and exactly one vehicle: that
  vehicle is the target whatever its sysid (a radio to one aircraft).

A target that was not heard, or a link of its own with several vehicles and none of them sysid n,
is refused with the sysids that were heard, so the operator can fix the mapping.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Mapping, Sequence

from uavplan.errors import LinkError, UavplanError
from uavplan.link.connection import Link, VehicleInfo

# Autopilots send HEARTBEAT at 1 Hz: after the first one, listen this long for the others.
SETTLE_S = 1.2


@dataclass(frozen=True)
class Target:
    """Where one UAV's mission goes, and why."""

    uav_id: int
    url: str
    vehicle: VehicleInfo
    reason: str  # "--sysid-map", "UAV n = sysid n", "the only vehicle on its link"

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


def assign_targets(
    uav_urls: Sequence[tuple[int, str]],
    links: Mapping[str, Link],
    sysid_map: Mapping[int, int] | None = None,
    timeout_s: float = 10.0,
    settle_s: float = SETTLE_S,
) -> list[Target]:
    """The vehicle of each (uav_id, url), by the rule in this module's docstring.

    Raises ``LinkError`` when a link hears no vehicle or the UAV's sysid is not among those
    heard, ``UavplanError`` when two UAVs would go to one vehicle or the target is ambiguous.
    """
    sysid_map = dict(sysid_map or {})
    per_url: dict[str, int] = {}
    for _, url in uav_urls:
        per_url[url] = per_url.get(url, 0) + 1
    mapped: dict[tuple[str, int], int] = {}
    for uav, url in uav_urls:  # a mapping that sends two UAVs to one vehicle is refused before any wait
        if uav in sysid_map:
            other = mapped.setdefault((url, sysid_map[uav]), uav)
            if other != uav:
                raise UavplanError(f"UAV {other} and UAV {uav} would both go to sysid {sysid_map[uav]} on {url}; fix --sysid-map")
    # Only a link of its own with an unmapped UAV needs to hear *every* vehicle on it (is there
    # exactly one?); elsewhere the wanted sysids are known and waited for by name. All at once.
    wanted: dict[str, set[int]] = {}
    settle: dict[str, bool] = {}
    for uav, url in uav_urls:
        if uav in sysid_map:
            wanted.setdefault(url, set()).add(sysid_map[uav])
        elif per_url[url] == 1:
            settle[url] = True
        else:
            wanted.setdefault(url, set()).add(uav)

    def listen(url: str) -> list[VehicleInfo]:
        if settle.get(url):
            return heard_vehicles(links[url], timeout_s, settle_s)
        for sid in sorted(wanted.get(url, ())):
            try:
                links[url].wait_heartbeat(sysid=sid, timeout=timeout_s)
            except LinkError:
                pass  # reported below with what was heard
        return heard_vehicles(links[url], timeout_s, 0.0)

    urls = list(dict.fromkeys(u for _, u in uav_urls))
    with ThreadPoolExecutor(max_workers=max(1, len(urls))) as pool:
        heard = dict(zip(urls, pool.map(listen, urls)))
    out: list[Target] = []
    taken: dict[tuple[str, int], int] = {}
    for uav, url in uav_urls:
        vs = heard[url]
        by_id = {v.sysid: v for v in vs}
        if uav in sysid_map:
            want, reason = sysid_map[uav], "--sysid-map"
        elif per_url[url] == 1 and len(vs) == 1:
            want, reason = vs[0].sysid, "the only vehicle on its link"
        else:
            want, reason = uav, f"UAV {uav} = sysid {uav}"
        if want not in by_id:
            if per_url[url] == 1 and len(vs) > 1 and uav not in sysid_map:
                raise UavplanError(
                    f"UAV {uav}: {len(vs)} vehicles on {url} (sysids heard: {_heard_text(vs)}) and none is sysid {uav}; "
                    f"say which one with --sysid-map {uav}=SYSID"
                )
            raise LinkError(
                f"UAV {uav}: no vehicle with sysid {want} ({reason}) on {url}; sysids heard there: {_heard_text(vs)}; "
                f"fix --sysid-map (e.g. --sysid-map {uav}={vs[0].sysid if vs else 'N'}) or check the vehicle's SYSID"
            )
        other = taken.setdefault((url, want), uav)
        if other != uav:
            raise UavplanError(f"UAV {other} and UAV {uav} would both go to sysid {want} on {url}; fix --sysid-map")
        out.append(Target(uav, url, by_id[want], reason))
    return out
