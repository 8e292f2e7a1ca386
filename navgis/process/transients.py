"""People and other things that moved: removed by reasoning along the beams.

A pole stops every beam aimed at it; a person standing somewhere for a moment lets the beams
through before and after. The horizontal laser sweeps the whole site at knee height 40 times a
second, so it says, for each cell where the inclined laser found an obstacle, how often that
cell's obstacle band (from the step height to the obstacle's top) was crossed by a beam that went
on to hit something farther away (seen free), and how often a beam ended there (seen occupied).
A cell seen free more than twice as often as occupied held something that moved; its points
become TRANSIENT and leave no phantom obstacle. The ground under it stays as it was, so nothing
real is eaten: only obstacle points are relabelled.

The traversal is written by hand (numba): no library walks rays through a 2D grid against a
sparse set of cells at this rate; open3d's and OctoMap's ray casting build full 3D voxel maps.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy import ndimage

from ..geometry.raster import Grid
from ..model import PointCloud, TerrainClass, TerrainLabels

CELL_M = 0.2        # a person's footprint: enough beams per cell to tell
FINE_CELL_M = 0.05  # fine enough that a beam passing a 10 cm post misses the post's cells
COARSE_M = 0.4      # cells that mark where any obstacle is, so beams cross open ground in big steps
TOP_MARGIN_M = 0.05   # a beam grazing an obstacle's top is no evidence that it moved


@njit(cache=True, nogil=True)
def _walk(origin, end, ends_on_return, cell_id, coarse, x0, y0, cell, big, band_lo, band_hi, passes, hits):  # pragma: no cover - numba
    """Step along each beam: across open ground by the distance to the nearest big cell holding an
    obstacle (`coarse`, a chessboard distance transform), finely (a third of a cell) inside big
    cells that hold one, so thin posts are not stepped over."""
    ny, nx = cell_id.shape
    cny, cnx = coarse.shape
    for r in range(origin.shape[0]):
        ox, oy, oz = origin[r, 0], origin[r, 1], origin[r, 2]
        ex, ey, ez = end[r, 0], end[r, 1], end[r, 2]
        dx, dy = ex - ox, ey - oy
        length = np.sqrt(dx * dx + dy * dy)
        if length < 1e-6:
            continue
        ux, uy = dx / length, dy / length
        s = 0.0
        last = -1
        while s < length:
            px, py = ox + s * ux - x0, oy + s * uy - y0
            if px < 0 or py < 0:
                s += 0.5 * big
                continue
            ci, cj = int(py / big), int(px / big)
            if ci >= cny or cj >= cnx:
                s += 0.5 * big
                continue
            d = coarse[ci, cj]  # chessboard distance (big cells) to the nearest cell holding an obstacle
            if d > 0:
                s += max(0.5, d - 1.0) * big
                continue
            i, j = int(py / cell), int(px / cell)
            s += cell / 3.0
            if i >= ny or j >= nx:
                continue
            c = cell_id[i, j]
            if c < 0 or c == last:
                continue
            last = c
            if ends_on_return and length - s < 1.5 * cell:  # it ends here or next door: not a pass
                continue
            z = oz + (s / length) * (ez - oz)
            if band_lo[c] < z < band_hi[c]:
                passes[c] += 1
        if not ends_on_return:
            continue
        fx, fy = (ex - x0) / cell, (ey - y0) / cell
        j, i = int(fx), int(fy)
        if fx >= 0 and fy >= 0 and i < ny and j < nx:
            c = cell_id[i, j]
            if c >= 0 and band_lo[c] < ez < band_hi[c] + TOP_MARGIN_M:
                hits[c] += 1


def _evidence(p: np.ndarray, ground: np.ndarray, max_step_m: float, cell_m: float,
              ray_sets: list[tuple[PointCloud, bool]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per obstacle point's cell at `cell_m`: (passes, hits) and the point -> cell map."""
    grid = Grid.covering(p[:, :2], cell_m)
    i, j = grid.index(p[:, :2])
    cells, inverse = np.unique(i * grid.nx + j, return_inverse=True)
    cell_id = np.full(grid.ny * grid.nx, -1, dtype=np.int64)
    cell_id[cells] = np.arange(len(cells))
    top = np.full(len(cells), -np.inf)
    np.maximum.at(top, inverse, p[:, 2])
    base = np.full(len(cells), np.inf)
    np.minimum.at(base, inverse, ground)
    band_lo, band_hi = base + max_step_m, top - TOP_MARGIN_M
    k = max(1, int(round(COARSE_M / cell_m)))
    cny, cnx = -(-grid.ny // k), -(-grid.nx // k)
    coarse = np.zeros((cny * k, cnx * k), dtype=bool)
    coarse[:grid.ny, :grid.nx] = (cell_id >= 0).reshape(grid.ny, grid.nx)
    coarse = ndimage.distance_transform_cdt(~coarse.reshape(cny, k, cnx, k).any(axis=(1, 3)), metric="chessboard")
    passes = np.zeros(len(cells), dtype=np.int64)
    hits = np.zeros(len(cells), dtype=np.int64)
    for rays, ends in ray_sets:
        if rays is not None and len(rays):
            _walk(rays.origin_m.astype(np.float64), rays.xyz_m.astype(np.float64), ends, cell_id.reshape(grid.ny, grid.nx),
                  coarse, float(grid.x0), float(grid.y0), float(cell_m), float(k * cell_m), band_lo, band_hi, passes, hits)
    return passes, hits, inverse


def remove_transients(cloud: PointCloud, labels: TerrainLabels, rays: PointCloud, max_step_m: float,
                      ratio: float = 2.0, min_passes: int = 3, open_rays: PointCloud | None = None) -> TerrainLabels:
    """Relabel positive-obstacle points in cells the beams of `rays` (origin -> return) saw free.

    `open_rays`: beams that returned nothing (REP 117 +inf), cut at a carving range: free all along.
    Evidence is gathered at two scales. At 20 cm a person's footprint collects enough beams to
    tell; but a beam passing a 10 cm post crosses the post's 20 cm cell too, so a point whose 5 cm
    cell keeps stopping beams stays, whatever the coarse scale says.
    """
    lab = labels.labels
    obstacle = np.flatnonzero(lab == TerrainClass.OBSTACLE)
    if len(obstacle) == 0 or labels.height_above_ground_m is None:
        return labels
    p = cloud.xyz_m[obstacle].astype(np.float64)
    ground = p[:, 2] - labels.height_above_ground_m[obstacle]
    sets = [(rays, True), (open_rays, False)]
    passes, hits, inv = _evidence(p, ground, max_step_m, CELL_M, sets)
    moved = ((passes >= min_passes) & (passes > ratio * hits))[inv]
    if moved.any():
        fp, fh, finv = _evidence(p[moved], ground[moved], max_step_m, FINE_CELL_M, sets)
        static = ((fh >= 2) & (fp <= ratio * fh))[finv]
        moved[np.flatnonzero(moved)[static]] = False
    out = lab.copy()
    out[obstacle[moved]] = TerrainClass.TRANSIENT
    return TerrainLabels(out, labels.method, labels.height_above_ground_m)
