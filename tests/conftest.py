"""Shared fixtures: paths to the bundled missions and test data."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"
DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture
def tiny_path() -> Path:
    return MISSIONS / "tiny.toml"


@pytest.fixture
def tiny():
    from uavplan.scenario import load_scenario

    return load_scenario(MISSIONS / "tiny.toml")
