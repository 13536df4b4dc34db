"""Golden files: the exports of missions/tiny.toml (route 1,2,3,1) in both firmwares and all formats.

Regenerate after a deliberate format change with
    UAVPLAN_REGEN_GOLDEN=1 .venv/bin/pytest -q tests/formats/test_golden.py
and review the diff of tests/golden/ before committing it.
"""

from __future__ import annotations

import os
import re

import pytest

from uavplan.missions.formats import export_plan

from tests.helpers import GOLDEN

REGEN = os.environ.get("UAVPLAN_REGEN_GOLDEN") == "1"

# name -> export options; each case exports both firmwares and all formats into one folder
CASES = {
    "tiny-sortie": {},
    "tiny-continuous": {"swap": "continuous", "cycles": 2},
    "tiny-rtl": {"ret": "rtl", "acceptance_radius_m": 3.0, "hold_s": 2.0},
}
EXPECTED = [
    "fleet.geojson",
    "fleet.kml",
    "missions-ardupilot.json",
    "missions-px4.json",
    "uav1-ardupilot.plan",
    "uav1-ardupilot.waypoints",
    "uav1-px4.plan",
    "uav1-px4.waypoints",
]

_NUM = re.compile(r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


_HASH = re.compile(r'"scenario_sha256": "[0-9a-f]*"')
_SCENARIO_FILES = re.compile(r'"scenario_path": "[^"]*",\n  "scenario_files": \[[^\]]*\]')


def _masked(text: str) -> str:
    text = _HASH.sub('"scenario_sha256": "…"', text)
    return _SCENARIO_FILES.sub('"scenario_path": "…", "scenario_files": […]', text)


def same_text(got: str, want: str, rel: float = 1e-12) -> bool:
    """Equal text, numbers compared with a tiny relative tolerance (last-bit pyproj differences).

    The scenario file's hash in the manifests is masked: editing a comment in tiny.toml must not
    break the format's golden files. So are its path and its files' hashes (the path is relative to
    wherever the test exported; the golden copies say where tiny.toml is from tests/golden/CASE).
    """
    got, want = _masked(got), _masked(want)
    gs, ws = _NUM.split(got), _NUM.split(want)
    if gs != ws:
        return False
    for a, b in zip(_NUM.findall(got), _NUM.findall(want)):
        if a != b and abs(float(a) - float(b)) > rel * max(1.0, abs(float(b))):
            return False
    return True


@pytest.mark.parametrize("case", sorted(CASES))
def test_golden_exports(tiny_plan_and_scenario, tmp_path, case):
    """Every exported file for tiny (both firmwares, all formats) equals its golden copy."""
    plan, scen = tiny_plan_and_scenario
    export_plan(plan, scen, tmp_path, "both", **CASES[case])
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == EXPECTED
    gdir = GOLDEN / case
    if REGEN:
        gdir.mkdir(parents=True, exist_ok=True)
        for n in names:
            (gdir / n).write_bytes((tmp_path / n).read_bytes())
    for n in names:
        want = (gdir / n).read_text(encoding="utf-8")
        got = (tmp_path / n).read_text(encoding="utf-8")
        assert same_text(got, want), f"{case}/{n} differs from its golden file (UAVPLAN_REGEN_GOLDEN=1 to regenerate)"


def test_golden_waypoints_are_byte_exact(tiny_plan_and_scenario, tmp_path):
    """The .waypoints golden files match byte for byte (positions are degE7-rounded, so no pyproj noise)."""
    plan, scen = tiny_plan_and_scenario
    export_plan(plan, scen, tmp_path, "both", formats="waypoints")
    for fw in ("px4", "ardupilot"):
        n = f"uav1-{fw}.waypoints"
        assert (tmp_path / n).read_bytes() == (GOLDEN / "tiny-sortie" / n).read_bytes()


def test_same_text_detects_changes():
    """The golden comparator tolerates last-bit float noise but not a changed number or word."""
    assert same_text("a 1.0000000000000002 b", "a 1.0 b")
    assert not same_text("a 1.001 b", "a 1.0 b")
    assert not same_text("a 1.0 c", "a 1.0 b")
    assert same_text('"scenario_sha256": "00ab"', '"scenario_sha256": "ff12"')
