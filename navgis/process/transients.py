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

A walker beside the car is seen by the inclined laser for a moment, often only their legs, below
the horizontal laser's height: the cell's band then leaves the horizontal laser nothing to say.
A cell seen only within a second is tested again over a person's height: if the horizontal laser
met something there in that moment and saw the place free after, what stood there walked on.

The test runs backwards, like a z-buffer. Each obstacle cell is projected into each scan's polar
frame, and the beam aimed at it says whether it ended short of, in, or beyond the cell. That
costs scans × obstacle cells, not beams × cells walked, and a no-return beam (+inf) is free
space, unless the beams on both sides of it ended short of the cell: then it fell on a surface
that swallowed it (dark paint), and says nothing (`_absorbed`). Written by hand (numba): open3d
and OctoMap ray-cast into full 3D voxel maps, which is far more work than this question needs.
"""

from __future__ import annotations

from typing import NamedTuple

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
# A cell the inclined laser saw only within a second it saw on one pass. Tested against the
# horizontal laser over a person's height, within half a second of that moment and after it.
GLIMPSE_S = 1.0
GLIMPSE_MARGIN_S = 0.5
BODY_M = 2.0
GLIMPSE_FREE_RATIO = 5.0  # 2 took 0.9 % of real obstacles' points over 8 scenes, 5 took 0.5 %


@njit(cache=True, nogil=True)
def _absorbed(ranges, b, at_m):  # pragma: no cover
    """A beam that returned nothing between beams that ended at or short of `at_m` (range along
    the beam) on both sides fell on a surface that swallowed it (dark paint, glass at an angle),
    not on free space: a car's paint drops 30 % of a real Hokuyo's beams, and a car parked 1 m in
    front of another made the one behind look seen through. A beam past an object's edge has a
    side that went on, and stays a view through."""
    for step in (-1, 1):
        found = False
        for k in range(1, 3):  # the nearest beam that returned on this side, within two
            nb = b + step * k
            if nb < 0 or nb >= ranges.shape[0]:
                break
            q = ranges[nb]
            if np.isfinite(q) and q >= 0:
                if q > at_m:
                    return False
                found = True
                break
        if not found:
            return False
    return True


@njit(cache=True, nogil=True)
def _visibility(cell_xy, band_lo, band_hi, win_lo, win_hi, half, origins, rots, ranges, scan_ns, angle_min, inc, cos_a,
                sin_a, free_m, counts, last):  # pragma: no cover
    """origins (S, K, 3), rots (S, K, 3, 3): K poses along each sweep, so each beam is placed with
    the pose of its own time (the URG sweeps for 67 ms while the car moves and turns). A beam
    that returned nothing saw free space out to `free_m` (no farther than the laser's range).
    counts (5, C): passes, hits, how often the verdict flipped between them (scans come in time
    order; `last` is a cell's previous verdict, -1 before the first), and the passes and hits of
    scans inside the cell's window [win_lo, win_hi] (ns)."""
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
            if np.isinf(r) and _absorbed(ranges[s], b, (rho + 1.5 * half) / wxy):
                continue
            reach = np.inf if np.isinf(r) else r * wxy
            seen = -1
            if reach > rho + 1.5 * half:
                if z < band_hi[c]:
                    seen = 0
            elif reach >= rho - 1.5 * half:
                seen = 1
            if seen >= 0:
                counts[seen, c] += 1
                if last[c] >= 0 and last[c] != seen:
                    counts[2, c] += 1
                last[c] = seen
                if win_lo[c] <= scan_ns[s] <= win_hi[c]:
                    counts[3 + seen, c] += 1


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
    # aimed at where the cell's points are, not at its centre: a face crossing the cell leaves half of
    # it free, and a beam along the face aimed at that half passes by the face (a parked car's side)
    n = np.bincount(inverse, minlength=len(cells)).astype(np.float64)
    at = np.column_stack([np.bincount(inverse, p[:, 0], len(cells)), np.bincount(inverse, p[:, 1], len(cells))]) / n[:, None]
    return at, base + max_step_m, top - TOP_MARGIN_M, inverse


def scan_frames(scans: LaserScans, mount: LaserMount, trajectory: Trajectory, stride: int = 1, sub: int = 8):
    """Sensor origins (S, sub, 3) and rotations (S, sub, 3, 3) at `sub` instants along the sweep of
    every `stride`-th scan inside the trajectory, and those scans' ranges and stamps."""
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
    return (np.ascontiguousarray(origins), np.ascontiguousarray(rots), np.ascontiguousarray(scans.ranges_m[idx]),
            np.ascontiguousarray(scans.stamp_ns[idx]))


class _Evidence(NamedTuple):
    passes: np.ndarray    # per cell: beams that crossed its band and went on
    hits: np.ndarray      # beams that ended in it
    z: np.ndarray         # how far its verdicts are from clustered in time (the runs test, `_Runs`)
    passes_in: np.ndarray  # passes and hits of scans inside the cell's window (see `_evidence`)
    hits_in: np.ndarray
    inverse: np.ndarray   # each point's cell


def _evidence(p, ground, max_step_m, cell_m, sources, stamp_ns=None, margin_ns=0, band_m=None) -> _Evidence:
    """The beams' verdicts on each cell of points p. With the points' stamps, a cell's window is
    the time its points were seen, widened by `margin_ns`; with `band_m`, its band reaches that far
    above the step whatever the points' top."""
    xy, lo, hi, inverse = _cells(p, ground, max_step_m, cell_m)
    if band_m is not None:
        hi = lo + band_m
    win_lo, win_hi = np.full(len(xy), np.iinfo(np.int64).max), np.full(len(xy), np.iinfo(np.int64).min)
    if stamp_ns is not None:
        np.minimum.at(win_lo, inverse, stamp_ns)
        np.maximum.at(win_hi, inverse, stamp_ns)
        win_lo, win_hi = win_lo - margin_ns, win_hi + margin_ns
    total = np.zeros((5, len(xy)), dtype=np.int64)
    runs = _Runs(len(xy))
    for (origins, rots, ranges, scan_ns), spec in sources:
        if len(origins):
            a = spec.angles_rad
            own = np.zeros((5, len(xy)), dtype=np.int64)  # this laser's alone: the runs test is per sequence
            _visibility(xy, lo, hi, win_lo, win_hi, cell_m / 2, origins, rots, ranges, scan_ns, spec.angle_min_rad,
                        spec.angle_increment_rad, np.cos(a), np.sin(a), min(FREE_RANGE_M, spec.range_max_m), own,
                        np.full(len(xy), -1, dtype=np.int8))
            total += own
            runs.add(own[0], own[1], own[2])
    return _Evidence(total[0], total[1], runs.z(), total[3], total[4], inverse)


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


def _stops_beams(p, ground, max_step_m, sources, ratio) -> np.ndarray:
    """Points whose 5 cm cell keeps stopping beams: a thin post the beams aimed at its 20 cm cell
    missed, not something that moved."""
    fine = _evidence(p, ground, max_step_m, FINE_CELL_M, sources)
    return ((fine.hits >= 2) & (fine.passes <= ratio * fine.hits))[fine.inverse]


def _glimpsed(p, ground, stamp_ns, max_step_m, body, body_strided, min_passes) -> np.ndarray:
    """Points of a cell the inclined laser saw for a moment only (its line crosses a cell once per
    pass), where the horizontal laser met something in that moment and saw the place free after.
    The inclined laser often sees only a walker's legs, below the horizontal laser's height, so
    the cell's own band says nothing of them; the horizontal laser sees their body. A low box
    seen once stays: the horizontal laser's beams went over it then too."""
    *_, inverse = _cells(p, ground, max_step_m, CELL_M)
    first = np.full(inverse.max() + 1, np.iinfo(np.int64).max)
    last = np.full(inverse.max() + 1, np.iinfo(np.int64).min)
    np.minimum.at(first, inverse, stamp_ns)
    np.maximum.at(last, inverse, stamp_ns)
    out = (last - first <= GLIMPSE_S * 1e9)[inverse]
    margin = int(GLIMPSE_MARGIN_S * 1e9)
    # A first look with the strided scans: half the cells are glimpsed, and most are fixed things
    # the horizontal laser hits whenever it sees them (0.24 of 0.43 s of random patch 11 without it).
    for sources, final in ((body_strided, False), (body, True)):
        if not out.any():
            break
        sel = np.flatnonzero(out)
        ev = _evidence(p[sel], ground[sel], max_step_m, CELL_M, sources, stamp_ns[sel], margin, BODY_M)
        passes_out, hits_out = ev.passes - ev.passes_in, ev.hits - ev.hits_in
        if final:
            spread = (ev.hits >= SPREAD_MIN_HITS) & (ev.z > SPREAD_MIN_Z)  # glass, seen once, is still glass
            keep = (ev.hits_in >= 1) & (passes_out >= min_passes) & (passes_out > GLIMPSE_FREE_RATIO * hits_out) & ~spread
        else:
            keep = (passes_out >= 1) & (passes_out >= hits_out)
        out[sel] = keep[ev.inverse]
    return out


def remove_transients(cloud: PointCloud, labels: TerrainLabels, lasers: list[Laser], trajectory: Trajectory,
                      max_step_m: float, ratio: float = 2.0, min_passes: int = 3) -> TerrainLabels:
    """Relabel positive-obstacle points in cells the lasers' beams saw free.

    The horizontal laser crosses obstacle bands at knee height; the inclined one, whose line moves
    on past what it just hit, crosses low ones (a person's legs were often all it saw of them).
    Evidence is gathered at two scales. At 20 cm a person's footprint collects enough beams to
    tell; but the beam aimed at a 20 cm cell can miss the 10 cm post inside it, so a point whose
    5 cm cell keeps stopping beams stays, whatever the coarse scale says, and so does a cell whose
    hits are spread through time as chance spreads them (glass, a mesh; see `_Runs`). Last, cells
    the inclined laser only glimpsed are weighed by the horizontal laser's view of a body
    (`_glimpsed`).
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
    ev = _evidence(p, ground, max_step_m, CELL_M, sources)
    moved = ((ev.passes >= min_passes) & (ev.passes > ratio * ev.hits))[ev.inverse]
    if moved.any():
        moved[np.flatnonzero(moved)[_stops_beams(p[moved], ground[moved], max_step_m, sources, ratio)]] = False
    # every scan now: a person's moment in a cell is a run of hits, and the horizontal laser sees their body
    every = [src if k == 1 else (scan_frames(s, m, trajectory, 1), s.spec) for src, (s, m, k) in zip(sources, usable)]
    if moved.any():
        spread = _evidence(p[moved], ground[moved], max_step_m, CELL_M, every)
        static = ((spread.hits >= SPREAD_MIN_HITS) & (spread.z > SPREAD_MIN_Z))[spread.inverse]
        moved[np.flatnonzero(moved)[static]] = False
    moved &= lab[obstacle] == TerrainClass.OBSTACLE
    horizontal = [s.sensor == "horizontal" for s, _, _ in usable]
    body = [src for src, h in zip(every, horizontal) if h]
    rest = np.flatnonzero(~moved & (lab[obstacle] == TerrainClass.OBSTACLE))
    if body and len(rest):
        strided = [src for src, h in zip(sources, horizontal) if h]
        gone = _glimpsed(p[rest], ground[rest], cloud.stamp_ns[obstacle[rest]], max_step_m, body, strided, min_passes)
        if gone.any():
            gone[np.flatnonzero(gone)[_stops_beams(p[rest][gone], ground[rest][gone], max_step_m, sources, ratio)]] = False
            moved[rest[gone]] = True
    if not moved.any():
        return labels
    out = lab.copy()
    out[obstacle[moved]] = TerrainClass.TRANSIENT
    return TerrainLabels(out, labels.method, labels.height_above_ground_m)
