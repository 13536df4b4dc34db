"""`uavplan route`: planning from the command line, its output and its input errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from uavplan.cli import main

from tests.helpers import EVAL_KEYS, MISSIONS

TINY = str(MISSIONS / "tiny.toml")
P15 = str(MISSIONS / "paper-15.toml")
FAST = ["--pop-size", "40", "--generations", "5"]


def run_json(capsys, argv):
    rc = main(argv + ["--json"])
    out = capsys.readouterr().out
    return rc, json.loads(out)


def test_exact_on_tiny_prints_the_worked_example_route(capsys):
    """route --algorithm exact on tiny.toml prints base 1 2 3 1 base, J = 0.934578, exit 0."""
    rc = main(["route", TINY, "--algorithm", "exact"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "base 1 2 3 1 base" in out and "0.934578" in out


def test_json_has_the_evaluate_keys_and_agrees_with_evaluate(capsys):
    """--json repeats evaluate's keys plus algorithm/seed/runtime_s/history and the timing model, same values."""
    rc, d = run_json(capsys, ["route", P15, "--nodes", "1,4,7,9", "--steps", "8", "--seed", "3"] + FAST)
    assert rc == 0
    assert set(d) == EVAL_KEYS | {"algorithm", "seed", "runtime_s", "history", "timing"}
    assert d["timing"]["model"] == "paper"
    assert d["algorithm"] == "aciga" and d["seed"] == 3 and len(d["history"]) == 5
    assert set(d["max_revisit_s"]) == {"1", "4", "7", "9"}
    rc2, e = run_json(capsys, ["evaluate", P15, "--route", ",".join(map(str, d["route"])), "--steps", "8"])
    assert rc2 == 0
    for k in EVAL_KEYS:
        assert e[k] == pytest.approx(d[k]) if isinstance(e[k], float) else e[k] == d[k]


def test_same_seed_same_route_from_the_cli(capsys):
    """Two runs with --seed 5 print the same route; the seed is echoed."""
    _, a = run_json(capsys, ["route", P15, "--seed", "5", "--steps", "19"] + FAST)
    _, b = run_json(capsys, ["route", P15, "--seed", "5", "--steps", "19"] + FAST)
    assert a["route"] == b["route"] and a["history"] == b["history"] and a["seed"] == 5


@pytest.mark.parametrize("algorithm,name", [("ga", "ga"), ("oaco", "oaco"), ("aciga", "aciga-paper")])
def test_each_algorithm_runs(capsys, algorithm, name):
    """Every --algorithm plans a full-length route over the chosen nodes."""
    extra = ["--operators", "paper"] if algorithm == "aciga" else []
    rc, d = run_json(capsys, ["route", P15, "--nodes", "2,3,9", "--steps", "7", "--algorithm", algorithm] + FAST + extra)
    assert d["algorithm"] == name
    assert len(d["route"]) == 5 and set(d["route"]) == {2, 3, 9}
    assert rc == (0 if d["feasible"] else 1)


def test_flight_time_objective(capsys):
    """--objective flight-time reports objective = γ1 S + γ2 W."""
    _, d = run_json(capsys, ["route", TINY, "--objective", "flight-time"] + FAST)
    assert d["objective"] == pytest.approx(0.001 * d["flight_time_s"] + 1000 * d["overdue_penalty"])


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--nodes", "1,4,99"], "node 99 is not in scenario"),
        (["--nodes", "1,x"], "must be a node id"),
        (["--nodes", "1,1,4"], "named more than once"),
        (["--steps", "10"], "steps = 10 is too small for 15 node(s)"),
        (["--algorithm", "exact"], "only for tiny instances"),
        (["--nodes", "3", "--steps", "5"], "one node"),
        (["--pop-size", "2"], "--pop-size must be >= 4"),
    ],
)
def test_bad_input_exits_2_with_a_clear_message(capsys, argv, needle):
    """Bad node ids, too few steps, exact on a large instance: exit 2 and an error: line, no traceback."""
    rc = main(["route", P15] + argv)
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("error: ") and needle in err and "Traceback" not in err


def test_missing_scenario_is_exit_2(capsys, tmp_path):
    """A scenario file that does not exist is a ScenarioError (exit 2)."""
    rc = main(["route", str(tmp_path / "nope.toml")])
    assert rc == 2 and "no such file" in capsys.readouterr().err


def test_infeasible_best_path_exits_1(capsys, tmp_path):
    """When no path meets the periods the route is still printed, and the exit code is 1."""
    text = Path(TINY).read_text().replace("period_s = 300", "period_s = 115").replace("period_s = 250", "period_s = 135")
    scen = tmp_path / "hard.toml"
    scen.write_text(text)
    rc = main(["route", str(scen), "--algorithm", "exact"])
    out = capsys.readouterr().out
    assert rc == 1 and "feasible     NO" in out


def test_progress_reaches_the_bar_once_per_generation(capsys, monkeypatch):
    """On a terminal the solver's progress drives the bar: one update per generation, then close."""
    import uavplan.cli.cmd_route as cmd

    seen = []

    def fake_progress(total, desc, quiet=False):
        seen.append(("open", total))
        return (lambda n: seen.append(n)), (lambda: seen.append("close"))

    monkeypatch.setattr(cmd, "progress_callback", fake_progress)
    assert main(["route", TINY, "--pop-size", "8", "--generations", "6", "--quiet"]) == 0
    assert seen == [("open", 6), 1, 2, 3, 4, 5, 6, "close"]
    assert capsys.readouterr().out == ""  # --quiet: nothing on stdout, as in every command
