"""The report's figures and Markdown, and the PNG plots an operator reads (visiting order, failing sites,
names, labelled timelines, 200 sites)."""

from __future__ import annotations

import math

import pytest

from uavplan.planning.plan import build_plan
from uavplan.analysis.report import (
    PLOT_FILES,
    allocation_figure,
    plot_allocation,
    plot_history,
    plot_revisits,
    plot_timelines,
    render_plots,
    report_data,
    report_markdown,
    timelines_figure,
    write_plots,
)
from uavplan.model.scenario import scenario_from_dict
from uavplan.analysis.simulate import simulate


PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def tiny_feasible_plan(tiny_scenario):
    return build_plan(tiny_scenario, [((1, 2, 3), (1, 2, 3, 1))], seed=0, algorithm="hand", history=[3.0, 1.0, math.inf, 0.5])


@pytest.fixture(scope="module")
def tiny_late_plan(tiny_scenario):
    # docs/MODEL.md §6 row 2: node 1 late
    return build_plan(tiny_scenario, [((1, 2, 3), (1, 3, 2, 3))], seed=0, algorithm="hand")


@pytest.fixture(scope="module")
def p15_two_uav_plan(p15_scenario):
    """Two UAVs over paper-15 (hand-split), steps 12."""
    ids = list(p15_scenario.node_ids)
    a, b = ids[::2], ids[1::2]
    r = lambda g: tuple(g[k % len(g)] for k in range(10))  # noqa: E731
    return build_plan(p15_scenario, [(tuple(a), r(a)), (tuple(b), r(b))], seed=0, algorithm="hand", steps=12)


def test_report_data_per_uav_figures(tiny_scenario, tiny_feasible_plan):
    """Per UAV: nodes, S, C, min V, slack and feasibility come from the plan and the simulation."""
    sim = simulate(tiny_feasible_plan, tiny_scenario, cycles=5)
    d = report_data(tiny_feasible_plan, tiny_scenario, sim)
    (u,) = d["uavs"]
    assert u["nodes"] == [1, 2, 3] and u["flight_time_s"] == pytest.approx(180.0)
    assert u["difficulty"] == pytest.approx(0.754578, abs=1e-6)
    assert u["min_waiting_factor"] == pytest.approx(3.0, abs=1e-6)
    assert u["slack_s"] == pytest.approx(40.0) and u["feasible"] is True
    fl = d["fleet"]
    assert fl["max_deviation"] == 0.0 and fl["max_difficulty"] == pytest.approx(0.754578, abs=1e-6)
    assert fl["timing_model"] == "paper" and "dwell_s" in fl["timing"]
    assert d["failures"] == [] and d["simulation"]["violations"] == 0


def test_report_lists_failures_of_an_infeasible_plan(tiny_scenario, tiny_late_plan):
    """An infeasible plan's report says INFEASIBLE and lists node 1's missed period with its overdue."""
    d = report_data(tiny_late_plan, tiny_scenario)
    assert [f["node"] for f in d["failures"]] == [1]
    assert d["failures"][0]["overdue_s"] == pytest.approx(10.0)
    md = report_markdown(d)
    assert "INFEASIBLE" in md and "node 1 period" in md and "**NO**" in md


def test_markdown_has_one_row_per_uav_and_the_fleet_figures(p15_scenario, p15_two_uav_plan):
    """The Markdown has a row per UAV, the fleet's max deviation / max difficulty and the timing model."""
    d = report_data(p15_two_uav_plan, p15_scenario, simulate(p15_two_uav_plan, p15_scenario, cycles=3))
    md = report_markdown(d)
    section = md.split("## UAVs")[1].split("## Failures")[0]
    rows = [ln for ln in section.splitlines() if ln.startswith("| 1 |") or ln.startswith("| 2 |")]
    assert len(rows) == 2
    assert "max deviation C_max − C_min" in md and "max difficulty C_max" in md
    assert f"{d['fleet']['max_deviation']:.4f}" in md
    assert "## Timing model: paper" in md


def test_each_plot_is_a_png(tiny_scenario, tiny_feasible_plan, tiny_late_plan, p15_scenario, p15_two_uav_plan):
    """Every plot renders to PNG bytes, for feasible and infeasible plans, with and without history."""
    for plan, scen in ((tiny_feasible_plan, tiny_scenario), (tiny_late_plan, tiny_scenario), (p15_two_uav_plan, p15_scenario)):
        sim = simulate(plan, scen, cycles=4)
        for png in (
            plot_allocation(plan, scen),
            plot_revisits(plan, scen, sim),
            plot_history(plan),
            plot_timelines(plan, scen, sim),
        ):
            assert png.startswith(PNG) and len(png) > 5000


def test_write_plots_writes_the_four_files(tmp_path, tiny_scenario, tiny_feasible_plan):
    """write_plots writes allocation/revisits/history/timelines.png and nothing else (no temp files)."""
    sim = simulate(tiny_feasible_plan, tiny_scenario, cycles=3)
    written = write_plots(render_plots(tiny_feasible_plan, tiny_scenario, sim), tmp_path / "plots")
    assert sorted(p.name for p in written) == sorted(PLOT_FILES)
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == sorted(PLOT_FILES)


def test_import_does_not_select_a_matplotlib_backend():
    """Importing uavplan.analysis.report does not import matplotlib (the backend is chosen inside the plot functions)."""
    import subprocess
    import sys

    code = "import sys, uavplan.analysis.report, uavplan.analysis.simulate; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def _scenario(n: int, uavs: int, names: bool, period_s: float = 4000.0):
    """n sites on a spiral around the base, optionally named."""
    nodes = []
    for i in range(1, n + 1):
        r = 200 + 25 * i
        a = 2.4 * i
        node = {"id": i, "x_m": r * math.cos(a), "y_m": r * math.sin(a), "period_s": period_s}
        if names:
            node["name"] = f"panel {i:03d}"
        nodes.append(node)
    share = math.ceil(n / uavs)
    return scenario_from_dict(
        {
            "name": f"farm-{n}",
            "base": {"lat": -35.363261, "lon": 149.165230},
            "fleet": {"uavs": uavs, "speed_mps": 10.0, "swap_s": 60.0, "steps": share + 2, "timing": "paper"},
            "nodes": nodes,
        }
    )


def _plan(scen, uavs: int):
    ids = list(scen.node_ids)
    share = math.ceil(len(ids) / uavs)
    parts = [tuple(ids[k * share : (k + 1) * share]) for k in range(uavs)]
    routes = [p + p[:1] * (share - len(p)) for p in parts]
    return build_plan(scen, list(zip(parts, routes)), seed=0, algorithm="given")


def _texts(fig, gid: str | None = None) -> list[str]:
    return [t.get_text() for ax in fig.axes for t in ax.texts if gid is None or t.get_gid() == gid]


def test_allocation_shows_visiting_order_names_and_failing_sites():
    """allocation: a numbered step per leg and arrows, sites labelled by name, failing sites ringed and in the legend."""
    scen = _scenario(12, 2, names=True, period_s=450.0)
    plan = _plan(scen, 2)
    assert not plan.feasible
    fig = allocation_figure(plan, scen)
    ax = fig.axes[0]
    steps = _texts(fig, "step")
    assert sorted(int(s) for s in steps) == sorted(list(range(1, 8)) * 2)  # K - 1 = 7 legs per UAV
    assert any(type(c).__name__ == "Quiver" for c in ax.collections)  # arrows along the legs
    assert any(t.startswith("panel 001") for t in _texts(fig, "site"))
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(t.startswith("misses its period") for t in legend)


def test_timelines_label_each_site_and_mark_violations():
    """timelines: every site's line is named in its UAV's legend, and each violation is marked with a red x."""
    scen = _scenario(12, 2, names=True, period_s=450.0)
    plan = _plan(scen, 2)
    sim = simulate(plan, scen, cycles=3)
    assert sim.violations
    fig = timelines_figure(plan, scen, sim)
    for ax, u in zip(fig.axes, plan.uavs):
        legend = {t.get_text() for t in ax.get_legend().get_texts()}
        assert {f"panel {n:03d}" for n in u.nodes} <= legend
    assert any(lbl.startswith("overdue") for ax in fig.axes for lbl in (t.get_text() for t in ax.get_legend().get_texts()))
    assert _texts(fig, "violation")


def test_both_plots_stay_readable_at_200_sites():
    """200 sites / 4 UAVs: the map grows, drops step numbers, labels only failing sites; timelines label the tightest 3 per UAV."""
    scen = _scenario(200, 4, names=False)
    plan = _plan(scen, 4)
    sim = simulate(plan, scen, cycles=2)
    fig = allocation_figure(plan, scen, sim)
    late = {f.node for f in plan.failures if f.node is not None} | {v.node for v in sim.violations}
    assert late and fig.get_size_inches()[0] > 9 and not _texts(fig, "step")
    assert len(_texts(fig, "site")) == min(len(late), 40)  # labels for the worst failing sites only
    tfig = timelines_figure(plan, scen, sim)
    for ax in tfig.axes:
        assert ax.get_legend() is None and len([t for t in ax.texts if t.get_gid() == "site"]) == 3
    assert plot_allocation(plan, scen, sim).startswith(b"\x89PNG") and plot_timelines(plan, scen, sim).startswith(b"\x89PNG")


def test_timeline_lines_of_one_uav_can_be_told_apart():
    """Field trial: the timeline colours could not be told apart. Within a panel no two site lines share both colour and
    line style (up to 40 sites), and sites next to each other differ in colour."""
    scen = _scenario(12, 2, names=True, period_s=450.0)
    plan = _plan(scen, 2)
    fig = timelines_figure(plan, scen, simulate(plan, scen, cycles=2))
    for ax, u in zip(fig.axes, plan.uavs):
        lines = [ln for ln in ax.get_lines() if ln.get_label().startswith("panel")]
        styles = [(ln.get_color(), ln.get_linestyle()) for ln in lines]
        assert len(lines) == len(u.nodes) and len(set(styles)) == len(styles)
        assert all(a[0] != b[0] for a, b in zip(styles, styles[1:]))
    from uavplan.analysis.report import timeline_style

    assert len({timeline_style(j) for j in range(40)}) == 40
