"""watch, patrol and simulate with two bases 3 km apart (issue 27), against flying mocks at the two homes: each
vehicle starts at its own base, each UAV is timed with its own speed and its base's swap, the roster's sysids say
which vehicle is which, and every visit is credited to the right site."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from uavplan.cli import main
from uavplan.link import FleetJob, connect, upload_fleet
from uavplan.link.fleet import assign_targets
from uavplan.link.flying import FlyingAutopilot
from uavplan.missions.formats import load_export
from uavplan.model.geo import distance_m
from uavplan.ops.live import WatchOptions, run_watch
from uavplan.ops.patrol import PatrolSettings, run_patrol
from uavplan.ops.watch import load_watch_plan

SPEED = 100.0
NORTH = (-35.336312, 149.165230)
SOUTH = (-35.363261, 149.165230)  # 2990 m south of NORTH
SYSIDS = {1: 11, 2: 12}

SCENARIO = f"""\
name = "two-bases-watch"
[[bases]]
id = "north"
lat = {NORTH[0]}
lon = {NORTH[1]}
alt_amsl_m = 584
swap_s = 15
[[bases]]
id = "south"
lat = {SOUTH[0]}
lon = {SOUTH[1]}
alt_amsl_m = 584
swap_s = 60
[fleet]
steps = 5
altitude_m = 30
timing = "copter"
[planner]
seed = 0
[[uavs]]
id = 1
base = "north"
speed_mps = 10
sysid = {SYSIDS[1]}
[[uavs]]
id = 2
base = "south"
speed_mps = 8
sysid = {SYSIDS[2]}
[[nodes]]
id = 1
x_m = 150
y_m = 90
period_s = 400
[[nodes]]
id = 2
x_m = -130
y_m = 170
period_s = 400
[[nodes]]
id = 3
x_m = 140
y_m = -3090
period_s = 400
[[nodes]]
id = 4
x_m = -110
y_m = -2880
period_s = 400
[[nodes]]
id = 5
x_m = 40
y_m = -3210
period_s = 400
"""


@pytest.fixture(scope="module")
def planned(tmp_path_factory) -> Path:
    """The two-base scenario planned, and exported for ArduPilot twice: continuous 2 cycles, and sorties."""
    root = tmp_path_factory.mktemp("two-bases-watch")
    (root / "two-bases.toml").write_text(SCENARIO)
    assert main(["plan", str(root / "two-bases.toml"), "-o", str(root / "plan"), "-q"]) == 0
    for name, extra in (("continuous", ["--swap", "continuous", "--cycles", "2"]), ("sortie", [])):
        args = ["export", str(root / "plan" / "plan.json"), "--firmware", "ardupilot", "-o", str(root / name), "-q"]
        assert main(args + extra) == 0
        shutil.copy(root / "plan" / "plan.json", root / name / "plan.json")
    return root


def _copy(planned: Path, tmp_path: Path, name: str) -> Path:
    shutil.copytree(planned, tmp_path, dirs_exist_ok=True)
    return tmp_path / name


def _mocks(out: Path, speed: float = SPEED, **kw) -> list[FlyingAutopilot]:
    """A flying ArduCopter mock per UAV, at its mission's home (its pad at its own base), with the roster's sysid."""
    return [
        FlyingAutopilot(firmware="ardupilot", sysid=SYSIDS[m.uav_id], home=m.home, speed=speed, **kw).start()
        for m in load_export(out, "ardupilot")
    ]


def _events(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_each_uav_is_planned_and_watched_from_its_own_base(planned):
    out = planned / "continuous"
    wp, plan, scen, man = load_watch_plan(out, "ardupilot")
    assert {u.id: set(u.route) for u in plan.uavs} == {1: {1, 2}, 2: {3, 4, 5}}
    homes = {1: NORTH, 2: SOUTH}
    for uid, vp in wp.vehicles.items():
        assert distance_m(vp.home[0], vp.home[1], *homes[uid]) < 0.5, (uid, vp.home)
        assert vp.swap_s == pytest.approx(scen.for_uav(uid).swap_total_s)
    assert wp.vehicles[1].swap_s != wp.vehicles[2].swap_s  # each base's own swap (15 s and 60 s)
    assert [u["sysid"] for u in man["uavs"]] == [11, 12]


def test_watch_credits_every_visit_at_both_bases(planned, tmp_path):
    """Two flying mocks 3 km apart, uploaded by the library (no vehicle record): the watch finds them by the roster's
    sysids, credits each visit to its site and UAV, each gap is the plan's revisit, and no swap is late (the north
    base swaps in 15 s, the south one in 60 s: one swap time for both would make one of them late or early)."""
    out = _copy(planned, tmp_path, "continuous")
    mocks = _mocks(out, autostart=True)
    missions = load_export(out, "ardupilot")
    events: list[dict] = []
    seen: list = []

    def upload(targets, log) -> None:
        """Once the watch has settled its vehicles: upload (each mock then flies at once), before it watches."""
        seen.extend(targets)
        links = {mk.url: connect(mk.url) for mk in mocks}
        try:
            ts = assign_targets([(m.uav_id, mk.url) for m, mk in zip(missions, mocks)], links, planned=SYSIDS)
            jobs = [
                FleetJob(m.uav_id, links[t.url], m, (t.sysid, t.vehicle.compid), params=dict(m.params))
                for m, t in zip(missions, ts)
            ]
            assert all(r.ok for r in upload_fleet(jobs))
        finally:
            for link in links.values():
                link.close()

    try:
        for mk, m in zip(mocks, missions):  # each mock sits at its own base before it flies
            assert distance_m(mk.lat, mk.lon, m.home[0], m.home[1]) < 0.5
        res = run_watch(
            out,
            [mk.url for mk in mocks],
            WatchOptions(firmware="ardupilot", speed=SPEED, until_done=True, seconds=60, log_path=tmp_path / "w.jsonl"),
            emit=events.append,
            on_targets=upload,
        )
    finally:
        for mk in mocks:
            mk.stop()
    assert [(t.uav_id, t.sysid, t.reason) for t in seen] == [(1, 11, "[[uavs]] sysid 11"), (2, 12, "[[uavs]] sysid 12")]
    wp, plan, _, _ = load_watch_plan(out, "ardupilot")
    visits = [e for e in events if e["event"] == "visit"]
    owner = {s: u.id for u in plan.uavs for s in u.route}
    per_site: dict[int, int] = {}
    for e in visits:
        assert e["uav"] == owner[e["site"]] and e["sysid"] == SYSIDS[e["uav"]], e
        assert e["site"] == wp.vehicles[e["uav"]].seq_site[e["seq"]]
        per_site[e["site"]] = per_site.get(e["site"], 0) + 1
        if e["gap_s"] is not None:  # the revisit across the swap: the plan's, with the UAV's own speed and swap
            want = plan.uav(e["uav"]).max_revisit_s[e["site"]]
            assert abs(e["gap_s"] - want) <= 0.5, (e, want)
    assert per_site == {1: 2, 2: 2, 3: 2, 4: 2, 5: 2}
    kinds = {e.get("kind") for e in events if e["event"] == "alarm"}
    assert not kinds & {"overdue", "late-swap", "lost", "wrong-mission"}, kinds
    assert not res.overdue


def test_patrol_flies_both_bases_sorties_and_relaunches_each(planned, tmp_path):
    out = _copy(planned, tmp_path, "sortie")
    speed = SPEED / 2  # at 100x, beside the other tests on 2 cores, one visit in ten runs went unreported
    mocks = _mocks(out, speed)
    try:
        assert main(["upload", str(out)] + [a for mk in mocks for a in ("--connect", mk.url)] + ["--timeout", "5", "-q"]) == 0
        res = run_patrol(
            out,
            [mk.url for mk in mocks],
            WatchOptions(firmware="ardupilot", speed=speed, seconds=120, yes=True, log_path=tmp_path / "p.jsonl"),
            PatrolSettings(swap="auto", swap_wait_s=10.0, cycles=2, min_battery_pct=0),
        )
    finally:
        for mk in mocks:
            mk.stop()
    assert res.launched and res.sorties == {1: 2, 2: 2}
    ev = _events(res.log_path)
    visits = [e for e in ev if e["event"] == "visit"]
    assert {(e["site"], e["sysid"]) for e in visits} == {(1, 11), (2, 11), (3, 12), (4, 12), (5, 12)}
    assert all(sum(1 for e in visits if e["site"] == s) >= 2 for s in range(1, 6))
    kinds = {e.get("kind") for e in ev if e["event"] == "alarm"}
    assert not kinds & {"lost", "overdue", "launch-failed", "wrong-mission", "sortie-incomplete"}, kinds


def test_simulate_a_two_base_plan(planned, capsys):
    assert main(["simulate", str(planned / "plan" / "plan.json"), "--cycles", "3", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    plan = json.loads((planned / "plan" / "plan.json").read_text())
    want = {s: r for u in plan["uavs"] for s, r in u["max_revisit_s"].items()}
    # the simulation's own clock gives each site the plan's revisit: each UAV with its speed and its base's swap
    assert data["max_revisit_s"] == pytest.approx(want, rel=1e-9) and data["violations"] == []
    loops = {u["id"]: u["loop_period_s"] - u["flight_time_s"] for u in data["uavs"]}
    assert loops == pytest.approx({1: 15.0, 2: 60.0})


def test_one_watch_follows_a_fleet_of_two_firmwares(tmp_path):
    """A split export (UAV 1 PX4 at the north base, UAV 2 ArduPilot at the south one): one `upload` and one `watch`
    with no firmware named follow both, each vehicle's visits credited to its own sites with the plan's revisits."""
    text = SCENARIO.replace("speed_mps = 10\n", 'speed_mps = 10\nfirmware = "px4"\n').replace(
        "speed_mps = 8\n", 'speed_mps = 8\nfirmware = "ardupilot"\n'
    )
    (tmp_path / "mixed.toml").write_text(text)
    out = tmp_path / "out"
    assert main(["plan", str(tmp_path / "mixed.toml"), "-o", str(tmp_path / "plan"), "--no-export", "-q"]) == 0
    args = ["export", str(tmp_path / "plan" / "plan.json"), "-o", str(out), "--swap", "continuous", "--cycles", "2", "-q"]
    assert main(args) == 0  # --firmware auto: each UAV its own
    assert (out / "uav1-px4.plan").is_file() and (out / "uav2-ardupilot.waypoints").is_file()
    missions = {m.uav_id: m for m in load_export(out)}
    assert {u: m.firmware for u, m in missions.items()} == {1: "px4", 2: "ardupilot"}
    mocks = [
        FlyingAutopilot(
            firmware=missions[u].firmware, sysid=SYSIDS[u], home=missions[u].home, speed=SPEED, autostart=True
        ).start()
        for u in (1, 2)
    ]
    events: list[dict] = []
    try:
        urls = [a for mk in mocks for a in ("--connect", mk.url)]
        assert main(["upload", str(out)] + urls + ["--timeout", "5", "-q"]) == 0
        wp, plan, _, man = load_watch_plan(out)
        assert man["firmware"] == "own" and sorted(man["firmwares"]) == ["ardupilot", "px4"]
        res = run_watch(
            out,
            [mk.url for mk in mocks],
            WatchOptions(speed=SPEED, until_done=True, seconds=60, log_path=tmp_path / "w.jsonl"),
            emit=events.append,
        )
    finally:
        for mk in mocks:
            mk.stop()
    checks = {e["uav"]: e["ok"] for e in events if e["event"] == "mission-check"}
    assert checks == {1: True, 2: True}
    owner = {s: u.id for u in plan.uavs for s in u.route}
    visits = [e for e in events if e["event"] == "visit"]
    assert visits and all(e["uav"] == owner[e["site"]] and e["sysid"] == SYSIDS[e["uav"]] for e in visits)
    assert {e["site"] for e in visits} == {1, 2, 3, 4, 5}
    assert not res.overdue


def test_one_patrol_relaunches_a_px4_and_an_ardupilot_each_with_its_own_start(tmp_path):
    """A split sortie export: the patrol starts each vehicle as its firmware wants (ArduPilot AUTO + arm, PX4
    mission start), and both fly two sorties."""
    text = SCENARIO.replace("speed_mps = 10\n", 'speed_mps = 10\nfirmware = "px4"\n').replace(
        "speed_mps = 8\n", 'speed_mps = 8\nfirmware = "ardupilot"\n'
    )
    (tmp_path / "mixed.toml").write_text(text)
    out = tmp_path / "out"
    assert main(["plan", str(tmp_path / "mixed.toml"), "-o", str(out), "-q"]) == 0
    missions = {m.uav_id: m for m in load_export(out)}
    speed = SPEED / 2
    mocks = [
        FlyingAutopilot(firmware=missions[u].firmware, sysid=SYSIDS[u], home=missions[u].home, speed=speed).start()
        for u in (1, 2)
    ]
    try:
        urls = [a for mk in mocks for a in ("--connect", mk.url)]
        assert main(["upload", str(out)] + urls + ["--timeout", "5", "-q"]) == 0
        res = run_patrol(
            out,
            [mk.url for mk in mocks],
            WatchOptions(speed=speed, seconds=120, yes=True, log_path=tmp_path / "p.jsonl"),
            PatrolSettings(swap="auto", swap_wait_s=10.0, cycles=2, min_battery_pct=0),
        )
    finally:
        for mk in mocks:
            mk.stop()
    assert res.launched and res.sorties == {1: 2, 2: 2}
    visits = [e for e in _events(res.log_path) if e["event"] == "visit"]
    assert {(e["site"], e["sysid"]) for e in visits} == {(1, 11), (2, 11), (3, 12), (4, 12), (5, 12)}
