"""report --flown: the flown gaps between logged visits against the plan, and where each late gap came from."""

from __future__ import annotations

from uavplan.ops.flown import flown_markdown, flown_table


def test_late_gaps_across_a_ground_wait_are_told_from_late_gaps_in_flight(tiny_plan, tiny_scenario):
    """Field trial: a late gap that spans the UAV's time on the ground (a slow swap: the crew's side) is counted apart
    from one in flight (slower legs than the model), per site and in the summary line."""
    T = {n.id: n.period_s for n in tiny_scenario.nodes}
    ev = [
        {"event": "start", "t": 0.0},
        {"event": "visit", "t": 10.0, "site": 1, "uav": 1},
        {"event": "visit", "t": 20.0, "site": 2, "uav": 1},
        {"event": "state", "t": 30.0, "uav": 1, "state": "swap", "previous": "landing"},
        {"event": "state", "t": 40.0, "uav": 1, "state": "flying", "previous": "swap"},
        {"event": "visit", "t": 10.0 + T[1] + 50.0, "site": 1, "uav": 1},  # its gap spans the swap: late on the ground
        {"event": "visit", "t": 100.0, "site": 3, "uav": 1},
        {"event": "visit", "t": 100.0 + T[3] + 7.0, "site": 3, "uav": 1},  # late, all in flight
        {"event": "stop", "t": 5000.0},
    ]
    table = flown_table(ev, tiny_plan, tiny_scenario)
    rows = {r["site"]: r for r in table["sites"]}
    assert (rows[1]["late_gaps"], rows[1]["late_across_ground"], rows[1]["late_in_flight"]) == (1, 1, 0)
    assert (rows[3]["late_gaps"], rows[3]["late_across_ground"], rows[3]["late_in_flight"]) == (1, 0, 1)
    assert rows[1]["worst_late_s"] == 50.0 and rows[3]["worst_late_s"] == 7.0
    md = flown_markdown(table)
    assert "late gaps: 1 across a ground wait" in md and "1 in flight" in md and "| 1 (1 / 0) |" in md
