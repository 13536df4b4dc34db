"""Several bases and UAVs that differ (issue 27) in the report and the plots: every base drawn and named, each UAV's
route from its own base in its colour, the report's aircraft and per-base tables (tests/data/good-two-bases.toml)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.colors import to_hex

from uavplan.analysis.report import allocation_figure, report_data, report_markdown, timelines_figure
from uavplan.analysis.simulate import simulate

from tests.helpers import MISSIONS

SOUTH = (-35.3672, 149.1650)


@pytest.fixture(scope="module")
def figure(two_bases):
    plan, scen = two_bases
    return allocation_figure(plan, scen)


def _gid(ax, gid: str):
    return [c for c in ax.collections if c.get_gid() == gid]


def test_the_plan_flies_each_base_s_sites_from_it(two_bases):
    plan, scen = two_bases
    assert [(u.id, scen.base_of(u.id).id) for u in plan.uavs] == [(1, "north"), (2, "north"), (3, "south")]
    assert sorted(plan.uav(3).nodes) == [4, 5, 6]  # the sites 3 km south, flown from the south base


def test_every_base_is_drawn_where_it_is_and_named(two_bases, figure):
    plan, scen = two_bases
    ax = figure.axes[0]
    bases = _gid(ax, "base")
    assert len(bases) == 2
    got = np.vstack([c.get_offsets() for c in bases])
    south = scen.base_xy(scen.base_named("south"))
    np.testing.assert_allclose(got, [[0.0, 0.0], south], atol=1e-6)
    assert south[1] == pytest.approx(-2995.6, abs=1.0)  # 0.027° of latitude south
    names = sorted((t.get_text(), t.xy) for t in ax.texts if t.get_gid() == "base-name")
    assert [n for n, _ in names] == ["north", "south"]
    np.testing.assert_allclose([xy for _, xy in names], [[0.0, 0.0], south], atol=1e-6)


def test_each_base_is_ringed_in_the_colours_of_its_uavs(two_bases, figure):
    plan, scen = two_bases
    ax = figure.axes[0]
    rings: dict[tuple[float, float], list[str]] = {}
    for c in _gid(ax, "base-ring"):
        (x, y) = c.get_offsets()[0]
        rings.setdefault((round(float(x)), round(float(y))), []).append(to_hex(c.get_edgecolor()[0]).upper())
    sx, sy = scen.base_xy(scen.base_named("south"))
    assert rings == {(0, 0): ["#0072B2", "#E69F00"], (round(sx), round(sy)): ["#009E73"]}  # UAVs 1, 2 | UAV 3
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert [t.split(":")[0] for t in legend if t.startswith("UAV")] == ["UAV 1 (north)", "UAV 2 (north)", "UAV 3 (south)"]
    assert "east (m from base 'north')" == ax.get_xlabel()


def test_each_route_starts_and_ends_at_its_own_base_in_its_colour(two_bases, figure):
    plan, scen = two_bases
    ax = figure.axes[0]
    routes = [ln for ln in ax.lines if ln.get_gid() == "route"]
    assert len(routes) == 3
    for u, line in zip(plan.uavs, routes):
        xy = line.get_xydata()
        pad = np.asarray(scen.pad_xy(u.id))
        base = np.asarray(scen.base_xy(scen.base_of(u.id)))
        np.testing.assert_allclose(xy[0], pad, atol=1e-6)
        np.testing.assert_allclose(xy[-1], pad, atol=1e-6)
        assert np.hypot(*(pad - base)) < 20  # on its base's ring of pads
        assert to_hex(line.get_color()).upper() == ["#0072B2", "#E69F00", "#009E73"][u.id - 1]


def test_timelines_name_each_uav_s_base_and_swap(two_bases):
    plan, scen = two_bases
    fig = timelines_figure(plan, scen, simulate(plan, scen, cycles=3))
    titles = [ax.get_title(loc="left") for ax in fig.axes]
    assert titles[2].startswith("UAV 3 (south): 3 sites") and titles[2].endswith("swap 60 s")
    assert titles[0].endswith("swap 90 s")


def test_report_gives_each_uav_its_base_speed_endurance_and_swap(two_bases):
    plan, scen = two_bases
    sim = simulate(plan, scen, cycles=5)
    data = report_data(plan, scen, sim)
    u3 = data["uavs"][2]
    assert (u3["id"], u3["base"], u3["speed_mps"], u3["endurance_s"], u3["swap_s"]) == (3, "south", 8.0, 900.0, 60.0)
    assert u3["loop_period_s"] == pytest.approx(u3["flight_time_s"] + 60.0)  # its base's swap, not north's 90 s
    assert data["uavs"][1]["endurance_s"] is None and data["uavs"][1]["speed_mps"] == 10.0
    fl = data["fleet"]
    assert fl["speed_mps"] is None and fl["speed_range_mps"] == [8.0, 12.0]
    assert fl["swap_s"] is None and fl["swap_range_s"] == [60.0, 90.0]
    md = report_markdown(data)
    assert "| speed / swap time | 8-12 m/s (per UAV) / 60-90 s (per base) |" in md
    assert "| 3 | south | 8 | 900 | 60 | 3 |" in md
    assert "| 2 | north | 10 | – | 90 | " in md
    assert "| bases | 2: north (UAVs 1, 2), south (UAV 3) |" in md


def test_report_summarises_each_base(two_bases):
    plan, scen = two_bases
    data = report_data(plan, scen, simulate(plan, scen, cycles=5))
    north, south = data["bases"]
    slack = {u["id"]: u["slack_s"] for u in data["uavs"]}
    assert (north["id"], north["uavs"], north["max_uavs"], north["swap_s"]) == ("north", [1, 2], 3, 90.0)
    assert north["sites"] == sorted(plan.uav(1).nodes + plan.uav(2).nodes)
    assert north["worst_slack_s"] == min(slack[1], slack[2])
    assert (south["id"], south["uavs"], south["sites"], south["worst_slack_s"]) == ("south", [3], [4, 5, 6], slack[3])
    assert (south["lat"], south["lon"]) == SOUTH and south["max_uavs"] is None
    md = report_markdown(data)
    assert "## Bases" in md
    assert f"| south | -35.3672000, 149.1650000 | – | 60 | 3 | 3: 4, 5, 6 | {slack[3]:.1f} (UAV 3) |" in md


def test_one_base_report_and_plot_are_as_before(tiny_plan, tiny_scenario):
    data = report_data(tiny_plan, tiny_scenario)
    assert "bases" not in data and "base" not in data["uavs"][0] and "speed_range_mps" not in data["fleet"]
    md = report_markdown(data)
    assert "## Bases" not in md and "| speed / swap time | 10 m/s / 30 s |" in md
    assert "| UAV | nodes | K | S (s) |" in md
    ax = allocation_figure(tiny_plan, tiny_scenario).axes[0]
    assert not _gid(ax, "base-ring") and not [t for t in ax.texts if t.get_gid() == "base-name"]
    assert ax.get_xlabel() == "east (m from base)"
    assert "base" in [t.get_text() for t in ax.get_legend().get_texts()]


def test_a_roster_at_one_base_still_names_it(tmp_path):
    """[[uavs]] without [[bases]]: one base (its id empty), each UAV its own speed; the report gives the speeds."""
    from uavplan.model.scenario import load_scenario
    from uavplan.planning.allocate import balance

    text = (MISSIONS / "tiny.toml").read_text()
    src = tmp_path / "roster.toml"
    src.write_text(text + "\n[[uavs]]\nid = 1\nspeed_mps = 7\n")
    scen = load_scenario(src)
    plan = balance(scen, seed=0, workers=1)
    data = report_data(plan, scen)
    assert data["uavs"][0]["speed_mps"] == 7.0 and data["fleet"]["speed_mps"] == 7.0
    assert "| speed / swap time | 7 m/s / 30 s |" in report_markdown(data)
