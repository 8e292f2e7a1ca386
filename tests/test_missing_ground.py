"""Missing ground: inclined beams that should have met drivable ground but returned long or nothing."""

from __future__ import annotations

import numpy as np

from navgis.model import URG_04LX, LaserScans, PointCloud, TerrainClass, TerrainLabels, Trajectory
from navgis.model.rig import atlas_2000
from navgis.process.missing_ground import add_missing_ground, beneath_beams, missing_ground_points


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


def test_a_pit_seen_from_afar_is_negative_where_the_beams_passed_under_its_edge():
    """A ditch 0.5 m deep from x = 1.4 to 2.2 m: the inclined beams pass over its near edge and end
    on its far wall, so no return lies in the ditch itself; the stretch of each beam that ran below
    the ground's level is where there was no ground."""
    ditch = lambda x: -0.5 if 1.4 <= x <= 2.2 else 0.0  # noqa: E731
    scans = _scans(ditch)
    mount = atlas_2000().inclined
    d = np.column_stack([np.cos(URG_04LX.angles_rad), np.sin(URG_04LX.angles_rad), np.zeros(URG_04LX.beam_count)])
    r = scans.ranges_m.astype(np.float64)
    ok = np.isfinite(r)
    origin = np.broadcast_to(mount.mount[:3, 3], r.shape + (3,))[ok]
    xyz = origin + r[ok][:, None] * np.broadcast_to(d @ mount.mount[:3, :3].T, r.shape + (3,))[ok]
    n = len(xyz)
    neg = xyz[:, 2] < -0.15  # the labeller's job, done by hand: the ground's level is 0 here
    labels = TerrainLabels(np.where(neg, TerrainClass.NEGATIVE, TerrainClass.GROUND).astype(np.uint8), "grid",
                           xyz[:, 2].astype(np.float32))
    cloud = PointCloud(xyz, np.repeat(scans.stamp_ns, ok.sum(axis=1)), np.zeros(n, np.int32), origin)
    assert neg.any() and not ((xyz[:, 0] > 1.45) & (xyz[:, 0] < 2.15)).any()  # the ditch holds no return

    beneath, *_, depth = beneath_beams(cloud, labels)
    assert len(beneath) and (depth > 0.15).all()
    merged, lab = add_missing_ground(cloud, labels, scans, mount, STILL, 15.0, 0.15)
    new = merged.xyz_m[n:][lab.labels[n:] == TerrainClass.NEGATIVE]
    ahead = np.abs(new[:, 1]) < 1.0
    bins = np.unique(np.floor(new[ahead, 0] / 0.1).astype(int))
    # negative from where the beams would have met level ground (1.66 m straight ahead) to the far wall
    assert set(range(17, 22)) <= set(bins.tolist())
    assert (new[:, 0] > 1.3).all() and (new[:, 0] < 2.25).all()  # and not the ground seen before it


def _swept(pit: bool, slopes=(0.06, 0.09, 0.12, 0.15)) -> PointCloud:
    """A laser 0.7 m up driven along x (every 5 cm from x = -2 to 1), its beams falling forward at
    each of `slopes` (metres per metre) across y = -1.5..1.5, onto level ground with either a pit
    0.7 m deep at x 3.0-3.8, |y| <= 0.6, or a 10 cm step down at x = 3 that stays down."""
    x0, s, y = (a.ravel() for a in np.meshgrid(np.arange(-2.0, 1.0, 0.05), slopes, np.arange(-1.5, 1.5, 0.05)))
    x = x0 + 0.7 / s                                   # where each beam meets z = 0
    if pit:
        over = (x >= 3.0) & (x <= 3.8) & (np.abs(y) <= 0.6)
        z = np.where(over, 0.7 - s * (3.8 - x0), 0.0)  # on the far wall (every beam here falls < 0.7)
        x = np.where(over, 3.8, x)
    else:
        down = x >= 3.0
        x = np.where(down, x0 + 0.8 / s, x)
        z = np.where(down, -0.1, 0.0)
    n = len(x)
    return PointCloud(np.column_stack([x, y, z]), np.arange(n, dtype=np.int64), np.zeros(n, np.int32),
                      np.column_stack([x0, y, np.full(n, 0.7)]))


def test_a_pit_seen_only_by_its_far_wall_is_a_hole_and_a_step_down_is_not():
    """Beams falling 6-15 cm per metre pass a 0.8 m pit's near rim and end within a step of its rim
    on its far wall: every return is labelled ground. far_walls fills the shadow in front of that
    wall with NEGATIVE points; where the ground steps down 10 cm and stays down, nothing."""
    from navgis.process.far_walls import far_walls
    from navgis.process.terrain_grid import label_grid

    cloud = _swept(pit=True)
    labels = label_grid(cloud, 0.15, 15.0)
    inside = (cloud.xyz_m[:, 0] > 2.9) & (cloud.xyz_m[:, 0] < 3.9) & (np.abs(cloud.xyz_m[:, 1]) < 0.6)
    assert inside.sum() > 100 and not (labels.labels[inside] == TerrainClass.NEGATIVE).any()   # the case: all ground
    xyz, *_, depth = far_walls(cloud, labels)
    assert len(xyz) > 50
    assert ((xyz[:, 0] > 2.95) & (xyz[:, 0] < 3.85) & (np.abs(xyz[:, 1]) < 0.65)).all()   # only in the pit
    assert (depth >= 0).all() and np.isclose(np.median(xyz[:, 2]), 0.0, atol=0.02)       # at its rim's level
    step = _swept(pit=False)
    assert len(far_walls(step, label_grid(step, 0.15, 15.0))[0]) == 0


def test_random_20_s_small_pit_is_not_navigable():
    """random-20's pit (0.9 × 0.9 m, 0.7 m deep) is seen by the inclined laser only on its far wall's
    top: 0.39 m² of its 0.39 m² observed were navigable before far walls were read, none now."""
    from navgis import pipeline
    from navgis.config import NavgisConfig
    from navgis.geometry.raster import overlay
    from navgis.sim.simulate import SimOptions, simulate

    survey, truth = simulate(SimOptions(scene="random-20", seed=20, sensor_effects=True))
    _, labels, layers = pipeline.map_terrain(survey, truth.trajectory, NavgisConfig())
    pit = next(o for o in truth.obstacles if o.name == "pit0")
    seen = overlay("intersection", pit.polygon, truth.observed)
    assert seen.area > 0.3 and pit.inclined_hits <= 5     # observed, yet hardly a return from inside it
    assert overlay("intersection", layers.navigable, seen).area < 0.02
