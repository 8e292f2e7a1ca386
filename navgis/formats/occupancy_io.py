"""Occupancy grids out: a greyscale PNG with a world file (.pgw) and, when placed on the Earth, a .prj.

ROS map_server's convention for the grey levels (free 254, unknown 205, occupied 0), so the image
reads like any robot map; the world file carries the affine transform (with the survey's rotation
gamma when georeferenced), which QGIS and GDAL read beside the image.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from ..export.atomic import atomic_write_bytes, atomic_write_text
from ..model import Georeference
from ..process.scanmatch.grid import GridLevel

FREE, UNKNOWN, OCCUPIED = 254, 205, 0


def side_files(png: Path) -> list[Path]:
    """What write_occupancy_png writes beside the PNG (checked, like the PNG, before any work)."""
    return [png.with_suffix(".pgw"), png.with_suffix(".prj"), Path(str(png) + ".aux.xml")]


def occupancy_pixels(grid: GridLevel, free_below: float = 0.35, occupied_above: float = 0.65) -> np.ndarray:
    """Rows from north (top) to south, as images are stored."""
    px = np.full(grid.prob.shape, UNKNOWN, dtype=np.uint8)
    px[grid.prob < free_below] = FREE
    px[grid.prob > occupied_above] = OCCUPIED
    return px[::-1]


def world_file(grid: GridLevel, georef: Georeference | None) -> str:
    """Six lines: A D B E C F, mapping (column, row) of pixel centres to x, y (local, or projected)."""
    ny, _ = grid.prob.shape
    r = grid.res
    x0 = grid.ox + 0.5 * r               # centre of the top-left pixel, local frame
    y0 = grid.oy + (ny - 0.5) * r
    if georef is None:
        a, d, b, e, c, f = r, 0.0, 0.0, -r, x0, y0
    else:
        g, k = math.radians(georef.gamma_deg), georef.scale
        cg, sg = math.cos(g), math.sin(g)
        a, d = k * r * cg, k * r * sg      # one column east in the image is +x local
        b, e = k * r * sg, -k * r * cg     # one row down is -y local
        c = k * (cg * x0 - sg * y0) + georef.offset_e_m
        f = k * (sg * x0 + cg * y0) + georef.offset_n_m
    return "\n".join(f"{v:.10f}" for v in (a, d, b, e, c, f)) + "\n"


def write_occupancy_png(grid: GridLevel, path: str | Path, georef: Georeference | None = None,
                        overwrite: bool = True) -> Path:
    from PIL import Image
    from pyproj import CRS

    path = Path(path)
    buf = io.BytesIO()
    Image.fromarray(occupancy_pixels(grid), mode="L").save(buf, format="PNG", optimize=True)
    out = atomic_write_bytes(path, buf.getvalue(), overwrite)
    atomic_write_text(path.with_suffix(".pgw"), world_file(grid, georef), overwrite=True)
    if georef is not None:
        wkt = CRS.from_user_input(georef.projected_crs).to_wkt()
        atomic_write_text(path.with_suffix(".prj"), wkt, overwrite=True)  # QGIS, ArcGIS
        # GDAL (rasterio) takes the CRS of a world-filed PNG from its auxiliary file.
        from xml.sax.saxutils import escape

        atomic_write_text(Path(str(path) + ".aux.xml"), f"<PAMDataset><SRS>{escape(wkt)}</SRS></PAMDataset>\n",
                          overwrite=True)
    return out
