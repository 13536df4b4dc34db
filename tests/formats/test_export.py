"""Export folders (uavplan/missions/formats/__init__.py): both firmwares side by side, manifests, all-or-nothing
writes, loading an export back."""

from __future__ import annotations

import math
import shutil

import pytest

from uavplan.errors import MissionError
from uavplan.missions.formats import export_plan, manifest_name, parse_firmwares, parse_formats, read_manifest
from uavplan.missions.formats.qgc_plan import read_plan
from uavplan.missions.formats.waypoints import read_waypoints
from uavplan.missions.items import same_items

from tests.helpers import export_paper15


def test_export_both_firmwares_into_one_folder(tiny_plan_and_scenario, tmp_path):
    """Both firmwares export into one folder: per-firmware files and manifests, shared maps."""
    plan, scen = tiny_plan_and_scenario
    export_plan(plan, scen, tmp_path, "px4", swap="continuous", cycles=2)
    export_plan(plan, scen, tmp_path, "ardupilot", swap="continuous", cycles=2)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(
        [
            "fleet.geojson",
            "fleet.kml",
            "missions-ardupilot.json",
            "missions-px4.json",
            "uav1-ardupilot.plan",
            "uav1-ardupilot.waypoints",
            "uav1-px4.plan",
            "uav1-px4.waypoints",
        ]
    )
    px4, ap = read_manifest(tmp_path, "px4"), read_manifest(tmp_path, "ardupilot")
    assert px4["uavs"][0]["params"] == {} and px4["uavs"][0]["files"]["plan"] == "uav1-px4.plan"
    assert ap["uavs"][0]["params"] == {"MIS_OPTIONS": 4, "DISARM_DELAY": 0}
    assert (ap["firmware"], ap["swap"], ap["scenario"]) == ("ardupilot", "continuous", "tiny")
    for man in (px4, ap):
        u = man["uavs"][0]
        m = read_plan(tmp_path / u["files"]["plan"])
        assert u["items"] == len(m.wire_items())
        assert same_items(read_waypoints(tmp_path / u["files"]["waypoints"], firmware=man["firmware"]).items, m.items)
    assert any("MIS_OPTIONS=4" in n for n in ap["uavs"][0]["notes"])


def test_export_sortie_manifest_has_no_params(tiny_plan_and_scenario, tmp_path):
    """A sortie export needs no vehicle parameters; formats can be chosen; 'both' gives two manifests."""
    plan, scen = tiny_plan_and_scenario
    paths = export_plan(plan, scen, tmp_path, "both", formats="plan")
    assert sorted(p.name for p in paths) == sorted(
        ["uav1-px4.plan", "uav1-ardupilot.plan", "missions-px4.json", "missions-ardupilot.json"]
    )
    for fw in ("px4", "ardupilot"):
        u = read_manifest(tmp_path, fw)["uavs"][0]
        assert u["params"] == {} and list(u["files"]) == ["plan"]


def test_failed_export_writes_nothing(tiny_plan_and_scenario, tmp_path):
    """An export that fails (here: the second firmware's mission is too long) leaves the folder untouched."""
    plan, scen = tiny_plan_and_scenario
    out = tmp_path / "out"
    with pytest.raises(MissionError, match="more than the 500"):
        # 84 cycles fit ArduPilot (650) but not PX4 (500): px4 is built second, nothing may be written
        export_plan(plan, scen, out, ["ardupilot", "px4"], swap="continuous", cycles=84)
    assert not out.exists() or not any(out.iterdir())


def test_manifest_is_written_after_its_files(tiny_plan_and_scenario, tmp_path):
    """The returned paths list every mission file before the manifest that names it."""
    plan, scen = tiny_plan_and_scenario
    paths = [p.name for p in export_plan(plan, scen, tmp_path, "px4")]
    assert paths.index(manifest_name("px4")) == len(paths) - 1


def test_parse_firmwares_and_formats():
    """--firmware and --format parsing: both, comma lists, duplicates, unknown names."""
    assert parse_firmwares("both") == ("px4", "ardupilot")
    assert parse_firmwares("ardupilot,px4,px4") == ("ardupilot", "px4")
    assert parse_formats("plan, .kml") == ("plan", "kml")
    with pytest.raises(MissionError, match="firmware must be"):
        parse_firmwares("betaflight")
    with pytest.raises(MissionError, match="format must be one of"):
        parse_formats("kmz")


def test_read_manifest_errors(tmp_path):
    """A missing or foreign manifest is a MissionError."""
    with pytest.raises(MissionError, match="no such file"):
        read_manifest(tmp_path, "px4")
    (tmp_path / "missions-px4.json").write_text("{}")
    with pytest.raises(MissionError, match="not a uavplan missions manifest"):
        read_manifest(tmp_path, "px4")


def test_load_export_is_the_library_loader_and_old_name_still_works(tmp_path):
    """uavplan.missions.formats.load_export loads a folder (cmd_upload.load_missions is the same) and refuses ambiguity."""
    from uavplan.cli.cmd_upload import load_missions
    from uavplan.errors import MissionError
    from uavplan.missions.formats import load_export

    out = export_paper15(tmp_path, "both", uavs=2)
    a, b = load_export(out, "ardupilot"), load_missions(str(out), "ardupilot")
    assert [m.uav_id for m in a] == [1, 2] and a == b
    assert all(dict(m.params) == {} for m in a)
    with pytest.raises(MissionError, match="choose one with firmware$"):
        load_export(out)
    lone = tmp_path / "x.waypoints"
    shutil.copy(out / "uav1-px4.waypoints", lone)
    with pytest.raises(MissionError, match="give firmware px4"):
        load_export(lone)
    assert load_export(out / "uav2-px4.waypoints")[0].uav_id == 2
    assert not math.isnan(load_export(out / "uav1-px4.plan")[0].home[0])
