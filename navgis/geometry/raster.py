"""Points to rasters, and boolean rasters back to polygons."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

from ..columns import column_max, column_min


MAX_CELLS = 400_000_000   # 1.6 GB of int32 counts: beyond it a cell size, not the survey, is what is wrong


@dataclass(frozen=True)
class Grid:
    """A regular grid: cell (i, j) spans x0 + j*cell .. +cell, y0 + i*cell .. +cell."""

    x0: float
    y0: float
    cell: float
    nx: int
    ny: int

    @classmethod
    def covering(cls, xy: np.ndarray, cell: float, margin_cells: int = 1) -> "Grid":
        if len(xy) == 0:
            return cls(0.0, 0.0, cell, 0, 0)
        lo = np.floor(column_min(xy) / cell) * cell - margin_cells * cell
        hi = column_max(xy)
        nx, ny = (np.floor((hi - lo) / cell).astype(int) + 1 + margin_cells)
        if int(nx) * int(ny) > MAX_CELLS:
            from ..errors import InputError

            raise InputError(f"a grid of {int(nx):,} x {int(ny):,} cells of {cell:g} m over "
                             f"{hi[0] - lo[0]:.0f} x {hi[1] - lo[1]:.0f} m is too large to hold; use larger cells")
        return cls(float(lo[0]), float(lo[1]), cell, int(nx), int(ny))

    def index(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        j = np.floor((xy[:, 0] - self.x0) / self.cell).astype(np.int64)
        i = np.floor((xy[:, 1] - self.y0) / self.cell).astype(np.int64)
        return i, j

    def count(self, xy: np.ndarray) -> np.ndarray:
        """Points per cell (ny, nx); points outside the grid are ignored."""
        grid = np.zeros((self.ny, self.nx), dtype=np.int32)
        if len(xy):
            i, j = self.index(xy)
            ok = (i >= 0) & (i < self.ny) & (j >= 0) & (j < self.nx)
            # bincount, not np.add.at, which is ten times slower (0.12 s of the polygons on the demo)
            flat = np.bincount(i[ok] * self.nx + j[ok], minlength=self.ny * self.nx)
            grid = flat.astype(np.int32).reshape(self.ny, self.nx)
        return grid


def as_multipolygon(geom: shapely.Geometry | None) -> MultiPolygon:
    """Keep only the areal parts of `geom`, made valid, as a MultiPolygon (possibly empty)."""
    if geom is None or geom.is_empty:
        return MultiPolygon()
    if not geom.is_valid:
        geom = shapely.make_valid(geom)
    out: list[Polygon] = []
    for g in shapely.get_parts(geom):  # a collection may hold polygons and multipolygons side by side
        if isinstance(g, Polygon) and not g.is_empty:
            out.append(g)
        elif isinstance(g, MultiPolygon):
            out.extend(p for p in g.geoms if not p.is_empty)
    return MultiPolygon(out)


def mask_to_polygon(mask: np.ndarray, grid: Grid) -> MultiPolygon:
    """Union of the set cells of `mask` (ny, nx) as a valid MultiPolygon (GDAL polygonize, via rasterio)."""
    if not mask.any():
        return MultiPolygon()
    from rasterio.features import shapes
    from rasterio.transform import Affine

    m = np.ascontiguousarray(mask, dtype=np.uint8)
    transform = Affine(grid.cell, 0.0, grid.x0, 0.0, grid.cell, grid.y0)
    polys = [shapely.geometry.shape(g) for g, _ in shapes(m, mask=m.astype(bool), transform=transform, connectivity=4)]
    return as_multipolygon(shapely.MultiPolygon([shapely.orient_polygons(p) for p in polys]))


def overlay(op: str, a: shapely.Geometry, b: shapely.Geometry, grid_m: float = 1e-4) -> shapely.Geometry:
    """shapely intersection/difference/union; if GEOS's floating overlay fails on near-coincident
    edges (it can, after a lon/lat round trip), redo it snap-rounded to a `grid_m` precision grid."""
    fn = {"intersection": shapely.intersection, "difference": shapely.difference, "union": shapely.union}[op]
    try:
        return fn(a, b)
    except shapely.errors.GEOSException:
        return fn(a, b, grid_size=grid_m)
