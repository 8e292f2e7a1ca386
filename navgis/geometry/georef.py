"""Local survey frame <-> projected CRS <-> WGS84 with pyproj (always_xy: lon, lat order)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import shapely
from pyproj import Transformer
from pyproj.exceptions import CRSError

from ..config import GeorefConfig
from ..errors import InputError
from ..model import Georeference, GpsFixes, Trajectory


@lru_cache(maxsize=16)
def _to_wgs84(projected_crs: str) -> Transformer:
    try:
        return Transformer.from_crs(projected_crs, "EPSG:4326", always_xy=True)
    except CRSError as err:
        raise InputError(f"projected CRS {projected_crs!r} is not valid: {err}") from None


def to_wgs84(projected_crs: str) -> Transformer:
    """`projected_crs` -> lon, lat (cached)."""
    return _to_wgs84(projected_crs)


@lru_cache(maxsize=16)
def from_wgs84(crs: str) -> Transformer:
    """lon, lat -> `crs` (cached: making a transformer costs ~40 ms, applying one microseconds)."""
    try:
        return Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    except CRSError as err:
        raise InputError(f"CRS {crs!r} is not valid: {err}") from None


def resolve_crs(name: str, g: Georeference) -> str:
    """An output CRS as an authority code: 'utm' becomes the UTM zone (WGS84) at the survey's origin."""
    from pyproj import CRS
    from pyproj.aoi import AreaOfInterest
    from pyproj.database import query_utm_crs_info

    if name.strip().lower() == "utm":
        aoi = AreaOfInterest(g.origin_lon_deg, g.origin_lat_deg, g.origin_lon_deg, g.origin_lat_deg)
        found = query_utm_crs_info(datum_name="WGS 84", area_of_interest=aoi)
        if not found:
            raise InputError(f"export.crs = utm: no UTM zone found at {g.origin_lat_deg:.5f}, {g.origin_lon_deg:.5f}")
        return f"{found[0].auth_name}:{found[0].code}"
    try:
        crs = CRS.from_user_input(name)
    except CRSError as err:
        raise InputError(f"export.crs = {name!r}: not a CRS pyproj knows ({err}); try EPSG:4326, utm or EPSG:3763") from None
    if not (crs.is_geographic or crs.is_projected):
        raise InputError(f"export.crs = {name!r}: expected a geographic or projected 2D CRS")
    auth = crs.to_authority()
    return f"{auth[0]}:{auth[1]}" if auth else crs.to_wkt()


def local_to_projected(xy: np.ndarray, g: Georeference) -> np.ndarray:
    c, s = np.cos(np.deg2rad(g.gamma_deg)), np.sin(np.deg2rad(g.gamma_deg))
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    e = g.scale * (c * xy[:, 0] - s * xy[:, 1]) + g.offset_e_m
    n = g.scale * (s * xy[:, 0] + c * xy[:, 1]) + g.offset_n_m
    return np.column_stack([e, n])


def projected_to_local(en: np.ndarray, g: Georeference) -> np.ndarray:
    c, s = np.cos(np.deg2rad(g.gamma_deg)), np.sin(np.deg2rad(g.gamma_deg))
    en = np.asarray(en, dtype=np.float64).reshape(-1, 2)
    de, dn = (en[:, 0] - g.offset_e_m) / g.scale, (en[:, 1] - g.offset_n_m) / g.scale
    return np.column_stack([c * de + s * dn, -s * de + c * dn])


def local_to_lonlat(xy: np.ndarray, g: Georeference) -> np.ndarray:
    en = local_to_projected(xy, g)
    lon, lat = _to_wgs84(g.projected_crs).transform(en[:, 0], en[:, 1])
    return np.column_stack([lon, lat])


def lonlat_to_local(lonlat: np.ndarray, g: Georeference) -> np.ndarray:
    ll = np.asarray(lonlat, dtype=np.float64).reshape(-1, 2)
    e, n = _to_wgs84(g.projected_crs).transform(ll[:, 0], ll[:, 1], direction="INVERSE")
    return projected_to_local(np.column_stack([e, n]), g)


def geometry_to_lonlat(geom: shapely.Geometry, g: Georeference) -> shapely.Geometry:
    return shapely.transform(geom, lambda xy: local_to_lonlat(xy, g))


def geometry_to_local(geom: shapely.Geometry, g: Georeference) -> shapely.Geometry:
    return shapely.transform(geom, lambda ll: lonlat_to_local(ll, g))


def baseline_georeference(trajectory: Trajectory, gps: GpsFixes, cfg: GeorefConfig) -> Georeference:
    """The thesis's georeference: the local origin at the first GPS fix, rotated by gamma.

    gamma comes from the config (hand-tuned, as in the thesis) or, when unset, from one
    two-point comparison: the heading from the first fix to the fix farthest from it, against
    the trajectory's heading between the same two instants.
    """
    good = gps.select(gps.quality >= cfg.min_fix_quality)
    if len(good) == 0:
        raise InputError("georeference: the survey has no GPS fix of quality >= "
                         f"{cfg.min_fix_quality}; set georef.gamma_deg and an origin by hand")
    lat0, lon0 = float(good.lat_deg[0]), float(good.lon_deg[0])
    gamma = cfg.gamma_deg
    method = "first fix + configured gamma"
    if gamma is None:
        probe = Georeference(lat0, lon0)
        en = _to_wgs84(probe.projected_crs).transform(good.lon_deg, good.lat_deg, direction="INVERSE")
        en = np.column_stack(en)
        far = int(np.argmax(np.linalg.norm(en - en[0], axis=1)))
        pos, _ = trajectory.interpolate(good.stamp_ns[[0, far]])
        d_gps, d_loc = en[far] - en[0], pos[1, :2] - pos[0, :2]
        if far == 0 or np.linalg.norm(d_gps) < 5.0 or np.linalg.norm(d_loc) < 5.0:
            gamma, method = 0.0, "first fix, gamma 0 (GPS track too short to estimate it)"
        else:
            gamma = float(np.rad2deg(np.arctan2(d_gps[1], d_gps[0]) - np.arctan2(d_loc[1], d_loc[0])))
            gamma = (gamma + 180.0) % 360.0 - 180.0
            method = "first fix + two-point gamma"
    # The first fix marks where the vehicle was at that instant, not at the local origin.
    first_local, _ = trajectory.interpolate(good.stamp_ns[:1])
    g = Georeference(lat0, lon0, float(gamma), 0.0, 0.0, 1.0, method)
    shift = local_to_projected(first_local[:, :2], g)[0]
    return Georeference(lat0, lon0, float(gamma), cfg.offset_e_m - float(shift[0]), cfg.offset_n_m - float(shift[1]), 1.0, method)
