"""QGroundControl .plan files (uavplan/missions/formats/qgc_plan.py): round trips, structure, and what the reader refuses."""

from __future__ import annotations

import json

import pytest
from pymavlink import mavutil

from uavplan.errors import MissionError
from uavplan.missions.formats.qgc_plan import dumps_plan, loads_plan, read_plan, write_plan
from uavplan.missions.items import build_mission, same_items

from tests.helpers import VARIANTS, with_jump

M = mavutil.mavlink


@pytest.mark.parametrize("firmware, kw", VARIANTS)
def test_plan_round_trip_is_identical(tiny_plan_and_scenario, tmp_path, firmware, kw):
    """Our .plan reader reads our .plan back to the identical mission (items, home, params, UAV id)."""
    plan, scen = tiny_plan_and_scenario
    m = build_mission(plan, scen, 1, firmware, **kw)
    path = write_plan(tmp_path / f"uav1-{firmware}.plan", m)
    back = read_plan(path)
    assert same_items(back.items, m.items)
    assert (back.firmware, back.home, back.params, back.uav_id) == (m.firmware, m.home, m.params, m.uav_id)
    assert same_items(back.wire_items(), m.wire_items())


def test_plan_file_structure(tiny_plan_and_scenario):
    """The .plan has QGC's structure: versions, firmwareType, vehicleType, home, 7-param SimpleItems, no home item."""
    plan, scen = tiny_plan_and_scenario
    for fw, ftype in (("px4", 12), ("ardupilot", 3)):
        m = build_mission(plan, scen, 1, fw)
        d = json.loads(dumps_plan(m))
        assert (d["fileType"], d["version"], d["groundStation"]) == ("Plan", 1, "uavplan")
        assert d["geoFence"] == {"circles": [], "polygons": [], "version": 2}
        assert d["rallyPoints"] == {"points": [], "version": 2}
        mi = d["mission"]
        assert (mi["version"], mi["firmwareType"], mi["vehicleType"]) == (2, ftype, 2)
        assert mi["plannedHomePosition"] == [scen.base.lat, scen.base.lon, scen.base.alt_amsl_m]
        assert mi["cruiseSpeed"] == 10.0 and mi["hoverSpeed"] == 10.0
        assert len(mi["items"]) == len(m.items)  # home is never an item
        for k, it in enumerate(mi["items"]):
            assert it["type"] == "SimpleItem" and it["doJumpId"] == k + 1 and len(it["params"]) == 7
            assert it["autoContinue"] is True
            if it["command"] in (M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LAND):
                assert it["AltitudeMode"] == 1 and it["AMSLAltAboveTerrain"] is None
                assert it["Altitude"] == it["params"][6]
        yaw = mi["items"][1]["params"][3]
        assert (yaw is None) if fw == "px4" else (yaw == 0.0)  # NaN is written as null
    assert json.loads(dumps_plan(m, cruise_speed_mps=12.0, hover_speed_mps=4.0))["mission"]["cruiseSpeed"] == 12.0


@pytest.mark.parametrize(
    "mutate, msg",
    [
        (lambda d: d.update(fileType="Mission"), "not a QGroundControl plan"),
        (lambda d: d.update(version=2), "plan version 2"),
        (lambda d: d["mission"].update(version=1), "mission version 1"),
        (lambda d: d["mission"].update(firmwareType=0), "firmwareType 0"),
        (lambda d: d["mission"]["items"][0].update(type="ComplexItem"), "only SimpleItem"),
        (lambda d: d["mission"]["items"][0].update(params=[0, 0]), "7 values"),
        (lambda d: d["mission"]["items"][1].pop("frame"), "missing 'frame'"),
    ],
)
def test_plan_reader_errors(tiny_plan_and_scenario, mutate, msg):
    """A malformed .plan is a MissionError naming what is wrong."""
    plan, scen = tiny_plan_and_scenario
    d = json.loads(dumps_plan(build_mission(plan, scen, 1, "px4")))
    mutate(d)
    with pytest.raises(MissionError, match=msg):
        loads_plan(json.dumps(d))
    with pytest.raises(MissionError, match="not valid JSON"):
        loads_plan("{")


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
@pytest.mark.parametrize(
    "home",
    [[None, None, None], [None, 8.5, 400], [47.3, None, 400], [91.0, 8.5, 400], [47.3, -181.0, 400], [47.3, 8.5, 1e400]],
)
def test_plan_reader_refuses_a_home_that_is_no_place(tiny_plan_and_scenario, firmware, home):
    """plannedHomePosition needs a finite lat in -90..90 and lon in -180..180: else a MissionError naming the file."""
    plan, scen = tiny_plan_and_scenario
    d = json.loads(dumps_plan(build_mission(plan, scen, 1, firmware)))
    d["mission"]["plannedHomePosition"] = home
    with pytest.raises(MissionError, match=r"bad\.plan: plannedHomePosition"):
        loads_plan(json.dumps(d), source="bad.plan")


@pytest.mark.parametrize("param1", [None, 0, -3])
def test_plan_reader_do_jump_without_a_target_names_the_item(tiny_plan_and_scenario, param1):
    """A DO_JUMP whose param1 (target doJumpId) is null or < 1 is a MissionError naming the item, not a ValueError."""
    plan, scen = tiny_plan_and_scenario
    m = with_jump(build_mission(plan, scen, 1, "ardupilot"))
    d = json.loads(dumps_plan(m))
    k = next(i for i, it in enumerate(d["mission"]["items"]) if it["command"] == M.MAV_CMD_DO_JUMP)
    d["mission"]["items"][k]["params"][0] = param1
    with pytest.raises(MissionError, match=rf"x\.plan: mission item {k + 1}: DO_JUMP param1"):
        loads_plan(json.dumps(d), source="x.plan")
