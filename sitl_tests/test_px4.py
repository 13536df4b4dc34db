"""uavplan against a real PX4 v1.16.0 SITL (SIH quadrotor): upload, verify, tamper, mock == real, flight.

PX4's ports are fixed (GCS link to UDP 14550), so one PX4 runs at a time: every test here is in
one xdist group and the harness holds a machine-wide lock while a PX4 runs.
"""

from __future__ import annotations

import math

import pytest

from sitl_tests import harness
from sitl_tests.checks import Telemetry, command, compare_download, file_items, m, revisits
from sitl_tests.conftest import STYLES, export_styles, plan_figures, uavplan
from uavplan.link.mock import MockAutopilot

pytestmark = [pytest.mark.sitl, pytest.mark.xdist_group("px4")]


@pytest.fixture(scope="module")
def demo_exports(demo_plan, tmp_path_factory):
    return export_styles(demo_plan, tmp_path_factory.mktemp("demo-px4"), "px4")


@pytest.mark.parametrize("style", [s[0] for s in STYLES])
def test_demo_plan_uploads_verified_in_every_style(px4, demo_exports, style):
    """`uavplan upload` of the demo plan exits 0 on a real PX4, a plain download equals the file,
    and the mock's PX4 personality returns the same items as the vehicle."""
    from uavplan.formats import load_export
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


def test_continuous_two_cycle_flight_crosses_the_landing(px4, field6_plan, tmp_path):
    """A 2-cycle continuous PX4 mission of field-6 flies its first cycle, lands at the base and waits
    armed through the swap; then it flies the second cycle to the end (xfail where PX4 1.16 stays down)."""
    d = tmp_path / "fly"
    uavplan(
        "export", str(field6_plan), "--firmware", "px4", "--swap", "continuous", "--cycles", "2", "-o", str(d), "-q", check=True
    )
    v = px4()
    assert uavplan("upload", str(d), "--connect", v.url, "--timeout", "30").returncode == 0
    route = plan_figures(field6_plan)["uavs"][0]["route"]
    items = file_items(d / "uav1-px4.waypoints", "px4")
    wps = [it.seq for it in items if it.command == m.MAV_CMD_NAV_WAYPOINT]
    land = [it.seq for it in items if it.command == m.MAV_CMD_NAV_LAND]
    assert len(wps) == 2 * len(route) and len(land) == 3  # swap: LAND, NAV_DELAY, LAND
    tel = _fly_px4(v, wall_limit_s=400)
    reached = [s for s, _ in tel.reached]
    assert land[0] in reached and land[1] in reached, f"the swap landing and delay were not flown: {reached}"
    assert tel.armed or wps[len(route)] in reached, "PX4 disarmed during the swap instead of waiting armed"
    if wps[len(route)] not in reached:
        # Measured on PX4 1.16 SIH: after a mid-mission LAND and NAV_DELAY the vehicle sometimes
        # stays on the ground, armed, and never climbs to the next waypoint (docs/FORMATS.md).
        pytest.xfail(f"PX4 stayed on the ground after the swap landing (reached {reached}); known PX4 1.16 behaviour")
    assert wps[-1] in reached, f"the second cycle was not flown to its end: {reached}"
    assert not tel.armed, "PX4 did not land and disarm at the end"
    seq_site = {seq: route[k % len(route)] for k, seq in enumerate(wps)}
    flown = revisits(tel.reached, seq_site)
    planned = {int(k): x for k, x in plan_figures(field6_plan)["uavs"][0]["max_revisit_s"].items()}
    # The plan is timed with the copter (ArduCopter) model; PX4's own timing is another issue.
    # Printed for the record, not asserted here.
    print("PX4 flown vs planned (copter model) revisits:", {s: (round(flown[s], 1), round(planned[s], 1)) for s in sorted(flown)})
