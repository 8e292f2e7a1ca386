"""Missing ground: inclined beams that should have met drivable ground but returned long or nothing."""

from __future__ import annotations

import numpy as np

from navgis.model import URG_04LX, LaserScans, PointCloud, TerrainClass, TerrainLabels, Trajectory
from navgis.model.rig import atlas_2000
from navgis.process.missing_ground import add_missing_ground, missing_ground_points


def _scans(ground_z, edge_x: float | None = None, n: int = 10) -> LaserScans:
    """A car standing at the origin; ranges cast analytically onto ground z = ground_z(x), which
    ends at x = edge_x (a cliff: nothing comes back beyond)."""
    mount = atlas_2000().inclined
    o = mount.mount[:3, 3]
    a = URG_04LX.angles_rad
    d = np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)]) @ mount.mount[:3, :3].T
    r = np.full(len(a), np.inf)
    for k in range(len(a)):
        for t in np.arange(0.02, URG_04LX.range_max_m, 0.005):  # march: ground_z may be any shape
            p = o + t * d[k]
            if edge_x is not None and p[0] > edge_x:
                break
            if p[2] <= ground_z(p[0]):
                r[k] = t
                break
    return LaserScans("inclined", URG_04LX, np.arange(n, dtype=np.int64) * 100_000_000, np.tile(r.astype(np.float32), (n, 1)))


STILL = Trajectory(np.array([0, 2_000_000_000], dtype=np.int64), np.zeros((2, 3)), np.zeros((2, 3)), np.ones(2))


def test_a_cliff_edge_becomes_a_negative_obstacle_beyond_it():
    scans = _scans(lambda x: 0.0, edge_x=1.0)
    xyz, *_ , depth = missing_ground_points(scans, atlas_2000().inclined, STILL, 15.0)
    deep = depth > 0.15
    assert deep.sum() > 100 and (xyz[deep, 0] > 0.95).all() and np.median(depth[deep]) > 0.5
    # merged into the labels as NEGATIVE, except where ground was actually seen
    seen = np.column_stack([np.random.default_rng(0).uniform(0.3, 0.99, (500, 2)) * [1, 4] - [0, 2], np.zeros(500)])
    n = len(seen)
    cloud = PointCloud(seen, np.zeros(n, np.int64), np.zeros(n, np.int32), np.zeros((n, 3)))
    labels = TerrainLabels(np.full(n, TerrainClass.GROUND, np.uint8), "grid", np.zeros(n, np.float32))
    merged, lab = add_missing_ground(cloud, labels, scans, atlas_2000().inclined, STILL, 15.0, 0.15)
    neg = lab.labels == TerrainClass.NEGATIVE
    assert neg.sum() > 50 and (merged.xyz_m[neg, 0] > 0.95).all() and (lab.height_above_ground_m[neg] < -0.15).all()
    assert (lab.labels[:n] == TerrainClass.GROUND).all()


def test_flat_ground_and_a_drivable_ramp_down_lose_nothing():
    for ground in (lambda x: 0.0, lambda x: -0.08 * max(0.0, x - 0.5)):  # level, then an 8 % ramp down
        xyz, *_ = missing_ground_points(_scans(ground), atlas_2000().inclined, STILL, 15.0)
        assert len(xyz) == 0
