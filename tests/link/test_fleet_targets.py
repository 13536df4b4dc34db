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


def _holds(mk: MockAutopilot, out, uav: int) -> bool:
    """Whether the mock holds UAV ``uav``'s ArduPilot mission of the export (items after seq 0, the home)."""
    from uavplan.missions.formats import load_export

    want = next(m for m in load_export(out, "ardupilot") if m.uav_id == uav).wire_items()[1:]
    got = mk.mission[1:]
    return [(it.command, it.x_int, it.y_int) for it in got] == [(it.command, it.x_int, it.y_int) for it in want]


def test_links_given_out_of_order_still_send_each_uav_to_its_own_sysid(tmp_path, capsys):
    """Field trial: two links given in the other order (UAV 1's --connect reaches sysid 2). The sysids match the
    UAV ids, so UAV n goes to sysid n whatever the order, the table says where each was heard, and a warning says the
    links were out of order."""
    out = export_paper15(tmp_path, "ardupilot", uavs=2)
    with MockAutopilot(firmware="ardupilot", sysid=1) as v1, MockAutopilot(firmware="ardupilot", sysid=2) as v2:
        url1, url2 = v1.url, v2.url
        rc = main(["upload", str(out), "--connect", url2, "--connect", url1, "--timeout", "5"])
        held = (_holds(v1, out, 1), _holds(v2, out, 2))
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert held == (True, True)
    assert f"UAV 1 -> sysid 1 (ardupilot) on {url1}" in cap.out and f"UAV 2 -> sysid 2 (ardupilot) on {url2}" in cap.out
    assert cap.err.count("warning: ") == 2 and "out of UAV order" in cap.err


def test_radios_with_other_sysids_map_in_link_order_with_a_warning(tmp_path, capsys):
    """Two radios, one aircraft each, sysids 7 and 8 (neither is a UAV id): the own-link rule, in link order, and a
    warning for each UAV that it goes to a vehicle whose sysid is not its id."""
    out = export_paper15(tmp_path, "ardupilot", uavs=2)
    with MockAutopilot(firmware="ardupilot", sysid=7) as a, MockAutopilot(firmware="ardupilot", sysid=8) as b:
        rc = main(["upload", str(out), "--connect", a.url, "--connect", b.url, "--timeout", "5", "-q"])
        held = (_holds(a, out, 1), _holds(b, out, 2))
    err = capsys.readouterr().err
    assert rc == 0 and held == (True, True)
    assert "warning: UAV 1 -> sysid 7" in err and "warning: UAV 2 -> sysid 8" in err and "SYSID_THISMAV" in err


def test_another_uavs_aircraft_is_never_taken_by_the_own_link_rule(tmp_path, capsys):
    """UAV 1's link holds sysid 2 (UAV 2's aircraft) and UAV 2's link sysid 9. Before, each link's only vehicle took
    its UAV: both aircraft would have flown the wrong route. Now sysid 2 is UAV 2's, and UAV 1 (whose sysid is heard
    nowhere) is refused before anything is written."""
    out = export_paper15(tmp_path, "ardupilot", uavs=2)
    with MockAutopilot(firmware="ardupilot", sysid=2) as a, MockAutopilot(firmware="ardupilot", sysid=9) as b:
        rc = main(["upload", str(out), "--connect", a.url, "--connect", b.url, "--timeout", "3"])
        transfers = a.transfers + b.transfers
    err = capsys.readouterr().err
    assert rc == 3 and transfers == 0, err
    assert "UAV 1: no vehicle with sysid 1" in err


def test_upload_records_which_vehicle_holds_which_mission(tmp_path, capsys):
    """Field trial: links given in the wrong order. The export folder records each verified vehicle (uav, sysid, compid,
    link, reason, items, the digest of the items sent): UAV 1 -> sysid 1 on the link it was heard on. A --uav 2 upload
    rewrites UAV 2's entry only; --verify-only refreshes the entries it checks; a failed check removes its UAV."""
    import json

    from uavplan.missions.formats import load_export
    from uavplan.missions.formats.vehicles import mission_sha256, read_vehicles, recorded_sysids

    out = export_paper15(tmp_path, "ardupilot", uavs=2)
    missions = {m.uav_id: m for m in load_export(out, "ardupilot")}
    path = out / "vehicles-ardupilot.json"
    with MockAutopilot(firmware="ardupilot", sysid=1) as v1, MockAutopilot(firmware="ardupilot", sysid=2) as v2:
        assert main(["upload", str(out), "--connect", v2.url, "--connect", v1.url, "--timeout", "5", "-q"]) == 0
        rec = json.loads(path.read_text())
        assert rec["format"] == "uavplan-vehicles" and rec["version"] == 1 and rec["firmware"] == "ardupilot"
        assert rec["updated_utc"].endswith("Z")
        first = {e["uav"]: e for e in rec["vehicles"]}
        assert [(e["uav"], e["sysid"], e["compid"], e["url"]) for e in rec["vehicles"]] == [(1, 1, 1, v1.url), (2, 2, 1, v2.url)]
        for u, e in first.items():
            assert e["verified"] is True and e["checked"] == "upload" and e["time_utc"].endswith("Z")
            assert e["items"] == len(missions[u].wire_items())
            assert e["mission_sha256"] == mission_sha256(missions[u].wire_items())
            assert "not on" in e["reason"]  # heard on the other link than the one given
        assert first[1]["mission_sha256"] != first[2]["mission_sha256"]

        # UAV 2 alone: its entry is rewritten, UAV 1's kept as it was
        assert main(["upload", str(out), "--connect", v2.url, "--uav", "2", "--timeout", "5", "-q"]) == 0
        again = {e["uav"]: e for e in read_vehicles(out, "ardupilot")["vehicles"]}
        assert again[1] == first[1]
        assert again[2]["sysid"] == 2 and again[2]["url"] == v2.url and again[2]["reason"] == "UAV 2 = sysid 2"

        # --verify-only refreshes what it checked
        assert main(["upload", str(out), "--connect", v1.url, "--connect", v2.url, "--verify-only", "--timeout", "5", "-q"]) == 0
        assert {e["uav"]: e["checked"] for e in read_vehicles(out, "ardupilot")["vehicles"]} == {
            1: "verify-only",
            2: "verify-only",
        }

        # a vehicle found holding something else is no longer recorded as UAV 1's
        v1.set_mission(missions[2].wire_items())
        assert main(["upload", str(out), "--connect", v1.url, "--uav", "1", "--verify-only", "--timeout", "5", "-q"]) == 1
    assert recorded_sysids(read_vehicles(out, "ardupilot")) == {2: 2}
    capsys.readouterr()


def test_recorded_mapping_is_followed_and_names_its_reason():
    """assign_targets with a recorded mapping: the recorded sysid on whichever link it is heard, the reason given;
    sysid_map still wins; a recorded sysid heard nowhere is refused (never the own-link rule)."""
    from uavplan.errors import LinkError
    from uavplan.link import assign_targets, connect

    with MockAutopilot(firmware="ardupilot", sysid=7) as a, MockAutopilot(firmware="ardupilot", sysid=8) as b:
        links = {a.url: connect(a.url), b.url: connect(b.url)}
        try:
            # the links in the other order: without the record, the own-link rule would send UAV 1 to sysid 8
            plain = assign_targets([(1, b.url), (2, a.url)], links, timeout_s=5, settle_s=0.3)
            assert [(t.uav_id, t.sysid) for t in plain] == [(1, 8), (2, 7)]
            ts = assign_targets([(1, b.url), (2, a.url)], links, recorded={1: 7, 2: 8}, recorded_reason="as uploaded (x)")
            assert [(t.uav_id, t.sysid, t.url) for t in ts] == [(1, 7, a.url), (2, 8, b.url)]
            assert ts[0].reason == f"as uploaded (x), heard on {a.url} (not on {b.url}, the link given for it)"
            ts = assign_targets([(1, a.url), (2, b.url)], links, {1: 7}, recorded={1: 8, 2: 8}, recorded_reason="rec")
            assert [(t.sysid, t.reason) for t in ts] == [(7, "sysid_map"), (8, "rec")]
            with pytest.raises(LinkError, match=r"UAV 1: no vehicle with sysid 9 \(rec\) on any link given"):
                assign_targets([(1, a.url)], links, recorded={1: 9}, recorded_reason="rec", timeout_s=1, settle_s=0.3)
        finally:
            for link in links.values():
                link.close()
