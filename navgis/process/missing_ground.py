"""Negative obstacles from ground that is missing: beams of the inclined laser that should have
met the ground but returned long, or nothing at all.

Points below the local ground mark a pit or a drop only when the laser reaches the bottom. A
cliff, a deep stairwell or a quay edge returns nothing (REP 117 +inf), and a drop that is too
steep returns long. For every beam, the range at which it would meet ground falling away at the
vehicle's `max_slope_deg` is computed; a beam that went farther (or returned nothing) while that
range was within the laser's reach crossed an edge the vehicle must not pass. The place where it
would have met drivable ground becomes a NEGATIVE point, unless real ground was seen there.

A beam that did reach below the ground says more: wherever it ran under the ground's level on its
way down, there was no ground (it would have stopped the beam). Seen from the side, the inclined
laser's shallow beams pass over a pit's near edge and end on its far wall, so the pit's points lie
along that wall and the pit itself is a shadow with no return in it, which coverage would call
navigable. Each such stretch of beam becomes NEGATIVE points too (`beneath_beams`).
"""

from __future__ import annotations

import numpy as np

from ..model import LaserMount, LaserScans, PointCloud, TerrainClass, TerrainLabels, Trajectory
from ..model.rotation import rpy_matrices
from .far_walls import far_walls

MARGIN_M = 0.3  # range noise, and ground a little rougher than a plane
CELL_M = 0.2
# A beam counts as under the ground once it is this far below the ground's level at its end: the
# URG's noise and a ground estimate's few centimetres. 0.02 m painted more phantoms over 33 scenes.
BENEATH_MARGIN_M = 0.05
# No farther back along the beam than this: at a grazing angle a few centimetres of error in the
# ground's level would otherwise paint metres of ground as missing.
BENEATH_MAX_M = 2.0
BENEATH_STEP_M = 0.1    # one point per half cell along the stretch


def missing_ground_points(scans: LaserScans, mount: LaserMount, trajectory: Trajectory, max_slope_deg: float,
                          chunk: int = 256) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(xyz, stamp_ns, scan index, sensor origin, depth) of the points where ground went missing: each
    at the place the beam would have met level ground, with how far the ground fell away beyond
    the drivable slope (a lower bound: the beam found no bottom, or found it that deep)."""
    spec = scans.spec
    tan_s = np.tan(np.deg2rad(max_slope_deg))
    beam = np.column_stack([np.cos(spec.angles_rad), np.sin(spec.angles_rad), np.zeros(spec.beam_count)])
    out = [[], [], [], [], []]
    t0, t1 = trajectory.stamp_ns[0], trajectory.stamp_ns[-1]
    # Screen with the car level: almost every beam meets the ground well short of its r_ok, and
    # only the rest need their own pose. 0.8 leaves room for the car's pitch and roll.
    d0 = beam @ mount.mount[:3, :3].T
    descent0 = -d0[:, 2] / np.maximum(np.hypot(d0[:, 0], d0[:, 1]), 1e-9)
    with np.errstate(divide="ignore", invalid="ignore"):
        r_screen = np.where(descent0 > tan_s, mount.mount[2, 3] / (descent0 - tan_s) / np.hypot(d0[:, 0], d0[:, 1]), np.inf)
    r_screen = 0.8 * np.nan_to_num(r_screen, nan=np.inf)
    steep0 = descent0 > 0.8 * tan_s  # beams near level never meet the ground: no ground can be missing
    for c0 in range(0, len(scans), chunk):
        r = scans.ranges_m[c0:c0 + chunk].astype(np.float64)
        stamps = scans.stamp_ns[c0:c0 + chunk, None] + spec.beam_offsets_ns[None, :]
        cand = ((np.isposinf(r) | (np.isfinite(r) & (r > r_screen[None, :]))) & steep0[None, :]
                & (stamps >= t0) & (stamps <= t1))
        si, bi = np.nonzero(cand)
        if len(si) == 0:
            continue
        t = stamps[si, bi]
        pos, rpy = trajectory.interpolate(t)
        rot = rpy_matrices(rpy[:, 0], rpy[:, 1], rpy[:, 2])
        origin = pos + rot @ mount.mount[:3, 3]
        d = np.einsum("nij,nj->ni", rot, beam[bi] @ mount.mount[:3, :3].T)
        dxy = np.hypot(d[:, 0], d[:, 1])
        h = origin[:, 2] - pos[:, 2]                     # sensor height over the ground the car stands on
        descent = -d[:, 2] / np.maximum(dxy, 1e-9)        # how fast the beam drops per metre forward
        steep = descent > tan_s + 1e-3
        rho = np.where(steep, h / np.where(steep, descent - tan_s, 1.0), np.inf)  # meets ground sloping down at max
        r_ok = rho / np.maximum(dxy, 1e-9)
        rr = r[si, bi]
        gone = steep & (r_ok + MARGIN_M < spec.range_max_m) & (np.isposinf(rr) | (rr > r_ok + MARGIN_M))
        if not gone.any():
            continue
        g = np.flatnonzero(gone)
        # where the beam would have met level ground: the drop lies at or before it
        level = h[g] / descent[g]
        at = origin[g] + d[g] * (level / dxy[g])[:, None]
        at[:, 2] = pos[g, 2]
        reach = np.where(np.isposinf(rr[g]), spec.range_max_m, rr[g])
        below = pos[g, 2] - (origin[g, 2] + d[g, 2] * reach)        # how far below the car's ground it got
        out[0].append(at)
        out[1].append(t[g])
        out[2].append(si[g] + c0)
        out[3].append(origin[g])
        out[4].append(np.maximum(below - reach * dxy[g] * tan_s, 0.0))  # beyond what the slope allows
    if not out[0]:
        return np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros((0, 3)), np.zeros(0)
    return tuple(np.concatenate(x) for x in out)  # type: ignore[return-value]


def beneath_beams(cloud: PointCloud, labels: TerrainLabels) -> tuple[np.ndarray, ...]:
    """(xyz, stamp_ns, scan index, sensor origin, depth) of points along the beams of NEGATIVE returns,
    every BENEATH_STEP_M where the beam ran below the ground's level at its end: no ground was there."""
    neg = np.flatnonzero(labels.labels == TerrainClass.NEGATIVE)
    hit, origin = cloud.xyz_m[neg].astype(np.float64), cloud.origin_m[neg].astype(np.float64)
    depth = -labels.height_above_ground_m[neg].astype(np.float64)
    level = hit[:, 2] + depth - BENEATH_MARGIN_M         # the ground's level at the return, less the margin
    drop = origin[:, 2] - hit[:, 2]
    ok = (drop > 1e-3) & np.all(np.isfinite(origin), axis=1) & (origin[:, 2] > level)
    neg, hit, origin, depth, level, drop = neg[ok], hit[ok], origin[ok], depth[ok], level[ok], drop[ok]
    run = np.hypot(hit[:, 0] - origin[:, 0], hit[:, 1] - origin[:, 1])
    under = np.minimum((1.0 - (origin[:, 2] - level) / drop) * run, BENEATH_MAX_M)  # metres of beam below it
    n = np.floor(np.maximum(under, 0.0) / BENEATH_STEP_M).astype(np.int64)
    src = np.repeat(np.arange(len(neg)), n)
    k = np.arange(len(src)) - np.repeat(np.cumsum(n) - n, n)
    back = (k + 0.5) * BENEATH_STEP_M / np.maximum(run[src], 1e-9)  # fraction of the beam back from its end
    xyz = hit[src] + (origin[src] - hit[src]) * back[:, None]
    i = neg[src]
    return xyz, cloud.stamp_ns[i], cloud.scan_index[i], cloud.origin_m[i].astype(np.float64), depth[src]


def add_missing_ground(cloud: PointCloud, labels: TerrainLabels, scans: LaserScans | None, mount: LaserMount | None,
                       trajectory: Trajectory, max_slope_deg: float, max_step_m: float) -> tuple[PointCloud, TerrainLabels]:
    """The cloud and labels with NEGATIVE points where ground went missing (beams that went long, and
    beams that ran under the ground's level) and none was seen."""
    if scans is None or mount is None or len(scans) == 0 or len(trajectory) < 2 or labels.height_above_ground_m is None:
        return cloud, labels
    long = missing_ground_points(scans, mount, trajectory, max_slope_deg)
    walls = far_walls(cloud, labels)
    parts = (long, beneath_beams(cloud, labels), walls)
    xyz, t, si, origin, depth = (np.concatenate(group) for group in zip(*parts))
    if len(xyz) == 0:
        return cloud, labels
    # a far wall's shadow is a hole however little the beam fell into it (far_walls.py)
    deep = (depth > max_step_m) | (np.arange(len(depth)) >= len(depth) - len(walls[0]))
    def cell_keys(xy: np.ndarray) -> np.ndarray:
        ij = np.floor(xy / CELL_M).astype(np.int64) + (1 << 30)
        return ij[:, 0] * (1 << 31) + ij[:, 1]

    seen = cloud.xyz_m[labels.labels == TerrainClass.GROUND, :2].astype(np.float64)
    keep = ~np.isin(cell_keys(xyz[:, :2]), cell_keys(seen)) & deep
    if not keep.any():
        return cloud, labels
    merged = PointCloud(np.vstack([cloud.xyz_m, xyz[keep]]), np.concatenate([cloud.stamp_ns, t[keep]]),
                        np.concatenate([cloud.scan_index, si[keep]]), np.vstack([cloud.origin_m, origin[keep]]))
    lab = np.concatenate([labels.labels, np.full(int(keep.sum()), TerrainClass.NEGATIVE, np.uint8)])
    height = np.concatenate([labels.height_above_ground_m, -depth[keep].astype(np.float32)])
    return merged, TerrainLabels(lab, labels.method, height)
