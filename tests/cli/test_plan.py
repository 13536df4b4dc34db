"""`uavplan plan` and `uavplan replan`: files written, output, exit codes, bad input writes nothing."""

from __future__ import annotations

import json

import pytest

from uavplan.cli import main
from uavplan.planning.plan import load_plan

from tests.helpers import MISSIONS, plan_json, QUICK_PLANNER as FAST

P43 = str(MISSIONS / "paper-43.toml")
TINY = str(MISSIONS / "tiny.toml")
TOP_KEYS = {
    "scenario",
    "seed",
    "algorithm",
    "uavs",
    "max_deviation",
    "max_difficulty",
    "feasible",
    "history",
    "runtime_s",
    "failures",
}
UAV_KEYS = {
    "id",
    "nodes",
    "route",
    "flight_time_s",
    "difficulty",
    "overdue_penalty",
    "max_revisit_s",
    "waiting_factors",
    "feasible",
}


def test_plan_writes_plan_json_and_missions_for_both_firmwares(p43_planned):
    """plan.json plus each UAV's .plan/.waypoints for px4 and ardupilot and the manifests are written."""
    rc, out = p43_planned
    names = {p.name for p in out.iterdir()}
    assert "plan.json" in names and {"missions-px4.json", "missions-ardupilot.json"} <= names
    for n in (1, 2, 3):
        assert {f"uav{n}-px4.plan", f"uav{n}-ardupilot.waypoints"} <= names
    plan, _ = load_plan(out / "plan.json")
    assert rc == (0 if plan.feasible else 1)
    assert len(plan.uavs) == 3 and plan.algorithm == "balanced+aciga"


def test_plan_json_has_the_issue_keys(p43_planned):
    """plan.json has the documented top-level and per-UAV keys; ids are 1..N."""
    _, out = p43_planned
    d = json.loads((out / "plan.json").read_text())
    assert TOP_KEYS <= set(d) and {"name", "sha256"} <= set(d["scenario"])
    assert [u["id"] for u in d["uavs"]] == [1, 2, 3]
    for u in d["uavs"]:
        assert UAV_KEYS <= set(u)
        assert set(u["max_revisit_s"]) == {str(n) for n in u["nodes"]}
    # The improvement history has at least the first allocation; the deviation is a number >= 0 or null (inf).
    assert len(d["history"]) >= 1
    assert d["max_deviation"] is None or d["max_deviation"] >= 0


def test_table_shows_each_uav_and_the_max_deviation(tmp_path, capsys):
    """The text output has one row per UAV (nodes, S, C, worst revisit vs period, feasible) and the deviation."""
    rc = main(["plan", P43, "-o", str(tmp_path), "--uavs", "6", "--no-export"] + FAST)
    out, err = capsys.readouterr()
    assert "worst revisit / period" in out and "max deviation C_max - C_min" in out and "C_max =" in out
    assert len([ln for ln in out.splitlines() if ln.strip()[:1].isdigit() and "node" in ln]) == 6
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]
    if rc == 1:
        assert "infeasible: UAV" in err and "over by" in err
    else:
        assert rc == 0 and "every period is met by 6 UAV(s)" in out


def test_json_output_matches_the_file_and_the_allocator_flag(tmp_path, capsys):
    """--json prints the plan.json object; --allocator kmeans is the ordinary baseline."""
    rc, d = plan_json(capsys, ["plan", P43, "-o", str(tmp_path), "--allocator", "kmeans", "--seed", "3", "--no-export"] + FAST)
    on_disk = json.loads((tmp_path / "plan.json").read_text())
    assert d["algorithm"] == on_disk["algorithm"] == "kmeans+aciga"
    assert d["seed"] == 3 and d["uavs"] == on_disk["uavs"] and len(d["history"]) == 1
    assert rc == (0 if d["feasible"] else 1)


def test_same_plan_for_one_or_two_workers(tmp_path, capsys):
    """--workers 1 and --workers 2 write the same UAVs and history."""
    base = ["plan", P43, "--no-export", "--pop-size", "12", "--generations", "2"]
    _, a = plan_json(capsys, base + ["-o", str(tmp_path / "a"), "--workers", "1"])
    _, b = plan_json(capsys, base + ["-o", str(tmp_path / "b"), "--workers", "2"])
    assert a["uavs"] == b["uavs"] and a["history"] == b["history"]


def test_infeasible_plan_exits_1_and_lists_the_failures(tmp_path, capsys):
    """Ordinary K-means on paper-43 overloads a UAV: exit 1, the plan is still written, failures on stderr."""
    rc = main(["plan", P43, "-o", str(tmp_path), "--allocator", "kmeans", "--no-export"] + FAST)
    _, err = capsys.readouterr()
    d = json.loads((tmp_path / "plan.json").read_text())
    assert rc == 1 and d["feasible"] is False and d["failures"]
    assert "infeasible: UAV" in err and "misses periods" in err and "longest revisit" in err


def test_uavs_auto_reports_the_smallest_fleet(tmp_path, capsys):
    """--uavs auto on tiny.toml: one UAV is enough, and the output says so."""
    rc = main(["plan", TINY, "-o", str(tmp_path), "--uavs", "auto", "--no-export"] + FAST)
    out = capsys.readouterr().out
    assert rc == 0 and "smallest feasible fleet: 1 UAV(s)" in out
    d = json.loads((tmp_path / "plan.json").read_text())
    assert len(d["uavs"]) == 1 and d["allocator"]["fleet_search"]["found"] is True


@pytest.mark.parametrize(
    "extra,needle",
    [
        (["--uavs", "0"], "--uavs must be >= 1"),
        (["--uavs", "three"], "whole number or 'auto'"),
        (["--uavs", "50"], "more UAVs (50) than nodes"),
        (["--uavs", "1"], "steps = 30 is too small"),
        (["--firmware", "inav"], "firmware must be px4, ardupilot or both"),
        (["--seed", "-1"], "--seed must be >= 0"),
        (["--pop-size", "2"], "pop_size must be >= 4"),
    ],
)
def test_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, extra, needle):
    """Bad options: `error: …` naming the problem, exit 2, and the output folder stays untouched."""
    out = tmp_path / "out"
    rc = main(["plan", P43, "-o", str(out)] + FAST + extra)
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and err.startswith("error: ")
    assert not out.exists()


def test_progress_bar_on_a_terminal(tmp_path, capsys, monkeypatch):
    """On a terminal stderr shows a progress bar that ends complete; --quiet shows none."""
    import sys

    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    main(["plan", P43, "-o", str(tmp_path / "a"), "--no-export"] + FAST)
    err = capsys.readouterr().err
    assert "planning: 100%" in err and "| 62/62 [" in err  # tqdm's bar (balanced: 2 + 2 x 30 refine rounds), ended complete
    main(["plan", P43, "-o", str(tmp_path / "b"), "--no-export", "--quiet"] + FAST)
    assert "planning:" not in capsys.readouterr().err


def test_missing_scenario_and_file_as_outdir(tmp_path, capsys):
    """A missing scenario file and an -o that is a file are input errors (exit 2)."""
    assert main(["plan", str(tmp_path / "nope.toml"), "-o", str(tmp_path / "o")]) == 2
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["plan", P43, "-o", str(f)] + FAST) == 2
    err = capsys.readouterr().err
    assert "no such file" in err and "is not a folder" in err


# --------------------------------------------------------------------------- replan


def _tiny(tmp_path, steps: int, period1: int = 150):
    """tiny.toml with site 1 due every ``period1`` s and ``steps`` per cycle: at 150 s a cycle visiting it once
    (K = 5, 170 s) is late, one more visit (K = 6) meets it."""
    text = (MISSIONS / "tiny.toml").read_text()
    text = text.replace("period_s = 200", f"period_s = {period1}", 1).replace("steps = 6", f"steps = {steps}", 1)
    path = tmp_path / "tiny-k.toml"
    path.write_text(text)
    return str(path)


def test_steps_too_small_names_the_minimum_and_the_search_that_finds_a_value_that_works(tmp_path, capsys):
    """Second field trial, low item: 'needs steps >= 5' alone sent the operator to K = 5, which is late here. The
    message says that bound only holds each site once and points to --steps auto, which finds K = 6."""
    scen = _tiny(tmp_path, steps=4)
    out = tmp_path / "out"
    assert main(["plan", scen, "-o", str(out)] + FAST) == 2
    err = capsys.readouterr().err
    assert "[fleet] steps = 4 is too small" in err and "needs steps >= 5" in err and "--steps auto" in err
    assert not out.exists()
    # the bound alone is not a value that works ...
    assert main(["plan", scen, "-o", str(out), "--steps", "5", "--no-export"] + FAST) == 1
    err = capsys.readouterr().err
    assert "`--steps auto` searches up from steps = 5" in err
    # ... the search is
    assert main(["plan", scen, "-o", str(out), "--steps", "auto", "--no-export"] + FAST) == 0
    text = capsys.readouterr().out
    assert "fewest steps that meet every period: 6 (tried 5 no, 6 ok)" in text
    assert "  5 steps: infeasible (1 late): UAV 1: site 1: longest revisit 170.0 s > period 150.0 s" in text
    plan, _ = load_plan(out / "plan.json")
    assert plan.steps == 6 and plan.feasible and plan.uavs[0].route.count(1) == 2
    search = json.loads((out / "plan.json").read_text())["allocator"]["steps_search"]
    assert [t["steps"] for t in search["tried"]] == [5, 6] and search["found"] is True


@pytest.mark.parametrize(
    "extra,needle",
    [
        (["--steps", "2"], "--steps must be >= 3"),
        (["--steps", "many"], "--steps must be a whole number or 'auto'"),
        (["--steps", "4"], "--steps = 4 is too small"),
        (["--steps", "auto", "--uavs", "auto"], "cannot be searched together"),
    ],
)
def test_bad_steps_exit_2_and_write_nothing(tmp_path, capsys, extra, needle):
    out = tmp_path / "out"
    assert main(["plan", _tiny(tmp_path, steps=6), "-o", str(out)] + FAST + extra) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err and not out.exists()


def test_uavs_override_is_checked_against_the_fleet_it_asks_for(tmp_path, capsys):
    """A scenario whose own fleet does not fit its steps still plans for the --uavs it is given (the load checked
    [fleet] uavs before)."""
    text = (MISSIONS / "paper-15.toml").read_text().replace("steps = 22", "steps = 12", 1)
    scen = tmp_path / "p15.toml"
    scen.write_text(text)
    assert main(["plan", str(scen), "-o", str(tmp_path / "a"), "--no-export"] + FAST) == 2
    assert "[fleet] steps = 12 is too small: 15 nodes over 1 UAV(s)" in capsys.readouterr().err
    assert main(["plan", str(scen), "-o", str(tmp_path / "b"), "--no-export", "--uavs", "2"] + FAST) in (0, 1)
    plan, _ = load_plan(tmp_path / "b" / "plan.json")
    assert len(plan.uavs) == 2 and plan.steps == 12


def test_uavs_auto_says_why_each_smaller_size_was_passed_over(tmp_path, capsys):
    """--uavs auto on paper-15 with a quick planner, the paper's one K: 1 UAV is infeasible, and the output says why (its
    first failure). With each UAV its own K, one UAV is enough (test_uavs_auto_per_uav_steps_...)."""
    rc = main(
        ["plan", str(MISSIONS / "paper-15.toml"), "-o", str(tmp_path), "--uavs", "auto", "--no-export", "--steps-mode", "fixed"]
        + FAST
    )
    out = capsys.readouterr().out
    assert rc == 0 and "smallest feasible fleet: 2 UAV(s) (tried 1 no, 2 ok)" in out
    assert "  1 UAV: infeasible (1 late): UAV 1: site " in out
