"""What `uavplan evaluate` and `uavplan route` share: node-id lists, the route table, its JSON, its verdict line."""

from __future__ import annotations

import math

from uavplan.errors import RouteError
from uavplan.model.evaluate import PathEval, RouteProblem


def parse_ids(text: str, what: str) -> list[int]:
    """'1,2, 3' -> [1, 2, 3]; a clear error for anything else."""
    out = []
    for k, tok in enumerate(text.split(","), start=1):
        tok = tok.strip()
        try:
            out.append(int(tok))
        except ValueError:
            raise RouteError(f"{what}: item {k} must be a node id (integer), got {tok!r}") from None
    return out


def _num(v: float):
    return None if not math.isfinite(v) else v


def eval_json(problem: RouteProblem, ev: PathEval) -> dict:
    """The ``--json`` object of evaluate (route shares its keys)."""
    ids = problem.node_ids
    return {
        "route": problem.route_from_path(ev.path),
        "flight_time_s": ev.flight_time_s,
        "loop_period_s": ev.loop_period_s,
        "max_revisit_s": {str(i): r for i, r in zip(ids, ev.max_revisit_s)},
        "waiting_factors": {str(i): v for i, v in zip(ids, ev.waiting_factors)},
        "mean_waiting_factor": ev.mean_waiting_factor,
        "variance_waiting_factor": ev.variance_waiting_factor,
        "difficulty": _num(ev.difficulty),
        "overdue_penalty": ev.overdue_penalty,
        "objective": _num(ev.objective),
        "feasible": ev.feasible,
    }


def eval_table(problem: RouteProblem, ev: PathEval) -> str:
    """A readable report of one path: totals, then one row per node."""
    lines = []
    route = problem.route_from_path(ev.path)
    lines.append("route        base " + " ".join(map(str, route)) + " base")
    lines.append(f"flight time  S = {ev.flight_time_s:.1f} s   loop period S + swap = {ev.loop_period_s:.1f} s")
    C = "inf" if math.isinf(ev.difficulty) else f"{ev.difficulty:.6f}"
    lines.append(
        f"waiting      mean V = {ev.mean_waiting_factor:.6f}   variance = {ev.variance_waiting_factor:.6f}   difficulty C = {C}"
    )
    J = "inf" if math.isinf(ev.objective) else f"{ev.objective:.6f}"
    lines.append(f"penalty      W = {ev.overdue_penalty:g}   objective ({problem.objective}) J = {J}")
    lines.append(f"feasible     {'yes' if ev.feasible else 'NO'}")
    lines.append("")
    # "margin": period minus longest revisit, per node. "slack" is kept for the swap delay a UAV absorbs.
    lines.append(f"{'node':>6} {'period s':>9} {'revisit s':>10} {'margin s':>9} {'f_K s':>8} {'V':>9}  ok")
    for j, nid in enumerate(problem.node_ids):
        T = float(problem.period_s[j])
        R = ev.max_revisit_s[j]
        ok = R <= float(problem.deadline_s[j]) + 1e-9
        lines.append(
            f"{nid:>6} {T:>9.1f} {R:>10.1f} {T - R:>9.1f} {ev.f_k_s[j]:>8.1f} {ev.waiting_factors[j]:>9.4f}  {'ok' if ok else 'LATE'}"
        )
    if problem.endurance_s is not None:
        lines.append("")
        lines.append(f"endurance    {ev.flight_time_s:.1f} s of {problem.endurance_s:g} s")
    return "\n".join(lines) + "\n"


def route_verdict(problem, ev) -> str:
    """One line: which nodes' periods (or the endurance) the route misses."""
    late = [nid for j, nid in enumerate(problem.node_ids) if ev.max_revisit_s[j] > problem.deadline_s[j] + 1e-9]
    parts = []
    if late:
        parts.append(f"node(s) {', '.join(map(str, late[:10]))}{' …' if len(late) > 10 else ''} miss their period")
    if problem.endurance_s is not None and ev.flight_time_s > problem.endurance_s + 1e-9:
        parts.append(f"flight time {ev.flight_time_s:.1f} s exceeds the endurance {problem.endurance_s:g} s")
    return "FAILED: the route is infeasible: " + "; ".join(parts or ["see the table without --quiet"])
