"""`uavplan upload` and `download` in-process against in-process mocks: folders, files, firmwares, sysids, hints."""

from __future__ import annotations

import json
import shutil
import socket
from pathlib import Path

import pytest

from uavplan.cli import main
from uavplan.planning.plan import build_plan
from uavplan.model.scenario import load_scenario
from uavplan.link import mission_differences
from uavplan.link.mock import Failure, FailureMode, MockAutopilot
from uavplan.missions.items import Mission

from tests.helpers import export_paper15, MISSIONS


def _missions(outdir: Path, firmware: str) -> list[Mission]:
    from uavplan.cli.cmd_upload import load_missions

    return load_missions(str(outdir), firmware)


FAST = ["--timeout", "3", "--timeout-scale", "0.3"]


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_upload_folder_one_link_per_vehicle(tmp_path, capsys, firmware):
    """Three UAVs, three mocks, three --connect: exit 0, a verified row per UAV, missions on board."""
    out = export_paper15(tmp_path, firmware, swap="continuous", cycles=2, uavs=3)
    mocks = [MockAutopilot(firmware=firmware, sysid=10 + i).start() for i in range(3)]
    try:
        argv = ["upload", str(out)] + sum((["--connect", m.url] for m in mocks), []) + FAST
        assert main(argv) == 0
        text = capsys.readouterr().out
        assert text.count("  verified ") == 3 and "all 3 mission(s) verified on board" in text
        for m, mission in zip(mocks, _missions(out, firmware)):
            assert mission_differences(mission.wire_items(), m.mission, firmware) == []
        if firmware == "ardupilot":  # the manifest's params were applied
            assert all(m.param("MIS_OPTIONS") == 4 and m.param("DISARM_DELAY") == 0 for m in mocks)
    finally:
        for m in mocks:
            m.stop()


def test_upload_shared_link_sysid_map_json(tmp_path, capsys):
    """One udpin link with two vehicles behind it, --sysid-map and --json: both verified, rows name the sysids."""
    out = export_paper15(tmp_path, "px4", uavs=2)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    mocks = [MockAutopilot(firmware="px4", sysid=sid, listen=f"udpout:127.0.0.1:{port}").start() for sid in (21, 22)]
    try:
        rc = main(
            [
                "upload",
                str(out),
                "--connect",
                f"udpin:127.0.0.1:{port}",
                "--sysid-map",
                "1=21,2=22",
                "--set-params",
                "MPC_XY_CRUISE=8",
                "--json",
            ]
            + FAST
        )
        res = json.loads(capsys.readouterr().out)
        assert rc == 0 and res["ok"]
        assert [(v["uav"], v["sysid"], v["ok"]) for v in res["vehicles"]] == [(1, 21, True), (2, 22, True)]
        assert all(m.param("MPC_XY_CRUISE") == 8 for m in mocks)
    finally:
        for m in mocks:
            m.stop()


def test_upload_names_failing_vehicle_exit_1(tmp_path, capsys):
    """One vehicle answers with an error ack: exit 1, the table says FAILED, stderr names that UAV."""
    out = export_paper15(tmp_path, "px4", uavs=2)
    good = MockAutopilot(firmware="px4", sysid=1).start()
    bad = MockAutopilot(firmware="px4", sysid=2, failures=[Failure(FailureMode.ERROR_ACK, at_item=3)]).start()
    try:
        rc = main(["upload", str(out), "--connect", good.url, "--connect", bad.url] + FAST)
        cap = capsys.readouterr()
        assert rc == 1
        assert "FAILED" in cap.out and "all 2" not in cap.out
        assert "UAV 2" in cap.err and "item 3" in cap.err and "do NOT hold their mission: UAV 2" in cap.err
    finally:
        good.stop()
        bad.stop()


def test_upload_no_heartbeat_exit_3(tmp_path, capsys):
    """Nobody answers on the URL: exit 3 (link failure) and the error says no heartbeat."""
    out = export_paper15(tmp_path, "px4", uavs=1)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    try:
        rc = main(["upload", str(out), "--connect", f"udpout:127.0.0.1:{s.getsockname()[1]}", "--timeout", "0.5"])
    finally:
        s.close()
    assert rc == 3
    assert "no heartbeat" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, msg",
    [
        (["--connect", "udp://:14540"], "no '//'"),
        (["--connect", "udpout:127.0.0.1:9", "--sysid-map", "1=x"], "UAV=SYSID"),
        (["--connect", "udpout:127.0.0.1:9", "--connect", "udpout:127.0.0.1:8"], "one per UAV"),
        (["--connect", "udpout:127.0.0.1:9", "--set-params", "MIS_OPTIONS"], "NAME=VALUE"),
        (["--connect", "udpout:127.0.0.1:9", "--uav", "7"], "UAV 7"),
        (["--connect", "udpout:127.0.0.1:9", "--sysid-map", "1=5,2=5"], "both go to sysid 5"),
    ],
)
def test_upload_bad_input_exit_2(tmp_path, capsys, argv, msg):
    """Malformed options are refused with exit 2 and a message naming the problem, before any traffic."""
    out = export_paper15(tmp_path, "px4", uavs=3)
    assert main(["upload", str(out)] + argv) == 2
    assert msg in capsys.readouterr().err


def test_upload_folder_with_both_firmwares_and_no_vehicle_says_so(tmp_path, capsys):
    """Both exports, nothing answering: a link failure (exit 3) that names the missing heartbeat and --firmware."""
    out = export_paper15(tmp_path, "both", uavs=1)
    assert main(["upload", str(out), "--connect", "udpout:127.0.0.1:9", "--timeout", "0.5"]) == 3
    err = capsys.readouterr().err
    assert "no heartbeat" in err and "--firmware" in err


@pytest.mark.parametrize("ext", [".plan", ".waypoints"])
def test_upload_single_file_then_download(tmp_path, capsys, ext):
    """Upload one mission file, download it with `uavplan download -o` into the same format, same items."""
    out = export_paper15(tmp_path, "ardupilot", uavs=1)
    src = out / f"uav1-ardupilot{ext}"
    with MockAutopilot(firmware="ardupilot", sysid=4) as mock:
        assert main(["upload", str(src), "--connect", mock.url, "--sysid-map", "1=4", "--source-system", "200"] + FAST) == 0
        assert {r.src[0] for r in mock.received} == {200}
        assert {r.fields["target_system"] for r in mock.received if r.type == "MISSION_COUNT"} == {4}
        dst = tmp_path / f"back{ext}"
        assert main(["download", "--connect", mock.url, "--sysid", "4", "-o", str(dst), "--timeout", "3"]) == 0
        assert f"to {dst}" in capsys.readouterr().out
    from uavplan.missions.formats.qgc_plan import read_plan
    from uavplan.missions.formats.waypoints import read_waypoints

    read = read_plan if ext == ".plan" else read_waypoints
    sent, back = read(src), read(dst)
    assert mission_differences(sent.wire_items(), back.wire_items(), "ardupilot") == []


def test_download_bad_extension_and_signing(tmp_path, capsys):
    """download refuses an unknown extension (exit 2); with the right --signing-key it reads a signed vehicle."""
    assert main(["download", "--connect", "udpout:127.0.0.1:9", "-o", str(tmp_path / "x.json")]) == 2
    key = tmp_path / "k.key"
    key.write_text("ab" * 32 + "\n")
    with MockAutopilot(firmware="px4", signing_key=bytes.fromhex("ab" * 32)) as mock:
        rc = main(["download", "--connect", mock.url, "-o", str(tmp_path / "m.plan"), "--signing-key", str(key), "--json"])
        assert rc == 0
        assert json.loads(capsys.readouterr().out)["items"] == 0


def test_signed_cli_upload(tmp_path, capsys):
    """`upload --signing-key` against a signing vehicle verifies; without the key it fails (non-zero)."""
    out = export_paper15(tmp_path, "px4", uavs=1)
    key = tmp_path / "k.key"
    key.write_bytes(bytes(range(32)))
    with MockAutopilot(firmware="px4", signing_key=bytes(range(32))) as mock:
        assert main(["upload", str(out), "--connect", mock.url, "--signing-key", str(key)] + FAST) == 0
        assert main(["upload", str(out), "--connect", mock.url, "--retries", "1", "--timeout-scale", "0.1"]) == 1
        assert mock.completed == 1


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_upload_folder_with_both_firmwares_picks_the_vehicles_own(tmp_path, capsys, firmware):
    """A `plan -o out/` folder holds both exports: without --firmware, upload takes the one the heartbeat names."""
    out = export_paper15(tmp_path, "both", uavs=3)
    assert (out / "missions-px4.json").is_file() and (out / "missions-ardupilot.json").is_file()
    mocks = [MockAutopilot(firmware=firmware, sysid=30 + i).start() for i in range(3)]
    try:
        argv = ["upload", str(out)] + sum((["--connect", m.url] for m in mocks), []) + FAST
        assert main(argv) == 0
        assert "all 3 mission(s) verified on board" in capsys.readouterr().out
        for m, mission in zip(mocks, _missions(out, firmware)):
            assert mission.firmware == firmware
            assert mission_differences(mission.wire_items(), m.mission, firmware) == []
    finally:
        for m in mocks:
            m.stop()


@pytest.fixture
def tiny_export(tmp_path):
    """A feasible 1-UAV PX4 export of tiny.toml."""
    from uavplan.missions.formats import export_plan

    scen = load_scenario(MISSIONS / "tiny.toml")
    plan = build_plan(scen, [((1, 2, 3), (1, 2, 3, 1))], seed=0, algorithm="manual")
    export_plan(plan, scen, tmp_path / "m", "px4", formats="plan")
    return tmp_path / "m"


@pytest.fixture
def busy_udp_port():
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    yield s.getsockname()[1]
    s.close()


@pytest.mark.parametrize("scheme", ["udpin", "udp"])
def test_port_in_use_names_the_cause_and_the_fix(tiny_export, busy_udp_port, capsys, scheme):
    """udpin:/udp: on a port another program holds ([Errno 98]): exit 3, one error, and hints naming the cause and udpout."""
    assert main(["upload", str(tiny_export), "--connect", f"{scheme}:127.0.0.1:{busy_udp_port}", "--timeout", "0.3"]) == 3
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "another program holds that port" in err and "udpout:" in err


def test_no_heartbeat_on_udpout_suggests_udpin(tiny_export, busy_udp_port, capsys):
    """udpout: to a port where nobody answers: exit 3, 'no heartbeat', and a hint to try udpin: (the other direction)."""
    assert main(["upload", str(tiny_export), "--connect", f"udpout:127.0.0.1:{busy_udp_port}", "--timeout", "0.3"]) == 3
    err = capsys.readouterr().err
    assert "no heartbeat" in err and "hint:" in err and "use udpin:0.0.0.0:PORT" in err


def test_no_heartbeat_on_udpin_suggests_udpout(tiny_export, capsys):
    """udpin: on a free port nobody sends to: exit 3 and a hint to try udpout: (the other direction)."""
    assert main(["download", "--connect", "udpin:127.0.0.1:0", "-o", str(tiny_export / "x.plan"), "--timeout", "0.3"]) == 3
    err = capsys.readouterr().err
    assert "heartbeat" in err and "use udpout:VEHICLE_IP:PORT" in err


def _nan_home_plan(tmp_path: Path) -> Path:
    """An exported ArduPilot .plan whose plannedHomePosition is [null, null, null]."""
    src = export_paper15(tmp_path, "ardupilot", uavs=1) / "uav1-ardupilot.plan"
    d = json.loads(src.read_text())
    d["mission"]["plannedHomePosition"] = [None, None, None]
    dst = tmp_path / "nan-home.plan"
    dst.write_text(json.dumps(d))
    return dst


def test_nan_home_plan_is_bad_input_not_zero_verified(tmp_path, capsys):
    """An ArduPilot .plan with a null home is refused as bad input (exit 2) naming the file, not "all 0 verified"."""
    path = _nan_home_plan(tmp_path)
    with MockAutopilot(firmware="ardupilot") as mock:
        rc = main(["upload", str(path), "--connect", mock.url] + FAST)
        out, err = capsys.readouterr()
        assert mock.completed == 0
    assert rc == 2
    assert "verified on board" not in out
    assert "error:" in err and "nan-home.plan" in err and "plannedHomePosition" in err


def test_px4_waypoints_file_uploads_as_px4_by_its_name(tmp_path, capsys):
    """Our own uav1-px4.waypoints uploads to a PX4 vehicle without --firmware (the name says px4)."""
    src = export_paper15(tmp_path, "px4", uavs=1) / "uav1-px4.waypoints"
    with MockAutopilot(firmware="px4") as mock:
        assert main(["upload", str(src), "--connect", mock.url] + FAST) == 0
        from uavplan.missions.formats import load_export

        (m,) = load_export(src)
        assert m.firmware == "px4"
        assert mission_differences(m.wire_items(), mock.mission, "px4") == []
    assert "all 1 mission(s) verified on board" in capsys.readouterr().out


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_unnamed_waypoints_file_takes_the_vehicles_firmware(tmp_path, capsys, firmware):
    """A .waypoints file whose name has no firmware suffix takes the firmware of the vehicle's heartbeat."""
    src = tmp_path / "mission.waypoints"
    shutil.copy(export_paper15(tmp_path, firmware, uavs=1) / f"uav1-{firmware}.waypoints", src)
    with MockAutopilot(firmware=firmware) as mock:
        assert main(["upload", str(src), "--connect", mock.url] + FAST) == 0
        assert mock.completed == 1
    assert "verified on board" in capsys.readouterr().out


def test_firmware_mismatch_advice_says_give_firmware(tmp_path, capsys):
    """An ArduPilot-named .waypoints sent to a PX4 vehicle fails naming the fix "give --firmware px4"."""
    src = export_paper15(tmp_path, "ardupilot", uavs=1) / "uav1-ardupilot.waypoints"
    with MockAutopilot(firmware="px4") as mock:
        assert main(["upload", str(src), "--connect", mock.url] + FAST) == 1
    err = capsys.readouterr().err
    assert "give --firmware px4" in err and "rebuild" not in err


def test_library_firmware_advice_names_the_parameter_not_the_flag(tmp_path):
    """upload_and_verify called from Python says "give firmware px4" (its parameter), never a CLI flag; nothing is written."""
    from uavplan.errors import UploadError
    from uavplan.missions.formats import load_export
    from uavplan.link import Timeouts, connect, upload_and_verify

    (mission,) = load_export(export_paper15(tmp_path, "ardupilot", uavs=1), "ardupilot")
    with MockAutopilot(firmware="px4") as mock, connect(mock.url) as link:
        with pytest.raises(UploadError, match="give firmware px4") as exc:
            upload_and_verify(link, mission, timeouts=Timeouts(heartbeat_s=3.0))
        assert "--" not in str(exc.value) and mock.completed == 0


def test_continuous_ardupilot_waypoints_sets_params_and_ors_mis_options(tmp_path, capsys):
    """A continuous ArduPilot .waypoints (no manifest) sets DISARM_DELAY 0 and ORs bit 2 into MIS_OPTIONS (1 -> 5)."""
    src = tmp_path / "uav1-ardupilot.waypoints"
    shutil.copy(export_paper15(tmp_path, "ardupilot", swap="continuous", cycles=2, uavs=1) / src.name, src)
    with MockAutopilot(firmware="ardupilot") as mock:
        mock.params["MIS_OPTIONS"] = (1.0, mock.params["MIS_OPTIONS"][1])
        assert main(["upload", str(src), "--connect", mock.url] + FAST) == 0
        assert mock.param("MIS_OPTIONS") == 5 and mock.param("DISARM_DELAY") == 0


# --------------------------------------------------------------------------- a stale plan (issue 22)


def _tiny_project(tmp_path: Path) -> Path:
    """tmp/proj/tiny.toml and, as `uavplan plan tiny.toml -o out --firmware ardupilot` lays them out,
    proj/out/plan.json and its ArduPilot export (route 1,2,3,1). Returns proj/out."""
    from uavplan.missions.formats import export_plan
    from uavplan.planning.plan import save_plan

    proj = tmp_path / "proj"
    proj.mkdir()
    shutil.copy(MISSIONS / "tiny.toml", proj / "tiny.toml")
    scen = load_scenario(proj / "tiny.toml")
    plan = build_plan(scen, [((1, 2, 3), (1, 2, 3, 1))], seed=0, algorithm="manual")
    out = proj / "out"
    save_plan(plan, out / "plan.json")
    export_plan(plan, scen, out, "ardupilot", formats="plan,waypoints")
    return out


def _edit_swap_s(scenario: Path, old: str = "swap_s = 30.0", new: str = "swap_s = 45.0") -> None:
    text = scenario.read_text()
    assert old in text
    scenario.write_text(text.replace(old, new, 1))


def _upload_to_mock(capsys, source: Path, *extra: str) -> tuple[int, str, str, MockAutopilot, list]:
    """`upload SOURCE --firmware ardupilot --uav 1` to a fresh mock: (rc, out, err, mock, its store before)."""
    capsys.readouterr()
    with MockAutopilot(firmware="ardupilot") as mock:
        before = mock.mission
        rc = main(["upload", str(source), "--firmware", "ardupilot", "--uav", "1", "--connect", mock.url, *extra] + FAST)
    out, err = capsys.readouterr()
    return rc, out, err, mock, before


def _nothing_sent(mock: MockAutopilot, before: list) -> bool:
    return mock.transfers == 0 and mock.count("MISSION_COUNT") == 0 and mock.count("PARAM_SET") == 0 and mock.mission == before


def test_upload_of_the_unedited_export_verifies(tmp_path, capsys):
    """The export of tiny (plan.json and manifest recording ../tiny.toml) uploads and verifies as before."""
    out = _tiny_project(tmp_path)
    man = json.loads((out / "missions-ardupilot.json").read_text())
    assert man["scenario_path"] == "../tiny.toml" and [f["path"] for f in man["scenario_files"]] == ["../tiny.toml"]
    rc, text, err, mock, _ = _upload_to_mock(capsys, out)
    assert rc == 0 and "all 1 mission(s) verified on board" in text and "warning" not in err
    assert mock.completed == 1


def test_upload_refuses_an_export_whose_scenario_changed(tmp_path, capsys):
    """swap_s edited after planning: exit 2, the same 'changed since this plan was made' as report/export,
    naming the scenario; no traceback, nothing sent, the vehicle's mission left alone."""
    out = _tiny_project(tmp_path)
    _edit_swap_s(out.parent / "tiny.toml")
    rc, text, err, mock, before = _upload_to_mock(capsys, out)
    assert rc == 2
    assert err.count("error:") == 1 and "tiny.toml' changed since this plan was made" in err and "plan again" in err
    assert "missions-ardupilot.json" in err and "Traceback" not in err and "verified on board" not in text
    assert _nothing_sent(mock, before)
    assert main(["report", str(out / "plan.json"), "-q"]) == 2  # report refuses it the same way


def test_upload_refuses_one_file_of_an_export_whose_scenario_changed(tmp_path, capsys):
    """A mission file named directly is checked through the manifest beside it that lists it; with --verify-only too."""
    out = _tiny_project(tmp_path)
    _edit_swap_s(out.parent / "tiny.toml")
    for extra in ((), ("--verify-only",)):
        rc, _, err, mock, before = _upload_to_mock(capsys, out / "uav1-ardupilot.plan", *extra)
        assert rc == 2 and "changed since this plan was made" in err and _nothing_sent(mock, before)


def test_upload_of_an_export_whose_scenario_is_gone_says_where_it_looked(tmp_path, capsys):
    """The scenario file was moved away: exit 2 naming the path it looked for and the fix; nothing sent."""
    out = _tiny_project(tmp_path)
    (out.parent / "tiny.toml").rename(tmp_path / "elsewhere.toml")
    rc, _, err, mock, before = _upload_to_mock(capsys, out)
    assert rc == 2 and "its scenario file '../tiny.toml' is not found" in err and str(out / ".." / "tiny.toml") in err
    assert "put it back" in err and "Traceback" not in err and _nothing_sent(mock, before)


def test_upload_checks_the_scenario_relative_to_the_export_and_ignores_comments(tmp_path, capsys):
    """A project copied elsewhere checks its own copy of the scenario; a comment-only edit is no change."""
    out = _tiny_project(tmp_path)
    shutil.copytree(out.parent, tmp_path / "field")
    _edit_swap_s(out.parent / "tiny.toml")  # the original, not the field copy
    scen = tmp_path / "field" / "tiny.toml"
    scen.write_text("# checked on the field laptop\n" + scen.read_text())
    rc, text, _, _, _ = _upload_to_mock(capsys, tmp_path / "field" / "out")
    assert rc == 0 and "verified on board" in text


def test_upload_of_an_older_manifest_checks_the_plan_json_beside_it(tmp_path, capsys):
    """A manifest written before it recorded the scenario's path: the plan.json beside it names the scenario
    (refused once edited); with no plan.json either, a warning that nothing was checked, and the upload goes ahead."""
    out = _tiny_project(tmp_path)
    mpath = out / "missions-ardupilot.json"
    man = json.loads(mpath.read_text())
    del man["scenario_path"], man["scenario_files"]
    mpath.write_text(json.dumps(man))
    _edit_swap_s(out.parent / "tiny.toml")
    rc, _, err, mock, before = _upload_to_mock(capsys, out)
    assert rc == 2 and "tiny.toml' changed since this plan was made" in err and _nothing_sent(mock, before)
    (out / "plan.json").unlink()
    rc, text, err, _, _ = _upload_to_mock(capsys, out)
    assert rc == 0 and "verified on board" in text
    assert "warning:" in err and "does not record where its scenario is" in err


def test_upload_of_a_lone_mission_file_is_not_checked_against_any_scenario(tmp_path, capsys):
    """A .plan copied out of its export folder has no manifest: it uploads as before, with the usual warning."""
    out = _tiny_project(tmp_path)
    _edit_swap_s(out.parent / "tiny.toml")
    shutil.copy(out / "uav1-ardupilot.plan", tmp_path / "lone.plan")
    rc, text, err, _, _ = _upload_to_mock(capsys, tmp_path / "lone.plan")
    assert rc == 0 and "verified on board" in text and "no export manifest beside it lists this file" in err


def test_udpin_on_an_ardupilot_sitl_tcp_port_suggests_tcp(tiny_export, capsys):
    """Field trial: `--connect udpin:127.0.0.1:5760` (ArduPilot SITL's TCP port) hears nothing; the first hint is
    tcp:127.0.0.1:5760, not udpout."""
    assert main(["download", "--connect", "udpin:127.0.0.1:5770", "-o", str(tiny_export / "x.plan"), "--timeout", "0.3"]) == 3
    hints = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("hint:")]
    assert hints and "connect with tcp:127.0.0.1:5770" in hints[0]


def test_no_heartbeat_on_tcp_says_another_program_may_hold_the_link(tiny_export, capsys):
    """A TCP server that accepts but sends no heartbeat (a port held by another program's link, or not MAVLink):
    the hint names the likely holder and SITL's spare ports."""
    import socket

    with socket.socket() as srv:
        srv.bind(("127.0.0.1", 0))
        srv.listen()
        port = srv.getsockname()[1]
        rc = main(["download", "--connect", f"tcp:127.0.0.1:{port}", "-o", str(tiny_export / "x.plan"), "--timeout", "0.5"])
    err = capsys.readouterr().err
    assert rc == 3 and "another program may hold the vehicle's link" in err
