"""Plots an operator reads (issue 12): visiting order, failing sites, names, labelled timelines, 200 sites."""

from __future__ import annotations

import math

from uavplan.plan import build_plan
from uavplan.report import allocation_figure, plot_allocation, plot_timelines, timelines_figure
from uavplan.scenario import scenario_from_dict
from uavplan.simulate import simulate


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
