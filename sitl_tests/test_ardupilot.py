"""uavplan against a real ArduCopter 4.5.6 SITL: upload, verify, tamper, fleet, faults, flight.

Each test starts its own vehicles (fresh temporary folders, free ports) and stops them. The
vehicle's mission is read back by a plain pymavlink client (sitl_tests/harness.py), never by
uavplan's own downloader, and compared with the exported files as pymavlink's loader reads them.
"""

from __future__ import annotations

import math
import time

import pytest

from sitl_tests import harness
from sitl_tests.checks import Telemetry, command, compare_download, file_items, m, revisits
from sitl_tests.conftest import STYLES, export_continuous, export_styles, plan_figures, uavplan
from sitl_tests.relay import MavlinkTcpRelay
from uavplan.link.mock import MockAutopilot

pytestmark = pytest.mark.sitl


@pytest.fixture(scope="module")
def demo_exports(demo_plan, tmp_path_factory):
    return export_styles(demo_plan, tmp_path_factory.mktemp("demo-ap"), "ardupilot")


@pytest.mark.parametrize("style", [s[0] for s in STYLES])
def test_demo_plan_uploads_verified_in_every_style(ardupilot, demo_exports, style):
    """`uavplan upload` of the demo plan exits 0 on a real ArduCopter, and a plain download equals the file."""
    v = ardupilot(sysid=1)
    d = demo_exports[style]
    p = uavplan("upload", str(d), "--connect", v.url, "--firmware", "ardupilot", "--uav", "1", "--timeout", "30")
    assert p.returncode == 0, p.stdout + p.stderr
    assert "verified" in p.stdout
    with harness.Gcs(v.url, 1) as g:
        got = g.download()
        if style.startswith("continuous"):  # the swap legs need these, set by upload
            assert int(g.param("MIS_OPTIONS")) & 4 and g.param("DISARM_DELAY") == 0
    assert compare_download(file_items(d / "uav1-ardupilot.waypoints", "ardupilot"), got, "ardupilot") == []


def test_tampered_item_is_reported_by_verify_only(ardupilot, demo_exports):
    """After a verified upload, one item changed behind uavplan's back: --verify-only names it and exits 1."""
    v = ardupilot(sysid=1)
    d = demo_exports["continuous-land"]
    assert (
        uavplan("upload", str(d), "--connect", v.url, "--firmware", "ardupilot", "--uav", "1", "--timeout", "30").returncode == 0
    )
    ok = uavplan("upload", str(d), "--connect", v.url, "--firmware", "ardupilot", "--uav", "1", "--verify-only")
    assert ok.returncode == 0, ok.stdout + ok.stderr
    with harness.Gcs(v.url, 1) as g:
        before = g.download()
        assert g.write_item(5, z=before[5]["z"] + 7.0) == m.MAV_MISSION_ACCEPTED
    bad = uavplan("upload", str(d), "--connect", v.url, "--firmware", "ardupilot", "--uav", "1", "--verify-only")
    assert bad.returncode == 1, bad.stdout + bad.stderr
    assert "item 5 (MAV_CMD_NAV_WAYPOINT)" in bad.stderr and "z " in bad.stderr
    assert "item 6" not in bad.stderr


@pytest.mark.parametrize("style", [s[0] for s in STYLES])
def test_mock_download_equals_real_download(ardupilot, demo_exports, style):
    """The mock's ArduPilot personality returns, item for item, what the real vehicle returns for the same upload."""
    from uavplan.missions.formats import load_export
    from uavplan.link import Timeouts, connect, upload_and_verify

    v = ardupilot(sysid=1)
    mission = [x for x in load_export(demo_exports[style], "ardupilot") if x.uav_id == 1][0]
    t = Timeouts(heartbeat_s=30)
    with connect(v.url) as link:
        upload_and_verify(link, mission, timeouts=t)
    with harness.Gcs(v.url, 1) as g:
        real = g.download()
    with MockAutopilot(firmware="ardupilot", sysid=1, home=mission.home) as mock:
        with connect(mock.url) as link:
            upload_and_verify(link, mission, timeouts=t)
        with harness.Gcs(mock.url, 1) as g:
            fake = g.download()
    assert len(real) == len(fake)
    for r, f in list(zip(real, fake))[1:]:  # seq 0: each vehicle's own home
        assert _same_item(r, f), (r, f)


def _same_item(a: dict, b: dict) -> bool:
    return all(a[k] == b[k] or (isinstance(a[k], float) and math.isnan(a[k]) and math.isnan(b[k])) for k in a if k != "current")


def test_fleet_each_route_on_its_own_vehicle(ardupilot, demo_plan, tmp_path):
    """Three vehicles (sysids 1-3), one --connect each: UAV n's route is on vehicle n and on no other."""
    d = tmp_path / "fleet"
    uavplan("export", str(demo_plan), "--firmware", "ardupilot", "-o", str(d), "-q", check=True)
    vs = [ardupilot(sysid=n) for n in (1, 2, 3)]
    args = ["upload", str(d), "--firmware", "ardupilot", "--timeout", "30"]
    for v in vs:
        args += ["--connect", v.url]
    p = uavplan(*args)
    assert p.returncode == 0, p.stdout + p.stderr
    files = {n: file_items(d / f"uav{n}-ardupilot.waypoints", "ardupilot") for n in (1, 2, 3)}
    for n, v in zip((1, 2, 3), vs):
        with harness.Gcs(v.url, n) as g:
            got = g.download()
        for k in (1, 2, 3):
            same = compare_download(files[k], got, "ardupilot") == []
            assert same == (k == n), f"vehicle sysid {n} holds UAV {k}'s route: {same}"


def test_links_given_out_of_order_reach_each_uavs_own_vehicle(ardupilot, demo_plan, tmp_path):
    """Field trial on real vehicles: the --connect given out of UAV order (the links of sysids 3, 1, 2). UAV n's route
    still lands on sysid n only, a warning says the links were out of order, the upload's record pairs n with n, and a
    watch with the links in that same wrong order checks that each vehicle holds its own UAV's mission."""
    import json

    d = tmp_path / "fleet"
    uavplan("export", str(demo_plan), "--firmware", "ardupilot", "-o", str(d), "-q", check=True)
    vs = {n: ardupilot(sysid=n) for n in (1, 2, 3)}
    links = []
    for n in (3, 1, 2):
        links += ["--connect", vs[n].url]
    p = uavplan("upload", str(d), "--firmware", "ardupilot", "--timeout", "30", *links)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "out of UAV order" in p.stderr, p.stderr
    files = {n: file_items(d / f"uav{n}-ardupilot.waypoints", "ardupilot") for n in (1, 2, 3)}
    for n, v in vs.items():
        with harness.Gcs(v.url, n) as g:
            got = g.download()
        for k in (1, 2, 3):
            assert (compare_download(files[k], got, "ardupilot") == []) == (k == n), f"sysid {n} holds UAV {k}'s route"
    rec = json.loads((d / "vehicles-ardupilot.json").read_text())
    assert sorted((e["uav"], e["sysid"], e["url"]) for e in rec["vehicles"]) == [(n, n, vs[n].url) for n in (1, 2, 3)]
    w = uavplan("watch", str(d), "--firmware", "ardupilot", "--seconds", "3", "--json", "--timeout", "30", *links)
    checks = [e for e in map(json.loads, w.stdout.splitlines()) if e.get("event") == "mission-check"]
    assert sorted((e["uav"], e["sysid"], e["ok"]) for e in checks) == [(n, n, True) for n in (1, 2, 3)], w.stdout + w.stderr


def test_fleet_upload_behind_one_link_goes_by_sysid(ardupilot, demo_plan, tmp_path):
    """--uav 2 over one shared link with vehicles 1-3 behind it: UAV 2's mission lands on sysid 2 only."""
    d = tmp_path / "fleet"
    uavplan("export", str(demo_plan), "--firmware", "ardupilot", "-o", str(d), "-q", check=True)
    vs = [ardupilot(sysid=n) for n in (1, 2, 3)]
    # One link that carries all three: a relay joining their SERIAL1 ports, as a telemetry router would.
    with MavlinkTcpRelay([v.extra_urls[0] for v in vs]) as relay:
        p = uavplan("upload", str(d), "--firmware", "ardupilot", "--uav", "2", "--connect", relay.url, "--timeout", "30")
        assert p.returncode == 0, p.stdout + p.stderr
        assert any(line.split()[:2] == ["2", "2"] for line in p.stdout.splitlines()), p.stdout
    want = file_items(d / "uav2-ardupilot.waypoints", "ardupilot")
    for n, v in zip((1, 2, 3), vs):
        with harness.Gcs(v.url, n) as g:
            got = g.download()
        assert (compare_download(want, got, "ardupilot") == []) == (n == 2)


def test_lossy_link_never_gives_a_false_verified(ardupilot, demo_exports):
    """Through a relay that drops 20 % of messages each way: verified and really on board, or a loud failure.

    Two tries always; on a loaded machine both can fail loudly (every retry timed out), which is the
    safe outcome but proves nothing of the upload, so up to two more tries are made until one gets
    through, and each try's outcome is printed."""
    v = ardupilot(sysid=1)
    d = demo_exports["continuous-land"]
    file = file_items(d / "uav1-ardupilot.waypoints", "ardupilot")
    outcomes = []
    for seed in (1, 2, 3, 4):
        if seed > 2 and any(rc == 0 for rc, _, _ in outcomes):
            break
        with MavlinkTcpRelay([v.url], loss=0.2, seed=seed) as relay:
            p = uavplan(
                "upload",
                str(d),
                "--connect",
                relay.url,
                "--firmware",
                "ardupilot",
                "--uav",
                "1",
                "--timeout",
                "30",
                "--retries",
                "10",
            )
        with harness.Gcs(v.url, 1) as g:
            got = g.download()
        on_board = compare_download(file, got, "ardupilot") == []
        outcomes.append((p.returncode, on_board, p.stderr.strip().splitlines()[-1:] if p.returncode else []))
        assert p.returncode in (0, 1, 3), p.stderr
        if p.returncode == 0:
            assert on_board, "upload said verified but the vehicle does not hold the mission"
        else:
            assert "error:" in p.stderr
        with harness.Gcs(v.url, 1) as g:  # start the next try from an empty vehicle
            g.c.mav.mission_clear_all_send(*g.target, m.MAV_MISSION_TYPE_MISSION)
            time.sleep(0.5)
        print(f"20 % loss, try {seed}: exit {outcomes[-1][0]}, on board {outcomes[-1][1]} {outcomes[-1][2]}")
    assert any(rc == 0 for rc, _, _ in outcomes), f"no upload got through 20 % loss: {outcomes}"


def test_vehicle_killed_mid_upload_is_never_success(ardupilot, demo_exports):
    """The vehicle dies while items are being sent: exit 3 or 1, never 0."""
    v = ardupilot(sysid=1)
    d = demo_exports["continuous-land"]
    with MavlinkTcpRelay([v.url], on_item=(10, v.kill)) as relay:
        p = uavplan(
            "upload",
            str(d),
            "--connect",
            relay.url,
            "--firmware",
            "ardupilot",
            "--uav",
            "1",
            "--timeout",
            "30",
            "--timeout-scale",
            "0.5",
            "--retries",
            "2",
        )
        assert relay.killed, "the relay never saw item 10 go to the vehicle"
    assert p.returncode in (1, 3), p.stdout + p.stderr
    assert "verified on board" not in p.stdout


def test_mission_survives_a_restart_without_wipe(ardupilot, demo_exports):
    """Restarted without -w in its own folder, the vehicle still holds the verified mission and its parameters."""
    v = ardupilot(sysid=1)
    d = demo_exports["continuous-land"]
    assert (
        uavplan("upload", str(d), "--connect", v.url, "--firmware", "ardupilot", "--uav", "1", "--timeout", "30").returncode == 0
    )
    wd, inst = v.workdir, v.instance
    v.stop(remove=False)
    v2 = ardupilot(sysid=1, workdir=wd, wipe=False, instance=inst)
    p = uavplan(
        "upload", str(d), "--connect", v2.url, "--firmware", "ardupilot", "--uav", "1", "--verify-only", "--timeout", "30"
    )
    assert p.returncode == 0, p.stdout + p.stderr
    with harness.Gcs(v2.url, 1) as g:
        got = g.download()
    assert compare_download(file_items(d / "uav1-ardupilot.waypoints", "ardupilot"), got, "ardupilot") == []


def _fly_ardupilot(v, wall_limit_s: float) -> Telemetry:
    """Arm in GUIDED, switch to AUTO and start the mission; collect telemetry until it ends."""
    with harness.Gcs(v.url, v.sysid) as g:
        tel = Telemetry(g)
        tel.request_streams(10)
        tel.arm(lambda: g.c.set_mode("GUIDED"), 60, "ArduCopter")
        g.c.set_mode("AUTO")
        tel.pump(0.5)
        assert command(g, m.MAV_CMD_MISSION_START, 0, 0) == m.MAV_RESULT_ACCEPTED
        tel.follow(wall_limit_s)  # the final LAND disarms (no MISSION_ITEM_REACHED for it)
        return tel


def test_continuous_three_cycle_flight_meets_the_plan(ardupilot, field6_plan, tmp_path):
    """A 3-cycle continuous mission of field-6 flies to its end; each site's flown longest revisit is
    within 2 % of the plan's max_revisit_s and within its period."""
    d = tmp_path / "fly"
    export_continuous(field6_plan, d, "ardupilot", 3)
    v = ardupilot(sysid=1)
    assert uavplan("upload", str(d), "--connect", v.url, "--timeout", "30").returncode == 0
    plan = plan_figures(field6_plan)
    route = plan["uavs"][0]["route"]
    items = file_items(d / "uav1-ardupilot.waypoints", "ardupilot")
    wps = [it.seq for it in items[1:] if it.command == m.MAV_CMD_NAV_WAYPOINT]
    assert len(wps) == 3 * len(route)
    seq_site = {seq: route[k % len(route)] for k, seq in enumerate(wps)}
    tel = _fly_ardupilot(v, wall_limit_s=400)
    reached = [s for s, _ in tel.reached]
    assert wps[-1] in reached, f"the mission did not reach its last waypoint: reached {reached}"
    assert not tel.armed, "the vehicle did not land and disarm at the end"
    flown = revisits(tel.reached, seq_site)
    assert set(flown) == set(route), f"sites flown twice or more: {sorted(flown)}"
    planned = {int(k): v for k, v in plan["uavs"][0]["max_revisit_s"].items()}
    periods = _periods("missions/field-6.toml")
    for site, got in sorted(flown.items()):
        want = planned[site]
        assert abs(got - want) <= 0.02 * want, f"site {site}: flew {got:.1f} s, plan {want:.1f} s"
        assert got <= periods[site], f"site {site}: flew {got:.1f} s > period {periods[site]} s"
    print({s: (round(flown[s], 2), round(planned[s], 2)) for s in flown})


def _periods(path: str) -> dict[int, float]:
    from uavplan.model.scenario import load_scenario
    from sitl_tests.conftest import ROOT

    scen = load_scenario(ROOT / path)
    return {n.id: n.period_s for n in scen.nodes}
