"""Occupancy grids out: a greyscale PNG cropped to what the laser saw, and what places it.

ROS map_server's convention for the grey levels (free 254, unknown 205, occupied 0), so the image
reads like any robot map, and NAME.yaml beside it is the map_server / nav2 map file that loads it
(in the survey's local frame, the map frame of its trajectory). For GIS readers, the world file
(NAME.pgw) carries the affine transform (with the survey's rotation gamma when georeferenced),
which GDAL, and so QGIS, reads beside a PNG; GDAL takes the CRS of a PNG only from NAME.png.aux.xml,
and the .prj is for ESRI readers (ArcGIS), which GDAL does not read for a PNG.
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


MARGIN_CELLS = 4   # unknown cells kept around what was seen


def side_files(png: Path) -> list[Path]:
    """What write_occupancy_png writes beside the PNG (checked, like the PNG, before any work)."""
    return [png.with_suffix(".pgw"), png.with_suffix(".prj"), Path(str(png) + ".aux.xml"), png.with_suffix(".yaml")]


def seen_window(px: np.ndarray, margin: int = MARGIN_CELLS) -> tuple[int, int, int, int]:
    """(row0, row1, col0, col1), end exclusive, of the image's cells that are not unknown, plus a margin."""
    rows, cols = np.flatnonzero((px != UNKNOWN).any(axis=1)), np.flatnonzero((px != UNKNOWN).any(axis=0))
    if len(rows) == 0:
        return 0, px.shape[0], 0, px.shape[1]
    return (max(int(rows[0]) - margin, 0), min(int(rows[-1]) + margin + 1, px.shape[0]),
            max(int(cols[0]) - margin, 0), min(int(cols[-1]) + margin + 1, px.shape[1]))


def occupancy_pixels(grid: GridLevel, free_below: float = 0.35, occupied_above: float = 0.65) -> np.ndarray:
    """Rows from north (top) to south, as images are stored."""
    px = np.full(grid.prob.shape, UNKNOWN, dtype=np.uint8)
    px[grid.prob < free_below] = FREE
    px[grid.prob > occupied_above] = OCCUPIED
    return px[::-1]


# The world file is written here, not by GDAL's PNG driver (WORLDFILE=YES): GDAL names its side
# files after the file it writes, which is the atomic temporary name, so each would have to be
# found and renamed by hand; the six numbers are the grid's affine transform, with gamma.
def world_file(grid: GridLevel, georef: Georeference | None, row0: int = 0, col0: int = 0) -> str:
    """Six lines: A D B E C F, mapping (column, row) of pixel centres to x, y (local, or projected);
    `row0`, `col0`: where the written image starts in occupancy_pixels' rows and columns."""
    ny, _ = grid.prob.shape
    r = grid.res
    x0 = grid.ox + (col0 + 0.5) * r      # centre of the top-left pixel, local frame
    y0 = grid.oy + (ny - row0 - 0.5) * r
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
                        overwrite: bool = True) -> tuple[Path, tuple[int, int]]:
    """The PNG and its side files; returns the PNG's path and its (width, height) in pixels."""
    from PIL import Image
    from pyproj import CRS

    path = Path(path)
    px = occupancy_pixels(grid)
    r0, r1, c0, c1 = seen_window(px)
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(px[r0:r1, c0:c1]), mode="L").save(buf, format="PNG", optimize=True)
    out = atomic_write_bytes(path, buf.getvalue(), overwrite)
    atomic_write_text(path.with_suffix(".pgw"), world_file(grid, georef, r0, c0), overwrite=True)
    ny = grid.prob.shape[0]
    atomic_write_text(path.with_suffix(".yaml"), map_yaml(path.name, grid.res, grid.ox + c0 * grid.res,
                                                          grid.oy + (ny - r1) * grid.res), overwrite=True)
    if georef is not None:
        wkt = CRS.from_user_input(georef.projected_crs).to_wkt()
        atomic_write_text(path.with_suffix(".prj"), wkt, overwrite=True)  # ESRI readers
        # GDAL (rasterio) takes the CRS of a world-filed PNG from its auxiliary file.
        from xml.sax.saxutils import escape

        atomic_write_text(Path(str(path) + ".aux.xml"), f"<PAMDataset><SRS>{escape(wkt)}</SRS></PAMDataset>\n",
                          overwrite=True)
    return out, (c1 - c0, r1 - r0)


def map_yaml(image: str, resolution_m: float, origin_x_m: float, origin_y_m: float) -> str:
    """ROS map_server's map file: `origin` is the lower-left pixel's corner in the map frame.
    With negate 0 a pixel p is occupied with probability (255 - p) / 255: free 254 is 0.004 (free),
    unknown 205 is 0.196 (just above free_thresh: unknown, in trinary mode), occupied 0 is 1."""
    return (f"image: {image}\nmode: trinary\nresolution: {resolution_m:g}\n"
            f"origin: [{origin_x_m:.6f}, {origin_y_m:.6f}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
