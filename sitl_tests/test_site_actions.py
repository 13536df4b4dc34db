"""Site actions (issue 26) on the live vehicles: uavplan's own client uploads the recorded actions probe,
verify passes against what the vehicle returns, and each refused action is refused as recorded.

The offline half is tests/link/test_recordings.py (the recordings of tools/record_autopilots.py);
this re-checks it against the running firmware, so a new build that keeps a field differently or
starts to take a refused command fails here.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from sitl_tests.harness import m
from uavplan.errors import UploadError
from uavplan.link import Timeouts, connect, download_mission, mission_differences, upload_mission
from uavplan.missions.items import MissionItem

pytestmark = [pytest.mark.sitl]

RECORDINGS = Path(__file__).resolve().parents[1] / "tests" / "data" / "autopilots"
T = Timeouts(heartbeat_s=30.0, no_space_wait_s=30.0)


def _num(v):
    return math.nan if v == "NaN" else float(v)


def _items(case: dict) -> list[MissionItem]:
    return [
        MissionItem(
            seq=d["seq"],
            command=d["command"],
            frame=d["frame"],
            param1=_num(d["param1"]),
            param2=_num(d["param2"]),
            param3=_num(d["param3"]),
            param4=_num(d["param4"]),
            x_lat=d["x"] / 1e7,
            y_lon=d["y"] / 1e7,
            z_m=_num(d["z"]),
            autocontinue=d["autocontinue"],
        )
        for d in case["sent"]
    ]


def _check(v, fw: str) -> None:
    rec = json.loads((RECORDINGS / f"{fw}.json").read_text())
    actions = next(c for c in rec["cases"] if c["name"] == "actions")
    refused = [c for c in rec["cases"] if c["name"].startswith("refused-")]
    with connect(v.url) as link:
        sent = _items(actions)
        upload_mission(link, sent, timeouts=T)
        got = download_mission(link, timeouts=T)
        assert mission_differences(sent, got, fw) == []
        for case in refused:
            name = m.enums["MAV_MISSION_RESULT"][case["ack"]].name
            with pytest.raises(UploadError, match=name):
                upload_mission(link, _items(case), timeouts=T)


def test_site_actions_verify_and_refusals_on_ardupilot(ardupilot):
    _check(ardupilot(), "ardupilot")


@pytest.mark.xdist_group("px4")
def test_site_actions_verify_and_refusals_on_px4(px4):
    _check(px4(), "px4")
