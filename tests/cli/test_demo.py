"""`uavplan demo`: the whole workflow on the bundled mission, its files, summary and exit codes (small settings)."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
from pathlib import Path

import pytest

from uavplan.cli import main

from tests.helpers import MISSIONS, once_per_run, shared_tmp

SMALL = ["--pop-size", "40", "--generations", "10", "--workers", "1"]

# One xdist worker runs this module (./run test uses --dist loadgroup): the shared demo is made
# there once, and the other worker goes on with other tests instead of waiting for it.
pytestmark = pytest.mark.xdist_group("demo")


def run_cli(*args) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:
            code = exc.code
    assert "Traceback" not in err.getvalue()
    return code, out.getvalue(), err.getvalue()


def _demo_in(cwd: Path) -> dict:
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(cwd)
        code, out, err = run_cli("demo", *SMALL)
    return {"code": code, "out": out, "err": err}


@pytest.fixture(scope="session")
def demo(tmp_path_factory):
    """One demo run with no -o, from an empty working folder: (folder, exit code, stdout, stderr).

    Run once per test run and shared by the xdist workers (tests must not change the folder).
    """
    r = once_per_run(tmp_path_factory, "demo-default", _demo_in)
    return shared_tmp(tmp_path_factory) / "demo-default" / "uavplan-demo", r["code"], r["out"], r["err"]


@pytest.fixture
def small_bundled_mission(tmp_path, monkeypatch):
    """The demo's bundled mission replaced by a 6-site, 3-UAV one (missions/field-6.toml, uavs = 3).

    For the tests of output modes and failures, which do not depend on the 43 sites: every stage
    still runs for real (plan, export, upload to mocks, simulation, report, plots), in about half
    the time. The bundled paper-43 itself is run once, by ``demo``.
    """
    import uavplan.ops.demo

    folder = tmp_path / "bundled"
    folder.mkdir()
    text = (MISSIONS / "field-6.toml").read_text()
    assert "\nuavs = 1\n" in text
    (folder / uavplan.ops.demo.DEMO_SCENARIO).write_text(text.replace("\nuavs = 1\n", "\nuavs = 3\n", 1))
    monkeypatch.setattr(uavplan.ops.demo, "bundled_missions_dir", lambda: folder)
    return folder


def test_demo_writes_everything_into_the_default_folder(demo):
    """With no -o the demo writes ./uavplan-demo: scenario, plan, both firmwares' missions, report, simulation, plots."""
    d, _, out, _ = demo
    names = {p.name for p in d.iterdir()}
    assert {"paper-43.toml", "plan.json", "missions", "report.md", "simulation.json", "plots", "summary.json"} <= names
    missions = {p.name for p in (d / "missions").iterdir()}
    for n in (1, 2, 3):
        for fw in ("px4", "ardupilot"):
            assert {f"uav{n}-{fw}.plan", f"uav{n}-{fw}.waypoints"} <= missions
    assert {"fleet.geojson", "fleet.kml", "missions-px4.json", "missions-ardupilot.json"} <= missions
    assert sorted(p.name for p in (d / "plots").iterdir()) == ["allocation.png", "history.png", "revisits.png", "timelines.png"]
    assert not [p for p in d.rglob("*") if p.name.endswith(".tmp")]
    assert "uavplan-demo" in out and "report.md" in out


def test_demo_uploads_and_verifies_every_mission(demo):
    """Every UAV's mission, for both firmwares, is uploaded to its mock autopilot and verified by download."""
    d, _, out, _ = demo
    s = json.loads((d / "summary.json").read_text())
    assert [(u["firmware"], u["uav"]) for u in s["uploads"]] == [(fw, n) for fw in ("px4", "ardupilot") for n in (1, 2, 3)]
    assert all(u["verified"] for u in s["uploads"]) and s["all_verified"]
    assert out.count("verified") >= 6


def test_demo_exit_code_follows_verification_and_feasibility(demo):
    """Exit 0 exactly when every mission verified and the plan is feasible, else 1; the summary says which."""
    d, code, out, _ = demo
    s = json.loads((d / "summary.json").read_text())
    plan = json.loads((d / "plan.json").read_text())
    assert s["feasible"] == plan["feasible"]
    assert s["ok"] == (s["all_verified"] and s["feasible"] and s["simulation"]["violations"] == 0)
    assert code == (0 if s["ok"] else 1)
    assert out.strip().splitlines()[-1].startswith("ok:" if s["ok"] else "FAILED:")


def test_demo_folder_is_self_contained(demo, tmp_path):
    """The demo folder can be moved: its plan.json still loads against the scenario copy beside it."""
    d = demo[0]
    moved = tmp_path / "elsewhere"
    shutil.copytree(d, moved)
    code, out, _ = run_cli("simulate", moved / "plan.json", "--cycles", "3", "--json")
    assert code in (0, 1) and json.loads(out)["cycles"] == 3
    sim = json.loads((d / "simulation.json").read_text())
    assert sim["cycles"] == 20


def test_demo_json_and_quiet(tmp_path, small_bundled_mission):
    """--json prints the summary object (timings, files); --quiet prints nothing on stdout (a failure: one stderr line)."""
    code, out, err = run_cli("demo", "-o", tmp_path / "j", "--json", *SMALL)
    s = json.loads(out)
    assert code == (0 if s["ok"] else 1) and err == ""
    assert {"plan_s", "upload_s", "total_s"} <= set(s["timings_s"])
    assert s["planner"]["pop_size"] == 40
    code, out, err = run_cli("demo", "-o", tmp_path / "q", "--quiet", *SMALL)
    assert out == "" and (code == 0 or err.strip().splitlines()[-1].startswith("FAILED: see"))


def test_demo_reports_a_vehicle_that_refuses_its_mission(tmp_path, monkeypatch, small_bundled_mission):
    """A mock that answers an item with an error: the demo names the UAV, says FAILED and exits 1."""
    import uavplan.link.mock as mock

    class Faulty(mock.MockAutopilot):
        def __init__(self, *a, **kw):
            if kw.get("sysid") == 2 and kw.get("firmware") == "px4":
                kw["failures"] = (mock.Failure(mock.FailureMode.ERROR_ACK, times=-1, at_item=2),)
            super().__init__(*a, **kw)

    monkeypatch.setattr(mock, "MockAutopilot", Faulty)
    code, out, _ = run_cli("demo", "-o", tmp_path / "f", *SMALL)
    assert code == 1
    s = json.loads((tmp_path / "f" / "summary.json").read_text())
    bad = [u for u in s["uploads"] if not u["verified"]]
    assert [(u["firmware"], u["uav"]) for u in bad] == [("px4", 2)] and bad[0]["error"]
    assert "FAILED" in out


def test_demo_without_bundled_missions_is_a_clear_error(tmp_path, monkeypatch):
    """When missions/ is not there (an installed wheel), exit 2 with a message saying why, and write nothing."""
    import uavplan.ops.demo

    monkeypatch.setattr(uavplan.ops.demo, "bundled_missions_dir", lambda: tmp_path / "no-missions")
    code, out, err = run_cli("demo", "-o", tmp_path / "out", *SMALL)
    assert code == 2 and "paper-43.toml" in err and "source checkout" in err
    assert not (tmp_path / "out").exists()


def test_run_demo_is_a_library_call_that_prints_nothing(tmp_path, capsys, small_bundled_mission):
    """uavplan.ops.demo.run_demo writes the demo's files and prints nothing; its stages come through on_stage, 1 to 5 in order.

    On the small bundled mission: every stage runs for real, and the 43 sites are the ``demo`` fixture's."""
    from uavplan.ops.demo import STAGES, run_demo

    stages = []
    result = run_demo(
        tmp_path / "lib",
        "light",
        {"pop_size": 40, "generations": 10, "workers": 1},
        on_stage=lambda n, text: stages.append(n),
    )
    assert capsys.readouterr() == ("", "")
    assert stages == list(range(1, STAGES))
    s = json.loads(result.summary_path.read_text())
    assert s["ok"] == result.ok and s["settings"] == "light" and s["planner"]["pop_size"] == 40
    assert len(s["uploads"]) == 6 and result.mission_files > 0
