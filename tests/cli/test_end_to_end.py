"""End to end through the CLI: every command on small settings, and a table of bad inputs across commands.

Each bad input must give an ``error: …`` line naming the problem, its exit code, no traceback, and
leave the working folder exactly as it was (no new, changed or half-written files).
"""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from uavplan.cli import build_parser, main

from tests.helpers import MISSIONS, ROOT


SMALL_PLANNER = "pop_size = 40\ngenerations = 10\nworkers = 1\n"


def small_copy(src: Path, dst: Path) -> Path:
    """A copy of a bundled scenario with a tiny ACIGA population (fast tests)."""
    text = src.read_text()
    assert "\n[planner]\n" in text
    dst.write_text(text.replace("\n[planner]\n", "\n[planner]\n" + SMALL_PLANNER, 1))
    return dst


def cli(capsys, *args) -> tuple[int, str, str]:
    """Run ``uavplan ARGS`` in-process; (exit code, stdout, stderr)."""
    try:
        code = main([str(a) for a in args])
    except SystemExit as exc:  # argparse errors
        code = exc.code
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


def closed_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.fixture(scope="module")
def planned_workspace(tmp_path_factory):
    """A workspace planned once: 43 nodes / 3 UAVs and tiny (feasible), plus broken and edited inputs."""
    ws = tmp_path_factory.mktemp("ws")
    small_copy(MISSIONS / "paper-43.toml", ws / "s43.toml")
    small_copy(MISSIONS / "tiny.toml", ws / "tiny.toml")
    # planned through a real process: the module fixture has no capsys
    assert _run("plan", ws / "s43.toml", "-o", ws / "out", "-q").returncode in (0, 1)
    assert _run("plan", ws / "tiny.toml", "-o", ws / "tout", "-q", "--no-export").returncode == 0
    # the scenario edited after planning: the same plan.json next to a changed scenario
    (ws / "edited" / "out").mkdir(parents=True)
    shutil.copy(ws / "out" / "plan.json", ws / "edited" / "out" / "plan.json")
    (ws / "edited" / "s43.toml").write_text((ws / "s43.toml").read_text().replace("period_s = 1400", "period_s = 1401", 1))
    # plan.json moved away from its scenario
    (ws / "moved" / "deep").mkdir(parents=True)
    shutil.copy(ws / "out" / "plan.json", ws / "moved" / "deep" / "plan.json")
    (ws / "broken.toml").write_text("name = 'x'\n[base\nlat = 1\n")
    (ws / "afile.txt").write_text("not a folder\n")
    (ws / "notjson.json").write_text("{ nope")
    return ws


@pytest.fixture
def ws(planned_workspace, tmp_path):
    """A private copy of the planned workspace."""
    dst = tmp_path / "ws"
    shutil.copytree(planned_workspace, dst)
    return dst


def snapshot(root: Path) -> dict:
    out = {}
    for p in sorted(root.rglob("*")):
        st = p.stat()
        out[str(p.relative_to(root))] = None if p.is_dir() else (st.st_size, st.st_mtime_ns)
    return out


# --------------------------------------------------------------------------- every command


def test_help_of_every_command_says_what_and_has_an_example(capsys):
    """`uavplan --help` lists every command; each command's help has a description and an example."""
    code, out, _ = cli(capsys, "--help")
    assert code == 0 and "exit codes" in out
    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    assert {"demo", "simulate", "report", "show", "plan", "replan", "export", "upload", "download"} <= set(sub.choices)
    for name, p in sub.choices.items():
        text = p.format_help()
        assert "example" in text.lower(), f"`uavplan {name} --help` has no example"
        assert p.description and len(p.description) > 40, name
        assert f"uavplan {name}" in text.split("example", 1)[1], name


def test_validate_evaluate_route(capsys, ws):
    """validate, evaluate and route on the small scenarios exit 0 with JSON results."""
    code, out, _ = cli(capsys, "validate", ws / "s43.toml", "--json")
    assert code == 0 and json.loads(out)
    code, out, _ = cli(capsys, "evaluate", ws / "tiny.toml", "--route", "1,2,3,1", "--json")
    assert code == 0 and json.loads(out)["feasible"] is True
    code, out, _ = cli(capsys, "route", ws / "tiny.toml", "--json", "-q")
    assert code == 0 and len(json.loads(out)["route"]) == 4


def test_plan_exit_code_matches_feasibility(ws):
    """plan writes plan.json and missions; its exit code is 0 iff the plan is feasible."""
    out_dir = ws / "p2"
    r = _run("plan", ws / "s43.toml", "-o", out_dir, "--json", "-q")
    d = json.loads(r.stdout)
    assert r.returncode == (0 if d["feasible"] else 1) and "Traceback" not in r.stderr
    assert (out_dir / "plan.json").is_file() and (out_dir / "missions-px4.json").is_file()


def test_replan_keeps_survivor_ids(ws):
    """replan --lost 2 gives UAVs 1 and 3 all the nodes; exit 0 iff feasible."""
    r = _run("replan", ws / "out" / "plan.json", "--lost", "2", "-o", ws / "rp", "--json", "-q")
    d = json.loads(r.stdout)
    assert r.returncode == (0 if d["feasible"] else 1) and "Traceback" not in r.stderr
    assert [u["id"] for u in d["uavs"]] == [1, 3]
    assert sum(len(u["nodes"]) for u in d["uavs"]) == 43


def test_replanned_plan_keeps_its_uav_ids_through_export(capsys, ws):
    """After replan --lost 2, export writes uav1 and uav3 missions: the survivors keep their ids on disk."""
    r = _run("replan", ws / "out" / "plan.json", "--lost", "2", "-o", ws / "rp", "-q", "--no-export")
    assert r.returncode in (0, 1)
    code, _, _ = cli(capsys, "export", ws / "rp" / "plan.json", "--firmware", "px4", "-o", ws / "rpx", "-q", "--allow-infeasible")
    assert code == 0
    assert {p.name for p in (ws / "rpx").glob("*.plan")} == {"uav1-px4.plan", "uav3-px4.plan"}


def test_export(capsys, ws):
    """export writes both firmwares' missions, maps and manifests."""
    # the small-settings 3-UAV plan may miss periods: this test is about the files, so allow it
    code, out, _ = cli(
        capsys, "export", ws / "out" / "plan.json", "--firmware", "both", "-o", ws / "ex", "--json", "--allow-infeasible"
    )
    assert code == 0
    names = {p.name for p in (ws / "ex").iterdir()}
    assert {"missions-px4.json", "missions-ardupilot.json", "fleet.geojson", "fleet.kml", "uav3-px4.plan"} <= names


def test_simulate_json_matches_the_plan(capsys, ws):
    """simulate --json: longest revisits equal plan.json's (the evaluator's) to 1e-9; exit 0 iff no violation."""
    plan = json.loads((ws / "out" / "plan.json").read_text())
    code, out, _ = cli(capsys, "simulate", ws / "out" / "plan.json", "--cycles", "5", "--json")
    d = json.loads(out)
    assert code == (0 if not d["violations"] else 1) and code == (0 if plan["feasible"] else 1)
    for u in plan["uavs"]:
        for nid, R in u["max_revisit_s"].items():
            assert abs(d["max_revisit_s"][nid] - R) <= 1e-9
    assert {"max_revisit_s", "mean_revisit_s", "violations", "uavs"} <= set(d)
    assert all({"id", "slack_s"} <= set(u) for u in d["uavs"])
    if d["violations"]:
        assert {"node", "uav", "time_s", "overdue_s"} <= set(d["violations"][0])


def test_simulate_monte_carlo_json(capsys, ws):
    """simulate --trials adds monte_carlo with per-node and per-UAV probabilities in [0, 1]."""
    code, out, _ = cli(
        capsys,
        "simulate",
        ws / "tout" / "plan.json",
        "--swap-delay-s",
        "uniform:0:120",
        "--trials",
        "200",
        "--seed",
        "3",
        "--json",
    )
    d = json.loads(out)
    mc = d["monte_carlo"]
    assert mc["trials"] == 200 and mc["swap_delay"] == "uniform:0:120"
    assert set(mc["node_violation_probability"]) == {"1", "2", "3"}
    assert all(0 <= p <= 1 for p in mc["uav_violation_probability"].values())
    assert code == (0 if not d["violations"] else 1)


def test_simulate_table_and_quiet(capsys, ws):
    """The table names every node; --quiet prints nothing on stdout when there is no violation."""
    code, out, _ = cli(capsys, "simulate", ws / "tout" / "plan.json", "--cycles", "3")
    assert code == 0 and "slack" in out and out.strip().endswith("no violation")
    code, out, _ = cli(capsys, "simulate", ws / "tout" / "plan.json", "-q")
    assert code == 0 and out == ""


def test_report_markdown_and_json(capsys, ws):
    """report prints and writes the Markdown; --json has the same figures; exit 0 iff feasible."""
    code, out, _ = cli(capsys, "report", ws / "tout" / "plan.json", "-o", ws / "r.md")
    assert code == 0 and "## UAVs" in out and (ws / "r.md").read_text().startswith("# uavplan report")
    code, out, _ = cli(capsys, "report", ws / "out" / "plan.json", "--json")
    d = json.loads(out)
    assert code == (0 if d["fleet"]["feasible"] else 1)
    assert len(d["uavs"]) == 3 and all("slack_s" in u and "min_waiting_factor" in u for u in d["uavs"])


def test_show_writes_four_pngs(capsys, ws):
    """show -o DIR writes the four PNG plots."""
    code, out, _ = cli(capsys, "show", ws / "out" / "plan.json", "-o", ws / "plots", "--cycles", "3", "-q")
    assert code == 0 and out == ""
    pngs = sorted(p.name for p in (ws / "plots").iterdir())
    assert pngs == ["allocation.png", "history.png", "revisits.png", "timelines.png"]
    assert all((ws / "plots" / n).read_bytes().startswith(b"\x89PNG") for n in pngs)


def test_upload_and_download_against_mock_autopilots(capsys, ws):
    """upload verifies each UAV's PX4 mission on its own mock autopilot; download reads one back."""
    from uavplan.link.mock import MockAutopilot

    mocks = [MockAutopilot(firmware="px4", sysid=i, heartbeat_hz=10.0).start() for i in (1, 2, 3)]
    try:
        args = ["upload", ws / "out", "--firmware", "px4", "--json", "--timeout", "3", "--allow-infeasible"]
        for m in mocks:
            args += ["--connect", m.url]
        code, out, _ = cli(capsys, *args)
        d = json.loads(out)
        assert code == 0 and d["ok"] and [v["result"] for v in d["vehicles"]] == ["verified"] * 3
        code, out, _ = cli(capsys, "download", "--connect", mocks[1].url, "-o", ws / "dl.plan", "--timeout", "3", "-q")
        assert code == 0 and (ws / "dl.plan").is_file()
    finally:
        for m in mocks:
            m.stop()


def test_mock_autopilot_runs_for_its_seconds(capsys):
    """mock-autopilot --seconds stops by itself with exit 0."""
    code, _, _ = cli(capsys, "mock-autopilot", "--listen", "udpin:127.0.0.1:0", "--seconds", "0.3")
    assert code == 0


# --------------------------------------------------------------------------- bad inputs

PLAN = "{ws}/out/plan.json"
EDITED = "{ws}/edited/out/plan.json"

BAD = [
    # id, args, exit code, words in the error
    ("validate-missing-file", ["validate", "{ws}/nope.toml"], 2, "nope.toml"),
    ("validate-broken-toml", ["validate", "{ws}/broken.toml"], 2, "broken.toml"),
    ("plan-broken-toml", ["plan", "{ws}/broken.toml", "-o", "{ws}/newout"], 2, "broken.toml"),
    ("plan-missing-file", ["plan", "{ws}/nope.toml", "-o", "{ws}/newout"], 2, "nope.toml"),
    ("plan-outdir-is-a-file", ["plan", "{ws}/s43.toml", "-o", "{ws}/afile.txt"], 2, "afile.txt"),
    ("simulate-missing-plan", ["simulate", "{ws}/nope.json"], 2, "no such file"),
    ("simulate-given-a-scenario", ["simulate", "{ws}/s43.toml"], 2, "is a scenario"),
    ("report-given-a-scenario", ["report", "{ws}/s43.toml", "-o", "{ws}/r.md"], 2, "is a scenario"),
    ("simulate-not-json", ["simulate", "{ws}/notjson.json"], 2, "not valid JSON"),
    ("simulate-scenario-not-found", ["simulate", "{ws}/moved/deep/plan.json"], 2, "not found"),
    ("simulate-scenario-edited", ["simulate", EDITED], 2, "changed since"),
    ("report-scenario-edited", ["report", EDITED, "-o", "{ws}/r.md"], 2, "changed since"),
    ("show-scenario-edited", ["show", EDITED, "-o", "{ws}/plots"], 2, "changed since"),
    ("export-scenario-edited", ["export", EDITED, "-o", "{ws}/ex"], 2, "changed since"),
    ("replan-scenario-edited", ["replan", EDITED, "--lost", "1", "-o", "{ws}/rp"], 2, "changed since"),
    ("replan-unknown-uav", ["replan", PLAN, "--lost", "9", "-o", "{ws}/rp"], 2, "9"),
    ("replan-bad-uav-id", ["replan", PLAN, "--lost", "two", "-o", "{ws}/rp"], 2, "two"),
    ("simulate-bad-delay-kind", ["simulate", PLAN, "--swap-delay-s", "gauss:1"], 2, "unknown distribution"),
    ("simulate-bad-delay-bounds", ["simulate", PLAN, "--swap-delay-s", "uniform:5:1"], 2, "A <= B"),
    ("simulate-bad-delay-number", ["simulate", PLAN, "--swap-delay-s", "exp:soon"], 2, "not a number"),
    ("simulate-trials-without-delay", ["simulate", PLAN, "--trials", "10"], 2, "--swap-delay-s"),
    ("simulate-zero-cycles", ["simulate", PLAN, "--cycles", "0"], 2, "--cycles"),
    ("simulate-no-arguments", ["simulate"], 2, "plan"),
    ("show-bad-delay", ["show", PLAN, "-o", "{ws}/plots", "--swap-delay-s", "exp:-1"], 2, ">= 0"),
    ("show-outdir-is-a-file", ["show", PLAN, "-o", "{ws}/afile.txt"], 2, "afile.txt"),
    ("report-output-is-a-folder", ["report", PLAN, "-o", "{ws}/out"], 2, "is a folder"),
    ("demo-outdir-is-a-file", ["demo", "-o", "{ws}/afile.txt"], 2, "afile.txt"),
    ("demo-bad-pop-size", ["demo", "-o", "{ws}/demo", "--pop-size", "2"], 2, "pop_size"),
    ("evaluate-unknown-node", ["evaluate", "{ws}/tiny.toml", "--route", "1,2,9,1"], 2, "9"),
    ("upload-missing-folder", ["upload", "{ws}/nope", "--connect", "udpout:127.0.0.1:9"], 2, "nope"),
    ("upload-unknown-uav", ["upload", "{ws}/out", "--firmware", "px4", "--uav", "9", "--connect", "udpout:127.0.0.1:9"], 2, "9"),
    (
        "upload-unreachable",
        [
            "upload",
            "{ws}/out",
            "--firmware",
            "px4",
            "--connect",
            "tcp:127.0.0.1:{port}",
            "--timeout",
            "0.5",
            "--allow-infeasible",
        ],
        3,
        "127.0.0.1",
    ),
    (
        "upload-no-heartbeat",
        [
            "upload",
            "{ws}/out",
            "--firmware",
            "px4",
            "--uav",
            "1",
            "--connect",
            "udpout:127.0.0.1:{port}",
            "--timeout",
            "0.5",
            "--allow-infeasible",
        ],
        3,
        "heartbeat",
    ),
    (
        "download-unreachable",
        ["download", "--connect", "tcp:127.0.0.1:{port}", "--timeout", "0.5", "-o", "{ws}/dl.plan"],
        3,
        "127.0.0.1",
    ),
    ("calibrate-missing-log", ["calibrate", "{ws}/nope.tlog"], 2, "nope.tlog"),
    ("unknown-command", ["fly"], 2, "fly"),
]


@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_bad_input(capsys, ws, case):
    """A bad input: `error: …` naming it, its exit code, no traceback, and no file written or changed."""
    _, args, want, words = case
    port = closed_port()
    argv = [a.format(ws=ws, port=port) for a in args]
    before = snapshot(ws)
    code, out, err = cli(capsys, *argv)
    assert code == want, (code, err)
    assert "error:" in err and words in err, err
    assert snapshot(ws) == before, "files were written or changed"


# --------------------------------------------------------------------------- through a real process


def _run(*args) -> subprocess.CompletedProcess:
    # The timeout is a hang guard only: the slowest of these (replan) takes ~7 s alone and was seen
    # past 60 s on a loaded machine before its hints had a budget.
    return subprocess.run(
        [sys.executable, "-m", "uavplan.cli", *map(str, args)], capture_output=True, text=True, cwd=ROOT, timeout=600
    )


def test_subprocess_help_and_bad_plan_no_traceback(ws):
    """`python -m uavplan.cli`: --help exits 0; an edited scenario exits 2 with one error line and no traceback."""
    r = _run("--help")
    assert r.returncode == 0 and "demo" in r.stdout
    r = _run("simulate", ws / "edited" / "out" / "plan.json")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.startswith("error: ") and "changed since" in r.stderr


def test_subprocess_unreachable_link_exit_3(ws):
    """An unreachable connection URL exits 3 with a message naming it, no traceback."""
    r = _run(
        "upload",
        ws / "out",
        "--firmware",
        "px4",
        "--connect",
        f"tcp:127.0.0.1:{closed_port()}",
        "--timeout",
        "0.5",
        "--allow-infeasible",
    )
    assert r.returncode == 3 and "Traceback" not in r.stderr and "error:" in r.stderr


def test_subprocess_simulate_bad_spec_exit_2(ws):
    """A bad --swap-delay-s through a real process: exit 2, a clear message, nothing on stdout."""
    r = _run("simulate", ws / "tout" / "plan.json", "--swap-delay-s", "uniform:0")
    assert r.returncode == 2 and r.stdout == "" and "uniform:A:B" in r.stderr and "Traceback" not in r.stderr
