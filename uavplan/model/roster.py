"""Several bases and UAVs that differ (issue 27): the ``[[bases]]`` and ``[[uavs]]`` tables, and the crew.

A scenario with ``[[bases]]`` or ``[[uavs]]`` flies a *roster*: each UAV has its own base, speed,
endurance, timing model, firmware, system id and cruise altitude, and its base its own swap time
(docs/MODEL.md §13). Everything here is pure: parsing turns tables into ``BaseSpec``/``UavSpec``
values, ``spread`` says how many UAVs each base gets for a fleet of N, ``crew`` builds the UAVs
that fly (ids, bases, landing slots).

A UAV's landing slot is its pad at its base: ``pads[slot]`` when the base lists pads, else slot
``slot`` of the default ring of ``layout`` pads round the base (one UAV alone: the base itself).
The slot and the ring size are the UAV's own, so a replan's survivors keep their pads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from collections.abc import Sequence
from typing import Any

import numpy as np

from uavplan.errors import ScenarioError

FIRMWARE_NAMES = ("ardupilot", "px4")


@dataclass(frozen=True)
class UavSpec:
    """One UAV of a roster. ``None`` values are the [fleet]'s (speed, endurance, timing, altitude) or, for the
    firmware and the system id, what ``export``/``upload`` are told (``--firmware``; the UAV id as sysid)."""

    id: int
    base: str  # its base's id
    speed_mps: float | None = None
    endurance_s: float | None = None
    firmware: str | None = None
    sysid: int | None = None
    timing: str | None = None
    altitude_m: float | None = None
    slot: int = 0  # its pad at the base: pads[slot], or slot of the default ring of ``layout`` pads
    layout: int = 1  # the ring's size at its base when the base gives no pads

    def record(self) -> dict[str, Any]:
        """What plan.json and the manifests record of the UAV (the values given, not the [fleet] defaults)."""
        out: dict[str, Any] = {"base": self.base}
        for k in ("speed_mps", "endurance_s", "firmware", "sysid", "timing", "altitude_m"):
            v = getattr(self, k)
            if v is not None:
                out[k] = v
        return out


_UAV_TYPES: dict[str, type] = {
    "id": int,
    "base": str,
    "speed_mps": float,
    "endurance_s": float,
    "firmware": str,
    "sysid": int,
    "timing": str,
    "altitude_m": float,
}


def _number(v: Any, kind: type, where: str, key: str) -> Any:
    if kind is float:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ScenarioError(f"{where}: {key} must be a finite number, got {v!r}")
        return float(v)
    if kind is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ScenarioError(f"{where}: {key} must be a whole number, got {v!r}")
        return v
    if not isinstance(v, str):
        raise ScenarioError(f"{where}: {key} must be a string, got {v!r}")
    return v


def uavs_from_tables(raw: Any, where: str, base_ids: Sequence[str], timing_kinds: Sequence[str]) -> tuple[UavSpec, ...]:
    """``[[uavs]]`` as written: ids distinct and positive, each base one of ``base_ids`` (the first when omitted),
    speeds, endurances and altitudes > 0, a known firmware and timing, system ids 1-255 and distinct."""
    if not isinstance(raw, list) or not raw or not all(isinstance(t, dict) for t in raw):
        raise ScenarioError(f"{where}: uavs must be [[uavs]] tables (one per UAV), got {raw!r}")
    out: list[UavSpec] = []
    seen: dict[int, int] = {}
    sysids: dict[int, int] = {}
    for k, t in enumerate(raw, start=1):
        w = f"{where}: [[uavs]] #{k}"
        unknown = sorted(set(t) - set(_UAV_TYPES))
        if unknown:
            raise ScenarioError(f"{w}: unknown key {unknown[0]!r} (known: {', '.join(_UAV_TYPES)})")
        if "id" not in t:
            raise ScenarioError(f"{w}: missing key 'id' (the UAV's number in the plan, 1, 2, …)")
        v = {key: _number(t[key], kind, w, key) for key, kind in _UAV_TYPES.items() if key in t}
        w = f"{where}: [[uavs]] #{k} (UAV {v['id']})"
        if v["id"] <= 0:
            raise ScenarioError(f"{w}: id must be a positive whole number, got {v['id']}")
        if v["id"] in seen:
            raise ScenarioError(f"{w}: duplicate UAV id {v['id']} (first at [[uavs]] #{seen[v['id']]})")
        seen[v["id"]] = k
        base = v.get("base", base_ids[0])
        if base not in base_ids:
            raise ScenarioError(f"{w}: base {base!r} is not a base of the scenario (bases: {', '.join(map(repr, base_ids))})")
        v["base"] = base
        for key in ("speed_mps", "endurance_s", "altitude_m"):
            if key in v and not v[key] > 0:
                raise ScenarioError(f"{w}: {key} must be > 0, got {v[key]:g}")
        if "firmware" in v and v["firmware"] not in FIRMWARE_NAMES:
            raise ScenarioError(f"{w}: firmware must be one of {', '.join(FIRMWARE_NAMES)}, got {v['firmware']!r}")
        if "timing" in v and v["timing"] not in timing_kinds:
            raise ScenarioError(f"{w}: timing must be one of {', '.join(map(repr, timing_kinds))}, got {v['timing']!r}")
        if "sysid" in v:
            if not 1 <= v["sysid"] <= 255:
                raise ScenarioError(f"{w}: sysid must be in 1..255 (a MAVLink system id), got {v['sysid']}")
            if v["sysid"] in sysids:
                raise ScenarioError(
                    f"{w}: sysid {v['sysid']} is also UAV {sysids[v['sysid']]}'s: two vehicles on one link need distinct "
                    f"system ids, or an upload could reach the wrong one"
                )
            sysids[v["sysid"]] = v["id"]
        out.append(UavSpec(**v))
    return tuple(out)


def base_uav_counts(specs: Sequence[UavSpec], base_ids: Sequence[str]) -> dict[str, int]:
    counts = {b: 0 for b in base_ids}
    for s in specs:
        counts[s.base] += 1
    return counts


def assign_slots(specs: Sequence[UavSpec], pads_of: dict[str, int | None], max_of: dict[str, int | None]) -> tuple[UavSpec, ...]:
    """Each UAV's landing slot at its base, in roster order: slot k for the base's (k+1)-th UAV; the ring is laid out
    for the base's max_uavs when given, else for the UAVs it has. ``pads_of``: each base's number of listed pads."""
    counts: dict[str, int] = {}
    total: dict[str, int] = {}
    for s in specs:
        total[s.base] = total.get(s.base, 0) + 1
    out = []
    for s in specs:
        k = counts.get(s.base, 0)
        counts[s.base] = k + 1
        n = pads_of.get(s.base)
        layout = n if n is not None else (max_of.get(s.base) or total[s.base])
        out.append(replace(s, slot=k, layout=int(layout)))
    return tuple(out)


def spread(demand: np.ndarray, N: int, caps: Sequence[int], where: str = "scenario") -> list[int]:
    """How many of N UAVs each base gets: in proportion to its ``demand`` (largest remainders), at least one at a
    base with any demand while N allows, never more than its cap. Deterministic (ties by base order)."""
    B = len(demand)
    caps = [int(c) for c in caps]
    if N > sum(caps):
        raise ScenarioError(f"{where}: {N} UAVs do not fit the bases' {sum(caps)} places (max_uavs, or [[uavs]] listed per base)")
    d = np.maximum(np.asarray(demand, dtype=float), 0.0)
    counts = [0] * B
    # one UAV first at every base with demand, the busiest first, while there are UAVs
    for b in sorted(range(B), key=lambda b: (-d[b], b)):
        if sum(counts) < N and d[b] > 0 and caps[b] > 0:
            counts[b] = 1
    total = float(d.sum())
    while sum(counts) < N:
        # the base whose demand per UAV would stay highest after one more
        best, key = -1, None
        for b in range(B):
            if counts[b] >= caps[b]:
                continue
            share = (d[b] / total if total > 0 else 1.0 / B) / (counts[b] + 1)
            k = (-share, b)
            if key is None or k < key:
                best, key = b, k
        counts[best] += 1
    return counts
