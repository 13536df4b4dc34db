"""Review fixes of the link layer: no dropped vehicle, firmware of a file, required params, mock CLI."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import shlex
import shutil
import socket
import threading
from pathlib import Path

import pytest

from uavplan.cli import main
from uavplan.errors import LinkError, UavplanError
from uavplan.link import FleetJob, mission_differences, upload_fleet
from uavplan.link._mav import mavlink
from uavplan.link.mock import MockAutopilot
from uavplan.mission import Mission, MissionItem

ROOT = Path(__file__).resolve().parents[1]
FAST = ["--timeout", "3", "--timeout-scale", "0.3"]


def _export(tmp_path: Path, firmware: str, swap: str = "sortie", cycles: int = 1, uavs: int = 1) -> Path:
    """A real export folder of paper-15 split into `uavs` UAVs (as test_link_cli builds it)."""
    from uavplan.formats import export_plan
    from uavplan.plan import build_plan
    from uavplan.scenario import load_scenario

    scen = load_scenario(ROOT / "missions" / "paper-15.toml")
    # Periods relaxed so that this hand-made split is feasible (upload refuses an infeasible plan's missions).
    scen = scen.replace(nodes=tuple(dataclasses.replace(n, period_s=3 * n.period_s) for n in scen.nodes))
    ids = list(scen.node_ids)
    per = len(ids) // uavs
    parts = [tuple(ids[i * per : (i + 1) * per]) for i in range(uavs)]
    parts[-1] = tuple(ids[(uavs - 1) * per :])
    longest = max(len(p) for p in parts)
    routes = [p + p[:1] * (longest - len(p)) for p in parts]
    plan = build_plan(scen, list(zip(parts, routes)), seed=0, algorithm="given", steps=longest + 2)
    out = tmp_path / "out"
    export_plan(plan, scen, out, firmware, formats="plan,waypoints", swap=swap, cycles=cycles)
    return out


def _nan_home_plan(tmp_path: Path) -> Path:
    """An exported ArduPilot .plan whose plannedHomePosition is [null, null, null]."""
    src = _export(tmp_path, "ardupilot") / "uav1-ardupilot.plan"
    d = json.loads(src.read_text())
    d["mission"]["plannedHomePosition"] = [None, None, None]
    dst = tmp_path / "nan-home.plan"
    dst.write_text(json.dumps(d))
    return dst


# ---------------------------------------------------------------------------------- 1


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


class _BrokenMission(Mission):
    """A Mission whose wire_items raises, like one with a NaN home did."""

    def wire_items(self):
        raise ValueError("broken on purpose")


def test_fleet_job_raising_in_wire_items_is_a_failed_result_not_dropped():
    """upload_fleet returns one result per job: a job whose mission raises before the upload is ok=False."""
    bad = _BrokenMission(uav_id=7, firmware="ardupilot", home=(47.0, 8.0, 400.0), items=())
    with MockAutopilot(firmware="px4", sysid=1) as mock:
        from uavplan.link import connect

        link = connect(mock.url)
        try:
            good = Mission(
                uav_id=1,
                firmware="px4",
                home=(47.0, 8.0, 400.0),
                items=(MissionItem(seq=0, command=mavlink.MAV_CMD_NAV_TAKEOFF, frame=3, x_lat=47.0, y_lon=8.0, z_m=20.0),),
            )
            res = upload_fleet(
                [FleetJob(uav_id=7, link=link, mission=bad, target=1), FleetJob(uav_id=1, link=link, mission=good, target=1)]
            )
        finally:
            link.close()
    assert [(r.uav_id, r.ok) for r in res] == [(7, False), (1, True)]
    assert "broken on purpose" in str(res[0].error)


# ---------------------------------------------------------------------------------- 3


def test_px4_waypoints_file_uploads_as_px4_by_its_name(tmp_path, capsys):
    """Our own uav1-px4.waypoints uploads to a PX4 vehicle without --firmware (the name says px4)."""
    src = _export(tmp_path, "px4") / "uav1-px4.waypoints"
    with MockAutopilot(firmware="px4") as mock:
        assert main(["upload", str(src), "--connect", mock.url] + FAST) == 0
        from uavplan.formats import load_export

        (m,) = load_export(src)
        assert m.firmware == "px4"
        assert mission_differences(m.wire_items(), mock.mission, "px4") == []
    assert "all 1 mission(s) verified on board" in capsys.readouterr().out


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_unnamed_waypoints_file_takes_the_vehicles_firmware(tmp_path, capsys, firmware):
    """A .waypoints file whose name has no firmware suffix takes the firmware of the vehicle's heartbeat."""
    src = tmp_path / "mission.waypoints"
    shutil.copy(_export(tmp_path, firmware) / f"uav1-{firmware}.waypoints", src)
    with MockAutopilot(firmware=firmware) as mock:
        assert main(["upload", str(src), "--connect", mock.url] + FAST) == 0
        assert mock.completed == 1
    assert "verified on board" in capsys.readouterr().out


def test_firmware_mismatch_advice_says_give_firmware(tmp_path, capsys):
    """An ArduPilot-named .waypoints sent to a PX4 vehicle fails naming the fix "give --firmware px4"."""
    src = _export(tmp_path, "ardupilot") / "uav1-ardupilot.waypoints"
    with MockAutopilot(firmware="px4") as mock:
        assert main(["upload", str(src), "--connect", mock.url] + FAST) == 1
    err = capsys.readouterr().err
    assert "give --firmware px4" in err and "rebuild" not in err


def test_library_firmware_advice_names_the_parameter_not_the_flag(tmp_path):
    """upload_and_verify called from Python says "give firmware px4" (its parameter), never a CLI flag; nothing is written."""
    from uavplan.errors import UploadError
    from uavplan.formats import load_export
    from uavplan.link import Timeouts, connect, upload_and_verify

    (mission,) = load_export(_export(tmp_path, "ardupilot"), "ardupilot")
    with MockAutopilot(firmware="px4") as mock, connect(mock.url) as link:
        with pytest.raises(UploadError, match="give firmware px4") as exc:
            upload_and_verify(link, mission, timeouts=Timeouts(heartbeat_s=3.0))
        assert "--" not in str(exc.value) and mock.completed == 0


# ---------------------------------------------------------------------------------- 4


def _mission(firmware: str, commands: list[int]) -> Mission:
    items = tuple(
        MissionItem(
            seq=i,
            command=c,
            frame=3 if c != mavlink.MAV_CMD_NAV_DELAY else 2,
            x_lat=47.0,
            y_lon=8.0,
            z_m=20.0,
            param1=15.0 if c == mavlink.MAV_CMD_NAV_DELAY else 0.0,
        )
        for i, c in enumerate(commands)
    )
    return Mission(uav_id=1, firmware=firmware, home=(47.0, 8.0, 400.0), items=items)


T, W, L, D = (mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_DELAY)


@pytest.mark.parametrize(
    "firmware, commands, want",
    [
        ("ardupilot", [T, W, L, D, T, W, L], {"MIS_OPTIONS": 4, "DISARM_DELAY": 0}),
        ("ardupilot", [T, W, L, T, W, L], {"MIS_OPTIONS": 4, "DISARM_DELAY": 0}),
        ("ardupilot", [T, W, L], {}),
        ("ardupilot", [T, W, L, D, W, L], {}),
        ("px4", [T, W, L, D, W, L], {}),
    ],
)
def test_required_params_detects_ardupilot_land_takeoff(firmware, commands, want):
    """required_params asks for MIS_OPTIONS 4 and DISARM_DELAY 0 exactly when an ArduPilot LAND (DELAY) TAKEOFF occurs."""
    from uavplan.mission import required_params

    assert required_params(_mission(firmware, commands)) == want


def test_continuous_ardupilot_waypoints_sets_params_and_ors_mis_options(tmp_path, capsys):
    """A continuous ArduPilot .waypoints (no manifest) sets DISARM_DELAY 0 and ORs bit 2 into MIS_OPTIONS (1 -> 5)."""
    src = tmp_path / "uav1-ardupilot.waypoints"
    shutil.copy(_export(tmp_path, "ardupilot", swap="continuous", cycles=2) / src.name, src)
    with MockAutopilot(firmware="ardupilot") as mock:
        mock.params["MIS_OPTIONS"] = (1.0, mock.params["MIS_OPTIONS"][1])
        assert main(["upload", str(src), "--connect", mock.url] + FAST) == 0
        assert mock.param("MIS_OPTIONS") == 5 and mock.param("DISARM_DELAY") == 0


# ---------------------------------------------------------------------------------- 5


def _free_consecutive_ports(n: int) -> int:
    """A base port with n consecutive free UDP ports on loopback."""
    for _ in range(50):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        base = s.getsockname()[1]
        s.close()
        if base + n > 65535:
            continue
        socks = []
        try:
            for i in range(n):
                t = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(t)
                t.bind(("127.0.0.1", base + i))
            return base
        except OSError:
            continue
        finally:
            for t in socks:
                t.close()
    raise RuntimeError("no free consecutive ports")


def _example_pairs() -> list[tuple[list[str], list[str]]]:
    """The (mock-autopilot, upload) command pairs in mock-autopilot's help text."""
    from uavplan.cli import cmd_mock_autopilot

    lines = [ln.strip() for ln in cmd_mock_autopilot.DESCRIPTION.split("examples")[1].splitlines()]
    cmds = [shlex.split(ln)[1:] for ln in lines if ln.startswith("uavplan ")]
    pairs = []
    for a, b in zip(cmds, cmds[1:]):
        if a[0] == "mock-autopilot" and b[0] == "upload":
            pairs.append((a, b))
    return pairs


def test_mock_autopilot_help_has_example_pairs():
    """Every mock-autopilot example in the help text is followed by the upload that goes with it."""
    from uavplan.cli import cmd_mock_autopilot

    text = cmd_mock_autopilot.DESCRIPTION.split("examples")[1]
    assert len(_example_pairs()) == text.count("uavplan mock-autopilot ") >= 2


@pytest.mark.parametrize("index", range(3))
def test_mock_autopilot_help_examples_work(tmp_path, capsys, index):
    """Each mock-autopilot example pair of the help text, run as written (ports moved), uploads a 3-UAV plan: exit 0."""
    pairs = _example_pairs()
    if index >= len(pairs):
        pytest.skip("fewer example pairs")
    mock_argv, upload_argv = pairs[index]
    out = _export(tmp_path, "both", uavs=3)
    text = " ".join(mock_argv + upload_argv)
    ports = sorted({int(p) for p in re.findall(r"127\.0\.0\.1:(\d+)", text)})
    base = _free_consecutive_ports(len(ports))
    new = {p: base + i for i, p in enumerate(ports)}

    def fix(argv):
        argv = [re.sub(r"127\.0\.0\.1:(\d+)", lambda mo: f"127.0.0.1:{new[int(mo.group(1))]}", a) for a in argv]
        return [str(out) + a[3:] if a.startswith("out/") else a for a in argv]

    faulty = "--fail" in mock_argv  # the mock withholds an ack: give the uploader's retries time
    rc_mock: list[int] = []
    th = threading.Thread(target=lambda: rc_mock.append(main(fix(mock_argv) + ["--seconds", "8" if faulty else "3"])))
    th.start()
    try:
        rc = main(fix(upload_argv) + ["--timeout", "2"] + (["--timeout-scale", "0.5"] if faulty else []))
    finally:
        th.join()
    text = capsys.readouterr().out
    assert rc == 0 and rc_mock == [0], text
    n = 1 if "uav1-" in " ".join(upload_argv) else 3
    assert f"all {n} mission(s) verified on board" in text


# ---------------------------------------------------------------------------------- 6


def test_mock_listen_port_out_of_range_is_bad_input(capsys):
    """`mock-autopilot --listen udpin:127.0.0.1:99999` is bad input (exit 2, an error line, no traceback)."""
    assert main(["mock-autopilot", "--listen", "udpin:127.0.0.1:99999", "--seconds", "0"]) == 2
    assert "port must be" in capsys.readouterr().err
    with pytest.raises(UavplanError):
        MockAutopilot(listen="udpout:127.0.0.1:0")


def test_mock_busy_port_cannot_bind(capsys):
    """A second mock on a port a first mock holds fails with "cannot bind" (exit 3), instead of sharing it."""
    with MockAutopilot(firmware="px4") as first:
        with pytest.raises(LinkError, match="cannot bind"):
            MockAutopilot(firmware="px4", listen=f"udpin:127.0.0.1:{first.port}")
        assert main(["mock-autopilot", "--listen", f"udpin:127.0.0.1:{first.port}", "--seconds", "0"]) == 3
    assert "cannot bind" in capsys.readouterr().err


# ---------------------------------------------------------------------------------- 7


def test_load_export_is_the_library_loader_and_old_name_still_works(tmp_path):
    """uavplan.formats.load_export loads a folder (cmd_upload.load_missions is the same) and refuses ambiguity."""
    from uavplan.cli.cmd_upload import load_missions
    from uavplan.errors import MissionError
    from uavplan.formats import load_export

    out = _export(tmp_path, "both", uavs=2)
    a, b = load_export(out, "ardupilot"), load_missions(str(out), "ardupilot")
    assert [m.uav_id for m in a] == [1, 2] and a == b
    assert all(dict(m.params) == {} for m in a)
    with pytest.raises(MissionError, match="choose one with --firmware"):
        load_export(out)
    lone = tmp_path / "x.waypoints"
    shutil.copy(out / "uav1-px4.waypoints", lone)
    with pytest.raises(MissionError, match="give --firmware"):
        load_export(lone)
    assert load_export(out / "uav2-px4.waypoints")[0].uav_id == 2
    assert not math.isnan(load_export(out / "uav1-px4.plan")[0].home[0])


def test_wire_list_upload_also_sets_required_params():
    """upload_and_verify of a bare ArduPilot wire list with a LAND -> TAKEOFF swap sets MIS_OPTIONS and DISARM_DELAY."""
    from uavplan.link import Timeouts, connect, upload_and_verify

    m = _mission("ardupilot", [T, W, L, D, T, W, L])
    with MockAutopilot(firmware="ardupilot") as mock:
        link = connect(mock.url)
        try:
            rep = upload_and_verify(link, m.wire_items(), firmware="ardupilot", timeouts=Timeouts().scaled(0.3))
        finally:
            link.close()
        assert rep.verified and mock.param("MIS_OPTIONS") == 4 and mock.param("DISARM_DELAY") == 0
