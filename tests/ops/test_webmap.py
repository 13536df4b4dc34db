"""The operator's map (issue 28; uavplan/ops/webmap.py): its data, its server's rules, and the page in a real browser.

The browser tests drive the OS's Chromium (Debian package ``chromium``) with Playwright; they skip, saying why,
when either is missing (``.ci/run`` installs Chromium when it can). Screenshots of each view are saved under
``UAVPLAN_TEST_ARTIFACTS`` (default: ``test-artifacts/`` in the checkout) and checked to be more than a blank page.
"""

from __future__ import annotations

import json
import os
import shutil
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from uavplan.ops.webmap import MapServer, is_loopback, map_data, plan_site_status, site_status
from tests.helpers import MISSIONS, ROOT

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
# The browser tests share the PX4 SITL tests' xdist group: Chromium is the heaviest thing the unit tests run, and
# PX4 SIH, which runs on the host's clock, flew its patrol 9-10 % slow beside it on the 2-core CI host (0.2 % alone).
BROWSER = pytest.mark.xdist_group("px4")
ARTIFACTS = Path(os.environ.get("UAVPLAN_TEST_ARTIFACTS", ROOT / "test-artifacts"))


@pytest.fixture(scope="module")
def paper43():
    from uavplan.model.scenario import load_scenario
    from uavplan.planning.allocate import balance

    scen = load_scenario(MISSIONS / "paper-43.toml")
    plan = balance(scen, uavs=3, seed=0)
    return plan, scen


def _get(url: str) -> tuple[int, bytes, str]:
    try:
        with urllib.request.urlopen(url, timeout=10) as r:
            return r.status, r.read(), r.headers.get("Content-Type", "")
    except urllib.error.HTTPError as e:
        return e.code, e.read(), e.headers.get("Content-Type", "")


# --------------------------------------------------------------------------- data and server


def test_map_data_has_every_site_and_route_as_flown(paper43):
    plan, scen = paper43
    d = map_data(plan, scen)
    assert [s["site"] for s in d["sites"]] == [n.id for n in scen.nodes]
    assert [r["uav"] for r in d["routes"]] == [1, 2, 3]
    for r, u in zip(d["routes"], plan.uavs):
        assert r["points"][0] == r["points"][-1]  # from its pad and back
        assert len(r["points"]) == len(u.route) + 2  # no zones: straight legs
    assert json.loads(json.dumps(d, allow_nan=False)) == d


def test_map_data_draws_routes_through_the_corners_and_the_zones():
    from uavplan.model.scenario import load_scenario
    from uavplan.planning.allocate import balance

    scen = load_scenario(MISSIONS / "field-zones.toml")
    plan = balance(scen, uavs=1, seed=0)
    d = map_data(plan, scen)
    corners = sum(map(len, scen.route_corners(list(plan.uav(1).route), 1)))
    assert corners > 0
    assert len(d["routes"][0]["points"]) == len(plan.uav(1).route) + 2 + corners
    assert [(z["name"], z["kind"]) for z in d["zones"]] == [(z.name, z.kind) for z in scen.airspace.zones]
    assert d["zones"][1]["circle"]["radius_m"] == 30.0
    assert len(d["rally"]) == 1


def test_map_data_has_every_base_and_each_pad_at_its_own(two_bases):
    """Several bases (issue 27): each base where it is with its UAVs and their colours, each pad at its UAV's base,
    each route from that pad; a one-base map has no "bases" (as before)."""
    plan, scen = two_bases
    d = map_data(plan, scen)
    assert [(b["id"], b["lat"], b["lon"], b["uavs"], b["swap_s"]) for b in d["bases"]] == [
        ("north", -35.3402, 149.165, [1, 2], 90.0),
        ("south", -35.3672, 149.165, [3], 60.0),
    ]
    assert d["bases"][0]["colours"] == ["#0072B2", "#E69F00"] and d["bases"][1]["colours"] == ["#009E73"]
    assert [(p["uav"], p["base"]) for p in d["pads"]] == [(1, "north"), (2, "north"), (3, "south")]
    for p, r in zip(d["pads"], d["routes"]):
        assert r["points"][0] == r["points"][-1] == [p["lat"], p["lon"]]
    assert d["pads"][2]["lat"] == -35.3672  # UAV 3 alone at south: its base itself


def test_one_base_map_data_has_no_bases(paper43):
    d = map_data(*paper43)
    assert "bases" not in d and all("base" not in p for p in d["pads"])


@pytest.mark.parametrize(
    ("site", "want"),
    [
        ({"status": "waiting", "last_visit_t": None, "next_uav": 1, "period_s": 100}, "due"),
        ({"status": "no visit due", "last_visit_t": None, "next_uav": None, "period_s": 100}, "unserved"),
        ({"status": "ok", "last_visit_t": 5.0, "since_s": 10.0, "period_s": 100}, "ok"),
        ({"status": "ok", "last_visit_t": 5.0, "since_s": 80.0, "period_s": 100}, "due"),
        ({"status": "soon", "last_visit_t": 5.0, "since_s": 99.0, "period_s": 100}, "due"),
        ({"status": "overdue", "last_visit_t": 5.0, "since_s": 101.0, "period_s": 100}, "overdue"),
        ({"status": "no visit due", "last_visit_t": 5.0, "since_s": 30.0, "period_s": 100}, "ok"),  # its clock's colour
        ({"status": "no visit due", "last_visit_t": 5.0, "since_s": 130.0, "period_s": 100}, "overdue"),
    ],
)
def test_site_status_colours_the_watch_clock(site, want):
    assert site_status(site) == want


def test_plan_view_marks_the_sites_a_plan_misses():
    assert plan_site_status({"uav": 1, "planned_revisit_s": 90.0, "period_s": 100}) == "ok"
    assert plan_site_status({"uav": 1, "planned_revisit_s": 110.0, "period_s": 100}) == "overdue"
    assert plan_site_status({"uav": None, "planned_revisit_s": None, "period_s": 100}) == "unserved"


def test_server_serves_the_page_and_state_and_refuses_bad_requests(paper43):
    plan, scen = paper43
    with MapServer(map_data(plan, scen)) as web:
        assert web.url.startswith("http://127.0.0.1:")
        code, body, ctype = _get(web.url)
        assert code == 200 and b"leaflet.js" in body and ctype.startswith("text/html")
        code, body, _ = _get(web.url + "leaflet.js")
        assert code == 200 and len(body) > 100_000  # shipped with the package, nothing fetched
        code, body, ctype = _get(web.url + "state.json")
        st = json.loads(body)
        assert code == 200 and ctype == "application/json"
        assert st["kind"] == "plan" and len(st["sites"]) == 43 and {s["status"] for s in st["sites"]} <= {"ok", "overdue"}
        code, body, _ = _get(web.url + "no/such/page")
        assert code == 404 and "no such page" in json.loads(body)["error"]
        req = urllib.request.Request(web.url + "state.json", data=b"{}", method="POST")
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(req, timeout=10)
        assert e.value.code == 405  # read-only
        code, body, _ = _get(web.url + "%ff%fe/..%2f..%2fetc%2fpasswd")
        assert code == 404 and "error" in json.loads(body)  # a 4xx with its reason, no file outside the page's


def test_a_token_guards_the_map_off_loopback(paper43):
    plan, scen = paper43
    assert not is_loopback("192.168.1.20") and not is_loopback("0.0.0.0") and is_loopback("127.0.0.1") and is_loopback("::1")
    with MapServer(map_data(plan, scen), token="s3cret-token") as web:  # what a --bind off loopback gets
        base = web.url.split("?")[0]
        assert web.url.endswith("?token=s3cret-token")
        for path in ("", "state.json", "events", "app.js"):
            code, body, _ = _get(base + path)
            assert code == 403 and "access token" in json.loads(body)["error"], path
        assert _get(base + "state.json?token=wrong")[0] == 403
        assert _get(base + "state.json?token=s3cret-token")[0] == 200


def test_bad_web_options_are_refused_with_the_value():
    from uavplan.errors import UavplanError

    with pytest.raises(UavplanError, match=r"tiles must be a URL template with \{z\}, \{x\} and \{y\}"):
        MapServer({"sites": []}, tiles="http://example/tiles.png")
    with pytest.raises(UavplanError, match="port must be a whole number 0-65535, got 70000"):
        MapServer({"sites": []}, port=70000)


def test_events_stream_sends_the_state_on_every_update(paper43):
    plan, scen = paper43
    with MapServer(map_data(plan, scen), live=True) as web:
        got: list[dict] = []

        def read() -> None:
            with urllib.request.urlopen(web.url + "events", timeout=10) as r:
                for raw in r:
                    line = raw.decode().strip()
                    if line.startswith("data: "):
                        got.append(json.loads(line[6:]))
                        if len(got) == 2:
                            return

        th = threading.Thread(target=read, daemon=True)
        th.start()
        time.sleep(0.5)
        web.update(
            {
                "t": 12.0,
                "sites": [{"site": 1, "status": "ok", "last_visit_t": 10.0, "since_s": 2.0, "period_s": 1500}],
                "vehicles": [],
                "alarms": [],
            }
        )
        th.join(timeout=10)
        assert len(got) == 2
        assert got[0]["kind"] == "live" and got[0]["sites"][0]["status"] == "due"  # waiting for its first visit
        assert got[1]["t"] == 12.0 and got[1]["sites"] == [
            {"site": 1, "status": "ok", "watch_status": "ok", "last_visit_t": 10.0, "since_s": 2.0, "period_s": 1500, "name": ""}
        ]


# --------------------------------------------------------------------------- the page in a real browser


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None:
        pytest.skip("no Chromium on this machine (Debian: apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("playwright is not installed (pip install playwright; it drives the OS's Chromium)")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"])
        yield b
        b.close()


def _page(browser, url: str):
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    page.wait_for_selector("body[data-ready='1']", timeout=20_000)
    return page, errors


def _screenshot(page, name: str) -> Path:
    """Save a screenshot as a test artifact and check it is not blank: many colours, and not one flat field."""
    import matplotlib.image as mpimg

    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path))
    img = mpimg.imread(path)[..., :3]
    colours = np.unique((img.reshape(-1, 3) * 255).astype(np.uint8), axis=0)
    assert len(colours) > 50, f"{path}: only {len(colours)} colours: a blank page?"
    assert float(img.std()) > 0.05, f"{path}: nearly uniform"
    return path


@BROWSER
def test_the_plan_page_shows_43_sites_and_3_routes(browser, paper43):
    plan, scen = paper43
    with MapServer(map_data(plan, scen)) as web:
        page, errors = _page(browser, web.url)
        assert page.locator("path.site[data-site]").count() == 43
        assert page.locator("path.route").count() == 3
        assert page.locator("#sites tbody tr").count() == 43
        assert sorted(int(x) for x in page.locator("path.site").evaluate_all("es => es.map(e => e.dataset.site)")) == list(
            range(1, 44)
        )
        assert page.locator(".leaflet-control-scale").count() == 1 and page.locator(".north").count() == 1
        # The site table sorts: by period, then the other way.
        page.click("#sites th[data-sort='period_s']")
        col = page.locator("#sites tbody tr td:nth-child(5)").all_inner_texts()
        assert col == sorted(col, key=float)
        page.click("#sites th[data-sort='period_s']")
        col = page.locator("#sites tbody tr td:nth-child(5)").all_inner_texts()
        assert col == sorted(col, key=float, reverse=True)
        _screenshot(page, "map-plan-paper43")
        assert errors == []


@BROWSER
def test_the_zones_and_rally_points_are_drawn(browser):
    from uavplan.model.scenario import load_scenario
    from uavplan.planning.allocate import balance

    scen = load_scenario(MISSIONS / "field-zones.toml")
    plan = balance(scen, uavs=1, seed=0)
    with MapServer(map_data(plan, scen)) as web:
        page, errors = _page(browser, web.url)
        kinds = page.locator("path.zone").evaluate_all("es => es.map(e => e.dataset.kind)")
        assert sorted(kinds) == ["keep-in", "keep-out", "keep-out"]
        assert page.locator("[data-rally]").count() == 1
        _screenshot(page, "map-plan-zones")
        assert errors == []


@BROWSER
def test_a_two_base_plan_shows_both_bases_ringed_in_their_uavs_colours(browser, two_bases):
    """Several bases (issue 27): a marker per base (data-base its id, data-uavs its UAVs) named on the map, ringed in
    its UAVs' colours; each UAV's pad a dot at its own base; a route per UAV."""
    plan, scen = two_bases
    with MapServer(map_data(plan, scen)) as web:
        page, errors = _page(browser, web.url)
        bases = page.locator(".base[data-base]")
        assert bases.count() == 2
        assert bases.evaluate_all("es => es.map(e => [e.dataset.base, e.dataset.uavs])") == [["north", "1,2"], ["south", "3"]]
        assert page.locator(".base[data-base='south'] .base-id").inner_text() == "south"
        ring = page.locator(".base[data-base='north'] .base-mark").evaluate("e => getComputedStyle(e).boxShadow")
        assert "rgb(0, 114, 178)" in ring and "rgb(230, 159, 0)" in ring  # UAV 1's and UAV 2's colours
        pads = page.locator("path.pad").evaluate_all("es => es.map(e => [e.dataset.pad, e.dataset.padBase])")
        assert pads == [["1", "north"], ["2", "north"], ["3", "south"]]
        assert page.locator("path.route").count() == 3
        # the south base is drawn south of the north one, on screen
        ys = [bases.nth(k).bounding_box()["y"] for k in range(2)]
        assert ys[1] > ys[0] + 50
        _screenshot(page, "map-plan-two-bases")
        assert errors == []


def _fill(page, site: int) -> str:
    return page.locator(f"path.site[data-site='{site}']").get_attribute("fill") or ""


@BROWSER
def test_live_statuses_reach_the_page_and_an_overdue_site_turns_red(browser, paper43):
    plan, scen = paper43
    with MapServer(map_data(plan, scen), live=True) as web:
        page, errors = _page(browser, web.url)
        assert page.locator("path.site[data-status='due']").count() == 43  # all waiting for a first visit
        snap = {
            "t": 2000.0,
            "sites": [
                {"site": 1, "status": "overdue", "last_visit_t": 100.0, "since_s": 1900.0, "period_s": 1500},
                {"site": 2, "status": "ok", "last_visit_t": 1990.0, "since_s": 10.0, "period_s": 1500},
            ],
            "vehicles": [{"uav": 1, "state": "flying", "lat": -35.36, "lon": 149.16, "heading_deg": 45.0, "battery_pct": 80, "mode": "AUTO", "next_site": 3, "alt_m": 40}],
            "alarms": [{"kind": "overdue", "site": 1, "message": "site 1 is overdue by 400 s"}],
        }  # fmt: skip
        web.update(snap)
        page.wait_for_selector("path.site[data-site='1'][data-status='overdue']", timeout=5_000)
        assert _fill(page, 1) == "#e53935"  # red
        assert _fill(page, 2) == "#43a047"  # green
        assert page.locator("[data-vehicle='1'][data-state='flying']").count() == 1
        assert "site 1 is overdue" in page.inner_text("#alarms")
        _screenshot(page, "map-live-overdue")
        assert errors == []


@BROWSER
def test_a_flying_mocks_visit_turns_its_site_from_due_to_ok_within_2_s(browser, tmp_path):
    """uavplan watch --web over a flying mock: the page shows the site waiting (due) until the watch credits a
    visit, then ok, at most 2 s after the watch's visit event."""
    from uavplan.missions.formats import load_export, prepare_export, write_export
    from uavplan.link import connect, upload_and_verify
    from uavplan.link.flying import FlyingAutopilot
    from uavplan.model.scenario import load_scenario
    from uavplan.ops.live import WatchOptions, run_watch
    from uavplan.planning.allocate import balance
    from uavplan.planning.plan import save_plan

    scen = load_scenario(MISSIONS / "field-6.toml")
    plan = balance(scen, uavs=1, seed=0)
    out = tmp_path / "out"
    files, mans = prepare_export(plan, scen, "ardupilot")
    write_export(out, files, mans)
    save_plan(plan, out / "plan.json")
    (m,) = load_export(out, "ardupilot")
    speed = 10.0  # the first site at about 4 s of wall time
    mock = FlyingAutopilot(firmware="ardupilot", sysid=1, home=m.home, speed=speed, autostart=False).start()
    urls: list[str] = []
    visits: list[tuple[float, int]] = []
    done = threading.Event()

    def emit(e: dict) -> None:
        if e["event"] == "visit":
            visits.append((time.monotonic(), e["site"]))

    def watch() -> None:
        try:
            run_watch(
                out,
                [mock.url],
                WatchOptions(speed=speed, seconds=25, heartbeat_s=5, web_port=0, log_path=tmp_path / "w.jsonl"),
                emit=emit,
                on_web=urls.append,
            )
        finally:
            done.set()

    try:
        with connect(mock.url) as link:
            upload_and_verify(link, m, params=dict(m.params))
        th = threading.Thread(target=watch, daemon=True)
        th.start()
        deadline = time.monotonic() + 20
        while not urls and time.monotonic() < deadline:
            time.sleep(0.05)
        assert urls, "the watch never served its map"
        page, errors = _page(browser, urls[0])
        first = plan.uav(1).route[0]
        assert page.locator(f"path.site[data-site='{first}']").get_attribute("data-status") == "due"
        mock.start_mission()
        page.wait_for_selector(f"path.site[data-site='{first}'][data-status='ok']", timeout=60_000)
        seen = time.monotonic()
        t_visit = next(t for t, s in visits if s == first)
        assert seen - t_visit <= 2.0, f"the page showed the visit {seen - t_visit:.2f} s after the watch credited it"
        assert page.locator("[data-vehicle='1']").count() == 1
        _screenshot(page, "map-live-flying")
        assert errors == []
    finally:
        mock.stop()
        done.wait(timeout=60)


def test_serve_command_serves_and_refuses_a_missing_plan(tmp_path, capsys):
    from uavplan.cli import main

    rc = main(["serve", str(tmp_path / "nowhere"), "--port", "0", "--seconds", "0.2"])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and "nowhere" in err
    (tmp_path / "out").mkdir()
    assert main(["plan", str(MISSIONS / "tiny.toml"), "-o", str(tmp_path / "out"), "--workers", "1", "-q"]) == 0
    rc = main(["serve", str(tmp_path / "out"), "--port", "0", "--seconds", "0.3"])
    err = capsys.readouterr().err
    assert rc == 0 and "map: http://127.0.0.1:" in err


def test_a_value_not_yet_known_is_null_not_a_broken_state(paper43):
    plan, scen = paper43
    with MapServer(map_data(plan, scen), live=True) as web:
        web.update({"t": 1.0, "sites": [], "vehicles": [{"uav": 1, "state": "ground", "lag_s": float("nan")}], "alarms": []})
        code, body, _ = _get(web.url + "state.json")
        assert code == 200 and json.loads(body)["vehicles"][0]["lag_s"] is None
