"""uavplan calibrate on real PX4 v1.16.0 SIH flights, recorded by tools/fly_px4_calibration.py into
tests/data/flights/px4/: how PX4's telemetry is read, that the fit of those flights is the published
``px4`` preset, and that the preset predicts field-6 flights it was not fitted on (heldout/).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from uavplan.ops.calibrate import calibrate_tlog, mission_segments, predict, read_tlog
from uavplan.model.timing import ARDUCOPTER_STOP_OVERHEAD_S, ARDUCOPTER_TURN_OVERHEAD_S, PX4

DATA = Path(__file__).parent / "data" / "flights" / "px4"
LOGS = sorted(DATA.glob("*.tlog"))
HELDOUT = sorted((DATA / "heldout").glob("*.tlog"))


def calibration_prior():
    """The prior of the published fit (docs/TIMING.md, "PX4"): PX4's rates (the measured cruise cap,
    climb and after-swap climb), ArduCopter's overhead table and neutral constants."""
    return replace(
        PX4,
        takeoff_const_s=4.0,
        land_const_s=3.0,
        rtl_const_s=3.0,
        swap_takeoff_const_s=0.0,
        turn_overhead_s=ARDUCOPTER_TURN_OVERHEAD_S,
        stop_overhead_s=ARDUCOPTER_STOP_OVERHEAD_S,
        turn_split=0.5,
    )


def test_the_recordings_are_small_and_complete():
    assert len(LOGS) == 7 and len(HELDOUT) == 4
    assert sum(p.stat().st_size for p in LOGS + HELDOUT) < 300_000


def test_px4_telemetry_is_read_as_px4_completions():
    """PX4 reports a LAND reached over the pad and a NAV_DELAY never: the LAND completes at touchdown,
    the delay with the second LAND (its own length later), the mission start at the DO_CHANGE_SPEED."""
    log = read_tlog(DATA / "v08-h40.tlog")
    assert log.autopilot == "px4" and log.clock == "time_boot_ms" and log.interventions == ()
    t = dict((s, x) for x, s in log.events)
    cmds = {it.seq: it.command for it in log.items}
    land, delay, land2 = 19, 20, 21
    assert (cmds[land], cmds[delay], cmds[land2]) == (21, 93, 21)
    assert t[delay] - t[land] == pytest.approx(10.0, abs=0.3)  # NAV_DELAY 10 s
    assert t[land2] == pytest.approx(t[delay], abs=1e-6)
    # From the last waypoint, 131 m away at 40 m: the descent alone takes more than 30 s.
    assert t[land] - t[18] > 131 / 8 + 30
    segs, _ = mission_segments(log)
    kinds = Counter(s.kind for s in segs)
    assert kinds == {"takeoff": 1, "leg": 20, "land": 2, "ground_land": 1, "takeoff_leg": 1}
    first = segs[0]
    assert first.kind == "takeoff" and (first.seq_from, first.seq_to) == (0, 1)  # DO_CHANGE_SPEED -> TAKEOFF
    rtl = [s for s in mission_segments(read_tlog(DATA / "v10-h25-rtl.tlog"))[0] if s.kind == "rtl"]
    assert len(rtl) == 1 and 40 < rtl[0].duration_s < 70  # no "reached" for RTL: touchdown


def test_fit_of_the_recorded_flights_is_the_published_px4_preset():
    """`uavplan calibrate tests/data/flights/px4/*.tlog --fit-split` from the calibration prior gives the
    px4 preset's numbers (rounded to 0.01 s there), with a residual rms of 1.3 s over 113 segments."""
    res = calibrate_tlog(LOGS, prior=calibration_prior(), fit_split=True)
    m = res.model
    assert len(res.segments) == 113
    assert m.turn_split == PX4.turn_split == 0.15
    for k in ("takeoff_const_s", "land_const_s", "rtl_const_s", "swap_takeoff_const_s"):
        assert getattr(m, k) == pytest.approx(getattr(PX4, k), abs=0.006), k
    assert m.climb_mps == pytest.approx(PX4.climb_mps, abs=0.006)
    assert m.turn_speeds_mps == PX4.turn_speeds_mps
    np.testing.assert_allclose(m.turn_overhead_s, PX4.turn_overhead_s, rtol=0, atol=0.006)
    np.testing.assert_allclose(m.stop_overhead_s, PX4.stop_overhead_s, rtol=0, atol=0.006)
    rms = float(np.sqrt(np.mean(res.residuals_s**2)))
    assert rms < 1.35 and float(np.sqrt(np.mean(res.prior_residuals_s**2))) > 5.0
    # The fitted share of a turn before "reached" beats ArduCopter's half.
    half = calibrate_tlog(LOGS, prior=calibration_prior())
    assert float(np.sqrt(np.mean(half.residuals_s**2))) > rms + 0.2


def _cycle_spans(log):
    """(flown, model) first-to-last waypoint time of each fully flown cycle, and of site 1's revisit in it."""
    segs, _ = mission_segments(log)
    t = dict((s, x) for x, s in log.events)
    wps = [it.seq for it in log.items if it.command == 16]
    n = len(wps) // 2
    out = []
    for c in range(2):
        a, b, r = wps[c * n], wps[c * n + n - 1], wps[c * n + 2]
        if b not in t:
            continue
        legs = [s for s in segs if s.kind == "leg" and a <= s.seq_from and s.seq_to <= b]
        assert len(legs) == n - 1
        span = (t[b] - t[a], sum(predict(PX4, s) for s in legs))
        rev = (t[r] - t[a], sum(predict(PX4, s) for s in legs if s.seq_to <= r))
        out.append((span, rev))
    return segs, out


@pytest.mark.parametrize("path", HELDOUT, ids=lambda p: p.stem)
def test_px4_preset_predicts_field6_flights_it_was_not_fitted_on(path):
    """field-6 (route 1 2 1 3 4 5 6, 8 m/s, 30 m) planned with the px4 preset and flown continuous
    on PX4 SITL (at 30 m, and once at 40 m), not part of the fit: each cycle, first to last
    waypoint, within 2 % of the model (flown: -1.7 ... +0.3 %; the second cycle is always the
    slower one); site 1's revisit inside a cycle (1 -> 2 -> 1) within 2.5 % (-1.9 ... +2.2 %);
    take-off within 2 s, landing within 4 s."""
    log = read_tlog(path)
    segs, cycles = _cycle_spans(log)
    assert cycles
    for (f, p), (fr, pr) in cycles:
        assert abs(p - f) <= 0.02 * f, (f, p)
        assert abs(pr - fr) <= 0.025 * fr, (fr, pr)
    for s in segs:
        if s.kind == "takeoff":
            assert abs(predict(PX4, s) - s.duration_s) < 2.0
        if s.kind == "land":
            assert abs(predict(PX4, s) - s.duration_s) < 4.0


def test_px4_waited_on_the_ground_after_the_swap_in_the_heldout_flight():
    """The after-swap leg is what the model cannot hold on PX4 1.16 SIH: in heldout/field6-px4-c2-a it
    took 121 s against 31 s predicted (the vehicle sat on the ground, armed, then climbed); in -b it
    never climbed. Recorded so that a PX4 change in this shows up (docs/TIMING.md, "PX4")."""
    a = [s for s in mission_segments(read_tlog(DATA / "heldout" / "field6-px4-c2-a.tlog"))[0] if s.kind == "takeoff_leg"]
    assert len(a) == 1 and a[0].duration_s > predict(PX4, a[0]) + 60
    b = read_tlog(DATA / "heldout" / "field6-px4-c2-b.tlog")
    assert not any(s.kind == "takeoff_leg" for s in mission_segments(b)[0])


def test_px4_preset_predicts_every_revisit_when_px4_takes_off_after_the_swap():
    """heldout/field6-px4-c2-d: PX4 climbed at once after the swap (32.3 s, model 31.4 s); every
    site's flown longest revisit is within 1 % of the px4-timed plan's (flown +0.03 ... +0.49 %)."""
    from uavplan.model.evaluate import RouteProblem, evaluate_path
    from uavplan.model.scenario import scenario_from_dict

    import tomllib

    data = tomllib.loads((Path(__file__).parents[1] / "missions" / "field-6.toml").read_text())
    data["fleet"]["timing"] = "px4"
    scen = scenario_from_dict(data)
    route = [1, 2, 1, 3, 4, 5, 6]  # `uavplan plan` of this scenario (seed 0)
    problem = RouteProblem.from_scenario(scen)
    planned = evaluate_path(problem, problem.path_from_route(route)).max_revisit_s
    log = read_tlog(DATA / "heldout" / "field6-px4-c2-d.tlog")
    wps = [it.seq for it in log.items if it.command == 16]
    assert len(wps) == 2 * len(route)
    visits: dict[int, list[float]] = {}
    for t, s in log.events:
        if s in wps:
            visits.setdefault(route[wps.index(s) % len(route)], []).append(t)
    for site in sorted(visits):
        flown = max(np.diff(visits[site]))
        want = float(planned[sorted(set(route)).index(site)])
        assert abs(flown - want) <= 0.01 * want, (site, flown, want)
