"""Ground segmentation on real airborne LiDAR (autzen_trim.laz, ASPRS class 2 = ground), against
open3d's single RANSAC plane (the thesis's method) on the same cloud."""

from __future__ import annotations

import numpy as np


def test_the_grid_ground_beats_one_plane_on_real_lidar(shared_data):
    import open3d as o3d

    from navgis.formats.pointcloud import read_cloud
    from navgis.model import TerrainClass
    from navgis.process.terrain_grid import label_grid

    c = read_cloud(shared_data / "las" / "autzen_trim.laz")
    truth = c.classification == 2

    def f1(pred: np.ndarray) -> tuple[float, float, float]:
        tp = float((pred & truth).sum())
        p, r = tp / pred.sum(), tp / truth.sum()
        return p, r, 2 * p * r / (p + r)

    # airborne scale: 1 m cells, windows up to the largest roof (the car's defaults are 0.2 m / 2.4 m)
    grid = label_grid(c.cloud, 0.3, 90.0, 1.0, (2.0, 4.0, 8.0, 16.0, 32.0)).labels == TerrainClass.GROUND
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(c.cloud.xyz_m.astype(np.float64))
    _, inliers = pc.segment_plane(0.15, 3, 1000)
    plane = np.zeros(len(truth), bool)
    plane[inliers] = True
    gp, gr, gf = f1(grid)
    pp, pr, pf = f1(plane)
    assert gr > 0.85 and gr > pr + 0.4          # the plane misses the ground that is not on it
    assert gf > pf + 0.1 and gp >= pp           # and is no more precise for it
    # Precision stays near 0.3 for both: the file labels only part of its near-ground points as
    # class 2 (66 % of its class-1 points lie within 30 cm of the class-2 surface).
