"""Upload, download and compare missions on real autopilots (ArduPilot or PX4 SITL).

Runs only when UAVPLAN_SITL names one or more pymavlink connection URLs, comma-separated, one
per vehicle, e.g.::

    UAVPLAN_SITL=tcp:127.0.0.1:5760 .venv/bin/pytest -q sitl_tests          # ArduCopter SITL
    UAVPLAN_SITL=udpin:127.0.0.1:14550 .venv/bin/pytest -q sitl_tests       # PX4 SITL
    UAVPLAN_SITL=tcp:127.0.0.1:5760,tcp:127.0.0.1:5770 .venv/bin/pytest -q sitl_tests

How to start the simulators: docs/LINK.md. UAVPLAN_SITL_TIMEOUT (s, default 30) bounds the wait
for each vehicle's first heartbeat (a SITL still booting).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

URLS = [u.strip() for u in os.environ.get("UAVPLAN_SITL", "").split(",") if u.strip()]
if not URLS:
    pytest.skip(
        "UAVPLAN_SITL is not set: this module checks vehicles you started yourself "
        "(e.g. UAVPLAN_SITL=tcp:127.0.0.1:5760); test_ardupilot.py and test_px4.py start their own "
        "(UAVPLAN_SITL_ARDUPILOT / UAVPLAN_SITL_PX4; docs/LINK.md)",
        allow_module_level=True,
    )

from uavplan.link import (  # noqa: E402
    FleetJob,
    Timeouts,
    clear_mission,
    connect,
    download_mission,
    get_param,
    mission_differences,
    set_current,
    upload_fleet,
)
from uavplan.missions.items import build_mission  # noqa: E402
from uavplan.planning.plan import build_plan  # noqa: E402
from uavplan.model.scenario import load_scenario  # noqa: E402

pytestmark = pytest.mark.sitl
ROOT = Path(__file__).resolve().parents[1]
T = Timeouts(heartbeat_s=float(os.environ.get("UAVPLAN_SITL_TIMEOUT", "30")))


def bundled_plan(n: int):
    """tiny.toml's optimal route for one vehicle; paper-15 split into n UAVs for several."""
    if n == 1:
        scen = load_scenario(ROOT / "missions" / "tiny.toml")
        return scen, build_plan(scen, [((1, 2, 3), (1, 2, 3, 1))], seed=0, algorithm="given")
    scen = load_scenario(ROOT / "missions" / "paper-15.toml")
    ids = list(scen.node_ids)
    per = len(ids) // n
    parts = [tuple(ids[i * per : (i + 1) * per]) for i in range(n - 1)] + [tuple(ids[(n - 1) * per :])]
    longest = max(len(p) for p in parts)
    routes = [p + p[:1] * (longest - len(p)) for p in parts]
    return scen, build_plan(scen, list(zip(parts, routes)), seed=0, algorithm="given", steps=longest + 2)


def _entries():
    """(url, sysid or None) per vehicle; ``URL#SYSID`` addresses one of several vehicles behind one URL."""
    out = []
    for u in URLS:
        url, sep, sid = u.partition("#")
        out.append((url, int(sid) if sep else None))
    return out


@pytest.fixture(scope="module")
def vehicles():
    links = {}
    try:
        pairs = []
        for url, sysid in _entries():
            if url not in links:
                links[url] = connect(url)
            info = links[url].wait_heartbeat(sysid=sysid, timeout=T.heartbeat_s)
            assert info.firmware in ("px4", "ardupilot"), f"{url}: autopilot type {info.autopilot} is not PX4/ArduPilot"
            pairs.append((links[url], info))
        yield pairs
    finally:
        for link in links.values():
            link.close()


def _upload_all(vehicles, swap: str, cycles: int):
    scen, plan = bundled_plan(len(vehicles))
    jobs, missions = [], []
    for i, (link, info) in enumerate(vehicles):
        m = build_mission(plan, scen, i + 1, info.firmware, swap=swap, cycles=cycles)
        missions.append(m)
        jobs.append(FleetJob(uav_id=m.uav_id, link=link, mission=m, target=(info.sysid, info.compid)))
    results = upload_fleet(jobs, T)
    bad = [f"UAV {r.uav_id} ({URLS[i]}): {r.message}" for i, r in enumerate(results) if not r.ok]
    assert not bad, "; ".join(bad)
    return missions, results


def test_sortie_missions_upload_download_compare(vehicles):
    """Every UAV's one-cycle mission uploads, verifies, and a fresh download matches it item by item."""
    missions, results = _upload_all(vehicles, "sortie", 1)
    for (link, info), m, r in zip(vehicles, missions, results):
        got = download_mission(link, (info.sysid, info.compid), timeouts=T)
        assert mission_differences(m.wire_items(), got, info.firmware) == []
        for note in r.report.notes:
            print(f"sysid {info.sysid}: {note}")


def test_continuous_missions_set_params_first(vehicles):
    """--swap continuous: ArduPilot gets MIS_OPTIONS=4 and DISARM_DELAY=0 before the upload; all verify."""
    missions, results = _upload_all(vehicles, "continuous", 2)
    for (link, info), m, r in zip(vehicles, missions, results):
        if info.firmware == "ardupilot":
            assert dict(m.params) == {"MIS_OPTIONS": 4.0, "DISARM_DELAY": 0.0}
            assert get_param(link, "MIS_OPTIONS", (info.sysid, info.compid), timeouts=T)[0] == 4
            assert get_param(link, "DISARM_DELAY", (info.sysid, info.compid), timeouts=T)[0] == 0
        got = download_mission(link, (info.sysid, info.compid), timeouts=T)
        assert mission_differences(m.wire_items(), got, info.firmware) == []


def test_set_current_then_clear(vehicles):
    """Set-current is confirmed by the vehicle; clear-all leaves no mission (ArduPilot: only home)."""
    for link, info in vehicles:
        target = (info.sysid, info.compid)
        set_current(link, 2, target, timeouts=T)
        clear_mission(link, target, timeouts=T)
        left = download_mission(link, target, timeouts=T)
        assert len(left) == (1 if info.firmware == "ardupilot" else 0)
