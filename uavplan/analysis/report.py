"""Summaries and plots of a plan: per-UAV and fleet tables (Markdown) and PNG figures.

``report_data`` gathers the figures (pure); ``report_markdown`` renders them. The plot functions
draw with matplotlib's Agg backend (no display needed; selected inside the functions, never at
import of uavplan) and return PNG bytes; ``write_plots`` writes them atomically into a folder.

Figures (the paper's numbering):

* ``allocation.png``: the nodes coloured by UAV, every route, the base, each node's period; with an
  airspace (issue 25) the keep-out zones (filled red, their margin dashed), the keep-in area (green
  outline, its margin dashed inside), the rally points (green triangles) and each route along the
  corners its legs turn at around the zones (``uavplan.analysis.paths``); with several bases (issue 27) every
  base, named by its id and ringed in the colours of its UAVs, each route from its UAV's own pad;
* ``revisits.png``: longest revisit vs period per node (paper Figures 6(b), 9(b, c));
* ``history.png``: the maximum deviation C_max − C_min over the allocator's iterations (Figure 10);
* ``timelines.png``: per UAV, each node's waiting time over the simulated time, as a fraction of
  its period (1 = overdue), with the battery swaps shaded.
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from uavplan.analysis.bases import uav_label
from uavplan.fileio import atomic_write_bytes, atomic_write_text
from uavplan.options import NAMES, OptionNames

# Colour-blind-safe palette (Okabe-Ito), the same as the GeoJSON/KML export's.
PALETTE = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#F0E442", "#000000")
PLOT_FILES = ("allocation.png", "revisits.png", "history.png", "timelines.png")
TIMELINE_CYCLES = 3  # cycles shown in the timelines (the pattern repeats; more is unreadable)


def uav_colour(uav_id: int) -> str:
    return PALETTE[(uav_id - 1) % len(PALETTE)]


def _fin(v: float) -> float | None:
    return None if isinstance(v, float) and not math.isfinite(v) else v


# --------------------------------------------------------------------------- tables


def report_data(plan, scenario, sim=None, names: OptionNames = NAMES) -> dict[str, Any]:
    """Every figure the report shows, as plain JSON-able values (``sim``: a ``SimulationResult``).

    Its warnings name the planner's margin as ``names.min_slack_s`` says (the CLI: ``--min-slack-s``)."""
    from uavplan.analysis.simulate import slack

    slacks = {u.id: u.slack_s for u in sim.uavs} if sim is not None else slack(plan, scenario)
    uavs = []
    for u in plan.uavs:
        V = list(u.waiting_factors.values())
        row = {
            "id": u.id,
            "nodes": list(u.nodes),
            "n_nodes": len(u.nodes),
            "route": list(u.route),
            "flight_time_s": u.flight_time_s,
            "loop_period_s": u.loop_period_s,
            "difficulty": _fin(u.difficulty),
            "min_waiting_factor": min(V),
            "mean_waiting_factor": u.mean_waiting_factor,
            "slack_s": slacks[u.id],
            "feasible": u.feasible,
        }
        if plan.steps_mode == "per-uav":  # each UAV's own K (docs/MODEL.md §2); fixed-K reports are unchanged
            row["steps"] = u.steps
        if sim is not None:
            row["violations"] = sum(1 for v in sim.violations if v.uav == u.id)
        uavs.append(row)
    timing = dict(plan.timing or scenario.timing.describe())
    fleet = {
        "scenario": plan.scenario_name,
        "algorithm": plan.algorithm,
        "seed": plan.seed,
        "uavs": len(plan.uavs),
        "nodes": sum(len(u.nodes) for u in plan.uavs),
        "steps": plan.steps,
        **({"steps_mode": plan.steps_mode} if plan.steps_mode != "fixed" else {}),
        "speed_mps": scenario.fleet.speed_mps,
        "swap_s": scenario.fleet.swap_s,
        "max_deviation": _fin(plan.max_deviation),
        "max_difficulty": _fin(plan.max_difficulty),
        "min_difficulty": _fin(plan.min_difficulty),
        "feasible": plan.feasible,
        "runtime_s": plan.runtime_s,
        "timing_model": timing.get("model", "?"),
        "timing": timing,
    }
    if plan.bounds:  # docs/MODEL.md §11
        fleet["lower_bound"] = {k: plan.bounds[k] for k in ("min_uavs", "argument", "text", "optimal_fleet")}
    if not scenario.fleet.wind.calm:  # the design wind (docs/TIMING.md, Wind); calm reports are unchanged
        fleet["wind"] = scenario.fleet.wind.describe()
    failures = [
        {
            "uav": f.uav,
            "node": f.node,
            "what": "endurance"
            if f.node is None
            else (f"node {f.node} period" if not f.min_slack_s else f"node {f.node} period less min_slack_s {f.min_slack_s:g} s"),
            "required_s": f.required_s,
            "actual_s": f.actual_s,
            "overdue_s": f.overdue_s,
        }
        for f in plan.failures
    ]
    from uavplan.analysis.safety import SLACK_WARN_S, plan_safety_warnings, plan_slack

    fleet["min_slack_s"] = float(getattr(plan, "min_slack_s", 0.0))
    fleet["slack_warn_s"] = SLACK_WARN_S
    for row, s in zip(uavs, plan_slack(plan, scenario)):
        row["slack_node"] = s.node
    warn = plan_safety_warnings(plan, scenario, names=names)
    out: dict[str, Any] = {"fleet": fleet, "uavs": uavs, "failures": failures, "warnings": warn}
    if scenario.multi:  # several bases, UAVs that differ (issue 27); reports without a roster unchanged
        out["bases"] = roster_rows(plan, scenario, fleet, uavs)
    if scenario.has_site_actions:  # issue 26: what the patrol does at each site; reports without actions unchanged
        out["sites"], fleet["photos_per_hour"] = site_rows(plan, scenario)
    from uavplan.analysis.paths import detour_summary

    air = detour_summary(plan, scenario)  # issue 25; reports without zones or rally points unchanged
    if air is not None:
        fleet["airspace"] = air
    if sim is not None:
        out["simulation"] = {
            "cycles": sim.cycles,
            "swap_delay": sim.swap_delay,
            "violations": len(sim.violations),
            "worst_revisit_ratio": max(sim.max_revisit_s[n] / sim.period_s[n] for n in sim.period_s),
        }
    return out


def roster_rows(plan, scenario, fleet: dict[str, Any], uavs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """A roster's report (issue 27): each UAV's row gets its aircraft (base, speed, endurance, its base's swap, timing,
    firmware, sysid, cruise altitude); the fleet's speed_mps / swap_s are the UAVs' one value, or None when they
    differ (speed_range_mps / swap_range_s say how); returns one row per base: its UAVs in the plan, the sites they
    serve and their worst slack."""
    from uavplan.analysis.bases import aircraft, base_records, value_range

    for row in uavs:
        a = aircraft(scenario, row["id"])
        a.pop("uav")
        row.update(a)
    for key, rng in (("speed_mps", "speed_range_mps"), ("swap_s", "swap_range_s")):
        lo, hi = value_range([row[key] for row in uavs])
        fleet[key] = lo if lo == hi else None
        fleet[rng] = [lo, hi]
    fleet["timing_models"] = sorted({row["timing"] for row in uavs})
    by_id = {row["id"]: row for row in uavs}
    bases = []
    for b in base_records(scenario, [u.id for u in plan.uavs]):
        mine = [by_id[u] for u in b["uavs"]]
        worst = min(mine, key=lambda r: r["slack_s"]) if mine else None
        sites = sorted(n for r in mine for n in r["nodes"])
        bases.append(
            {
                **b,
                "sites": sites,
                "n_sites": len(sites),
                "worst_slack_s": worst["slack_s"] if worst else None,
                "worst_slack_uav": worst["id"] if worst else None,
            }
        )
    return bases


def site_rows(plan, scenario) -> tuple[list[dict[str, Any]], float]:
    """One row per site (its UAV, period, longest revisit, visits per loop, dwell and action), and the fleet's
    photos per hour: the sum over sites of photos x visits per loop / loop period."""
    rows: list[dict[str, Any]] = []
    per_hour = 0.0
    for u in plan.uavs:
        for nid in u.nodes:
            n = scenario.node(nid)
            visits = sum(1 for r in u.route if r == nid)
            acts = scenario.site_action_record(n)
            photos = n.photo_count
            rate = photos * visits / u.loop_period_s * 3600.0 if u.loop_period_s > 0 and math.isfinite(u.loop_period_s) else 0.0
            per_hour += rate
            rows.append(
                {
                    "id": nid,
                    "name": n.name,
                    "uav": u.id,
                    "period_s": n.period_s,
                    "max_revisit_s": _fin(u.max_revisit_s[nid]),
                    "visits_per_loop": visits,
                    "dwell_s": acts.get("dwell_s", n.hold_s(float(getattr(scenario.timing, "dwell_s", 0.0) or 0.0))),
                    "action": n.action_kind,
                    "photos": photos,
                    "gimbal_pitch_deg": n.gimbal_pitch_deg,
                    "heading_deg": acts.get("heading_deg"),
                    "photos_per_hour": rate,
                }
            )
    rows.sort(key=lambda r: r["id"])
    return rows, per_hour


def _site_action_cell(r: dict[str, Any]) -> str:
    a = r["action"]
    if a == "photo" and r["photos"] > 1:
        a = f"photo x{r['photos']}"
    extra = []
    if r.get("gimbal_pitch_deg") is not None:
        extra.append(f"gimbal {r['gimbal_pitch_deg']:g}°")
    if r.get("heading_deg") is not None:
        extra.append(f"heading {r['heading_deg']:g}°")
    return a + (f" ({', '.join(extra)})" if extra else "")


def _f(v, fmt: str = ".1f") -> str:
    if v is None:
        return "inf"
    if isinstance(v, float) and not math.isfinite(v):
        return "inf" if v > 0 else "-inf"
    return format(v, fmt)


def _ids(ids: list[int], limit: int = 14) -> str:
    s = ", ".join(map(str, ids[:limit]))
    return s + (f", … ({len(ids)})" if len(ids) > limit else "")


def _timing_lines(timing: dict[str, Any]) -> list[str]:
    lines = []
    for k, v in timing.items():
        if k == "model":
            continue
        if isinstance(v, list) and v and isinstance(v[0], list):
            v = f"table {len(v)}×{len(v[0])}"
        elif isinstance(v, list):
            v = ", ".join(f"{x:g}" if isinstance(x, (int, float)) else str(x) for x in v)
        elif isinstance(v, float):
            v = f"{v:g}"
        lines.append(f"- `{k}`: {v}")
    return lines or ["- (no parameters)"]


def report_markdown(data: dict[str, Any]) -> str:
    """The report as Markdown: fleet summary, one row per UAV, failures, timing model."""
    fl = data["fleet"]
    L = [f"# uavplan report: {fl['scenario']}", ""]
    verdict = "FEASIBLE: every node is revisited within its period" if fl["feasible"] else "INFEASIBLE: see Failures"
    L += [f"**{verdict}**", ""]
    L += [
        "| fleet | value |",
        "|---|---|",
        f"| UAVs / nodes / steps K | {fl['uavs']} / {fl['nodes']} / {_steps_cell(data)} |",
        _speed_swap_row(data),
        f"| max deviation C_max − C_min | {_f(fl['max_deviation'], '.4f')} |",
        f"| max difficulty C_max | {_f(fl['max_difficulty'], '.4f')} |",
        f"| algorithm (seed) | {fl['algorithm']} ({fl['seed']}) |",
        f"| planning time | {fl['runtime_s']:.1f} s |",
        f"| timing model | {fl['timing_model']} |",
    ]
    if data.get("bases"):
        L.append(f"| bases | {_bases_cell(data)} |")
        if len(fl["timing_models"]) > 1:
            L.append(f"| timing models (per UAV) | {', '.join(fl['timing_models'])} |")
    if fl.get("wind"):
        w = fl["wind"]
        d = "any direction (worst case per leg)" if w["wind_from_deg"] == "any" else f"from {w['wind_from_deg']:g}°"
        L.append(f"| design wind | {w['wind_mps']:g} m/s {d} |")
    if fl.get("lower_bound"):
        lb = fl["lower_bound"]
        if lb["optimal_fleet"]:
            verdict = "this fleet is the smallest possible"
        elif fl["uavs"] > lb["min_uavs"]:
            verdict = f"this fleet is {fl['uavs'] - lb['min_uavs']} above it"
        else:
            verdict = "this fleet is at the bound but misses periods"
        L.append(f"| lower bound on the fleet | {lb['min_uavs']} UAV(s), {lb['argument']}: {verdict} |")
    if fl.get("min_slack_s"):
        L.append(f"| min_slack_s (asked for) | {fl['min_slack_s']:g} s |")
    if "photos_per_hour" in fl:
        L.append(f"| photos per hour (fleet) | {fl['photos_per_hour']:.1f} |")
    if fl.get("airspace"):
        L.append(f"| airspace | {airspace_text(fl['airspace'])} |")
    sim = data.get("simulation")
    if sim:
        L.append(
            f"| simulation | {sim['cycles']} cycles, swap delay {sim['swap_delay']}: "
            f"{sim['violations']} violation(s), worst revisit/period {sim['worst_revisit_ratio']:.3f} |"
        )
    L += ["", "## UAVs", ""]
    per_uav = fl.get("steps_mode") == "per-uav"
    roster = bool(data.get("bases"))
    L += [
        f"| UAV |{' base | speed (m/s) | endurance (s) | swap (s) |' if roster else ''} nodes |{' K |' if per_uav else ''} "
        "S (s) | loop (s) | C | min V | slack (s) | feasible | node ids |",
        f"|---:|{'---|---:|---:|---:|' if roster else ''}---:|{'---:|' if per_uav else ''}---:|---:|---:|---:|---:|:---:|---|",
    ]
    for u in data["uavs"]:
        k_cell = f" {u['steps']} |" if per_uav else ""
        a_cell = (
            f" {u['base']} | {u['speed_mps']:g} | {'–' if u['endurance_s'] is None else format(u['endurance_s'], 'g')} | "
            f"{u['swap_s']:g} |"
            if roster
            else ""
        )
        L.append(
            f"| {u['id']} |{a_cell} {u['n_nodes']} |{k_cell} {_f(u['flight_time_s'])} | {_f(u['loop_period_s'])} | "
            f"{_f(u['difficulty'], '.4f')} | {_f(u['min_waiting_factor'], '.3f')} | {_f(u['slack_s'])} | "
            f"{'yes' if u['feasible'] else '**NO**'} | {_ids(u['nodes'])} |"
        )
    L += [
        "",
        ("K: the UAV's steps per energy cycle, the base at both ends (its own, at most the fleet's); " if per_uav else "")
        + "S: flight time of one energy cycle; loop: S + swap time; C: difficulty level (docs/MODEL.md §3); "
        "min V: the smallest waiting factor; slack: the largest extra delay at a battery swap the UAV "
        "absorbs with no node overdue (negative: already overdue)."
        + (
            " base, speed, endurance (–: not limited), swap: the UAV's own; it takes off, swaps and lands at its base."
            if roster
            else ""
        ),
    ]
    if roster:
        L += _bases_table(data)
    if data.get("sites"):
        L += [
            "",
            "## Sites",
            "",
            "| site | UAV | period (s) | longest revisit (s) | visits / loop | dwell (s) | action | photos / h |",
            "|---:|---:|---:|---:|---:|---:|---|---:|",
        ]
        for r in data["sites"]:
            label = f"{r['id']} ({r['name']})" if r["name"] else str(r["id"])
            L.append(
                f"| {label} | {r['uav']} | {r['period_s']:g} | {_f(r['max_revisit_s'])} | {r['visits_per_loop']} | "
                f"{r['dwell_s']:g} | {_site_action_cell(r)} | {r['photos_per_hour']:.1f} |"
            )
        L += [
            "",
            "dwell: the hover at each visit, after the arrival (a visit counts at arrival, docs/MODEL.md §2); "
            "photos / h: photos x visits per loop / loop period.",
        ]
    L += [
        "",
        "## Failures",
        "",
    ]
    if data["failures"]:
        L += ["| UAV | what | required (s) | actual (s) | overdue (s) |", "|---:|---|---:|---:|---:|"]
        for f in data["failures"]:
            L.append(f"| {f['uav']} | {f['what']} | {_f(f['required_s'])} | {_f(f['actual_s'])} | {_f(f['overdue_s'])} |")
    else:
        L.append("None: every period (and the endurance, if given) is met.")
    if data.get("warnings"):
        L += ["", "## Warnings", ""]
        L += [f"- {w}" for w in data["warnings"]]
    L += ["", f"## Timing model: {fl['timing_model']}", ""]
    L += _timing_lines(fl["timing"])
    return "\n".join(L) + "\n"


def _speed_swap_row(data: dict[str, Any]) -> str:
    """The fleet's speed and swap time: its one value each, or with a roster whose UAVs differ, their range."""
    fl = data["fleet"]
    if not data.get("bases"):
        return f"| speed / swap time | {fl['speed_mps']:g} m/s / {fl['swap_s']:g} s |"
    cells = []
    for key, rng, unit, whose in (("speed_mps", "speed_range_mps", "m/s", "UAV"), ("swap_s", "swap_range_s", "s", "base")):
        lo, hi = fl[rng]
        cells.append(f"{lo:g} {unit}" if fl[key] is not None else f"{lo:g}-{hi:g} {unit} (per {whose})")
    return f"| speed / swap time | {cells[0]} / {cells[1]} |"


def _bases_cell(data: dict[str, Any]) -> str:
    def uavs(ids: list[int]) -> str:
        return "no UAV" if not ids else f"UAV{'s' if len(ids) > 1 else ''} {', '.join(map(str, ids))}"

    return f"{len(data['bases'])}: " + ", ".join(f"{b['id']} ({uavs(b['uavs'])})" for b in data["bases"])


def _bases_table(data: dict[str, Any]) -> list[str]:
    """The roster's per-base summary (issue 27): position, places, swap time, its UAVs, the sites they serve, the
    worst slack among them."""
    L = [
        "",
        "## Bases",
        "",
        "| base | lat, lon | max UAVs | swap (s) | UAVs | sites | worst slack (s) |",
        "|---|---|---:|---:|---|---|---:|",
    ]
    for b in data["bases"]:
        worst = "–" if b["worst_slack_s"] is None else f"{_f(b['worst_slack_s'])} (UAV {b['worst_slack_uav']})"
        L.append(
            f"| {b['id']} | {b['lat']:.7f}, {b['lon']:.7f} | {'–' if b['max_uavs'] is None else b['max_uavs']} | "
            f"{b['swap_s']:g} | {', '.join(map(str, b['uavs'])) or '–'} | "
            f"{_sites_cell(b)} | {worst} |"
        )
    L += [
        "",
        "max UAVs: the places at the base (–: not limited); swap: its battery-swap time; worst slack: the smallest of its UAVs'.",
    ]
    return L


def _sites_cell(b: dict[str, Any]) -> str:
    """ "3: 4, 5, 6": how many sites the base's UAVs serve, and which."""
    return f"{b['n_sites']}: {_ids(b['sites'])}" if b["sites"] else "0"


def airspace_text(a: dict[str, Any]) -> str:
    """The airspace row of the report: "3 zones (2 keep-out, 1 keep-in), 1 rally point; 1 of the 8 legs of a cycle
    flies around a zone, 24 m longer (+3.2 % on that leg)"."""

    def n(k: int, what: str) -> str:
        return f"{k} {what}{'s' if k != 1 else ''}"

    head = f"{n(a['zones'], 'zone')} ({a['keep_out']} keep-out, {1 if a['keep_in'] else 0} keep-in)" if a["zones"] else "no zones"
    if a["rally_points"]:
        head += f", {n(a['rally_points'], 'rally point')}"
    if not a["zones"]:
        return head
    k, legs = a["detour_legs"], a["legs"]
    if not k:
        return head + f"; all {legs} legs of a cycle fly straight"
    verb = "flies" if k == 1 else "fly"
    those = "that leg" if k == 1 else "those legs"
    return head + (
        f"; {k} of the {legs} legs of a cycle {verb} around a zone, {a['extra_m']:.0f} m longer (+{a['extra_pct']:.1f} % on {those})"
    )


def _steps_cell(data: dict[str, Any]) -> str:
    fl = data["fleet"]
    if fl.get("steps_mode") != "per-uav":
        return str(fl["steps"])
    return f"at most {fl['steps']}, per UAV ({', '.join(str(u['steps']) for u in data['uavs'])})"


def write_report(path: str | Path, text: str) -> Path:
    return atomic_write_text(path, text)


# --------------------------------------------------------------------------- plots


def pyplot_agg():
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_png(fig) -> bytes:
    """A figure as PNG bytes (closed afterwards)."""
    plt = pyplot_agg()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _site_action_short(scenario, nid: int) -> str:
    """A site's dwell and action for a map label ("10s photo"), "" for a site without actions."""
    n = scenario.node(nid)
    if not n.has_actions:
        return ""
    dwell = n.hold_s(float(getattr(scenario.timing, "dwell_s", 0.0) or 0.0))
    act = "" if n.action_kind == "none" else " " + n.action_kind + (f" x{n.photo_count}" if n.photo_count > 1 else "")
    return f"{dwell:g}s{act}"


def _site_label(scenario, nid: int) -> str:
    """A site's name when it has one, else its id."""
    name = scenario.node(nid).name
    return name if name else str(nid)


ALLOC_STEP_NUMBERS_MAX = 60  # above this many sites the map shows arrows only (numbers would cover it)
ALLOC_LABELS_MAX = 80  # above this many sites only failing sites are labelled


def allocation_figure(plan, scenario, sim=None):
    """The allocation map as a matplotlib figure (``plot_allocation`` renders it).

    Sites coloured by UAV and labelled by name (else id) with their period; each UAV's route with
    arrows along every leg and, up to ``ALLOC_STEP_NUMBERS_MAX`` sites, the step number at each
    leg's middle; sites that miss their period (in the plan, or in ``sim``) ringed in red.
    """
    plt = pyplot_agg()
    n_nodes = sum(len(u.nodes) for u in plan.uavs)
    side = 9 if n_nodes <= 60 else min(18, 9 + (n_nodes - 60) / 20)
    fig, ax = plt.subplots(figsize=(side, side * 8 / 9))
    numbers = n_nodes <= ALLOC_STEP_NUMBERS_MAX
    labels = n_nodes <= ALLOC_LABELS_MAX
    late = {f.node for f in plan.failures if f.node is not None}
    if sim is not None:
        late |= {v.node for v in sim.violations}
    ratio = {nid: u.max_revisit_s[nid] / scenario.node(nid).period_s for u in plan.uavs for nid in u.nodes}
    named_late = set(sorted(late, key=lambda n: -ratio[n])[: ALLOC_LABELS_MAX // 2])  # the worst, when there are many
    from uavplan.analysis.paths import route_legs_xy

    _draw_airspace(ax, scenario)
    for u in plan.uavs:
        c = uav_colour(u.id)
        xy = scenario.positions_xy(u.route, uav_id=u.id)  # row 0: the UAV's pad (the base without pads)
        _draw_route(ax, route_legs_xy(scenario, u.id, u.route), c, numbers)
        if scenario.pad_layout != "base":
            ax.scatter([xy[0, 0]], [xy[0, 1]], marker="^", s=70, color=c, edgecolor="black", linewidth=1.0, zorder=7)
        _draw_sites(ax, u, scenario, c, n_nodes, {nid for nid in u.nodes if labels or nid in named_late})
    if late:
        lp = scenario.positions_xy(sorted(late))[1:]
        ax.scatter(
            lp[:, 0],
            lp[:, 1],
            s=180,
            facecolors="none",
            edgecolors="red",
            linewidths=1.8,
            zorder=5,
            label=f"misses its period ({len(late)} site{'s' if len(late) != 1 else ''})",
        )
    if scenario.multi:
        _draw_bases(ax, plan, scenario)
    else:
        ax.scatter([0], [0], marker="s", s=120, color="white", edgecolor="black", linewidth=1.5, zorder=6, label="base")
    ax.set_aspect("equal", adjustable="datalim")
    origin = f" {scenario.base.id!r}" if scenario.multi else ""  # a roster's plane: the first base's
    ax.set_xlabel(f"east (m from base{origin})")
    ax.set_ylabel(f"north (m from base{origin})")
    ax.grid(alpha=0.3)
    dev = _f(plan.max_deviation, ".3f")
    what = "labels: site: period" if labels else f"only the {len(named_late)} worst failing sites labelled"
    if scenario.has_site_actions and labels:
        what += ", dwell and action"
    photos = ""
    if scenario.has_site_actions:
        photos = f", {site_rows(plan, scenario)[1]:.0f} photos per hour"
    order = "arrows and numbers: visiting order" if numbers else "arrows: visiting order"
    ax.set_title(
        f"{plan.scenario_name}: allocation and routes ({what}; {order})\n"
        f"max deviation C_max − C_min = {dev}, C_max = {_f(plan.max_difficulty, '.3f')}{photos}"
    )
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2, fontsize=8, framealpha=0.9)
    return fig


def along(leg: np.ndarray, f: float) -> tuple[np.ndarray, np.ndarray]:
    """The point a fraction ``f`` of the way along the polyline ``leg`` (k, 2), and the unit course there."""
    d = np.diff(leg, axis=0)
    seg = np.hypot(d[:, 0], d[:, 1])
    total = float(seg.sum())
    if total <= 0:
        return leg[0].copy(), np.zeros(2)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    k = min(int(np.searchsorted(cum, f * total, side="right")) - 1, len(seg) - 1)
    while seg[k] <= 0 and k > 0:
        k -= 1
    t = (f * total - cum[k]) / seg[k] if seg[k] > 0 else 0.0
    return leg[k] + t * d[k], d[k] / max(float(seg[k]), 1e-9)


def _draw_route(ax, legs: list[np.ndarray], c, numbers: bool) -> None:
    """One UAV's closed route as flown, ``legs`` (each from its start through its corners to its end): its path, an
    arrow on each leg and, with ``numbers``, the step numbers."""
    path = np.vstack([legs[0][:1]] + [leg[1:] for leg in legs])
    ax.plot(path[:, 0], path[:, 1], "-", color=c, lw=1.2, alpha=0.55, zorder=1, gid="route")
    # visiting order: an arrowhead of fixed size at 60 % of every leg's length, its step number at 35 %
    at, unit = (np.array(v) for v in zip(*(along(leg, 0.6) for leg in legs)))
    mid = np.array([along(leg, 0.35)[0] for leg in legs])
    ax.quiver(
        at[:, 0],
        at[:, 1],
        unit[:, 0],
        unit[:, 1],
        color=c,
        angles="xy",
        pivot="middle",
        scale=60,
        width=0.0025,
        headwidth=5,
        headlength=6,
        headaxislength=5,
        alpha=0.9,
        zorder=2,
    )
    if numbers:
        for k, (mx, my) in enumerate(mid, start=1):
            ax.text(
                mx,
                my,
                str(k),
                fontsize=6,
                color=c,
                ha="center",
                va="center",
                zorder=2,
                bbox=dict(boxstyle="circle,pad=0.15", fc="white", ec=c, lw=0.5, alpha=0.85),
                gid="step",
            )


ZONE_RED = "#D62728"
ZONE_GREEN = "#2CA02C"


def _draw_airspace(ax, scenario) -> None:
    """The zones as drawn (keep-out filled translucent red, the keep-in area a green outline), each one's margin
    as the dashed outline the routes keep to, and the rally points as triangles; nothing without an airspace."""
    from matplotlib.patches import Polygon as PolygonPatch

    from uavplan.analysis.paths import zone_outlines

    air = scenario.airspace
    if air is None:
        return
    seen: set[str] = set()

    def once(label: str) -> str:
        if label in seen:
            return "_nolegend_"
        seen.add(label)
        return label

    for z, drawn, margins in zone_outlines(scenario):
        out = z.kind == "keep-out"
        colour = ZONE_RED if out else ZONE_GREEN
        ax.add_patch(
            PolygonPatch(
                drawn,
                closed=True,
                facecolor=colour if out else "none",
                alpha=0.25 if out else 1.0,
                edgecolor="none" if out else colour,
                lw=1.6,
                zorder=0,
                label=once("keep-out zone" if out else "keep-in area"),
                gid="zone",
            )
        )
        if out:  # a crisp edge over the translucent fill
            ax.add_patch(PolygonPatch(drawn, closed=True, facecolor="none", edgecolor=colour, lw=1.2, zorder=0))
        for ring in margins:
            ax.add_patch(
                PolygonPatch(
                    ring,
                    closed=True,
                    facecolor="none",
                    edgecolor=colour,
                    lw=0.9,
                    ls="--",
                    zorder=0,
                    label=once("zone margin (no route crosses it)"),
                    gid="margin",
                )
            )
        if out:  # the name in the middle of a keep-out zone, in the top left corner of the keep-in area
            (cx, cy), ha, va = drawn.mean(axis=0), "center", "center"
        else:
            (cx, cy), ha, va = (drawn[:, 0].min(), drawn[:, 1].max()), "left", "bottom"
        ax.text(cx, cy, z.name, fontsize=7, color=colour, ha=ha, va=va, zorder=0, gid="zone-name")
    if air.rally:
        plane = scenario.plane
        pts = np.array([plane.to_local(r.lat, r.lon) for r in air.rally], dtype=float)
        ax.scatter(
            pts[:, 0],
            pts[:, 1],
            marker="v",
            s=90,
            facecolor="white",
            edgecolor=ZONE_GREEN,
            linewidth=1.8,
            zorder=6,
            label=f"rally point{'s' if len(pts) > 1 else ''}",
            gid="rally",
        )
    ax.autoscale_view()


def _draw_bases(ax, plan, scenario) -> None:
    """A roster's bases (issue 27): each a white square labelled with its id, ringed in the colours of the plan's
    UAVs that fly from it (innermost the first), one legend entry for them all."""
    from uavplan.analysis.bases import base_records

    for k, b in enumerate(base_records(scenario, [u.id for u in plan.uavs])):
        x, y = b["east_m"], b["north_m"]
        for j, uid in enumerate(b["uavs"]):
            ax.scatter(
                [x],
                [y],
                marker="s",
                s=120 + 150 * (j + 1),
                facecolors="none",
                edgecolors=uav_colour(uid),
                linewidths=2.2,
                zorder=6,
                gid="base-ring",
            )
        ax.scatter(
            [x],
            [y],
            marker="s",
            s=120,
            color="white",
            edgecolor="black",
            linewidth=1.5,
            zorder=6,
            label="base (ringed in its UAVs' colours)" if k == 0 else "_nolegend_",
            gid="base",
        )
        ax.annotate(
            b["id"],
            (x, y),
            xytext=(-10, -8 - 4 * len(b["uavs"])),
            textcoords="offset points",
            ha="right",
            va="top",
            fontsize=9,
            fontweight="bold",
            zorder=7,
            gid="base-name",
            bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="black", lw=0.6, alpha=0.9),
        )


def _draw_sites(ax, u, scenario, c, n_nodes: int, labelled: set[int]) -> None:
    """One UAV's sites in its colour (the legend entry names its figures), the ``labelled`` ones with name and period."""
    small = n_nodes > 25
    pts = scenario.positions_xy(u.nodes)[1:]
    ax.scatter(
        pts[:, 0],
        pts[:, 1],
        s=46 if n_nodes <= 100 else 22,
        color=c,
        edgecolor="black",
        linewidth=0.5,
        zorder=3,
        label=f"{uav_label(scenario, u.id)}: {len(u.nodes)} sites, S = {u.flight_time_s:.0f} s, C = {_f(u.difficulty, '.2f')}",
    )
    for nid, (x, y) in zip(u.nodes, pts):
        if nid not in labelled:
            continue
        T = scenario.node(nid).period_s
        name = _site_label(scenario, nid)
        acts = _site_action_short(scenario, nid)  # issue 26: dwell and action ("" without actions)
        ax.annotate(
            (f"{name}\n{T:g}s" if not small else f"{name}: {T:g}s")
            + (f"\n{acts}" if acts and not small else f" {acts}" if acts else ""),
            (x, y),
            xytext=(4, 4),
            textcoords="offset points",
            fontsize=6.5 if small else 8,
            zorder=4,
            gid="site",
        )


def plot_allocation(plan, scenario, sim=None) -> bytes:
    """Map of the plan: sites coloured by UAV with their periods, routes with their visiting order, the base."""
    return figure_png(allocation_figure(plan, scenario, sim))


def plot_revisits(plan, scenario, sim=None) -> bytes:
    """Longest revisit (bars) vs period (black marks) per node, grouped by UAV (paper Fig. 6(b), 9(b,c))."""
    plt = pyplot_agg()
    order = [(u.id, nid) for u in plan.uavs for nid in u.nodes]
    n = len(order)
    fig, ax = plt.subplots(figsize=(max(8, 0.26 * n + 2), 5))
    x = np.arange(n)
    R = np.array([sim.max_revisit_s[nid] if sim is not None else plan.uav(uid).max_revisit_s[nid] for uid, nid in order])
    T = np.array([scenario.node(nid).period_s for _, nid in order])
    cols = [uav_colour(uid) for uid, _ in order]
    ax.bar(x, R, color=cols, edgecolor="black", linewidth=0.4, width=0.75)
    ax.scatter(x, T, marker="_", s=200, color="black", linewidth=2, zorder=3, label="period T (the limit)")
    late = R > T + 1e-9
    if late.any():
        ax.scatter(x[late], R[late], marker="x", color="red", s=50, zorder=4, label="overdue")
    ax.set_xticks(x)
    ax.set_xticklabels([str(nid) for _, nid in order], fontsize=7 if n > 30 else 9, rotation=90 if n > 30 else 0)
    ax.set_xlabel("node id (grouped by UAV)")
    ax.set_ylabel("seconds")
    src = f"simulated, {sim.cycles} cycles, swap delay {sim.swap_delay}" if sim is not None else "evaluated"
    ax.set_title(f"{plan.scenario_name}: longest revisit vs period per node ({src})")
    from matplotlib.patches import Patch

    handles, _ = ax.get_legend_handles_labels()
    handles += [Patch(color=uav_colour(u.id), label=f"{uav_label(scenario, u.id)} longest revisit") for u in plan.uavs]
    ax.legend(handles=handles, fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.set_ylim(0, max(R.max(), T.max()) * 1.12)
    ax.grid(axis="y", alpha=0.3)
    return figure_png(fig)


def plot_history(plan) -> bytes:
    """Maximum deviation over the allocator's iterations (paper Figure 10)."""
    plt = pyplot_agg()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    h = np.array(plan.history, dtype=float)
    if len(h) == 0:
        ax.text(
            0.5,
            0.5,
            "this plan has no allocation history\n(routes given by hand, or one UAV)",
            ha="center",
            va="center",
            transform=ax.transAxes,
            fontsize=12,
        )
        ax.set_xticks([])
        ax.set_yticks([])
    else:
        it = np.arange(len(h))
        fin = np.isfinite(h)
        ax.plot(it[fin], h[fin], "o-", color=PALETTE[0], label="C_max − C_min of the iteration")
        best = np.minimum.accumulate(np.where(fin, h, np.inf))
        okb = np.isfinite(best)
        ax.step(it[okb], best[okb], where="post", color=PALETTE[3], ls="--", lw=1, label="lowest so far")
        if math.isfinite(plan.max_deviation):
            # The allocator ranks feasibility first, so the chosen plan need not be the lowest point.
            ax.axhline(
                plan.max_deviation,
                color=PALETTE[2],
                lw=2,
                alpha=0.8,
                label=f"chosen plan: {plan.max_deviation:.3f} (every UAV feasible first, then lowest)",
            )
        if (~fin).any():
            top = h[fin].max() * 1.1 if fin.any() else 1.0
            ax.scatter(it[~fin], np.full((~fin).sum(), top), marker="^", color="red", label="some UAV infeasible (C = inf)")
        ax.set_xlabel("iteration (0 = ordinary K-means, then re-weighting and transfer rounds)")
        ax.set_ylabel("max deviation C_max − C_min")
        ax.set_xticks(it if len(it) <= 30 else np.arange(0, len(it), max(1, len(it) // 15)))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    ax.set_title(f"{plan.scenario_name}: balancing history ({plan.algorithm})")
    return figure_png(fig)


TIMELINE_LEGEND_MAX = 15  # sites per UAV named in a legend; above, only the tightest few are labelled on their line
TIMELINE_TIGHTEST = 3
# Site lines of one panel: 10 qualitative colours (matplotlib's tab10) times 4 line styles, so that
# no two of up to 40 sites look alike, and sites next to each other in a route differ in colour.
# (A continuous colour map made neighbouring sites' lines indistinguishable.)
TIMELINE_STYLES = ("-", "--", ":", "-.")


def timeline_style(j: int) -> tuple[str, str]:
    """(colour, line style) of the ``j``-th site line of a timeline panel."""
    plt = pyplot_agg()
    colours = plt.get_cmap("tab10").colors
    col = colours[j % len(colours)]
    return "#%02x%02x%02x" % tuple(round(255 * c) for c in col[:3]), TIMELINE_STYLES[(j // len(colours)) % len(TIMELINE_STYLES)]


def timelines_figure(plan, scenario, sim, cycles_shown: int = TIMELINE_CYCLES):
    """Per UAV (one panel each): each site's waiting time / period over the first ``cycles_shown`` cycles.

    Every line is labelled: by a legend (name, else id) up to ``TIMELINE_LEGEND_MAX`` sites per UAV,
    else the ``TIMELINE_TIGHTEST`` closest to their period are labelled at their peak. Violations
    are marked with a red x where the site went overdue.
    """
    plt = pyplot_agg()
    N = len(plan.uavs)
    fig, axes = plt.subplots(N, 1, figsize=(11, 2.6 * N + 0.8), squeeze=False)
    for ax, u in zip(axes[:, 0], plan.uavs):
        _timeline_panel(ax, u, scenario, sim, cycles_shown)
    axes[-1, 0].set_xlabel(
        "time since the start of the mission (s); grey: battery swap; red dashed: the period "
        "(red band: overdue, x: a site goes overdue)"
    )
    fig.suptitle(
        f"{plan.scenario_name}: waiting time of every site (one line per site), first {min(cycles_shown, sim.cycles)} "
        f"of {sim.cycles} simulated cycles, swap delay {sim.swap_delay}",
        fontsize=11,
    )
    fig.tight_layout()
    return fig


def _timeline_panel(ax, u, scenario, sim, cycles_shown: int) -> None:
    """UAV ``u``'s panel: a waiting-time line per site, the swaps in grey, the period line and its violations."""
    from uavplan.analysis.simulate import waiting_curve

    us = sim.uav(u.id)
    k = min(cycles_shown, sim.cycles)
    end = us.cycle_starts_s[k] if k < sim.cycles else us.horizon_s
    peaks = []
    for j, nid in enumerate(u.nodes):
        T = sim.period_s[nid]
        xs, ys = waiting_curve(sim.visits[nid], us.horizon_s)
        keep = xs <= end + 1e-9
        col, ls = timeline_style(j)
        ax.plot(xs[keep], ys[keep] / T, lw=1.1, ls=ls, color=col, alpha=0.9, label=_site_label(scenario, nid))
        if keep.any():
            i = int(np.argmax(ys[keep]))
            peaks.append((float(ys[keep][i] / T), float(xs[keep][i]), nid, col))
    for c in range(k):
        land = us.cycle_starts_s[c] + us.flight_time_s
        nxt = us.cycle_starts_s[c + 1] if c + 1 < len(us.cycle_starts_s) else land
        ax.axvspan(land, min(nxt, end), color="grey", alpha=0.2, lw=0)
    ax.axhline(1.0, color="red", lw=1.2, ls="--")
    viol = [v for v in sim.violations if v.uav == u.id and v.time_s <= end]
    if viol:
        _mark_violations(ax, viol, scenario)
    ax.set_xlim(0, end)
    top = max(1.15, ax.get_ylim()[1])
    ax.axhspan(1.0, top, color="red", alpha=0.08, lw=0)  # above the line: overdue
    ax.set_ylim(0, top)
    ax.set_ylabel("wait / period")
    ax.set_title(
        f"{uav_label(scenario, u.id)}: {len(u.nodes)} sites, slack {us.slack_s:.0f} s"
        + (f", swap {scenario.for_uav(u.id).fleet.swap_s:g} s" if scenario.multi else "")
        + (f", {sum(1 for v in sim.violations if v.uav == u.id)} violation(s)" if sim.violations else ""),
        fontsize=10,
        loc="left",
    )
    if len(u.nodes) <= TIMELINE_LEGEND_MAX:
        ax.legend(
            loc="upper left",
            bbox_to_anchor=(1.0, 1.0),
            fontsize=7,
            ncol=1 if len(u.nodes) <= 8 else 2,
            title="site",
            title_fontsize=7,
            framealpha=0.9,
        )
    else:
        for ratio, x, nid, col in sorted(peaks, reverse=True)[:TIMELINE_TIGHTEST]:
            ax.annotate(
                f"{_site_label(scenario, nid)} ({ratio:.2f})",
                (x, ratio),
                xytext=(3, 3),
                textcoords="offset points",
                fontsize=7,
                color=col,
                gid="site",
            )
    ax.grid(alpha=0.3)


def _mark_violations(ax, viol, scenario) -> None:
    """A red x where a site goes overdue; the first sites to do so named, staggered so no two overlap."""
    ax.scatter(
        [v.time_s for v in viol],
        [1.0] * len(viol),
        marker="x",
        color="red",
        s=40,
        zorder=5,
        label=f"overdue ({len(viol)})",
    )
    first: dict[int, float] = {}
    for v in viol:
        first.setdefault(v.node, v.time_s)
    for row, (nid, t) in enumerate(list(first.items())[:TIMELINE_TIGHTEST]):  # staggered: never on top of each other
        ax.annotate(
            _site_label(scenario, nid),
            (t, 1.0),
            xytext=(2, 5 + 9 * row),
            textcoords="offset points",
            fontsize=7,
            color="red",
            gid="violation",
        )


def plot_timelines(plan, scenario, sim, cycles_shown: int = TIMELINE_CYCLES) -> bytes:
    """Per UAV: each site's waiting time / period over the first ``cycles_shown`` cycles of ``sim``."""
    return figure_png(timelines_figure(plan, scenario, sim, cycles_shown))


def render_plots(plan, scenario, sim) -> dict[str, bytes]:
    """All four PNGs in memory: {file name: bytes}."""
    return {
        "allocation.png": plot_allocation(plan, scenario, sim),
        "revisits.png": plot_revisits(plan, scenario, sim),
        "history.png": plot_history(plan),
        "timelines.png": plot_timelines(plan, scenario, sim),
    }


def write_plots(plots: dict[str, bytes], outdir: str | Path) -> list[Path]:
    """Write rendered PNGs into ``outdir`` atomically (rendered first, so a failure writes nothing)."""
    outdir = Path(outdir)
    return [atomic_write_bytes(outdir / name, data) for name, data in plots.items()]


__all__ = [
    "PLOT_FILES",
    "allocation_figure",
    "plot_allocation",
    "plot_history",
    "plot_revisits",
    "plot_timelines",
    "timelines_figure",
    "render_plots",
    "report_data",
    "report_markdown",
    "write_plots",
    "write_report",
]
