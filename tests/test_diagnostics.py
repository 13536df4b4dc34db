"""Diagnostics that name the cause (issue 12): each message and exit code is checked."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from uavplan.cli import main
from uavplan.plan import build_plan, save_plan
from uavplan.scenario import load_scenario

from tests.helpers import DATA, MISSIONS, QUICK_PLANNER as FAST, ROOT


def _csv_plan(tmp_path: Path) -> Path:
    """good-csv.toml + good.csv copied to tmp and planned by hand (route 1,2,3,1); returns plan.json."""
    shutil.copy(DATA / "good-csv.toml", tmp_path / "s.toml")
    shutil.copy(DATA / "good.csv", tmp_path / "good.csv")
    scen = load_scenario(tmp_path / "s.toml")
    plan = build_plan(scen, [((1, 2, 3), (1, 2, 3, 1))], seed=0, algorithm="manual")
    return save_plan(plan, tmp_path / "out" / "plan.json")


def test_changed_csv_is_named_not_the_toml(tmp_path, capsys):
    """A plan refused because its CSV changed names the CSV, not the scenario TOML (exit 2)."""
    plan = _csv_plan(tmp_path)
    csv = tmp_path / "good.csv"
    csv.write_text(csv.read_text().replace("1,200,", "1,210,"))
    assert main(["report", str(plan), "-q"]) == 2
    err = capsys.readouterr().err
    assert "good.csv" in err and "changed since" in err and "s.toml" not in err


def test_comment_only_edit_keeps_the_plan_valid(tmp_path, capsys):
    """Comments and blank lines added to the TOML do not invalidate its plan (the values are hashed)."""
    plan = _csv_plan(tmp_path)
    before = main(["report", str(plan), "-q"])
    toml = tmp_path / "s.toml"
    toml.write_text("# farm north, checked by J.\n\n" + toml.read_text().replace("steps = 6", "steps = 6   # K\n"))
    capsys.readouterr()
    assert main(["report", str(plan), "-q"]) == before != 2
    assert "error:" not in capsys.readouterr().err


def test_value_edit_of_the_toml_is_refused_naming_it(tmp_path, capsys):
    """Any value edit of the TOML (here the swap time) is still refused, naming the TOML."""
    plan = _csv_plan(tmp_path)
    toml = tmp_path / "s.toml"
    toml.write_text(toml.read_text().replace("swap_s = 30.0", "swap_s = 31.0"))
    assert main(["report", str(plan), "-q"]) == 2
    err = capsys.readouterr().err
    assert "s.toml" in err and "changed since" in err and "good.csv" not in err


def test_plan_made_before_the_values_hash_still_loads(tmp_path, capsys):
    """A plan.json that recorded the old bytes hash (and no file list) loads while its files are unchanged."""
    plan = _csv_plan(tmp_path)
    d = json.loads(plan.read_text())
    d["scenario"].pop("files")
    d["scenario"]["sha256"] = load_scenario(tmp_path / "s.toml").legacy_hash
    plan.write_text(json.dumps(d))
    assert main(["report", str(plan), "-q"]) != 2
    assert "error:" not in capsys.readouterr().err


# --------------------------------------------------------------------------- CSV / GeoJSON sites

SITES = [
    (1, "pump house", -35.3581, 149.1702, 1300),
    (2, "north gate", -35.3544, 149.1655, 1500),
    (3, "tank 2", -35.3610, 149.1760, 1400),
]
TOML = """name = "farm"
nodes = "{nodes}"
[base]
lat = -35.363261
lon = 149.165230
[fleet]
uavs = 1
speed_mps = 10.0
swap_s = 60.0
steps = 6
"""


def _sites(tmp_path: Path, header: str, rows: list[str], name: str = "sites.csv") -> Path:
    (tmp_path / name).write_text(header + "\n" + "\n".join(rows) + "\n")
    p = tmp_path / "farm.toml"
    p.write_text(TOML.format(nodes=name))
    return p


def test_csv_missing_column_says_column_missing_from_the_header(tmp_path, capsys):
    """A header without period_s (here 'period'): exit 2, 'column missing from the header', and the likely column."""
    p = _sites(tmp_path, "id,name,lat,lon,period", [f"{i},{n},{la},{lo},{T}" for i, n, la, lo, T in SITES])
    assert main(["validate", str(p)]) == 2
    err = capsys.readouterr().err
    assert "sites.csv" in err and "column missing from the header: period_s" in err and "'period'" in err


def test_csv_semicolon_separated_is_read(tmp_path, capsys):
    """A ';'-separated export (spreadsheets in many locales) reads as the same sites as the ','-separated file."""
    rows = [f"{i};{n};{la};{lo};{T}" for i, n, la, lo, T in SITES]
    scen = load_scenario(_sites(tmp_path, "id;name;lat;lon;period_s", rows))
    assert [(n.id, n.name, n.lat, n.lon, n.period_s) for n in scen.nodes] == [
        (i, n, la, lo, float(T)) for i, n, la, lo, T in SITES
    ]


def test_csv_semicolon_with_decimal_commas_gets_a_hint(tmp_path, capsys):
    """'-35,3581' in a ';' file: exit 2 and a hint about the decimal comma."""
    rows = [f"{i};{n};{str(la).replace('.', ',')};{str(lo).replace('.', ',')};{T}" for i, n, la, lo, T in SITES]
    assert main(["validate", str(_sites(tmp_path, "id;name;lat;lon;period_s", rows))]) == 2
    assert "decimal comma" in capsys.readouterr().err


def test_csv_extra_columns_are_warned_about_and_ignored(tmp_path, capsys):
    """Extra columns (elevation, notes): validate passes (exit 0) with one warning naming them."""
    rows = [f"{i},{n},{la},{lo},{T},580,ok" for i, n, la, lo, T in SITES]
    assert main(["validate", str(_sites(tmp_path, "id,name,lat,lon,period_s,elevation,notes", rows))]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "'elevation'" in err and "'notes'" in err and "ignoring" in err


def test_geojson_extra_properties_are_warned_about_and_ignored(tmp_path, capsys):
    """A GIS export with extra properties (fid, layer): validate passes with a warning naming them."""
    feats = [
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [lo, la]},
            "properties": {"id": i, "name": n, "period_s": T, "fid": i * 10, "layer": "sites"},
        }
        for i, n, la, lo, T in SITES
    ]
    (tmp_path / "sites.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    (tmp_path / "farm.toml").write_text(TOML.format(nodes="sites.geojson"))
    assert main(["validate", str(tmp_path / "farm.toml")]) == 0
    err = capsys.readouterr().err
    assert "'fid'" in err and "'layer'" in err and "ignoring" in err


# --------------------------------------------------------------------------- lat/lon swapped

EUROPE = [(1, 47.3770, 8.5420), (2, 47.3790, 8.5460), (3, 47.3750, 8.5480)]


def _ll_scenario(tmp_path: Path, base: tuple[float, float], sites) -> Path:
    text = (
        f'name = "ll"\n[base]\nlat = {base[0]}\nlon = {base[1]}\n[fleet]\nuavs = 1\nspeed_mps = 10.0\nswap_s = 30.0\nsteps = 6\n'
    )
    for i, la, lo in sites:
        text += f"[[nodes]]\nid = {i}\nlat = {la}\nlon = {lo}\nperiod_s = 1500\n"
    p = tmp_path / "ll.toml"
    p.write_text(text)
    return p


def test_swapped_node_thousands_of_km_away_says_lat_lon_swapped(tmp_path, capsys):
    """One site with lat and lon exchanged (both in range, 4000 km away): exit 2, that node, 'lat/lon swapped?'."""
    sites = [EUROPE[0], EUROPE[1], (3, 8.5480, 47.3750)]
    assert main(["validate", str(_ll_scenario(tmp_path, (47.3765, 8.5440), sites))]) == 2
    err = capsys.readouterr().err
    assert "node 3" in err and "lat/lon swapped?" in err and "[base]" not in err


def test_swapped_base_is_pointed_at(tmp_path, capsys):
    """The base with lat and lon exchanged: every site is far away, so the message points at [base], 'lat/lon swapped?'."""
    assert main(["validate", str(_ll_scenario(tmp_path, (8.5440, 47.3765), EUROPE))]) == 2
    err = capsys.readouterr().err
    assert "[base]" in err and "lat/lon swapped?" in err and "lat = 47.3765, lon = 8.544" in err


def test_swapped_base_out_of_range_says_lat_lon_swapped(tmp_path, capsys):
    """A base lat of 149 (Canberra's lon): the range error adds 'lat/lon swapped?'."""
    assert main(["validate", str(_ll_scenario(tmp_path, (149.16523, -35.363261), [(1, -35.3581, 149.1702)]))]) == 2
    err = capsys.readouterr().err
    assert "[base] lat must be in [-90, 90]" in err and "lat/lon swapped?" in err


# --------------------------------------------------------------------------- link hints (CLI layer)


@pytest.fixture
def tiny_export(tmp_path):
    """A feasible 1-UAV PX4 export of tiny.toml."""
    from uavplan.formats import export_plan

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


# --------------------------------------------------------------------------- Ctrl-C, broken pipe


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc to see the worker processes")
def test_ctrl_c_during_plan_prints_one_line_and_no_worker_traceback(tmp_path):
    """SIGINT to the whole process group while 2 planner workers run: exit 130, one 'error: interrupted' line."""
    import os
    import signal
    import subprocess
    import sys
    import time

    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "uavplan",
            "plan",
            str(MISSIONS / "paper-43.toml"),
            "-o",
            str(tmp_path / "o"),
            "--workers",
            "2",
            "--no-export",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    try:
        for _ in range(600):  # until the worker pool exists (bounded: at most ~60 s)
            if len(_children(proc.pid)) >= 2 or proc.poll() is not None:
                break
            time.sleep(0.1)
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.3)  # let the workers start their first job
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130
    assert err.strip().splitlines() == ["error: interrupted (Ctrl-C)"], err
    assert not (tmp_path / "o" / "plan.json").exists()


def test_broken_pipe_exits_quietly(tmp_path):
    """stdout closed by the reader (`validate … | head -3`): no traceback, no message, exit 141."""
    import os
    import subprocess
    import sys

    r, w = os.pipe()
    os.close(r)
    try:
        res = subprocess.run(
            [sys.executable, "-m", "uavplan", "validate", str(MISSIONS / "paper-43.toml")],
            stdout=w,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
        )
    finally:
        os.close(w)
    assert res.stderr == "" and res.returncode == 141


# --------------------------------------------------------------------------- replan hints


@pytest.fixture(scope="module")
def p15_three(tmp_path_factory):
    """paper-15 planned for 3 UAVs (feasible at K = 22)."""
    d = tmp_path_factory.mktemp("r15")
    assert main(["plan", str(MISSIONS / "paper-15.toml"), "-o", str(d / "o"), "--uavs", "3", "--no-export", "-q"] + FAST) == 0
    return d / "o" / "plan.json"


def test_replan_that_cannot_fit_says_what_would(p15_three, tmp_path, capsys):
    """Losing 2 of 3 UAVs: exit 1, a hint with --steps N and what it gives, and one naming the UAV to keep and what that gives."""
    rc = main(["replan", str(p15_three), "--lost", "2,3", "-o", str(tmp_path / "r"), "--no-export", "-q"] + FAST)
    err = capsys.readouterr().err
    assert rc == 1
    steps_hint = [ln for ln in err.splitlines() if ln.startswith("hint: more steps")]
    assert steps_hint and "--steps " in steps_hint[0] and "would" in steps_hint[0]
    assert "hint: more UAVs: keeping UAV 3 flying, the fleet would meet every period" in err


def test_replan_steps_option_tries_more_steps_without_editing_the_scenario(p15_three, tmp_path, capsys):
    """replan --steps K plans the survivors with K steps (recorded in plan.json); the scenario file is untouched."""
    import json

    before = (MISSIONS / "paper-15.toml").read_bytes()
    rc = main(["replan", str(p15_three), "--lost", "3", "-o", str(tmp_path / "r"), "--no-export", "-q", "--steps", "26"] + FAST)
    assert rc in (0, 1)
    assert json.loads((tmp_path / "r" / "plan.json").read_text())["steps"] == 26
    assert (MISSIONS / "paper-15.toml").read_bytes() == before


def test_replan_too_few_steps_says_how_many(p15_three, tmp_path, capsys):
    """One survivor cannot carry 15 sites in 10 steps: exit 1 and the message names --steps 17."""
    rc = main(["replan", str(p15_three), "--lost", "2,3", "-o", str(tmp_path / "r"), "--steps", "10"] + FAST)
    assert rc == 1 and "try --steps 17" in capsys.readouterr().err
