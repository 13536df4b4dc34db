"""The fence and rally points on the live vehicles (issue 25).

ArduCopter 4.5.6: ``uavplan upload --enable-fence`` of the field-zones plan; a plain pymavlink download of the
fence and rally points equals what was sent, as the firmware keeps it (tests/data/autopilots/ardupilot-fence.json),
FENCE_ENABLE reads 1; then the plan is flown and no GLOBAL_POSITION_INT sample enters a keep-out zone as drawn.

PX4 1.16: with the fence on board and on, a mission that goes around the keep-out zone is verified and flown
to its end without entering it; uavplan refuses the straight mission (its leg crosses the zone) before writing
anything. PX4 itself does not refuse that mission (its check looks at waypoints only, recorded by
tools/record_fence.py): uploaded by plain pymavlink it is accepted and armed, and PX4 only stops when the
vehicle reaches the fence in flight (its geofence failsafe, hold), having entered the zone by some metres.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from sitl_tests import harness
from sitl_tests.checks import Telemetry, command, m
from sitl_tests.conftest import ROOT, uavplan
from uavplan.errors import AirspaceError
from uavplan.link import Timeouts, connect, upload_and_verify
from uavplan.link.storage import stored_item
from uavplan.missions.fence import fence_items, rally_items
from uavplan.missions.items import Mission, MissionItem
from uavplan.model.geo import LocalPlane
from uavplan.model.scenario import load_scenario

pytestmark = [pytest.mark.sitl]

SCENARIO = ROOT / "missions" / "field-zones.toml"
T = Timeouts(heartbeat_s=30.0, no_space_wait_s=30.0)


class _Track(Telemetry):
    """Telemetry that keeps every GLOBAL_POSITION_INT as (time_boot_s, lat, lon) and the custom mode of each HEARTBEAT."""

    def __init__(self, gcs) -> None:
        super().__init__(gcs)
        self.track: list[tuple[float, float, float]] = []
        self.modes: list[int] = []

    def on(self, msg) -> None:
        super().on(msg)
        if msg.get_type() == "GLOBAL_POSITION_INT":
            self.track.append((msg.time_boot_ms / 1000.0, msg.lat / 1e7, msg.lon / 1e7))
        elif msg.get_type() == "HEARTBEAT" and msg.autopilot != m.MAV_AUTOPILOT_INVALID:
            self.modes.append(msg.custom_mode)


def _keep_out(scen):
    """The keep-out zones as drawn, as shapely shapes on the plane of the base (east, north metres)."""
    from shapely.geometry import Point, Polygon

    plane = LocalPlane(scen.base.lat, scen.base.lon)
    out = []
    for z in scen.airspace.keep_out:
        if z.circle is not None:
            x, y = plane.to_local(z.circle[0], z.circle[1])
            out.append((z.name, Point(float(x), float(y)).buffer(z.circle[2], quad_segs=64)))
        else:
            out.append((z.name, Polygon([tuple(float(v) for v in plane.to_local(a, b)) for a, b in z.polygon])))
    return plane, out


def _entries(scen, track) -> dict[str, float]:
    """For each keep-out zone a sample entered, the deepest such sample (m inside it)."""
    from shapely.geometry import Point

    plane, zones = _keep_out(scen)
    deepest: dict[str, float] = {}
    for _, lat, lon in track:
        x, y = plane.to_local(lat, lon)
        p = Point(float(x), float(y))
        for name, shape in zones:
            if shape.contains(p):
                deepest[name] = max(deepest.get(name, 0.0), shape.exterior.distance(p))
    return deepest


def _closest(scen, track) -> dict[str, float]:
    """For each keep-out zone, how near the track came to it (m; 0 when a sample entered it)."""
    from shapely.geometry import Point

    plane, zones = _keep_out(scen)
    pts = [Point(*(float(v) for v in plane.to_local(lat, lon))) for _, lat, lon in track]
    return {name: round(min(shape.distance(p) for p in pts), 1) for name, shape in zones}


def _held(g, mission_type: int) -> list[dict]:
    return g.download(mission_type)


def _same(sent: list[MissionItem], got: list[dict], fw: str) -> list[str]:
    """Differences between what was sent (as the firmware keeps it) and a plain download."""
    if len(sent) != len(got):
        return [f"count: sent {len(sent)}, vehicle {len(got)}"]
    bad = []
    for s, g in zip(sent, got):
        k = stored_item(s, fw)
        want = (k.command, k.frame, k.param1, k.param2, k.param3, k.param4, k.x_int, k.y_int, k.autocontinue)
        have = (g["command"], g["frame"], g["param1"], g["param2"], g["param3"], g["param4"], g["x"], g["y"], g["autocontinue"])
        if want != have or abs(k.z_m - g["z"]) > 0.01:
            bad.append(f"seq {s.seq}: kept {want} z {k.z_m} != vehicle {have} z {g['z']}")
    return bad


def test_ardupilot_holds_the_field_fence_and_flies_the_plan_outside_its_zones(ardupilot, tmp_path):
    """`uavplan upload --enable-fence` of the field-zones plan (FENCE_TYPE 4: the zones only, without the default
    150 m circle around home the sites lie beyond): exit 0, "fence on"; the vehicle holds the 10 fence items and the
    rally point as sent (plain download), FENCE_ENABLE 1; the mission flies to its end and no position sample enters
    the substation or the mast as drawn, with no fence breach."""
    scen = load_scenario(SCENARIO)
    out = tmp_path / "zones"
    uavplan("plan", str(SCENARIO), "-o", str(out), "-q", check=True)
    uavplan("export", str(out / "plan.json"), "--firmware", "ardupilot", "-o", str(out / "ap"), "-q", check=True)
    v = ardupilot(sysid=1)
    p = uavplan(
        "upload", str(out / "ap"), "--connect", v.url, "--timeout", "30", "--enable-fence", "--set-params", "FENCE_TYPE=4"
    )
    assert p.returncode == 0, p.stdout + p.stderr
    assert "fence 10 item(s), 1 rally point(s) read back intact; fence on (FENCE_ENABLE 1, FENCE_TYPE 4" in p.stdout
    with harness.Gcs(v.url, 1) as g:
        assert _same(fence_items(scen.airspace), _held(g, m.MAV_MISSION_TYPE_FENCE), "ardupilot") == []
        assert _same(rally_items(scen.airspace), _held(g, m.MAV_MISSION_TYPE_RALLY), "ardupilot") == []
        assert g.param("FENCE_ENABLE") == 1 and g.param("FENCE_TYPE") == 4
        n = len(g.download())
        tel = _Track(g)
        tel.request_streams(10)
        tel.arm(lambda: g.c.set_mode("GUIDED"), 60, "ArduCopter")
        g.c.set_mode("AUTO")
        tel.pump(0.5)
        assert command(g, m.MAV_CMD_MISSION_START, 0, 0) == m.MAV_RESULT_ACCEPTED
        tel.follow(300)
    reached = [s for s, _ in tel.reached]
    assert n - 2 in reached, f"the mission did not reach its last waypoint (seq {n - 2}): {reached}"
    assert not tel.armed, "the vehicle did not land and disarm at the end"
    assert len(tel.track) > 100
    assert _entries(scen, tel.track) == {}
    assert not [s for s in tel.statustext if "ence" in s and "reach" in s.lower()], tel.statustext
    print(
        f"ArduCopter field-zones: {len(tel.track)} samples, none inside a keep-out zone (closest {_closest(scen, tel.track)} m)"
    )


def _px4_mission(scen, pts) -> Mission:
    """A PX4 mission: take-off at the base, waypoints at (east, north) metres at 30 m, landing at the base."""
    plane = LocalPlane(scen.base.lat, scen.base.lon)

    def it(cmd, e, n, z=30.0):
        lat, lon = plane.to_geo(e, n)
        return MissionItem(seq=0, command=cmd, frame=3, param4=math.nan, x_lat=float(lat), y_lon=float(lon), z_m=z)

    items = [it(m.MAV_CMD_NAV_TAKEOFF, 0, 0)] + [it(m.MAV_CMD_NAV_WAYPOINT, e, n) for e, n in pts]
    items.append(it(m.MAV_CMD_NAV_LAND, 0, 0, 0.0))
    home = (scen.base.lat, scen.base.lon, scen.base.alt_amsl_m)
    return Mission(uav_id=1, firmware="px4", home=home, items=tuple(replace(x, seq=i) for i, x in enumerate(items)))


def _as_dicts(mission: Mission) -> list[dict]:
    return [
        dict(
            seq=it.seq,
            frame=it.frame,
            command=it.command,
            current=0,
            autocontinue=1,
            param1=it.param1,
            param2=it.param2,
            param3=it.param3,
            param4=it.param4,
            x=it.x_int,
            y=it.y_int,
            z=it.z_m,
        )
        for it in mission.wire_items()
    ]


def _fly_px4(g, tel: _Track, until, wall_s: float) -> None:
    """Mission mode, arm (PX4 then takes off), pump telemetry until ``until()`` or ``wall_s`` seconds."""
    import time

    tel.arm(lambda: command(g, m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4), 90, "PX4")
    end = time.monotonic() + wall_s
    while time.monotonic() < end and not until():
        tel.pump(1.0)


@pytest.mark.xdist_group("px4")
def test_px4_flies_around_the_zone_with_the_fence_on_and_uavplan_refuses_the_straight_mission(px4):
    """PX4 1.16, the field-zones fence uploaded and on (GF_ACTION 2, hold): uavplan refuses the straight mission (its
    leg crosses the substation) with nothing written; the mission around the zone is verified, accepted by PX4's
    check, armed and flown to its end (it lands and disarms) with no sample inside a keep-out zone.

    Then what PX4 does with the straight mission when uavplan is not asked (plain pymavlink upload): accepted,
    armed and flown, until the vehicle meets the fence inside the zone: its geofence failsafe stops the mission
    short of the far waypoint (the depth it reached is printed)."""
    import sys

    sys.path.insert(0, str(ROOT / "tools"))
    from record_fence import around_and_through

    scen = load_scenario(SCENARIO)
    pts = around_and_through(scen, LocalPlane(scen.base.lat, scen.base.lon))
    around, straight = _px4_mission(scen, pts["around"]), _px4_mission(scen, pts["crossing"])
    v = px4()
    with connect(v.url) as link:
        with pytest.raises(AirspaceError, match="nothing written.*crosses keep-out zone 'substation'"):
            upload_and_verify(link, straight, timeouts=T, airspace=scen.airspace, enable_fence=True)
        rep = upload_and_verify(link, around, timeouts=T, airspace=scen.airspace, enable_fence=True)
    assert rep.verified and rep.fence_items == 10 and rep.rally_points == 1
    assert rep.fence_on is True and "GF_ACTION 2" in rep.fence_text, rep.fence_text
    with harness.Gcs(v.url, v.sysid) as g:
        assert len(g.download(m.MAV_MISSION_TYPE_FENCE)) == 10
        tel = _Track(g)
        tel.request_streams(10)
        n = len(around.items)
        _fly_px4(g, tel, lambda: bool(tel.reached) and tel.reached[-1][0] >= n - 2 and not tel.armed, 600)
        reached = [s for s, _ in tel.reached]
        assert n - 2 in reached and not tel.armed, f"the mission around the zone was not flown to its end: {reached}"
        assert _entries(scen, tel.track) == {}, "the mission around the zone entered a keep-out zone"
        assert not [s for s in tel.statustext if "eofence" in s], tel.statustext
        print(f"PX4 around: {len(tel.track)} samples, none inside a keep-out zone (closest {_closest(scen, tel.track)} m)")

        # PX4 on its own: the straight mission is not refused.
        assert g.upload(_as_dicts(straight)) == m.MAV_MISSION_ACCEPTED
        g.c.mav.mission_set_current_send(*g.target, 0)  # from its first item (the last mission ended at its last)
        t2 = _Track(g)
        t2.request_streams(10)
        t2.pump(2.0)
        assert not [s for s in t2.statustext if "eofence" in s or "rejected" in s], t2.statustext
        _fly_px4(g, t2, lambda: any("eofence" in s for s in t2.statustext) and len(t2.track) > 20, 150)
        t2.pump(5.0)  # the failsafe's hold
        reached2 = [s for s, _ in t2.reached]
        depth = _entries(scen, t2.track)
        print(
            f"PX4 straight (plain upload): armed and flown; said {sorted(set(t2.statustext))}; reached {reached2}; deepest "
            f"inside a keep-out zone {depth}"
        )
        assert any("eofence" in s for s in t2.statustext), "PX4 said nothing of its geofence on the straight mission"
        assert 2 not in reached2, "PX4 flew the straight mission through the zone to its far waypoint"
