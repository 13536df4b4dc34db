"""Which vehicle gets which UAV's mission: never the wrong one, whatever subset is uploaded."""

from __future__ import annotations

import socket

import pytest

from uavplan.cli import main
from uavplan.link.mock import MockAutopilot

from tests.helpers import export_paper15


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _fleet(port: int, sysids) -> list[MockAutopilot]:
    """Mock ArduPilot vehicles that all send to one ground-station port: one shared link."""
    return [MockAutopilot(firmware="ardupilot", sysid=s, listen=f"udpout:127.0.0.1:{port}").start() for s in sysids]


@pytest.mark.parametrize("subset, sysids", [("2", (1, 2, 3)), ("2", (1, 2, 3, 4)), ("3", (1, 2, 3)), ("1,3", (1, 2, 3))])
def test_subset_behind_one_link_goes_to_its_own_sysid(tmp_path, capsys, subset, sysids):
    """--uav N over a shared link: UAV N's mission reaches sysid N only; the table names that sysid."""
    out = export_paper15(tmp_path, "ardupilot", uavs=3)
    port = _free_port()
    mocks = _fleet(port, sysids)
    try:
        rc = main(["upload", str(out), "--connect", f"udpin:127.0.0.1:{port}", "--uav", subset, "--timeout", "5"])
    finally:
        for mk in mocks:
            mk.stop()
    text = capsys.readouterr().out
    assert rc == 0, text
    want = {int(x) for x in subset.split(",")}
    for mk in mocks:
        assert (mk.completed == 1) == (mk.sysid in want), f"sysid {mk.sysid}: {mk.completed} uploads"
    for n in want:
        assert f"UAV {n} -> sysid {n} " in text  # said before anything is written
        assert any(line.split()[:2] == [str(n), str(n)] for line in text.splitlines()), text


def test_ambiguous_target_is_refused_before_anything_is_sent(tmp_path, capsys):
    """UAV 2 on a link with sysids 1 and 3 and no --sysid-map: refused naming both, no vehicle written."""
    out = export_paper15(tmp_path, "ardupilot", uavs=3)
    port = _free_port()
    mocks = _fleet(port, (1, 3))
    try:
        rc = main(["upload", str(out), "--connect", f"udpin:127.0.0.1:{port}", "--uav", "2", "--timeout", "5"])
    finally:
        for mk in mocks:
            mk.stop()
    err = capsys.readouterr().err
    assert rc == 2
    assert "none is sysid 2" in err and "1 (ardupilot), 3 (ardupilot)" in err and "--sysid-map 2=" in err
    assert all(mk.transfers == 0 and mk.completed == 0 for mk in mocks)


def test_sysid_map_settles_an_ambiguous_link(tmp_path, capsys):
    """The same link with --sysid-map 2=3: UAV 2's mission goes to sysid 3 and nowhere else."""
    out = export_paper15(tmp_path, "ardupilot", uavs=3)
    port = _free_port()
    mocks = _fleet(port, (1, 3))
    try:
        rc = main(
            ["upload", str(out), "--connect", f"udpin:127.0.0.1:{port}", "--uav", "2", "--sysid-map", "2=3", "--timeout", "5"]
        )
    finally:
        for mk in mocks:
            mk.stop()
    assert rc == 0, capsys.readouterr()
    assert [mk.completed for mk in mocks] == [0, 1]


def test_missing_sysid_on_a_shared_link_names_what_was_heard(tmp_path, capsys):
    """UAVs 1-3 over one link with only sysids 1 and 3 there: refused before any write, heard sysids named."""
    out = export_paper15(tmp_path, "ardupilot", uavs=3)
    port = _free_port()
    mocks = _fleet(port, (1, 3))
    try:
        rc = main(["upload", str(out), "--connect", f"udpin:127.0.0.1:{port}", "--timeout", "3"])
    finally:
        for mk in mocks:
            mk.stop()
    err = capsys.readouterr().err
    assert rc == 3
    assert "no vehicle with sysid 2" in err and "sysids heard there: 1 (ardupilot), 3 (ardupilot)" in err
    assert all(mk.transfers == 0 for mk in mocks)


def test_one_vehicle_on_its_own_link_takes_the_uav_whatever_its_sysid(tmp_path, capsys):
    """A radio to one aircraft: --uav 2 to the only vehicle heard (sysid 7) goes there, and says so."""
    out = export_paper15(tmp_path, "ardupilot", uavs=3)
    with MockAutopilot(firmware="ardupilot", sysid=7) as mk:
        rc = main(["upload", str(out), "--connect", mk.url, "--uav", "2", "--timeout", "5"])
        assert mk.completed == 1
    text = capsys.readouterr().out
    assert rc == 0 and "UAV 2 -> sysid 7 (ardupilot)" in text and "the only vehicle on its link" in text


def test_library_mapping_errors_name_the_parameter_and_the_cli_its_flag(tmp_path, capsys):
    """Two UAVs mapped to one vehicle: assign_targets says "fix sysid_map" (its parameter); the CLI says "--sysid-map"."""
    from uavplan.errors import UavplanError
    from uavplan.link import OptionNames, assign_targets

    url = "udpin:127.0.0.1:9"
    with pytest.raises(UavplanError, match="would both go to sysid 5") as exc:
        assign_targets([(1, url), (2, url)], {}, {1: 5, 2: 5})  # refused before any link is used
    assert str(exc.value).endswith("fix sysid_map")
    with pytest.raises(UavplanError) as exc:
        assign_targets([(1, url), (2, url)], {}, {1: 5, 2: 5}, names=OptionNames(sysid_map="--sysid-map"))
    assert str(exc.value).endswith("fix --sysid-map")
    out = export_paper15(tmp_path, "ardupilot", uavs=3)
    assert main(["upload", str(out), "--connect", url, "--uav", "1,2", "--sysid-map", "1=5,2=5"]) == 2
    assert capsys.readouterr().err.strip().endswith("fix --sysid-map")
