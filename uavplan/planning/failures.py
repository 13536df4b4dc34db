"""A plan's failures in words: which UAV misses which period, or the endurance, and by how much.

A failure is a ``uavplan.planning.plan.Failure`` or its dict in plan.json or an export manifest
(the same keys); each function takes either. Pure.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence


def _get(f: Any, key: str) -> Any:
    return f.get(key) if isinstance(f, Mapping) else getattr(f, key)


def failure_text(f: Any) -> str:
    """One failure (a ``plan.Failure`` or its plan.json/manifest dict) in words: the period or the endurance."""
    uav, node = _get(f, "uav"), _get(f, "node")
    req, act = float(_get(f, "required_s")), float(_get(f, "actual_s"))
    if node is None:
        return f"UAV {uav}: flight time {act:.1f} s exceeds the battery endurance {req:.1f} s (over by {act - req:.1f} s)"
    margin = _get(f, "min_slack_s") if isinstance(f, Mapping) else getattr(f, "min_slack_s", 0.0)
    margin = float(margin or 0.0)
    if margin > 0:
        period = req + margin
        return (
            f"UAV {uav}: site {node}: longest revisit {act:.1f} s leaves {period - act:.1f} s of its {period:.1f} s period, "
            f"less than min_slack_s {margin:g} s"
        )
    return f"UAV {uav}: site {node}: longest revisit {act:.1f} s > period {req:.1f} s (over by {act - req:.1f} s)"


def failure_summary(failures: Sequence[Any], limit: int = 3) -> str:
    """The first ``limit`` failures, ``; ``-joined, with a count of the rest."""
    parts = [failure_text(f) for f in failures[:limit]]
    if len(failures) > limit:
        parts.append(f"and {len(failures) - limit} more")
    return "; ".join(parts)


def failure_kinds(failures: Sequence[Any]) -> str:
    """'misses periods', 'exceeds endurance' or both, for a headline."""
    kinds = []

    def margin(f) -> float:
        return float((f.get("min_slack_s") if isinstance(f, Mapping) else getattr(f, "min_slack_s", 0.0)) or 0.0)

    nodes = [f for f in failures if _get(f, "node") is not None]
    if any(float(_get(f, "actual_s")) > float(_get(f, "required_s")) + margin(f) + 1e-9 for f in nodes):
        kinds.append("misses periods")
    if any(float(_get(f, "actual_s")) <= float(_get(f, "required_s")) + margin(f) + 1e-9 for f in nodes):
        kinds.append("leaves less than min_slack_s at some sites")
    if any(_get(f, "node") is None for f in failures):
        kinds.append("exceeds the battery endurance")
    return " and ".join(kinds) or "is infeasible"


__all__ = ["failure_kinds", "failure_summary", "failure_text"]
