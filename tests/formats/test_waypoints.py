"""Mission Planner .waypoints files (uavplan/missions/formats/waypoints.py): round trips through our reader and
pymavlink's mavwp, the layout, reader robustness, DO_JUMP targets in both file formats."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink import mavutil, mavwp

from uavplan.errors import MissionError
from uavplan.missions.formats import export_plan
from uavplan.missions.formats.qgc_plan import dumps_plan, loads_plan, read_plan
from uavplan.missions.formats.waypoints import dumps_waypoints, loads_waypoints, read_waypoints, write_waypoints
from uavplan.missions.items import Mission, MissionItem, build_mission, build_missions, same_items
from uavplan.planning.plan import build_plan

from tests.helpers import VARIANTS, with_jump


M = mavutil.mavlink
TOL_DEG = 1e-7


# --------------------------------------------------------------------------- our readers


@pytest.mark.parametrize("firmware, kw", VARIANTS)
def test_waypoints_round_trip_is_identical(tiny_plan_and_scenario, tmp_path, firmware, kw):
    """Our .waypoints reader reads our .waypoints back to the identical items and home."""
    plan, scen = tiny_plan_and_scenario
    m = build_mission(plan, scen, 1, firmware, **kw)
    path = write_waypoints(tmp_path / "m.waypoints", m)
    back = read_waypoints(path, firmware=firmware, uav_id=1)
    assert same_items(back.items, m.items)
    assert back.home == m.home


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_do_jump_targets_survive_both_formats(tiny_plan_and_scenario, firmware):
    """A DO_JUMP keeps its target: doJumpId in .plan (QGC), line index in .waypoints, wire seq inside."""
    plan, scen = tiny_plan_and_scenario
    m = with_jump(build_mission(plan, scen, 1, firmware))
    jump_idx = next(i for i, it in enumerate(m.items) if it.command == M.MAV_CMD_DO_JUMP)
    first_wp = next(i for i, it in enumerate(m.items) if it.command == M.MAV_CMD_NAV_WAYPOINT)
    d = json.loads(dumps_plan(m))
    qgc_jump = d["mission"]["items"][jump_idx]
    target = next(x for x in d["mission"]["items"] if x["doJumpId"] == qgc_jump["params"][0])
    assert d["mission"]["items"].index(target) == first_wp  # QGC: param1 is the target's doJumpId
    assert same_items(loads_plan(dumps_plan(m)).items, m.items)
    text = dumps_waypoints(m)
    rows = [ln.split("\t") for ln in text.splitlines()[1:]]
    assert int(float(rows[jump_idx + 1][4])) == first_wp + 1  # the target's line in the file
    assert same_items(loads_waypoints(text, firmware=firmware).items, m.items)


def test_jump_outside_the_mission_is_refused(tiny_plan_and_scenario):
    """A DO_JUMP whose target is not an item of the mission cannot be written as a .plan."""
    plan, scen = tiny_plan_and_scenario
    m = build_mission(plan, scen, 1, "px4")
    bad = replace(m, items=m.items + (MissionItem(seq=len(m.items), command=M.MAV_CMD_DO_JUMP, frame=2, param1=99.0),))
    with pytest.raises(MissionError, match="DO_JUMP to seq 99"):
        dumps_plan(bad)


def test_waypoints_file_layout(tiny_plan_and_scenario):
    """.waypoints: header, home on line 0 (frame 0, AMSL), 12 tab-separated fields, >= 8 decimals, LF only."""
    plan, scen = tiny_plan_and_scenario
    for fw in ("px4", "ardupilot"):
        m = build_mission(plan, scen, 1, fw)
        text = dumps_waypoints(m)
        assert "\r" not in text and text.endswith("\n")
        lines = text.splitlines()
        assert lines[0] == "QGC WPL 110"
        assert len(lines) == len(m.items) + 2
        for k, ln in enumerate(lines[1:]):
            f = ln.split("\t")
            assert len(f) == 12 and int(f[0]) == k
            assert len(f[8].split(".")[1]) >= 8 and len(f[9].split(".")[1]) >= 8
        home = lines[1].split("\t")
        assert (home[2], home[3], float(home[8]), float(home[9]), float(home[10])) == (
            "0",
            "16",
            scen.base.lat,
            scen.base.lon,
            584.0,
        )


def test_waypoints_reader_accepts_crlf_comments_and_spaces(tiny_plan_and_scenario):
    """The .waypoints reader takes CRLF, # comments, blank lines and any whitespace, to the same mission."""
    plan, scen = tiny_plan_and_scenario
    m = build_mission(plan, scen, 1, "ardupilot")
    text = dumps_waypoints(m)
    lines = text.splitlines()
    messy = "\r\n".join([lines[0], "# made by hand", ""] + ["   ".join(ln.split("\t")) for ln in lines[1:]]) + "\r\n"
    back = loads_waypoints(messy, firmware="ardupilot")
    assert same_items(back.items, m.items) and back.home == m.home


@pytest.mark.parametrize(
    "text, msg",
    [
        ("", "empty file"),
        ("QGC WPL 100\n", "expected the header"),
        ("QGC WPL 110\n", "no home line"),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\n", "line 2: expected 12 fields, got 11"),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tx\t2\t3\t1\n", "line 2: LAT must be a number"),
        ("QGC WPL 110\n0\t1\t0\t16.5\t0\t0\t0\t0\t1\t2\t3\t1\n", "COMMAND must be an integer"),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t95\t2\t3\t1\n", "latitude out of range"),
    ],
)
def test_waypoints_reader_errors_name_the_line(text, msg):
    """Malformed .waypoints text is a MissionError naming the line and the field."""
    with pytest.raises(MissionError, match=msg):
        loads_waypoints(text)


# --------------------------------------------------------------------------- pymavlink's mavwp


def assert_mavwp_matches(path: Path, m: Mission) -> None:
    """pymavlink's loader reads ``path`` to m's home + items: same commands, frames, coordinates."""
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(path))
    assert n == len(m.items) + 1
    want = [(M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, *m.home)] + [
        (it.command, it.frame, it.x_lat, it.y_lon, it.z_m) for it in m.items
    ]
    for k in range(n):
        w = loader.wp(k)
        cmd, frame, lat, lon, alt = want[k]
        assert (w.seq, w.command, w.frame) == (k, cmd, frame)
        assert abs(w.x - lat) <= TOL_DEG and abs(w.y - lon) <= TOL_DEG
        assert abs(w.z - alt) <= 1e-6
        if k:
            it = m.items[k - 1]
            for got, exp in zip((w.param1, w.param2, w.param3, w.param4), (it.param1, it.param2, it.param3, it.param4)):
                assert (math.isnan(got) and math.isnan(exp)) or got == exp


@pytest.mark.parametrize("firmware, kw", VARIANTS)
def test_mavwp_reads_our_waypoints(tiny_plan_and_scenario, tmp_path, firmware, kw):
    """pymavlink's mavwp loader reads our .waypoints to the same commands, frames and coordinates (1e-7 deg)."""
    plan, scen = tiny_plan_and_scenario
    m = build_mission(plan, scen, 1, firmware, **kw)
    assert_mavwp_matches(write_waypoints(tmp_path / "m.waypoints", m), m)


def test_mavwp_ardupilot_file_is_the_wire_list(tiny_plan_and_scenario, tmp_path):
    """For ArduPilot the file's lines are exactly the wire items (home at seq 0) an upload sends."""
    plan, scen = tiny_plan_and_scenario
    m = build_mission(plan, scen, 1, "ardupilot", swap="continuous", cycles=2)
    loader = mavwp.MAVWPLoader()
    loader.load(str(write_waypoints(tmp_path / "m.waypoints", m)))
    wire = m.wire_items()
    assert [(loader.wp(i).command, loader.wp(i).frame) for i in range(loader.count())] == [(w.command, w.frame) for w in wire]


@st.composite
def scenarios_and_plans(draw):
    from uavplan.model.scenario import scenario_from_dict

    n = draw(st.integers(1, 4))
    coord = st.floats(-1500, 1500, allow_nan=False).filter(lambda v: abs(v) > 5)
    pts = draw(st.lists(st.tuples(coord, coord), min_size=n, max_size=n, unique=True))
    lat = draw(st.floats(-60, 60))
    lon = draw(st.floats(-179, 179))
    route = list(draw(st.permutations(list(range(1, n + 1)))))
    if n > 1 and draw(st.booleans()):
        route.append(route[0])
    scen = scenario_from_dict(
        {
            "name": "prop",
            "base": {"lat": lat, "lon": lon, "alt_amsl_m": draw(st.floats(0, 3000))},
            "fleet": {
                "uavs": 1,
                "speed_mps": draw(st.floats(1, 20)),
                "swap_s": 30.0,
                "steps": len(route) + 2,
                "altitude_m": draw(st.floats(5, 119)),
            },
            "nodes": [{"id": i + 1, "x_m": x, "y_m": y, "period_s": 5000.0} for i, (x, y) in enumerate(pts)],
        }
    )
    return build_plan(scen, [(tuple(range(1, n + 1)), tuple(route))], seed=0, algorithm="manual"), scen


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(scenarios_and_plans(), st.sampled_from(["px4", "ardupilot"]), st.sampled_from([1, 2]))
def test_property_export_round_trips_through_mavwp(tmp_path, pc, firmware, cycles):
    """Property: every exported .waypoints reads back through pymavlink's loader and our reader unchanged."""
    plan, scen = pc
    swap = "continuous" if cycles > 1 else "sortie"
    paths = export_plan(plan, scen, tmp_path, firmware, formats=("waypoints", "plan"), swap=swap, cycles=cycles)
    (m,) = build_missions(plan, scen, firmware, swap=swap, cycles=cycles)
    wpath = next(p for p in paths if p.suffix == ".waypoints")
    assert_mavwp_matches(wpath, m)
    assert same_items(read_waypoints(wpath, firmware=firmware).items, m.items)
    assert same_items(read_plan(next(p for p in paths if p.suffix == ".plan")).items, m.items)


# --------------------------------------------------------------------------- maps


# --------------------------------------------------------------------------- export folder


# --------------------------------------------------------------------------- CLI
