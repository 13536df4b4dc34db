"""Paths and settings the test modules share (import them as ``from tests.helpers import MISSIONS``).

``tests`` is a package (``tests/__init__.py``), so pytest puts the checkout's root on ``sys.path``
and this module is importable from every test module, whatever folder it is in.
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent  # the checkout
MISSIONS = ROOT / "missions"  # the bundled scenarios
TINY = MISSIONS / "tiny.toml"  # 3 sites, 1 UAV: docs/MODEL.md's worked example
PAPER15 = MISSIONS / "paper-15.toml"
PAPER43 = MISSIONS / "paper-43.toml"
DATA = Path(__file__).resolve().parent / "data"  # bad and good input files, autopilot recordings
GOLDEN = Path(__file__).resolve().parent / "golden"  # expected exports (UAVPLAN_REGEN_GOLDEN=1 rewrites them)

# `uavplan plan/replan` options for real ACIGA on tiny settings (small population, few generations, one
# process): the CLI path end to end in well under a second per plan.
QUICK_PLANNER = ["--pop-size", "16", "--generations", "3", "--workers", "1"]
