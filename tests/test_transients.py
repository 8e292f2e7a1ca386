"""Transient objects removed by reasoning along the beams: a post stays, a person who moved goes."""

from __future__ import annotations

import numpy as np

from navgis.model import (UTM_30LX, LaserMount, LaserScans, PointCloud, TerrainClass, TerrainLabels, Trajectory,
                          mount_matrix)
from navgis.process.transients import remove_transients


def _cloud(xyz: np.ndarray) -> PointCloud:
    n = len(xyz)
    return PointCloud(xyz, np.arange(n, dtype=np.int64), np.zeros(n, np.int32), np.zeros((n, 3)))


def test_a_post_that_stops_the_beams_stays_and_a_person_who_walked_off_goes():
    rng = np.random.default_rng(0)
    # the post's face towards the laser (both lasers see the same side of it as the car goes by)
    post = np.column_stack([rng.uniform(4.95, 4.97, 200), rng.uniform(-0.05, 0.05, 200), rng.uniform(0.2, 1.0, 200)])
    person = np.column_stack([rng.uniform(4.8, 5.2, 300), rng.uniform(1.8, 2.2, 300), rng.uniform(0.2, 1.7, 300)])
    ground = np.column_stack([rng.uniform(0, 10, 2000), rng.uniform(-3, 3, 2000), np.zeros(2000)])
    xyz = np.vstack([post, person, ground])
    lab = np.r_[np.full(500, TerrainClass.OBSTACLE), np.full(2000, TerrainClass.GROUND)].astype(np.uint8)
    labels = TerrainLabels(lab, "grid", xyz[:, 2].astype(np.float32))
    # A car standing still for a second; a level UTM-30LX at 0.45 m. Beams towards the post end on
    # it; beams towards where the person stood go through (they had left) to a wall at x = 10 m;
    # beyond 60 degrees nothing returns (+inf).
    mount = LaserMount("horizontal", UTM_30LX, mount_matrix((0.0, 0.0, 0.45), (0.0, 0.0, 0.0)))
    a = UTM_30LX.angles_rad
    to_post = np.abs(a) < np.arctan2(0.05, 4.96)
    r = np.where(to_post, 4.96 / np.cos(a), np.where(np.abs(a) < np.deg2rad(60), 10.0 / np.cos(a), np.inf))
    stamps = np.arange(20, dtype=np.int64) * 25_000_000
    scans = LaserScans("horizontal", UTM_30LX, stamps, np.tile(r.astype(np.float32), (20, 1)))
    t = np.array([0, 1_000_000_000], dtype=np.int64)
    still = Trajectory(t, np.zeros((2, 3)), np.zeros((2, 3)), np.ones(2))
    out = remove_transients(_cloud(xyz), labels, [(scans, mount, 1)], still, max_step_m=0.15)
    assert (out.labels[:200] == TerrainClass.OBSTACLE).all()             # the post: every beam stopped on it
    assert (out.labels[200:500] == TerrainClass.TRANSIENT).mean() > 0.95  # the person: seen through
    assert (out.labels[500:] == TerrainClass.GROUND).all()               # the ground is not eaten
    # no laser, no evidence: nothing changes
    assert remove_transients(_cloud(xyz), labels, [(None, None, 1)], still, 0.15) is labels


def test_people_leave_less_phantom_obstacle_and_real_obstacles_stay(tmp_path):
    from navgis import pipeline
    from navgis.config import load_config
    from navgis.evaluate import evaluate
    from navgis.sim.simulate import SimOptions, simulate

    survey, truth = simulate(SimOptions(scene="open", seed=0, duration_s=60.0))  # people cross the path here
    scores = {}
    for flag in ("true", "false"):
        cfg = load_config(None, ["terrain.method=grid", f"terrain.remove_transients={flag}"])
        tr = truth.trajectory
        cloud, labels, layers = pipeline.map_terrain(survey, tr, cfg)
        if flag == "true":
            assert (labels.labels == TerrainClass.TRANSIENT).sum() > 500
        res = pipeline.Result(tr, cloud, labels, layers, truth.georef, cfg, "x")
        pipeline.export(res, survey, [tmp_path / f"{flag}.gpkg"])
        scores[flag] = evaluate(tmp_path / f"{flag}.gpkg", truth)
    on, off = scores["true"], scores["false"]
    assert off.phantom_people_area_m2 > 0.5 and on.phantom_people_area_m2 < 0.6 * off.phantom_people_area_m2
    assert on.obstacle_recall == off.obstacle_recall == 1.0


def test_glass_that_returns_a_tenth_of_the_beams_stays_and_a_person_who_stood_then_left_goes(monkeypatch):
    """Both are seen through far more often than they stop a beam. Glass stops a tenth of the
    beams aimed at it all along, scattered among those it lets through; the person stopped every
    beam for one second and none after. The runs test tells them apart."""
    from navgis.process import transients

    rng = np.random.default_rng(1)
    n_scans = 320  # 8 s of a 40 Hz UTM-30LX, standing still
    a = UTM_30LX.angles_rad
    glass = np.column_stack([np.full(150, 4.96), rng.uniform(-0.5, 0.5, 150), rng.uniform(0.2, 1.0, 150)])
    at = rng.uniform(0.36, 0.40, 150)  # the person's face, 5.4 m away at 21 degrees
    person = np.column_stack([5.385 * np.cos(at), 5.385 * np.sin(at), rng.uniform(0.2, 1.0, 150)])
    ground = np.column_stack([rng.uniform(0, 10, 2000), rng.uniform(-3, 3, 2000), np.zeros(2000)])
    xyz = np.vstack([glass, person, ground])
    lab = np.r_[np.full(300, TerrainClass.OBSTACLE), np.full(2000, TerrainClass.GROUND)].astype(np.uint8)
    labels = TerrainLabels(lab, "grid", xyz[:, 2].astype(np.float32))
    wall = np.where(np.abs(a) < np.deg2rad(60), 10.0 / np.cos(a), np.inf)
    r = np.tile(wall, (n_scans, 1))
    to_glass = np.abs(np.tan(a)) * 4.96 < 0.5
    r[:, to_glass] = np.where(rng.random((n_scans, to_glass.sum())) < 0.1, 4.96 / np.cos(a[to_glass]), r[:, to_glass])
    to_person = (a > 0.355) & (a < 0.405)
    r[:40, to_person] = 5.385  # the first second; then she walks off
    scans = LaserScans("horizontal", UTM_30LX, np.arange(n_scans, dtype=np.int64) * 25_000_000, r.astype(np.float32))
    mount = LaserMount("horizontal", UTM_30LX, mount_matrix((0.0, 0.0, 0.45), (0.0, 0.0, 0.0)))
    still = Trajectory(np.array([0, 9_000_000_000], dtype=np.int64), np.zeros((2, 3)), np.zeros((2, 3)), np.ones(2))

    out = remove_transients(_cloud(xyz), labels, [(scans, mount, 8)], still, max_step_m=0.15)
    assert (out.labels[:150] == TerrainClass.OBSTACLE).mean() > 0.95     # the glass stays
    assert (out.labels[150:300] == TerrainClass.TRANSIENT).mean() > 0.95  # the person goes
    assert (out.labels[300:] == TerrainClass.GROUND).all()
    monkeypatch.setattr(transients, "SPREAD_MIN_Z", np.inf)  # without the runs test, the glass went too
    out = remove_transients(_cloud(xyz), labels, [(scans, mount, 8)], still, max_step_m=0.15)
    assert (out.labels[:150] == TerrainClass.TRANSIENT).mean() > 0.95


def test_a_walker_whose_legs_the_inclined_laser_glimpsed_goes_and_a_low_box_seen_once_stays():
    """The inclined laser saw a walker's legs for a moment (0.15-0.35 m, below the horizontal
    laser's 0.45 m) and a 0.3 m box for a moment. The horizontal laser met the walker's body in
    that moment and saw the place free after; over the box it saw free space all along."""
    rng = np.random.default_rng(2)
    n_scans = 320  # 8 s of a 40 Hz UTM-30LX, standing still
    a = UTM_30LX.angles_rad
    at = rng.uniform(0.36, 0.40, 150)  # the walker: 5.4 m away at 21 degrees, legs only
    legs = np.column_stack([5.385 * np.cos(at), 5.385 * np.sin(at), rng.uniform(0.15, 0.35, 150)])
    box = np.column_stack([rng.uniform(4.9, 5.1, 150), rng.uniform(-2.1, -1.9, 150), rng.uniform(0.15, 0.3, 150)])
    ground = np.column_stack([rng.uniform(0, 10, 2000), rng.uniform(-3, 3, 2000), np.zeros(2000)])
    xyz = np.vstack([legs, box, ground])
    stamps = np.r_[rng.uniform(1.0, 1.3, 150), rng.uniform(4.0, 4.3, 150), rng.uniform(0, 8, 2000)] * 1e9
    n = len(xyz)
    cloud = PointCloud(xyz, stamps.astype(np.int64), np.zeros(n, np.int32), np.zeros((n, 3)))
    lab = np.r_[np.full(300, TerrainClass.OBSTACLE), np.full(2000, TerrainClass.GROUND)].astype(np.uint8)
    labels = TerrainLabels(lab, "grid", xyz[:, 2].astype(np.float32))
    r = np.tile(np.where(np.abs(a) < np.deg2rad(60), 10.0 / np.cos(a), np.inf), (n_scans, 1))
    scan_t = np.arange(n_scans) * 0.025
    walking = np.flatnonzero((scan_t > 0.6) & (scan_t < 1.7))
    r[np.ix_(walking, np.flatnonzero((a > 0.33) & (a < 0.43)))] = 5.385  # her body (0.5 m wide), then she walks on
    scans = LaserScans("horizontal", UTM_30LX, (scan_t * 1e9).astype(np.int64), r.astype(np.float32))
    mount = LaserMount("horizontal", UTM_30LX, mount_matrix((0.0, 0.0, 0.45), (0.0, 0.0, 0.0)))
    still = Trajectory(np.array([0, 9_000_000_000], dtype=np.int64), np.zeros((2, 3)), np.zeros((2, 3)), np.ones(2))

    out = remove_transients(cloud, labels, [(scans, mount, 8)], still, max_step_m=0.15)
    assert (out.labels[:150] == TerrainClass.TRANSIENT).mean() > 0.95  # the walker goes
    assert (out.labels[150:300] == TerrainClass.OBSTACLE).all()         # the low box stays
    assert (out.labels[300:] == TerrainClass.GROUND).all()
    # a laser that is not the horizontal one sees no body: the legs alone say nothing, they stay
    inclined = LaserScans("inclined", UTM_30LX, scans.stamp_ns, scans.ranges_m)
    out = remove_transients(cloud, labels, [(inclined, mount, 8)], still, max_step_m=0.15)
    assert (out.labels[:300] == TerrainClass.OBSTACLE).all()


def test_a_parked_car_s_side_seen_along_it_stays():
    """random-3's car 4 is seen down its long side, the beams nearly along it: aimed at the 20 cm
    cells' centres, half of which lie outside the car, they went on past and called 279 of its points
    moved, and 0.45 m² of the car navigable. Aimed at where each cell's points are, it stays."""
    import shapely

    from navgis import pipeline
    from navgis.config import NavgisConfig
    from navgis.geometry.raster import overlay
    from navgis.sim.simulate import SimOptions, simulate

    survey, truth = simulate(SimOptions(scene="random-3", seed=3, sensor_effects=True))
    cloud, labels, layers = pipeline.map_terrain(survey, truth.trajectory, NavgisConfig())
    car = next(o for o in truth.obstacles if o.name == "car 4").polygon
    on = shapely.contains_xy(car.buffer(0.05), cloud.xyz_m[:, 0], cloud.xyz_m[:, 1])
    assert on.sum() > 500 and (labels.labels[on] == TerrainClass.TRANSIENT).sum() < 30
    assert overlay("intersection", layers.navigable, car).area < 0.02


def test_a_car_behind_a_dark_car_stays_and_a_person_who_left_into_open_space_goes():
    """random-7's car 4 stood 1 m behind another parked car. Dark paint returns 70 % of a real
    Hokuyo's beams and nothing for the rest; each beam that returned nothing was taken for a view
    through the car behind (free out to 15 m), and 0.26 m² of it was drawn navigable. A beam that
    returned nothing between beams that ended short of the cell fell on the front car. Where a
    person stood and left, the beams go on into open space (+inf) on both sides: still free."""
    rng = np.random.default_rng(3)
    n_scans = 320  # 8 s of a 40 Hz UTM-30LX, standing still
    a = UTM_30LX.angles_rad
    at = rng.uniform(-0.08, 0.08, 200)  # the car behind: its face 5 m away, seen by the inclined laser
    behind = np.column_stack([5.02 * np.cos(at), 5.02 * np.sin(at), rng.uniform(0.2, 1.2, 200)])
    at = rng.uniform(0.66, 0.70, 150)  # the person, 5.4 m away at 39 degrees, seen in the first second
    person = np.column_stack([5.385 * np.cos(at), 5.385 * np.sin(at), rng.uniform(0.2, 1.0, 150)])
    ground = np.column_stack([rng.uniform(0, 10, 2000), rng.uniform(-3, 3, 2000), np.zeros(2000)])
    xyz = np.vstack([behind, person, ground])
    lab = np.r_[np.full(350, TerrainClass.OBSTACLE), np.full(2000, TerrainClass.GROUND)].astype(np.uint8)
    labels = TerrainLabels(lab, "grid", xyz[:, 2].astype(np.float32))
    r = np.tile(np.where(np.abs(a) < np.deg2rad(30), 10.0 / np.cos(a), np.inf), (n_scans, 1))  # open beyond 30°
    front = np.abs(np.tan(a)) * 4.0 < 0.9  # the dark car in front: its face 4 m away, 1.8 m wide
    r[:, front] = np.where(rng.random((n_scans, front.sum())) < 0.3, np.inf, 4.0 / np.cos(a[front]))
    to_person = (a > 0.65) & (a < 0.71)
    r[:40, to_person] = 5.385  # the first second; then she walks off and the beams go on into the open
    scans = LaserScans("horizontal", UTM_30LX, np.arange(n_scans, dtype=np.int64) * 25_000_000, r.astype(np.float32))
    mount = LaserMount("horizontal", UTM_30LX, mount_matrix((0.0, 0.0, 0.45), (0.0, 0.0, 0.0)))
    still = Trajectory(np.array([0, 9_000_000_000], dtype=np.int64), np.zeros((2, 3)), np.zeros((2, 3)), np.ones(2))

    out = remove_transients(_cloud(xyz), labels, [(scans, mount, 8)], still, max_step_m=0.15)
    # the car behind stays (a cell that no beam reached but a run of three dropouts may still leak)
    assert (out.labels[:200] == TerrainClass.OBSTACLE).mean() > 0.97
    assert (out.labels[200:350] == TerrainClass.TRANSIENT).mean() > 0.95  # the person goes
    assert (out.labels[350:] == TerrainClass.GROUND).all()
