"""uavplan: balanced multi-UAV persistent-monitoring mission planning.

The public API, re-exported here (modules load on first use, so ``import uavplan`` stays cheap):

* scenarios: ``load_scenario``, ``scenario_from_dict``, ``Scenario``, ``Base``, ``Node``,
  ``Fleet``, ``PlannerParams``
* the model (docs/MODEL.md §2–5): ``RouteProblem``, ``evaluate_path``, ``evaluate_population``,
  ``check_path``, ``PathEval``
* planners: ``solve`` (one UAV; ``algorithm=`` any of ``ALGORITHMS``, ACIGA by default),
  ``Solution``, ``solve_ga``, ``solve_oaco``, ``solve_exact``; ``balance`` (improved K-means
  fleet allocation), ``min_fleet``, ``replan``
* plans: ``Plan``, ``UavRoute``, ``build_plan``, ``save_plan``, ``load_plan``
* missions and files: ``Mission``, ``MissionItem``, ``build_mission``, ``build_missions``,
  ``export_plan``
* the commands' workflows (``uavplan.workflow``): ``plan_scenario``, ``replan_plan``,
  ``export_plan_file``; how their messages name choices: ``OptionNames``
* operators: ``monte_carlo``, ``slack`` (and ``uavplan.simulate.simulate``: the name
  ``uavplan.simulate`` is the module)
* timing models: ``PaperTiming``, ``CopterTiming``
* the MAVLink link lives in ``uavplan.link`` (``connect``, ``upload_and_verify``, …) and the
  mock autopilot in ``uavplan.link.mock``.
* errors: ``UavplanError`` and its children (all defined in ``uavplan.errors``).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

# Explicit re-exports (``X as X``): IDEs, mypy and ruff follow them.
from uavplan.errors import (
    CalibrationError as CalibrationError,
    InfeasibleError as InfeasibleError,
    LinkError as LinkError,
    MissionError as MissionError,
    PlanError as PlanError,
    RouteError as RouteError,
    ScenarioError as ScenarioError,
    SimulationError as SimulationError,
    UavplanError as UavplanError,
    UploadError as UploadError,
    VerifyError as VerifyError,
)

# The one place the version is written: pyproject.toml reads it ([tool.setuptools.dynamic]).
__version__ = "0.1.0"

if TYPE_CHECKING:  # what the lazy names below resolve to, spelled out for IDEs and mypy
    from uavplan.scenario import (
        load_scenario as load_scenario,
        scenario_from_dict as scenario_from_dict,
        Scenario as Scenario,
        Base as Base,
        Node as Node,
        Fleet as Fleet,
        PlannerParams as PlannerParams,
    )
    from uavplan.evaluate import (
        RouteProblem as RouteProblem,
        evaluate_path as evaluate_path,
        evaluate_population as evaluate_population,
        check_path as check_path,
        PathEval as PathEval,
    )
    from uavplan.solvers import (
        solve as solve,
        ALGORITHMS as ALGORITHMS,
    )
    from uavplan.aciga import (
        Solution as Solution,
    )
    from uavplan.baselines import (
        solve_ga as solve_ga,
        solve_oaco as solve_oaco,
        solve_exact as solve_exact,
    )
    from uavplan.allocate import (
        balance as balance,
        min_fleet as min_fleet,
        replan as replan,
    )
    from uavplan.plan import (
        Plan as Plan,
        UavRoute as UavRoute,
        build_plan as build_plan,
        save_plan as save_plan,
        load_plan as load_plan,
    )
    from uavplan.mission import (
        Mission as Mission,
        MissionItem as MissionItem,
        build_mission as build_mission,
        build_missions as build_missions,
    )
    from uavplan.formats import (
        export_plan as export_plan,
    )
    from uavplan.workflow import (
        plan_scenario as plan_scenario,
        replan_plan as replan_plan,
        export_plan_file as export_plan_file,
    )
    from uavplan.options import (
        OptionNames as OptionNames,
    )
    from uavplan.simulate import (
        monte_carlo as monte_carlo,
        slack as slack,
    )
    from uavplan.timing import (
        PaperTiming as PaperTiming,
        CopterTiming as CopterTiming,
    )

# Loaded on first use (``import uavplan`` stays cheap); tests/test_api_surface.py holds this
# table equal to the TYPE_CHECKING imports above.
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
    "solve": "uavplan.solvers",
    "ALGORITHMS": "uavplan.solvers",
    "Solution": "uavplan.aciga",
    "solve_ga": "uavplan.baselines",
    "solve_oaco": "uavplan.baselines",
    "solve_exact": "uavplan.baselines",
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
    "plan_scenario": "uavplan.workflow",
    "replan_plan": "uavplan.workflow",
    "export_plan_file": "uavplan.workflow",
    "OptionNames": "uavplan.options",
    "monte_carlo": "uavplan.simulate",
    "slack": "uavplan.simulate",
    "PaperTiming": "uavplan.timing",
    "CopterTiming": "uavplan.timing",
}

__all__ = [
    "ALGORITHMS",
    "Base",
    "CalibrationError",
    "CopterTiming",
    "Fleet",
    "InfeasibleError",
    "LinkError",
    "Mission",
    "MissionError",
    "MissionItem",
    "Node",
    "OptionNames",
    "PaperTiming",
    "PathEval",
    "Plan",
    "PlanError",
    "PlannerParams",
    "RouteError",
    "RouteProblem",
    "Scenario",
    "ScenarioError",
    "SimulationError",
    "Solution",
    "UavRoute",
    "UavplanError",
    "UploadError",
    "VerifyError",
    "__version__",
    "balance",
    "build_mission",
    "build_missions",
    "build_plan",
    "check_path",
    "evaluate_path",
    "evaluate_population",
    "export_plan",
    "export_plan_file",
    "load_plan",
    "load_scenario",
    "min_fleet",
    "monte_carlo",
    "plan_scenario",
    "replan",
    "replan_plan",
    "save_plan",
    "scenario_from_dict",
    "slack",
    "solve",
    "solve_exact",
    "solve_ga",
    "solve_oaco",
]


def __getattr__(name: str) -> Any:
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'uavplan' has no attribute {name!r}")
    value = getattr(import_module(mod), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
