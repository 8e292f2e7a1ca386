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
from scipy import ndimage

from ..geometry.raster import Grid
from ..model import PointCloud, TerrainClass, TerrainLabels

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


def label_grid(cloud: PointCloud, max_step_m: float, max_slope_deg: float, cell_m: float = CELL_M,
               windows_m: tuple[float, ...] = WINDOWS_M) -> TerrainLabels:
    """`cell_m`/`windows_m`: 0.2 m and up to 2.4 m for a car's laser; an airborne survey (roofs of
    20 m) wants about 1 m cells and windows up to the largest building."""
    n = len(cloud)
    if n == 0:
        return TerrainLabels(np.zeros(0, np.uint8), "grid", np.zeros(0, np.float32))
    xyz = cloud.xyz_m.astype(np.float64)
    finite = np.all(np.isfinite(xyz), axis=1)
    labels = np.full(n, TerrainClass.UNKNOWN, dtype=np.uint8)
    height = np.full(n, np.nan, dtype=np.float32)
    if not finite.any():
        return TerrainLabels(labels, "grid", height)
    p = xyz[finite]
    grid = Grid.covering(p[:, :2], cell_m)
    i, j = grid.index(p[:, :2])
    zmin = np.full((grid.ny, grid.nx), np.inf)
    np.minimum.at(zmin, (i, j), p[:, 2])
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
    h = p[:, 2] - ground[i, j]
    lab = np.full(len(p), TerrainClass.GROUND, dtype=np.uint8)
    lab[h > max_step_m] = TerrainClass.OBSTACLE
    lab[steep[i, j]] = TerrainClass.OBSTACLE
    lab[negative[i, j] & (h <= max_step_m)] = TerrainClass.NEGATIVE
    hneg = ground[i, j] - closing[i, j]
    height_out = np.where(lab == TerrainClass.NEGATIVE, hneg, h)
    labels[finite] = lab
    height[finite] = height_out
    return TerrainLabels(labels, "grid", height)
