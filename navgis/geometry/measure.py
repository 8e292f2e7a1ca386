"""Geodesic measures on the WGS84 ellipsoid (pyproj's Geod, Karney's algorithm): what a tape or a
survey would give, not a length in a projection's distorted metres."""

from __future__ import annotations

import numpy as np
from pyproj import Geod

_GEOD = Geod(ellps="WGS84")


def geodesic_length_m(lonlat: np.ndarray) -> float:
    """Length of the path through the points (lon, lat in degrees), along the ellipsoid."""
    p = np.asarray(lonlat, dtype=np.float64)
    if len(p) < 2:
        return 0.0
    return float(_GEOD.line_length(p[:, 0], p[:, 1]))


def geodesic_area_m2(lonlat: np.ndarray) -> float:
    """Area of the polygon through the points (closed implicitly), on the ellipsoid."""
    p = np.asarray(lonlat, dtype=np.float64)
    if len(p) < 3:
        return 0.0
    area, _ = _GEOD.polygon_area_perimeter(p[:, 0], p[:, 1])
    return abs(float(area))
