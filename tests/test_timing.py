"""Timing models: the copter model against the measurements in docs/TIMING.md, paper mode against
docs/MODEL.md §6, vectorised against scalar, and the [timing] table's validation."""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import uavplan.model.timing as timing_mod
from uavplan.errors import ScenarioError
from uavplan.model.evaluate import RouteProblem, evaluate_path, evaluate_population
from uavplan.model.scenario import load_scenario, scenario_from_dict
from uavplan.model.timing import (
    COPTER,
    DEFAULT_TIMING,
    PX4,
    TIMING_KINDS,
    CopterTiming,
    PaperTiming,
    timing_from_config,
    turn_angles_deg,
)

from tests.helpers import MISSIONS


# docs/TIMING.md, Measurements, Table 1 (means): θ -> {v: a}; v = 12 is the column measured against d/10.33.
TABLE1 = {
    0: {5: 0.00, 8: 0.00, 10: 0.36, 12: 0.43},
    45: {5: -0.20, 8: 0.70, 10: 1.65, 12: 1.99},
    90: {5: 0.47, 8: 1.78, 10: 2.72, 12: 3.01},
    135: {5: 1.06, 8: 2.42, 10: 3.38, 12: 3.55},
    180: {5: 1.52, 8: 2.95, 10: 3.93, 12: 4.02},
}
TABLE1_STOP = {5: 5.14, 8: 6.49, 10: 7.34, 12: 7.73}
# Table 2 (the last WP 100 m from the base): altitude -> seconds.
TAKEOFF = {20: 11.94, 40: 19.95, 60: 27.95}
LAND_V10 = {20: 48.40, 40: 61.68, 60: 75.04}
LAND_V5 = {20: 56.08, 40: 69.38, 60: 82.71}
RTL_V10 = {20: 53.07, 40: 66.35, 60: 79.69}
RTL_V5 = {20: 52.97, 40: 66.27, 60: 79.51}
# "TAKEOFF reached -> a 100 m WP before LAND": 7.41 at v = 10, 5.18 at v = 5 (over d / v).
STOP_STOP_100 = {10: 7.41, 5: 5.18}
TOL = 0.3


def bound(pos, v=10.0, h=40.0, model=COPTER):
    return model.bind(np.asarray(pos, dtype=float), v, h)


def turn_leg_geometry(theta_deg: float, d: float, lead: float = 70.0):
    """base, A, B, C, D such that the leg B→C of length d has the turn θ at B and at C."""
    t = math.radians(theta_deg)
    B = np.array([0.0, 0.0])
    C = np.array([d, 0.0])
    A = B - lead * np.array([math.cos(-t), math.sin(-t)])  # arrive at B heading -θ
    D = C + lead * np.array([math.cos(t), math.sin(t)])  # leave C heading +θ
    base = np.array([-300.0, -450.0])
    return np.vstack([base, A, B, C, D]) - base


@pytest.mark.parametrize("theta", sorted(TABLE1))
@pytest.mark.parametrize("v", [5, 8, 10, 12])
@pytest.mark.parametrize("d", [50.0, 100.0, 200.0, 400.0])
def test_table1_cells_are_reproduced_by_step_times(theta, v, d):
    """A leg with turn θ at both ends takes d/v_eff + a(θ, v) of Table 1 (within 0.3 s), v=12 capped to 10.33."""
    pos = turn_leg_geometry(theta, d)
    bt = bound(pos, v=float(v))
    dt = bt.step_times(np.array([[0, 1, 2, 3, 4, 0]]))[0]
    v_flown = min(v, 10.33)
    assert dt[2] - d / v_flown == pytest.approx(TABLE1[theta][v], abs=TOL)


@pytest.mark.parametrize("v", [5, 8, 10, 12])
def test_table1_stop_stop_row_is_the_lone_node_round_trip(v):
    """Table 1's a_ss: the first leg after TAKEOFF into the WP before LAND is d/v_eff + a_ss(v) after the climb."""
    bt = bound([[0, 0], [0, 250.0]], v=float(v), h=20.0)
    dt = bt.step_times(np.array([[0, 1, 0]]))[0]
    assert dt[0] - 11.94 - 250.0 / min(v, 10.33) == pytest.approx(TABLE1_STOP[v], abs=TOL)


@pytest.mark.parametrize("v", [5, 10])
@pytest.mark.parametrize("h", [20, 40, 60])
def test_table2_takeoff_and_first_stop_stop_leg(v, h):
    """Take-off h/2.5 + 3.95 (Table 2) plus the measured 100 m stop–stop leg equals the first step."""
    bt = bound([[0, 0], [100.0, 0]], v=float(v), h=float(h))
    first = bt.step_times(np.array([[0, 1, 0]]))[0, 0]
    assert first == pytest.approx(TAKEOFF[h] + 100.0 / v + STOP_STOP_100[v], abs=TOL)
    assert COPTER.takeoff_time(h) == pytest.approx(TAKEOFF[h], abs=TOL)


@pytest.mark.parametrize("v,table", [(10, LAND_V10), (5, LAND_V5)], ids=["v10", "v5"])
@pytest.mark.parametrize("h", [20, 40, 60])
def test_table2_nav_land_from_the_last_waypoint(v, h, table):
    """NAV_LAND rows of Table 2: the last step (last WP 100 m out -> LAND complete) within 0.3 s."""
    bt = bound([[0, 0], [60.0, 80.0], [300.0, 0.0]], v=float(v), h=float(h))
    last = bt.step_times(np.array([[0, 2, 1, 0]]))[0, -1]
    assert last == pytest.approx(table[h], abs=TOL)


@pytest.mark.parametrize("v,table", [(10, RTL_V10), (5, RTL_V5)], ids=["v10", "v5"])
@pytest.mark.parametrize("h", [20, 40, 60])
def test_table2_rtl_from_the_last_waypoint(v, h, table):
    """NAV_RETURN_TO_LAUNCH rows of Table 2 with return = 'rtl': its loiter and own speed, within 0.3 s."""
    model = timing_from_config("copter", {"return": "rtl"}, "test.toml")
    bt = bound([[0, 0], [60.0, 80.0], [300.0, 0.0]], v=float(v), h=float(h), model=model)
    last = bt.step_times(np.array([[0, 2, 1, 0]]))[0, -1]
    assert last == pytest.approx(table[h], abs=TOL)


def test_speed_cap_and_interpolation_between_grid_points():
    """v above max_speed_mps flies at the cap; a(θ, v) is linear in θ and in v between table points."""
    assert COPTER.v_eff(12.0) == 10.33 and COPTER.v_eff(7.0) == 7.0
    assert COPTER.turn_overhead(67.5, 10.0) == pytest.approx((1.65 + 2.72) / 2)
    assert COPTER.turn_overhead(90.0, 9.0) == pytest.approx((1.78 + 2.72) / 2)
    assert COPTER.stop_overhead(6.5) == pytest.approx((5.14 + 6.49) / 2)
    # Outside the speed grid the nearest column holds.
    assert COPTER.turn_overhead(180.0, 3.0) == pytest.approx(1.52)
    assert COPTER.turn_overhead(180.0, 15.0) == pytest.approx(4.02)


def test_turn_angle_convention():
    """θ is the heading change: 0 straight on, 90 a right angle, 180 a revisit two steps later."""
    pos = np.array([[0, 0], [100, 0], [200, 0], [100, 100]], dtype=float)
    th = turn_angles_deg(pos, np.array([0, 0, 1, 1]), np.array([1, 1, 2, 3]), np.array([2, 3, 1, 1]))
    np.testing.assert_allclose(th, [0.0, 90.0, 180.0, 180.0], atol=1e-9)


def test_unservable_bound_is_out_back_and_swap_under_copter_timing():
    """unservable_nodes uses the copter model's round-trip bound: take-off, out, landing from the node, the swap."""
    data = {
        "base": {"lat": -35.363261, "lon": 149.165230},
        "fleet": {"uavs": 1, "speed_mps": 10.0, "swap_s": 30.0, "steps": 3, "altitude_m": 40.0},
        "nodes": [{"id": 1, "x_m": 3000.0, "y_m": 0.0, "period_s": 5000}],
    }
    scen = scenario_from_dict(data)
    assert scen.timing.name == "copter"
    bt = scen.timing.bind(scen.positions_xy(), 10.0, 40.0)
    dt = bt.step_times(np.array([[0, 1, 0]]))[0]
    expect_out = 19.95 + 300.0 + 7.34
    expect_back = 300.0 + 7.34 + 30.0 / 1.5 + 10.0 / 0.5 + 4.3
    assert dt == pytest.approx([expect_out, expect_back], abs=1e-9)
    # The bound is the first arrival plus the landing from the node (a turn, not a stop, may
    # precede the node in a longer loop): at most a_ss/2 less than the [0, j, 0] sum.
    bound = bt.round_trip_lower_bound_s()[0]
    assert dt.sum() - 7.34 / 2 <= bound < dt.sum()
    data["nodes"][0]["period_s"] = 700
    with pytest.raises(ScenarioError, match="node 1 can never be served.*705.4 s"):
        scenario_from_dict(data, where="x.toml")
    data["nodes"][0]["period_s"] = 706
    scenario_from_dict(data, where="x.toml")


def test_t_is0_includes_take_off_and_never_exceeds_a_first_arrival():
    """base_to_node_s is the take-off plus the straight flight; no path reaches its first node sooner."""
    rng = np.random.default_rng(3)
    pos = np.vstack([[0, 0], rng.uniform(-800, 800, size=(6, 2))])
    for v in (5.0, 8.0, 10.0, 12.0):
        bt = bound(pos, v=v, h=30.0)
        t0 = bt.base_to_node_s()
        assert (t0 > COPTER.takeoff_time(30.0) + np.hypot(*pos[1:].T) / COPTER.v_eff(v) - 1e-9).all()
        for a in range(1, 7):
            for b in range(1, 7):
                if a != b:
                    first = bt.step_times(np.array([[0, a, b, 0]]))[0, 0]
                    assert first >= t0[a - 1] - 1e-9


# --------------------------------------------------------------------------- vectorised vs scalar


def scalar_step_times(model: CopterTiming, pos, v, h, path) -> list[float]:
    """docs/TIMING.md's measured formulas written leg by leg, straight from the text (the test's reference)."""
    path = list(path)
    K = len(path)
    ve = min(v, model.max_speed_mps)

    def theta(i, j, k):
        u = np.subtract(pos[j], pos[i])
        w = np.subtract(pos[k], pos[j])
        nu, nw = math.hypot(*u), math.hypot(*w)
        if nu == 0 or nw == 0:
            return 0.0
        return math.degrees(math.acos(max(-1.0, min(1.0, float(np.dot(u, w)) / (nu * nw)))))

    def c_at(k, share=0.5):  # overhead charged to a leg end at interior step k: a share of a(θ)
        if k == K - 2:
            return model.stop_overhead(v) / 2
        return float(model.turn_overhead(theta(path[k - 1], path[k], path[k + 1]), v)) * share

    f = model.turn_split  # the arriving leg's share; the leaving leg gets 1 - f

    out = []
    for k in range(1, K):
        a, b = path[k - 1], path[k]
        d = math.dist(pos[a], pos[b])
        if k == K - 1:
            t = model.return_time(h, d, v)
        else:
            t = d / ve + c_at(k, f)
            if k == 1 and model.swap_climb_mps > 0:
                # PX4 after the swap: climbs and flies at once (docs/TIMING.md, "PX4").
                t = model.ground_land_s + max(h / model.swap_climb_mps, d / ve) + model.swap_takeoff_const_s + c_at(k, f)
            elif k == 1:
                t += model.ground_land_s + model.takeoff_time(h) + model.stop_overhead(v) / 2
            else:
                t += c_at(k - 1, 1.0 - f)
        if k > 1:
            t += model.dwell_s
        out.append(t)
    return out


def random_copter_instance(seed: int):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 7))
    K = m + 2 + (int(rng.integers(0, 5)) if m > 1 else 0)  # one node cannot be visited twice in a row
    pos = np.vstack([[0.0, 0.0], rng.uniform(-1500, 1500, size=(m, 2))])
    if m >= 2 and rng.random() < 0.2:
        pos[2] = pos[1]  # two nodes at one place: a zero-length leg
    v = float(rng.choice([3.0, 5.0, 6.5, 10.0, 11.0, 14.0]))
    h = float(rng.uniform(5, 90))
    model = replace(
        rng.choice([COPTER, PX4]),
        return_mode=str(rng.choice(["land", "rtl"])),
        dwell_s=float(rng.choice([0.0, 2.5])),
    )
    swap = float(rng.uniform(0, 120))
    d0 = np.hypot(*pos[1:].T)
    periods = 2 * d0 / min(v, 10.33) + swap + 150 + rng.uniform(0, 900, size=m)
    paths = []
    while len(paths) < 10:
        interior = list(rng.permutation(np.arange(1, m + 1)))
        while len(interior) < K - 2:
            interior.insert(int(rng.integers(0, len(interior) + 1)), int(rng.integers(1, m + 1)))
        p = [0, *interior, 0]
        if all(a != b for a, b in zip(p, p[1:])):
            paths.append(p)
    bt = model.bind(pos, v, h)
    pr = RouteProblem(tuple(range(1, m + 1)), pos, periods, K, v, swap, bt)
    return model, pos, v, h, pr, np.array(paths, dtype=np.int64)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans())
def test_vectorised_step_times_equal_the_scalar_formulas(seed, no_table):
    """step_times of a population equals the leg-by-leg formulas, with and without the (m+1)³ turn table."""
    old = timing_mod.TURN_TABLE_MAX_ENTRIES
    timing_mod.TURN_TABLE_MAX_ENTRIES = 0 if no_table else old
    try:
        model, pos, v, h, _, paths = random_copter_instance(seed)
        bt = model.bind(pos, v, h)
    finally:
        timing_mod.TURN_TABLE_MAX_ENTRIES = old
    assert (bt._c3 is None) == no_table
    dt = bt.step_times(paths)
    assert dt.shape == (len(paths), paths.shape[1] - 1)
    for i, p in enumerate(paths):
        # (1e-6: arccos near a reversal is ill-conditioned, both forms round differently there)
        np.testing.assert_allclose(dt[i], scalar_step_times(model, pos, v, h, p), rtol=0, atol=1e-6)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_scalar_and_vectorised_evaluators_agree_under_copter_timing(seed):
    """evaluate_path and evaluate_population agree on every figure for a copter-timed RouteProblem."""
    _, _, _, _, pr, paths = random_copter_instance(seed)
    pop = evaluate_population(pr, paths)
    for i in range(len(paths)):
        ev = evaluate_path(pr, paths[i])
        assert pop.flight_time_s[i] == pytest.approx(ev.flight_time_s, abs=1e-9)
        np.testing.assert_allclose(pop.max_revisit_s[i], ev.max_revisit_s, atol=1e-9, rtol=0)
        np.testing.assert_allclose(pop.f_k_s[i], ev.f_k_s, atol=1e-9, rtol=0)
        np.testing.assert_allclose(pop.waiting_factors[i], ev.waiting_factors, atol=1e-9, rtol=1e-12)
        assert pop.overdue_penalty[i] == pytest.approx(ev.overdue_penalty, abs=1e-6)
        if math.isfinite(ev.objective):
            assert pop.objective[i] == pytest.approx(ev.objective, rel=1e-9, abs=1e-6)
        assert bool(pop.feasible[i]) == ev.feasible


# --------------------------------------------------------------------------- paper mode


def test_paper_timing_reproduces_spec_section6_through_the_timing_api():
    """timing_from_config('paper') gives docs/MODEL.md §6's leg times (S = 180) and, via tiny.toml, J = 0.934578."""
    model = timing_from_config("paper", {}, "tiny.toml")
    assert isinstance(model, PaperTiming)
    pos = np.array([[0.0, 0.0], [300.0, 0.0], [0.0, 400.0], [300.0, 400.0]])
    bt = model.bind(pos, 10.0, 30.0)
    dt = bt.step_times(np.array([[0, 1, 2, 3, 1, 0], [0, 1, 3, 2, 3, 0]]))
    np.testing.assert_array_equal(dt, [[30.0, 50.0, 30.0, 40.0, 30.0], [30.0, 40.0, 30.0, 30.0, 50.0]])
    np.testing.assert_array_equal(bt.base_to_node_s(), [30.0, 40.0, 50.0])
    scen = load_scenario(MISSIONS / "tiny.toml")
    assert scen.timing.describe() == {"model": "paper", "dwell_s": 0.0, "takeoff_s": 0.0, "landing_s": 0.0}
    ev = evaluate_path(RouteProblem.from_scenario(scen), [0, 1, 2, 3, 1, 0])
    assert ev.flight_time_s == 180.0
    assert ev.max_revisit_s == (120.0, 210.0, 210.0)
    assert ev.objective == pytest.approx(0.934578, abs=5e-7)


@pytest.mark.parametrize("name", ["paper-15.toml", "paper-43.toml", "tiny.toml"])
def test_bundled_paper_missions_use_paper_timing(name):
    """The paper's missions say timing = "paper"; everything else defaults to the copter model."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scen = load_scenario(MISSIONS / name)
    assert isinstance(scen.timing, PaperTiming)
    assert DEFAULT_TIMING == "copter"
    assert set(TIMING_KINDS) == {"copter", "px4", "paper"}


# --------------------------------------------------------------------------- presets, describe


def test_presets_say_where_their_numbers_come_from():
    """'copter' is ArduCopter's measured set; 'px4' PX4 1.16 SIH's, measured from the flights recorded in the repository."""
    c, p = timing_from_config("copter", None, "x"), timing_from_config("px4", None, "x")
    assert c == COPTER and p == PX4
    assert c.describe()["flight_measured"] is True and "measured" in c.describe()["source"]
    d = p.describe()
    assert d["model"] == "px4" and d["flight_measured"] is True and "tests/data/flights/px4" in d["source"]
    # Kept from PX4's defaults: MPC_Z_V_AUTO_DN 1.5, MPC_LAND_SPEED 0.7, MPC_LAND_ALT1/2 10/5; the cruise cap is measured.
    assert (d["descent_mps"], d["land_speed_mps"], d["land_alt_low_m"], d["land_ramp_m"], d["max_speed_mps"]) == (
        1.5,
        0.7,
        10.0,
        5.0,
        10.0,
    )
    # After the swap PX4 climbs and flies at once (MPC_Z_V_AUTO_UP 3 m/s); ArduCopter takes off first.
    assert d["swap_climb_mps"] == 3.0 and COPTER.swap_climb_mps == 0.0
    # Over the ramp the descent rate falls linearly from 1.5 to 0.7 m/s: 5/0.8·ln(1.5/0.7) s.
    assert PX4.descent_time(20.0) == pytest.approx(10 / 1.5 + 5 / 0.8 * math.log(1.5 / 0.7) + 5 / 0.7)


def test_describe_names_every_parameter_and_round_trips_through_the_table():
    """describe() holds the model name and every field; feeding it back as [timing] rebuilds the same model."""
    model = timing_from_config("copter", {"return": "rtl", "climb_mps": 3.0, "turn_scale": 1.2}, "x")
    d = model.describe()
    assert d["model"] == "copter" and d["return"] == "rtl" and d["climb_mps"] == 3.0
    # wind_oblique_gain (docs/TIMING.md, Wind) is recorded only when it differs from the preset's.
    # restart_s (docs/PATROL.md) only when given: plans without it stay as they were; hold_settle_s (a site's hold,
    # issue 26) as wind_oblique_gain.
    assert set(d) == {"model", *timing_mod.COPTER_TABLE_KEYS} - {"wind_oblique_gain", "restart_s", "hold_settle_s"}
    table = {k: v for k, v in d.items() if k != "model"}
    assert timing_from_config("copter", table, "x") == model


# --------------------------------------------------------------------------- validation

BAD_TABLES = [
    ({"climb_mp": 2.0}, ["x.toml", "[timing]", "unknown key(s) climb_mp", "allowed:"]),
    ({"climb_mps": "fast"}, ["x.toml", "[timing] climb_mps", "must be a finite number", "'fast'"]),
    ({"climb_mps": True}, ["[timing] climb_mps", "True"]),
    ({"climb_mps": 0}, ["x.toml", "[timing]", "climb_mps must be a finite number > 0", "got 0"]),
    ({"land_const_s": -1.0}, ["land_const_s must be a finite number >= 0", "-1.0"]),
    ({"max_speed_mps": float("inf")}, ["max_speed_mps", "inf"]),
    ({"return": "home"}, ["[timing]", "return must be 'land' or 'rtl'", "'home'"]),
    ({"return": 1}, ["[timing] return must be a string"]),
    ({"land_ramp_m": 12.0}, ["land_ramp_m (12) must not exceed land_alt_low_m (10)"]),
    ({"turn_overhead_s": [[1, 2], [3, 4]]}, ["turn_overhead_s must have one row per turn angle (5)", "2 row(s)"]),
    ({"turn_overhead_s": "big"}, ["turn_overhead_s must be an array of arrays"]),
    ({"stop_overhead_s": [1.0, 2.0]}, ["stop_overhead_s must have one value per speed", "got 2"]),
    ({"stop_overhead_s": [1.0, -2.0, 3.0, 4.0]}, ["stop_overhead_s values must be finite and >= 0", "-2.0"]),
    ({"turn_speeds_mps": [5, 8]}, ["turn_speeds_mps needs turn_overhead_s and stop_overhead_s"]),
    ({"turn_angles_deg": [0, 90, 180]}, ["turn_angles_deg needs turn_overhead_s"]),
    ({"turn_angles_deg": [0, 90, 170], "turn_overhead_s": [[0], [1], [2]]}, ["increase strictly from 0 to 180", "170"]),
    (
        {"turn_speeds_mps": [8, 5], "turn_overhead_s": [[0, 0]] * 5, "stop_overhead_s": [1, 2]},
        ["strictly increasing", "[8.0, 5.0]"],
    ),
    ({"flight_measured": "yes"}, ["flight_measured must be true or false"]),
]


@pytest.mark.parametrize("table,fragments", BAD_TABLES, ids=[next(iter(t)) + str(i) for i, (t, _) in enumerate(BAD_TABLES)])
def test_bad_timing_table_is_refused_naming_file_key_and_value(table, fragments):
    """Each bad [timing] value raises ScenarioError naming the file, the key and the value."""
    with pytest.raises(ScenarioError) as exc:
        timing_from_config("copter", table, "x.toml")
    msg = str(exc.value)
    for frag in fragments:
        assert frag in msg, (frag, msg)


def test_unknown_kind_and_paper_keys_are_refused():
    """[fleet] timing must be a known kind; copter keys under timing = 'paper' are unknown there."""
    with pytest.raises(ScenarioError, match=r"x.toml: \[fleet\] timing must be one of 'copter', 'px4', 'paper', got 'drone'"):
        timing_from_config("drone", None, "x.toml")
    with pytest.raises(ScenarioError, match=r"unknown key\(s\) climb_mps for timing = \"paper\""):
        timing_from_config("paper", {"climb_mps": 2.0}, "x.toml")


def test_timing_table_in_a_scenario_file(tmp_path):
    """A [timing] table in a scenario file is applied, and its errors name the file."""
    text = """
[base]
lat = -35.363261
lon = 149.165230
[fleet]
uavs = 1
speed_mps = 8.0
swap_s = 30.0
steps = 3
altitude_m = 25.0
timing = "px4"
[timing]
return = "rtl"
rtl_alt_m = 40
[[nodes]]
id = 1
x_m = 200.0
y_m = 0.0
period_s = 900
"""
    path = tmp_path / "site.toml"
    path.write_text(text)
    scen = load_scenario(path)
    assert scen.timing.name == "px4" and scen.timing.return_mode == "rtl" and scen.timing.rtl_alt_m == 40.0
    assert "overridden by [timing]: return, rtl_alt_m" in scen.timing.source
    path.write_text(text.replace("rtl_alt_m = 40", "rtl_altitude = 40"))
    with pytest.raises(ScenarioError, match=r"site.toml: \[timing\] unknown key\(s\) rtl_altitude"):
        load_scenario(path)


def test_short_loop_period_matches_the_flown_one():
    """docs/TIMING.md's short loop (4 legs, 343 m, 8 m/s, 20 m, Δ = 15 s): planned 58 s by the paper, flown 117 s.

    The notes do not give the loop's shape; a square through the base is assumed.
    """
    s = 343.0 / 4
    pos = np.array([[0, 0], [s, 0], [s, s], [0, s]], dtype=float)
    path = np.array([[0, 1, 2, 3, 0]])
    paper = PaperTiming().bind(pos, 8.0).step_times(path).sum() + 15.0
    copter = COPTER.bind(pos, 8.0, 20.0).step_times(path).sum() + 15.0
    assert paper == pytest.approx(343.0 / 8 + 15.0)
    assert copter == pytest.approx(117.0, rel=0.05)


def test_summary_line_names_model_and_main_parameters():
    """summarize(describe()) is one line naming the model, whether it is measured, and its return mode."""
    from uavplan.model.timing import summarize

    assert summarize(PaperTiming().describe()) == "paper (distance / speed)"
    assert summarize(PaperTiming(takeoff_s=5).describe()) == "paper (distance / speed, takeoff_s 5 s)"
    line = summarize(COPTER.describe())
    assert (
        line.startswith("copter (flight-measured): take-off h/2.5 m/s + 3.95 s") and "land 1.5/0.5 m/s below 10 m + 4.3 s" in line
    )
    rtl = summarize(replace(PX4, return_mode="rtl").describe())
    assert rtl.startswith("px4 (flight-measured)") and "RTL at 5 m/s" in rtl
    assert summarize(replace(PX4, flight_measured=False).describe()).startswith("px4 (NOT flight-measured)")


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_round_trip_lower_bound_holds_for_every_path(seed):
    """No valid path's wrap-around gap (minus the swap) is below round_trip_lower_bound_s; paper's is [0, j, 0]."""
    model, pos, v, h, pr, paths = random_copter_instance(seed)
    if (np.hypot(*np.diff(pos[1:], axis=0).T) < 1).any():
        return  # coincident nodes: no turn is defined there
    bt = model.bind(pos, v, h)
    bound = bt.round_trip_lower_bound_s()
    dt = bt.step_times(paths)
    t = np.concatenate([np.zeros((len(paths), 1)), np.cumsum(dt, axis=1)], axis=1)
    for r, p in enumerate(paths):
        for j in range(1, pr.m + 1):
            ks = [k for k in range(1, len(p) - 1) if p[k] == j]
            gap = t[r, ks[0]] + t[r, -1] - t[r, ks[-1]]
            assert gap >= bound[j - 1] - 1e-9
    lone = bt.step_times(np.array([[0, j, 0] for j in range(1, pr.m + 1)])).sum(axis=1)
    assert (lone >= bound - 1e-9).all()
    paper = PaperTiming(takeoff_s=3.0, dwell_s=1.0).bind(pos, v)
    np.testing.assert_allclose(
        paper.round_trip_lower_bound_s(), paper.step_times(np.array([[0, j, 0] for j in range(1, pr.m + 1)])).sum(axis=1)
    )


def test_restart_s_adds_to_every_swap_the_model_times(tmp_path):
    """[timing] restart_s (a swap that power-cycles the vehicle, docs/PATROL.md): the evaluator, the simulation and the
    watch time each swap as swap_s + restart_s, and plan.json records it; without it nothing changes."""
    from uavplan.model.evaluate import RouteProblem
    from uavplan.model.scenario import load_scenario

    text = (MISSIONS / "field-6.toml").read_text()
    plain = tmp_path / "plain.toml"
    plain.write_text(text)
    slow = tmp_path / "slow.toml"
    slow.write_text(text.replace('timing = "copter"', 'timing = "copter"\n\n[timing]\nrestart_s = 45', 1))
    a, b = load_scenario(plain), load_scenario(slow)
    assert a.swap_total_s == a.fleet.swap_s and b.swap_total_s == b.fleet.swap_s + 45
    pa, pb = RouteProblem.from_scenario(a), RouteProblem.from_scenario(b)
    assert pb.swap_s == pa.swap_s + 45
    route = [1, 2, 3, 4, 5, 6, 1]
    from uavplan.model.evaluate import evaluate_path

    ea, eb = evaluate_path(pa, pa.path_from_route(route)), evaluate_path(pb, pb.path_from_route(route))
    assert eb.flight_time_s == pytest.approx(ea.flight_time_s)  # the flight is the same ...
    assert eb.loop_period_s == pytest.approx(ea.loop_period_s + 45)  # ... the loop, S + Δ, is longer
    assert max(eb.max_revisit_s) == pytest.approx(max(ea.max_revisit_s) + 45)  # and so the gap across the swap
    assert "restart_s" not in a.timing.describe() and b.timing.describe()["restart_s"] == 45
    with pytest.raises(Exception, match="restart_s"):
        load_scenario_text = slow.read_text().replace("restart_s = 45", "restart_s = -1")
        bad = tmp_path / "bad.toml"
        bad.write_text(load_scenario_text)
        load_scenario(bad)
