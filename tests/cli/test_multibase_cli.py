"""The CLI with several bases and a mixed fleet (issue 27): plan, export in each UAV's own firmware, the fleet
search, replan and the refusals, on missions/two-bases.toml."""

from __future__ import annotations

import json

from tests.cli.test_end_to_end import cli
from tests.helpers import MISSIONS


def small_copy(src, dst):
    """missions/two-bases.toml with a small ACIGA population (fast tests)."""
    text = src.read_text()
    assert "pop_size = 200\ngenerations = 40\n" in text
    dst.write_text(text.replace("pop_size = 200\ngenerations = 40\n", "pop_size = 60\ngenerations = 15\nworkers = 1\n"))
    return dst


def test_plan_writes_each_uav_in_its_own_firmware_and_export_can_override_it(capsys, tmp_path):
    scen = small_copy(MISSIONS / "two-bases.toml", tmp_path / "two.toml")
    code, out, err = cli(capsys, "plan", scen, "-o", tmp_path / "out", "-q")
    assert code == 0, err
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert "uav1-ardupilot.waypoints" in names and "uav3-px4.plan" in names
    assert "uav3-ardupilot.waypoints" not in names and "uav1-px4.plan" not in names
    man = json.loads((tmp_path / "out" / "missions-px4.json").read_text())
    assert [(u["id"], u["base"], u["sysid"]) for u in man["uavs"]] == [(3, "dock", 3)]
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert {u["id"]: u["aircraft"]["base"] for u in plan["uavs"]} == {1: "field", 2: "field", 3: "dock"}
    # --firmware names one for all: every UAV in it, from its own base
    code, out, err = cli(capsys, "export", tmp_path / "out" / "plan.json", "--firmware", "px4", "-o", tmp_path / "px4")
    assert code == 0, err
    man = json.loads((tmp_path / "px4" / "missions-px4.json").read_text())
    assert [u["id"] for u in man["uavs"]] == [1, 2, 3] and "fleet_firmwares" not in man
    from uavplan.model.geo import distance_m

    home = json.loads((tmp_path / "px4" / "uav3-px4.plan").read_text())["mission"]["plannedHomePosition"]
    assert distance_m(home[0], home[1], -35.336235, 149.16523) < 6.0  # its pad on the dock's ring of max_uavs = 2
    assert home[2] == 578.0


def test_the_smallest_fleet_and_a_replan_across_bases(capsys, tmp_path):
    scen = small_copy(MISSIONS / "two-bases.toml", tmp_path / "two.toml")
    code, out, err = cli(capsys, "plan", scen, "-o", tmp_path / "auto", "--uavs", "auto", "--no-export", "--json")
    assert code == 0, err
    plan = json.loads((tmp_path / "auto" / "plan.json").read_text())
    tried = plan["allocator"]["fleet_search"]["tried"]
    assert tried[-1]["feasible"] and all("bases" in t for t in tried)
    assert sum(plan["allocator"]["bases"].values()) == len(plan["uavs"])
    assert plan["allocator"]["bases"]["field"] <= 2 and plan["allocator"]["bases"]["dock"] <= 2  # max_uavs
    dock = [u["id"] for u in plan["uavs"] if u["aircraft"]["base"] == "dock"]
    assert dock, "the dock's sites are 3 km from the field: a UAV flies from the dock"
    code, out, err = cli(
        capsys, "replan", tmp_path / "auto" / "plan.json", "--lost", dock[0], "--steps", 12, "-o", tmp_path / "re", "--no-export"
    )
    assert code in (0, 1), err  # the field's UAVs may not meet the dock's periods: said, not a crash
    new = json.loads((tmp_path / "re" / "plan.json").read_text())
    assert all(
        str(n) in new["allocator"]["replan"]["lost_nodes_to"]
        for n in next(u for u in plan["uavs"] if u["id"] == dock[0])["nodes"]
    )


def test_bad_rosters_are_refused_with_the_table_named_and_nothing_written(capsys, tmp_path):
    text = (MISSIONS / "two-bases.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('base = "dock"', 'base = "harbour"', 1))
    code, out, err = cli(capsys, "plan", bad, "-o", tmp_path / "out")
    assert code == 2 and "[[uavs]] #3 (UAV 3): base 'harbour' is not a base of the scenario" in err
    assert not (tmp_path / "out").exists()
    code, out, err = cli(capsys, "evaluate", MISSIONS / "two-bases.toml", "--route", "5,6,7")
    assert code == 2 and "name one with --uav N" in err
    code, out, err = cli(capsys, "evaluate", MISSIONS / "two-bases.toml", "--route", "5,6,7", "--uav", "3")
    assert code == 0 and "feasible     yes" in out
