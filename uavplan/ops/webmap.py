"""The operator's map (issue 28): the plan and the live patrol in one local web page.

``uavplan serve OUT/`` shows a plan; ``watch --web`` and ``patrol --web`` show the live patrol (docs/WATCH.md,
"The map"). One page, served by ``MapServer`` from the standard library's HTTP server:

* ``GET /``: the page (``uavplan/ops/web/``: index.html, app.js, app.css and Leaflet 1.9.4, BSD-2, shipped in the
  package: nothing is fetched at run time). Without ``--tiles`` the map draws on a plain background with a scale
  bar, a north arrow and the cursor's lat/lon; ``--tiles URL-TEMPLATE`` adds a tile layer (an offline tile server,
  or a folder of tiles served by one).
* ``GET /state.json``: the state the page draws (``state()``): the plan's map (``map_data``), and live the watch's
  snapshot (the same site, vehicle and alarm objects as the event log and ``watch --json``) with each site's map
  status (``site_status``) and the latest events.
* ``GET /events``: server-sent events, one ``state`` message per watch tick (4 a second) and a heartbeat.

Read-only: the server answers GET and HEAD only, and nothing it serves reaches a vehicle. It binds to loopback
(127.0.0.1) unless told ``bind``; any other address needs the random access token it prints, carried by the page
as ``?token=``. A bad request gets a 4xx and a one-line JSON reason, never a traceback.
"""

from __future__ import annotations

import ipaddress
import json
import math
import secrets
import socket
import threading
import time
from collections import deque
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

from uavplan.errors import UavplanError

WEB = Path(__file__).with_name("web")
STATIC = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/index.html": ("index.html", "text/html; charset=utf-8"),
    "/app.js": ("app.js", "text/javascript; charset=utf-8"),
    "/app.css": ("app.css", "text/css; charset=utf-8"),
    "/leaflet.js": ("leaflet.js", "text/javascript; charset=utf-8"),
    "/leaflet.css": ("leaflet.css", "text/css; charset=utf-8"),
    "/LEAFLET-LICENSE": ("LEAFLET-LICENSE", "text/plain; charset=utf-8"),
}
DUE_FRACTION = 0.8  # a site is "due" (amber) from 80 % of its period since its last visit
RECENT_EVENTS = 50  # events kept for the page's alarm list
HEARTBEAT_S = 15.0  # an SSE comment this often keeps proxies and browsers from closing an idle stream
SITE_STATUSES = ("ok", "due", "overdue", "unserved")


def uav_colour(uav_id: int) -> str:
    """#RRGGBB of UAV ``uav_id`` on the map: the plots' and the GeoJSON/KML exports' palette."""
    from uavplan.missions.formats.geo_export import uav_colour as exported

    return exported(uav_id)


# --------------------------------------------------------------------------- what the page draws


def map_data(plan, scenario) -> dict[str, Any]:
    """The plan's map: base, pads, sites (with the plan's longest revisit), each UAV's route as flown (through the
    corners round the zones), the zones and the rally points. JSON-ready; positions [lat, lon] degrees. With several
    bases (issue 27) also ``bases`` (id, lat, lon, max_uavs, swap_s, its UAVs and their colours), each pad its base."""
    plane = scenario.plane
    owner = {nid: u.id for u in plan.uavs for nid in u.nodes}
    worst: dict[int, float] = {}
    for u in plan.uavs:
        for nid, r in u.max_revisit_s.items():
            worst[nid] = max(worst.get(nid, 0.0), float(r))
    sites = []
    for n in scenario.nodes:
        r = worst.get(n.id)
        sites.append(
            {
                "site": n.id,
                "name": n.name,
                "lat": round(n.lat, 7),
                "lon": round(n.lon, 7),
                "period_s": float(n.period_s),
                "uav": owner.get(n.id),
                "planned_revisit_s": None if r is None or not math.isfinite(r) else round(r, 1),
            }
        )
    routes = []
    pads = []
    for u in plan.uavs:
        lat0, lon0 = scenario.pad_geo(u.id)
        pads.append({"uav": u.id, "lat": round(lat0, 7), "lon": round(lon0, 7)})
        if getattr(scenario, "multi", False):  # its pad at its own base (issue 27)
            pads[-1]["base"] = scenario.base_of(u.id).id
        corners = scenario.route_corners(list(u.route), u.id)
        pts: list[list[float]] = [[round(lat0, 7), round(lon0, 7)]]
        for k, nid in enumerate(u.route):
            pts += [[round(a, 7), round(b, 7)] for a, b in corners[k]]
            n = scenario.node(nid)
            pts.append([round(n.lat, 7), round(n.lon, 7)])
        pts += [[round(a, 7), round(b, 7)] for a, b in corners[-1]]
        pts.append([round(lat0, 7), round(lon0, 7)])
        routes.append(
            {"uav": u.id, "colour": uav_colour(u.id), "route": list(u.route), "points": pts, "feasible": bool(u.feasible)}
        )
    zones, rally = [], []
    airspace = getattr(scenario, "airspace", None)
    if airspace is not None:
        for z in airspace.zones:
            rec: dict[str, Any] = {"name": z.name, "kind": z.kind, "margin_m": z.margin_m}
            if z.circle is not None:
                lat, lon, r = z.circle
                rec["circle"] = {"lat": lat, "lon": lon, "radius_m": r}
            else:
                rec["polygon"] = [[round(a, 7), round(b, 7)] for a, b in z.polygon]
            zones.append(rec)
        rally = [{"lat": r.lat, "lon": r.lon, "alt_m": r.alt_m, "name": r.name} for r in airspace.rally]
    lat, lon = plane.lat0, plane.lon0
    out = {
        "name": scenario.name,
        "base": {"lat": lat, "lon": lon},
        "pads": pads,
        "sites": sites,
        "routes": routes,
        "zones": zones,
        "rally": rally,
        "feasible": bool(plan.feasible),
    }
    if getattr(
        scenario, "multi", False
    ):  # several bases (issue 27): each with its places, swap time and UAVs; one-base maps unchanged
        from uavplan.analysis.bases import base_records

        out["bases"] = [
            {
                "id": b["id"],
                "lat": b["lat"],
                "lon": b["lon"],
                "max_uavs": b["max_uavs"],
                "swap_s": b["swap_s"],
                "uavs": b["uavs"],
                "colours": [uav_colour(u) for u in b["uavs"]],
            }
            for b in base_records(scenario, [u.id for u in plan.uavs])
        ]
    return out


def site_status(site: dict[str, Any]) -> str:
    """A watch snapshot's site (``Watch.snapshot``) as the map colours it, by its clock: "overdue" past its period
    since its last visit; "due" from DUE_FRACTION of it, or while it waits for its first visit; "unserved" when it
    has not been visited and no vehicle is due to visit it; else "ok". (A visited site no vehicle is due to visit
    again keeps its clock's colour: the watch's ``unserved`` and ``mission-ending`` alarms say so.)"""
    watch = site.get("status")
    if watch == "overdue":
        return "overdue"
    since, period = site.get("since_s"), float(site.get("period_s") or 0.0)
    if site.get("last_visit_t") is None:
        return "unserved" if site.get("next_uav") is None and watch == "no visit due" else "due"
    if since is not None and period > 0 and since > period:
        return "overdue"
    if since is not None and period > 0 and since >= DUE_FRACTION * period:
        return "due"
    return "ok"


def plan_site_status(site: dict[str, Any]) -> str:
    """A plan's site on the map (``serve``): "ok" when the plan's longest revisit meets its period, "overdue" when
    it does not, "unserved" when no UAV of the plan visits it."""
    if site.get("uav") is None:
        return "unserved"
    r = site.get("planned_revisit_s")
    if r is None or r > float(site["period_s"]) + 1e-6:
        return "overdue"
    return "ok"


# --------------------------------------------------------------------------- the server


class MapServer:
    """The page and its data on ``host:port`` (0: any free port), in a background thread. ``update(snapshot)`` and
    ``event(e)`` feed it live (any thread); without them it shows the plan (``serve``)."""

    def __init__(
        self,
        data: dict[str, Any],
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        tiles: str | None = None,
        token: str | None = None,
        live: bool = False,
    ) -> None:
        if not isinstance(port, int) or isinstance(port, bool) or not 0 <= port <= 65535:
            raise UavplanError(f"web: port must be a whole number 0-65535, got {port!r}")
        if tiles is not None and not ("{z}" in tiles and "{x}" in tiles and "{y}" in tiles):
            raise UavplanError(
                f"web: tiles must be a URL template with {{z}}, {{x}} and {{y}} (e.g. http://127.0.0.1:8080/{{z}}/{{x}}/{{y}}.png), "
                f"got {tiles!r}"
            )
        self.host = host
        self.loopback = is_loopback(host)
        self.token = token if token is not None else (None if self.loopback else secrets.token_urlsafe(18))
        self.tiles = tiles
        self.live = live
        self._data = data
        self._snapshot: dict[str, Any] | None = None
        self._events: deque[dict] = deque(maxlen=RECENT_EVENTS)
        self._version = 0
        self._cond = threading.Condition()
        self._closed = False
        try:
            cls = _Server6 if ":" in host else ThreadingHTTPServer
            self._httpd = cls((host, port), _handler(self))
        except OSError as exc:
            raise UavplanError(f"web: cannot listen on {host}:{port}: {exc.strerror or exc}") from None
        self._httpd.daemon_threads = True
        self._thread: threading.Thread | None = None
        self.requests = 0

    @property
    def port(self) -> int:
        return int(self._httpd.server_address[1])

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        base = f"http://{host}:{self.port}/"
        return base + (f"?token={self.token}" if self.token else "")

    def start(self) -> "MapServer":
        self._thread = threading.Thread(target=self._httpd.serve_forever, name="uavplan-web", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._httpd.shutdown()
        self._httpd.server_close()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def __enter__(self) -> "MapServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # ---- feeding it

    def update(self, snapshot: dict[str, Any]) -> None:
        """The watch's latest snapshot (``Watch.snapshot``)."""
        with self._cond:
            self._snapshot = snapshot
            self._version += 1
            self._cond.notify_all()

    def event(self, e: dict[str, Any]) -> None:
        """An event of the watch or the patrol (alarms, clears, visits, states): the page lists the recent ones."""
        if e.get("event") in ("alarm", "clear", "visit", "state", "replan", "sortie", "warning"):
            with self._cond:
                self._events.append(dict(e))

    def set_map(self, data: dict[str, Any]) -> None:
        """A new plan's map (after a replan)."""
        with self._cond:
            self._data = data
            self._version += 1
            self._cond.notify_all()

    # ---- what it serves

    def state(self) -> dict[str, Any]:
        with self._cond:
            data, snap, events, version = self._data, self._snapshot, list(self._events), self._version
        out: dict[str, Any] = {"kind": "live" if self.live else "plan", "version": version, "map": data, "tiles": self.tiles}
        by_id = {s["site"]: s for s in data["sites"]}
        if snap is None:
            if self.live:
                sites = [{"site": s["site"], "status": "due", "watch_status": "waiting"} for s in data["sites"]]
            else:
                sites = [{"site": s["site"], "status": plan_site_status(s)} for s in data["sites"]]
            out.update({"t": None, "sites": sites, "vehicles": [], "alarms": [], "events": events})
            return out
        sites = []
        for s in snap.get("sites", []):
            rec = {**s, "watch_status": s.get("status"), "status": site_status(s)}
            if s.get("site") in by_id:
                rec.setdefault("name", by_id[s["site"]]["name"])
            sites.append(rec)
        out.update(
            {
                "t": snap.get("t"),
                "sites": sites,
                "vehicles": snap.get("vehicles", []),
                "alarms": snap.get("alarms", []),
                "events": events,
            }
        )
        return out

    def wait_change(self, version: int, timeout: float) -> int:
        """Block until the state's version passes ``version`` (or ``timeout``); the version then."""
        with self._cond:
            if self._version == version and not self._closed:
                self._cond.wait(timeout)
            return self._version

    @property
    def closed(self) -> bool:
        return self._closed


def state_json(state: dict[str, Any]) -> str:
    """The state as strict JSON: a NaN or an infinity anywhere (a value not yet known) becomes null."""
    try:
        return json.dumps(state, allow_nan=False, default=str)
    except ValueError:
        return json.dumps(_finite(state), allow_nan=False, default=str)


def _finite(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    return v


class _Server6(ThreadingHTTPServer):
    address_family = socket.AF_INET6


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _handler(server: MapServer):
    class Handler(BaseHTTPRequestHandler):
        server_version = "uavplan-map"
        protocol_version = "HTTP/1.1"

        def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - the base class's name
            pass  # quiet: the watch's terminal is the operator's

        def _send(self, status: int, body: bytes, ctype: str, extra: dict[str, str] | None = None) -> None:
            self.send_response(status)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.send_header("X-Content-Type-Options", "nosniff")
            for k, v in (extra or {}).items():
                self.send_header(k, v)
            self.end_headers()
            if self.command != "HEAD":
                self.wfile.write(body)

        def _error(self, status: HTTPStatus, why: str) -> None:
            body = json.dumps({"error": why}).encode()
            self._send(int(status), body, "application/json")

        def _authorised(self, query: dict[str, list[str]]) -> bool:
            if server.token is None:
                return True
            got = (query.get("token") or [""])[0] or self.headers.get("X-Uavplan-Token", "")
            return secrets.compare_digest(got, server.token)

        def do_GET(self) -> None:  # noqa: N802 - the base class's name
            server.requests += 1
            try:
                parts = urlsplit(self.path)
                query = parse_qs(parts.query)
                if not self._authorised(query):
                    self._error(HTTPStatus.FORBIDDEN, "this map needs its access token: open the URL uavplan printed")
                    return
                if parts.path in STATIC:
                    name, ctype = STATIC[parts.path]
                    self._send(200, (WEB / name).read_bytes(), ctype)
                elif parts.path == "/state.json":
                    body = state_json(server.state()).encode()
                    self._send(200, body, "application/json")
                elif parts.path == "/events":
                    self._stream()
                elif parts.path == "/favicon.ico":
                    self._send(int(HTTPStatus.NO_CONTENT), b"", "image/x-icon")
                else:
                    self._error(HTTPStatus.NOT_FOUND, f"no such page: {parts.path} (the map is at /, its data at /state.json)")
            except (BrokenPipeError, ConnectionResetError):
                pass  # the page went away
            except Exception as exc:  # noqa: BLE001 - a bad request never reaches the operator as a traceback
                try:
                    self._error(HTTPStatus.BAD_REQUEST, f"bad request: {type(exc).__name__}")
                except OSError:
                    pass

        def do_HEAD(self) -> None:  # noqa: N802
            self.do_GET()

        def _refuse(self) -> None:
            self._error(HTTPStatus.METHOD_NOT_ALLOWED, "the map is read-only: GET only")

        do_POST = do_PUT = do_DELETE = do_PATCH = _refuse  # noqa: N815

        def _stream(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", "text/event-stream")
            self.send_header("Cache-Control", "no-store")
            self.send_header("Connection", "close")
            self.end_headers()
            self.close_connection = True
            if self.command == "HEAD":
                return
            version = -1
            last = time.monotonic()
            while not server.closed:
                new = server.wait_change(version, timeout=1.0)
                if server.closed:
                    break
                if new != version:
                    version = new
                    payload = state_json(server.state())
                    self.wfile.write(f"event: state\ndata: {payload}\n\n".encode())
                    self.wfile.flush()
                    last = time.monotonic()
                elif time.monotonic() - last > HEARTBEAT_S:
                    self.wfile.write(b": keep-alive\n\n")
                    self.wfile.flush()
                    last = time.monotonic()

    return Handler
