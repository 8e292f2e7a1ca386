"""Rotations from roll, pitch, yaw (ROS fixed-axis XYZ: R = Rz(yaw) Ry(pitch) Rx(roll)).

Written out rather than taken from scipy's Rotation (from_euler("xyz", ...)), which gives the same
numbers (to 1e-15, tested against it): importing scipy.spatial costs 0.43 s, a tenth of the
whole 100 s survey's budget, in every command that reads a rig, and from_euler(...).as_matrix()
is 7x slower on the few thousand poses a survey places its clouds with.
"""

from __future__ import annotations

import numpy as np


def rpy_matrices(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices, vectorised over N poses."""
    roll, pitch, yaw = (np.atleast_1d(np.asarray(a, dtype=np.float64)) for a in (roll, pitch, yaw))
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    r = np.empty((len(roll), 3, 3))
    r[:, 0, 0] = cy * cp
    r[:, 0, 1] = cy * sp * sr - sy * cr
    r[:, 0, 2] = cy * sp * cr + sy * sr
    r[:, 1, 0] = sy * cp
    r[:, 1, 1] = sy * sp * sr + cy * cr
    r[:, 1, 2] = sy * sp * cr - cy * sr
    r[:, 2, 0] = -sp
    r[:, 2, 1] = cp * sr
    r[:, 2, 2] = cp * cr
    return r


def matrix_rpy(m: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw of a rotation matrix (the inverse of rpy_matrices)."""
    pitch = float(np.arcsin(-np.clip(m[2, 0], -1.0, 1.0)))
    roll = float(np.arctan2(m[2, 1], m[2, 2]))
    yaw = float(np.arctan2(m[1, 0], m[0, 0]))
    return roll, pitch, yaw


def rpy_quaternions(rpy: np.ndarray) -> np.ndarray:
    """(N, 3) roll, pitch, yaw to (N, 4) quaternions qx, qy, qz, qw (the same rotations)."""
    rpy = np.atleast_2d(np.asarray(rpy, dtype=np.float64))
    r, p, y = (rpy[:, k] / 2 for k in range(3))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.column_stack([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy])
