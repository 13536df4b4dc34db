"""Airspace: keep-out zones the legs fly around, the keep-in area they stay inside, and rally points.

A scenario's ``[[zones]]`` (or ``zones = "file.geojson"`` / ``"file.kml"``), ``[[rally]]`` and
``[airspace]`` tables (format in the README; docs/AIRSPACE.md). Parsing and validation live here, as
does the routing every leg time needs (docs/MODEL.md §12):

* each zone is a polygon on the scenario's plane (a circle becomes the regular 16-gon around it);
  a keep-out zone grown by its margin (mitred corners), or the keep-in area shrunk by its margin, is
  the obstacle a straight segment may not enter;
* the corners a leg may turn at are the convex corners of the keep-out zones grown by their margin
  plus ``CORNER_CLEARANCE_M`` (the reflex corners of the keep-in area shrunk likewise), so that a
  segment between two corners passes outside the obstacle, never along its edge;
* a leg whose straight line enters an obstacle flies the shortest path through those corners (the
  visibility graph: only segments tangent at their corners, Dijkstra over the corners with scipy);
  every other leg stays straight, and a scenario without zones has no ``AirspaceGeometry`` at all.

``LegGeometry`` holds, for a set of points (the base, the pads, the sites), each leg's length, its
corners, the course it leaves and arrives on, the turn overhead at its corners and, in a wind, its
flight time at the ground speed of each segment: what the timing models need to time the flown path.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from uavplan.errors import ScenarioError
from uavplan.model.geo import LocalPlane

KEEP_OUT = "keep-out"
KEEP_IN = "keep-in"
ZONE_KINDS = (KEEP_OUT, KEEP_IN)
DEFAULT_MARGIN_M = 10.0  # [airspace] margin_m when not given
CIRCLE_SIDES = 16  # a circular zone is routed around as the regular polygon of this many sides that contains it
CORNER_CLEARANCE_M = 0.5  # corners sit this far beyond the margin, so legs between them never graze the obstacle
MITRE_LIMIT = 2.0  # the grown zones' corners: mitred, bevelled beyond twice the margin
DEFAULT_RALLY_ALT_M = 30.0

_ZONE_KEYS = {"name", "kind", "polygon", "polygon_xy", "circle", "margin_m"}
_CIRCLE_KEYS = {"lat", "lon", "radius_m"}
_RALLY_KEYS = {"lat", "lon", "alt_m", "name"}
_AIRSPACE_KEYS = {"margin_m"}


@dataclass(frozen=True)
class Zone:
    """One zone as the scenario gives it: a polygon of (lat, lon) corners (open ring) or a circle."""

    name: str
    kind: str  # KEEP_OUT or KEEP_IN
    margin_m: float
    polygon: tuple[tuple[float, float], ...] = ()  # (lat, lon), first corner not repeated
    circle: tuple[float, float, float] | None = None  # (lat, lon, radius_m)
    where: str = ""  # where it was read (for messages)

    @property
    def is_circle(self) -> bool:
        return self.circle is not None

    def describe(self) -> str:
        return f"{self.kind} zone {self.name!r}"


@dataclass(frozen=True)
class RallyPoint:
    """A safe place to go instead of home (MAVLink rally point: MAV_CMD_NAV_RALLY_POINT)."""

    lat: float
    lon: float
    alt_m: float = DEFAULT_RALLY_ALT_M  # above home
    name: str = ""
    where: str = ""


@dataclass(frozen=True)
class Airspace:
    """The scenario's zones and rally points."""

    zones: tuple[Zone, ...] = ()
    rally: tuple[RallyPoint, ...] = ()
    margin_m: float = DEFAULT_MARGIN_M
    source_files: tuple[tuple[str, bytes], ...] = field(default=(), compare=False, repr=False)

    @property
    def empty(self) -> bool:
        return not self.zones and not self.rally

    @property
    def keep_in(self) -> Zone | None:
        for z in self.zones:
            if z.kind == KEEP_IN:
                return z
        return None

    @property
    def keep_out(self) -> tuple[Zone, ...]:
        return tuple(z for z in self.zones if z.kind == KEEP_OUT)

    def record(self) -> dict[str, Any]:
        """What plan.json and the export manifests record: the zones and rally points, as the scenario gives them."""
        zones = []
        for z in self.zones:
            rec: dict[str, Any] = {"name": z.name, "kind": z.kind, "margin_m": z.margin_m}
            if z.circle is not None:
                rec["circle"] = {"lat": z.circle[0], "lon": z.circle[1], "radius_m": z.circle[2]}
            else:
                rec["polygon"] = [[lat, lon] for lat, lon in z.polygon]
            zones.append(rec)
        rally = [{"lat": r.lat, "lon": r.lon, "alt_m": r.alt_m, **({"name": r.name} if r.name else {})} for r in self.rally]
        return {"margin_m": self.margin_m, "zones": zones, "rally": rally}


# =========================================================================== parsing


def airspace_from_dict(data: dict[str, Any], where: str, base_dir: Path, plane: LocalPlane) -> Airspace | None:
    """The scenario's ``[airspace]``, ``zones`` and ``[[rally]]`` (None when it has none of them).

    ``plane`` converts ``polygon_xy`` corners (metres east/north of the base) to lat/lon."""
    if not any(k in data for k in ("airspace", "zones", "rally")):
        return None
    table = data.get("airspace", {})
    if not isinstance(table, dict):
        raise ScenarioError(f"{where}: [airspace] must be a table, got {table!r}")
    unknown = sorted(set(table) - _AIRSPACE_KEYS)
    if unknown:
        raise ScenarioError(f"{where}: [airspace] unknown key {unknown[0]!r} (known keys: {', '.join(sorted(_AIRSPACE_KEYS))})")
    margin = _margin(table.get("margin_m", DEFAULT_MARGIN_M), f"{where}: [airspace]")
    raw = data.get("zones", [])
    files: list[tuple[str, bytes]] = []
    if isinstance(raw, str):
        zpath = base_dir / raw
        try:
            zbytes = zpath.read_bytes()
        except FileNotFoundError:
            raise ScenarioError(f"{where}: zones file {raw!r} not found (looked for {zpath})") from None
        except OSError as exc:
            raise ScenarioError(f"{where}: zones file {raw!r}: cannot read: {exc.strerror}") from None
        files.append((str(zpath), zbytes))
        suffix = zpath.suffix.lower()
        if suffix in (".geojson", ".json"):
            records = _zones_from_geojson(zpath, zbytes)
        elif suffix == ".kml":
            records = _zones_from_kml(zpath, zbytes)
        else:
            raise ScenarioError(f"{where}: zones file {raw!r} must be .geojson or .kml, got {suffix or 'no extension'}")
    elif isinstance(raw, list):
        records = []
        for k, rec in enumerate(raw):
            if not isinstance(rec, dict):
                raise ScenarioError(f"{where}: zones[{k}] must be a table, got {rec!r}")
            records.append({"_where": f"{where}: [[zones]] #{k + 1}", **rec})
    else:
        raise ScenarioError(f"{where}: zones must be [[zones]] tables or a file name (.geojson, .kml), got {raw!r}")
    zones = tuple(_zone(rec, margin, plane) for rec in records)
    names = [z.name for z in zones]
    for z in zones:
        if names.count(z.name) > 1:
            raise ScenarioError(f"{z.where}: zone name {z.name!r} is used twice: give each zone its own name")
    keep_in = [z for z in zones if z.kind == KEEP_IN]
    if len(keep_in) > 1:
        raise ScenarioError(
            f"{keep_in[1].where}: a second keep-in zone ({keep_in[1].name!r}; {keep_in[0].name!r} is the first): the operating "
            f"area is one zone; join them into one polygon"
        )
    rally_raw = data.get("rally", [])
    if not isinstance(rally_raw, list):
        raise ScenarioError(f"{where}: rally must be [[rally]] tables, got {rally_raw!r}")
    rally = tuple(_rally(r, f"{where}: [[rally]] #{k + 1}") for k, r in enumerate(rally_raw))
    return Airspace(zones=zones, rally=rally, margin_m=margin, source_files=tuple(files))


def _margin(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)) or float(v) < 0:
        raise ScenarioError(f"{where}: margin_m must be a number of metres >= 0, got {v!r}")
    return float(v)


def _num(v: Any, where: str, key: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise ScenarioError(f"{where}: {key} must be a finite number, got {v!r}")
    return float(v)


def _latlon(lat: float, lon: float, where: str, what: str) -> None:
    if not -90 <= lat <= 90:
        hint = " (is it [lat, lon]? GeoJSON and KML give [lon, lat], TOML polygons [lat, lon])" if -180 <= lat <= 180 else ""
        raise ScenarioError(f"{where}: {what} latitude must be in [-90, 90], got {lat:g}{hint}")
    if not -180 <= lon <= 180:
        raise ScenarioError(f"{where}: {what} longitude must be in [-180, 180], got {lon:g}")


def _zone(rec: dict[str, Any], default_margin: float, plane: LocalPlane) -> Zone:
    where = rec.pop("_where")
    unknown = sorted(set(rec) - _ZONE_KEYS)
    if unknown:
        raise ScenarioError(f"{where}: unknown key {unknown[0]!r} (known keys: {', '.join(sorted(_ZONE_KEYS))})")
    name = rec.get("name")
    if not isinstance(name, str) or not name.strip():
        raise ScenarioError(f'{where}: a zone needs a name (name = "substation"), got {name!r}')
    where = f"{where} ({name!r})"
    kind = rec.get("kind", KEEP_OUT)
    if kind not in ZONE_KINDS:
        raise ScenarioError(f"{where}: kind must be {' or '.join(repr(k) for k in ZONE_KINDS)}, got {kind!r}")
    margin = _margin(rec["margin_m"], where) if "margin_m" in rec else default_margin
    shapes = [k for k in ("polygon", "polygon_xy", "circle") if k in rec]
    if len(shapes) != 1:
        raise ScenarioError(
            f"{where}: give exactly one of polygon = [[lat, lon], …], polygon_xy = [[x_m, y_m], …] or "
            f"circle = {{ lat, lon, radius_m }}, got {', '.join(shapes) or 'none'}"
        )
    shape = shapes[0]
    if shape == "circle":
        c = rec["circle"]
        if not isinstance(c, dict) or set(c) != _CIRCLE_KEYS:
            raise ScenarioError(f"{where}: circle must be {{ lat = …, lon = …, radius_m = … }}, got {c!r}")
        lat, lon, r = (_num(c[k], where, f"circle.{k}") for k in ("lat", "lon", "radius_m"))
        _latlon(lat, lon, where, "circle centre")
        if r <= 0:
            raise ScenarioError(f"{where}: circle.radius_m must be > 0, got {r:g}")
        return Zone(name=name, kind=kind, margin_m=margin, circle=(lat, lon, r), where=where)
    pts = rec[shape]
    if not isinstance(pts, list) or not all(isinstance(p, list) and len(p) in (2, 3) for p in pts):
        what = "[lat, lon]" if shape == "polygon" else "[x_m, y_m]"
        raise ScenarioError(f"{where}: {shape} must be a list of {what} corners, got {pts!r}")
    corners = [(_num(p[0], where, shape), _num(p[1], where, shape)) for p in pts]
    if len(corners) >= 2 and corners[0] == corners[-1]:
        corners = corners[:-1]  # a closed ring (GeoJSON, KML) repeats its first corner
    if shape == "polygon_xy":
        geo = []
        for x, y in corners:
            lat, lon = plane.to_geo(x, y)
            geo.append((float(lat), float(lon)))
        corners = geo
    for lat, lon in corners:
        _latlon(lat, lon, where, "corner")
    distinct = {(round(a, 9), round(b, 9)) for a, b in corners}
    if len(distinct) < 3:
        raise ScenarioError(f"{where}: a polygon needs at least 3 distinct corners, got {len(distinct)}")
    _check_simple(corners, plane, where)
    return Zone(name=name, kind=kind, margin_m=margin, polygon=tuple(corners), where=where)


def _check_simple(corners: Sequence[tuple[float, float]], plane: LocalPlane, where: str) -> None:
    """Refuse a polygon whose edges cross each other (naming the two edges) or that encloses no area."""
    import shapely

    lat = np.array([c[0] for c in corners])
    lon = np.array([c[1] for c in corners])
    x, y = plane.to_local(lat, lon)
    xy = np.column_stack([x, y])
    n = len(xy)
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue  # neighbours around the ring
            if _segments_cross(xy[i], xy[(i + 1) % n], xy[j], xy[(j + 1) % n]):
                raise ScenarioError(
                    f"{where}: the polygon crosses itself: edge {i + 1}-{i + 2} crosses edge {j + 1}-{(j + 1) % n + 1} "
                    f"(corners counted from 1); list the corners in order around the zone"
                )
    if shapely.Polygon(xy).area < 1.0:
        raise ScenarioError(f"{where}: the polygon encloses no area (its corners lie on one line?)")


def _segments_cross(p1, p2, q1, q2) -> bool:
    def orient(a, b, c) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    if ((d1 > 0 > d2) or (d1 < 0 < d2)) and ((d3 > 0 > d4) or (d3 < 0 < d4)):
        return True

    def on(a, b, c) -> bool:  # c on segment ab (collinear)
        return min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])

    return (
        (d1 == 0 and on(q1, q2, p1))
        or (d2 == 0 and on(q1, q2, p2))
        or (d3 == 0 and on(p1, p2, q1))
        or (d4 == 0 and on(p1, p2, q2))
    )


def _rally(r: Any, where: str) -> RallyPoint:
    if not isinstance(r, dict):
        raise ScenarioError(f"{where}: must be a table (lat, lon, alt_m), got {r!r}")
    unknown = sorted(set(r) - _RALLY_KEYS)
    if unknown:
        raise ScenarioError(f"{where}: unknown key {unknown[0]!r} (known keys: {', '.join(sorted(_RALLY_KEYS))})")
    for k in ("lat", "lon"):
        if k not in r:
            raise ScenarioError(f"{where}: missing key {k!r}")
    lat, lon = _num(r["lat"], where, "lat"), _num(r["lon"], where, "lon")
    _latlon(lat, lon, where, "rally point")
    alt = _num(r.get("alt_m", DEFAULT_RALLY_ALT_M), where, "alt_m")
    if alt <= 0:
        raise ScenarioError(f"{where}: alt_m (above home) must be > 0, got {alt:g}")
    name = r.get("name", "")
    if not isinstance(name, str):
        raise ScenarioError(f"{where}: name must be a string, got {name!r}")
    return RallyPoint(lat=lat, lon=lon, alt_m=alt, name=name, where=where)


def _zones_from_geojson(path: Path, raw: bytes) -> list[dict[str, Any]]:
    """Polygon features (properties: name, kind, margin_m) of a GeoJSON FeatureCollection, as zone records."""
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ScenarioError(f"{path}: not valid GeoJSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection" or not isinstance(doc.get("features"), list):
        raise ScenarioError(f"{path}: expected a GeoJSON FeatureCollection of Polygon features")
    out: list[dict[str, Any]] = []
    for k, feat in enumerate(doc["features"]):
        where = f"{path}: feature {k}"
        geom = feat.get("geometry") if isinstance(feat, dict) else None
        if not isinstance(geom, dict) or geom.get("type") != "Polygon":
            got = geom.get("type") if isinstance(geom, dict) else geom
            raise ScenarioError(f"{where}: geometry must be a Polygon (one zone per feature), got {got!r}")
        rings = geom.get("coordinates")
        if not isinstance(rings, list) or not rings or not isinstance(rings[0], list):
            raise ScenarioError(f"{where}: Polygon needs coordinates [[[lon, lat], …]], got {rings!r}")
        if len(rings) > 1:
            raise ScenarioError(f"{where}: a zone with holes is not supported: give the hole as a zone of its own")
        props = feat.get("properties") or {}
        if not isinstance(props, dict):
            raise ScenarioError(f"{where}: properties must be an object, got {props!r}")
        ring = rings[0]
        if not all(isinstance(p, list) and len(p) >= 2 for p in ring):
            raise ScenarioError(f"{where}: Polygon corners must be [lon, lat], got {ring!r}")
        rec: dict[str, Any] = {"_where": where, "polygon": [[p[1], p[0]] for p in ring]}
        rec["name"] = props.get("name", f"zone {k + 1}")
        for key in ("kind", "margin_m"):
            if key in props:
                rec[key] = props[key]
        out.append(rec)
    if not out:
        raise ScenarioError(f"{path}: no Polygon features (each keep-out zone is one Polygon feature)")
    return out


_KML_NS = {"k": "http://www.opengis.net/kml/2.2"}


def _zones_from_kml(path: Path, raw: bytes) -> list[dict[str, Any]]:
    """Placemarks with a Polygon (name; ExtendedData kind and margin_m) of a KML file, as zone records."""
    try:
        root = ET.fromstring(raw)
    except ET.ParseError as exc:
        raise ScenarioError(f"{path}: not valid KML: {exc}") from None
    ns = _KML_NS if root.tag.startswith("{") else {"k": ""}

    def q(tag: str) -> str:
        return f"k:{tag}" if ns["k"] else tag

    out: list[dict[str, Any]] = []
    for k, pm in enumerate(root.iter(f"{{{ns['k']}}}Placemark" if ns["k"] else "Placemark")):
        poly = pm.find(f".//{q('Polygon')}", ns)
        if poly is None:
            continue  # points and lines are not zones
        where = f"{path}: Placemark {k + 1}"
        if poly.find(f"{q('innerBoundaryIs')}", ns) is not None:
            raise ScenarioError(f"{where}: a zone with holes is not supported: give the hole as a zone of its own")
        coords = poly.find(f"{q('outerBoundaryIs')}/{q('LinearRing')}/{q('coordinates')}", ns)
        if coords is None or not (coords.text or "").strip():
            raise ScenarioError(f"{where}: Polygon has no outerBoundaryIs/LinearRing/coordinates")
        ring = []
        for tok in (coords.text or "").split():
            parts = tok.split(",")
            try:
                ring.append([float(parts[1]), float(parts[0])])
            except (IndexError, ValueError):
                raise ScenarioError(f"{where}: coordinate {tok!r} is not lon,lat[,alt]") from None
        name_el = pm.find(q("name"), ns)
        rec: dict[str, Any] = {
            "_where": where,
            "polygon": ring,
            "name": (name_el.text or "").strip() if name_el is not None else "",
        }
        if not rec["name"]:
            rec["name"] = f"zone {k + 1}"
        for data in pm.iterfind(f".//{q('Data')}", ns):
            key = data.get("name")
            val = data.find(q("value"), ns)
            if key == "kind" and val is not None:
                rec["kind"] = (val.text or "").strip()
            elif key == "margin_m" and val is not None:
                try:
                    rec["margin_m"] = float((val.text or "").strip())
                except ValueError:
                    raise ScenarioError(f"{where}: margin_m {val.text!r} is not a number") from None
        out.append(rec)
    if not out:
        raise ScenarioError(f"{path}: no Placemark with a Polygon (each zone is one Polygon Placemark)")
    return out


# =========================================================================== geometry


def zone_polygon_xy(zone: Zone, plane: LocalPlane) -> np.ndarray:
    """(k, 2) the zone's corners on the plane (x east, y north), counter-clockwise; a circle as the regular
    CIRCLE_SIDES-gon whose edges touch it from outside (so the polygon holds the whole circle)."""
    if zone.circle is not None:
        lat, lon, r = zone.circle
        cx, cy = plane.to_local(lat, lon)
        R = r / math.cos(math.pi / CIRCLE_SIDES)
        ang = np.arange(CIRCLE_SIDES) * (2 * math.pi / CIRCLE_SIDES)
        return np.column_stack([cx + R * np.cos(ang), cy + R * np.sin(ang)])
    lats = np.array([c[0] for c in zone.polygon])
    lons = np.array([c[1] for c in zone.polygon])
    x, y = plane.to_local(lats, lons)
    xy = np.column_stack([x, y])
    area2 = float(np.sum(xy[:, 0] * np.roll(xy[:, 1], -1) - np.roll(xy[:, 0], -1) * xy[:, 1]))
    return xy if area2 > 0 else xy[::-1].copy()


class AirspaceGeometry:
    """The zones on the scenario's plane: the obstacles a straight segment may not enter, the corners a leg may
    turn at, and the checks behind ``validate`` (a point inside a zone) and the exports' geometric test."""

    def __init__(self, airspace: Airspace, plane: LocalPlane) -> None:
        import shapely

        self.airspace = airspace
        self.plane = plane
        self.shapes: list[tuple[Zone, Any]] = []  # (zone, its polygon as drawn: circles as a true circle)
        outs: list[Any] = []
        corners: list[np.ndarray] = []
        prevs: list[np.ndarray] = []
        nexts: list[np.ndarray] = []
        self.keep_in_zone: Zone | None = None
        self.keep_in_margin: Any = None  # the keep-in area shrunk by its margin: segments stay inside it
        for z in airspace.zones:
            xy = zone_polygon_xy(z, plane)
            routed = shapely.Polygon(xy)
            if z.circle is not None:
                cx, cy = plane.to_local(z.circle[0], z.circle[1])
                drawn = shapely.Point(cx, cy).buffer(z.circle[2], quad_segs=32)
            else:
                drawn = routed
            self.shapes.append((z, drawn))
            if z.kind == KEEP_OUT:
                outs.append(routed.buffer(z.margin_m, join_style="mitre", mitre_limit=MITRE_LIMIT))
                grown = routed.buffer(z.margin_m + CORNER_CLEARANCE_M, join_style="mitre", mitre_limit=MITRE_LIMIT)
                for ring in _rings(grown):
                    c, p, n = _ring_corners(ring, convex=True)
                    corners.append(c)
                    prevs.append(p)
                    nexts.append(n)
            else:
                self.keep_in_zone = z
                self.keep_in_margin = routed.buffer(-z.margin_m, join_style="mitre", mitre_limit=MITRE_LIMIT)
                shrunk = routed.buffer(-(z.margin_m + CORNER_CLEARANCE_M), join_style="mitre", mitre_limit=MITRE_LIMIT)
                for ring in _rings(shrunk):
                    c, p, n = _ring_corners(ring, convex=False)
                    corners.append(c)
                    prevs.append(p)
                    nexts.append(n)
        self.obstacle = shapely.union_all(outs) if outs else None
        if self.obstacle is not None:
            shapely.prepare(self.obstacle)
        if self.keep_in_margin is not None:
            shapely.prepare(self.keep_in_margin)
        c = np.concatenate(corners) if corners else np.zeros((0, 2))
        p = np.concatenate(prevs) if prevs else np.zeros((0, 2))
        n = np.concatenate(nexts) if nexts else np.zeros((0, 2))
        ok = self.points_free(c) if len(c) else np.zeros(0, dtype=bool)
        self.corners, self.corner_prev, self.corner_next = c[ok], p[ok], n[ok]

    # ---- points and segments

    def points_free(self, xy: np.ndarray) -> np.ndarray:
        """(n,) True where a point is outside every obstacle (and inside the keep-in area shrunk by its margin)."""
        import shapely

        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        pts = shapely.points(xy)
        free = np.ones(len(xy), dtype=bool)
        if self.obstacle is not None:
            free &= ~shapely.intersects(self.obstacle, pts)
        if self.keep_in_margin is not None:
            free &= shapely.covers(self.keep_in_margin, pts)
        return free

    def blocked(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(n,) True where the straight segment p[k] -> q[k] enters an obstacle (or leaves the keep-in area)."""
        import shapely

        p = np.asarray(p, dtype=float).reshape(-1, 2)
        q = np.asarray(q, dtype=float).reshape(-1, 2)
        out = np.zeros(len(p), dtype=bool)
        if not len(p):
            return out
        same = np.all(p == q, axis=1)
        idx = np.flatnonzero(~same)
        if not len(idx):
            return out
        lines = shapely.linestrings(np.stack([p[idx], q[idx]], axis=1))
        hit = np.zeros(len(idx), dtype=bool)
        if self.obstacle is not None:
            hit |= shapely.intersects(self.obstacle, lines)
        if self.keep_in_margin is not None:
            hit |= ~shapely.covers(self.keep_in_margin, lines)
        out[idx] = hit
        return out

    def conflict(self, x: float, y: float) -> tuple[Zone, str] | None:
        """The zone a point may not be at, and why (inside it, within its margin, outside the keep-in area)."""
        import shapely

        pt = shapely.Point(x, y)
        for z, drawn in self.shapes:
            d = float(drawn.exterior.distance(pt))
            inside = bool(drawn.contains(pt))
            if z.kind == KEEP_OUT:
                if inside:
                    return z, f"is inside {z.describe()} ({d:.1f} m from its edge)"
                if d < z.margin_m:
                    return z, f"is {d:.1f} m from {z.describe()}, within its {z.margin_m:g} m margin"
            else:
                if not inside:
                    return z, f"is outside the {z.describe()} ({d:.1f} m beyond its edge)"
                if d < z.margin_m:
                    return z, f"is {d:.1f} m inside the edge of the {z.describe()}, within its {z.margin_m:g} m margin"
        return None

    def clearance_m(self, p: np.ndarray, q: np.ndarray) -> list[tuple[Zone, float]]:
        """For one straight segment p -> q: each zone and how far the segment keeps from it (keep-out: the distance
        to the zone as drawn, negative inside; keep-in: the distance to its edge from inside, negative outside)."""
        import shapely

        seg = shapely.LineString([tuple(p), tuple(q)])
        out = []
        for z, drawn in self.shapes:
            if z.kind == KEEP_OUT:
                d = float(drawn.distance(seg)) if not drawn.intersects(seg) else -1.0
            else:
                d = float(drawn.exterior.distance(seg)) if drawn.covers(seg) else -1.0
            out.append((z, d))
        return out


def _rings(geom: Any) -> list[np.ndarray]:
    """The exterior rings of a polygon or multipolygon (open, counter-clockwise), as (k, 2) arrays."""
    import shapely

    if geom.is_empty:
        return []
    parts = list(geom.geoms) if geom.geom_type == "MultiPolygon" else [geom]
    out = []
    for g in parts:
        g = shapely.geometry.polygon.orient(g, sign=1.0)
        xy = np.asarray(g.exterior.coords)[:-1]
        if len(xy) >= 3:
            out.append(xy)
    return out


def _ring_corners(ring: np.ndarray, convex: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The corners of a counter-clockwise ring a shortest path may bend at (convex ones for a zone grown by its
    margin; reflex ones for the keep-in area shrunk by its), with each corner's neighbours along the ring."""
    prev = np.roll(ring, 1, axis=0)
    nxt = np.roll(ring, -1, axis=0)
    cross = (ring[:, 0] - prev[:, 0]) * (nxt[:, 1] - ring[:, 1]) - (ring[:, 1] - prev[:, 1]) * (nxt[:, 0] - ring[:, 0])
    scale = np.hypot(*(ring - prev).T) * np.hypot(*(nxt - ring).T)
    keep = cross > 1e-9 * scale if convex else cross < -1e-9 * scale
    return ring[keep], prev[keep], nxt[keep]


# =========================================================================== routing


def _tangent(src: np.ndarray, c: np.ndarray, cp: np.ndarray, cn: np.ndarray) -> np.ndarray:
    """True where the line from ``src`` through corner ``c`` has both of the corner's ring neighbours on one side
    (a shortest path can bend there); broadcasting arrays of (..., 2)."""
    d = c - src
    s1 = d[..., 0] * (cp[..., 1] - c[..., 1]) - d[..., 1] * (cp[..., 0] - c[..., 0])
    s2 = d[..., 0] * (cn[..., 1] - c[..., 1]) - d[..., 1] * (cn[..., 0] - c[..., 0])
    return s1 * s2 >= 0


def _units(v: np.ndarray) -> np.ndarray:
    n = np.sqrt((v**2).sum(axis=-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n[..., None] > 0, v / np.where(n > 0, n, 1.0)[..., None], 0.0)


def _angle_deg(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Heading change (degrees) from course ``u`` to course ``w`` (vectors of any length; zero = straight on)."""
    uu, ww = _units(u), _units(w)
    cos = (uu * ww).sum(axis=-1)
    zero = ~((uu**2).sum(axis=-1) > 0) | ~((ww**2).sum(axis=-1) > 0)
    cos = np.where(zero, 1.0, cos)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


TurnFn = Callable[[np.ndarray], np.ndarray]  # turn angles (deg) -> overhead (s) of a waypoint flown through
SegFn = Callable[[np.ndarray], np.ndarray]  # segment vectors (..., 2) -> flight time (s) at the ground speed


@dataclass
class LegGeometry:
    """The legs between points (row i -> row j) as they are flown around the zones.

    ``length`` the path length (the straight distance where nothing is in the way); ``first``/``last`` the first
    and last corner of a leg that turns (-1 when straight); ``dep``/``arr`` unit vectors of the course the leg
    leaves row i on and arrives at row j on; ``corner_s`` the turn overhead of its corners (full a(θ, v) at
    each, as the timing model gives it); ``air_s`` (in a wind) its horizontal flight time at each segment's
    ground speed. ``next_hop[b, x]``: the corner after corner x on the shortest path from x to corner b.
    ``last_len``, ``last_turn_s`` and ``last_air`` (0 for a straight leg): the length of the leg's last segment,
    the overhead of its last corner and that segment's time in a wind (a leg home stops at its last corner and
    lands from there). ``first_len`` and ``first_air`` likewise for its first segment (a take-off climbs, then flies
    it)."""

    length: np.ndarray
    first: np.ndarray
    last: np.ndarray
    dep: np.ndarray
    arr: np.ndarray
    corner_s: np.ndarray
    air_s: np.ndarray | None
    corners: np.ndarray
    next_hop: np.ndarray
    last_len: np.ndarray
    last_turn_s: np.ndarray
    last_air: np.ndarray | None
    first_len: np.ndarray
    first_air: np.ndarray | None

    @property
    def detour(self) -> np.ndarray:
        return self.first >= 0

    def sub(self, rows: Sequence[int] | np.ndarray) -> "LegGeometry":
        """The legs among ``rows`` (in that order): row k of the result is row rows[k] here."""
        r = np.asarray(rows, dtype=np.int64)
        ix = np.ix_(r, r)
        return LegGeometry(
            length=self.length[ix],
            first=self.first[ix],
            last=self.last[ix],
            dep=self.dep[ix],
            arr=self.arr[ix],
            corner_s=self.corner_s[ix],
            air_s=None if self.air_s is None else self.air_s[ix],
            corners=self.corners,
            next_hop=self.next_hop,
            last_len=self.last_len[ix],
            last_turn_s=self.last_turn_s[ix],
            last_air=None if self.last_air is None else self.last_air[ix],
            first_len=self.first_len[ix],
            first_air=None if self.first_air is None else self.first_air[ix],
        )

    def corner_path(self, i: int, j: int) -> np.ndarray:
        """(k, 2) the corners leg i -> j turns at, in the order flown ((0, 2) for a straight leg)."""
        a, b = int(self.first[i, j]), int(self.last[i, j])
        if a < 0:
            return np.zeros((0, 2))
        out = [a]
        x = a
        while x != b:
            x = int(self.next_hop[b, x])
            if x < 0 or len(out) > len(self.corners):
                raise AssertionError(f"broken corner path {i}->{j}")  # pragma: no cover
            out.append(x)
        return self.corners[out]


def route_legs(
    geom: AirspaceGeometry, points: np.ndarray, turn_s: TurnFn | None = None, seg_s: SegFn | None = None
) -> LegGeometry:
    """The shortest legs between all rows of ``points`` (n, 2) around the zones of ``geom``.

    ``turn_s``: a corner's overhead for its turn angle (None: 0, the paper's model); ``seg_s``: a segment's flight
    time in a wind (None: calm, ``air_s`` is not computed). Legs no path connects have length +inf."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import shortest_path

    P = np.asarray(points, dtype=float).reshape(-1, 2)
    n = len(P)
    C, Cp, Cn = geom.corners, geom.corner_prev, geom.corner_next
    c = len(C)
    # Straight legs: every pair of points whose segment is clear.
    iu, ju = np.triu_indices(n, k=1)
    direct = np.zeros((n, n), dtype=bool)
    if len(iu):
        clear = ~geom.blocked(P[iu], P[ju])
        direct[iu[clear], ju[clear]] = True
        direct |= direct.T
    np.fill_diagonal(direct, True)
    diff = P[None, :, :] - P[:, None, :]
    length = np.where(direct, np.sqrt((diff**2).sum(axis=-1)), np.inf)
    units = _units(diff)
    first = np.full((n, n), -1, dtype=np.int32)
    last = np.full((n, n), -1, dtype=np.int32)
    dep = units.copy()
    arr = units.copy()
    corner_s = np.zeros((n, n))
    air_s = None
    if seg_s is not None:
        air_s = np.where(direct, seg_s(diff), np.inf)
        np.fill_diagonal(air_s, 0.0)
    next_hop = np.full((c, c), -1, dtype=np.int64)
    last_len = np.zeros((n, n))
    last_turn = np.zeros((n, n))
    last_air = None if seg_s is None else np.zeros((n, n))
    first_len = np.zeros((n, n))
    first_air = None if seg_s is None else np.zeros((n, n))
    blocked_pairs = ~direct
    if c == 0 or not blocked_pairs.any():
        return LegGeometry(
            length, first, last, dep, arr, corner_s, air_s, C, next_hop, last_len, last_turn, last_air, first_len, first_air
        )

    # Point -> corner: tangent at the corner and clear.
    pi, ci = np.nonzero(_tangent(P[:, None, :], C[None, :, :], Cp[None, :, :], Cn[None, :, :]))
    ok = ~geom.blocked(P[pi], C[ci])
    pi, ci = pi[ok], ci[ok]
    S = np.full((n, c), np.inf)
    S[pi, ci] = np.hypot(*(C[ci] - P[pi]).T)
    # Corner -> corner: tangent at both ends and clear (the visibility graph's edges).
    a, b = np.triu_indices(c, k=1)
    t = _tangent(C[a], C[b], Cp[b], Cn[b]) & _tangent(C[b], C[a], Cp[a], Cn[a])
    a, b = a[t], b[t]
    ok = ~geom.blocked(C[a], C[b])
    a, b = a[ok], b[ok]
    w = np.hypot(*(C[b] - C[a]).T)
    graph = csr_matrix((np.maximum(w, 1e-9), (a, b)), shape=(c, c))
    D, pred = shortest_path(graph, method="D", directed=False, return_predecessors=True)
    next_hop = np.where(pred >= 0, pred, -1).astype(np.int64)  # pred[b, x]: x's predecessor from b = its next hop to b
    np.fill_diagonal(next_hop, np.arange(c))

    # From each point to every corner through its first corner: T[i, y] = min_a S[i, a] + D[a, y].
    T = np.full((n, c), np.inf)
    argA = np.full((n, c), -1, dtype=np.int64)
    need = np.flatnonzero(blocked_pairs.any(axis=1))
    for i in need:
        cand = np.flatnonzero(np.isfinite(S[i]))
        if not len(cand):
            continue
        tot = S[i, cand][:, None] + D[cand, :]
        k = np.argmin(tot, axis=0)
        T[i] = tot[k, np.arange(c)]
        argA[i] = cand[k]
    for j in np.flatnonzero(blocked_pairs.any(axis=0)):
        rows = np.flatnonzero(blocked_pairs[:, j])
        cand = np.flatnonzero(np.isfinite(S[j]))
        if not len(cand) or not len(rows):
            continue
        tot = T[np.ix_(rows, cand)] + S[j, cand][None, :]
        k = np.argmin(tot, axis=1)
        best = tot[np.arange(len(rows)), k]
        reach = np.isfinite(best)
        rows, k, best = rows[reach], k[reach], best[reach]
        length[rows, j] = best
        last[rows, j] = cand[k]
        first[rows, j] = argA[rows, cand[k]]

    # Each detoured leg's courses, corner turns and (in a wind) segment times, from the corner trees.
    hops, inner_s, pen, inner_air = _tree_tables(C, next_hop, turn_s, seg_s)
    ii, jj = np.nonzero(first >= 0)
    fa, lb = first[ii, jj], last[ii, jj]
    dep[ii, jj] = _units(C[fa] - P[ii])
    arr[ii, jj] = _units(P[jj] - C[lb])
    one = fa == lb
    after_a = np.where(one[:, None], P[jj], C[np.where(one, fa, next_hop[lb, fa])])
    before_b = np.where(one[:, None], P[ii], C[np.where(one, lb, pen[lb, fa])])
    last_len[ii, jj] = np.hypot(*(P[jj] - C[lb]).T)
    first_len[ii, jj] = np.hypot(*(C[fa] - P[ii]).T)
    if turn_s is not None:
        th_a = _angle_deg(C[fa] - P[ii], after_a - C[fa])
        th_b = _angle_deg(C[lb] - before_b, P[jj] - C[lb])
        t_a, t_b = turn_s(th_a), turn_s(th_b)
        corner_s[ii, jj] = np.where(one, t_a, t_a + inner_s[lb, fa] + t_b)
        last_turn[ii, jj] = np.where(one, t_a, t_b)
    if seg_s is not None and air_s is not None and last_air is not None and first_air is not None:
        head, tail = seg_s(C[fa] - P[ii]), seg_s(P[jj] - C[lb])
        air_s[ii, jj] = head + inner_air[lb, fa] + tail
        last_air[ii, jj] = tail
        first_air[ii, jj] = head
    del hops
    return LegGeometry(
        length, first, last, dep, arr, corner_s, air_s, C, next_hop, last_len, last_turn, last_air, first_len, first_air
    )


def _tree_tables(C: np.ndarray, next_hop: np.ndarray, turn_s: TurnFn | None, seg_s: SegFn | None):
    """Per corner pair (b, x), along the shortest path x -> … -> b: its hop count, the turn overhead at its inner
    corners (not x, not b), the corner just before b, and (in a wind) its flight time; level by level."""
    c = len(C)
    hops = np.full((c, c), -1, dtype=np.int64)
    np.fill_diagonal(hops, 0)
    inner_s = np.zeros((c, c))
    inner_air = np.zeros((c, c))
    pen = np.full((c, c), -1, dtype=np.int64)
    reach = next_hop >= 0
    safe = np.where(reach, next_hop, 0)
    bb = np.broadcast_to(np.arange(c)[:, None], (c, c))
    xx = np.broadcast_to(np.arange(c)[None, :], (c, c))
    level = 0
    while True:
        level += 1
        parent_hops = np.take_along_axis(hops, safe, axis=1)
        new = (hops < 0) & reach & (parent_hops == level - 1)
        if not new.any():
            break
        hops[new] = level
        b, x = bb[new], xx[new]
        p = safe[b, x]
        if level == 1:
            pen[b, x] = x
            if seg_s is not None:
                inner_air[b, x] = seg_s(C[p] - C[x])
            continue
        q = safe[b, p]
        pen[b, x] = pen[b, p]
        if turn_s is not None:
            inner_s[b, x] = inner_s[b, p] + turn_s(_angle_deg(C[p] - C[x], C[q] - C[p]))
        if seg_s is not None:
            inner_air[b, x] = inner_air[b, p] + seg_s(C[p] - C[x])
    return hops, inner_s, pen, inner_air
