"""Geometry: a base-centred azimuthal-equidistant plane (docs/MODEL.md §1), metres, x east, y north."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pyproj import CRS, Transformer


@dataclass(frozen=True)
class LocalPlane:
    """lat/lon <-> local metres on the azimuthal-equidistant plane centred on (lat0, lon0)."""

    lat0: float
    lon0: float
    _fwd: Transformer = field(init=False, repr=False, compare=False)
    _inv: Transformer = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (-90.0 <= self.lat0 <= 90.0) or not (-180.0 <= self.lon0 <= 180.0):
            raise ValueError(f"plane origin out of range: lat {self.lat0}, lon {self.lon0}")
        crs = CRS.from_proj4(f"+proj=aeqd +lat_0={self.lat0!r} +lon_0={self.lon0!r} +datum=WGS84 +units=m +no_defs")
        object.__setattr__(self, "_fwd", Transformer.from_crs("EPSG:4326", crs, always_xy=True))
        object.__setattr__(self, "_inv", Transformer.from_crs(crs, "EPSG:4326", always_xy=True))

    def to_local(self, lat, lon):
        """(lat, lon) degrees -> (x east, y north) metres; scalars or arrays."""
        x, y = self._fwd.transform(lon, lat)
        return _same_kind(x, lat), _same_kind(y, lat)

    def to_geo(self, x, y):
        """(x east, y north) metres -> (lat, lon) degrees; scalars or arrays."""
        lon, lat = self._inv.transform(x, y)
        return _same_kind(lat, x), _same_kind(lon, x)


def distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Geodesic distance (WGS84) between two points, metres."""
    from pyproj import Geod

    _, _, d = Geod(ellps="WGS84").inv(lon1, lat1, lon2, lat2)
    return float(d)


def bearing_deg(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Initial geodesic bearing (WGS84) from point 1 to point 2, degrees true in [0, 360)."""
    from pyproj import Geod

    az, _, _ = Geod(ellps="WGS84").inv(lon1, lat1, lon2, lat2)
    return float(az) % 360.0


def _same_kind(v, like):
    if np.ndim(like) == 0:
        return float(v)
    return np.asarray(v, dtype=float)
