"""What `uavplan plan` and `uavplan replan` share: options, the per-UAV table, the verdict, writing the files."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from uavplan.cli._common import print_warnings
from uavplan.errors import ScenarioError
from uavplan.model.timing import summarize


def add_min_slack(p) -> None:
    p.add_argument(
        "--min-slack-s",
        type=float,
        default=None,
        metavar="S",
        help="every UAV must absorb S seconds of extra delay at a battery swap: planning, --uavs auto and "
        "feasibility require each revisit to leave S of its period (default: [planner] min_slack_s, 0)",
    )


def planner_changes(args) -> dict:
    """The [planner] changes --pop-size/--generations/--workers/--min-slack-s ask for (validated by the library)."""
    return {
        opt: getattr(args, opt)
        for opt in ("pop_size", "generations", "workers", "min_slack_s")
        if getattr(args, opt, None) is not None
    }


def planner_progress(bar, caught, quiet: bool):
    """The planner's progress callback: the warnings of the input so far go out before the first bar."""

    def progress(done: int, total: int) -> None:
        print_warnings(caught, quiet)
        caught.clear()
        bar(done, total)

    return progress


def check_outdir(outdir: Path) -> None:
    if outdir.exists() and not outdir.is_dir():
        raise ScenarioError(f"{outdir}: exists and is not a folder (-o names the output folder)")


def _fmt(v: float, nd: int = 3) -> str:
    return "inf" if math.isinf(v) else f"{v:.{nd}f}"


def worst_revisit(u, scen) -> tuple[int, float, float]:
    """(node, R, T) of the node whose longest revisit is closest to (or furthest over) its period."""
    best = None
    for nid in u.nodes:
        T = scen.node(nid).period_s
        R = u.max_revisit_s[nid]
        if best is None or R / T > best[1] / best[2]:
            best = (nid, R, T)
    assert best is not None, f"UAV {u.id} has no nodes"  # a plan's UAVs each have at least one
    return best


def print_table(plan, scen, out=None) -> None:
    out = out or sys.stdout
    per_uav = plan.steps_mode == "per-uav"  # each UAV's own K (a fixed-K plan prints as before)
    multi = bool(getattr(scen, "multi", False))  # several bases (issue 27): each UAV's base in a column
    rows = [
        (
            "UAV",
            *(("base",) if multi else ()),
            "nodes",
            *(("K",) if per_uav else ()),
            "S (s)",
            "C",
            "worst revisit / period",
            "feasible",
        )
    ]
    for u in plan.uavs:
        nid, R, T = worst_revisit(u, scen)
        rows.append(
            (
                str(u.id),
                *((scen.base_of(u.id).id,) if multi else ()),
                str(len(u.nodes)),
                *((str(u.steps),) if per_uav else ()),
                f"{u.flight_time_s:.1f}",
                _fmt(u.difficulty, 4),
                f"{R:.0f} / {T:.0f} s (node {nid})",
                "yes" if u.feasible else "NO",
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    right = {0, 1, 2, 3} if not multi else {0, 2, 3, 4}  # as before, the base column (left-aligned) after the UAV
    for r in rows:
        out.write("  ".join(c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths))).rstrip() + "\n")
    out.write(
        f"max deviation C_max - C_min = {_fmt(plan.max_deviation, 4)}, C_max = {_fmt(plan.max_difficulty, 4)} "
        f"({plan.algorithm}, seed {plan.seed}, {plan.runtime_s:.1f} s)\n"
    )
    out.write(f"timing: {summarize(plan.timing)}\n")
    if getattr(scen, "has_zones", False):
        out.write(f"airspace: {airspace_line(plan, scen)}\n")


def airspace_line(plan, scen) -> str:
    """The zones and how the plan's loops meet them, in one line (issue 25)."""
    a = scen.airspace
    kinds = [z.kind for z in a.zones]
    zones = f"{kinds.count('keep-out')} keep-out zone(s)" + (", a keep-in area" if "keep-in" in kinds else "")
    legs = around = corners = 0.0
    extra = 0.0
    for u in plan.uavs:
        d = scen.route_detours(u.route, u.id)
        legs, around, corners, extra = legs + d["legs"], around + d["around"], corners + d["corners"], extra + d["extra_m"]
    if not around:
        return f"{zones}; every leg of the plan is straight and clear of them"
    return (
        f"{zones}; {around:.0f} of {legs:.0f} legs fly around a zone through {corners:.0f} corner(s), "
        f"{extra:.0f} m longer than straight lines (the times above are the paths flown)"
    )


def print_verdict(plan, out=None, err=None) -> None:
    """Whether every period is met; if not, per failing UAV: how many nodes, which, the worst overrun."""
    out, err = out or sys.stdout, err or sys.stderr
    if plan.feasible:
        out.write(f"every period is met by {len(plan.uavs)} UAV(s)\n")
        return
    from uavplan.planning.failures import failure_kinds, failure_text

    bad = sorted({f.uav for f in plan.failures})
    heads = []
    for uid in bad:
        heads.append(f"UAV {uid} {failure_kinds([f for f in plan.failures if f.uav == uid])}")
    err.write(f"infeasible: {'; '.join(heads)} (every failure is listed in plan.json):\n")
    for uid in bad:
        fs = [f for f in plan.failures if f.uav == uid]
        nodes = [f for f in fs if f.node is not None]
        if nodes:
            w = max(nodes, key=lambda f: f.overdue_s)
            ids = ", ".join(str(f.node) for f in nodes[:10]) + (" …" if len(nodes) > 10 else "")
            what = "miss their period" + (f" less min_slack_s {plan.min_slack_s:g} s" if plan.min_slack_s else "")
            err.write(f"  UAV {uid}: {len(nodes)} node(s) {what} ({ids}); worst: {failure_text(w).split(': ', 1)[1]}\n")
        for f in fs:
            if f.node is None:
                err.write(f"  {failure_text(f)}\n")
    err.write("  its missions are marked infeasible: `export` and `upload` refuse them without --allow-infeasible\n")


def print_slack_warnings(result, err=None) -> None:
    """A ``warning:`` line per UAV whose slack is below ``uavplan.analysis.safety.SLACK_WARN_S`` (the result's warnings)."""
    err = err or sys.stderr
    for w in result.warnings:
        err.write(f"warning: {w}\n")


def print_removed(result, quiet: bool = False) -> None:
    """Which files of an earlier plan in the output folder were removed (``uav4-*`` after a 3-UAV plan, its plots)."""
    gone, outdir = result.removed, result.outdir
    if gone and not quiet:
        names = ", ".join(str(p.relative_to(outdir)) for p in gone[:8]) + (" …" if len(gone) > 8 else "")
        sys.stderr.write(f"removed {len(gone)} file(s) of an earlier plan from {outdir}: {names}\n")


def result_json(plan, outdir: Path, written: list[Path]) -> dict:
    from uavplan.planning.plan import plan_to_dict

    d = plan_to_dict(plan, outdir / "plan.json")
    d["outdir"] = str(outdir)
    d["written"] = [str(w) for w in written]
    return d


def output_options(args) -> tuple[Path, str | None]:
    """The checks plan and replan share: -o is a folder, --seed >= 0, --firmware parses.

    Returns the output folder and the firmware list to export (None with --no-export).
    """
    outdir = Path(args.outdir)
    check_outdir(outdir)
    if args.seed is not None and args.seed < 0:
        raise ScenarioError(f"--seed must be >= 0, got {args.seed}")
    if args.no_export:
        return outdir, None
    from uavplan.missions.formats import parse_firmwares

    if args.firmware in ("auto", "own"):  # each UAV's own when the roster names them (issue 27), resolved per plan
        return outdir, args.firmware
    return outdir, ",".join(parse_firmwares(args.firmware))
