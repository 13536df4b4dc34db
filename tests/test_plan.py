"""Loading a plan.json against its scenario (uavplan/planning/plan.py): which edits of the scenario's files refuse it, naming the file."""

from __future__ import annotations

import json
import shutil
from pathlib import Path


from uavplan.cli import main
from uavplan.planning.plan import build_plan, save_plan
from uavplan.model.scenario import load_scenario

from tests.helpers import DATA


def _csv_plan(tmp_path: Path) -> Path:
    """good-csv.toml + good.csv copied to tmp and planned by hand (route 1,2,3,1); returns plan.json."""
    shutil.copy(DATA / "good-csv.toml", tmp_path / "s.toml")
    shutil.copy(DATA / "good.csv", tmp_path / "good.csv")
    scen = load_scenario(tmp_path / "s.toml")
    plan = build_plan(scen, [((1, 2, 3), (1, 2, 3, 1))], seed=0, algorithm="manual")
    return save_plan(plan, tmp_path / "out" / "plan.json")


def test_changed_csv_is_named_not_the_toml(tmp_path, capsys):
    """A plan refused because its CSV changed names the CSV, not the scenario TOML (exit 2)."""
    plan = _csv_plan(tmp_path)
    csv = tmp_path / "good.csv"
    csv.write_text(csv.read_text().replace("1,200,", "1,210,"))
    assert main(["report", str(plan), "-q"]) == 2
    err = capsys.readouterr().err
    assert "good.csv" in err and "changed since" in err and "s.toml" not in err


def test_comment_only_edit_keeps_the_plan_valid(tmp_path, capsys):
    """Comments and blank lines added to the TOML do not invalidate its plan (the values are hashed)."""
    plan = _csv_plan(tmp_path)
    before = main(["report", str(plan), "-q"])
    toml = tmp_path / "s.toml"
    toml.write_text("# farm north, checked by J.\n\n" + toml.read_text().replace("steps = 6", "steps = 6   # K\n"))
    capsys.readouterr()
    assert main(["report", str(plan), "-q"]) == before != 2
    assert "error:" not in capsys.readouterr().err


def test_value_edit_of_the_toml_is_refused_naming_it(tmp_path, capsys):
    """Any value edit of the TOML (here the swap time) is still refused, naming the TOML."""
    plan = _csv_plan(tmp_path)
    toml = tmp_path / "s.toml"
    toml.write_text(toml.read_text().replace("swap_s = 30.0", "swap_s = 31.0"))
    assert main(["report", str(plan), "-q"]) == 2
    err = capsys.readouterr().err
    assert "s.toml" in err and "changed since" in err and "good.csv" not in err


def test_plan_made_before_the_values_hash_still_loads(tmp_path, capsys):
    """A plan.json that recorded the old bytes hash (and no file list) loads while its files are unchanged."""
    plan = _csv_plan(tmp_path)
    d = json.loads(plan.read_text())
    d["scenario"].pop("files")
    d["scenario"]["sha256"] = load_scenario(tmp_path / "s.toml").legacy_hash
    plan.write_text(json.dumps(d))
    assert main(["report", str(plan), "-q"]) != 2
    assert "error:" not in capsys.readouterr().err
