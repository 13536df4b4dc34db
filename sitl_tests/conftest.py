"""Fixtures of the SITL tests: plans and exports made once, vehicles started and stopped per test.

The vehicles come from the builds named by UAVPLAN_SITL_ARDUPILOT and UAVPLAN_SITL_PX4
(sitl_tests/harness.py, docs/LINK.md "SITL tests"); without them every test here skips with
the reason. PX4 tests share one lock (its ports are fixed) and one xdist group.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sitl_tests import harness

ROOT = Path(__file__).resolve().parents[1]

# Export styles of issue "every export uploads, verifies and flies": (folder, swap, cycles, return).
STYLES = [
    ("sortie-land", "sortie", 1, "land"),
    ("sortie-rtl", "sortie", 1, "rtl"),
    ("continuous-land", "continuous", 3, "land"),
    ("continuous-rtl", "continuous", 2, "rtl"),
]


def uavplan(*args: str, check: bool = False, timeout: float = 300.0) -> subprocess.CompletedProcess:
    """Run the uavplan command line as a user would (a separate process)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.run(
        [sys.executable, "-m", "uavplan", *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout
    )
    if check and p.returncode != 0:
        raise AssertionError(f"uavplan {' '.join(args)} exited {p.returncode}\n{p.stdout}\n{p.stderr}")
    return p


def export_continuous(plan_json: Path, out: Path, firmware: str, cycles: int) -> Path:
    """``plan_json`` exported for ``firmware`` as a continuous mission of ``cycles`` cycles into ``out``."""
    uavplan(
        "export",
        str(plan_json),
        "--firmware",
        firmware,
        "--swap",
        "continuous",
        "--cycles",
        str(cycles),
        "-o",
        str(out),
        "-q",
        check=True,
    )
    return out


def export_styles(plan_json: Path, out: Path, firmware: str) -> dict[str, Path]:
    """Every export style of ``plan_json`` for ``firmware``, one folder each."""
    dirs = {}
    for name, swap, cycles, ret in STYLES:
        d = out / f"{firmware}-{name}"
        uavplan(
            "export",
            str(plan_json),
            "--firmware",
            firmware,
            "--swap",
            swap,
            "--cycles",
            str(cycles),
            "--return",
            ret,
            "-o",
            str(d),
            "-q",
            check=True,
        )
        dirs[name] = d
    return dirs


def _shared_plan(tmp_path_factory, name: str, scenario: str) -> Path:
    """``uavplan plan SCENARIO`` made once for all xdist workers (a folder they share, a file lock).

    Skips (with the reasons) when no SITL build is configured: every test that reads the plan
    needs a vehicle, and planning paper-43 with the paper's settings takes half a minute or more.
    """
    import fcntl

    reasons = [r for r in (harness.ardupilot_skip_reason(), harness.px4_skip_reason()) if r]
    if len(reasons) == 2:
        pytest.skip("; ".join(reasons))
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # shared by the workers of one run
    out = root / f"plan-{name}"
    with open(root / f"plan-{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (out / "plan.json").is_file():
            uavplan("plan", scenario, "-o", str(out), "-q", check=True, timeout=600)
    return out / "plan.json"


@pytest.fixture(scope="session")
def demo_plan(tmp_path_factory) -> Path:
    """The demo's plan: the bundled 43-site mission for 3 UAVs, planned as `uavplan demo` plans it."""
    return _shared_plan(tmp_path_factory, "demo", "missions/paper-43.toml")


@pytest.fixture(scope="session")
def field6_plan(tmp_path_factory) -> Path:
    """missions/field-6.toml planned for its one UAV (copter timing): the flight tests' mission."""
    return _shared_plan(tmp_path_factory, "field6", "missions/field-6.toml")


@pytest.fixture(scope="session")
def field6_px4_plan(tmp_path_factory) -> Path:
    """missions/field-6.toml with [fleet] timing = "px4" (the measured PX4 table), planned: the PX4 flight test's mission."""
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent
    scen = root / "field-6-px4.toml"
    text = (ROOT / "missions" / "field-6.toml").read_text()
    assert 'timing = "copter"' in text
    tmp = scen.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(text.replace('timing = "copter"', 'timing = "px4"'))
    tmp.replace(scen)
    return _shared_plan(tmp_path_factory, "field6-px4", str(scen))


def plan_figures(plan_json: Path) -> dict:
    return json.loads(Path(plan_json).read_text())


def _vehicles(request, reason: str | None, start_one):
    """Yield a factory of vehicles; stop them all afterwards, printing their consoles if the test failed."""
    if reason:
        pytest.skip(reason)
    started: list[harness.SitlVehicle] = []

    def start(**kw) -> harness.SitlVehicle:
        v = start_one(**kw)
        started.append(v)
        return v

    yield start
    failed = getattr(request.node, "rep_call", None) is not None and request.node.rep_call.failed
    for v in started:
        if failed:
            print(v.console_tail())
        v.stop()


@pytest.fixture
def ardupilot(request):
    """A factory of fresh ArduCopter SITL vehicles (``ardupilot(sysid=2)``), stopped after the test."""
    yield from _vehicles(request, harness.ardupilot_skip_reason(), harness.start_ardupilot)


@pytest.fixture
def px4(request):
    """A factory for the one PX4 SITL vehicle this machine can run at a time."""
    yield from _vehicles(request, harness.px4_skip_reason(), harness.start_px4)


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    rep = yield
    setattr(item, f"rep_{rep.when}", rep)
    return rep
