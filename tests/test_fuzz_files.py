"""Bounded, seeded fuzz of the files uavplan reads back: damaged plan.json and manifests never crash."""

from __future__ import annotations

import copy
import json
import random
import shutil

import pytest

from uavplan.cli import main
from uavplan.errors import UavplanError

from tests.helpers import MISSIONS, QUICK_PLANNER as FAST

RUNS = 150  # per file kind; each is one in-process command on a 15-site plan (a few ms)
VALUES = [None, True, False, "", "x", "../x", 0, -1, 1, 2, 10**12, -0.0, 1.5, 1e308, [], [1], [[]], {}, {"a": 1}, float("nan")]


def _paths(doc, prefix=()):
    """Every (path, value) in a JSON tree, the root excluded."""
    if isinstance(doc, dict):
        items = doc.items()
    elif isinstance(doc, list):
        items = enumerate(doc)
    else:
        return
    for k, v in items:
        yield prefix + (k,), v
        yield from _paths(v, prefix + (k,))


def _mutate(doc, rng: random.Random) -> bytes:
    """One random edit of a JSON document: a value replaced, nudged or deleted, a key added, or the bytes damaged."""
    op = rng.random()
    text = json.dumps(doc, indent=2)
    if op < 0.08:  # truncated
        return text.encode()[: rng.randrange(len(text))]
    if op < 0.14:  # a byte that is not UTF-8
        b = bytearray(text.encode())
        b[rng.randrange(len(b))] = 0xFF
        return bytes(b)
    doc = copy.deepcopy(doc)
    path, value = rng.choice(list(_paths(doc)))
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    last = path[-1]
    if op < 0.30:
        del parent[last]
    elif op < 0.40 and isinstance(value, dict):
        value["unexpected_key"] = 1
    elif op < 0.55 and isinstance(value, (int, float)) and not isinstance(value, bool):
        parent[last] = rng.choice([value + 1, value - 1, -value, value * 10, 0])
    else:
        parent[last] = copy.deepcopy(rng.choice(VALUES))
    return json.dumps(doc, indent=2).encode()  # NaN is written as NaN, which json.loads accepts


@pytest.fixture(scope="module")
def p15_workspace(tmp_path_factory):
    """A real 2-UAV plan of paper-15 with its PX4 export: the files to damage."""
    ws = tmp_path_factory.mktemp("fuzz")
    shutil.copy(MISSIONS / "paper-15.toml", ws / "p15.toml")
    rc = main(["plan", str(ws / "p15.toml"), "-o", str(ws / "out"), "--uavs", "2", "--firmware", "px4", "-q"] + FAST)
    assert rc == 0
    return ws


def _one_error_line(err: str, name: str) -> bool:
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    return len(lines) == 1 and name in lines[0] and "Traceback" not in err


def test_fuzz_plan_json_report_and_export(p15_workspace, tmp_path, capsys):
    """RUNS randomly mutated plan.json copies: report/export exit 0, 1 or 2, never a traceback; a 2 names the file."""
    doc = json.loads((p15_workspace / "out" / "plan.json").read_text())
    rng = random.Random(12)
    shutil.copy(p15_workspace / "p15.toml", tmp_path / "p15.toml")
    (tmp_path / "out").mkdir()
    bad = tmp_path / "out" / "plan.json"
    refused = 0
    for i in range(RUNS):
        bad.write_bytes(_mutate(doc, rng))
        argv = ["report", str(bad), "-q", "--cycles", "3"] if i % 2 else ["export", str(bad), "-o", str(tmp_path / "ex"), "-q"]
        rc = main(argv)
        err = capsys.readouterr().err
        assert rc in (0, 1, 2), (i, argv[0], rc, err)
        if rc == 2:
            refused += 1
            assert _one_error_line(err, "plan.json"), (i, err)
    assert refused > RUNS // 2  # most edits matter: the check is not vacuous


def test_fuzz_manifest_load_and_upload_gate(p15_workspace, tmp_path):
    """RUNS randomly mutated manifests: reading the export and the upload's gate raise a named UavplanError or pass."""
    from uavplan.missions.formats import load_export
    from uavplan.missions.gates import upload_gate

    folder = tmp_path / "m"
    shutil.copytree(p15_workspace / "out", folder)
    man = folder / "missions-px4.json"
    doc = json.loads(man.read_text())
    rng = random.Random(21)
    refused = 0
    for i in range(RUNS):
        man.write_bytes(_mutate(doc, rng))
        try:
            load_export(folder, "px4")
            upload_gate(folder, "px4", allow_infeasible=False)
        except UavplanError as exc:
            refused += 1
            assert "missions-px4.json" in str(exc) or "uav" in str(exc), (i, str(exc))
    assert refused > RUNS // 2


def test_non_utf8_manifest_upload_is_one_error_exit_2(p15_workspace, tmp_path, capsys):
    """upload DIR with a non-UTF-8 manifest: exit 2 and one error naming the file (it used to crash)."""
    folder = tmp_path / "m"
    shutil.copytree(p15_workspace / "out", folder)
    (folder / "missions-px4.json").write_bytes(b"\xff\xfe{ not text")
    assert main(["upload", str(folder), "--connect", "udpout:127.0.0.1:9", "--timeout", "0.2"]) == 2
    assert _one_error_line(capsys.readouterr().err, "missions-px4.json")


@pytest.mark.parametrize(
    "edit, key",
    [
        (lambda d: d["uavs"][0].__setitem__("route", "1,2"), "uavs[0].route"),
        (lambda d: d.__setitem__("steps", 2), "steps"),
        (lambda d: d["uavs"][1].pop("nodes"), "uavs[1].nodes"),
        (lambda d: d.__setitem__("scenario", ["p15"]), "scenario"),
        (lambda d: d.__setitem__("history", [1, "x"]), "history"),
        (lambda d: d["uavs"][0].__setitem__("speed", 3), "uavs[0].speed"),
    ],
)
def test_hand_edited_plan_json_names_the_key(p15_workspace, tmp_path, capsys, edit, key):
    """A hand edit of plan.json is refused with exit 2 and a message naming the key."""
    d = json.loads((p15_workspace / "out" / "plan.json").read_text())
    edit(d)
    shutil.copy(p15_workspace / "p15.toml", tmp_path / "p15.toml")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "plan.json").write_text(json.dumps(d))
    assert main(["report", str(tmp_path / "out" / "plan.json")]) == 2
    err = capsys.readouterr().err
    assert _one_error_line(err, "plan.json") and key in err


def test_steps_edited_to_a_larger_value_is_a_named_error(p15_workspace, tmp_path, capsys):
    """`steps` raised by hand (routes no longer fit it): exit 2 naming the key, not a ValueError traceback."""
    d = json.loads((p15_workspace / "out" / "plan.json").read_text())
    d["steps"] = 3
    shutil.copy(p15_workspace / "p15.toml", tmp_path / "p15.toml")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "plan.json").write_text(json.dumps(d))
    assert main(["export", str(tmp_path / "out" / "plan.json"), "-o", str(tmp_path / "ex")]) == 2
    err = capsys.readouterr().err
    assert _one_error_line(err, "plan.json") and "steps" in err and not (tmp_path / "ex").exists()
