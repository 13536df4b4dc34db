"""Scenario loading: the validation table, node files (CSV, GeoJSON), warnings, lat/lon mix-ups, bundled missions."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

from uavplan.cli import main
from uavplan.errors import ScenarioError
from uavplan.model.scenario import load_scenario, scenario_from_dict

from tests.helpers import DATA, MISSIONS


# file under tests/data -> fragments the message must contain (what, where, which value)
BROKEN = [
    ("missing-fleet.toml", ["missing-fleet.toml", "missing [fleet]"]),
    ("missing-key.toml", ["[fleet]", "missing key 'swap_s'"]),
    ("mistyped-key.toml", ["[fleet]", "uavs must be an integer", "'two'"]),
    ("unknown-key.toml", ["[fleet]", "unknown key 'sped_mps'"]),
    ("unknown-top-key.toml", ["unknown key 'nodez'"]),
    ("speed-nonpositive.toml", ["speed_mps must be > 0", "0.0"]),
    ("period-nonpositive.toml", ["node 1", "period_s must be > 0", "-5"]),
    ("steps-nonpositive.toml", ["steps must be > 2", "got 0"]),
    ("uavs-nonpositive.toml", ["uavs must be > 0", "got 0"]),
    ("duplicate-id.toml", ["duplicate node id 1", "#2"]),
    ("lat-out-of-range.toml", ["node 1", "lat must be in [-90, 90]", "95.0"]),
    ("base-lon-out-of-range.toml", ["[base]", "lon must be in [-180, 180]", "190.0"]),
    ("nan-value.toml", ["node 1", "x_m must be finite", "nan"]),
    ("inf-value.toml", ["[fleet]", "speed_mps must be finite", "inf"]),
    ("node-too-far.toml", ["node 1", "60.0 km", "50 km"]),
    ("steps-too-small.toml", ["steps = 3 is too small", "needs steps >= 4"]),
    ("more-uavs-than-nodes.toml", ["more UAVs (3) than nodes (2)"]),
    ("too-many-uavs-for-steps.toml", ["2 UAVs need at least 4 nodes", "steps = 6", "there are 3 nodes"]),
    ("unservable-node.toml", ["node 1 can never be served", "500 s", "630.0 s"]),
    ("broken-toml.toml", ["invalid TOML", "line 1"]),
    ("node-missing-position.toml", ["node 1", "missing position"]),
    ("node-at-base.toml", ["node 1", "at the base"]),
    ("csv-missing-file.toml", ["nowhere.csv", "not found"]),
    ("csv-bad-number.toml", ["bad-number.csv", "line 3", "period_s must be a number", "'abc'"]),
    ("geojson-not-point.toml", ["not-point.geojson", "feature 0", "Point", "LineString"]),
]


@pytest.mark.parametrize("name,fragments", BROKEN, ids=[b[0] for b in BROKEN])
def test_broken_file_is_refused_with_a_precise_message(name, fragments):
    """Each validation rule refuses its broken file, naming the file, the key or node and the value."""
    with pytest.raises(ScenarioError) as exc:
        load_scenario(DATA / name)
    msg = str(exc.value)
    assert name in msg or any(f in msg for f in ("bad-number.csv", "not-point.geojson")), msg
    for frag in fragments:
        assert frag in msg, (frag, msg)


def test_every_broken_file_in_tests_data_is_covered():
    """No file under tests/data/ escapes the validation table (each rule has its file, each file a rule)."""
    listed = {b[0] for b in BROKEN}
    on_disk = {p.name for p in DATA.glob("*.toml") if not p.name.startswith(("good-", "odd-"))}
    assert on_disk == listed


def test_missing_scenario_file_is_a_scenario_error(tmp_path):
    """A path that does not exist is reported as such, not as a traceback."""
    with pytest.raises(ScenarioError, match="no such file"):
        load_scenario(tmp_path / "nope.toml")


def test_csv_and_geojson_nodes_equal_inline_nodes():
    """The same three nodes given inline, as CSV x/y and as GeoJSON lat/lon load to the same plane positions."""
    inline = load_scenario(MISSIONS / "tiny.toml")
    for name in ("good-csv.toml", "good-geojson.toml"):
        other = load_scenario(DATA / name)
        assert other.node_ids == inline.node_ids
        for a, b in zip(other.nodes, inline.nodes):
            assert a.period_s == b.period_s
            assert a.x_m == pytest.approx(b.x_m, abs=1e-6)
            assert a.y_m == pytest.approx(b.y_m, abs=1e-6)


def test_odd_but_legal_input_warns():
    """Cruise altitude above 120 m and a period under a minute load, with a warning for each."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scen = load_scenario(DATA / "odd-warnings.toml")
    texts = [str(w.message) for w in caught]
    assert scen.fleet.altitude_m == 150.0
    assert any("above 120 m" in t for t in texts), texts
    assert any("shorter than a minute" in t for t in texts), texts


def test_stray_nodes_key_inside_a_table_is_explained():
    """`nodes = "x.csv"` written after [fleet] (TOML puts it inside) gets a message saying why."""
    data = {
        "base": {"lat": 0.0, "lon": 0.0},
        "fleet": {"uavs": 1, "speed_mps": 10.0, "swap_s": 0.0, "steps": 4, "nodes": "x.csv"},
    }
    with pytest.raises(ScenarioError, match=r"\[fleet\] has a key 'nodes'.*before the first"):
        scenario_from_dict(data)


def test_planner_defaults_are_the_papers():
    """Omitted [planner] keys take the paper's values (docs/MODEL.md §1, §7, §8)."""
    scen = load_scenario(DATA / "good-csv.toml")
    p = scen.planner
    assert (p.beta, p.gamma1, p.gamma2) == (0.007, 0.001, 1000.0)
    assert (p.pop_size, p.generations) == (1000, 100)
    assert (p.omega0, p.p, p.epsilon, p.max_iter2) == (10.0, 5.0, 0.5, 10)


def test_bool_is_not_a_number():
    """`speed_mps = true` is a type error, not speed 1."""
    data = {
        "base": {"lat": 0.0, "lon": 0.0},
        "fleet": {"uavs": 1, "speed_mps": True, "swap_s": 0.0, "steps": 4},
        "nodes": [{"id": 1, "x_m": 10.0, "y_m": 0.0, "period_s": 100}],
    }
    with pytest.raises(ScenarioError, match="speed_mps must be a number"):
        scenario_from_dict(data)


@pytest.mark.parametrize("path", sorted(MISSIONS.glob("*.toml")), ids=lambda p: p.name)
def test_bundled_missions_load(path):
    """Every bundled mission loads without error or warning and records its file hash."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scen = load_scenario(path)
    assert scen.nodes and len(scen.source_hash) == 64


def test_paper_missions_follow_the_paper():
    """paper-15 has Table III's periods; paper-43 has 43 nodes, 3 UAVs, K = 30, periods 1300–1500 s."""
    p15 = load_scenario(MISSIONS / "paper-15.toml")
    table3 = {1300: {1, 5, 8}, 1400: {2, 3, 4, 6, 10, 11, 15}, 1500: {7, 9, 12, 13, 14}}
    for T, ids in table3.items():
        assert {n.id for n in p15.nodes if n.period_s == T} == ids
    p43 = load_scenario(MISSIONS / "paper-43.toml")
    assert len(p43.nodes) == 43 and p43.fleet.uavs == 3 and p43.fleet.steps == 30
    assert all(1300 <= n.period_s <= 1500 for n in p43.nodes)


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


def test_every_bad_csv_row_is_reported_in_one_run(tmp_path):
    """Field trial: a CSV with several bad rows was fixed one row per run. Every bad row is now named at once
    (its line, the column and the value), parse errors and validation errors alike, each on a line of its own."""
    from uavplan.errors import ScenarioError

    (tmp_path / "sites.csv").write_text(
        "id,period_s,x_m,y_m\n1,900,100,0\n2,nine hundred,200,0\n3,900,300,0\n4,-5,400,0\n5,900,5.5.5,0\n1,900,600,0\n"
    )
    (tmp_path / "s.toml").write_text(
        'nodes = "sites.csv"\n[base]\nlat = -35.36\nlon = 149.16\n[fleet]\nuavs = 1\nspeed_mps = 10\nswap_s = 60\nsteps = 8\n'
    )
    with pytest.raises(ScenarioError) as exc:
        load_scenario(tmp_path / "s.toml")
    text = str(exc.value)
    assert "line 3: period_s must be a number, got 'nine hundred'" in text
    assert "line 6: x_m must be a number, got '5.5.5'" in text
    assert text.count("\n") >= 2  # both parse errors, each on its own line
    # the file's rows that parse are then validated together: a negative period and a duplicate id, both named
    (tmp_path / "sites.csv").write_text("id,period_s,x_m,y_m\n1,900,100,0\n2,900,200,0\n4,-5,400,0\n1,900,600,0\n")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(tmp_path / "s.toml")
    text = str(exc.value)
    assert "line 4 (node 4): period_s must be > 0, got -5" in text and "line 5 (node 1): duplicate node id 1" in text
    assert "2 bad rows in all" in text
