"""How the library's messages name the choices a caller can change: ``OptionNames``.

A message that says what to change names the library's own parameter (``firmware px4``,
``give base``, ``allow_infeasible=True``). A front end passes its own words instead: the CLI
passes its flags (``uavplan.cli``: ``--firmware``, ``--scenario``, ``--allow-infeasible``), so
the same message tells an operator which flag to give. Every function whose messages name such
a choice takes ``names: OptionNames = NAMES``.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class OptionNames:
    """The words messages use for each choice; the defaults are the library's parameter names.

    ``firmware``: the mission's firmware (``load_export``, ``upload_missions``, …).
    ``sysid_map``: the UAV -> MAVLink system id mapping of a fleet upload.
    ``swap_delay``: the swap-delay spec of ``simulate``/``monte_carlo`` (``parse_delay_spec``).
    ``min_slack_s``: the planner's swap-delay margin ([planner] min_slack_s).
    ``allow_infeasible``: what lets the missions of an infeasible plan be exported or uploaded.
    ``smallest_fleet``: how to ask for the smallest feasible fleet (``uavplan.planning.allocate.min_fleet``).
    ``steps``: the steps per energy cycle of ``replan`` and ``plan_scenario``.
    ``steps_mode``: each UAV's own steps per cycle, or the paper's fixed K ([fleet] steps_mode).
    ``steps_search``: how to ask for the fewest steps that meet every period (``uavplan.planning.allocate.least_steps``).
    ``base``: where calibration takes the base from when the log does not say.
    ``lost``: the lost UAVs of ``replan_plan``.
    ``planner``: where changes to a scenario's [planner] came from (``uavplan.ops.workflow``).

    The live watch's values (``uavplan.ops.live.run_watch`` and its ``WatchOptions``): ``connect``
    (the vehicles' links), ``heartbeat_s``, ``source_system``, ``speed``, ``seconds``,
    ``lost_after_s``, ``replan_after_s``, ``telemetry_hz``, ``log`` (the event log's path), ``yes``
    (upload a replan without asking) and ``replan_on_loss``. ``enable_fence``: what turns the uploaded
    geofence on (``upload_missions``).
    """

    firmware: str = "firmware"
    sysid_map: str = "sysid_map"
    swap_delay: str = "swap_delay"
    min_slack_s: str = "PlannerParams.min_slack_s"
    allow_infeasible: str = "allow_infeasible=True"
    smallest_fleet: str = "min_fleet"
    steps: str = "steps"
    steps_search: str = "uavplan.planning.allocate.least_steps"
    steps_mode: str = "steps_mode"
    base: str = "base"
    lost: str = "lost"
    planner: str = "planner overrides"
    connect: str = "urls"
    heartbeat_s: str = "heartbeat_s"
    source_system: str = "source_system"
    speed: str = "speed"
    seconds: str = "seconds"
    lost_after_s: str = "lost_after_s"
    replan_after_s: str = "replan_after_s"
    telemetry_hz: str = "telemetry_hz"
    log: str = "log_path"
    yes: str = "yes"
    replan_on_loss: str = "replan_on_loss"
    enable_fence: str = "enable_fence=True"


NAMES = OptionNames()  # the library's own words

__all__ = ["NAMES", "OptionNames"]
