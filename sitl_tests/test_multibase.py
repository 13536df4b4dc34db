"""Two bases 3 km apart, one ArduCopter 4.5.6 SITL at each (issue 27): each vehicle starts at its own base's home,
gets its base's mission with one `uavplan upload`, the roster's sysids saying which vehicle is which UAV, and both fly
one continuous 2-cycle mission at once. Each site's flown longest revisit is within 2 % of the plan's."""

from __future__ import annotations

import math
import threading

import pytest

from sitl_tests import harness
from sitl_tests.checks import Telemetry, command, file_items, m, revisits
from sitl_tests.conftest import export_continuous, plan_figures, uavplan

pytestmark = pytest.mark.sitl

NORTH = (-35.336312, 149.165230, 584.0)  # 3.0 km north of SOUTH
SOUTH = harness.HOME  # ArduPilot SITL's default home, the Canberra field
SYSIDS = {1: 11, 2: 12}  # the roster's, so UAV n is not sysid n: only the roster says which vehicle is which

# Metres east/north of the first base (north); the south sites lie round the south base, 2990 m south of it.
SCENARIO = f"""\
name = "two-bases-sitl"
[[bases]]
id = "north"
lat = {NORTH[0]}
lon = {NORTH[1]}
alt_amsl_m = {NORTH[2]}
swap_s = 15
[[bases]]
id = "south"
lat = {SOUTH[0]}
lon = {SOUTH[1]}
alt_amsl_m = {SOUTH[2]}
swap_s = 25
[fleet]
steps = 5
altitude_m = 30
timing = "copter"
[planner]
seed = 0
[[uavs]]
id = 1
base = "north"
speed_mps = 10
sysid = {SYSIDS[1]}
[[uavs]]
id = 2
base = "south"
speed_mps = 8
sysid = {SYSIDS[2]}
[[nodes]]
id = 1
x_m = 150
y_m = 90
period_s = 400
[[nodes]]
id = 2
x_m = -130
y_m = 170
period_s = 400
[[nodes]]
id = 3
x_m = 140
y_m = -3090
period_s = 400
[[nodes]]
id = 4
x_m = -110
y_m = -2880
period_s = 400
[[nodes]]
id = 5
x_m = 40
y_m = -3210
period_s = 400
"""


def _distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    from uavplan.model.geo import distance_m

    return float(distance_m(lat1, lon1, lat2, lon2))


class _Track(Telemetry):
    """Telemetry that also keeps the vehicle's first position fix and how far it ever got from it."""

    def __init__(self, gcs) -> None:
        super().__init__(gcs)
        self.first: tuple[float, float] | None = None
        self.farthest_m = 0.0

    def on(self, msg) -> None:
        super().on(msg)
        if msg.get_type() == "GLOBAL_POSITION_INT" and (msg.lat or msg.lon):
            here = (msg.lat / 1e7, msg.lon / 1e7)
            if self.first is None:
                self.first = here
            self.farthest_m = max(self.farthest_m, _distance_m(*self.first, *here))


def _fly(v, wall_limit_s: float, out: dict, key: int) -> None:
    """Arm in GUIDED, AUTO, MISSION_START; follow it to the final landing (what test_ardupilot does, in a thread)."""
    try:
        with harness.Gcs(v.url, v.sysid) as g:
            tel = _Track(g)
            tel.request_streams(10)
            tel.pump(2.0)  # a position fix before take-off: where the vehicle starts
            tel.arm(lambda: g.c.set_mode("GUIDED"), 60, f"ArduCopter sysid {v.sysid}")
            g.c.set_mode("AUTO")
            tel.pump(0.5)
            assert command(g, m.MAV_CMD_MISSION_START, 0, 0) == m.MAV_RESULT_ACCEPTED
            tel.follow(wall_limit_s)
            out[key] = tel
    except BaseException as exc:  # noqa: BLE001 - reported by the test
        out[key] = exc


def test_two_bases_fly_each_its_own_mission_within_2_percent(ardupilot, tmp_path):
    scen = tmp_path / "two-bases.toml"
    scen.write_text(SCENARIO)
    uavplan("plan", str(scen), "-o", str(tmp_path / "plan"), "-q", check=True)
    plan_json = tmp_path / "plan" / "plan.json"
    plan = plan_figures(plan_json)
    d = export_continuous(plan_json, tmp_path / "fly", "ardupilot", 2)
    uavs = {u["id"]: u for u in plan["uavs"]}
    homes = {1: NORTH, 2: SOUTH}
    for uid, u in uavs.items():  # each UAV flies its own base's sites: the north ones 1-2, the south ones 3-5
        assert set(u["route"]) == ({1, 2} if uid == 1 else {3, 4, 5}), u["route"]
        assert _distance_m(u["pad"]["lat"], u["pad"]["lon"], *homes[uid][:2]) < 0.5

    # Started the other way round (UAV 2's vehicle first, given first): the roster's sysids decide, not the order.
    v2 = ardupilot(sysid=SYSIDS[2], home=SOUTH)
    v1 = ardupilot(sysid=SYSIDS[1], home=NORTH)
    p = uavplan("upload", str(d), "--connect", v2.url, "--connect", v1.url, "--timeout", "30")
    assert p.returncode == 0, p.stdout + p.stderr
    assert "UAV 1 -> sysid 11" in p.stdout and "UAV 2 -> sysid 12" in p.stdout, p.stdout

    results: dict[int, object] = {}
    threads = [
        threading.Thread(target=_fly, args=(v, 600.0, results, uid), daemon=True) for uid, v in ((1, v1), (2, v2))
    ]  # 600 s: a hang guard, about 10x the flight's wall time
    for th in threads:
        th.start()
    for th in threads:
        th.join(660.0)
    flown_all: dict[int, tuple[float, float]] = {}
    for uid, v in ((1, v1), (2, v2)):
        tel = results.get(uid)
        if isinstance(tel, BaseException):
            raise tel
        assert isinstance(tel, _Track), f"UAV {uid}: its flight thread did not finish"
        # it took off from its own base's home, and flew round it (its sites are within 400 m, the other base 3 km)
        assert tel.first is not None and _distance_m(*tel.first, *homes[uid][:2]) < 5.0, tel.first
        assert 100.0 < tel.farthest_m < 500.0, tel.farthest_m
        route = uavs[uid]["route"]
        items = file_items(d / f"uav{uid}-ardupilot.waypoints", "ardupilot")
        wps = [it.seq for it in items[1:] if it.command == m.MAV_CMD_NAV_WAYPOINT]
        assert len(wps) == 2 * len(route)
        seq_site = {seq: route[k % len(route)] for k, seq in enumerate(wps)}
        reached = [s for s, _ in tel.reached]
        assert wps[-1] in reached, f"UAV {uid}: the mission did not reach its last waypoint: reached {reached}"
        assert not tel.armed, f"UAV {uid}: the vehicle did not land and disarm at the end"
        flown = revisits(tel.reached, seq_site)
        assert set(flown) == set(route), f"UAV {uid}: sites flown twice: {sorted(flown)}"
        for site, got in flown.items():
            want = float(uavs[uid]["max_revisit_s"][str(site)])
            assert math.isfinite(got) and abs(got - want) <= 0.02 * want, f"site {site}: flew {got:.1f} s, plan {want:.1f} s"
            flown_all[site] = (round(got, 2), round(want, 2))
    print({s: flown_all[s] for s in sorted(flown_all)})
