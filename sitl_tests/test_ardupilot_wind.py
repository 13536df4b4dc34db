"""A plan made for a design wind holds in that wind on a real ArduCopter 4.5.6 SITL (docs/TIMING.md, Wind).

field-6 is planned with ``[fleet] wind_mps`` / ``wind_from_deg`` and flown as a 2-cycle
continuous mission with SIM_WIND_SPD / SIM_WIND_DIR set to the same wind (SIM_WIND_T = 1: the
same speed at every height, so the wind at the cruise altitude is the design wind;
SIM_WIND_TURB = 0). Every site's flown longest revisit must not exceed the planned one by more
than 2 % nor its period. The four combinations 6/8 m/s from the west/south were measured once
over 3 cycles (the table in docs/TIMING.md); CI flies two of them.
"""

from __future__ import annotations

import json

import pytest

from sitl_tests import harness
from sitl_tests.checks import file_items, m, revisits
from sitl_tests.conftest import ROOT, export_continuous, plan_figures, uavplan
from sitl_tests.test_ardupilot import _fly_ardupilot, _periods

pytestmark = [pytest.mark.sitl, pytest.mark.filterwarnings("ignore:.*of the 8 m/s cruise speed:UserWarning")]


def _windy_scenario(tmp_path, wind_mps: float, from_deg: float):
    text = (ROOT / "missions" / "field-6.toml").read_text()
    assert '\ntiming = "copter"\n' in text
    text = text.replace('\ntiming = "copter"\n', f'\ntiming = "copter"\nwind_mps = {wind_mps}\nwind_from_deg = {from_deg}\n')
    p = tmp_path / f"field-6-wind-{wind_mps:g}-{from_deg:g}.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("wind_mps, from_deg", [(8.0, 270.0), (6.0, 180.0)])
def test_plan_for_a_wind_holds_in_that_wind(ardupilot, tmp_path, wind_mps, from_deg):
    """Planned for the wind, flown in it: no site's flown revisit exceeds the plan by more than 2 % or its period."""
    scen = _windy_scenario(tmp_path, wind_mps, from_deg)
    out = tmp_path / "plan"
    uavplan("plan", str(scen), "-o", str(out), "-q", check=True, timeout=600)
    plan_json = out / "plan.json"
    plan = plan_figures(plan_json)
    assert plan["wind"] == {"wind_mps": wind_mps, "wind_from_deg": from_deg}
    d = tmp_path / "fly"
    export_continuous(plan_json, d, "ardupilot", 2)
    params = {"SIM_WIND_SPD": wind_mps, "SIM_WIND_DIR": from_deg, "SIM_WIND_TURB": 0, "SIM_WIND_T": 1}
    v = ardupilot(sysid=1, params=params)
    assert uavplan("upload", str(d), "--connect", v.url, "--timeout", "30").returncode == 0
    with harness.Gcs(v.url, 1) as g:  # the vehicle really flies in that wind
        assert (g.param("SIM_WIND_SPD"), g.param("SIM_WIND_DIR"), g.param("SIM_WIND_T")) == (wind_mps, from_deg, 1.0)
    route = plan["uavs"][0]["route"]
    items = file_items(d / "uav1-ardupilot.waypoints", "ardupilot")
    wps = [it.seq for it in items[1:] if it.command == m.MAV_CMD_NAV_WAYPOINT]
    assert len(wps) == 2 * len(route)
    seq_site = {seq: route[k % len(route)] for k, seq in enumerate(wps)}
    tel = _fly_ardupilot(v, wall_limit_s=600)
    assert wps[-1] in [s for s, _ in tel.reached], f"the mission did not reach its last waypoint: {tel.reached}"
    assert not tel.armed, "the vehicle did not land and disarm at the end"
    flown = revisits(tel.reached, seq_site)
    assert set(flown) == set(route)
    planned = {int(k): x for k, x in plan["uavs"][0]["max_revisit_s"].items()}
    periods = _periods(str(scen))  # an absolute path: ROOT / it is itself
    # The wind is felt: the same route in still air would be well over 5 % shorter than flown.
    calm = _calm_revisits(route, plan["uavs"][0]["nodes"])
    assert max(flown.values()) > 1.05 * max(calm.values()), (flown, calm)
    for site, got in sorted(flown.items()):
        want = planned[site]
        assert got <= 1.02 * want, f"site {site}: flew {got:.1f} s in the wind, plan {want:.1f} s"
        assert got <= periods[site], f"site {site}: flew {got:.1f} s > period {periods[site]} s"
    print(
        json.dumps(
            {"wind": [wind_mps, from_deg], "flown_vs_plan": {s: [round(flown[s], 1), round(planned[s], 1)] for s in flown}}
        )
    )


def _calm_revisits(route, nodes) -> dict[int, float]:
    from uavplan.model.evaluate import RouteProblem, evaluate_path
    from uavplan.model.scenario import load_scenario

    scen = load_scenario(ROOT / "missions" / "field-6.toml")
    pr = RouteProblem.from_scenario(scen, node_ids=nodes, steps=len(route) + 2, uav_id=1)  # the route's own K
    ev = evaluate_path(pr, pr.path_from_route(route))
    return dict(zip(pr.node_ids, ev.max_revisit_s))
