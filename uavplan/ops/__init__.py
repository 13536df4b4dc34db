"""Live operations: every site's revisit clock from the fleet's own telemetry, alarms, replanning.

- ``uavplan.ops.watch``: the pure state machine (``Watch``) fed with MAVLink messages and a clock,
  and ``WatchPlan``, what it needs to know about a plan (which mission item visits which site);
- ``uavplan.ops.live``: the loop that reads links, feeds the watch, writes the event log and
  replans when a vehicle is lost;
- ``uavplan.ops.flown``: the flown-vs-planned revisit table from an event log.

See docs/WATCH.md.
"""

from uavplan.ops.watch import SiteInfo, VehiclePlan, Watch, WatchConfig, WatchPlan, load_watch_plan, watch_plan

__all__ = ["SiteInfo", "VehiclePlan", "Watch", "WatchConfig", "WatchPlan", "load_watch_plan", "watch_plan"]
