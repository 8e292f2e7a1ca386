"""Control points: pairs of a local point and where it belongs on a basemap (lon/lat).

The refinement GPS cannot give: a receiver's bias wanders by metres over minutes, so a fit to
the GPS track is only as good as that bias; two points read off an orthophoto fix rotation and
offset to the orthophoto's own accuracy. One point moves the map; two or more are fitted as a
rigid or a similarity transform in the projected frame of the georeference in force.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from pyproj import Transformer

from ..config import ControlPointConfig
from ..errors import InputError
from ..model import Georeference
from .align import weighted_similarity
from .georef import local_to_projected


def _projected(points: list[ControlPointConfig], g: Georeference) -> np.ndarray:
    lon = np.array([p.lon_deg for p in points])
    lat = np.array([p.lat_deg for p in points])
    e, n = Transformer.from_crs("EPSG:4326", g.projected_crs, always_xy=True).transform(lon, lat)
    return np.column_stack([e, n])


def _local(points: list[ControlPointConfig]) -> np.ndarray:
    return np.array([[p.x_m, p.y_m] for p in points], dtype=np.float64).reshape(-1, 2)


def fit_control_points(points: list[ControlPointConfig], prior: Georeference | None, fit: str = "rigid") -> Georeference:
    """The georeference that puts the control points where they belong (least squares)."""
    if not points:
        raise InputError("control points: none given")
    if prior is None:
        if len(points) < 2:
            raise InputError("control points: one point gives a position but no rotation; give two or more, "
                             "or a GPS track or georef.gamma_deg for the rotation")
        prior = Georeference(float(np.mean([p.lat_deg for p in points])), float(np.mean([p.lon_deg for p in points])))
    a, b = _local(points), _projected(points, prior)
    if len(points) == 1:
        shift = b[0] - local_to_projected(a, prior)[0]
        g = replace(prior, offset_e_m=prior.offset_e_m + float(shift[0]), offset_n_m=prior.offset_n_m + float(shift[1]),
                    method=f"{prior.method}; shifted onto 1 control point")
    else:
        if np.ptp(a, axis=0).max() < 1.0:
            raise InputError("control points: the points are less than 1 m apart in the survey; spread them out")
        # prior.scale turns metres into the CRS's units (feet...): a rigid fit keeps it, a similarity refines it
        r, t, s = weighted_similarity(a * prior.scale, b, np.ones(len(a)), with_scale=fit == "similarity")
        gamma = float(np.rad2deg(np.arctan2(r[1, 0], r[0, 0])))
        g = replace(prior, gamma_deg=gamma, offset_e_m=float(t[0]), offset_n_m=float(t[1]), scale=s * prior.scale,
                    method=f"control points: {fit} fit to {len(points)} points")
    res = control_point_residuals(points, g)
    return replace(g, rmse_m=float(np.sqrt(np.mean(res ** 2))))


def control_point_residuals(points: list[ControlPointConfig], g: Georeference) -> np.ndarray:
    """Distance (m, in the projected frame) from where each point lands to where it belongs."""
    if not points:
        return np.zeros(0)
    return np.linalg.norm(local_to_projected(_local(points), g) - _projected(points, g), axis=1)
