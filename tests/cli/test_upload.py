"""`uavplan upload`, `download` and `mock-autopilot` run in-process against in-process mocks."""

from __future__ import annotations

import dataclasses
import json
import socket
from pathlib import Path

import pytest

from uavplan.cli import main
from uavplan.link import mission_differences
from uavplan.link.mock import Failure, FailureMode, MockAutopilot
from uavplan.mission import Mission

from tests.helpers import MISSIONS


def _export(tmp_path: Path, firmware: str, swap: str = "sortie", cycles: int = 1, uavs: int = 3) -> Path:
    """A real export folder: paper-15 split into `uavs` UAVs, missions built and written by uavplan."""
    from uavplan.formats import export_plan
    from uavplan.plan import build_plan
    from uavplan.scenario import load_scenario

    scen = load_scenario(MISSIONS / "paper-15.toml")
    # Periods relaxed so that this hand-made split is feasible (upload refuses an infeasible plan's missions).
    scen = scen.replace(nodes=tuple(dataclasses.replace(n, period_s=3 * n.period_s) for n in scen.nodes))
    ids = list(scen.node_ids)
    per = len(ids) // uavs
    parts = [tuple(ids[i * per : (i + 1) * per]) for i in range(uavs)]
    parts[-1] = tuple(ids[(uavs - 1) * per :])
    longest = max(len(p) for p in parts)
    routes = [p + p[:1] * (longest - len(p)) for p in parts]  # equal step counts: revisit the first node
    plan = build_plan(scen, list(zip(parts, routes)), seed=0, algorithm="given", steps=longest + 2)
    out = tmp_path / "out"
    export_plan(plan, scen, out, firmware, formats="plan,waypoints", swap=swap, cycles=cycles)
    return out


def _missions(outdir: Path, firmware: str) -> list[Mission]:
    from uavplan.cli.cmd_upload import load_missions

    return load_missions(str(outdir), firmware)


FAST = ["--timeout", "3", "--timeout-scale", "0.3"]


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_upload_folder_one_link_per_vehicle(tmp_path, capsys, firmware):
    """Three UAVs, three mocks, three --connect: exit 0, a verified row per UAV, missions on board."""
    out = _export(tmp_path, firmware, swap="continuous", cycles=2)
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
    out = _export(tmp_path, "px4", uavs=2)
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
    out = _export(tmp_path, "px4", uavs=2)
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
    out = _export(tmp_path, "px4", uavs=1)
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
    out = _export(tmp_path, "px4", uavs=3)
    assert main(["upload", str(out)] + argv) == 2
    assert msg in capsys.readouterr().err


def test_upload_folder_with_both_firmwares_and_no_vehicle_says_so(tmp_path, capsys):
    """Both exports, nothing answering: a link failure (exit 3) that names the missing heartbeat and --firmware."""
    out = _export(tmp_path, "both", uavs=1)
    assert main(["upload", str(out), "--connect", "udpout:127.0.0.1:9", "--timeout", "0.5"]) == 3
    err = capsys.readouterr().err
    assert "no heartbeat" in err and "--firmware" in err


@pytest.mark.parametrize("ext", [".plan", ".waypoints"])
def test_upload_single_file_then_download(tmp_path, capsys, ext):
    """Upload one mission file, download it with `uavplan download -o` into the same format, same items."""
    out = _export(tmp_path, "ardupilot", uavs=1)
    src = out / f"uav1-ardupilot{ext}"
    with MockAutopilot(firmware="ardupilot", sysid=4) as mock:
        assert main(["upload", str(src), "--connect", mock.url, "--sysid-map", "1=4", "--source-system", "200"] + FAST) == 0
        assert {r.src[0] for r in mock.received} == {200}
        assert {r.fields["target_system"] for r in mock.received if r.type == "MISSION_COUNT"} == {4}
        dst = tmp_path / f"back{ext}"
        assert main(["download", "--connect", mock.url, "--sysid", "4", "-o", str(dst), "--timeout", "3"]) == 0
        assert f"to {dst}" in capsys.readouterr().out
    from uavplan.formats.qgc_plan import read_plan
    from uavplan.formats.waypoints import read_waypoints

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
    out = _export(tmp_path, "px4", uavs=1)
    key = tmp_path / "k.key"
    key.write_bytes(bytes(range(32)))
    with MockAutopilot(firmware="px4", signing_key=bytes(range(32))) as mock:
        assert main(["upload", str(out), "--connect", mock.url, "--signing-key", str(key)] + FAST) == 0
        assert main(["upload", str(out), "--connect", mock.url, "--retries", "1", "--timeout-scale", "0.1"]) == 1
        assert mock.completed == 1


def test_mock_autopilot_command_runs_and_stops(capsys):
    """`uavplan mock-autopilot --seconds` starts the vehicles, prints how to connect, stops, exit 0."""
    rc = main(
        [
            "mock-autopilot",
            "--listen",
            "udpin:127.0.0.1:0",
            "--firmware",
            "ardupilot",
            "--vehicles",
            "2",
            "--seconds",
            "0.2",
            "--fail",
            "no-final-ack:1",
            "--loss",
            "5",
        ]
    )
    text = capsys.readouterr().out
    assert rc == 0
    assert "sysid 1" in text and "sysid 2" in text and "--connect udpout:127.0.0.1:" in text
    assert main(["mock-autopilot", "--fail", "nonsense", "--seconds", "0.1"]) == 2


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_upload_folder_with_both_firmwares_picks_the_vehicles_own(tmp_path, capsys, firmware):
    """A `plan -o out/` folder holds both exports: without --firmware, upload takes the one the heartbeat names."""
    out = _export(tmp_path, "both", uavs=3)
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
