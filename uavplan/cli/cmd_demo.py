"""uavplan demo: the whole job on bundled data, from a site list to verified missions on (mock) board."""

from __future__ import annotations

import json
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path

from uavplan.cli._common import ProgressBar, add_json, add_quiet, collect_warnings, print_json, print_warnings, quiet_verdict
from uavplan.errors import EXIT_FAILED, EXIT_OK, UavplanError

NAME = "demo"
ORDER = 1
HELP = "run the whole workflow on the bundled 43-node mission: plan, export, upload to mock autopilots, verify, simulate, report"
DESCRIPTION = """\
No arguments needed. Plans the bundled missions/paper-43.toml (43 nodes, 3 UAVs, K = 30) with
the improved K-means and ACIGA, exports every mission format for PX4 and ArduPilot, starts one
in-process mock autopilot per UAV and firmware on 127.0.0.1, uploads and verifies every UAV's
mission, simulates 20 cycles, and writes the report and the plots. Prints a summary and where
everything is. Takes well under a minute on 2 cores with the default --settings paper.

Output folder (-o, default ./uavplan-demo):
  paper-43.toml        the scenario planned (a copy; plan.json refers to it)
  plan.json            the fleet plan
  missions/            uav{n}-{px4,ardupilot}.{plan,waypoints}, fleet.geojson/.kml, missions-*.json
  report.md            per-UAV and fleet summary
  simulation.json      `uavplan simulate --json` of the plan (20 cycles)
  plots/               allocation.png, revisits.png, history.png, timelines.png
  summary.json         what the demo did and how long each step took

Exit 0 every mission verified and the plan feasible, 1 otherwise, 2 bad input.

examples:
  uavplan demo
  uavplan demo -o /tmp/demo --quiet
  uavplan demo --settings light
"""

# ACIGA/allocator settings. "paper": the paper's (pop_size 1000, Max_iter1 100, as in
# missions/paper-43.toml). "light": a quicker run for slow machines (may be less balanced).
SETTINGS = {
    "paper": {},
    "light": {"pop_size": 300, "generations": 60},
}
DEMO_SCENARIO = "paper-43.toml"
DEMO_CYCLES = 20


def add_arguments(p) -> None:
    p.add_argument("-o", "--outdir", default="uavplan-demo", metavar="DIR", help="output folder (default ./uavplan-demo)")
    p.add_argument(
        "--settings",
        choices=tuple(SETTINGS),
        default="paper",
        help="planner settings: paper (pop 1000, 100 generations; default) or light (pop 300, 60)",
    )
    p.add_argument("--pop-size", type=int, default=None, help="override the ACIGA population of --settings")
    p.add_argument("--generations", type=int, default=None, help="override the ACIGA generations of --settings")
    p.add_argument("--workers", type=int, default=None, help="planner processes (0 = all cores, 1 = none; default all cores)")
    add_json(p)
    add_quiet(p)


def bundled_missions_dir() -> Path:
    """The repository's missions/ folder (uavplan/cli/cmd_demo.py -> ../../missions)."""
    return Path(__file__).resolve().parents[2] / "missions"


def planner_overrides(args) -> dict:
    """[planner] changes from --settings, --pop-size, --generations, --workers; checked before any work."""
    from uavplan.scenario import PlannerParams

    out = dict(SETTINGS[args.settings])
    for key in ("pop_size", "generations", "workers"):
        if getattr(args, key) is not None:
            out[key] = getattr(args, key)
    try:
        PlannerParams(**out)
    except ValueError as exc:
        raise UavplanError(f"command line: {exc}") from None
    return out


def _prepare_outdir(outdir: Path) -> None:
    if outdir.exists() and not outdir.is_dir():
        raise UavplanError(f"-o {outdir}: exists and is not a folder")


def _upload_all(export_dir: Path, plan, firmwares=("px4", "ardupilot")) -> list[dict]:
    """One mock autopilot per UAV and firmware on loopback; upload and verify each exported mission."""
    from uavplan.formats import load_export as load_missions
    from uavplan.link import FleetJob, connect, upload_fleet
    from uavplan.link.mock import MockAutopilot

    rows: list[dict] = []
    for fw in firmwares:
        missions = load_missions(str(export_dir), fw)  # what is on disk, as an operator would upload it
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
            if not r.ok and not isinstance(r.error, UavplanError):
                raise r.error  # a bug: keep its traceback
    return rows


def run(args) -> int:
    import numpy as np

    from uavplan.allocate import balance
    from uavplan.formats import export_plan
    from uavplan.plan import load_plan, save_plan
    from uavplan.report import render_plots, report_data, report_markdown, write_plots, write_report
    from uavplan.scenario import load_scenario
    from uavplan.simulate import simulate

    t_all = time.perf_counter()
    outdir = Path(args.outdir)
    _prepare_outdir(outdir)
    src = bundled_missions_dir() / DEMO_SCENARIO
    if not src.is_file():
        raise UavplanError(
            f"the bundled scenario {src} is not there: `uavplan demo` runs from a source checkout "
            "(git clone; pip install -e .). Otherwise plan your own: uavplan plan SCENARIO.toml -o out/"
        )
    overrides = planner_overrides(args)
    timings: dict[str, float] = {}
    say = (lambda s: None) if (args.quiet or args.json) else (lambda s: sys.stderr.write(s + "\n"))

    # 1. the scenario, copied byte for byte so plan.json and its scenario travel together
    with collect_warnings() as caught:
        scen = load_scenario(src)  # checked before anything is written
        outdir.mkdir(parents=True, exist_ok=True)
        scen_copy = outdir / DEMO_SCENARIO
        shutil.copyfile(src, scen_copy)
        scen = load_scenario(scen_copy)
    print_warnings(caught, args.quiet or args.json)
    if overrides:
        scen = scen.replace(planner=replace(scen.planner, **overrides))
    pl = scen.planner
    say(
        f"[1/6] planning {scen.name}: {len(scen.nodes)} nodes, {scen.fleet.uavs} UAVs, K = {scen.fleet.steps}, "
        f"ACIGA pop {pl.pop_size} x {pl.generations} generations ({args.settings} settings)"
    )

    # 2. plan
    t = time.perf_counter()
    bar = ProgressBar("planning", args.quiet or args.json)
    try:
        plan = balance(scen, progress=bar if bar.enabled else None)
    finally:
        bar.close()
    plan_path = save_plan(plan, outdir / "plan.json")
    plan, scen_loaded = load_plan(plan_path)  # what an operator's next command would read
    timings["plan_s"] = time.perf_counter() - t

    # 3. export every format for both firmwares
    t = time.perf_counter()
    say("[2/6] exporting .plan, .waypoints, .geojson, .kml for PX4 and ArduPilot")
    export_dir = outdir / "missions"
    with collect_warnings() as caught:
        written = export_plan(plan, scen_loaded, export_dir, "both")
    print_warnings(caught, args.quiet or args.json)
    timings["export_s"] = time.perf_counter() - t

    # 4. upload to mock autopilots and verify
    t = time.perf_counter()
    say(f"[3/6] uploading to {2 * len(plan.uavs)} mock autopilots on 127.0.0.1 and verifying by download")
    uploads = _upload_all(export_dir, plan)
    timings["upload_s"] = time.perf_counter() - t

    # 5. simulate
    t = time.perf_counter()
    say(f"[4/6] simulating {DEMO_CYCLES} cycles")
    sim = simulate(plan, scen_loaded, cycles=DEMO_CYCLES, rng=np.random.default_rng(plan.seed))
    sim_json = sim.to_dict()
    sim_json["ok"] = sim.ok
    from uavplan.cli._common import to_jsonable
    from uavplan.fileio import atomic_write_text

    atomic_write_text(outdir / "simulation.json", json.dumps(to_jsonable(sim_json), indent=2, allow_nan=False) + "\n")
    timings["simulate_s"] = time.perf_counter() - t

    # 6. report and plots
    t = time.perf_counter()
    say("[5/6] writing report.md and plots")
    data = report_data(plan, scen_loaded, sim)
    if not args.json:
        for w in data["warnings"]:  # thin slack: a safety warning, printed even with --quiet
            sys.stderr.write(f"warning: {w}\n")
    write_report(outdir / "report.md", report_markdown(data))
    plots = write_plots(render_plots(plan, scen_loaded, sim), outdir / "plots")
    timings["report_s"] = time.perf_counter() - t

    verified = all(r["verified"] for r in uploads)
    ok = verified and plan.feasible and sim.ok
    timings["total_s"] = time.perf_counter() - t_all
    summary = {
        "ok": ok,
        "scenario": scen.name,
        "settings": args.settings,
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
        "files": {
            "scenario": str(scen_copy),
            "plan": str(plan_path),
            "missions": str(export_dir),
            "report": str(outdir / "report.md"),
            "simulation": str(outdir / "simulation.json"),
            "plots": [str(p) for p in plots],
        },
    }
    atomic_write_text(outdir / "summary.json", json.dumps(to_jsonable(summary), indent=2, allow_nan=False) + "\n")
    say("[6/6] done")
    if args.json:
        print_json(summary)
    elif not args.quiet:
        _print_summary(summary, len(written))
    elif not ok:
        quiet_verdict(f"FAILED: see {outdir / 'summary.json'}")
    return EXIT_OK if ok else EXIT_FAILED


def _fmt(v, spec: str) -> str:
    return "inf" if v is None else format(v, spec)


def _print_summary(s: dict, n_files: int) -> None:
    w = sys.stdout
    w.write(
        f"\nuavplan demo: {s['scenario']}, planner {s['settings']} settings "
        f"(pop {s['planner']['pop_size']}, {s['planner']['generations']} generations, seed {s['planner']['seed']})\n\n"
    )
    w.write(f"{'UAV':>4} {'nodes':>5} {'S s':>8} {'C':>8} {'min V':>7} {'slack s':>8}  feasible\n")
    for u in s["uavs"]:
        w.write(
            f"{u['id']:>4} {u['n_nodes']:>5} {u['flight_time_s']:8.1f} {_fmt(u['difficulty'], '8.4f')} "
            f"{u['min_waiting_factor']:7.3f} {u['slack_s']:8.1f}  {'yes' if u['feasible'] else 'NO'}\n"
        )
    w.write(
        f"fleet: max deviation {_fmt(s['max_deviation'], '.4f')}, max difficulty {_fmt(s['max_difficulty'], '.4f')}, "
        f"{'feasible' if s['feasible'] else 'INFEASIBLE'}\n"
    )
    for f in s["failures"]:
        w.write(
            f"  failure: UAV {f['uav']} {f['what']}: {f['actual_s']:.1f} s > {f['required_s']:.1f} s (+{f['overdue_s']:.1f} s)\n"
        )
    w.write("\nuploads (mock autopilots on 127.0.0.1, verified by download):\n")
    for r in s["uploads"]:
        res = "verified" if r["verified"] else f"FAILED: {r['error']}"
        w.write(f"  {r['firmware']:<9} UAV {r['uav']}  {r['items']:>3} items  {res}\n")
    sim = s["simulation"]
    w.write(f"\nsimulation: {sim['cycles']} cycles, {sim['violations']} violation(s)\n")
    t = s["timings_s"]
    w.write("time: " + ", ".join(f"{k[:-2]} {v:.1f} s" for k, v in t.items()) + "\n")
    f = s["files"]
    w.write(f"\nwrote to {s['outdir']}/:\n")
    w.write(f"  plan       {f['plan']}\n")
    w.write(f"  missions   {f['missions']}/  ({n_files} files: .plan, .waypoints, fleet.geojson, fleet.kml, manifests)\n")
    w.write(f"  report     {f['report']}\n")
    w.write(f"  simulation {f['simulation']}\n")
    w.write(f"  plots      {', '.join(Path(p).name for p in f['plots'])} in {Path(f['plots'][0]).parent}\n")
    w.write(f"\nnext: uavplan upload {f['missions']} --firmware px4 --connect udpin:127.0.0.1:14550   (a real vehicle or SITL)\n")
    w.write(
        (
            "ok: every mission verified on board and the plan is feasible\n"
            if s["ok"]
            else "FAILED: see above (infeasible plan or a mission not verified)\n"
        )
    )
