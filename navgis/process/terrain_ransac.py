"""The thesis's terrain method, kept as the named method `ransac`: one ground plane for the site.

open3d's segment_plane fits the plane (as the thesis did with PCL); points more than
`max_step_m` above it are positive obstacles, more than `max_step_m` below it negative ones.
"""

from __future__ import annotations

import numpy as np

from ..errors import ProcessingError
from ..model import PointCloud, TerrainClass, TerrainLabels


def fit_ground_plane(xyz: np.ndarray, distance_m: float, iterations: int, seed: int = 0) -> np.ndarray:
    """Plane (a, b, c, d) with a*x + b*y + c*z + d = 0, unit normal pointing up."""
    import open3d as o3d  # heavy: imported only when the stage runs

    if len(xyz) < 3:
        raise ProcessingError(f"ground plane: need at least 3 points, the cloud has {len(xyz)}")
    o3d.utility.random.seed(seed)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(xyz, dtype=np.float64)))
    plane, _ = pc.segment_plane(distance_threshold=distance_m, ransac_n=3, num_iterations=iterations)
    plane = np.asarray(plane, dtype=np.float64)
    plane /= np.linalg.norm(plane[:3])
    return -plane if plane[2] < 0 else plane


def label_ransac(cloud: PointCloud, max_step_m: float, distance_m: float, iterations: int, seed: int = 0) -> TerrainLabels:
    if len(cloud) == 0:
        return TerrainLabels(np.zeros(0, np.uint8), "ransac", np.zeros(0, np.float32))
    xyz = cloud.xyz_m.astype(np.float64)
    finite = np.all(np.isfinite(xyz), axis=1)
    labels = np.full(len(cloud), TerrainClass.UNKNOWN, dtype=np.uint8)
    height = np.full(len(cloud), np.nan, dtype=np.float32)
    if finite.sum() >= 3:
        plane = fit_ground_plane(xyz[finite], distance_m, iterations, seed)
        h = xyz[finite] @ plane[:3] + plane[3]
        lab = np.full(len(h), TerrainClass.GROUND, dtype=np.uint8)
        lab[h > max_step_m] = TerrainClass.OBSTACLE
        lab[h < -max_step_m] = TerrainClass.NEGATIVE
        labels[finite] = lab
        height[finite] = h
    return TerrainLabels(labels, "ransac", height)
