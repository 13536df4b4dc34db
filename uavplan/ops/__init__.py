"""Operations: what an operator does with a plan, one library call each, and the fleet in the air.

- ``uavplan.ops.workflow``: what ``uavplan plan``, ``replan`` and ``export`` do (``plan_scenario``,
  ``replan_plan``, ``export_plan_file``), printing nothing;
- ``uavplan.ops.watch``: the pure state machine (``Watch``) fed with MAVLink messages and a clock,
  and ``WatchPlan``, what it needs to know about a plan (which mission item visits which site);
- ``uavplan.ops.live``: the loop that reads links, feeds the watch, writes the event log and
  replans when a vehicle is lost;
- ``uavplan.ops.flown``: the flown-vs-planned revisit table from an event log;
- ``uavplan.ops.calibrate``: the copter timing model fitted to a flown mission's .tlog;
- ``uavplan.ops.demo``: ``uavplan demo``'s stages.

The top of the library: it may import every layer below (docs/ARCHITECTURE.md). See docs/WATCH.md
for the watch. The watch's names below load on first use, so importing ``uavplan.ops.workflow``
does not load the MAVLink link.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from uavplan.ops.watch import (
        SiteInfo as SiteInfo,
        VehiclePlan as VehiclePlan,
        Watch as Watch,
        WatchConfig as WatchConfig,
        WatchPlan as WatchPlan,
        load_watch_plan as load_watch_plan,
        watch_plan as watch_plan,
    )

__all__ = ["SiteInfo", "VehiclePlan", "Watch", "WatchConfig", "WatchPlan", "load_watch_plan", "watch_plan"]


def __getattr__(name: str) -> Any:
    if name not in __all__:
        raise AttributeError(f"module 'uavplan.ops' has no attribute {name!r}")
    value = getattr(import_module("uavplan.ops.watch"), name)
    globals()[name] = value
    return value
