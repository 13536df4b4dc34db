"""The event simulation: revisits equal the evaluator's, slack, violations, swap delays, Monte Carlo."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from uavplan.model.evaluate import RouteProblem, evaluate_path
from uavplan.planning.plan import build_plan
from uavplan.analysis.simulate import (
    DelaySpec,
    SimulationError,
    build_loops,
    monte_carlo,
    parse_delay_spec,
    simulate,
    slack,
    waiting_curve,
)
from uavplan.model.timing import COPTER, PX4


def hand_routes(scen, n_uavs: int, steps: int | None = None):
    """A valid (not optimised) assignment: nodes split by bearing, each route cycles its nodes to fill K − 2 steps."""
    K = scen.fleet.steps if steps is None else steps
    ids = np.array(scen.node_ids)
    xy = scen.positions_xy()[1:]
    order = ids[np.argsort(np.arctan2(xy[:, 1], xy[:, 0]))]
    groups = np.array_split(order, n_uavs)
    out = []
    for g in groups:
        g = [int(v) for v in g]
        route = [g[k % len(g)] for k in range(K - 2)]  # cycling >= 2 nodes: neighbours always differ
        out.append((tuple(sorted(g)), tuple(route)))
    return out


@pytest.fixture(scope="module")
def p43_hand_plan(p43_scenario):
    return build_plan(p43_scenario, hand_routes(p43_scenario, 3), seed=0, algorithm="hand")


def _copter(scen, model=COPTER):
    return scen.replace(timing=model)


def _evaluator_R(plan, scen):
    out = {}
    for u in plan.uavs:
        prob = RouteProblem.from_scenario(scen, u.nodes, steps=len(u.route) + 2, uav_id=u.id)
        ev = evaluate_path(prob, prob.path_from_route(u.route))
        out.update(dict(zip(u.nodes, ev.max_revisit_s)))
    return out


# --------------------------------------------------------------------------- agreement with the evaluator


def test_tiny_no_delay_revisits_equal_spec_table(tiny_scenario, tiny_plan):
    """docs/MODEL.md §6 row 1: simulated longest revisits are 120, 210, 210 s and nothing is overdue."""
    sim = simulate(tiny_plan, tiny_scenario, cycles=5)
    assert sim.max_revisit_s == pytest.approx({1: 120.0, 2: 210.0, 3: 210.0}, abs=1e-9)
    assert sim.violations == ()
    assert sim.first_visit_s == pytest.approx({1: 30.0, 2: 80.0, 3: 110.0}, abs=1e-9)


@pytest.mark.parametrize("model", ["paper", "copter", "px4"])
def test_steady_state_longest_revisit_equals_evaluator(p43_scenario, p43_hand_plan, model):
    """With no delays, every node's longest simulated revisit is the evaluator's R_i to 1e-9, for each timing model."""
    scen = p43_scenario if model == "paper" else _copter(p43_scenario, COPTER if model == "copter" else PX4)
    plan = (
        p43_hand_plan
        if model == "paper"
        else build_plan(scen, [(u.nodes, u.route) for u in p43_hand_plan.uavs], seed=0, algorithm="hand")
    )
    sim = simulate(plan, scen, cycles=20)
    R = _evaluator_R(plan, scen)
    assert set(sim.max_revisit_s) == set(R) == set(scen.node_ids)
    for nid, r in R.items():
        assert abs(sim.max_revisit_s[nid] - r) <= 1e-9, (nid, sim.max_revisit_s[nid], r)
    for u, us in zip(plan.uavs, sim.uavs):
        assert us.flight_time_s == pytest.approx(u.flight_time_s, abs=1e-9)


def test_copter_timing_is_honoured(tiny_scenario, tiny_plan):
    """The copter model's take-off/turn/landing overheads lengthen the simulated loop beyond distance / speed."""
    scen = _copter(tiny_scenario)
    plan = build_plan(scen, [((1, 2, 3), (1, 2, 3, 1))], seed=0, algorithm="hand")
    paper = simulate(tiny_plan, tiny_scenario, cycles=3).uavs[0]
    copter = simulate(plan, scen, cycles=3).uavs[0]
    assert copter.flight_time_s > paper.flight_time_s + 30  # take-off + landing alone are > 30 s
    assert copter.flight_time_s == pytest.approx(plan.uavs[0].flight_time_s, abs=1e-9)


def test_each_uav_is_timed_at_its_own_cruise_altitude(p43_scenario, p43_hand_plan):
    """With altitude_step_m, copter take-off/landing are timed per UAV altitude, as in the plan's figures."""
    scen = _copter(p43_scenario.replace(fleet=replace(p43_scenario.fleet, altitude_step_m=20.0)))
    plan = build_plan(scen, [(u.nodes, u.route) for u in p43_hand_plan.uavs], seed=0, algorithm="hand")
    flat = build_plan(_copter(p43_scenario), [(u.nodes, u.route) for u in p43_hand_plan.uavs], seed=0, algorithm="hand")
    sim = simulate(plan, scen, cycles=3)
    for u, f, us in zip(plan.uavs, flat.uavs, sim.uavs):
        assert us.flight_time_s == pytest.approx(u.flight_time_s, abs=1e-9)
        if u.id > 1:
            assert us.flight_time_s > f.flight_time_s + 1.0  # higher: longer climb and descent
    R = _evaluator_R(plan, scen)
    assert all(abs(sim.max_revisit_s[n] - r) <= 1e-9 for n, r in R.items())


def test_infeasible_plan_violations_match_plan_failures(p43_scenario, p43_hand_plan):
    """A plan's failing nodes are exactly the nodes the simulation sees overdue; each overdue is > 0."""
    sim = simulate(p43_hand_plan, p43_scenario, cycles=4)
    failing = {f.node for f in p43_hand_plan.failures if f.node is not None}
    assert failing, "the hand plan is expected to miss some periods"
    assert {v.node for v in sim.violations} == failing
    for v in sim.violations:
        assert v.overdue_s > 0
        assert v.uav == sim.owner[v.node]
        assert v.gap_s == pytest.approx(v.overdue_s + sim.period_s[v.node]) or v.visit_s is None
    assert [v.time_s for v in sim.violations] == sorted(v.time_s for v in sim.violations)


def test_mean_revisit_of_a_node_visited_once_is_the_loop_period(tiny_scenario, tiny_plan):
    """Node 2 is visited once per cycle, so every revisit gap (and the mean) is S + Δ = 210 s."""
    sim = simulate(tiny_plan, tiny_scenario, cycles=6)
    assert sim.mean_revisit_s[2] == pytest.approx(210.0)
    assert len(sim.visits[2]) == 6 and len(sim.visits[1]) == 12


# --------------------------------------------------------------------------- slack


def test_slack_formula_and_simulated_slack_agree(p43_scenario, p43_hand_plan, tiny_scenario, tiny_plan):
    """min over nodes of (T − wrap gap) equals the slack the simulation observes across its swaps."""
    for plan, scen in ((tiny_plan, tiny_scenario), (p43_hand_plan, p43_scenario)):
        sim = simulate(plan, scen, cycles=5)
        formula = slack(plan, scen)
        for us in sim.uavs:
            assert us.observed_slack_s == pytest.approx(formula[us.id], abs=1e-9)
            assert us.slack_s == pytest.approx(formula[us.id], abs=1e-9)
    assert slack(tiny_plan, tiny_scenario) == pytest.approx({1: 40.0})  # node 3: 250 − 210


@pytest.mark.parametrize("swap_index", [0, 3])
def test_delay_of_slack_plus_eps_breaks_and_minus_eps_holds(tiny_scenario, tiny_plan, swap_index):
    """A delay of slack − ε at one swap creates no violation; slack + ε creates one, at that swap, by ε."""
    s = slack(tiny_plan, tiny_scenario)[1]
    eps = 1e-3
    delays = [0.0] * 5
    delays[swap_index] = s - eps
    assert simulate(tiny_plan, tiny_scenario, cycles=6, swap_delay={1: delays}).violations == ()
    delays[swap_index] = s + eps
    bad = simulate(tiny_plan, tiny_scenario, cycles=6, swap_delay={1: delays}).violations
    assert len(bad) == 1
    assert bad[0].node == 3 and bad[0].overdue_s == pytest.approx(eps, abs=1e-6)


def test_slack_in_copter_fleet_breaks_at_slack_plus_eps(p43_scenario):
    """Per UAV of a copter-timed 3-UAV plan with positive slack: slack − ε holds, slack + ε breaks that UAV only."""
    scen = p43_scenario.replace(fleet=replace(p43_scenario.fleet, steps=10))
    scen = _copter(scen)
    # keep 4 nodes per UAV with generous periods so every UAV has positive slack
    small = [(tuple(n[:4]), tuple(n[k % 4] for k in range(8))) for n, _ in hand_routes(scen, 3, steps=10)]
    keep = {i for n, _ in small for i in n}
    scen = scen.replace(nodes=tuple(replace(n, period_s=5000.0) for n in scen.nodes if n.id in keep))
    plan = build_plan(scen, small, seed=0, algorithm="hand", steps=10)
    sl = slack(plan, scen)
    eps = 1e-3
    for uid, s in sl.items():
        assert s > 0
        ok = simulate(plan, scen, cycles=4, swap_delay={uid: [0.0, s - eps]})
        assert ok.violations == ()
        bad = simulate(plan, scen, cycles=4, swap_delay={uid: [0.0, s + eps]})
        assert bad.violations and {v.uav for v in bad.violations} == {uid}


def test_negative_slack_when_a_within_cycle_gap_is_overdue(tiny_scenario):
    """When a gap inside one cycle already exceeds its period no delay is absorbable: slack < 0."""
    plan = build_plan(tiny_scenario, [((1, 2, 3), (1, 3, 2, 3))], seed=0, algorithm="hand")  # docs/MODEL.md §6 row 2
    s = slack(plan, tiny_scenario)[1]
    assert s < 0
    assert s == pytest.approx(min(200 - 210, 300 - 210, 250 - 150))


# --------------------------------------------------------------------------- delays


@pytest.mark.parametrize(
    "text, kind, params",
    [
        ("const:20", "const", (20.0,)),
        ("uniform:0:120", "uniform", (0.0, 120.0)),
        ("exp:30", "exp", (30.0,)),
        ("15", "const", (15.0,)),
        (" UNIFORM:5:5 ", "uniform", (5.0, 5.0)),
    ],
)
def test_parse_delay_spec_good(text, kind, params):
    """The three distributions (and a bare number) parse to their kind and parameters."""
    spec = parse_delay_spec(text)
    assert (spec.kind, spec.params) == (kind, params)


@pytest.mark.parametrize(
    "text, words",
    [
        ("", "empty"),
        ("gauss:1:2", "unknown distribution"),
        ("uniform:0", "takes 2"),
        ("uniform:9:1", "A <= B"),
        ("exp:-3", ">= 0"),
        ("const:abc", "not a number"),
        ("const:nan", "finite"),
        ("exp:1:2", "takes 1"),
        ("const:inf", "finite"),
    ],
)
def test_parse_delay_spec_bad(text, words):
    """Each malformed spec is a SimulationError (exit 2) naming the problem."""
    with pytest.raises(SimulationError) as exc:
        parse_delay_spec(text)
    assert words in str(exc.value)
    assert exc.value.exit_code == 2


def test_constant_delay_shifts_the_wrap_gap(tiny_scenario, tiny_plan):
    """A constant delay D at every swap makes each node's longest revisit max(inner gap, wrap gap + D)."""
    sim = simulate(tiny_plan, tiny_scenario, cycles=4, swap_delay=25.0)
    assert sim.max_revisit_s == pytest.approx({1: 120.0, 2: 235.0, 3: 235.0})  # node 1: inner gap 120 > 90 + 25
    assert sim.violations == ()
    sim = simulate(tiny_plan, tiny_scenario, cycles=4, swap_delay=parse_delay_spec("const:50"))
    assert {v.node for v in sim.violations} == {3}
    assert len(sim.violations) == 3  # one per swap
    v = sim.violations[0]
    assert v.time_s == pytest.approx(110.0 + 250.0) and v.overdue_s == pytest.approx(10.0)


def test_random_delay_needs_rng_and_is_seeded(tiny_scenario, tiny_plan):
    """A random spec without an rng is an error; the same seed gives the same delays."""
    with pytest.raises(SimulationError):
        simulate(tiny_plan, tiny_scenario, cycles=3, swap_delay="exp:30")
    a = simulate(tiny_plan, tiny_scenario, cycles=8, swap_delay="exp:30", rng=np.random.default_rng(7))
    b = simulate(tiny_plan, tiny_scenario, cycles=8, swap_delay="exp:30", rng=np.random.default_rng(7))
    c = simulate(tiny_plan, tiny_scenario, cycles=8, swap_delay="exp:30", rng=np.random.default_rng(8))
    assert a.uavs[0].swap_delays_s == b.uavs[0].swap_delays_s != c.uavs[0].swap_delays_s


def test_bad_simulation_inputs(tiny_scenario, tiny_plan):
    """Bad cycle counts, delays for unknown UAVs and negative delays are SimulationErrors."""
    for kw in (
        {"cycles": 0},
        {"cycles": 2.5},
        {"swap_delay": {9: [1.0]}},
        {"swap_delay": {1: [-1.0]}},
        {"swap_delay": -5.0},
        {"swap_delay": {1: [1.0] * 10}, "cycles": 3},
    ):
        with pytest.raises(SimulationError):
            simulate(tiny_plan, tiny_scenario, **kw)
    with pytest.raises(SimulationError):
        monte_carlo(tiny_plan, tiny_scenario, "const:1", trials=0)


def test_one_cycle_has_no_swap(tiny_scenario, tiny_plan):
    """With one cycle there is no swap: the observed slack is undefined, the start transient still checked."""
    sim = simulate(tiny_plan, tiny_scenario, cycles=1)
    assert math.isnan(sim.uavs[0].observed_slack_s)
    assert sim.max_revisit_s[1] == pytest.approx(120.0) and math.isnan(sim.max_revisit_s[2])
    assert sim.violations == ()


# --------------------------------------------------------------------------- Monte Carlo


def test_monte_carlo_constant_delays_are_certain(tiny_scenario, tiny_plan):
    """A constant delay below the slack never breaks (p = 0); above it always does (p = 1 for node 3 only)."""
    mc = monte_carlo(tiny_plan, tiny_scenario, "const:39", trials=5, cycles=5)
    assert mc.uav_violation_probability == {1: 0.0}
    mc = monte_carlo(tiny_plan, tiny_scenario, "const:41", trials=5, cycles=5)
    assert mc.node_violation_probability == {1: 0.0, 2: 0.0, 3: 1.0}
    assert mc.uav_violation_probability == {1: 1.0} and mc.fleet_violation_probability == 1.0


def test_monte_carlo_uniform_matches_the_closed_form(tiny_scenario, tiny_plan):
    """Uniform delays on [0, 120] over n swaps break node 3 with p = 1 − (40/120)^n (slack 40 s), within 3σ."""
    trials, cycles = 4000, 3
    mc = monte_carlo(tiny_plan, tiny_scenario, "uniform:0:120", trials=trials, cycles=cycles, rng=np.random.default_rng(3))
    p = 1 - (40 / 120) ** (cycles - 1)
    sigma = math.sqrt(p * (1 - p) / trials)
    assert abs(mc.node_violation_probability[3] - p) < 3 * sigma + 1e-9
    # node 1 absorbs 200 − 90 = 110 s at a swap: p = 1 − (110/120)^2
    p1 = 1 - (110 / 120) ** (cycles - 1)
    assert abs(mc.node_violation_probability[1] - p1) < 3 * math.sqrt(p1 * (1 - p1) / trials)
    assert mc.uav_violation_probability[1] == pytest.approx(mc.node_violation_probability[3])


def test_monte_carlo_agrees_with_simulate_trial_by_trial(p43_scenario, p43_hand_plan):
    """Each trial's violation verdict equals a full simulate() run with the same drawn delays."""
    spec = DelaySpec("exp", (60.0,))
    trials, cycles = 6, 4
    mc = monte_carlo(p43_hand_plan, p43_scenario, spec, trials=trials, cycles=cycles, rng=np.random.default_rng(11))
    rng = np.random.default_rng(11)
    bad_count = {u.id: 0 for u in p43_hand_plan.uavs}
    draws = {u.id: spec.sample(rng, (trials, cycles - 1)) for u in p43_hand_plan.uavs}  # same order as monte_carlo
    for t in range(trials):
        sim = simulate(p43_hand_plan, p43_scenario, cycles=cycles, swap_delay={uid: d[t] for uid, d in draws.items()})
        for uid in bad_count:
            bad_count[uid] += any(v.uav == uid for v in sim.violations)
    assert mc.uav_violation_probability == {uid: n / trials for uid, n in bad_count.items()}


def test_monte_carlo_is_deterministic_per_seed(tiny_scenario, tiny_plan):
    """The same seed gives the same probabilities."""
    a = monte_carlo(tiny_plan, tiny_scenario, "exp:30", trials=200, rng=np.random.default_rng(5))
    b = monte_carlo(tiny_plan, tiny_scenario, "exp:30", trials=200, rng=np.random.default_rng(5))
    assert a == b


# --------------------------------------------------------------------------- helpers


def test_waiting_curve_is_a_sawtooth(tiny_scenario, tiny_plan):
    """The waiting curve rises with slope 1, drops to 0 at each visit and ends at the horizon."""
    sim = simulate(tiny_plan, tiny_scenario, cycles=2)
    xs, ys = waiting_curve(sim.visits[2], sim.uavs[0].horizon_s)
    assert xs[0] == 0 and ys[0] == 0 and xs[-1] == sim.uavs[0].horizon_s
    assert ys[1] == pytest.approx(80.0) and ys[2] == 0.0
    assert max(ys) == pytest.approx(210.0)


def test_build_loops_route_order_and_times(tiny_scenario, tiny_plan):
    """A loop's arrivals are the cumulative leg times of docs/MODEL.md §6 (30, 80, 110, 150 s; S = 180)."""
    (lp,) = build_loops(tiny_plan, tiny_scenario)
    assert lp.arrivals_s == pytest.approx([30, 80, 110, 150])
    assert lp.flight_time_s == pytest.approx(180.0) and lp.loop_period_s == pytest.approx(210.0)
    assert lp.wrap_gap_s(1) == pytest.approx(90.0) and lp.inner_gap_s(1) == pytest.approx(120.0)


def test_to_dict_has_the_cli_keys(tiny_scenario, tiny_plan):
    """The JSON form has max/mean revisit by node id, violations and per-UAV slack."""
    d = simulate(tiny_plan, tiny_scenario, cycles=3, swap_delay=60.0).to_dict()
    assert set(d["max_revisit_s"]) == {"1", "2", "3"}
    assert d["uavs"][0]["id"] == 1 and d["uavs"][0]["slack_s"] == pytest.approx(40.0)
    assert {"node", "uav", "time_s", "overdue_s"} <= set(d["violations"][0])


def test_a_failed_run_names_the_min_slack_that_would_hold_it(tiny_scenario, tiny_plan):
    """Field trial: swap delays beyond the slack (40 s on tiny) fail the run; the result says the smallest margin that
    would have held (the largest delay drawn), and a run of that delay does hold once the slack covers it."""
    from uavplan.analysis.simulate import simulate

    late = simulate(tiny_plan, tiny_scenario, cycles=4, swap_delay=55.0)
    assert not late.ok and late.needed_slack_s() == 55.0
    assert simulate(tiny_plan, tiny_scenario, cycles=4, swap_delay=39.0).ok  # within its 40 s slack
    assert simulate(tiny_plan, tiny_scenario, cycles=4).needed_slack_s() is None  # no violation, nothing needed


def test_simulate_cli_failed_line_names_min_slack_s_and_the_value(tmp_path, capsys, tiny_plan, tiny_scenario):
    """The FAILED line names --min-slack-s with a value that covers every delay drawn (here const:55 -> 55)."""
    from uavplan.cli import main
    from uavplan.planning.plan import save_plan

    path = save_plan(tiny_plan, tmp_path / "plan.json")
    assert main(["simulate", str(path), "--cycles", "4", "--swap-delay-s", "const:55"]) == 1
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith("FAILED:"))
    assert "--min-slack-s 55 " in line and "swap_spread_s" in line
