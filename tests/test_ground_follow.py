"""Ground following (process/ground_follow.py) on constructed ground: the height grid reads a slope
where it is, and the chain carries the car up a ramp and along the level beyond without sinking."""

import numpy as np

from navgis.model import PointCloud, TerrainLabels, Trajectory
from navgis.process.ground_follow import CELL_M, _HeightGrid, ground_following

WHEELBASE_M = 0.5


def test_the_height_grid_reads_a_slope_at_the_point_not_at_its_returns():
    rng = np.random.default_rng(3)
    xy = rng.uniform(0, 10, (40_000, 2))
    plane = lambda p: 0.08 * p[:, 0] - 0.03 * p[:, 1] + 0.2   # noqa: E731
    grid = _HeightGrid(xy, CELL_M)
    grid.add(xy, plane(xy))
    q = rng.uniform(1, 9, (500, 2))
    err = grid.height(q) - plane(q)
    # a cell's mean alone is off by up to 0.08 x 0.1 m = 8 mm here; the block's plane by a ridge's worth
    assert np.nanmax(np.abs(err)) < 0.002 and np.isfinite(err).all()
    assert np.isnan(grid.height(np.array([[50.0, 50.0]]))).all()    # nothing seen there


def _ramp_drive(noise_m: float, seed: int = 0):
    """A straight drive at 0.8 m/s: level, an 8 % ramp from x = 8 to 20 (0.96 m up), level beyond;
    inclined-laser returns 1.4-2.0 m ahead at 10 Hz, placed as a level planar trajectory would."""
    def ground(x):
        return np.clip(x - 8, 0, 12) * 0.08

    n = 2400
    t = np.arange(n, dtype=np.int64) * 25_000_000
    x = t * 1e-9 * 0.8
    z, grade = ground(x), (ground(x + WHEELBASE_M) - ground(x)) / WHEELBASE_M
    rng = np.random.default_rng(seed)
    pts, stamps = [], []
    for i in range(0, n, 4):
        f, side = rng.uniform(1.4, 2.0, 300), rng.uniform(-2, 2, 300)
        a = np.arctan(grade[i])
        zc = ground(x[i] + f * np.cos(a)) - z[i] - f * np.sin(a) + rng.normal(0, noise_m, 300)
        pts.append(np.column_stack([x[i] + f, side, zc]))
        stamps.append(np.full(300, t[i]))
    xyz, st = np.concatenate(pts), np.concatenate(stamps)
    planar = Trajectory(t, np.column_stack([x, 0 * x, 0 * x]), np.zeros((n, 3)), np.ones(n), "constructed")
    cloud = PointCloud(xyz.astype(np.float32), st, np.zeros(len(st), np.int32), np.zeros_like(xyz))
    return planar, cloud, TerrainLabels(np.ones(len(st), np.uint8), "constructed"), x, z, grade


def test_the_car_climbs_the_ramp_and_keeps_its_height_beyond():
    for noise in (0.0, 0.01):
        planar, cloud, labels, x, z, grade = _ramp_drive(noise)
        posed = ground_following(planar, cloud, labels, WHEELBASE_M)
        mid = (x > 11) & (x < 17)
        read = -np.tan(posed.rpy_rad[mid, 1])
        assert abs(np.median(read) - 0.08) < 0.01, noise          # the ramp's grade, read on the ramp
        beyond = x > 25
        # the plateau: the chain's cell means had it 0.55 m low after 26 m on noiseless returns
        assert np.abs(posed.xyz_m[beyond, 2] - z[beyond]).max() < 0.25, noise
        assert np.abs(posed.xyz_m[x < 6, 2]).max() < 0.01                 # level before it
