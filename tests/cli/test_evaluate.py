"""`uavplan evaluate`: one route scored from the command line; its JSON keys and values, table, exit codes and messages."""

from __future__ import annotations

import json

import pytest

from uavplan.cli import main

from tests.helpers import EVAL_KEYS, MISSIONS


def test_evaluate_json_has_exactly_the_documented_keys_and_spec_values(capsys):
    """`evaluate --json` prints one object with exactly the issue's keys, docs/MODEL.md §6 row 1's values."""
    assert main(["evaluate", str(MISSIONS / "tiny.toml"), "--route", "1,2,3,1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == EVAL_KEYS
    assert out["route"] == [1, 2, 3, 1]
    assert out["flight_time_s"] == pytest.approx(180)
    assert out["loop_period_s"] == pytest.approx(210)
    assert out["max_revisit_s"] == pytest.approx({"1": 120, "2": 210, "3": 210})
    assert out["difficulty"] == pytest.approx(0.754578, abs=5e-7)
    assert out["objective"] == pytest.approx(0.934578, abs=5e-7)
    assert out["feasible"] is True and out["overdue_penalty"] == 0


def test_evaluate_table_shows_an_infeasible_route(capsys):
    """The readable table marks the late node and says the route is not feasible; exit 1 (infeasible)."""
    assert main(["evaluate", str(MISSIONS / "tiny.toml"), "--route", "1,3,2,3"]) == 1
    out = capsys.readouterr().out
    assert "feasible     NO" in out and "LATE" in out and "W = 10" in out


def test_evaluate_reports_infinite_difficulty_as_null(tmp_path, capsys):
    """C = +inf is printed as null in JSON (valid JSON, no Infinity)."""
    scen = tmp_path / "s.toml"
    scen.write_text(
        '[base]\nlat = 0.0\nlon = 0.0\n[fleet]\nuavs = 1\nspeed_mps = 10.0\nswap_s = 0.0\nsteps = 4\ntiming = "paper"\n'
        "[[nodes]]\nid = 1\nx_m = 100.0\ny_m = 0.0\nperiod_s = 150\n"
        "[[nodes]]\nid = 2\nx_m = 1500.0\ny_m = 0.0\nperiod_s = 400\n"
    )
    # Node 1 is visited 10 s after take-off and then waits 290 s > its 150 s period: V_1 = -14, V̄ < 0.
    rc = main(["evaluate", str(scen), "--route", "1,2", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 1
    assert out["difficulty"] is None and out["objective"] is None and out["feasible"] is False


@pytest.mark.parametrize(
    "route,fragment",
    [
        ("1,2,9,1", "node 9 is not in scenario"),
        ("1,1,2,3", "twice in a row"),
        ("1,2,3,1,2", "needs 4"),  # at most steps - 2 = 4 interior steps (fewer: the route's own K)
        ("1,x,3,1", "item 2 must be a node id"),
    ],
)
def test_evaluate_bad_routes_exit_2_with_a_message(route, fragment, capsys):
    """An invalid route is an input error: exit 2, `error:` on stderr naming the problem, nothing on stdout."""
    rc = main(["evaluate", str(MISSIONS / "tiny.toml"), "--route", route])
    err = capsys.readouterr()
    assert rc == 2
    assert err.err.startswith("error:") and fragment in err.err
    assert err.out == ""


def test_evaluate_steps_override_allows_a_longer_route(capsys):
    """--steps K evaluates a route of K-2 interior steps."""
    assert main(["evaluate", str(MISSIONS / "tiny.toml"), "--route", "1,2,3,2,1", "--steps", "7", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["route"] == [1, 2, 3, 2, 1]
