"""A local ground model instead of one plane (method `grid`): a first version for the terrain issue.

A 2.5D grid holds the lowest return in each cell. The ground is the grey opening of that
surface (SMRF-style, progressive windows), which keeps planes and ramps intact and removes
anything narrower than the window. A point more than `max_step_m` above the ground is a
positive obstacle. A cell whose ground lies more than `max_step_m` below the closing of the
ground (a pit floor, a step down, a drop-off) is negative; the ground around the pits is then
found again with them filled to their rim, so that no window reaches into one. A cell whose
ground is steeper than `max_slope_deg` is an obstacle too. A return higher above the ground than
the vehicle is tall is overhead (a canopy, a roof over a walkway): the vehicle passes under it,
and only what is below that height stops it (a barrier arm at 1 m does).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..model import PointCloud, TerrainClass, TerrainLabels
from . import morphology

# numba freezes module-level ints at compile time: the classes as plain ints, one source of truth
_GROUND, _OBSTACLE, _NEGATIVE = int(TerrainClass.GROUND), int(TerrainClass.OBSTACLE), int(TerrainClass.NEGATIVE)
_OVERHEAD = int(TerrainClass.OVERHEAD)
CELL_M = 0.2
WINDOWS_M = (0.6, 1.2, 2.4)
SLOPE_ALLOWANCE = 0.15  # SMRF's default slope: how far non-planar ground may rise within a window
# Depressions narrower than this are negative throughout; wider ones (a sunken court) along a band
# of half this width at their edge, which is where a vehicle must stop anyway.
CLOSING_M = 2.6


@njit(cache=True, nogil=True)
def _bin_lowest(xyz, cell, margin):  # pragma: no cover - numba
    """The grid's extent, each point's cell (-1 when not finite) and the lowest return per cell.
    By hand because numpy needs more passes and the slow np.minimum.at. The cell pass is kept
    free of branches (a select, not an if) and apart from the minimum, so that it vectorises:
    fused, the two ran 3× slower. `(x + y + z) * 0 == 0` tests all three for being finite."""
    n = xyz.shape[0]
    x_lo = y_lo = np.float32(np.inf)
    x_hi = y_hi = np.float32(-np.inf)
    for k in range(n):
        x, y, z = xyz[k, 0], xyz[k, 1], xyz[k, 2]
        if (x + y + z) * 0 == 0:
            x_lo, x_hi = min(x_lo, x), max(x_hi, x)
            y_lo, y_hi = min(y_lo, y), max(y_hi, y)
    cells = np.full(n, -1, dtype=np.int32)
    if not np.isfinite(x_lo):
        return cells, np.full((0, 0), np.inf, dtype=np.float32)
    x0 = np.floor(x_lo / cell) * cell - margin * cell
    y0 = np.floor(y_lo / cell) * cell - margin * cell
    nx = int(np.floor((x_hi - x0) / cell)) + 1 + margin
    ny = int(np.floor((y_hi - y0) / cell)) + 1 + margin
    # in the cloud's own float32: float64 arithmetic here halved the speed
    fx0, fy0, inv, nx32 = np.float32(x0), np.float32(y0), np.float32(1.0 / cell), np.int32(nx)
    for k in range(n):
        x, y, z = xyz[k, 0], xyz[k, 1], xyz[k, 2]
        ok = (x + y + z) * 0 == 0
        cx = np.int32((x - fx0) * inv) if ok else np.int32(0)
        cy = np.int32((y - fy0) * inv) if ok else np.int32(0)
        cells[k] = cy * nx32 + cx if ok else np.int32(-1)
    zmin = np.full(ny * nx, np.float32(np.inf))  # the minimum of float32s is one of them: exact
    for k in range(n):
        c = cells[k]
        if c >= 0:
            zmin[c] = min(zmin[c], xyz[k, 2])
    return cells, zmin.reshape(ny, nx)


@njit(cache=True, nogil=True)
def _cell_classes(ground, closing, observed, max_step, tan_slope, cell):  # pragma: no cover - numba
    """Per cell: negative (the ground lies more than a step below its closing), else steep (the
    3×3-smoothed ground's gradient, as np.gradient of scipy's uniform_filter, over the slope
    limit), except within two cells (4-connected) of a drop, whose walls are the drop."""
    ny, nx = ground.shape
    code = np.zeros((ny, nx), np.uint8)  # 0 ground, 1 steep, 2 negative, 3 near a drop (ground)
    for y in range(ny):
        for x in range(nx):
            if observed[y, x] and closing[y, x] - ground[y, x] > max_step:
                code[y, x] = 2
    for y in range(ny):  # drops are few: mark their surroundings from them
        for x in range(nx):
            if code[y, x] != 2:
                continue
            for yy in range(max(y - 2, 0), min(y + 2, ny - 1) + 1):
                r = 2 - abs(yy - y)
                for xx in range(max(x - r, 0), min(x + r, nx - 1) + 1):
                    if code[yy, xx] == 0:
                        code[yy, xx] = 3
    rows = np.empty((ny, nx))  # the 3×3 mean, separably, with the border cell repeated
    for y in range(ny):
        for x in range(nx):
            rows[y, x] = ground[y, max(x - 1, 0)] + ground[y, x] + ground[y, min(x + 1, nx - 1)]
    smooth = np.empty((ny, nx))
    for y in range(ny):
        for x in range(nx):
            smooth[y, x] = (rows[max(y - 1, 0), x] + rows[y, x] + rows[min(y + 1, ny - 1), x]) / 9.0
    lim = (tan_slope * cell) ** 2
    for y in range(ny):
        y0, y1 = max(y - 1, 0), min(y + 1, ny - 1)
        for x in range(nx):
            if code[y, x] != 0 or not observed[y, x]:
                continue
            x0, x1 = max(x - 1, 0), min(x + 1, nx - 1)
            gx = (smooth[y, x1] - smooth[y, x0]) / (x1 - x0)  # central, one-sided at the border
            gy = (smooth[y1, x] - smooth[y0, x]) / (y1 - y0)
            if gx * gx + gy * gy > lim:
                code[y, x] = 1
    return code


@njit(cache=True, nogil=True)
def _classify(xyz, cells, ground, below, code, max_step, vehicle_height):  # pragma: no cover - numba
    n = xyz.shape[0]
    labels = np.zeros(n, dtype=np.uint8)           # UNKNOWN (0) where not finite
    height = np.full(n, np.float32(np.nan))
    for k in range(n):
        c = cells[k]
        if c < 0:
            continue
        h = xyz[k, 2] - ground[c]
        kind = code[c]
        if h > vehicle_height and h > max_step:
            labels[k] = _OVERHEAD
            height[k] = h
        elif h > max_step or kind == 1:
            labels[k] = _OBSTACLE
            height[k] = h
        elif kind == 2:
            labels[k] = _NEGATIVE
            height[k] = below[c]
        else:
            labels[k] = _GROUND
            height[k] = h
    return labels, height


def label_grid(cloud: PointCloud, max_step_m: float, max_slope_deg: float, cell_m: float = CELL_M,
               windows_m: tuple[float, ...] = WINDOWS_M, vehicle_height_m: float = np.inf) -> TerrainLabels:
    """`cell_m`/`windows_m`: 0.2 m and up to 2.4 m for a car's laser; an airborne survey (roofs of
    20 m) wants about 1 m cells and windows up to the largest building. `vehicle_height_m`: returns
    higher above the ground are overhead (inf: none is)."""
    if len(cloud) == 0:
        return TerrainLabels(np.zeros(0, np.uint8), "grid", np.zeros(0, np.float32))
    cells, zmin = _bin_lowest(cloud.xyz_m, float(cell_m), 1)
    if zmin.size == 0:
        return TerrainLabels(np.zeros(len(cloud), np.uint8), "grid", np.full(len(cloud), np.nan, np.float32))
    observed = np.isfinite(zmin)
    surface = morphology.fill_nearest(np.where(observed, zmin.astype(np.float64), 0.0), observed)
    ground = _ground(surface, max_step_m, windows_m, cell_m)
    k_close = int(round(CLOSING_M / cell_m)) | 1
    closing = morphology.closing(ground, k_close)
    # A pit does not hold up the ground around it. The windows' minimum reached into it, and a strip
    # of pavement between a pit and the edge of what was seen was drawn as an obstacle (its ground
    # pulled 0.3 m down: random-7). So the ground is found again with the pits filled to their rim,
    # and in them it is their floor. A pit's lowest returns lie a step below the rim too, not only
    # its ground (the pulled-down strip's do not). Unseen cells count too: they are filled from the
    # nearest return, which in a pit is the pit's.
    pit = (closing - ground > max_step_m) & (closing - surface > max_step_m)
    if pit.any():
        ground = np.where(pit, ground, _ground(np.where(pit, closing, surface), max_step_m, windows_m, cell_m))
        closing = morphology.closing(ground, k_close)
    code = _cell_classes(ground, closing, observed, float(max_step_m), float(np.tan(np.deg2rad(max_slope_deg))),
                         float(cell_m))
    labels, height = _classify(cloud.xyz_m, cells, ground.ravel(), (ground - closing).ravel(),
                               code.ravel(), float(max_step_m), float(vehicle_height_m))
    return TerrainLabels(labels, "grid", height)


def _ground(surface: np.ndarray, max_step_m: float, windows_m: tuple[float, ...], cell_m: float) -> np.ndarray:
    """The grey opening of the lowest returns over progressive windows: where an object was removed,
    the opening; elsewhere the lowest return, at most a step above the opening."""
    ground = surface.copy()
    nonground = np.zeros(surface.shape, np.bool_)
    for w in windows_m:
        k = max(3, int(round(w / cell_m)) | 1)
        opened = morphology.opening(ground, k)
        nonground |= (surface - opened) > (max_step_m + SLOPE_ALLOWANCE * w / 2)
        ground = opened
    return np.where(nonground, ground, np.minimum(surface, ground + max_step_m))


def consistent_in_time(cloud: PointCloud, labels: TerrainLabels, max_step_m: float, max_slope_deg: float,
                       slice_s: float, margin_s: float, vehicle_height_m: float = np.inf) -> TerrainLabels:
    """An obstacle or drop only where the time slice its return was seen in says so too.

    The trajectory is planar: the inclined laser's returns are placed with the car level, so where
    the grade changes (a ramp's foot and crest) the same ground seen before and after lands at two
    heights, and the whole cloud's ground calls the higher one an obstacle and the lower a drop
    across the whole path. Within a few seconds the car's pitch barely changes: each slice's own
    ground (with `margin_s` of context either side) is consistent, and a fold is ground there.
    Real obstacles are obstacles in their own slice too: on the true trajectory this changes
    nothing over 33 scenes."""
    t = cloud.stamp_ns
    if len(cloud) == 0 or slice_s <= 0 or t.max() - t.min() <= slice_s * 1e9:
        return labels
    suspect = np.isin(labels.labels, (TerrainClass.OBSTACLE, TerrainClass.NEGATIVE))
    out = labels.labels.copy()
    step, margin = int(slice_s * 1e9), int(margin_s * 1e9)
    order = np.argsort(t, kind="stable")
    ts = t[order]
    for a in range(int(ts[0]), int(ts[-1]) + 1, step):
        lo, hi = np.searchsorted(ts, [a - margin, a + step + margin])
        ctx = order[lo:hi]
        core = (t[ctx] >= a) & (t[ctx] < a + step) & suspect[ctx]
        if not core.any():
            continue
        part = PointCloud(cloud.xyz_m[ctx], t[ctx], cloud.scan_index[ctx], cloud.origin_m[ctx])
        own = label_grid(part, max_step_m, max_slope_deg, vehicle_height_m=vehicle_height_m).labels
        fold = core & (own == TerrainClass.GROUND)
        out[ctx[fold]] = TerrainClass.GROUND
    return TerrainLabels(out, labels.method, labels.height_above_ground_m)
