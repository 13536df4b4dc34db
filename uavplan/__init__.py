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
* the commands' workflows (``uavplan.ops.workflow``): ``plan_scenario``, ``replan_plan``,
  ``export_plan_file``; how their messages name choices: ``OptionNames``
* operators: ``monte_carlo``, ``slack`` (and ``uavplan.analysis.simulate.simulate``)
* timing models: ``PaperTiming``, ``CopterTiming``
* the MAVLink link lives in ``uavplan.link`` (``connect``, ``upload_and_verify``, …) and the
  mock autopilot in ``uavplan.link.mock``.
* errors: ``UavplanError`` and its children (all defined in ``uavplan.errors``).

The modules live in subpackages by layer (docs/ARCHITECTURE.md): ``uavplan.model``,
``uavplan.planning``, ``uavplan.analysis``, ``uavplan.missions``, ``uavplan.link``, ``uavplan.ops``
and ``uavplan.cli``. The flat paths of before (``uavplan.aciga``, ``uavplan.formats``, …) still
import, as deprecated aliases (``uavplan._moved``).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

# Explicit re-exports (``X as X``): IDEs, mypy and ruff follow them.
from uavplan.errors import (
    CalibrationError as CalibrationError,
    AirspaceError as AirspaceError,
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

from uavplan import _moved

_moved.install()  # the old module paths (uavplan.aciga, …) as deprecated aliases: uavplan/_moved.py

# The one place the version is written: pyproject.toml reads it ([tool.setuptools.dynamic]).
__version__ = "0.1.0"

if TYPE_CHECKING:  # what the lazy names below resolve to, spelled out for IDEs and mypy
    from uavplan.model.scenario import (
        load_scenario as load_scenario,
        scenario_from_dict as scenario_from_dict,
        Scenario as Scenario,
        Base as Base,
        Node as Node,
        Fleet as Fleet,
        PlannerParams as PlannerParams,
    )
    from uavplan.model.evaluate import (
        RouteProblem as RouteProblem,
        evaluate_path as evaluate_path,
        evaluate_population as evaluate_population,
        check_path as check_path,
        PathEval as PathEval,
    )
    from uavplan.planning.solvers import (
        solve as solve,
        ALGORITHMS as ALGORITHMS,
    )
    from uavplan.planning.aciga import (
        Solution as Solution,
    )
    from uavplan.planning.baselines import (
        solve_ga as solve_ga,
        solve_oaco as solve_oaco,
        solve_exact as solve_exact,
    )
    from uavplan.planning.allocate import (
        balance as balance,
        min_fleet as min_fleet,
        replan as replan,
    )
    from uavplan.planning.plan import (
        Plan as Plan,
        UavRoute as UavRoute,
        build_plan as build_plan,
        save_plan as save_plan,
        load_plan as load_plan,
    )
    from uavplan.missions.items import (
        Mission as Mission,
        MissionItem as MissionItem,
        build_mission as build_mission,
        build_missions as build_missions,
    )
    from uavplan.missions.formats import (
        export_plan as export_plan,
    )
    from uavplan.ops.workflow import (
        plan_scenario as plan_scenario,
        replan_plan as replan_plan,
        export_plan_file as export_plan_file,
    )
    from uavplan.options import (
        OptionNames as OptionNames,
    )
    from uavplan.analysis.simulate import (
        monte_carlo as monte_carlo,
        slack as slack,
    )
    from uavplan.model.timing import (
        PaperTiming as PaperTiming,
        CopterTiming as CopterTiming,
    )

# Loaded on first use (``import uavplan`` stays cheap); tests/test_api_surface.py holds this
# table equal to the TYPE_CHECKING imports above.
_LAZY = {
    "load_scenario": "uavplan.model.scenario",
    "scenario_from_dict": "uavplan.model.scenario",
    "Scenario": "uavplan.model.scenario",
    "Base": "uavplan.model.scenario",
    "Node": "uavplan.model.scenario",
    "Fleet": "uavplan.model.scenario",
    "PlannerParams": "uavplan.model.scenario",
    "RouteProblem": "uavplan.model.evaluate",
    "evaluate_path": "uavplan.model.evaluate",
    "evaluate_population": "uavplan.model.evaluate",
    "check_path": "uavplan.model.evaluate",
    "PathEval": "uavplan.model.evaluate",
    "solve": "uavplan.planning.solvers",
    "ALGORITHMS": "uavplan.planning.solvers",
    "Solution": "uavplan.planning.aciga",
    "solve_ga": "uavplan.planning.baselines",
    "solve_oaco": "uavplan.planning.baselines",
    "solve_exact": "uavplan.planning.baselines",
    "balance": "uavplan.planning.allocate",
    "min_fleet": "uavplan.planning.allocate",
    "replan": "uavplan.planning.allocate",
    "Plan": "uavplan.planning.plan",
    "UavRoute": "uavplan.planning.plan",
    "build_plan": "uavplan.planning.plan",
    "save_plan": "uavplan.planning.plan",
    "load_plan": "uavplan.planning.plan",
    "Mission": "uavplan.missions.items",
    "MissionItem": "uavplan.missions.items",
    "build_mission": "uavplan.missions.items",
    "build_missions": "uavplan.missions.items",
    "export_plan": "uavplan.missions.formats",
    "plan_scenario": "uavplan.ops.workflow",
    "replan_plan": "uavplan.ops.workflow",
    "export_plan_file": "uavplan.ops.workflow",
    "OptionNames": "uavplan.options",
    "monte_carlo": "uavplan.analysis.simulate",
    "slack": "uavplan.analysis.simulate",
    "PaperTiming": "uavplan.model.timing",
    "CopterTiming": "uavplan.model.timing",
}

__all__ = [
    "ALGORITHMS",
    "Base",
    "CalibrationError",
    "CopterTiming",
    "Fleet",
    "AirspaceError",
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
        old = _moved.old_module(name)  # ``uavplan.simulate`` and the other old module paths (deprecated)
        if old is not None:
            return old
        raise AttributeError(f"module 'uavplan' has no attribute {name!r}")
    value = getattr(import_module(mod), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
