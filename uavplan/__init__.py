"""uavplan: balanced multi-UAV persistent-monitoring mission planning.

The public API, re-exported here (modules load on first use, so ``import uavplan`` stays cheap):

* scenarios: ``load_scenario``, ``scenario_from_dict``, ``Scenario``, ``Base``, ``Node``,
  ``Fleet``, ``PlannerParams``
* the model (docs/MODEL.md §2–5): ``RouteProblem``, ``evaluate_path``, ``evaluate_population``,
  ``check_path``, ``PathEval``
* planners: ``solve`` (ACIGA, one UAV), ``Solution``, ``solve_ga``, ``solve_oaco``,
  ``solve_exact``, ``solve_with`` (any of them by name); ``balance`` (improved K-means fleet allocation), ``min_fleet``, ``replan``
* plans: ``Plan``, ``UavRoute``, ``build_plan``, ``save_plan``, ``load_plan``
* missions and files: ``Mission``, ``MissionItem``, ``build_mission``, ``build_missions``,
  ``export_plan``
* operators: ``monte_carlo``, ``slack`` (and ``uavplan.simulate.simulate``: the name
  ``uavplan.simulate`` is the module)
* timing models: ``PaperTiming``, ``CopterTiming``
* the MAVLink link lives in ``uavplan.link`` (``connect``, ``upload_and_verify``, …) and the
  mock autopilot in ``uavplan.link.mock``.
* errors: ``UavplanError`` and its children.
"""

from __future__ import annotations

from importlib import import_module

# Explicit re-exports (``X as X``): IDEs, mypy and ruff follow them.
from uavplan.errors import (
    InfeasibleError as InfeasibleError,
    LinkError as LinkError,
    MissionError as MissionError,
    PlanError as PlanError,
    RouteError as RouteError,
    ScenarioError as ScenarioError,
    UavplanError as UavplanError,
    UploadError as UploadError,
    VerifyError as VerifyError,
)

# The one place the version is written: pyproject.toml reads it ([tool.setuptools.dynamic]).
__version__ = "0.1.0"

_LAZY = {
    "load_scenario": "uavplan.scenario",
    "scenario_from_dict": "uavplan.scenario",
    "Scenario": "uavplan.scenario",
    "Base": "uavplan.scenario",
    "Node": "uavplan.scenario",
    "Fleet": "uavplan.scenario",
    "PlannerParams": "uavplan.scenario",
    "RouteProblem": "uavplan.evaluate",
    "evaluate_path": "uavplan.evaluate",
    "evaluate_population": "uavplan.evaluate",
    "check_path": "uavplan.evaluate",
    "PathEval": "uavplan.evaluate",
    "solve": "uavplan.aciga",
    "Solution": "uavplan.aciga",
    "solve_ga": "uavplan.baselines",
    "solve_oaco": "uavplan.baselines",
    "solve_exact": "uavplan.baselines",
    "solve_with": "uavplan.baselines",
    "balance": "uavplan.allocate",
    "min_fleet": "uavplan.allocate",
    "replan": "uavplan.allocate",
    "Plan": "uavplan.plan",
    "UavRoute": "uavplan.plan",
    "build_plan": "uavplan.plan",
    "save_plan": "uavplan.plan",
    "load_plan": "uavplan.plan",
    "Mission": "uavplan.mission",
    "MissionItem": "uavplan.mission",
    "build_mission": "uavplan.mission",
    "build_missions": "uavplan.mission",
    "export_plan": "uavplan.formats",
    "monte_carlo": "uavplan.simulate",
    "slack": "uavplan.simulate",
    "PaperTiming": "uavplan.timing",
    "CopterTiming": "uavplan.timing",
}

__all__ = sorted(
    [
        *_LAZY,
        "UavplanError",
        "ScenarioError",
        "RouteError",
        "PlanError",
        "InfeasibleError",
        "MissionError",
        "LinkError",
        "UploadError",
        "VerifyError",
        "__version__",
    ]
)


def __getattr__(name: str):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'uavplan' has no attribute {name!r}")
    value = getattr(import_module(mod), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
