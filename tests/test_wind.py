"""The design wind (docs/TIMING.md, Wind): the wind triangle, per-leg ground speeds in both
timing models, directional (asymmetric) leg costs in the evaluator and the planner's guides,
scenario parsing, validate's warning and refusal, and what plan.json / reports record."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from uavplan.planning.aciga import _near_node, leg_times
from uavplan.cli import main
from uavplan.errors import ScenarioError
from uavplan.model.evaluate import RouteProblem, evaluate_path, evaluate_population
from uavplan.planning.plan import load_plan
from uavplan.model.scenario import load_scenario, scenario_from_dict
from uavplan.model.timing import COPTER, PaperTiming
from uavplan.model.wind import CALM, Wind, ground_speed, ground_speed_matrix, wind_check

# The winds below are strong on purpose: their "x % of the cruise speed" warning is expected.
pytestmark = pytest.mark.filterwarnings("ignore:.*of the 8 m/s cruise speed:UserWarning")

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
FIELD6 = MISSIONS / "field-6.toml"

EAST, NORTH, WEST, SOUTH = (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)


def gs(course, v, va, wind, hold="ground"):
    return float(ground_speed(np.array(course, dtype=float), v, va, wind, hold))


# --------------------------------------------------------------------------- the wind triangle


def test_wind_from_the_west_blows_towards_the_east():
    assert np.allclose(Wind(5.0, 270.0).velocity_en(), [5.0, 0.0])
    assert np.allclose(Wind(5.0, 0.0).velocity_en(), [0.0, -5.0])  # a north wind blows south
    assert Wind(3.0, 360.0).from_deg == 0.0


def test_ground_hold_keeps_the_commanded_speed_until_the_tilt_limit():
    w = Wind(8.0, 270.0)  # towards the east
    # Downwind: the copter holds its commanded 8 m/s, it does not speed up.
    assert gs(EAST, 8.0, 10.33, w) == pytest.approx(8.0)
    # Straight into it: the airspeed is capped at 10.33, the ground speed is what is left.
    assert gs(WEST, 8.0, 10.33, w) == pytest.approx(10.33 - 8.0)
    # Pure crosswind: sqrt(va² − w²) = 6.59 < 8.
    assert gs(NORTH, 8.0, 10.33, w) == pytest.approx(math.sqrt(10.33**2 - 64.0))
    # A light wind that the tilt limit absorbs changes nothing on any course.
    for c in (EAST, NORTH, WEST, SOUTH):
        assert gs(c, 5.0, 10.33, Wind(2.0, 270.0)) == pytest.approx(5.0)


def test_air_hold_is_the_textbook_triangle():
    w = Wind(3.0, 270.0)
    assert gs(EAST, 10.0, 10.0, w, "air") == pytest.approx(13.0)
    assert gs(WEST, 10.0, 10.0, w, "air") == pytest.approx(7.0)
    assert gs(NORTH, 10.0, 10.0, w, "air") == pytest.approx(math.sqrt(91.0))


def test_oblique_headwind_matches_the_equation():
    """course 263.7° in a 5.657 m/s west wind (ArduCopter SITL's 8 m/s at 30 m, square law): 4.69 m/s."""
    c = math.radians(263.7)
    u = (math.sin(c), math.cos(c))
    w = 8.0 * math.sqrt(0.5)
    wa = -w * math.cos(math.radians(270.0 - 263.7))
    wc = w * math.sin(math.radians(270.0 - 263.7))
    assert gs(u, 8.0, 10.33, Wind(w, 270.0)) == pytest.approx(wa + math.sqrt(10.33**2 - wc**2))
    assert gs(u, 8.0, 10.33, Wind(w, 270.0)) == pytest.approx(4.69, abs=0.01)


def test_any_direction_is_the_headwind_on_every_course():
    rng = np.random.default_rng(1)
    ang = rng.uniform(0, 2 * np.pi, 50)
    u = np.stack([np.sin(ang), np.cos(ang)], axis=-1)
    worst = ground_speed(u, 8.0, 10.33, Wind(6.0, None))
    assert np.allclose(worst, 10.33 - 6.0)
    for d in rng.uniform(0, 360, 20):  # no real direction is slower on any course
        assert (ground_speed(u, 8.0, 10.33, Wind(6.0, d)) >= worst - 1e-12).all()


def test_a_wind_the_vehicle_cannot_beat_raises():
    with pytest.raises(ValueError, match="cannot fly against"):
        ground_speed(np.array([1.0, 0.0]), 8.0, 10.33, Wind(10.33, 90.0))


def test_zero_length_legs_keep_the_still_air_speed():
    assert gs((0.0, 0.0), 8.0, 10.33, Wind(5.0, 0.0)) == 8.0


# --------------------------------------------------------------------------- the timing models

POS = np.array([[0.0, 0.0], [300.0, 0.0], [300.0, 300.0], [-200.0, 100.0], [0.0, -250.0]])


def test_calm_wind_gives_exactly_the_still_air_model():
    paths = np.array([[0, 1, 2, 3, 4, 0], [0, 4, 3, 1, 2, 0], [0, 2, 1, 4, 3, 0]])
    for model in (COPTER, PaperTiming(takeoff_s=3.0)):
        a = model.bind(POS, 8.0, 30.0).step_times(paths)
        b = model.bind(POS, 8.0, 30.0, wind=CALM).step_times(paths)
        assert np.array_equal(a, b)
        assert np.array_equal(model.bind(POS, 8.0, 30.0).base_to_node_s(), model.bind(POS, 8.0, 30.0, wind=CALM).base_to_node_s())


def test_copter_legs_in_a_known_wind_are_directional():
    w = Wind(6.0, 270.0)
    b = COPTER.bind(POS, 8.0, 30.0, wind=w)
    still = COPTER.bind(POS, 8.0, 30.0)
    g = ground_speed_matrix(POS, 8.0, COPTER.max_speed_mps, w, oblique_gain=COPTER.wind_oblique_gain)
    d = np.hypot(*(POS[:, None, :] - POS[None, :, :]).transpose(2, 0, 1))
    off = ~np.eye(len(POS), dtype=bool)
    assert np.allclose(b.leg_s[off], d[off] / g[off])
    # base -> node 1 is downwind (east): unchanged; node 1 -> base is straight into it.
    assert b.leg_s[0, 1] == pytest.approx(still.leg_s[0, 1])
    assert b.leg_s[1, 0] == pytest.approx(300.0 / (COPTER.max_speed_mps - 6.0))
    assert not np.allclose(b.leg_s, b.leg_s.T)
    # The landing from node 1 flies home into the wind: its horizontal part grows by the same amount.
    extra = 300.0 / (COPTER.max_speed_mps - 6.0) - 300.0 / 8.0
    assert b.return_s[1] - still.return_s[1] == pytest.approx(extra)
    # Take-off, turn and stop overheads are unchanged: a path's time differs by the leg times only.
    p = np.array([[0, 1, 2, 3, 0]])
    legs = [(0, 1), (1, 2), (2, 3), (3, 0)]  # the last: the landing's horizontal leg home
    want = sum(b.leg_s[i, j] - still.leg_s[i, j] for i, j in legs)
    assert b.step_times(p).sum() - still.step_times(p).sum() == pytest.approx(want)


def test_any_direction_keeps_the_matrix_symmetric_and_is_the_slowest():
    b = COPTER.bind(POS, 8.0, 30.0, wind=Wind(6.0, None))
    assert np.allclose(b.leg_s, b.leg_s.T)
    paths = np.array([[0, 1, 2, 3, 4, 0], [0, 4, 3, 2, 1, 0]])
    worst = b.step_times(paths).sum(axis=1)
    for d in (0.0, 45.0, 135.0, 270.0, 315.0):
        assert (COPTER.bind(POS, 8.0, 30.0, wind=Wind(6.0, d)).step_times(paths).sum(axis=1) <= worst + 1e-9).all()


def test_rtl_return_flies_home_at_its_ground_speed():
    from dataclasses import replace

    rtl = replace(COPTER, return_mode="rtl")
    w = Wind(6.0, 270.0)
    b, still = rtl.bind(POS, 8.0, 30.0, wind=w), rtl.bind(POS, 8.0, 30.0)
    g_home = ground_speed_matrix(POS, rtl.rtl_speed_mps, rtl.max_speed_mps, w, oblique_gain=rtl.wind_oblique_gain)[:, 0]
    d_home = np.hypot(POS[:, 0], POS[:, 1])
    assert np.allclose(b.return_s[1:] - still.return_s[1:], d_home[1:] / g_home[1:] - d_home[1:] / rtl.v_eff(rtl.rtl_speed_mps))
    # The lower bound stays below every real loop through each node.
    lb = b.round_trip_lower_bound_s()
    for j in range(1, len(POS)):
        for k in range(1, len(POS)):
            if k != j:
                assert b.step_times(np.array([[0, k, j, 0]])).sum() >= lb[j - 1] - 1e-9


def test_paper_model_in_wind_is_the_textbook_triangle():
    b = PaperTiming().bind(POS, 10.0, wind=Wind(3.0, 270.0))
    assert b.leg_s[0, 1] == pytest.approx(300.0 / 13.0)  # downwind, faster
    assert b.leg_s[1, 0] == pytest.approx(300.0 / 7.0)


# --------------------------------------------------------------------------- asymmetric costs


def _problem(wind: Wind, model=COPTER, periods=(900.0, 900.0, 900.0, 900.0), steps=7):
    return RouteProblem(
        node_ids=(1, 2, 3, 4),
        pos_xy=POS,
        period_s=np.array(periods),
        steps=steps,
        speed_mps=8.0,
        swap_s=15.0,
        timing=model.bind(POS, 8.0, 30.0, wind=wind),
    )


def test_evaluator_takes_each_leg_in_the_direction_flown():
    """A loop and its reverse fly the same legs in opposite directions: in a known wind each one's
    extra time over still air is the sum of its own legs' extra times, taken in the direction flown."""
    pr, still = _problem(Wind(6.0, 270.0)), _problem(CALM)
    extra_leg = pr.timing.leg_s - still.timing.leg_s  # (includes the landing leg home: return_s grows by it)
    for p in ([0, 1, 2, 3, 4, 0], [0, 4, 3, 2, 1, 0], [0, 3, 1, 4, 2, 0]):
        want = sum(extra_leg[i, j] for i, j in zip(p[:-1], p[1:]))
        got = evaluate_path(pr, p, check=False).flight_time_s - evaluate_path(still, p, check=False).flight_time_s
        assert got == pytest.approx(want, abs=1e-9)
    fwd = sum(extra_leg[i, j] for i, j in zip([0, 1, 2, 3, 4], [1, 2, 3, 4, 0]))
    rev = sum(extra_leg[i, j] for i, j in zip([0, 4, 3, 2, 1], [4, 3, 2, 1, 0]))
    assert abs(fwd - rev) > 1.0  # the direction matters


def test_vectorised_evaluator_matches_the_scalar_one_in_wind():
    rng = np.random.default_rng(3)
    for wind in (Wind(6.0, 270.0), Wind(7.0, 33.0), Wind(5.0, None)):
        for model in (COPTER, PaperTiming(dwell_s=2.0)):
            pr = _problem(wind, model, periods=(200.0, 400.0, 300.0, 250.0))
            paths = []
            while len(paths) < 40:
                mid = np.concatenate([rng.permutation(4) + 1, rng.integers(1, 5, 1)])
                rng.shuffle(mid)
                if (mid[1:] != mid[:-1]).all():
                    paths.append([0, *mid, 0])
            paths = np.array(paths)
            ev = evaluate_population(pr, paths)
            for r, p in enumerate(paths):
                ref = evaluate_path(pr, p)
                assert ev.flight_time_s[r] == pytest.approx(ref.flight_time_s)
                assert np.allclose(ev.max_revisit_s[r], ref.max_revisit_s)
                assert ev.overdue_penalty[r] == pytest.approx(ref.overdue_penalty)
                assert ev.difficulty[r] == pytest.approx(ref.difficulty)


def test_planner_guides_use_the_direction_flown():
    pr = _problem(Wind(6.0, 270.0))
    leg = leg_times(pr)
    g = pr.timing.ground_speed_mps
    d = np.hypot(*(POS[:, None, :] - POS[None, :, :]).transpose(2, 0, 1))
    off = ~np.eye(len(POS), dtype=bool)
    assert np.allclose(leg[off], d[off] / g[off])
    # A hand-made asymmetric matrix: 1 -> 2 -> 3 is cheap, 3 -> 2 is dear; node 4 is the
    # other way round. The detour prev=1 -> node -> nxt=3 must pick node 2.
    leg = np.full((5, 5), 100.0)
    np.fill_diagonal(leg, np.inf)
    leg[1, 2], leg[2, 3], leg[3, 2], leg[2, 1] = 1.0, 1.0, 500.0, 500.0
    leg[1, 4], leg[4, 3], leg[3, 4], leg[4, 1] = 60.0, 60.0, 1.0, 1.0
    node, ok = _near_node(np.random.default_rng(0), leg, np.array([1]), np.array([3]), q=1)
    assert ok[0] and node[0] == 2


# --------------------------------------------------------------------------- scenario, validate, plan.json


def _field6(**fleet) -> dict:
    import tomllib

    data = tomllib.loads(FIELD6.read_text())
    data["fleet"].update(fleet)
    return data


def test_scenario_reads_the_wind():
    s = scenario_from_dict(_field6(wind_mps=6, wind_from_deg=270))
    assert s.fleet.wind == Wind(6.0, 270.0)
    assert scenario_from_dict(_field6(wind_mps=6, wind_from_deg="any")).fleet.wind == Wind(6.0, None)
    assert scenario_from_dict(_field6(wind_mps=6)).fleet.wind.any_direction  # default: the worst case
    assert scenario_from_dict(_field6()).fleet.wind.calm


@pytest.mark.parametrize(
    "fleet, fragment",
    [
        ({"wind_mps": -1}, "wind_mps must be >= 0"),
        ({"wind_mps": "strong"}, "wind_mps must be a number"),
        (
            {"wind_mps": 4, "wind_from_deg": "west"},
            "wind_from_deg must be a number of degrees (where the wind blows from, 270 = west) or \"any\", got 'west'",
        ),
        ({"wind_mps": 4, "wind_from_deg": 400}, "wind_from_deg must be in [0, 360]"),
        ({"wind_mps": 10.4}, "cannot fly against it, the wind is not below the 10.33 m/s airspeed its tilt limit allows"),
        ({"wind_mps": 8, "timing": "paper"}, "not below the cruise speed (8 m/s, flown as an airspeed"),
    ],
)
def test_bad_wind_is_a_scenario_error(fleet, fragment):
    with pytest.raises(ScenarioError) as e:
        scenario_from_dict(_field6(**fleet), where="site.toml")
    assert fragment in str(e.value) and str(e.value).startswith("site.toml")


def test_wind_direction_without_a_wind_warns():
    with pytest.warns(UserWarning, match="no effect without wind_mps"):
        scenario_from_dict(_field6(wind_from_deg=90))


def test_wind_check_thresholds():
    assert wind_check(Wind(5.5, 0.0), 8.0, COPTER) == (None, None)  # 0.69 × cruise
    refusal, warning = wind_check(Wind(5.6, 0.0), 8.0, COPTER)  # 0.7 × cruise
    assert refusal is None and "70% of the 8 m/s cruise speed" in warning and "2.3" not in warning
    refusal, warning = wind_check(Wind(10.33, 0.0), 8.0, COPTER)
    assert "cannot fly against it" in refusal and warning is None


def _write(tmp_path: Path, **fleet) -> Path:
    text = FIELD6.read_text()
    extra = "".join(f"{k} = {json.dumps(v)}\n" for k, v in fleet.items())
    p = tmp_path / "windy.toml"
    p.write_text(text.replace('timing = "copter"\n', 'timing = "copter"\n' + extra))
    return p


def test_validate_warns_near_the_cruise_speed(tmp_path, capsys):
    p = _write(tmp_path, wind_mps=6.0, wind_from_deg=270)
    assert main(["validate", str(p)]) == 0
    out = capsys.readouterr()
    assert "wind_mps = 6 m/s is 75% of the 8 m/s cruise speed" in out.err
    assert "wind      6 m/s from 270°" in out.out
    assert main(["validate", str(p), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["wind"] == {"wind_mps": 6.0, "wind_from_deg": 270.0}


def test_validate_refuses_a_wind_the_vehicle_cannot_fly_against(tmp_path, capsys):
    p = _write(tmp_path, wind_mps=11.0)
    assert main(["validate", str(p)]) == 2
    err = capsys.readouterr().err
    assert "wind_mps = 11 m/s: the vehicle cannot fly against it" in err and "Traceback" not in err


def test_plan_json_records_the_wind_and_calm_plans_do_not(tmp_path):
    p = _write(tmp_path, wind_mps=6.0, wind_from_deg=180)
    args = ["--pop-size", "16", "--generations", "3", "--workers", "1", "--quiet", "--no-export"]
    assert main(["plan", str(p), "-o", str(tmp_path / "w")] + args) == 0
    data = json.loads((tmp_path / "w" / "plan.json").read_text())
    assert data["wind"] == {"wind_mps": 6.0, "wind_from_deg": 180.0}
    assert list(data)[list(data).index("timing") + 1] == "wind"
    plan, scen = load_plan(tmp_path / "w" / "plan.json")
    assert plan.wind == data["wind"] and scen.fleet.wind == Wind(6.0, 180.0)
    # Its figures are the windy model's: a calm re-evaluation of the same route is shorter.
    from uavplan.model.evaluate import RouteProblem as RP

    route = data["uavs"][0]["route"]
    calm = load_scenario(FIELD6)
    pr = RP.from_scenario(calm, node_ids=data["uavs"][0]["nodes"], steps=len(route) + 2, uav_id=1)
    assert evaluate_path(pr, pr.path_from_route(route)).flight_time_s < data["uavs"][0]["flight_time_s"] - 5.0
    assert main(["plan", str(FIELD6), "-o", str(tmp_path / "c")] + args) == 0
    assert "wind" not in json.loads((tmp_path / "c" / "plan.json").read_text())


def test_a_plan_whose_wind_was_edited_does_not_load(tmp_path):
    p = _write(tmp_path, wind_mps=6.0, wind_from_deg=180)
    args = ["--pop-size", "16", "--generations", "3", "--workers", "1", "--quiet", "--no-export"]
    assert main(["plan", str(p), "-o", str(tmp_path / "w")] + args) == 0
    f = tmp_path / "w" / "plan.json"
    data = json.loads(f.read_text())
    data["wind"]["wind_from_deg"] = 0.0
    f.write_text(json.dumps(data))
    from uavplan.errors import PlanError

    with pytest.raises(PlanError, match="key 'wind'"):
        load_plan(f)


def test_report_names_the_design_wind(tmp_path, capsys):
    p = _write(tmp_path, wind_mps=3.0, wind_from_deg="any")
    args = ["--pop-size", "16", "--generations", "3", "--workers", "1", "--quiet", "--no-export"]
    assert main(["plan", str(p), "-o", str(tmp_path / "w")] + args) == 0
    capsys.readouterr()
    assert main(["report", str(tmp_path / "w" / "plan.json")]) == 0
    assert "| design wind | 3 m/s any direction (worst case per leg) |" in capsys.readouterr().out


def test_oblique_airflow_raises_the_airspeed_limit_as_measured():
    """k = 0.12 (ArduCopter SITL quad): where the limit binds, |a| = va (1 + k sin²2φ) exactly;
    straight into the wind nothing changes; k = 0 is the isotropic triangle."""
    rng = np.random.default_rng(5)
    ang = rng.uniform(0, 2 * np.pi, 200)
    u = np.stack([np.sin(ang), np.cos(ang)], axis=-1)
    w = Wind(8.0, 270.0)
    iso = ground_speed(u, 8.0, 10.33, w)
    g = ground_speed(u, 8.0, 10.33, w, oblique_gain=0.12)
    assert (g >= iso - 1e-12).all() and (g <= 8.0 + 1e-12).all()
    wv = w.velocity_en()
    a = g[:, None] * u - wv
    air = np.hypot(a[:, 0], a[:, 1])
    phi = np.arctan2(u[:, 0] * a[:, 1] - u[:, 1] * a[:, 0], (u * a).sum(axis=1))
    bind = g < 8.0 - 1e-9
    assert bind.sum() > 50
    assert np.allclose(air[bind], 10.33 * (1 + 0.12 * np.sin(2 * phi[bind]) ** 2), atol=1e-9)
    assert gs(WEST, 8.0, 10.33, w) == pytest.approx(float(ground_speed(np.array(WEST), 8.0, 10.33, w, oblique_gain=0.12)))


def test_oblique_gain_is_a_timing_key_recorded_only_when_changed():
    from uavplan.model.timing import PX4, timing_from_config

    assert "wind_oblique_gain" not in COPTER.describe() and PX4.wind_oblique_gain == 0.0
    m = timing_from_config("copter", {"wind_oblique_gain": 0.0}, "site.toml")
    assert m.describe()["wind_oblique_gain"] == 0.0
    with pytest.raises(ScenarioError, match="wind_oblique_gain must be a number in"):
        timing_from_config("copter", {"wind_oblique_gain": 2.0}, "site.toml")


def test_local_search_insertions_use_the_direction_flown():
    """The wide neighbourhood inserts, between prev and next, the node with the cheapest prev -> node -> next."""
    from uavplan.planning.aciga import _neighbourhood

    leg = np.full((5, 5), 100.0)
    np.fill_diagonal(leg, np.inf)
    leg[1, 2], leg[2, 3], leg[3, 2], leg[2, 1] = 1.0, 1.0, 500.0, 500.0
    leg[1, 4], leg[4, 3], leg[3, 4], leg[4, 1] = 60.0, 60.0, 1.0, 1.0
    path = np.array([0, 1, 3, 4, 2, 1, 0])
    rows = {tuple(int(x) for x in r) for r in _neighbourhood(path, 4, leg, wide_nodes=1)}
    assert (0, 1, 2, 3, 4, 2, 0) in rows  # 1 -> 2 -> 3 costs 2
    assert (0, 1, 4, 3, 4, 2, 0) not in rows  # 1 -> 4 -> 3 costs 120 (the reverse legs would say 2)


def _assert_no_wrap_gap_below(b, bound, rng, m: int) -> None:
    """On 60 random paths over m nodes (each visited, two of them twice), every node's wrap-around gap >= its bound."""
    paths = []
    while len(paths) < 60:
        mid = np.concatenate([rng.permutation(m) + 1, rng.integers(1, m + 1, 2)])
        rng.shuffle(mid)
        if (mid[1:] != mid[:-1]).all():
            paths.append([0, *mid, 0])
    paths = np.array(paths)
    t = np.concatenate([np.zeros((len(paths), 1)), np.cumsum(b.step_times(paths), axis=1)], axis=1)
    for r, p in enumerate(paths):
        for j in range(1, m + 1):
            ks = [k for k in range(1, len(p) - 1) if p[k] == j]
            assert t[r, ks[0]] + t[r, -1] - t[r, ks[-1]] >= bound[j - 1] - 1e-9


@pytest.mark.parametrize("seed", range(6))
def test_round_trip_lower_bound_holds_in_wind(seed):
    """No path's wrap-around gap (without the swap) is below round_trip_lower_bound_s in a wind either
    (land and RTL returns, known and "any" directions): the unservable-node check stays safe."""
    from dataclasses import replace

    rng = np.random.default_rng(seed)
    m = 5
    pos = np.vstack([[0.0, 0.0], rng.uniform(-600, 600, size=(m, 2))])
    wind = Wind(float(rng.uniform(2, 9)), None if seed % 3 == 0 else float(rng.uniform(0, 360)))
    model = replace(COPTER, return_mode="rtl") if seed % 2 else COPTER
    b = model.bind(pos, float(rng.uniform(5, 11)), 30.0, wind=wind)
    bound = b.round_trip_lower_bound_s()
    _assert_no_wrap_gap_below(b, bound, rng, m)


@pytest.mark.parametrize("preset", ["copter", "px4"])
def test_the_first_leg_from_the_base_flies_in_the_wind_too(preset):
    """The take-off leg (and PX4's climb-and-fly leg after the swap) is timed at its ground speed:
    base -> node 1 flown into a wind from the east takes longer by exactly its leg's difference
    (copter), or by PX4's max(climb, leg) rule."""
    from uavplan.model.timing import PRESETS

    model = PRESETS[preset]
    w = Wind(6.0, 90.0)  # from the east: base -> node 1 (east) is straight into it
    b = model.bind(POS, 8.0, 30.0, wind=w)
    still = model.bind(POS, 8.0, 30.0)
    assert b.leg_s[0, 1] > still.leg_s[0, 1] * 1.5
    p = np.array([[0, 1, 2, 3, 0]])
    first, first_still = b.step_times(p)[0, 0], still.step_times(p)[0, 0]
    if model.swap_climb_mps > 0:
        climb = 30.0 / model.swap_climb_mps
        want = max(climb, b.leg_s[0, 1]) - max(climb, still.leg_s[0, 1])
    else:
        want = b.leg_s[0, 1] - still.leg_s[0, 1]
    assert first - first_still == pytest.approx(want)
    assert b.base_to_node_s()[0] - still.base_to_node_s()[0] == pytest.approx(want)


@pytest.mark.parametrize("seed", range(4))
def test_round_trip_lower_bound_holds_in_wind_for_px4(seed):
    """The unservable-node bound stays below every path's wrap-around gap with PX4's after-swap leg in a wind."""
    from uavplan.model.timing import PX4

    rng = np.random.default_rng(100 + seed)
    m = 5
    pos = np.vstack([[0.0, 0.0], rng.uniform(-600, 600, size=(m, 2))])
    wind = Wind(float(rng.uniform(2, 9)), None if seed % 2 == 0 else float(rng.uniform(0, 360)))
    b = PX4.bind(pos, float(rng.uniform(5, 10)), 30.0, wind=wind)
    bound = b.round_trip_lower_bound_s()
    _assert_no_wrap_gap_below(b, bound, rng, m)
