"""The base-centred azimuthal-equidistant plane (docs/MODEL.md §1)."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from uavplan.model.geo import LocalPlane


@settings(max_examples=60, deadline=None)
@given(
    lat0=st.floats(-80, 80),
    lon0=st.floats(-179, 179),
    x=st.floats(-50_000, 50_000),
    y=st.floats(-50_000, 50_000),
)
def test_projection_round_trips_to_1e9_degrees(lat0, lon0, x, y):
    """Local metres -> lat/lon -> local metres, and lat/lon -> metres -> lat/lon, agree to 1e-9 degrees."""
    p = LocalPlane(lat0, lon0)
    lat, lon = p.to_geo(x, y)
    x2, y2 = p.to_local(lat, lon)
    lat2, lon2 = p.to_geo(x2, y2)
    assert abs(lat2 - lat) < 1e-9 and abs(lon2 - lon) < 1e-9
    assert abs(x2 - x) < 1e-4 and abs(y2 - y) < 1e-4


def test_distances_from_the_base_are_true_distances():
    """On an azimuthal-equidistant plane the distance from the centre is the geodesic distance."""
    from pyproj import Geod

    p = LocalPlane(-35.363261, 149.165230)
    lat, lon = p.to_geo(3000.0, 4000.0)
    _, _, dist = Geod(ellps="WGS84").inv(149.165230, -35.363261, lon, lat)
    assert math.isclose(dist, 5000.0, abs_tol=1e-3)


def test_axes_point_east_and_north():
    """x grows to the east and y to the north."""
    p = LocalPlane(10.0, 20.0)
    lat, lon = p.to_geo(1000.0, 0.0)
    assert lon > 20.0 and abs(lat - 10.0) < 1e-3
    lat, lon = p.to_geo(0.0, 1000.0)
    assert lat > 10.0 and abs(lon - 20.0) < 1e-9
