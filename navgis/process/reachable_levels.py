"""Ground the vehicle cannot drive onto from where it drove: a raised platform behind a kerb it
cannot climb, the floor of a sunken court below its stairs.

The grid terrain judges each point against the ground around it. A platform wider than its
largest window (or one whose far side was never seen) is ground at its own level, and so is a
court's floor away from its rim: both were drawn navigable, though the only way onto them is a
step higher than `max_step_m`. Here the ground is flooded from the cells the vehicle drove over,
from cell to 4-neighbour wherever the step between them is one it can climb. Cells without
ground returns (under a wall, behind a pillar, beyond the beams) take their nearest ground's
level, so they join two sides at one level and never ramp between two levels. Ground left dry
is relabelled: above the level it borders an obstacle, below it a drop.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..model import PointCloud, TerrainClass, TerrainLabels, Trajectory
from . import morphology

CELL_M = 0.2
SPREAD_M = 0.06
MIN_AREA_M2 = 1.0
ONE_SIDE = 0.8     # share of a dry stretch's returns more than a step above (or below) the ground it borders
SLICE_S = 4.0   # as terrain.time_slice_s: seconds in which the car's pitch barely changes


@njit(cache=True, nogil=True)
def _flood(level, seeds, max_step):  # pragma: no cover - numba
    """Cells reached from `seeds` (flat indices) through 4-neighbour steps of at most `max_step`.
    By hand: scipy's connected components need the edges built first, 4× the memory of the grid."""
    ny, nx = level.shape
    flat = level.ravel()
    reached = np.zeros(ny * nx, np.bool_)
    stack = np.empty(ny * nx, np.int64)
    top = 0
    for s in seeds:
        if not reached[s]:
            reached[s] = True
            stack[top] = s
            top += 1
    while top > 0:
        top -= 1
        c = stack[top]
        y, x = c // nx, c % nx
        for d in range(4):
            if d == 0:
                if x + 1 >= nx:
                    continue
                n = c + 1
            elif d == 1:
                if x == 0:
                    continue
                n = c - 1
            elif d == 2:
                if y + 1 >= ny:
                    continue
                n = c + nx
            else:
                if y == 0:
                    continue
                n = c - nx
            if not reached[n] and abs(flat[n] - flat[c]) <= max_step:
                reached[n] = True
                stack[top] = n
                top += 1
    return reached.reshape(ny, nx)


@njit(cache=True, nogil=True)
def _components(mask):  # pragma: no cover - numba
    """Each cell of `mask` numbered by its 8-connected component (1..n; 0 elsewhere), and n.
    By hand, for the same reason as _flood."""
    ny, nx = mask.shape
    label = np.zeros((ny, nx), np.int64)
    stack = np.empty((ny * nx, 2), np.int64)
    n = 0
    for y0 in range(ny):
        for x0 in range(nx):
            if not mask[y0, x0] or label[y0, x0]:
                continue
            n += 1
            label[y0, x0] = n
            stack[0, 0], stack[0, 1] = y0, x0
            top = 1
            while top > 0:
                top -= 1
                y, x = stack[top, 0], stack[top, 1]
                for yy in range(max(y - 1, 0), min(y + 2, ny)):
                    for xx in range(max(x - 1, 0), min(x + 2, nx)):
                        if mask[yy, xx] and not label[yy, xx]:
                            label[yy, xx] = n
                            stack[top, 0], stack[top, 1] = yy, xx
                            top += 1
    return label, n


@njit(cache=True, nogil=True)
def _bin(xyz, evidence, path, cell):  # pragma: no cover - numba
    """The grid over the returns `xyz` (float32) and `path`: its corner and size, each return's cell,
    and the lowest and highest of the `evidence` returns per cell. In one pass by hand: numpy's
    column reductions and ufunc.at took 20 ms of the plaza's 30."""
    lox, loy = path[0, 0], path[0, 1]
    hix, hiy = lox, loy
    for k in range(path.shape[0]):
        lox, hix = min(lox, path[k, 0]), max(hix, path[k, 0])
        loy, hiy = min(loy, path[k, 1]), max(hiy, path[k, 1])
    for k in range(xyz.shape[0]):
        lox, hix = min(lox, np.float64(xyz[k, 0])), max(hix, np.float64(xyz[k, 0]))
        loy, hiy = min(loy, np.float64(xyz[k, 1])), max(hiy, np.float64(xyz[k, 1]))
    lox, loy = np.floor(lox / cell) * cell, np.floor(loy / cell) * cell
    nx, ny = int((hix - lox) / cell) + 1, int((hiy - loy) / cell) + 1
    cells = np.empty(xyz.shape[0], np.int64)
    zmin, zmax = np.full(ny * nx, np.inf), np.full(ny * nx, -np.inf)
    for k in range(xyz.shape[0]):
        i = min(int((np.float64(xyz[k, 0]) - lox) / cell), nx - 1)
        j = min(int((np.float64(xyz[k, 1]) - loy) / cell), ny - 1)
        c = j * nx + i
        cells[k] = c
        if evidence[k]:
            z = np.float64(xyz[k, 2])
            zmin[c], zmax[c] = min(zmin[c], z), max(zmax[c], z)
    return lox, loy, nx, ny, cells, zmin, zmax


def _beside(obstacle_xy: np.ndarray, lo: np.ndarray, cell_m: float, shape: tuple[int, int]) -> np.ndarray:
    """Cells with an obstacle return, and their 8 neighbours: a kerb's face is seen as ground
    where it is lower than a step, and those returns would ladder the flood up a kerb it cannot
    climb. Their level is taken from the ground beyond instead."""
    ij = np.floor((obstacle_xy - lo) / cell_m).astype(np.int64)
    ny, nx = shape
    ij = ij[(ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)]
    hit = np.zeros((ny + 2, nx + 2), bool)
    hit[ij[:, 1] + 1, ij[:, 0] + 1] = True
    out = np.zeros(shape, bool)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            out |= hit[dy:dy + ny, dx:dx + nx]
    return out


def _dry(xyz: np.ndarray, obstacle_xy: np.ndarray, path: np.ndarray, max_step_m: float, cell_m: float,
         evidence: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Of ground returns `xyz` (float32, finite), those on a level not reached from `path`, their rise
    above the nearest reached level, and those in a cell that held a level (`evidence`: only
    these returns may make one)."""
    # the lowest ground return per cell: a step's cell holds both levels and takes the lower one,
    # so a mean would ramp across the step in two climbable halves
    ev = np.ones(len(xyz), np.bool_) if evidence is None else evidence
    lox, loy, nx, ny, cell, zmin, zmax = _bin(xyz, ev, path, float(cell_m))
    lo = np.array([lox, loy])
    pij = np.floor((path - lo) / cell_m).astype(np.int64)
    # a cell whose ground returns span more than SPREAD_M in height holds a kerb's face, not a
    # level: its face returns lower than a step are ground, and would ladder the flood up
    observed = (np.isfinite(zmin) & (zmax - zmin <= SPREAD_M)).reshape(ny, nx)
    observed &= ~_beside(obstacle_xy, lo, cell_m, (ny, nx))
    level = morphology.fill_nearest(np.where(observed, zmin.reshape(ny, nx), 0.0), observed)
    reached = _flood(level, np.unique(pij[:, 1] * nx + pij[:, 0]), float(max_step_m))
    held = np.zeros(ny * nx, bool)
    held[cell] = True
    comp, n = _components(held.reshape(ny, nx) & ~reached)
    if n == 0:
        return np.zeros(len(xyz), bool), np.zeros(0), observed.ravel()[cell]
    near = morphology.fill_nearest(np.where(reached, level, 0.0), reached).ravel()
    mine = comp.ravel()[cell]
    rise = xyz[:, 2].astype(np.float64) - near[cell]
    # A level the car cannot get onto lies a step above or below the ground it borders almost
    # everywhere: a platform, a court's floor. A bank drivable but steeper than a cell's spread
    # (its cells look like faces, the flood went round them) rises through the reached level.
    # Only a dry stretch the size of a car or more: the grid's windows already judged anything
    # smaller, and a few dry cells are noise or ground fenced in by obstacles.
    pts = np.bincount(mine, minlength=n + 1).astype(np.float64)
    up = np.bincount(mine, weights=rise > max_step_m, minlength=n + 1)
    down = np.bincount(mine, weights=rise < -max_step_m, minlength=n + 1)
    size = np.bincount(comp.ravel(), minlength=n + 1)
    level_like = (np.maximum(up, down) >= ONE_SIDE * np.maximum(pts, 1.0)) & (size >= MIN_AREA_M2 / cell_m ** 2)
    level_like[0] = False
    dry = level_like[mine]
    return dry, rise[dry], observed.ravel()[cell]


def _dry_in_own_slice(cloud: PointCloud, ground: np.ndarray, obstacle: np.ndarray, dry: np.ndarray,
                      levels: np.ndarray, path: Trajectory, max_step_m: float, cell_m: float,
                      slice_s: float) -> np.ndarray:
    """Which of the `dry` ground returns are dry against the ground and the path of the seconds
    they were seen in too (half a slice either side). A trajectory that is off by a few centimetres
    of height or a fraction of a degree in places lays the same ground at two levels (the planar
    pose, a ramp's crest): against the whole survey a patch seen in two seconds is then a platform;
    against its own seconds it is the ground the car stood on. A slice's few returns per cell
    cannot tell a kerb's face from a level: only cells the whole survey held a level in (`levels`)
    make one."""
    t, keep = cloud.stamp_ns, np.zeros(len(dry), bool)
    step = int(slice_s * 1e9)
    ts, pt = t[ground], path.stamp_ns
    for a in range(int(ts[dry].min()), int(ts[dry].max()) + 1, step):
        core = dry & (ts >= a) & (ts < a + step)
        if not core.any():
            continue
        lo, hi = a - step // 2, a + step + step // 2
        near_path = (pt >= lo) & (pt < hi)
        if near_path.sum() < 1:
            keep |= core    # no pose then: nothing to judge it by but the whole survey
            continue
        ctx = (ts >= lo) & (ts < hi)
        obs = obstacle[(t[obstacle] >= lo) & (t[obstacle] < hi)]
        if not (ctx & levels).any():
            keep |= core
            continue
        own, _, _ = _dry(cloud.xyz_m[ground[ctx]], cloud.xyz_m[obs, :2].astype(np.float64),
                         path.xyz_m[near_path, :2], max_step_m, cell_m, levels[ctx])
        mine = np.zeros(len(dry), bool)
        mine[np.flatnonzero(ctx)[own]] = True
        keep |= core & mine
    return keep


def unreachable_levels(cloud: PointCloud, labels: TerrainLabels, path: Trajectory, max_step_m: float,
                       *, cell_m: float = CELL_M, slice_s: float = SLICE_S) -> TerrainLabels:
    """Ground returns on levels the vehicle cannot reach from where `path` drove become obstacles
    (higher) or drops (lower), their height taken against the nearest reached level. Only where
    the `slice_s` seconds they were seen in say so too (0: the whole survey alone decides)."""
    ground = np.flatnonzero(labels.labels == TerrainClass.GROUND)
    xyz = cloud.xyz_m[ground]
    finite = np.isfinite(xyz[:, 0]) & np.isfinite(xyz[:, 1]) & np.isfinite(xyz[:, 2])  # column by column: 5× faster
    if not finite.all():
        ground, xyz = ground[finite], xyz[finite]
    ok = np.isfinite(path.xyz_m[:, 0]) & np.isfinite(path.xyz_m[:, 1])
    path = Trajectory(path.stamp_ns[ok], path.xyz_m[ok], path.rpy_rad[ok], path.quality[ok], path.source)
    if len(ground) == 0 or len(path) == 0:
        return labels
    obstacle = np.flatnonzero(labels.labels == TerrainClass.OBSTACLE)
    obstacle = obstacle[np.isfinite(cloud.xyz_m[obstacle, 0]) & np.isfinite(cloud.xyz_m[obstacle, 1])]
    dry, rise, levels = _dry(xyz, cloud.xyz_m[obstacle, :2].astype(np.float64), path.xyz_m[:, :2], max_step_m, cell_m)
    if dry.any() and slice_s > 0:
        confirmed = _dry_in_own_slice(cloud, ground, obstacle, dry, levels, path, max_step_m, cell_m, slice_s)
        rise = rise[confirmed[dry]]
        dry = confirmed
    if not dry.any():
        return labels
    out = labels.labels.copy()
    out[ground[dry]] = np.where(rise > 0, TerrainClass.OBSTACLE, TerrainClass.NEGATIVE)
    height = labels.height_above_ground_m
    height = np.zeros(len(out), np.float32) if height is None else height.copy()
    height[ground[dry]] = rise
    return TerrainLabels(out, labels.method, height)
