"""Site actions (issue 26) flown on the live vehicles: a small scenario with ``dwell_s = 10`` and
``action = "photo"`` at every site, planned, exported, uploaded by uavplan and flown.

ArduCopter 4.5.6 (camera ``CAM1_TYPE 1``, a servo shutter on ``SERVO11_FUNCTION 10``, docs/LINK.md "Site
actions on real autopilots"): a continuous 2-cycle mission; each site's flown longest revisit, from the
MISSION_ITEM_REACHED stamps on the vehicle's clock and from uavplan's watch fed the same messages (its visits
at report − hold), within 2 % of the plan; one CAMERA_FEEDBACK per visit, taken at the site. PX4 1.16 SIH (no camera): one cycle; the flown arrivals (report − hold), site to site,
within 2 % of the model's.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from sitl_tests.checks import Telemetry, command, file_items, m, revisits
from sitl_tests.conftest import export_continuous, plan_figures, uavplan

pytestmark = [pytest.mark.sitl]

SCENARIO = """
name = "actions-3"

[base]
lat = -35.363261
lon = 149.165230
alt_amsl_m = 584.0

[fleet]
uavs = 1
speed_mps = 8.0
swap_s = 15.0
steps = 5
altitude_m = 20.0
timing = "{timing}"
dwell_s = 10.0
action = "photo"

[planner]
seed = 0
pop_size = 100
generations = 20

[[nodes]]
id = 1
x_m = 90.0
y_m = 20.0
period_s = 600

[[nodes]]
id = 2
x_m = 120.0
y_m = 130.0
period_s = 600

[[nodes]]
id = 3
x_m = -20.0
y_m = 100.0
period_s = 600
"""

CAMERA = {"CAM1_TYPE": 1, "SERVO11_FUNCTION": 10}


class _CamTelemetry(Telemetry):
    """Telemetry that also keeps every CAMERA_FEEDBACK (img_idx, lat, lon) and feeds every message to ``watch``
    (uavplan's watch state machine, as ``uavplan watch`` runs it), keeping its events."""

    def __init__(self, gcs, watch=None) -> None:
        super().__init__(gcs)
        self.photos: list[tuple[int, float, float]] = []
        self.watch = watch
        self.events: list[dict] = []

    def on(self, msg) -> None:
        if self.watch is not None:  # the watch's clock: wall time x the simulator's speed-up, as ``uavplan watch --speed``
            now = time.monotonic() * self.watch.config.time_scale
            self.events += self.watch.feed(msg.get_srcSystem(), msg, now)
        if msg.get_type() == "CAMERA_FEEDBACK":
            self.photos.append((int(msg.img_idx), msg.lat / 1e7, msg.lng / 1e7))
            return
        super().on(msg)


def _planned(tmp_path: Path, timing: str) -> tuple[Path, Path]:
    scen = tmp_path / f"actions-{timing}.toml"
    scen.write_text(SCENARIO.format(timing=timing))
    out = tmp_path / "plan"
    uavplan("plan", str(scen), "-o", str(out), "-q", check=True, timeout=300)
    return scen, out / "plan.json"


def test_ardupilot_two_cycles_with_dwell_and_photo_meet_the_plan(ardupilot, tmp_path):
    from uavplan.model.geo import distance_m
    from uavplan.model.scenario import load_scenario
    from sitl_tests import harness

    scen_path, plan_json = _planned(tmp_path, "copter")
    scen = load_scenario(scen_path)
    d = tmp_path / "fly"
    export_continuous(plan_json, d, "ardupilot", 2)
    v = ardupilot(sysid=1, params=CAMERA)
    up = uavplan("upload", str(d), "--connect", v.url, "--timeout", "30")
    assert up.returncode == 0, up.stdout + up.stderr
    plan = plan_figures(plan_json)
    route = plan["uavs"][0]["route"]
    items = file_items(d / "uav1-ardupilot.waypoints", "ardupilot")
    wps = [it.seq for it in items[1:] if it.command == m.MAV_CMD_NAV_WAYPOINT]
    assert len(wps) == 2 * len(route)
    cams = [it.seq for it in items if it.command == m.MAV_CMD_IMAGE_START_CAPTURE]
    assert len(cams) == len(wps) and all(c == w + 1 for c, w in zip(cams, wps))
    assert all(items[w].param1 == 10 for w in wps)
    seq_site = {seq: route[k % len(route)] for k, seq in enumerate(wps)}
    from uavplan.missions.formats import load_export
    from uavplan.ops.watch import Watch, WatchConfig, watch_plan
    from uavplan.planning.plan import load_plan

    wplan = watch_plan(load_plan(plan_json, scen)[0], scen, load_export(d, "ardupilot"), swap="continuous", cycles=2)
    with harness.Gcs(v.url, v.sysid) as g:
        speed = float(harness.AP_SPEEDUP)
        tel = _CamTelemetry(g, Watch(wplan, {1: v.sysid}, WatchConfig(time_scale=speed), now=time.monotonic() * speed))
        tel.request_streams(10)
        tel.arm(lambda: g.c.set_mode("GUIDED"), 60, "ArduCopter")
        g.c.set_mode("AUTO")
        tel.pump(0.5)
        assert command(g, m.MAV_CMD_MISSION_START, 0, 0) == m.MAV_RESULT_ACCEPTED
        tel.follow(400)
    reached = [s for s, _ in tel.reached]
    assert wps[-1] in reached, f"the mission did not reach its last waypoint: reached {reached}"
    assert not tel.armed, "the vehicle did not land and disarm at the end"
    flown = revisits(tel.reached, seq_site)
    planned = {int(k): x for k, x in plan["uavs"][0]["max_revisit_s"].items()}
    assert set(flown) == set(route)
    errs = {s: 100 * (flown[s] / planned[s] - 1) for s in flown}
    print(
        "ArduCopter flown vs planned revisits (s, %):",
        {s: (round(flown[s], 2), round(planned[s], 2), round(errs[s], 2)) for s in flown},
    )
    for site, got in sorted(flown.items()):
        want = planned[site]
        assert abs(got - want) <= 0.02 * want, f"site {site}: flew {got:.1f} s, plan {want:.1f} s"
    # the watch: one visit per waypoint, at the report minus the 10 s hold (the arrival), and the same revisits
    visits = [e for e in tel.events if e["event"] == "visit"]
    assert [e["site"] for e in visits] == [seq_site[w] for w in wps], visits
    at = dict(tel.reached)
    for e in visits:
        assert e["boot_s"] == pytest.approx(at[e["seq"]] - 10.0, abs=0.01), e
    watched: dict[int, float] = {}
    for e in visits:
        if e["gap_s"] is not None:
            watched[e["site"]] = max(watched.get(e["site"], 0.0), e["gap_s"])
    print("watch revisits (s):", {k: round(x, 2) for k, x in watched.items()})
    for site, got in watched.items():
        assert abs(got - planned[site]) <= 0.02 * planned[site], f"watch: site {site} {got:.1f} s, plan {planned[site]:.1f} s"
    # one CAMERA_FEEDBACK per visit, img_idx 1, 2, 3 …, each at its site
    print("photos:", tel.photos)
    assert [p[0] for p in tel.photos] == list(range(1, len(wps) + 1)), tel.photos
    for (_, lat, lon), w in zip(tel.photos, wps):
        n = scen.node(seq_site[w])
        assert distance_m(lat, lon, n.lat, n.lon) < 2.0, (
            f"photo of site {n.id} taken {distance_m(lat, lon, n.lat, n.lon):.1f} m away"
        )


@pytest.mark.xdist_group("px4")
def test_px4_one_cycle_with_dwell_and_photo_meets_the_model(px4, tmp_path):
    from uavplan.link.flying import report_waypoints
    from uavplan.missions.formats import load_export
    from uavplan.model.evaluate import RouteProblem
    from uavplan.model.scenario import load_scenario
    from sitl_tests.test_px4 import _fly_px4

    scen_path, plan_json = _planned(tmp_path, "px4")
    scen = load_scenario(scen_path)
    d = tmp_path / "fly"
    uavplan("export", str(plan_json), "--firmware", "px4", "--swap", "sortie", "-o", str(d), "-q", check=True)
    plan = plan_figures(plan_json)
    route = plan["uavs"][0]["route"]
    mission = load_export(d, "px4")[0]
    wire = mission.wire_items()
    wps = [it.seq for it in wire if it.command == m.MAV_CMD_NAV_WAYPOINT]
    assert len(wps) == len(route)
    to_wp = report_waypoints(wire, "px4")
    problem = RouteProblem.from_scenario(scen)
    dt = problem.timing.step_times(problem.path_from_route(route)[None, :])[0]
    arrive = np.cumsum(dt)[:-1]  # the model's arrival at each site of the cycle
    model_span = float(arrive[-1] - arrive[0])

    def fly() -> tuple[float, np.ndarray]:
        v = px4()
        up = uavplan("upload", str(d), "--connect", v.url, "--timeout", "30")
        assert up.returncode == 0, up.stdout + up.stderr
        tel = _fly_px4(v, wall_limit_s=300, stall_s=120)
        v.stop(remove=False)  # one PX4 at a time: a rerun starts a fresh one
        at: dict[int, float] = {}
        for seq, t in tel.reached:
            w = to_wp.get(seq)
            if w is not None and w not in at:
                at[w] = t - float(wire[w].param1)  # reported at the end of the hold: the visit is the arrival
        assert all(w in at for w in wps), f"not every site was reported: {tel.reached}"
        flown = np.array([at[w] for w in wps])
        span = float(flown[-1] - flown[0])
        err = 100 * (span / model_span - 1)
        legs = np.diff(flown) - np.diff(arrive)
        print(
            f"PX4 one cycle: first to last site flew {span:.1f} s, model {model_span:.1f} s ({err:+.2f} %); "
            f"leg errors {np.round(legs, 2)}"
        )
        return span, flown

    span, _ = fly()
    if not (math.isfinite(span) and abs(span - model_span) <= 0.02 * model_span):
        # SIH runs on the host's clock: a loaded host shows as a slow leg (CI run 27: +2.9 % with the unit tests beside
        # it, +0.63 % on a quiet host). Said, and flown once more, as test_px4 does.
        print(f"PX4 missed the 2 % bar ({span:.1f} s against {model_span:.1f} s): flying it once more")
        span, _ = fly()
    assert math.isfinite(span) and abs(span - model_span) <= 0.02 * model_span
