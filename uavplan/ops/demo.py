"""The whole workflow on bundled data, from a site list to verified missions on (mock) board.

``run_demo`` plans the bundled ``missions/paper-43.toml`` (43 nodes, 3 UAVs, K = 30) with the
default (balanced) allocator and ACIGA, exports every mission format for PX4 and ArduPilot, starts one
in-process mock autopilot per UAV and firmware on 127.0.0.1, uploads and verifies every UAV's
mission, simulates 20 cycles and writes the report and the plots; ``summary.json`` records what
it did and how long each step took. It prints nothing: the stages are announced through
``on_stage``, the planner's progress through ``progress``; the library's ``UserWarning``s are
warnings as usual. ``uavplan demo`` is the command that prints it.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from uavplan.errors import UavplanError
from uavplan.fileio import atomic_write_json
from uavplan.options import NAMES, OptionNames

# ACIGA/allocator settings. "paper": the paper's (pop_size 1000, Max_iter1 100, as in
# missions/paper-43.toml). "light": a quicker run for slow machines (may be less balanced).
SETTINGS: dict[str, dict[str, int]] = {
    "paper": {},
    "light": {"pop_size": 300, "generations": 60},
}
DEMO_SCENARIO = "paper-43.toml"
DEMO_CYCLES = 20
FIRMWARES = ("px4", "ardupilot")
# on_stage(n, text) is called for stages 1..STAGES-1; the last one is "done", once the caller has the result.
STAGES = 6


@dataclass(frozen=True)
class DemoResult:
    """What a demo run did: ``summary`` is what ``summary.json`` holds (``ok``, uploads, timings, files)."""

    ok: bool
    summary: dict[str, Any]
    summary_path: Path
    mission_files: int  # files the export wrote
    warnings: tuple[str, ...]  # safety warnings of the report (thin slack)


def bundled_missions_dir() -> Path:
    """The repository's missions/ folder (uavplan/ops/demo.py -> ../../missions)."""
    return Path(__file__).resolve().parents[2] / "missions"


def bundled_scenario() -> Path:
    """The bundled scenario the demo plans; ``UavplanError`` saying why when it is not there (an installed wheel)."""
    src = bundled_missions_dir() / DEMO_SCENARIO
    if not src.is_file():
        raise UavplanError(
            f"the bundled scenario {src} is not there: `uavplan demo` runs from a source checkout "
            "(git clone; pip install -e .). Otherwise plan your own: uavplan plan SCENARIO.toml -o out/"
        )
    return src


def planner_changes(settings: str, **overrides: int | None) -> dict[str, Any]:
    """The [planner] changes of ``settings`` ("paper" or "light") with the ``overrides`` that are not None."""
    if settings not in SETTINGS:
        raise UavplanError(f"demo settings {settings!r}: expected one of {', '.join(SETTINGS)}")
    out: dict[str, Any] = dict(SETTINGS[settings])
    out.update({k: v for k, v in overrides.items() if v is not None})
    return out


def run_demo(
    outdir: str | Path,
    settings: str = "paper",
    planner: Mapping[str, Any] | None = None,
    on_stage: Callable[[int, str], None] | None = None,
    progress: Callable[[int, int], None] | None = None,
    names: OptionNames = NAMES,
) -> DemoResult:
    """Run the demo into ``outdir`` (created); ``planner`` changes the scenario's [planner] (``planner_changes``).

    Raises ``UavplanError`` before writing anything when ``outdir`` is a file or the bundled
    scenario is not there (an installed wheel has no missions/ folder). The report's warnings name
    the choices to change as ``names`` says (``uavplan demo``: by its flags).
    """
    stage = on_stage or (lambda n, text: None)
    t_all = time.perf_counter()
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise UavplanError(f"{outdir}: exists and is not a folder")
    src = bundled_scenario()
    timings: dict[str, float] = {}

    # 1. the scenario, copied byte for byte so plan.json and its scenario travel together
    scen, scen_copy = _copy_scenario(src, outdir, planner or {})
    pl = scen.planner
    stage(
        1,
        f"planning {scen.name}: {len(scen.nodes)} nodes, {scen.fleet.uavs} UAVs, K = {scen.fleet.steps}, "
        f"ACIGA pop {pl.pop_size} x {pl.generations} generations ({settings} settings)",
    )
    t = time.perf_counter()
    plan, scen_loaded, plan_path = _plan(scen, outdir, progress)
    timings["plan_s"] = time.perf_counter() - t

    t = time.perf_counter()
    stage(2, "exporting .plan, .waypoints, .geojson, .kml for PX4 and ArduPilot")
    from uavplan.missions.formats import export_plan

    export_dir = outdir / "missions"
    written = export_plan(plan, scen_loaded, export_dir, "both")
    timings["export_s"] = time.perf_counter() - t

    t = time.perf_counter()
    stage(3, f"uploading to {2 * len(plan.uavs)} mock autopilots on 127.0.0.1 and verifying by download")
    uploads = upload_to_mocks(export_dir)
    timings["upload_s"] = time.perf_counter() - t

    t = time.perf_counter()
    stage(4, f"simulating {DEMO_CYCLES} cycles")
    sim = _simulate(plan, scen_loaded, outdir / "simulation.json")
    timings["simulate_s"] = time.perf_counter() - t

    t = time.perf_counter()
    stage(5, "writing report.md and plots")
    data, plots = _report(plan, scen_loaded, sim, outdir, names)
    timings["report_s"] = time.perf_counter() - t

    timings["total_s"] = time.perf_counter() - t_all
    files = {
        "scenario": str(scen_copy),
        "plan": str(plan_path),
        "missions": str(export_dir),
        "report": str(outdir / "report.md"),
        "simulation": str(outdir / "simulation.json"),
        "plots": [str(p) for p in plots],
    }
    summary = _summary(scen, settings, plan, data, sim, uploads, timings, outdir, files)
    summary_path = outdir / "summary.json"
    atomic_write_json(summary_path, summary)
    return DemoResult(summary["ok"], summary, summary_path, len(written), tuple(data["warnings"]))


def _summary(scen, settings: str, plan, data, sim, uploads, timings, outdir: Path, files) -> dict[str, Any]:
    """What summary.json holds: ok (every mission verified, the plan feasible, no violation), the planner
    settings, the plan's figures, the uploads, the simulation's violations, the timings and the files."""
    verified = all(r["verified"] for r in uploads)
    pl = scen.planner
    return {
        "ok": verified and plan.feasible and sim.ok,
        "scenario": scen.name,
        "settings": settings,
        "planner": {"pop_size": pl.pop_size, "generations": pl.generations, "seed": plan.seed},
        "feasible": plan.feasible,
        "max_deviation": data["fleet"]["max_deviation"],
        "max_difficulty": data["fleet"]["max_difficulty"],
        "uavs": data["uavs"],
        "failures": data["failures"],
        "uploads": uploads,
        "all_verified": verified,
        "simulation": {"cycles": sim.cycles, "violations": len(sim.violations)},
        "timings_s": {k: round(v, 3) for k, v in timings.items()},
        "outdir": str(outdir),
        "files": files,
    }


def _copy_scenario(src: Path, outdir: Path, planner: Mapping[str, Any]):
    """The bundled scenario, checked, then copied into ``outdir`` and loaded from there, with ``planner`` applied."""
    from uavplan.model.scenario import load_scenario

    load_scenario(src)  # checked before anything is written
    outdir.mkdir(parents=True, exist_ok=True)
    scen_copy = outdir / DEMO_SCENARIO
    shutil.copyfile(src, scen_copy)
    scen = load_scenario(scen_copy)
    if planner:
        try:
            scen = scen.replace(planner=replace(scen.planner, **planner))
        except (TypeError, ValueError) as exc:
            raise UavplanError(f"demo planner settings: {exc}") from None
    return scen, scen_copy


def _plan(scen, outdir: Path, progress: Callable[[int, int], None] | None):
    """Balance the fleet, save plan.json and read it back, as an operator's next command would."""
    from uavplan.planning.allocate import balance
    from uavplan.planning.plan import load_plan, save_plan

    plan = balance(scen, progress=progress)
    plan_path = save_plan(plan, outdir / "plan.json")
    plan, scen_loaded = load_plan(plan_path)
    return plan, scen_loaded, plan_path


def upload_to_mocks(export_dir: Path, firmwares: Sequence[str] = FIRMWARES) -> list[dict[str, Any]]:
    """One mock autopilot per UAV and firmware on loopback; upload and verify each exported mission.

    One row per UAV and firmware (``verified``, ``error``, ``seconds``, …). A failure that is not
    a ``UavplanError`` is a bug and is raised with its traceback.
    """
    from uavplan.missions.formats import load_export
    from uavplan.link import FleetJob, connect, upload_fleet
    from uavplan.link.mock import MockAutopilot

    rows: list[dict[str, Any]] = []
    for fw in firmwares:
        missions = load_export(str(export_dir), fw)  # what is on disk, as an operator would upload it
        mocks, links, urls = [], [], []
        try:
            for m in missions:
                mock = MockAutopilot(firmware=fw, sysid=m.uav_id, heartbeat_hz=10.0).start()
                mocks.append(mock)
                urls.append(mock.url)
                links.append(connect(mock.url))
            jobs = [FleetJob(uav_id=m.uav_id, link=lk, mission=m, target=None, params={}) for m, lk in zip(missions, links)]
            results = upload_fleet(jobs)
        finally:
            for lk in links:
                lk.close()
            for mock in mocks:
                mock.stop()
        for r, url in zip(results, urls):
            rows.append(
                {
                    "firmware": fw,
                    "uav": r.uav_id,
                    "sysid": r.sysid,
                    "url": url,
                    "items": r.items,
                    "verified": bool(r.ok),
                    "seconds": round(r.seconds, 3),
                    "error": None if r.ok else str(r.error),
                }
            )
            if r.error is not None and not isinstance(r.error, UavplanError):
                raise r.error  # a bug: keep its traceback
    return rows


def _simulate(plan, scen, path: Path):
    """DEMO_CYCLES cycles of the plan (seeded by the plan's seed), written as ``uavplan simulate --json`` would."""
    from uavplan.analysis.simulate import simulate

    sim = simulate(plan, scen, cycles=DEMO_CYCLES, rng=np.random.default_rng(plan.seed))
    out = sim.to_dict()
    out["ok"] = sim.ok
    atomic_write_json(path, out)
    return sim


def _report(plan, scen, sim, outdir: Path, names: OptionNames):
    """report.md and the plots; returns the report's data and the plot paths."""
    from uavplan.analysis.report import render_plots, report_data, report_markdown, write_plots, write_report

    data = report_data(plan, scen, sim, names)
    write_report(outdir / "report.md", report_markdown(data))
    plots = write_plots(render_plots(plan, scen, sim), outdir / "plots")
    return data, plots
