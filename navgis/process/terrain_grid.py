"""A local ground model instead of one plane (method `grid`): a first version for the terrain issue.

A 2.5D grid holds the lowest return in each cell. The ground is the grey opening of that
surface (SMRF-style, progressive windows), which keeps planes and ramps intact and removes
anything narrower than the window. A point more than `max_step_m` above the ground is a
positive obstacle. A cell whose ground lies more than `max_step_m` below the closing of the
ground (a pit floor, a step down, a drop-off) is negative. A cell whose ground is steeper than
`max_slope_deg` is an obstacle too.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy import ndimage

from ..model import PointCloud, TerrainClass, TerrainLabels

# numba freezes module-level ints at compile time: the classes as plain ints, one source of truth
_GROUND, _OBSTACLE, _NEGATIVE = int(TerrainClass.GROUND), int(TerrainClass.OBSTACLE), int(TerrainClass.NEGATIVE)
CELL_M = 0.2
WINDOWS_M = (0.6, 1.2, 2.4)
SLOPE_ALLOWANCE = 0.15  # SMRF's default slope: how far non-planar ground may rise within a window
# Depressions narrower than this are negative throughout; wider ones (a sunken court) along a band
# of half this width at their edge, which is where a vehicle must stop anyway.
CLOSING_M = 2.6


def _fill_unobserved(z: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """Unobserved cells take their nearest observed cell's value, so the morphology sees no holes."""
    if observed.all():
        return z
    idx = ndimage.distance_transform_edt(~observed, return_distances=False, return_indices=True)
    return z[tuple(idx)]


@njit(cache=True, nogil=True)
def _bin_lowest(xyz, cell, margin):  # pragma: no cover - numba
    """Two passes over the points: the grid's extent, then each point's cell (-1 when not finite)
    and the lowest return per cell. By hand (numba) because numpy needs more passes and the slow
    np.minimum.at; `(x + y + z) * 0 == 0` is the branch-light test for all three being finite."""
    n = xyz.shape[0]
    x_lo = y_lo = np.float32(np.inf)
    x_hi = y_hi = np.float32(-np.inf)
    for k in range(n):
        x, y, z = xyz[k, 0], xyz[k, 1], xyz[k, 2]
        if (x + y + z) * 0 == 0:
            if x < x_lo:
                x_lo = x
            if x > x_hi:
                x_hi = x
            if y < y_lo:
                y_lo = y
            if y > y_hi:
                y_hi = y
    cells = np.full(n, -1, dtype=np.int64)
    if not np.isfinite(x_lo):
        return cells, np.full((0, 0), np.inf)
    x0 = np.floor(x_lo / cell) * cell - margin * cell
    y0 = np.floor(y_lo / cell) * cell - margin * cell
    nx = int(np.floor((x_hi - x0) / cell)) + 1 + margin
    ny = int(np.floor((y_hi - y0) / cell)) + 1 + margin
    zmin = np.full(ny * nx, np.inf)
    inv = 1.0 / cell
    for k in range(n):
        x, y, z = xyz[k, 0], xyz[k, 1], xyz[k, 2]
        if (x + y + z) * 0 == 0:
            c = int((y - y0) * inv) * nx + int((x - x0) * inv)
            cells[k] = c
            if z < zmin[c]:
                zmin[c] = z
    return cells, zmin.reshape(ny, nx)


@njit(cache=True, nogil=True)
def _classify(xyz, cells, ground, closing, steep, negative, max_step):  # pragma: no cover - numba
    n = xyz.shape[0]
    labels = np.zeros(n, dtype=np.uint8)           # UNKNOWN (0) where not finite
    height = np.full(n, np.nan, dtype=np.float32)
    for k in range(n):
        c = cells[k]
        if c < 0:
            continue
        h = xyz[k, 2] - ground[c]
        lab = _GROUND
        if h > max_step or steep[c]:
            lab = _OBSTACLE
        elif negative[c]:
            lab = _NEGATIVE
        labels[k] = lab
        height[k] = ground[c] - closing[c] if lab == _NEGATIVE else h
    return labels, height


def label_grid(cloud: PointCloud, max_step_m: float, max_slope_deg: float, cell_m: float = CELL_M,
               windows_m: tuple[float, ...] = WINDOWS_M) -> TerrainLabels:
    """`cell_m`/`windows_m`: 0.2 m and up to 2.4 m for a car's laser; an airborne survey (roofs of
    20 m) wants about 1 m cells and windows up to the largest building."""
    if len(cloud) == 0:
        return TerrainLabels(np.zeros(0, np.uint8), "grid", np.zeros(0, np.float32))
    cells, zmin = _bin_lowest(cloud.xyz_m, float(cell_m), 1)
    if zmin.size == 0:
        return TerrainLabels(np.zeros(len(cloud), np.uint8), "grid", np.full(len(cloud), np.nan, np.float32))
    observed = np.isfinite(zmin)
    surface = _fill_unobserved(np.where(observed, zmin, 0.0), observed)
    ground = surface.copy()
    nonground = np.zeros_like(observed)
    for w in windows_m:
        k = max(3, int(round(w / cell_m)) | 1)
        opened = ndimage.grey_opening(ground, size=(k, k))
        nonground |= (surface - opened) > (max_step_m + SLOPE_ALLOWANCE * w / 2)
        ground = opened
    # Where an object was removed, the ground is the opening; elsewhere it is the lowest return.
    ground = np.where(nonground, ground, np.minimum(surface, ground + max_step_m))
    closing = ndimage.grey_closing(ground, size=(int(round(CLOSING_M / cell_m)) | 1,) * 2)
    negative = observed & ((closing - ground) > max_step_m)
    gy, gx = np.gradient(ndimage.uniform_filter(ground, 3), cell_m)
    near_drop = ndimage.binary_dilation(negative, iterations=2)  # a drop's walls are the drop, not a slope
    steep = observed & ~near_drop & (np.hypot(gx, gy) > np.tan(np.deg2rad(max_slope_deg)))
    labels, height = _classify(cloud.xyz_m, cells, ground.ravel(), closing.ravel(), steep.ravel(), negative.ravel(),
                               float(max_step_m))
    return TerrainLabels(labels, "grid", height)
