"""Pits seen only by their far wall: a hole is a shadow with the top of a wall behind it.

The inclined laser's side beams fall slowly (a few degrees per metre at the ends of its line). Over
a pit a metre across they pass the near rim, fall 5-15 cm and end on the far wall: every return
from the pit then lies within a step of the rim's level and is labelled ground, the pit's near part
is a shadow with no return, and its far part, where those returns landed, is drawn navigable
(random patches: 0.14-0.39 m² of a 0.4-1.4 m² pit, the worst scenes' obstacle area in navigable).

Such a return tells four things: it lies below the ground's level around it (the closing, which
fills a pit); its beam ran under that level on its way down with nothing there to stop it (cells
with no return at that level: a shadow); it came down to that level where ground was seen (the
near rim); and beyond it the ground is back at that level (the far rim). A step down has no far
rim, a wall's shadow on a bank behind it no near rim, and a ramp's foot or rough ground casts no
shadow. Where all four hold, the shadow is ground that is not there: NEGATIVE points, of a depth
of at least what the beam fell.
"""

from __future__ import annotations

import numpy as np

from ..columns import column_max, column_min
from ..model import PointCloud, TerrainClass, TerrainLabels
from . import morphology
from .terrain_grid import CLOSING_M

CELL_M = 0.2
MARGIN_M = 0.05          # below the rim by more than the URG's noise and a ground's roughness
BEYOND_M = 0.3           # where the far rim is looked for, past the return along its beam
MIN_SHADOW_M = 0.2       # a shadow shorter than a cell is a beam's chance miss, not a hole
MAX_BACK_M = 2.0         # as missing_ground.BENEATH_MAX_M: a grazing beam's few cm are metres
STEP_M = 0.1
MIN_GROUND_POINTS = 3


def _grid(xy: np.ndarray, lo: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    ij = np.floor((xy - lo) / CELL_M).astype(np.int64)
    ok = (ij[:, 0] >= 0) & (ij[:, 1] >= 0) & (ij[:, 0] < shape[1]) & (ij[:, 1] < shape[0])
    return np.where(ok, ij[:, 1] * shape[1] + ij[:, 0], -1)


def far_walls(cloud: PointCloud, labels: TerrainLabels) -> tuple[np.ndarray, ...]:
    """(xyz, stamp_ns, scan index, sensor origin, depth) of NEGATIVE points in the shadows in front of
    pits' far walls, every STEP_M along each beam that ended on one."""
    xyz = cloud.xyz_m   # float32: the few candidates are taken to float64 below, not the whole cloud
    finite = np.isfinite(xyz[:, 0]) & np.isfinite(xyz[:, 1]) & np.isfinite(xyz[:, 2])   # column by column: 5x faster
    ground = np.flatnonzero((labels.labels == TerrainClass.GROUND) & finite)
    empty = (np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros((0, 3)), np.zeros(0))
    if len(ground) == 0:
        return empty
    pts = xyz[finite]
    lo = column_min(pts[:, :2]).astype(np.float64) - 2 * CELL_M
    hi = column_max(pts[:, :2]).astype(np.float64) + 2 * CELL_M
    nx, ny = (np.floor((hi - lo) / CELL_M).astype(int) + 1)
    top = np.full(ny * nx, -np.inf)
    np.maximum.at(top, _grid(pts[:, :2], lo, (ny, nx)), pts[:, 2].astype(np.float64))   # same dtype: ufunc.at's fast path
    zmin = np.full(ny * nx, np.inf)
    gc = _grid(xyz[ground, :2], lo, (ny, nx))
    np.minimum.at(zmin, gc, xyz[ground, 2].astype(np.float64))
    # ground is a cell with a few returns: a lone mixed pixel in a wall's shadow is no rim
    zmin[np.bincount(gc, minlength=ny * nx) < MIN_GROUND_POINTS] = np.inf
    observed = np.isfinite(zmin).reshape(ny, nx)
    filled = morphology.fill_nearest(np.where(observed, zmin.reshape(ny, nx), 0.0), observed)
    rim = morphology.closing(filled, int(round(CLOSING_M / CELL_M)) | 1).ravel()
    # a cell the beam fell over is a shadow unless something there came back at the ground's level: a
    # pit's mixed pixels and wall tops, all below its rim, do not make it ground
    seen = top >= rim - MARGIN_M
    low = np.flatnonzero(rim[gc] - xyz[ground, 2] > MARGIN_M)   # the few returns below the rim: from here on
    ground, gc = ground[low], gc[low]
    below = rim[gc] - xyz[ground, 2]
    origin = cloud.origin_m[ground].astype(np.float64)
    run = np.hypot(*(xyz[ground, :2].astype(np.float64) - origin[:, :2]).T)
    fall = origin[:, 2] - xyz[ground, 2]
    cand = (run > 1e-3) & (fall > 1e-3) & np.all(np.isfinite(origin), axis=1)
    idx = np.flatnonzero(cand)
    if len(idx) == 0:
        return empty
    k = ground[idx]
    u = (xyz[k, :2] - origin[idx, :2]) / run[idx, None]
    tan_a = fall[idx] / run[idx]
    # the far rim: past the return along its beam, ground back up to the rim's level
    far = _grid(xyz[k, :2] + u * BEYOND_M, lo, (ny, nx))
    rises = (far >= 0) & (zmin[np.maximum(far, 0)] >= rim[gc[idx]] - MARGIN_M)
    back = np.minimum(below[idx] / tan_a, MAX_BACK_M)   # metres of beam under the rim's level, back to the near rim
    # and the near rim: where the beam came down to the rim's level, ground seen at it. A wall's or a
    # bench's shadow on a bank behind it has a low return and ground higher beyond, but the beam
    # came over the top, far above the ground where its shadow begins.
    rim_seen = np.zeros(len(idx), bool)
    for d in (1, 2, 3):   # the beam's spot is a few cm wide: the rim within a few steps of where it crossed
        near = np.maximum(_grid(xyz[k, :2] - u * (back + d * STEP_M)[:, None], lo, (ny, nx)), 0)
        rim_seen |= np.abs(zmin[near] - rim[gc[idx]]) <= MARGIN_M
    rises &= rim_seen
    n = np.where(rises, np.floor(back / STEP_M).astype(np.int64), 0)
    src = np.repeat(np.arange(len(idx)), n)
    step = np.arange(len(src)) - np.repeat(np.cumsum(n) - n, n)
    s = (step + 0.5) * STEP_M
    at = xyz[k[src], :2] - u[src] * s[:, None]
    cell = _grid(at, lo, (ny, nx))
    shadow = (cell >= 0) & ~seen[np.maximum(cell, 0)]
    # only beams whose shadow is long enough: a hole, not a missed beam
    long = np.bincount(src[shadow], minlength=len(idx)) * STEP_M >= MIN_SHADOW_M
    keep = shadow & long[src]
    src, s, at = src[keep], s[keep], at[keep]
    if len(src) == 0:
        return empty
    i = k[src]
    z = rim[gc[idx[src]]]
    depth = below[idx[src]] - s * tan_a[src]    # how far under the rim the beam was there: the hole is deeper
    return (np.column_stack([at, z]), cloud.stamp_ns[i], cloud.scan_index[i], cloud.origin_m[i].astype(np.float64),
            np.maximum(depth, 0.0))
