"""The airspace in `uavplan show` / report plots and report.md (issue 25): the zones, their margins, the rally
points, the routes along the corners they fly, and the report's count of the legs that fly around a zone."""

from __future__ import annotations

import numpy as np
import pytest

from uavplan.analysis.paths import detour_summary, route_legs_xy
from uavplan.analysis.report import allocation_figure, report_data, report_markdown

from tests.helpers import field_zones_plan


@pytest.fixture(scope="module")
def zones():
    return field_zones_plan()


@pytest.fixture(scope="module")
def zones_figure(zones):
    plan, scen = zones
    return allocation_figure(plan, scen)


def _patches(ax, gid):
    return [p for p in ax.patches if p.get_gid() == gid]


def _on_polyline(pt, line, tol=1e-6) -> bool:
    """True when ``pt`` lies on one of the segments of ``line`` (k, 2)."""
    for a, b in zip(line[:-1], line[1:]):
        d = b - a
        t = float(np.clip(np.dot(pt - a, d) / max(float(np.dot(d, d)), 1e-12), 0.0, 1.0))
        if np.hypot(*(a + t * d - pt)) < tol:
            return True
    return False


def test_zones_are_drawn_keep_out_filled_red_keep_in_outlined_green(zones, zones_figure):
    """Every zone is on the map: keep-out zones filled translucent red, the keep-in area a green outline without
    fill, each with its margin as a dashed outline outside a keep-out zone and inside the keep-in area."""
    plan, scen = zones
    ax = zones_figure.axes[0]
    drawn = _patches(ax, "zone")
    assert len(drawn) == len(scen.airspace.zones) == 3
    kinds = [z.kind for z in scen.airspace.zones]
    for p, kind in zip(drawn, kinds):
        r, g, b, a = p.get_facecolor()
        if kind == "keep-out":
            assert r > 0.7 and g < 0.3 and 0 < a < 0.5  # translucent red
        else:
            assert a == 0 and p.get_edgecolor()[1] > 0.5  # no fill, green edge
    margins = _patches(ax, "margin")
    assert len(margins) == 3 and {p.get_linestyle() for p in margins} == {"--"}
    for p, m, kind in zip(drawn, margins, kinds):
        inner, outer = (p, m) if kind == "keep-out" else (m, p)
        span = lambda q: np.ptp(q.get_xy()[:, 0])  # noqa: E731
        assert span(outer) > span(inner)  # the margin lies outside a keep-out zone, inside the keep-in area
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert {"keep-out zone", "keep-in area", "rally point"} <= set(legend)


def test_rally_points_are_triangles_where_they_are(zones, zones_figure):
    plan, scen = zones
    ax = zones_figure.axes[0]
    rally = [c for c in ax.collections if c.get_gid() == "rally"]
    assert len(rally) == 1
    r = scen.airspace.rally[0]
    assert np.allclose(rally[0].get_offsets(), [scen.plane.to_local(r.lat, r.lon)])
    assert len(rally[0].get_paths()[0].vertices) == 4  # a triangle (closed path)


def test_plotted_route_flies_through_the_corners(zones, zones_figure):
    """The route drawn is the one flown: pad, sites and every corner legs_for(...).corner_path gives, in order; one
    step number per leg (not per straight piece), each on its leg."""
    plan, scen = zones
    u = plan.uavs[0]
    ax = zones_figure.axes[0]
    (line,) = [ln for ln in ax.lines if ln.get_gid() == "route"]
    xy = np.column_stack(line.get_data())
    legs = scen.legs_for(u.route, uav_id=1)
    n = len(u.route) + 1
    corners = np.vstack([legs.corner_path(i, (i + 1) % n) for i in range(n)])
    assert len(corners), "FIELD_ZONES_ROUTE no longer flies around a zone: choose one that does"
    sites = scen.positions_xy(u.route, uav_id=1)
    want = np.vstack([np.vstack([sites[i : i + 1], legs.corner_path(i, (i + 1) % n)]) for i in range(n)] + [sites[:1]])
    assert np.allclose(xy, want)
    steps = [t for t in ax.texts if t.get_gid() == "step"]
    assert sorted(int(t.get_text()) for t in steps) == list(range(1, n + 1))
    for t, leg in zip(sorted(steps, key=lambda t: int(t.get_text())), route_legs_xy(scen, 1, u.route)):
        assert _on_polyline(np.array(t.get_position()), leg)


def test_report_counts_the_legs_that_fly_around_a_zone(zones):
    """report.md says how many zones, how many legs of a cycle fly around one and how much longer they are; the
    figures are the legs' flown lengths less their straight lengths."""
    plan, scen = zones
    u = plan.uavs[0]
    legs = scen.legs_for(u.route, uav_id=1)
    xy = scen.positions_xy(u.route, uav_id=1)
    n = len(xy)
    around = [(i, (i + 1) % n) for i in range(n) if legs.detour[i, (i + 1) % n]]
    straight = [float(np.hypot(*(xy[j] - xy[i]))) for i, j in around]
    extra = sum(float(legs.length[i, j]) for i, j in around) - sum(straight)
    a = detour_summary(plan, scen)
    assert (a["zones"], a["keep_out"], a["keep_in"], a["rally_points"]) == (3, 2, True, 1)
    assert (a["legs"], a["detour_legs"]) == (n, len(around)) and a["detour_legs"] > 0
    assert a["extra_m"] == pytest.approx(extra) and a["extra_m"] > 0
    assert a["extra_pct"] == pytest.approx(100 * extra / sum(straight))
    text = report_markdown(report_data(plan, scen))
    (row,) = [ln for ln in text.splitlines() if ln.startswith("| airspace |")]
    assert "3 zones (2 keep-out, 1 keep-in), 1 rally point" in row
    assert f"{len(around)} of the {n} legs of a cycle" in row and f"{extra:.0f} m longer" in row


def test_plots_and_report_without_zones_are_unchanged(tiny_plan_and_scenario):
    """No airspace: no zone patches or rally points, straight legs between the sites, no airspace row."""
    plan, scen = tiny_plan_and_scenario
    ax = allocation_figure(plan, scen).axes[0]
    assert not _patches(ax, "zone") and not [c for c in ax.collections if c.get_gid() == "rally"]
    (line,) = [ln for ln in ax.lines if ln.get_gid() == "route"]
    sites = scen.positions_xy(plan.uavs[0].route)
    assert np.allclose(np.column_stack(line.get_data()), np.vstack([sites, sites[:1]]))
    assert detour_summary(plan, scen) is None
    assert "airspace" not in report_markdown(report_data(plan, scen))


def test_no_plotted_route_crosses_a_dashed_margin(zones, zones_figure):
    """The picture tells the truth: the route drawn stays outside every keep-out zone's dashed margin and inside
    the keep-in area's (to a millimetre: the corners sit 0.5 m beyond the margin)."""
    import shapely

    plan, scen = zones
    ax = zones_figure.axes[0]
    (line,) = [ln for ln in ax.lines if ln.get_gid() == "route"]
    route = shapely.LineString(np.column_stack(line.get_data()))
    for z, m in zip(scen.airspace.zones, _patches(ax, "margin")):
        margin = shapely.Polygon(m.get_xy())
        if z.kind == "keep-out":
            assert not route.intersects(margin.buffer(-1e-3)), z.name
        else:
            assert margin.buffer(1e-3).covers(route), z.name
