"""After-action review: the flown revisit times of a watch's event log against the plan."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from uavplan.errors import UavplanError


def read_event_log(path: str | Path) -> list[dict]:
    """The events of a `uavplan watch` log (JSON lines); ``UavplanError`` naming the file and line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UavplanError(f"{path}: no such file (the event log `uavplan watch` writes)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UavplanError(f"{path}: cannot read: {exc}") from None
    out = []
    for i, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            e = json.loads(line)
        except json.JSONDecodeError as exc:
            if i == len(text.splitlines()):
                break  # the last line of a log cut off mid-write
            raise UavplanError(f"{path}: line {i}: not JSON ({exc.msg})") from None
        if not isinstance(e, dict) or "event" not in e:
            raise UavplanError(f'{path}: line {i}: not a watch event (no "event" key)')
        out.append(e)
    return out


def flown_table(events: list[dict], plan, scenario) -> dict[str, Any]:
    """Per site: planned longest revisit (plan.json) and period vs the flown gaps between the logged visits."""
    planned: dict[int, float] = {}
    owner: dict[int, int] = {}
    for u in plan.uavs:
        for n, v in u.max_revisit_s.items():
            planned[int(n)] = float(v)
            owner[int(n)] = u.id
    ground = _ground_spans(events)
    visits: dict[int, list[tuple[float, int]]] = {}
    for e in events:
        if e.get("event") == "visit" and isinstance(e.get("site"), int) and isinstance(e.get("t"), (int, float)):
            visits.setdefault(e["site"], []).append((float(e["t"]), int(e.get("uav") or 0)))
    rows = []
    for n in scenario.nodes:
        ts = sorted(visits.get(n.id, []))
        gaps = [b[0] - a[0] for a, b in zip(ts, ts[1:])]
        late = [g - n.period_s for g in gaps if g > n.period_s]
        # A late gap across a ground wait (a slow battery swap, a held vehicle) of the UAV that ended it, or in flight.
        across = [
            b[0] - a[0] - n.period_s
            for a, b in zip(ts, ts[1:])
            if b[0] - a[0] > n.period_s and _overlaps(ground.get(b[1], ()), a[0], b[0])
        ]
        rows.append(
            {
                "site": n.id,
                "name": n.name,
                "period_s": float(n.period_s),
                "planned_uav": owner.get(n.id),
                "planned_max_revisit_s": planned.get(n.id),
                "visits": len(ts),
                "by_uavs": sorted({u for _, u in ts}),
                "flown_max_gap_s": round(max(gaps), 2) if gaps else None,
                "flown_mean_gap_s": round(sum(gaps) / len(gaps), 2) if gaps else None,
                "late_gaps": len(late),
                "worst_late_s": round(max(late), 2) if late else 0.0,
                "late_across_ground": len(across),
                "late_in_flight": len(late) - len(across),
            }
        )
    alarms: dict[str, int] = {}
    for e in events:
        if e.get("event") == "alarm":
            alarms[str(e.get("kind"))] = alarms.get(str(e.get("kind")), 0) + 1
    replans = [e for e in events if e.get("event") == "replan" and e.get("step") in ("done", "refused", "failed", "declined")]
    start = next((e["t"] for e in events if e.get("event") == "start"), None)
    stop = next((e["t"] for e in reversed(events) if e.get("event") == "stop"), None)
    return {
        "sites": rows,
        "alarms": alarms,
        "replans": [{"step": e.get("step"), "message": e.get("message")} for e in replans],
        "watched_s": None if start is None or stop is None else round(stop - start, 1),
        "ok": all(r["late_gaps"] == 0 for r in rows) and not alarms.get("overdue"),
    }


GROUND_STATES = ("swap", "ground")  # the watch's vehicle states on the ground between sorties


def _ground_spans(events: list[dict]) -> dict[int, list[tuple[float, float]]]:
    """Per UAV, the (start, end) watch times it spent on the ground between sorties, from its state events."""
    spans: dict[int, list[tuple[float, float]]] = {}
    since: dict[int, float] = {}
    end = max((float(e["t"]) for e in events if isinstance(e.get("t"), (int, float))), default=0.0)
    for e in events:
        if e.get("event") != "state" or not isinstance(e.get("uav"), int) or not isinstance(e.get("t"), (int, float)):
            continue
        u, t = e["uav"], float(e["t"])
        if e.get("state") in GROUND_STATES:
            since.setdefault(u, t)
        elif u in since:
            spans.setdefault(u, []).append((since.pop(u), t))
    for u, t in since.items():
        spans.setdefault(u, []).append((t, end))
    return spans


def _overlaps(spans, a: float, b: float) -> bool:
    return any(s < b and e > a for s, e in spans)


def _n(v: float | None, nd: int = 1) -> str:
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{nd}f}"


def flown_markdown(table: dict[str, Any]) -> str:
    """The flown-vs-planned table as Markdown."""
    lines = [
        "## Flown vs planned revisits",
        "",
        "| site | name | period (s) | planned max (s) | flown max (s) | flown mean (s) | visits | by UAV | late gaps "
        "(across a ground wait / in flight) | worst late (s) |",
        "|---:|---|---:|---:|---:|---:|---:|---|---:|---:|",
    ]
    for r in table["sites"]:
        split = f" ({r['late_across_ground']} / {r['late_in_flight']})" if r["late_gaps"] else ""
        lines.append(
            f"| {r['site']} | {r['name']} | {_n(r['period_s'], 0)} | {_n(r['planned_max_revisit_s'])} | {_n(r['flown_max_gap_s'])} | "
            f"{_n(r['flown_mean_gap_s'])} | {r['visits']} | {', '.join(map(str, r['by_uavs'])) or '–'} | "
            f"{r['late_gaps']}{split} | {_n(r['worst_late_s'])} |"
        )
    lines.append("")
    if table["watched_s"] is not None:
        lines.append(f"watched {table['watched_s']:.0f} s (watch clock)")
    lines.append("alarms: " + (", ".join(f"{k} {v}" for k, v in sorted(table["alarms"].items())) or "none"))
    for rp in table["replans"]:
        lines.append(f"replan {rp['step']}: {rp['message']}")
    ground = sum(r["late_across_ground"] for r in table["sites"])
    flight = sum(r["late_in_flight"] for r in table["sites"])
    if ground or flight:
        lines.append(
            f"late gaps: {ground} across a ground wait (a swap or hold took longer than planned: the crew's side), "
            f"{flight} in flight (slower legs than the timing model: wind, speed, the model)"
        )
    lines.append("every flown revisit within its period" if table["ok"] else "SOME SITES WERE REVISITED LATE (see late gaps)")
    return "\n".join(lines) + "\n"


def plot_flown(table: dict[str, Any], title: str = "") -> bytes:
    """PNG: per site, the planned longest revisit and the flown longest gap (bars) against the
    period (black marks); a site whose flown gap exceeded its period is crossed in red."""
    import numpy as np

    from uavplan.analysis.report import figure_png, pyplot_agg

    plt = pyplot_agg()
    rows = table["sites"]
    n = len(rows)
    fig, ax = plt.subplots(figsize=(max(8, 0.4 * n + 2), 5))
    x = np.arange(n)
    nan = float("nan")
    planned = np.array([nan if r["planned_max_revisit_s"] is None else r["planned_max_revisit_s"] for r in rows], dtype=float)
    flown = np.array([nan if r["flown_max_gap_s"] is None else r["flown_max_gap_s"] for r in rows], dtype=float)
    period = np.array([r["period_s"] for r in rows], dtype=float)
    w = 0.38
    ax.bar(x - w / 2, planned, width=w, color="#9ecae1", edgecolor="black", linewidth=0.4, label="planned longest revisit")
    ax.bar(x + w / 2, flown, width=w, color="#3182bd", edgecolor="black", linewidth=0.4, label="flown longest gap")
    ax.scatter(x, period, marker="_", s=250, color="black", linewidth=2, zorder=3, label="period (the limit)")
    late = np.nan_to_num(flown, nan=0.0) > period + 1e-9
    if late.any():
        ax.scatter(x[late] + w / 2, flown[late], marker="x", color="red", s=60, zorder=4, label="flown late")
    unseen = np.isnan(flown)
    if unseen.any():
        ax.scatter(
            x[unseen] + w / 2,
            np.zeros(int(unseen.sum())),
            marker="^",
            color="grey",
            s=40,
            zorder=4,
            label="fewer than two visits logged",
        )
    ax.set_xticks(x)
    ax.set_xticklabels([str(r["site"]) for r in rows], fontsize=7 if n > 30 else 9, rotation=90 if n > 30 else 0)
    ax.set_xlabel("site")
    ax.set_ylabel("seconds")
    ax.set_title(title or "flown vs planned revisits")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    top = np.nanmax(np.concatenate([planned, flown, period]))
    ax.set_ylim(0, (top if np.isfinite(top) else 1.0) * 1.12)
    ax.grid(axis="y", alpha=0.3)
    return figure_png(fig)
