"""The pure-numpy fallback gives the numba matcher's answers."""

import numpy as np
import pytest

from navgis.model import LaserScans
from navgis.process.scanmatch import kernels as compiled
from navgis.process.scanmatch import kernels_numpy as fallback
from navgis.process.scanmatch.backend import kernels
from navgis.process.scanmatch.grid import GridLevel
from navgis.process.scanmatch.matcher import GroundInputs, MatcherSettings, front_end, scan_xy, voxel_filter


def test_same_map_same_gauss_newton_same_search(short_sim):
    survey, truth = short_sim
    h, m = survey.horizontal, survey.rig.horizontal
    pos, rpy = truth.trajectory.interpolate(h.stamp_ns)
    a, b = GridLevel(0.05, -40, -40, 60, 40), GridLevel(0.05, -40, -40, 60, 40)
    for n, i in enumerate(range(0, len(h) - 10, 10)):
        pts = voxel_filter(scan_xy(h, m, i), 0.1)
        rays = len(pts) if n % 2 else len(pts) // 2   # the rest: the last cells of their rays, as surface cells
        args = (a.ox, a.oy, a.res, pts, pos[i, 0], pos[i, 1], rpy[i, 2], m.mount[0, 3], m.mount[1, 3], -0.405, 2.197, 50.0,
                rays, (0, 7, 40)[n % 3], np.zeros(0, dtype=np.int64) if n % 2 else np.arange(len(pts)) % 3)
        compiled.update_map(a.logodds, a.prob, a.stamp, n + 1, *args)
        fallback.update_map(b.logodds, b.prob, b.stamp, n + 1, *args)
    assert np.array_equal(a.logodds, b.logodds) and np.array_equal(a.prob, b.prob) and (a.logodds > 1).sum() > 1000
    i = len(h) - 5
    pts = voxel_filter(scan_xy(h, m, i), 0.1)
    start = (pos[i, 0] + 0.05, pos[i, 1] - 0.03, rpy[i, 2] + 0.01)
    r1 = compiled.gauss_newton_level(a.prob, a.ox, a.oy, a.res, pts, *start, 6, np.zeros((3, 3)), 0.0, 0.0, 0.0, 0.2)
    r2 = fallback.gauss_newton_level(a.prob, a.ox, a.oy, a.res, pts, *start, 6, np.zeros((3, 3)), 0.0, 0.0, 0.0, 0.2)
    np.testing.assert_allclose(r1[:3], r2[:3], atol=1e-8)
    assert np.hypot(r1[0] - pos[i, 0], r1[1] - pos[i, 1]) < 0.02  # and it found the pose
    c1 = compiled.correlative_search(a.prob, a.ox, a.oy, a.res, pts, *start, 0.4, 0.05, 0.07, 0.0087)
    c2 = fallback.correlative_search(a.prob, a.ox, a.oy, a.res, pts, *start, 0.4, 0.05, 0.07, 0.0087)
    np.testing.assert_allclose(c1, c2, atol=1e-8)


def test_front_end_trajectories_agree_to_a_micrometre(short_sim):
    survey, _ = short_sim
    h = survey.horizontal
    h = LaserScans(h.sensor, h.spec, h.stamp_ns[:400], h.ranges_m[:400])
    g = GroundInputs(survey.inclined, survey.rig.inclined)
    a = front_end(h, survey.rig.horizontal, settings=MatcherSettings(backend="numba"), ground=g)
    b = front_end(h, survey.rig.horizontal, settings=MatcherSettings(backend="numpy"), ground=g)
    assert np.abs(a.poses - b.poses).max() < 1e-6 and np.array_equal(a.key_index, b.key_index)
    assert np.array_equal(a.ground_beams, b.ground_beams)


def test_voxel_filter_keeps_the_same_points(short_sim):
    survey, _ = short_sim
    h, m = survey.horizontal, survey.rig.horizontal
    stamp = np.full((700, 700), -1, dtype=np.int64)
    for i in range(0, len(h), 97):
        pts = scan_xy(h, m, i)
        a = compiled.voxel_first(pts, 0.1, stamp, 350, i)
        b = fallback.voxel_first(pts, 0.1, stamp, 350, i)
        assert np.array_equal(a, b) and 0 < len(a) < len(pts)


def test_backend_names():
    assert kernels("numpy") is fallback and kernels("numba") is compiled
    with pytest.raises(ValueError, match="expected 'numba' or 'numpy'"):
        kernels("cuda")


def test_matcher_points_agree_and_drop_what_lies_on_flat_ground():
    rng = np.random.default_rng(5)
    a = np.linspace(-2.3, 2.3, 1081)
    directions = np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])
    offset = np.array([0.2, 0.0, 0.45])
    ranges = rng.uniform(0.05, 35.0, 1081).astype(np.float32)
    ranges[::50] = np.nan
    ranges[7::50] = np.inf
    zmin = np.full((200, 200), np.inf)
    zmax = np.full((200, 200), -np.inf)
    zmin[:, :100] = 0.0                       # x < 0: seen, flat
    zmax[:, :100] = 0.05
    zmin[:, 100:110] = 0.0                    # a wall's foot, seen with relief
    zmax[:, 100:110] = 1.2
    args = (directions, offset, 0.1, 30.0, zmin, zmax, -20.0, -20.0, 0.2, 0.0, 0.0, np.pi, 0.3, 7)
    for use_ground in (False, True):
        for motion in ((0.0, 0.0, 0.0, 0.0), (1.2, -0.1, 0.6, 1.7e-5)):
            p1, b1, g1 = compiled.matcher_points(ranges, *args, use_ground, *motion)
            p2, b2, g2 = fallback.matcher_points(ranges, *args, use_ground, *motion)
            np.testing.assert_allclose(p1, p2, atol=1e-12)
            assert np.array_equal(b1, b2) and g1 == g2
    kept, beams, dropped = fallback.matcher_points(ranges, *args, True, 0.0, 0.0, 0.0, 0.0)
    valid = np.isfinite(ranges) & (ranges >= 0.1) & (ranges <= 30.0)
    assert dropped > 100 and len(kept) + dropped == valid.sum()
    assert np.all(valid[beams]) and np.all(np.diff(beams) > 0)
    # turned by pi, base_link's +x is the world's -x: what was dropped lies ahead, on the flat half
    world_x = -(ranges[valid] * directions[valid, 0] + offset[0])
    assert dropped <= np.sum(world_x < -0.2)


@pytest.mark.parametrize("backend", [compiled, fallback])
def test_a_sweep_taken_while_moving_is_carried_back_to_the_stamp(backend):
    """A wall at x = 5 m, swept while the sensor drives at 1.5 m/s and turns at 0.8 rad/s: each
    beam leaves later, from further on and turned further. Carried back, every return lies on the
    wall again; taken as if the sweep were instantaneous, they are spread by the motion."""
    n, dt = 721, 1.7e-5                               # a UTM-30LX sweep: 12 ms over these beams
    a = np.linspace(-0.9, 0.9, n)
    directions = np.column_stack([np.cos(a), np.sin(a), np.zeros(n)])
    vx, vth = 1.5, 0.8
    tau = np.arange(n) * dt
    heading = a + vth * tau                           # each beam in the stamp's frame
    ox = vx * tau                                      # sensor position: along x (the turn's arc is second order)
    ranges = (5.0 - ox) / np.cos(heading)
    none = np.zeros((1, 1))
    common = (directions, np.zeros(3), 0.1, 30.0, none, none, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 9, False)
    still, _, _ = backend.matcher_points(ranges, *common, 0.0, 0.0, 0.0, 0.0)
    moved, beams, _ = backend.matcher_points(ranges, *common, vx, 0.0, vth, dt)
    assert len(moved) == n and np.array_equal(beams, np.arange(n))
    # the sensor's own path through the sweep is not a straight line but an arc of 12 ms: 0.1 mm
    assert np.abs(moved[:, 0] - 5.0).max() < 2e-4
    assert np.ptp(still[:, 0]) > 0.015              # 1.8 cm of travel, and the turn on top
