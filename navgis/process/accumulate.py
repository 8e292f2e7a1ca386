"""Place a laser's scans along the trajectory: one pose per beam, through the sensor's 4x4 mount.

The URG-04LX sweeps its 240 degrees in 67 ms while the car moves up to 7 cm and turns up to 4
degrees, so every beam gets the pose at its own time (the thesis's eq. 2.2 per beam).
"""

from __future__ import annotations

import numpy as np

from ..model import LaserMount, LaserScans, PointCloud, Trajectory
from ..model.rotation import rpy_matrices


def accumulate(scans: LaserScans | None, mount: LaserMount | None, trajectory: Trajectory,
               min_range_m: float = 0.0, max_range_m: float = np.inf, chunk_scans: int = 256) -> PointCloud:
    """Every valid return as a 3D point in the local frame, with its time, scan index and sensor origin.

    Beams outside the trajectory's time span are dropped rather than extrapolated.
    """
    if scans is None or mount is None or len(scans) == 0 or len(trajectory) < 2:
        return PointCloud.empty()
    spec = scans.spec
    lo = max(min_range_m, spec.range_min_m)
    hi = min(max_range_m, spec.range_max_m)
    beam = np.column_stack([np.cos(spec.angles_rad), np.sin(spec.angles_rad), np.zeros(spec.beam_count)])
    beam_in_base = beam @ mount.mount[:3, :3].T
    origin_in_base = mount.mount[:3, 3]
    t_first, t_last = trajectory.stamp_ns[0], trajectory.stamp_ns[-1]
    beam_offsets_ns = spec.beam_offsets_ns
    out_xyz, out_t, out_scan, out_origin = [], [], [], []
    for c0 in range(0, len(scans), chunk_scans):
        r = scans.ranges_m[c0:c0 + chunk_scans]
        stamps = scans.stamp_ns[c0:c0 + chunk_scans, None] + beam_offsets_ns[None, :]
        valid = np.isfinite(r) & (r >= lo) & (r <= hi) & (stamps >= t_first) & (stamps <= t_last)
        si, bi = np.nonzero(valid)
        if len(si) == 0:
            continue
        t = stamps[si, bi]
        pos, rpy = trajectory.interpolate(t)
        local = beam_in_base[bi] * r[si, bi, None].astype(np.float64)
        if rpy[:, 0].any() or rpy[:, 1].any():
            rot = rpy_matrices(rpy[:, 0], rpy[:, 1], rpy[:, 2])
            origin = pos + rot @ origin_in_base
            xyz = origin + np.einsum("nij,nj->ni", rot, local)
        else:  # a planar trajectory (scan matching's): the yaw alone, in half the time
            c, sn = np.cos(rpy[:, 2]), np.sin(rpy[:, 2])
            origin = pos + _yawed(c, sn, np.broadcast_to(origin_in_base, local.shape))
            xyz = origin + _yawed(c, sn, local)
        out_xyz.append(xyz)
        out_t.append(t)
        out_scan.append(si + c0)
        out_origin.append(origin)
    if not out_xyz:
        return PointCloud.empty()
    return PointCloud(np.concatenate(out_xyz), np.concatenate(out_t), np.concatenate(out_scan), np.concatenate(out_origin))


def _yawed(c: np.ndarray, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rz(yaw) v row by row, from cos and sin of the yaw: rpy_matrices' matrix with zero roll and
    pitch, without building n matrices."""
    out = np.empty(v.shape)
    out[:, 0] = c * v[:, 0] - s * v[:, 1]
    out[:, 1] = s * v[:, 0] + c * v[:, 1]
    out[:, 2] = v[:, 2]
    return out
