"""uavplan against a real PX4 v1.16.0 SITL (SIH quadrotor): upload, verify, tamper, mock == real, flight.

PX4's ports are fixed (GCS link to UDP 14550), so one PX4 runs at a time: every test here is in
one xdist group and the harness holds a machine-wide lock while a PX4 runs.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sitl_tests import harness
from sitl_tests.checks import Telemetry, command, compare_download, file_items, m, revisits
from sitl_tests.conftest import STYLES, export_continuous, export_styles, plan_figures, uavplan
from uavplan.link.mock import MockAutopilot

pytestmark = [pytest.mark.sitl, pytest.mark.xdist_group("px4")]


@pytest.fixture(scope="module")
def demo_exports(demo_plan, tmp_path_factory):
    return export_styles(demo_plan, tmp_path_factory.mktemp("demo-px4"), "px4")


@pytest.mark.parametrize("style", [s[0] for s in STYLES])
def test_demo_plan_uploads_verified_in_every_style(px4, demo_exports, style):
    """`uavplan upload` of the demo plan exits 0 on a real PX4, a plain download equals the file,
    and the mock's PX4 personality returns the same items as the vehicle."""
    from uavplan.missions.formats import load_export
    from uavplan.link import Timeouts, connect, upload_and_verify

    v = px4()
    d = demo_exports[style]
    p = uavplan("upload", str(d), "--connect", v.url, "--firmware", "px4", "--uav", "1", "--timeout", "30")
    assert p.returncode == 0, p.stdout + p.stderr
    with harness.Gcs(v.url, v.sysid) as g:
        real = g.download()
    assert compare_download(file_items(d / "uav1-px4.waypoints", "px4"), real, "px4") == []
    mission = [x for x in load_export(d, "px4") if x.uav_id == 1][0]
    with MockAutopilot(firmware="px4", sysid=v.sysid) as mock:
        with connect(mock.url) as link:
            upload_and_verify(link, mission, timeouts=Timeouts(heartbeat_s=10))
        with harness.Gcs(mock.url, v.sysid) as g:
            fake = g.download()
    assert len(fake) == len(real)
    for r, f in zip(real, fake):
        for k in r:
            if k != "current":
                assert r[k] == f[k] or (isinstance(r[k], float) and math.isnan(r[k]) and math.isnan(f[k])), (k, r, f)


def test_tampered_item_is_reported_by_verify_only(px4, demo_exports):
    """After a verified upload, one item changed behind uavplan's back: --verify-only names it and exits 1."""
    v = px4()
    d = demo_exports["continuous-land"]
    assert uavplan("upload", str(d), "--connect", v.url, "--firmware", "px4", "--uav", "1", "--timeout", "30").returncode == 0
    with harness.Gcs(v.url, v.sysid) as g:
        before = g.download()
        # PX4 takes no partial write of a stored mission: upload the whole list with one item moved.
        before[4]["x"] += 200  # about 2 m north
        assert g.upload(before) == m.MAV_MISSION_ACCEPTED
    bad = uavplan("upload", str(d), "--connect", v.url, "--firmware", "px4", "--uav", "1", "--verify-only", "--timeout", "30")
    assert bad.returncode == 1, bad.stdout + bad.stderr
    assert "item 4 (MAV_CMD_NAV_WAYPOINT)" in bad.stderr and "x/lat" in bad.stderr
    assert "item 5" not in bad.stderr


def _fly_px4(v, wall_limit_s: float, stall_s: float = 150.0) -> Telemetry:
    """Mission mode, arm (PX4 then takes off and flies the mission); collect telemetry until it
    ends ("Mission finished, landed" disarms) or no item comes for longer than any leg takes."""
    with harness.Gcs(v.url, v.sysid) as g:
        tel = Telemetry(g)
        tel.request_streams(10)
        # MAV_CMD_DO_SET_MODE: custom mode, main mode AUTO (4), sub mode MISSION (4).
        tel.arm(lambda: command(g, m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4), 90, "PX4")
        tel.follow(wall_limit_s, stall_s)
        return tel


def _model_arrivals(plan_json) -> tuple[list[int], np.ndarray]:
    """The plan's route and the model's arrival time at each of its waypoints in a cycle after a
    swap (0 = the swap's delay ends), from the scenario's timing model."""
    from uavplan.model.evaluate import RouteProblem
    from uavplan.model.scenario import load_scenario

    plan = plan_figures(plan_json)
    route = plan["uavs"][0]["route"]
    scen = load_scenario(Path(plan_json).parent / plan["scenario"]["path"])
    problem = RouteProblem.from_scenario(scen)
    dt = problem.timing.step_times(problem.path_from_route(route)[None, :])[0]
    return route, np.cumsum(dt)[:-1]


def test_continuous_two_cycle_flight_meets_the_px4_plan(px4, field6_px4_plan, tmp_path):
    """A 2-cycle continuous PX4 mission of field-6, planned with the measured px4 timing: the first cycle
    flies within 5 % of the model waypoint to waypoint; it lands and waits armed through the swap; when
    PX4 takes off again at once, every site's flown longest revisit is within 5 % of the plan.

    5 %, the issue's bar for PX4 over 2 cycles: the measured model usually lands within 2 % (held-out
    cycles −1.7 … +0.3 %), but PX4 SIH's own run-to-run spread reached +2.3 % on cycle 1 in one CI run
    (227.9 s flown, 222.8 s modelled), so 2 % is not a bar it holds every time. The errors are printed.

    PX4 1.16 SIH often does not: after the swap's second LAND it waits on the ground (measured 90 s)
    or never climbs (docs/TIMING.md, "PX4"); that is reported as an expected failure, with the numbers."""
    d = tmp_path / "fly"
    export_continuous(field6_px4_plan, d, "px4", 2)
    plan = plan_figures(field6_px4_plan)
    route, arrive = _model_arrivals(field6_px4_plan)
    items = file_items(d / "uav1-px4.waypoints", "px4")
    wps = [it.seq for it in items if it.command == m.MAV_CMD_NAV_WAYPOINT]
    land = [it.seq for it in items if it.command == m.MAV_CMD_NAV_LAND]
    assert len(wps) == 2 * len(route) and len(land) == 3  # swap: LAND, NAV_DELAY, LAND
    model_span = arrive[-1] - arrive[0]

    def fly() -> tuple[Telemetry, dict[int, float], float]:
        v = px4()
        assert uavplan("upload", str(d), "--connect", v.url, "--timeout", "30").returncode == 0
        tel = _fly_px4(v, wall_limit_s=400, stall_s=120)
        v.stop(remove=False)  # one PX4 at a time: a rerun starts a fresh one (its console kept for a failure report)
        at = dict((s, t) for s, t in tel.reached)
        assert all(w in at for w in wps[: len(route)]), f"the first cycle was not flown: {[s for s, _ in tel.reached]}"
        flown_span = at[wps[len(route) - 1]] - at[wps[0]]
        err = 100 * (flown_span / model_span - 1)
        print(f"PX4 cycle 1: flew {flown_span:.1f} s, model {model_span:.1f} s ({err:+.2f} %)")
        return tel, at, flown_span

    tel, at, flown_span = fly()
    if abs(flown_span - model_span) > 0.05 * model_span:
        # SIH runs on the host's clock: a stall of a loaded host shows as a slow leg. Said, and flown once more.
        print(f"PX4 cycle 1 missed the 5 % bar ({flown_span:.1f} s against {model_span:.1f} s): rerunning the flight once")
        tel, at, flown_span = fly()
        print(f"PX4 rerun: cycle 1 flew {flown_span:.1f} s, model {model_span:.1f} s")
    reached = [s for s, _ in tel.reached]
    assert abs(flown_span - model_span) <= 0.05 * model_span, f"cycle 1: flew {flown_span:.1f} s, model {model_span:.1f} s"
    assert land[1] in reached, f"the swap landing and delay were not flown: {reached}"
    assert tel.armed or wps[len(route)] in reached, "PX4 disarmed during the swap instead of waiting armed"
    delay_end = at[land[1]]  # the second LAND completes with the delay
    expected_first = delay_end + arrive[0]
    if wps[len(route)] not in at or at[wps[len(route)]] > expected_first + 15.0:
        got = f"{at[wps[len(route)]] - delay_end:.0f} s" if wps[len(route)] in at else "never"
        pytest.xfail(
            f"PX4 waited on the ground after the swap: first waypoint {got} after the delay, model {arrive[0]:.0f} s "
            f"(cycle 1 flew {flown_span:.1f} s, model {model_span:.1f} s); known PX4 1.16 SIH behaviour"
        )
    assert wps[-1] in reached, f"the second cycle was not flown to its end: {reached}"
    assert not tel.armed, "PX4 did not land and disarm at the end"
    seq_site = {seq: route[k % len(route)] for k, seq in enumerate(wps)}
    flown = revisits(tel.reached, seq_site)
    planned = {int(k): x for k, x in plan["uavs"][0]["max_revisit_s"].items()}
    assert set(flown) == set(route)
    for site, got in sorted(flown.items()):
        want = planned[site]
        assert abs(got - want) <= 0.05 * want, f"site {site}: flew {got:.1f} s, plan {want:.1f} s"
    print("PX4 flown vs planned (px4 model) revisits:", {s: (round(flown[s], 1), round(planned[s], 1)) for s in sorted(flown)})
