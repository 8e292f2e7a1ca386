"""Obstacle polygons and the navigable area from labelled points (the baseline's method).

Euclidean clustering is done as connected components on a 2D grid of cell `cluster_cell_m`
(8-connected): the same clusters PCL's Euclidean extraction finds at tolerance ~ one cell, in
linear time and memory (open3d's DBSCAN is 150-250x slower here and needs ~190 B/point). The
components are scipy.sparse.csgraph's over the occupied cells, not scipy.ndimage.label over the
grid: the same labels, and the pose graph has already imported scipy.sparse, where
scipy.ndimage costs 0.12 s more of every command's start-up.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import MultiPolygon

from ..config import PolygonConfig
from ..model import MapLayers, Obstacle, PointCloud, TerrainClass, TerrainLabels
from .raster import Grid, as_multipolygon, mask_to_polygon, overlay


def cluster_points(xy: np.ndarray, cell_m: float) -> tuple[np.ndarray, int]:
    """Cluster label (0..n-1) per point by 8-connected grid components; returns (labels, n)."""
    if len(xy) == 0:
        return np.zeros(0, np.int64), 0
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    grid = Grid.covering(xy, cell_m)
    occupied = grid.count(xy) > 0
    cells = np.flatnonzero(occupied)                    # raster order
    node = np.full(occupied.size, -1, dtype=np.int64)
    node[cells] = np.arange(len(cells))
    node = node.reshape(occupied.shape)
    ny, nx = occupied.shape
    a, b = [], []
    # each cell with its right, lower-left, lower and lower-right neighbours: all 8 links, once
    for di, dj in ((0, 1), (1, -1), (1, 0), (1, 1)):
        src = node[:ny - di, max(-dj, 0):nx - max(dj, 0)]
        dst = node[di:, max(dj, 0):nx + min(dj, 0)]
        both = (src >= 0) & (dst >= 0)
        a.append(src[both])
        b.append(dst[both])
    a, b = np.concatenate(a), np.concatenate(b)
    n, comp = connected_components(coo_matrix((np.ones(len(a), np.int8), (a, b)), shape=(len(cells), len(cells))),
                                   directed=False)
    # numbered by first cell in raster order, as scipy.ndimage.label numbers them
    _, first = np.unique(comp, return_index=True)
    rank = np.empty(n, dtype=np.int64)
    rank[np.argsort(first)] = np.arange(n)
    i, j = grid.index(xy)
    return rank[comp[node[i, j]]], int(n)


def _footprint(xy: np.ndarray, cfg: PolygonConfig) -> shapely.Geometry:
    """A cluster's outline: the cells its points fall in, or a hull of them grown by half a cell
    (a cluster one cell wide has a degenerate hull)."""
    if cfg.hull == "cells":
        grid = Grid.covering(xy, cfg.cluster_cell_m)
        cells = mask_to_polygon(grid.count(xy) > 0, grid)
        # Cells that touch only at a corner are one cluster (8-connected) but two polygons: a
        # closing by a tenth of a cell joins them with a neck, and changes the area by 0.2 %.
        r = cfg.cluster_cell_m / 10
        return cells.buffer(r, quad_segs=1).buffer(-r, quad_segs=1)
    mp = shapely.MultiPoint(xy)
    hull = shapely.concave_hull(mp, cfg.concave_ratio) if cfg.hull == "concave" else mp.convex_hull
    return hull.buffer(cfg.cluster_cell_m / 2, quad_segs=2, join_style="mitre")


def obstacle_polygons(cloud: PointCloud, labels: TerrainLabels, cfg: PolygonConfig) -> tuple[Obstacle, ...]:
    out: list[Obstacle] = []
    # A wall's returns above the vehicle's height are overhead, but the wall is as high as its top:
    # an obstacle's height counts the overhead returns over its footprint too.
    # Sorted by x, so each obstacle tests only the overhead returns within its own x extent (an
    # airborne cloud's canopy is millions of returns, a campus thousands of obstacles).
    over = np.flatnonzero(labels.labels == TerrainClass.OVERHEAD)
    over_xy = cloud.xyz_m[over, :2].astype(np.float64)
    over_h = labels.height_above_ground_m[over] if labels.height_above_ground_m is not None else np.zeros(len(over_xy))
    by_x = np.argsort(over_xy[:, 0], kind="stable")
    over_xy, over_h = over_xy[by_x], over_h[by_x]
    for cls, kind in ((TerrainClass.OBSTACLE, "positive"), (TerrainClass.NEGATIVE, "negative")):
        sel = labels.labels == cls
        xy = cloud.xyz_m[sel, :2].astype(np.float64)
        h = labels.height_above_ground_m[sel] if labels.height_above_ground_m is not None else np.zeros(len(xy))
        lab, n = cluster_points(xy, cfg.cluster_cell_m)
        if n == 0:
            continue
        counts = np.bincount(lab, minlength=n)
        keep = np.flatnonzero(counts >= cfg.min_cluster_points)
        if len(keep) == 0:
            continue
        order = np.argsort(lab, kind="stable")
        starts = np.searchsorted(lab[order], keep)
        for k, s0 in zip(keep, starts):
            idx = order[s0:s0 + counts[k]]
            poly = _footprint(xy[idx], cfg)
            if cfg.simplify_m > 0:
                poly = poly.simplify(cfg.simplify_m)
            for part in as_multipolygon(poly).geoms:
                hk = h[idx]
                height = float(np.nanmax(hk)) if kind == "positive" else float(-np.nanmin(hk))
                if kind == "positive" and len(over_xy):
                    x0, _, x1, _ = part.bounds
                    lo = np.searchsorted(over_xy[:, 0], x0, side="left")
                    hi = np.searchsorted(over_xy[:, 0], x1, side="right")
                    near = over_xy[lo:hi]
                    above = over_h[lo:hi][shapely.contains_xy(part, near[:, 0], near[:, 1])]
                    height = max(height, float(np.nanmax(above))) if len(above) else height
                out.append(Obstacle(shapely.orient_polygons(part), kind, round(height, 3), int(len(idx))))
    return tuple(out)


def coverage_cell(xy: np.ndarray, cell_m: float) -> float:
    """The configured cell, or larger for a sparse cloud (airborne LiDAR has ~1 point/m2), so that
    coverage is an area and not a sieve of single cells: about 1.5 points per cell at least."""
    if len(xy) == 0:
        return cell_m
    coarse = Grid.covering(xy, 1.0)
    occupied = np.count_nonzero(coarse.count(xy))
    density = len(xy) / max(occupied, 1)  # points per m2 where there are points
    return float(max(cell_m, np.sqrt(1.5 / density)))


def coverage_polygon(cloud: PointCloud, cell_m: float, labels: TerrainLabels | None = None) -> MultiPolygon:
    """Cells where the laser returned at least one point; not counting overhead returns (a canopy
    seen from below says nothing of the ground under it).

    Beside anything that is not ground the cells are split in four: a cell is as large as the
    beams' spacing needs, but one ground return a few centimetres from a planter's unseen side
    made a whole cell of it covered, and up to 0.25 m of the planter was drawn navigable. There
    a quarter cell counts only where returns fell (its one-cell gaps closed, as between scan lines)."""
    xy = cloud.xyz_m[:, :2].astype(np.float64)
    keep = np.all(np.isfinite(xy), axis=1)
    near = np.zeros(len(xy), dtype=bool)
    if labels is not None and len(labels.labels) == len(xy):
        keep &= labels.labels != TerrainClass.OVERHEAD
        near = ~np.isin(labels.labels, (TerrainClass.GROUND, TerrainClass.UNKNOWN))
    xy, near = xy[keep], near[keep]
    cell = coverage_cell(xy, cell_m)
    grid = Grid.covering(xy, cell, margin_cells=1 + NEAR_CELLS)
    coarse = grid.count(xy) > 0
    # nothing beside; a sparse (airborne) cloud; or a grid whose quarter cells would not fit in memory
    if not near.any() or cell > cell_m or 4 * grid.nx * grid.ny > FINE_MAX_CELLS:
        return mask_to_polygon(coarse, grid)
    fine = Grid(grid.x0, grid.y0, cell / 2, 2 * grid.nx, 2 * grid.ny)
    seen = _closed(fine.count(xy) > 0)
    beside = _spread(fine.count(xy[near]) > 0, 2 * NEAR_CELLS, any_of=True)
    mask = np.where(beside, seen, np.repeat(np.repeat(coarse, 2, axis=0), 2, axis=1))
    return mask_to_polygon(mask, fine)


NEAR_CELLS = 2  # coverage cells about a return that is not ground drawn at a quarter cell
FINE_MAX_CELLS = 50_000_000  # a few hundred MB of masks at most


def _spread(mask: np.ndarray, r: int, any_of: bool) -> np.ndarray:
    """A square binary dilation (any_of) or erosion of `mask` by r cells, one axis after the other;
    beyond the grid counts as unset for a dilation and set for an erosion. By hand: scipy.ndimage
    costs every command 0.12 s to import."""
    out = mask
    for axis in (0, 1):
        acc = out.copy()
        n = out.shape[axis]
        for d in range(1, r + 1):
            for lo, hi, src in ((d, n, slice(0, n - d)), (0, n - d, slice(d, n))):
                sl = [slice(None)] * 2
                sl[axis] = slice(lo, hi)
                sr = [slice(None)] * 2
                sr[axis] = src
                part = acc[tuple(sl)]
                acc[tuple(sl)] = (part | out[tuple(sr)]) if any_of else (part & out[tuple(sr)])
        out = acc
    return out


def _closed(mask: np.ndarray) -> np.ndarray:
    """One-cell gaps between returns closed (a 3x3 closing)."""
    return _spread(_spread(mask, 1, any_of=True), 1, any_of=False)


def build_layers(cloud: PointCloud, labels: TerrainLabels, cfg: PolygonConfig,
                 grow_m: float = 0.0, reach_from: np.ndarray | None = None) -> MapLayers:
    """Navigable = coverage minus the obstacles (the baseline), optionally with the obstacles grown
    by `grow_m` (half the vehicle's width) and only the parts reachable from the path `reach_from`
    (N, 2): ground the vehicle cannot get to, a sunken court, the far side of a wall, is not navigable."""
    obstacles = obstacle_polygons(cloud, labels, cfg)
    coverage = coverage_polygon(cloud, cfg.coverage_cell_m, labels)
    blocked = shapely.union_all([o.polygon for o in obstacles]) if obstacles else None
    if blocked is not None and grow_m > 0:
        blocked = blocked.buffer(grow_m, quad_segs=4)
    navigable = overlay("difference", coverage, blocked) if blocked is not None else coverage
    if reach_from is not None and len(reach_from) >= 2 and not navigable.is_empty:
        path = shapely.LineString(reach_from).buffer(0.05)
        parts = [p for p in shapely.get_parts(as_multipolygon(navigable)) if p.intersects(path)]
        navigable = MultiPolygon(parts)
    if cfg.simplify_m > 0:
        navigable = navigable.simplify(cfg.simplify_m)
    nav = as_multipolygon(navigable)
    return MapLayers(obstacles, MultiPolygon([shapely.orient_polygons(p) for p in nav.geoms]),
                     MultiPolygon([shapely.orient_polygons(p) for p in coverage.geoms]),
                     unknown_area(coverage, cfg.simplify_m), labels.method)


def unknown_area(coverage: shapely.Geometry, simplify_m: float, min_area_m2: float = 0.5) -> MultiPolygon:
    """Ground inside the surveyed area's outline (the coverage's convex hull) that no beam reached:
    behind pillars, the middle of a loop, beyond the beams. Never navigable (navigable lies inside
    the coverage); exported so a map reader can tell 'not seen' from 'free'."""
    if coverage.is_empty:
        return MultiPolygon()
    gaps = as_multipolygon(overlay("difference", coverage.convex_hull, coverage))
    if simplify_m > 0:
        gaps = as_multipolygon(gaps.simplify(simplify_m))
    return MultiPolygon([shapely.orient_polygons(p) for p in gaps.geoms if p.area >= min_area_m2])
