"""An event simulation of the whole fleet flying its loops: observed revisits, violations, slack.

This is a second, independent computation of what a plan promises. It does not call
``uavplan.model.evaluate``: it takes each UAV's step durations from the scenario's timing model
(``scenario.timing.bind(...).step_times``, so copter take-off/turn/landing overheads are
honoured exactly as the planner saw them), lays the cycles end to end with the battery swap
between them, and collects every visit as an event on an absolute clock.

Timeline of one UAV (docs/MODEL.md §2): cycle ``c`` starts at ``s_c`` (``s_0 = 0``), node visits happen at
``s_c + t_k`` (``t_k`` the arrival time of interior step ``k``), the UAV lands at ``s_c + S``, and
the next cycle starts at ``s_{c+1} = s_c + S + Δ + d_c`` where ``d_c ≥ 0`` is the extra delay at
swap ``c`` (``cycles − 1`` swaps in all). Every UAV starts its first cycle at ``t = 0``.

Start-of-mission transient (docs/MODEL.md §4): every node's waiting clock starts at 0 at ``t = 0``. The
first wait (``t = 0`` to the first visit) is reported as ``first_visit_s`` and checked against the
period, but it is not a revisit: ``max_revisit_s``/``mean_revisit_s`` are over visit-to-visit gaps,
so with no delays the longest one equals the evaluator's ``R_i`` (the wrap-around gap
``τ_1 + S + Δ − τ_m`` appears at every swap). The open wait after the last visit, up to the last
landing, is checked too (a node can go overdue before the end of the horizon).

Slack of a UAV: the largest extra delay at one battery swap it absorbs without any of its nodes
going overdue. A delay only stretches the wrap-around gaps, so ``slack = min_i (T_i − wrap_i)``
over its nodes; when a within-cycle gap already exceeds its period no delay is absorbable and the
slack is ``min_i (T_i − R_i)`` (negative). The simulation also measures it from the events (the
smallest margin ``T_i − gap`` of any gap that spans a swap, minus the delay at that swap) as
``observed_slack_s``; with no delays the two agree.

Everything here is pure: no files, no printing; randomness only through an ``rng`` argument.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from uavplan.options import NAMES, OptionNames
from uavplan.errors import SimulationError  # defined with the others; importable from here too (__all__)

# A gap may exceed its period by float rounding only (same tolerance as the evaluator's).
TIME_TOL_S = 1e-9
DEFAULT_CYCLES = 20
DELAY_KINDS = ("const", "uniform", "exp")


# --------------------------------------------------------------------------- swap delays


@dataclass(frozen=True)
class DelaySpec:
    """A distribution of the extra delay (s) at each battery swap.

    ``const:D`` (always D), ``uniform:A:B`` (uniform on [A, B]), ``exp:MEAN`` (exponential with
    that mean). Parse the CLI form with ``parse_delay_spec``.
    """

    kind: str
    params: tuple[float, ...]

    def __post_init__(self) -> None:
        if self.kind not in DELAY_KINDS:
            raise SimulationError(f"swap delay: kind must be one of {', '.join(DELAY_KINDS)}, got {self.kind!r}")
        want = {"const": 1, "uniform": 2, "exp": 1}[self.kind]
        if len(self.params) != want:
            raise SimulationError(f"swap delay {self.kind}: needs {want} number(s), got {len(self.params)}")
        for v in self.params:
            if not math.isfinite(v) or v < 0:
                raise SimulationError(f"swap delay {self.text}: values must be finite numbers >= 0, got {v:g}")
        if self.kind == "uniform" and self.params[1] < self.params[0]:
            raise SimulationError(f"swap delay {self.text}: the upper bound must not be below the lower bound")

    @property
    def text(self) -> str:
        return ":".join([self.kind, *(f"{v:g}" for v in self.params)])

    @property
    def random(self) -> bool:
        return self.kind != "const" and not (self.kind == "uniform" and self.params[0] == self.params[1])

    def sample(self, rng: np.random.Generator | None, shape) -> np.ndarray:
        """Delays of the given shape; ``rng`` is required for the random kinds."""
        if self.kind == "const":
            return np.full(shape, self.params[0], dtype=float)
        if rng is None:
            raise SimulationError(f"swap delay {self.text}: a random delay needs an rng (give a seed)")
        if self.kind == "uniform":
            return rng.uniform(self.params[0], self.params[1], size=shape)
        return rng.exponential(self.params[0], size=shape) if self.params[0] > 0 else np.zeros(shape)


def parse_delay_spec(text: str, names: OptionNames = NAMES) -> DelaySpec:
    """``"uniform:0:120"``, ``"exp:30"``, ``"const:20"`` (or a bare number, = const) -> ``DelaySpec``.

    A ``SimulationError`` names the spec as ``names.swap_delay`` says (the CLI: ``--swap-delay-s``)."""
    what = names.swap_delay
    if not isinstance(text, str) or not text.strip():
        raise SimulationError(f"{what}: expected const:D, uniform:A:B or exp:MEAN (seconds), got an empty value")
    s = text.strip()
    parts = [p.strip() for p in s.split(":")]
    kind = parts[0].lower()
    nums = parts[1:]
    if len(parts) == 1:
        kind, nums = "const", parts
    if kind not in DELAY_KINDS:
        raise SimulationError(
            f"{what} {s!r}: unknown distribution {parts[0]!r}; expected const:D, uniform:A:B or exp:MEAN (seconds)"
        )
    vals = []
    for tok in nums:
        try:
            vals.append(float(tok))
        except ValueError:
            raise SimulationError(f"{what} {s!r}: {tok!r} is not a number") from None
    want = {"const": 1, "uniform": 2, "exp": 1}[kind]
    if len(vals) != want:
        form = {"const": "const:D", "uniform": "uniform:A:B", "exp": "exp:MEAN"}[kind]
        raise SimulationError(f"{what} {s!r}: {kind} takes {want} number(s), as in {form}")
    for v in vals:
        if not math.isfinite(v) or v < 0:
            raise SimulationError(f"{what} {s!r}: delays must be finite numbers >= 0, got {v:g}")
    if kind == "uniform" and vals[1] < vals[0]:
        raise SimulationError(f"{what} {s!r}: uniform:A:B needs A <= B")
    return DelaySpec(kind, tuple(vals))


# --------------------------------------------------------------------------- one UAV's loop


@dataclass(frozen=True, eq=False)
class Loop:
    """One UAV's looping route as the simulator sees it (times from the timing model)."""

    uav: int
    nodes: tuple[int, ...]  # its node set G_n, plan order
    route: tuple[int, ...]  # interior steps (node ids)
    arrivals_s: np.ndarray  # (K-2,) arrival time of each interior step from the cycle's start
    flight_time_s: float  # S
    swap_s: float  # Δ
    period_s: dict[int, float]  # T_i

    @property
    def loop_period_s(self) -> float:
        return self.flight_time_s + self.swap_s

    def visit_offsets(self, node: int) -> np.ndarray:
        return self.arrivals_s[np.asarray(self.route) == node]

    def wrap_gap_s(self, node: int) -> float:
        """Last visit of a cycle -> first visit of the next, with no delay."""
        t = self.visit_offsets(node)
        return float(t[0] + self.loop_period_s - t[-1])

    def inner_gap_s(self, node: int) -> float:
        """The longest gap between two visits inside one cycle (0 for a node visited once)."""
        t = self.visit_offsets(node)
        return float(np.diff(t).max()) if len(t) > 1 else 0.0


def build_loops(plan, scenario) -> list[Loop]:
    """Each UAV's loop: step durations from ``scenario.timing`` (the same model the planner used), at its cruise altitude."""
    loops = []
    for u in plan.uavs:
        nodes = tuple(u.nodes)
        index = {nid: j for j, nid in enumerate(nodes, start=1)}
        path = np.asarray([[0, *(index[n] for n in u.route), 0]], dtype=np.int64)
        # Each UAV flies from its own pad at its own cruise altitude (altitude_m + (id − 1) · altitude_step_m),
        # as its mission does and as the planner timed it (RouteProblem.from_scenario).
        bound = scenario.bind_timing(nodes, uav_id=u.id)
        dt = np.asarray(bound.step_times(path), dtype=float)[0]
        t = np.concatenate([[0.0], np.cumsum(dt)])
        loops.append(
            Loop(
                uav=u.id,
                nodes=nodes,
                route=tuple(u.route),
                arrivals_s=t[1:-1].copy(),
                flight_time_s=float(t[-1]),
                swap_s=float(scenario.for_uav(u.id).swap_total_s),  # a roster's UAV: its base's swap (issue 27)
                period_s={n: float(scenario.node(n).period_s) for n in nodes},
            )
        )
    return loops


def loop_slack_s(loop: Loop) -> float:
    """Largest extra delay at one swap this UAV absorbs with no node overdue (see the module doc)."""
    inner_ok = all(loop.inner_gap_s(n) <= loop.period_s[n] + TIME_TOL_S for n in loop.nodes)
    if not inner_ok:
        return min(loop.period_s[n] - max(loop.inner_gap_s(n), loop.wrap_gap_s(n)) for n in loop.nodes)
    return min(loop.period_s[n] - loop.wrap_gap_s(n) for n in loop.nodes)


def loop_slack_node(loop: Loop) -> int:
    """The node that sets ``loop_slack_s``: the one with the least room before it goes overdue."""
    inner_ok = all(loop.inner_gap_s(n) <= loop.period_s[n] + TIME_TOL_S for n in loop.nodes)
    if not inner_ok:
        return min(loop.nodes, key=lambda n: loop.period_s[n] - max(loop.inner_gap_s(n), loop.wrap_gap_s(n)))
    return min(loop.nodes, key=lambda n: loop.period_s[n] - loop.wrap_gap_s(n))


def slack(plan, scenario) -> dict[int, float]:
    """Per UAV id, its slack (s): the largest extra delay at a battery swap it can absorb."""
    return {lp.uav: loop_slack_s(lp) for lp in build_loops(plan, scenario)}


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class Violation:
    """A node left unvisited longer than its period: overdue from ``time_s`` for ``overdue_s``."""

    node: int
    uav: int
    time_s: float  # when the node went overdue (last visit, or t = 0, + period)
    overdue_s: float  # how long it stayed overdue (to the next visit, or to the end of the horizon)
    gap_s: float  # the wait that broke the period
    visit_s: float | None  # the visit that ended it (None: still overdue at the end)


@dataclass(frozen=True)
class UavSim:
    id: int
    nodes: tuple[int, ...]
    flight_time_s: float
    loop_period_s: float
    slack_s: float  # from the loop's geometry (min over nodes of T − wrap gap)
    observed_slack_s: float  # from the simulated events (min margin of a gap across a swap, minus its delay)
    swap_delays_s: tuple[float, ...]  # the extra delay at each of the cycles − 1 swaps
    cycle_starts_s: tuple[float, ...]
    horizon_s: float  # last landing


@dataclass(frozen=True)
class SimulationResult:
    cycles: int
    swap_delay: str  # "none", or the spec / "given"
    period_s: dict[int, float]
    max_revisit_s: dict[int, float]  # longest visit-to-visit gap per node
    mean_revisit_s: dict[int, float]
    first_visit_s: dict[int, float]  # the start-of-mission wait (clock from 0 at t = 0)
    visits: dict[int, np.ndarray]  # node -> visit times (s)
    owner: dict[int, int]  # node -> UAV id
    violations: tuple[Violation, ...]
    uavs: tuple[UavSim, ...]

    @property
    def ok(self) -> bool:
        return not self.violations

    def needed_slack_s(self) -> float | None:
        """The slack that would have kept every violation of this run away: the largest swap delay drawn for a
        UAV with a violation, when every such UAV's own slack is below it (its swaps caused them). None when some
        violation happens with no delay to blame (the plan misses the period on its own)."""
        need = 0.0
        for uid in sorted({v.uav for v in self.violations}):
            u = self.uav(uid)
            worst = max(u.swap_delays_s, default=0.0)
            if worst <= 0 or u.slack_s < 0 or worst <= u.slack_s:
                return None
            need = max(need, worst)
        return need or None

    def uav(self, uav_id: int) -> UavSim:
        for u in self.uavs:
            if u.id == uav_id:
                return u
        raise KeyError(uav_id)

    def to_dict(self) -> dict[str, Any]:
        """The ``uavplan simulate --json`` object (node ids as string keys)."""
        return {
            "cycles": self.cycles,
            "swap_delay": self.swap_delay,
            "period_s": {str(k): v for k, v in self.period_s.items()},
            "max_revisit_s": {str(k): v for k, v in self.max_revisit_s.items()},
            "mean_revisit_s": {str(k): v for k, v in self.mean_revisit_s.items()},
            "first_visit_s": {str(k): v for k, v in self.first_visit_s.items()},
            "violations": [
                {
                    "node": v.node,
                    "uav": v.uav,
                    "time_s": v.time_s,
                    "overdue_s": v.overdue_s,
                    "gap_s": v.gap_s,
                    "visit_s": v.visit_s,
                }
                for v in self.violations
            ],
            "uavs": [
                {
                    "id": u.id,
                    "nodes": list(u.nodes),
                    "flight_time_s": u.flight_time_s,
                    "loop_period_s": u.loop_period_s,
                    "slack_s": u.slack_s,
                    "observed_slack_s": u.observed_slack_s,
                    "horizon_s": u.horizon_s,
                    "swap_delays_s": list(u.swap_delays_s),
                }
                for u in self.uavs
            ],
        }


@dataclass(frozen=True)
class MonteCarloResult:
    trials: int
    cycles: int
    swap_delay: str
    node_violation_probability: dict[int, float]
    uav_violation_probability: dict[int, float]
    fleet_violation_probability: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "trials": self.trials,
            "cycles": self.cycles,
            "swap_delay": self.swap_delay,
            "node_violation_probability": {str(k): v for k, v in self.node_violation_probability.items()},
            "uav_violation_probability": {str(k): v for k, v in self.uav_violation_probability.items()},
            "fleet_violation_probability": self.fleet_violation_probability,
        }


# --------------------------------------------------------------------------- the event core


def _check_cycles(cycles: int) -> int:
    if isinstance(cycles, bool) or int(cycles) != cycles or cycles < 1:
        raise SimulationError(f"cycles must be an integer >= 1, got {cycles!r}")
    return int(cycles)


def _visit_times(loop: Loop, starts: np.ndarray, node: int) -> np.ndarray:
    """(M, cycles * visits per cycle) absolute visit times, in time order, for start times (M, cycles)."""
    off = loop.visit_offsets(node)
    return (starts[:, :, None] + off[None, None, :]).reshape(starts.shape[0], -1)


def _starts(loop: Loop, delays: np.ndarray) -> np.ndarray:
    """(M, cycles) cycle start times for delays (M, cycles − 1)."""
    M = delays.shape[0]
    step = loop.loop_period_s + delays
    out = np.zeros((M, delays.shape[1] + 1))
    np.cumsum(step, axis=1, out=out[:, 1:])
    return out


def _resolve_delays(swap_delay, loops: Sequence[Loop], cycles: int, rng) -> tuple[dict[int, np.ndarray], str]:
    n = cycles - 1
    if swap_delay is None:
        return {lp.uav: np.zeros(n) for lp in loops}, "none"
    if isinstance(swap_delay, str):
        swap_delay = parse_delay_spec(swap_delay)
    if isinstance(swap_delay, DelaySpec):
        return {lp.uav: swap_delay.sample(rng, n) for lp in loops}, swap_delay.text
    if isinstance(swap_delay, (int, float)) and not isinstance(swap_delay, bool):
        d = float(swap_delay)
        if not math.isfinite(d) or d < 0:
            raise SimulationError(f"swap delay must be a finite number >= 0, got {d:g}")
        return {lp.uav: np.full(n, d) for lp in loops}, f"const:{d:g}"
    if isinstance(swap_delay, Mapping):
        out = {}
        for lp in loops:
            seq = swap_delay.get(lp.uav, ())
            arr = np.zeros(n)
            vals = np.asarray(list(seq), dtype=float)
            if len(vals) > n:
                raise SimulationError(f"UAV {lp.uav}: {len(vals)} swap delays for {n} swaps ({cycles} cycles)")
            if (~np.isfinite(vals)).any() or (vals < 0).any():
                raise SimulationError(f"UAV {lp.uav}: swap delays must be finite numbers >= 0")
            arr[: len(vals)] = vals
            out[lp.uav] = arr
        unknown = sorted(set(swap_delay) - {lp.uav for lp in loops})
        if unknown:
            raise SimulationError(f"swap delays given for UAV(s) {', '.join(map(str, unknown))} not in the plan")
        return out, "given"
    raise SimulationError(
        f"swap delay: expected None, seconds, a DelaySpec or {{uav: [delays]}}, got {type(swap_delay).__name__}"
    )


def simulate(
    plan, scenario, cycles: int = DEFAULT_CYCLES, swap_delay=None, rng: np.random.Generator | None = None
) -> SimulationResult:
    """Fly every UAV's loop ``cycles`` times and record every visit and every violation.

    ``swap_delay``: None (no extra delay), seconds (the same at every swap), a ``DelaySpec`` or
    its string (one draw per swap and UAV from ``rng``), or ``{uav_id: [d_0, d_1, …]}`` (explicit
    delays at that UAV's first swaps, the rest 0).
    """
    cycles = _check_cycles(cycles)
    loops = build_loops(plan, scenario)
    delays, label = _resolve_delays(swap_delay, loops, cycles, rng)
    period, max_r, mean_r, first, visits, owner = {}, {}, {}, {}, {}, {}
    violations: list[Violation] = []
    usims = []
    for lp in loops:
        d = delays[lp.uav]
        starts = _starts(lp, d[None, :])
        horizon = float(starts[0, -1] + lp.flight_time_s)
        observed = math.inf
        for node in lp.nodes:
            T = lp.period_s[node]
            tv = _visit_times(lp, starts, node)[0]
            gaps = np.diff(tv)
            period[node] = T
            owner[node] = lp.uav
            visits[node] = tv
            first[node] = float(tv[0])
            max_r[node] = float(gaps.max()) if len(gaps) else math.nan
            mean_r[node] = float(gaps.mean()) if len(gaps) else math.nan
            # Waits to check: t = 0 -> first visit, each gap, last visit -> end of the horizon.
            begins = np.concatenate([[0.0], tv])
            ends = np.concatenate([tv, [horizon]])
            for b, e, closed in zip(begins, ends, [True] * len(tv) + [False]):
                if e - b > T + TIME_TOL_S:
                    violations.append(
                        Violation(
                            node=node,
                            uav=lp.uav,
                            time_s=float(b + T),
                            overdue_s=float(e - b - T),
                            gap_s=float(e - b),
                            visit_s=float(e) if closed else None,
                        )
                    )
            # Gaps that span a swap: the last visit of cycle c to the first of cycle c + 1.
            n_per = len(lp.visit_offsets(node))
            if cycles > 1:
                across = tv[n_per::n_per] - tv[n_per - 1 : -1 : n_per]
                observed = min(observed, float(np.min(T - across + d)))
        inner_bad = any(lp.inner_gap_s(n) > lp.period_s[n] + TIME_TOL_S for n in lp.nodes)
        if inner_bad:
            observed = min(observed, min(lp.period_s[n] - max(lp.inner_gap_s(n), lp.wrap_gap_s(n)) for n in lp.nodes))
        usims.append(
            UavSim(
                id=lp.uav,
                nodes=lp.nodes,
                flight_time_s=lp.flight_time_s,
                loop_period_s=lp.loop_period_s,
                slack_s=loop_slack_s(lp),
                observed_slack_s=observed if cycles > 1 else math.nan,
                swap_delays_s=tuple(float(v) for v in d),
                cycle_starts_s=tuple(float(v) for v in starts[0]),
                horizon_s=horizon,
            )
        )
    violations.sort(key=lambda v: (v.time_s, v.uav, v.node))
    return SimulationResult(
        cycles=cycles,
        swap_delay=label,
        period_s=period,
        max_revisit_s=max_r,
        mean_revisit_s=mean_r,
        first_visit_s=first,
        visits=visits,
        owner=owner,
        violations=tuple(violations),
        uavs=tuple(usims),
    )


def monte_carlo(
    plan,
    scenario,
    swap_delay: DelaySpec | str,
    trials: int,
    cycles: int = DEFAULT_CYCLES,
    rng: np.random.Generator | None = None,
) -> MonteCarloResult:
    """Probability (over ``trials`` random draws of every swap delay) that each node / UAV goes overdue.

    Each trial flies every UAV ``cycles`` times with independent delays at each of its swaps, and
    checks every wait (from ``t = 0``, between visits, to the last landing) as ``simulate`` does.
    Vectorised over the trials.
    """
    cycles = _check_cycles(cycles)
    if isinstance(trials, bool) or int(trials) != trials or trials < 1:
        raise SimulationError(f"trials must be an integer >= 1, got {trials!r}")
    trials = int(trials)
    if isinstance(swap_delay, str):
        swap_delay = parse_delay_spec(swap_delay)
    if not isinstance(swap_delay, DelaySpec):
        raise SimulationError("monte carlo: swap_delay must be a DelaySpec or its text, e.g. uniform:0:120")
    loops = build_loops(plan, scenario)
    node_p: dict[int, float] = {}
    uav_p: dict[int, float] = {}
    fleet_bad = np.zeros(trials, dtype=bool)
    for lp in loops:
        d = swap_delay.sample(rng, (trials, cycles - 1))
        starts = _starts(lp, d)
        horizon = starts[:, -1] + lp.flight_time_s
        uav_bad = np.zeros(trials, dtype=bool)
        for node in lp.nodes:
            T = lp.period_s[node]
            tv = _visit_times(lp, starts, node)  # (M, V)
            waits = np.diff(np.concatenate([np.zeros((trials, 1)), tv, horizon[:, None]], axis=1), axis=1)
            bad = (waits > T + TIME_TOL_S).any(axis=1)
            node_p[node] = float(bad.mean())
            uav_bad |= bad
        uav_p[lp.uav] = float(uav_bad.mean())
        fleet_bad |= uav_bad
    return MonteCarloResult(
        trials=trials,
        cycles=cycles,
        swap_delay=swap_delay.text,
        node_violation_probability=node_p,
        uav_violation_probability=uav_p,
        fleet_violation_probability=float(fleet_bad.mean()),
    )


def waiting_curve(visits: np.ndarray, horizon_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The sawtooth of a node's waiting time (x, y) from t = 0 to ``horizon_s``: grows, drops to 0 at each visit."""
    xs, ys = [0.0], [0.0]
    last = 0.0
    for t in visits:
        xs += [float(t), float(t)]
        ys += [float(t - last), 0.0]
        last = float(t)
    xs.append(float(horizon_s))
    ys.append(float(horizon_s - last))
    return np.asarray(xs), np.asarray(ys)


__all__ = [
    "DEFAULT_CYCLES",
    "DelaySpec",
    "Loop",
    "MonteCarloResult",
    "SimulationError",
    "SimulationResult",
    "UavSim",
    "Violation",
    "build_loops",
    "loop_slack_node",
    "loop_slack_s",
    "monte_carlo",
    "parse_delay_spec",
    "simulate",
    "slack",
    "waiting_curve",
]
