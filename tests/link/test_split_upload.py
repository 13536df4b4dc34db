"""One `upload` for a fleet of two firmwares (issue 27): a split export's manifests load as one fleet, each vehicle
gets its own firmware's mission, the roster's sysid says which vehicle is which UAV, and a vehicle whose autopilot is
not its mission's firmware refuses the whole upload with nothing written."""

from __future__ import annotations

import json
import shutil
import socket
from pathlib import Path

import pytest

from uavplan.cli import main
from uavplan.errors import MissionError
from uavplan.link.mock import MockAutopilot
from uavplan.missions.formats import export_manifests, load_export
from uavplan.missions.formats.vehicles import read_vehicles, recorded_sysids

# Two bases 3 km apart; UAV 1 (north, PX4) and UAV 2 (south, ArduPilot, sysid 7).
TWO_BASES = """\
name = "two-bases"
[[bases]]
id = "north"
lat = -35.3402
lon = 149.1650
alt_amsl_m = 580
max_uavs = 3
swap_s = 90
[[bases]]
id = "south"
lat = -35.3672
lon = 149.1650
alt_amsl_m = 584
swap_s = 60
[fleet]
steps = 8
timing = "copter"
[[uavs]]
id = 1
base = "north"
speed_mps = 12
firmware = "px4"
[[uavs]]
id = 2
base = "south"
speed_mps = 8
firmware = "ardupilot"
sysid = 7
[[nodes]]
id = 1
x_m = 300
y_m = 200
period_s = 600
[[nodes]]
id = 2
x_m = -400
y_m = 100
period_s = 600
[[nodes]]
id = 4
x_m = 200
y_m = -2800
period_s = 600
[[nodes]]
id = 5
x_m = -300
y_m = -3200
period_s = 600
"""

FAST = ["--timeout", "5"]


@pytest.fixture(scope="module")
def planned(tmp_path_factory) -> Path:
    """The two-base scenario planned and exported once (--firmware auto: UAV 1 in px4, UAV 2 in ardupilot)."""
    root = tmp_path_factory.mktemp("two-bases")
    (root / "two-bases.toml").write_text(TWO_BASES)
    assert main(["plan", str(root / "two-bases.toml"), "-o", str(root / "out"), "--quiet"]) == 0
    return root


@pytest.fixture
def split(planned, tmp_path, capsys) -> Path:
    """A fresh copy of the export (and its scenario, which the manifests name relative to the folder)."""
    shutil.copytree(planned, tmp_path, dirs_exist_ok=True)
    capsys.readouterr()
    return tmp_path / "out"


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _holds(mk: MockAutopilot, mission) -> bool:
    """Whether the mock holds ``mission`` (ArduPilot: after its home slot, which the vehicle sets)."""
    skip = 1 if mission.firmware == "ardupilot" else 0
    key = [(it.command, it.x_int, it.y_int, round(it.z_m, 2)) for it in mission.wire_items()[skip:]]
    return [(it.command, it.x_int, it.y_int, round(it.z_m, 2)) for it in mk.mission[skip:]] == key


def _nothing_written(mk: MockAutopilot) -> bool:
    return mk.transfers == 0 and mk.count("PARAM_SET") == 0 and mk.count("MISSION_COUNT") == 0


def test_split_export_loads_as_one_fleet_each_uav_in_its_own_firmware(split):
    ms = load_export(split)
    assert [(m.uav_id, m.firmware) for m in ms] == [(1, "px4"), (2, "ardupilot")]
    # each mission's home is its own base's pad: 3 km apart
    assert ms[0].home[0] == pytest.approx(-35.3402, abs=1e-4) and ms[1].home[:2] == (-35.3672, 149.165)
    assert [m.uav_id for m in load_export(split, "px4")] == [1]  # --firmware still picks one manifest
    assert [m.uav_id for m in load_export(split, "ardupilot")] == [2]
    assert [fw for fw, _, _ in export_manifests(split)] == ["px4", "ardupilot"]


@pytest.mark.parametrize("key, value", [("seed", 99), ("scenario_sha256", "0" * 64), ("cycles", 3)])
def test_manifests_that_are_not_one_export_are_refused(split, key, value):
    path = split / "missions-ardupilot.json"
    man = json.loads(path.read_text())
    man[key] = value
    path.write_text(json.dumps(man))
    with pytest.raises(MissionError, match=rf"are not one export: their '{key}' differs .*choose one with firmware$"):
        load_export(split)
    assert [m.uav_id for m in load_export(split, "px4")] == [1]


def test_different_fleet_firmwares_are_refused(split):
    """Each manifest is consistent by itself (it lists only the UAVs it says are its own) but they disagree."""
    path = split / "missions-px4.json"
    man = json.loads(path.read_text())
    man["fleet_firmwares"] = {"1": "px4", "2": "px4", "3": "ardupilot"}
    path.write_text(json.dumps(man))
    with pytest.raises(MissionError, match=r"are not one export: their 'fleet_firmwares' differs"):
        load_export(split)


def test_a_manifest_listing_another_firmwares_uav_is_refused(split):
    path = split / "missions-px4.json"
    man = json.loads(path.read_text())
    man["fleet_firmwares"]["1"] = "ardupilot"
    path.write_text(json.dumps(man))
    with pytest.raises(
        MissionError, match=r"missions-px4.json: key 'uavs\[0\].id': expected a UAV that fleet_firmwares gives px4"
    ):
        load_export(split, "px4")


def test_a_missing_uav_is_refused(split):
    (split / "missions-ardupilot.json").unlink()
    with pytest.raises(
        MissionError, match=r"UAV 2's mission is missing: .*gives it ardupilot .*missions-ardupilot.json is not in"
    ):
        load_export(split)
    assert [m.uav_id for m in load_export(split, "px4")] == [1]  # the px4 UAVs alone, when asked for


def test_a_split_and_an_unsplit_manifest_are_refused(split):
    path = split / "missions-ardupilot.json"
    man = json.loads(path.read_text())
    del man["fleet_firmwares"]
    path.write_text(json.dumps(man))
    with pytest.raises(MissionError, match=r"missions-px4.json is a split export .* but missions-ardupilot.json is not"):
        load_export(split)


def test_cli_bad_split_is_one_line_exit_2_nothing_sent(split, capsys):
    (split / "missions-ardupilot.json").unlink()
    with MockAutopilot(firmware="px4", sysid=1) as a:
        assert main(["upload", str(split), "--connect", a.url] + FAST) == 2
        assert _nothing_written(a)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "UAV 2's mission is missing" in err[0] and "--firmware" in err[0]


def test_one_upload_sends_each_vehicle_its_own_firmwares_mission(split, capsys):
    """A PX4 vehicle (sysid 1) and an ArduPilot one (sysid 7, the roster's) on their own links: one command, each
    holds its own mission, each firmware's vehicle record names its vehicle."""
    ms = {m.uav_id: m for m in load_export(split)}
    with MockAutopilot(firmware="px4", sysid=1) as a, MockAutopilot(firmware="ardupilot", sysid=7) as b:
        rc = main(["upload", str(split), "--connect", a.url, "--connect", b.url] + FAST)
        text = capsys.readouterr()
        assert rc == 0, text
        assert a.completed == 1 and b.completed == 1
        assert _holds(a, ms[1]) and _holds(b, ms[2])
        assert b.param("MIS_OPTIONS") is not None
        # --verify-only reads both back, each in its own firmware
        assert main(["upload", str(split), "--connect", a.url, "--connect", b.url, "--verify-only"] + FAST) == 0
        assert a.completed == 1 and b.completed == 1
    assert "UAV 2 -> sysid 7 (ardupilot)" in text.out and "[[uavs]] sysid 7" in text.out
    assert "warning" not in text.err  # sysid 7 is what the plan says UAV 2 is: no "not sysid 2" warning
    assert recorded_sysids(read_vehicles(split, "px4")) == {1: 1}
    assert recorded_sysids(read_vehicles(split, "ardupilot")) == {2: 7}


def test_vehicle_of_the_other_autopilot_refuses_the_whole_upload(split, capsys):
    """UAV 2's sysid 7 answers as a PX4: refused, loudly, before anything is written to either vehicle."""
    with MockAutopilot(firmware="px4", sysid=1) as a, MockAutopilot(firmware="px4", sysid=7) as b:
        rc = main(["upload", str(split), "--connect", a.url, "--connect", b.url] + FAST)
        assert _nothing_written(a) and _nothing_written(b)
    err = capsys.readouterr().err
    assert rc == 1
    assert "refused (nothing written to any vehicle)" in err
    assert "UAV 2's mission is for ardupilot but its vehicle, sysid 7" in err and "reports px4" in err
    assert "UAV 1" not in err.split("refused", 1)[1].split(";")[0]  # UAV 1's vehicle matches: not named as wrong
    assert read_vehicles(split, "px4") is None and read_vehicles(split, "ardupilot") is None


def test_roster_sysid_picks_the_vehicle_behind_a_shared_link(split, capsys):
    """Three vehicles behind one link (PX4 sysid 1, ArduPilot sysids 2 and 7): UAV 2 goes to sysid 7, the roster's,
    never to sysid 2; --sysid-map still wins over the roster."""
    port = _free_port()
    mocks = [
        MockAutopilot(firmware=fw, sysid=s, listen=f"udpout:127.0.0.1:{port}").start()
        for fw, s in (("px4", 1), ("ardupilot", 2), ("ardupilot", 7))
    ]
    try:
        assert main(["upload", str(split), "--connect", f"udpin:127.0.0.1:{port}", "-q"] + FAST) == 0
        assert [mk.completed for mk in mocks] == [1, 0, 1]
        rc = main(["upload", str(split), "--connect", f"udpin:127.0.0.1:{port}", "--uav", "2", "--sysid-map", "2=2", "-q"] + FAST)
        assert rc == 0
        assert [mk.completed for mk in mocks] == [1, 1, 1]
    finally:
        for mk in mocks:
            mk.stop()
    assert "warning" not in capsys.readouterr().err  # every UAV went to the sysid the plan or the map says


def test_roster_sysid_never_falls_back_to_the_only_vehicle_on_a_link(split, capsys):
    """UAV 2's roster sysid is 7; the only vehicle on its link is sysid 2: refused, naming sysid 7, nothing written."""
    with MockAutopilot(firmware="px4", sysid=1) as a, MockAutopilot(firmware="ardupilot", sysid=2) as b:
        rc = main(["upload", str(split), "--connect", a.url, "--connect", b.url, "--timeout", "2"])
        assert _nothing_written(a) and _nothing_written(b)
    err = capsys.readouterr().err
    assert rc == 3
    assert "UAV 2: no vehicle with sysid 7 (the scenario's [[uavs]] sysid)" in err and "--sysid-map 2=SYSID" in err


def test_library_assign_targets_with_planned_sysids():
    """assign_targets(planned=…): the roster's sysid on any link, its reason, Target.planned; sysid_map and recorded
    come first."""
    from uavplan.link import assign_targets, connect, mapping_warnings

    with MockAutopilot(firmware="ardupilot", sysid=7) as a, MockAutopilot(firmware="ardupilot", sysid=8) as b:
        links = {a.url: connect(a.url), b.url: connect(b.url)}
        try:
            ts = assign_targets([(1, b.url), (2, a.url)], links, planned={1: 7, 2: 8}, timeout_s=5, settle_s=0.3)
            assert [(t.uav_id, t.sysid, t.url, t.planned) for t in ts] == [(1, 7, a.url, True), (2, 8, b.url, True)]
            assert ts[0].reason.startswith("[[uavs]] sysid 7, heard on")
            assert all("not sysid" not in w for w in mapping_warnings(ts))  # only the out-of-order links are warned
            ts = assign_targets([(1, a.url), (2, b.url)], links, {1: 7}, recorded={2: 8}, planned={1: 8, 2: 7})
            assert [(t.sysid, t.reason, t.planned) for t in ts] == [(7, "sysid_map", False), (8, "as uploaded", False)]
        finally:
            for link in links.values():
                link.close()
