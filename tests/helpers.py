"""Paths, settings and a run-once helper the test modules share (``from tests.helpers import MISSIONS``).

``tests`` is a package (``tests/__init__.py``), so pytest puts the checkout's root on ``sys.path``
and this module is importable from every test module, whatever folder it is in.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import json
import os
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent  # the checkout
MISSIONS = ROOT / "missions"  # the bundled scenarios
TINY = MISSIONS / "tiny.toml"  # 3 sites, 1 UAV: docs/MODEL.md's worked example
PAPER15 = MISSIONS / "paper-15.toml"
PAPER43 = MISSIONS / "paper-43.toml"
# The keys of `uavplan evaluate --json` and of each route in `uavplan route --json` (docs/MODEL.md).
EVAL_KEYS = {
    "route",
    "flight_time_s",
    "loop_period_s",
    "max_revisit_s",
    "waiting_factors",
    "mean_waiting_factor",
    "variance_waiting_factor",
    "difficulty",
    "overdue_penalty",
    "objective",
    "feasible",
}
DATA = Path(__file__).resolve().parent / "data"  # bad and good input files, autopilot recordings
TWO_BASES = DATA / "good-two-bases.toml"  # two bases 3 km apart, three UAVs that differ (issue 27)
GOLDEN = Path(__file__).resolve().parent / "golden"  # expected exports (UAVPLAN_REGEN_GOLDEN=1 rewrites them)

# `uavplan plan/replan` options for real ACIGA on tiny settings (small population, few generations, one
# process): the CLI path end to end in well under a second per plan.
QUICK_PLANNER = ["--pop-size", "16", "--generations", "3", "--workers", "1"]


def shared_tmp(tmp_path_factory) -> Path:
    """A temporary folder all xdist workers of this run share (each worker's own under plain pytest)."""
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # .../pytest-N, above the workers' popen-gwK folders
    return root


@contextlib.contextmanager
def file_lock(path: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``path`` (created if needed): one xdist worker at a time inside."""
    with open(path, "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def once_per_run(tmp_path_factory, name: str, make: Callable[[Path], Any]) -> Any:
    """``make(folder)`` run once per test run, whichever xdist worker asks first; the others wait.

    ``make`` writes what it needs into ``folder`` and returns a JSON-able result, stored beside
    it; every caller gets that result (a plain copy, so callers cannot change each other's).
    """
    root = shared_tmp(tmp_path_factory)
    folder, result = root / name, root / f"{name}.json"
    with file_lock(root / f"{name}.lock"):
        if not result.is_file():
            shutil.rmtree(folder, ignore_errors=True)  # a run that died half-way
            folder.mkdir()
            result.write_text(json.dumps(make(folder)))
    return json.loads(result.read_text())


def export_paper15(tmp_path: Path, firmware: str, uavs: int, swap: str = "sortie", cycles: int = 1) -> Path:
    """A real export folder (``tmp_path/out``): paper-15 split by hand into ``uavs`` UAVs, written by uavplan.

    The periods are relaxed (x3) so that the hand-made split is feasible: upload refuses the
    missions of an infeasible plan. ``firmware`` is "px4", "ardupilot" or "both".
    """
    import dataclasses

    from uavplan.missions.formats import export_plan
    from uavplan.planning.plan import build_plan
    from uavplan.model.scenario import load_scenario

    scen = load_scenario(PAPER15)
    scen = scen.replace(nodes=tuple(dataclasses.replace(n, period_s=3 * n.period_s) for n in scen.nodes))
    ids = list(scen.node_ids)
    per = len(ids) // uavs
    parts = [tuple(ids[i * per : (i + 1) * per]) for i in range(uavs)]
    parts[-1] = tuple(ids[(uavs - 1) * per :])
    longest = max(len(p) for p in parts)
    routes = [p + p[:1] * (longest - len(p)) for p in parts]  # equal step counts: revisit the first node
    plan = build_plan(scen, list(zip(parts, routes)), seed=0, algorithm="given", steps=longest + 2)
    out = tmp_path / "out"
    export_plan(plan, scen, out, firmware, formats="plan,waypoints", swap=swap, cycles=cycles)
    return out


def mission_of_commands(firmware: str, commands: list[int]) -> Any:
    """A one-UAV ``Mission`` of these MAV_CMD numbers in order, all at one place (a NAV_DELAY waits 15 s)."""
    from uavplan.link._mav import mavlink
    from uavplan.missions.items import Mission, MissionItem

    items = tuple(
        MissionItem(
            seq=i,
            command=c,
            frame=3 if c != mavlink.MAV_CMD_NAV_DELAY else 2,
            x_lat=47.0,
            y_lon=8.0,
            z_m=20.0,
            param1=15.0 if c == mavlink.MAV_CMD_NAV_DELAY else 0.0,
        )
        for i, c in enumerate(commands)
    )
    return Mission(uav_id=1, firmware=firmware, home=(47.0, 8.0, 400.0), items=items)


# Mission builder options the file-format round trips run over: (firmware, build_mission keywords).
VARIANTS = [
    ("px4", {}),
    ("ardupilot", {}),
    ("px4", {"ret": "rtl"}),
    ("ardupilot", {"swap": "continuous", "cycles": 3}),
    ("px4", {"swap": "continuous", "cycles": 3, "hold_s": 1.5, "acceptance_radius_m": 2.5}),
]


def with_jump(m: Any) -> Any:
    """``m`` with a DO_JUMP (to the first waypoint, repeat 2) before its last item; param1 = wire seq."""
    from dataclasses import replace

    from pymavlink import mavutil

    from uavplan.missions.items import MissionItem

    M = mavutil.mavlink
    off = 1 if m.firmware == "ardupilot" else 0
    first_wp = next(i for i, it in enumerate(m.items) if it.command == M.MAV_CMD_NAV_WAYPOINT)
    jump = MissionItem(seq=0, command=M.MAV_CMD_DO_JUMP, frame=M.MAV_FRAME_MISSION, param1=float(first_wp + off), param2=2.0)
    items = list(m.items)
    items.insert(len(items) - 1, jump)
    return replace(m, items=tuple(replace(it, seq=i) for i, it in enumerate(items)))


def plan_json(capsys, argv: list[str]) -> tuple[int, Any]:
    """``uavplan ARGV --json`` in-process: (exit code, the JSON object it printed)."""
    from uavplan.cli import main

    rc = main(argv + ["--json"])
    return rc, json.loads(capsys.readouterr().out)


def import_tool(name: str) -> Any:
    """A script of tools/ (e.g. "make_planted") imported as a module: tools/ is not a package."""
    import importlib
    import sys

    if str(ROOT / "tools") not in sys.path:
        sys.path.insert(0, str(ROOT / "tools"))
    return importlib.import_module(name)


def feasible_by_scalar(scen: Any, plan: Any) -> list[bool]:
    """Each UAV's route of ``plan`` judged feasible by the scalar evaluator (not the plan's own verdict)."""
    from uavplan.model.evaluate import RouteProblem, evaluate_path

    out = []
    for u in plan.uavs:
        pr = RouteProblem.from_scenario(scen, u.nodes, steps=len(u.route) + 2, uav_id=u.id)
        out.append(evaluate_path(pr, pr.path_from_route(u.route)).feasible)
    return out


FIELD_ZONES = MISSIONS / "field-zones.toml"  # a keep-out polygon and circle, a keep-in area, a rally point
# A feasible route over field-zones' six sites with legs that fly around the zones (the tests count them from legs_for).
FIELD_ZONES_ROUTE = (1, 2, 3, 6, 5, 4, 1)


@functools.lru_cache(maxsize=1)
def field_zones_plan() -> tuple[Any, Any]:
    """``(plan, scenario)``: field-zones.toml flying ``FIELD_ZONES_ROUTE`` (made by hand, seed 0; feasible)."""
    from uavplan.model.scenario import load_scenario
    from uavplan.planning.plan import build_plan

    scen = load_scenario(FIELD_ZONES)
    return build_plan(scen, [((1, 2, 3, 4, 5, 6), FIELD_ZONES_ROUTE)], seed=0, algorithm="manual"), scen


def recorded_item(d: dict, mission_type: int = 0) -> Any:
    """A ``MissionItem`` from an autopilot recording's item (tests/data/autopilots/*.json: degE7 x/y, "NaN" as text)."""
    import math

    from uavplan.missions.items import MissionItem

    def num(v):
        return math.nan if v == "NaN" else float(v)

    return MissionItem(
        seq=d["seq"],
        command=d["command"],
        frame=d["frame"],
        param1=num(d["param1"]),
        param2=num(d["param2"]),
        param3=num(d["param3"]),
        param4=num(d["param4"]),
        x_lat=d["x"] / 1e7,
        y_lon=d["y"] / 1e7,
        z_m=num(d["z"]),
        autocontinue=d["autocontinue"],
        mission_type=mission_type,
    )
