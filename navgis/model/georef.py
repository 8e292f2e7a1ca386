"""How the local survey frame sits on the Earth."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Georeference:
    """Local frame -> projected CRS -> WGS84.

    The projected CRS is a transverse Mercator tangent at (origin_lat_deg, origin_lon_deg) with
    scale 1 (a local tangent plane; distortion < 1e-6 within 1 km). A local point p maps to
    easting/northing  R(gamma) @ p * scale + (offset_e_m, offset_n_m), gamma counter-clockwise
    from local x to east. When `crs` is set (a point cloud that came with its CRS), that CRS is
    the projected one; `scale` then turns local metres into its units (1/0.3048 for feet) and
    the offsets are in its units.
    """

    origin_lat_deg: float
    origin_lon_deg: float
    gamma_deg: float = 0.0
    offset_e_m: float = 0.0
    offset_n_m: float = 0.0
    scale: float = 1.0
    method: str = "manual"
    rmse_m: float | None = None
    crs: str | None = None  # a recording's own CRS (e.g. a LAS file's); None: the tangent plane above
    gamma_sigma_deg: float | None = None   # 1-sigma of gamma, from a fit that can tell
    position_sigma_m: float | None = None  # 1-sigma of where the survey's centre lands (east/north RMS)

    @property
    def projected_crs(self) -> str:
        if self.crs is not None:
            return self.crs
        return (f"+proj=tmerc +lat_0={self.origin_lat_deg:.10f} +lon_0={self.origin_lon_deg:.10f} "
                "+k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs")
