"""People and other things that moved: removed by reasoning along the beams.

A pole stops every beam aimed at it; a person standing somewhere for a moment lets the beams
through before and after. The horizontal laser sweeps the whole site at knee height 40 times a
second, so for each cell where the inclined laser found an obstacle it says how often the cell's
obstacle band (from the step height to the obstacle's top) was crossed by a beam that went on
(seen free), and how often a beam ended there (seen occupied). A cell seen free more than twice
as often as occupied held something that moved; its points become TRANSIENT and leave no phantom
obstacle. Only obstacle points are relabelled, so no real ground is eaten.

Glass is seen through more often than it stops a beam too, but not in the same way: a person
stops every beam for a moment and none after, glass a tenth of them all survey long. So a cell
that looks moved is tested once more with every horizontal scan: when its hits are scattered
among its passes as chance would scatter them (the runs test), it holds something fixed.

The test runs backwards, like a z-buffer. Each obstacle cell is projected into each scan's polar
frame, and the beam aimed at it says whether it ended short of, in, or beyond the cell. That
costs scans × obstacle cells, not beams × cells walked, and a no-return beam (+inf) is free
space with no special case. Written by hand (numba): open3d and OctoMap ray-cast into full 3D
voxel maps, which is far more work than this question needs.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..columns import column_min
from ..model import LaserMount, LaserScans, PointCloud, TerrainClass, TerrainLabels, Trajectory
from ..model.rotation import rpy_matrices

CELL_M = 0.2        # a person's footprint: enough beams per cell to tell
FINE_CELL_M = 0.05  # fine enough that a beam passing a 10 cm post is not aimed at the post's cells
TOP_MARGIN_M = 0.05   # a beam grazing an obstacle's top is no evidence that it moved
FREE_RANGE_M = 15.0   # a beam that returned nothing saw free space this far, or to the laser's range
# A cell seen free more often than occupied still holds something fixed when its hits are spread
# among its passes as chance spreads them (glass returns a tenth of the beams, all survey long).
# Over random patches, glass cells' runs z is -2..+1 and people's -16..-34 (horizontal laser at 40 Hz).
SPREAD_MIN_HITS = 12
SPREAD_MIN_Z = -3.0


@njit(cache=True, nogil=True)
def _visibility(cell_xy, band_lo, band_hi, half, origins, rots, ranges, angle_min, inc, cos_a, sin_a, free_m, passes,
                hits, last, changes):  # pragma: no cover
    """origins (S, K, 3), rots (S, K, 3, 3): K poses along each sweep, so each beam is placed with
    the pose of its own time (the URG sweeps for 67 ms while the car moves and turns). A beam
    that returned nothing saw free space out to `free_m` (no farther than the laser's range).
    Scans come in time order, so `changes` counts how often a cell's verdict flipped between
    free and occupied (`last`: its previous one, -1 before the first)."""
    n_scans, n_beams = ranges.shape
    n_sub = origins.shape[1]
    for s in range(n_scans):
        mx, my = origins[s, n_sub // 2, 0], origins[s, n_sub // 2, 1]
        for c in range(cell_xy.shape[0]):
            ddx, ddy = cell_xy[c, 0] - mx, cell_xy[c, 1] - my
            if ddx * ddx + ddy * ddy > (free_m + 1.0) ** 2:  # out of reach this scan: skip the trigonometry
                continue
            k = n_sub // 2
            b = -1
            for _ in range(2):  # aim with the mid-sweep pose, then again with the aimed beam's own pose
                dx, dy = cell_xy[c, 0] - origins[s, k, 0], cell_xy[c, 1] - origins[s, k, 1]
                theta = np.arctan2(rots[s, k, 0, 1] * dx + rots[s, k, 1, 1] * dy, rots[s, k, 0, 0] * dx + rots[s, k, 1, 0] * dy)
                b = int(np.floor((theta - angle_min) / inc + 0.5))
                if b < 0 or b >= n_beams:
                    break
                k = min(n_sub - 1, b * n_sub // n_beams)
            if b < 0 or b >= n_beams:
                continue
            ox, oy, oz = origins[s, k, 0], origins[s, k, 1], origins[s, k, 2]
            dx, dy = cell_xy[c, 0] - ox, cell_xy[c, 1] - oy
            rho = np.sqrt(dx * dx + dy * dy)
            if rho < 3 * half or rho > free_m:
                continue
            r = ranges[s, b]
            if np.isnan(r) or r < 0:
                continue
            ca, sa = cos_a[b], sin_a[b]
            wx = rots[s, k, 0, 0] * ca + rots[s, k, 0, 1] * sa
            wy = rots[s, k, 1, 0] * ca + rots[s, k, 1, 1] * sa
            wz = rots[s, k, 2, 0] * ca + rots[s, k, 2, 1] * sa
            wxy = np.sqrt(wx * wx + wy * wy)
            if wxy < 1e-6:
                continue
            z = oz + rho * wz / wxy
            if z <= band_lo[c] or z >= band_hi[c] + TOP_MARGIN_M:
                continue
            reach = np.inf if np.isinf(r) else r * wxy
            seen = -1
            if reach > rho + 1.5 * half:
                if z < band_hi[c]:
                    passes[c] += 1
                    seen = 0
            elif reach >= rho - 1.5 * half:
                hits[c] += 1
                seen = 1
            if seen >= 0:
                if last[c] >= 0 and last[c] != seen:
                    changes[c] += 1
                last[c] = seen


def _cells(p: np.ndarray, ground: np.ndarray, max_step_m: float, cell_m: float):
    ij = np.floor(p[:, :2] / cell_m).astype(np.int64)
    lo = column_min(ij)
    width = int(ij[:, 1].max() - lo[1]) + 1
    keys, inverse = np.unique((ij[:, 0] - lo[0]) * width + (ij[:, 1] - lo[1]), return_inverse=True)
    cells = np.column_stack([keys // width + lo[0], keys % width + lo[1]])
    top = np.full(len(cells), -np.inf)
    np.maximum.at(top, inverse, p[:, 2])
    base = np.full(len(cells), np.inf)
    np.minimum.at(base, inverse, ground)
    return (cells + 0.5) * cell_m, base + max_step_m, top - TOP_MARGIN_M, inverse


def scan_frames(scans: LaserScans, mount: LaserMount, trajectory: Trajectory, stride: int = 1, sub: int = 8):
    """Sensor origins (S, sub, 3) and rotations (S, sub, 3, 3) at `sub` instants along the sweep of
    every `stride`-th scan inside the trajectory, and those scans' ranges."""
    idx = np.arange(0, len(scans), max(1, stride))
    sweep_ns = scans.spec.sweep_duration_s * 1e9
    offsets = ((np.arange(sub) + 0.5) / sub * sweep_ns).astype(np.int64)
    keep = (scans.stamp_ns[idx] >= trajectory.stamp_ns[0]) & (scans.stamp_ns[idx] + int(sweep_ns) <= trajectory.stamp_ns[-1])
    idx = idx[keep]
    t = (scans.stamp_ns[idx, None] + offsets[None, :]).ravel()
    pos, rpy = trajectory.interpolate(t)
    rot = rpy_matrices(rpy[:, 0], rpy[:, 1], rpy[:, 2])
    origins = (pos + rot @ mount.mount[:3, 3]).reshape(len(idx), sub, 3)
    rots = (rot @ mount.mount[:3, :3]).reshape(len(idx), sub, 3, 3)
    return np.ascontiguousarray(origins), np.ascontiguousarray(rots), np.ascontiguousarray(scans.ranges_m[idx])


def _evidence(p, ground, max_step_m, cell_m, sources):
    """Per cell: beams that saw it free, beams that ended in it, how far its verdicts are from
    clustered in time (the runs test's z, below), and each point's cell."""
    xy, lo, hi, inverse = _cells(p, ground, max_step_m, cell_m)
    passes = np.zeros(len(xy), dtype=np.int64)
    hits = np.zeros(len(xy), dtype=np.int64)
    runs = _Runs(len(xy))
    for (origins, rots, ranges), spec in sources:
        if len(origins):
            a = spec.angles_rad
            own = np.zeros((3, len(xy)), dtype=np.int64)  # passes, hits, changes of this laser alone
            _visibility(xy, lo, hi, cell_m / 2, origins, rots, ranges, spec.angle_min_rad, spec.angle_increment_rad,
                        np.cos(a), np.sin(a), min(FREE_RANGE_M, spec.range_max_m), own[0], own[1],
                        np.full(len(xy), -1, dtype=np.int8), own[2])
            passes += own[0]
            hits += own[1]
            runs.add(*own)
    return passes, hits, runs.z(), inverse


class _Runs:
    """The Wald-Wolfowitz runs test over each cell's free/occupied verdicts, one sequence per laser.
    A person fills a cell for a moment: its hits come in a few runs, far fewer changes than chance
    (z far below 0). A surface that returns only a share of the beams aimed at it, every time
    (glass, a mesh), scatters its hits among its passes as chance does (z near 0)."""

    def __init__(self, n: int) -> None:
        self.changes, self.mean, self.var = np.zeros(n), np.zeros(n), np.zeros(n)

    def add(self, passes: np.ndarray, hits: np.ndarray, changes: np.ndarray) -> None:
        n = (passes + hits).astype(np.float64)
        both = 2.0 * passes * hits
        with np.errstate(divide="ignore", invalid="ignore"):
            self.mean += np.where(n > 0, both / n, 0.0)
            self.var += np.where(n > 1, both * (both - n) / (n * n * (n - 1)), 0.0)
        self.changes += changes

    def z(self) -> np.ndarray:
        return (self.changes - self.mean) / np.sqrt(np.maximum(self.var, 1e-9))


Laser = tuple[LaserScans | None, LaserMount | None, int]  # scans, mount, stride


def remove_transients(cloud: PointCloud, labels: TerrainLabels, lasers: list[Laser], trajectory: Trajectory,
                      max_step_m: float, ratio: float = 2.0, min_passes: int = 3) -> TerrainLabels:
    """Relabel positive-obstacle points in cells the lasers' beams saw free.

    The horizontal laser crosses obstacle bands at knee height; the inclined one, whose line moves
    on past what it just hit, crosses low ones (a person's legs were often all it saw of them).
    Evidence is gathered at two scales. At 20 cm a person's footprint collects enough beams to
    tell; but the beam aimed at a 20 cm cell can miss the 10 cm post inside it, so a point whose
    5 cm cell keeps stopping beams stays, whatever the coarse scale says, and so does a cell whose
    hits are spread through time as chance spreads them (glass, a mesh; see `_Runs`).
    """
    lab = labels.labels
    # Overhead returns (above the vehicle) are weighed with the obstacles, as the top of a cell's
    # band, but only obstacle points are relabelled: a person's head counts towards seeing them
    # walk away (without it the open scene kept 0.33 m2 more of people), a canopy stays overhead.
    obstacle = np.flatnonzero((lab == TerrainClass.OBSTACLE) | (lab == TerrainClass.OVERHEAD))
    usable = [(s, m, k) for s, m, k in lasers if s is not None and m is not None and len(s)]
    if len(obstacle) == 0 or labels.height_above_ground_m is None or not usable or len(trajectory) < 2:
        return labels
    p = cloud.xyz_m[obstacle].astype(np.float64)
    ground = p[:, 2] - labels.height_above_ground_m[obstacle]
    sources = [(scan_frames(s, m, trajectory, k), s.spec) for s, m, k in usable]
    passes, hits, _, inv = _evidence(p, ground, max_step_m, CELL_M, sources)
    moved = ((passes >= min_passes) & (passes > ratio * hits))[inv]
    if moved.any():
        fp, fh, _, finv = _evidence(p[moved], ground[moved], max_step_m, FINE_CELL_M, sources)
        static = ((fh >= 2) & (fp <= ratio * fh))[finv]
        moved[np.flatnonzero(moved)[static]] = False
    if moved.any():  # every horizontal scan now, so that a person's moment in a cell is a run of hits
        every = [(scan_frames(s, m, trajectory, 1), s.spec) for s, m, _ in usable]
        _, rh, z, rinv = _evidence(p[moved], ground[moved], max_step_m, CELL_M, every)
        static = ((rh >= SPREAD_MIN_HITS) & (z > SPREAD_MIN_Z))[rinv]
        moved[np.flatnonzero(moved)[static]] = False
    moved &= lab[obstacle] == TerrainClass.OBSTACLE
    if not moved.any():
        return labels
    out = lab.copy()
    out[obstacle[moved]] = TerrainClass.TRANSIENT
    return TerrainLabels(out, labels.method, labels.height_above_ground_m)
