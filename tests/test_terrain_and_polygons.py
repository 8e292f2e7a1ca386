"""The baseline terrain stage (one RANSAC plane) and the polygons built from it."""

import numpy as np
import pytest
import shapely

from navgis.config import PolygonConfig
from navgis.geometry.polygons import build_layers, cluster_points
from navgis.geometry.raster import Grid, mask_to_polygon
from navgis.model import PointCloud, TerrainClass
from navgis.process.accumulate import accumulate
from navgis.process.terrain_ransac import label_ransac
from navgis.model import LaserMount, LaserScans, Trajectory, URG_04LX, mount_matrix


def _cloud(xyz):
    n = len(xyz)
    return PointCloud(xyz, np.arange(n), np.zeros(n), np.zeros((n, 3)))


@pytest.fixture(scope="module")
def plaza_cloud():
    rng = np.random.default_rng(1)
    ground = np.column_stack([rng.uniform(0, 20, 40000), rng.uniform(0, 10, 40000), rng.normal(0, 0.01, 40000)])
    # a 0.4 m box at (5, 5), a pole at (15, 2) and a 0.5 m deep pit at (12, 8)
    box = np.column_stack([rng.uniform(4.5, 5.5, 2000), rng.uniform(4.5, 5.5, 2000), rng.uniform(0.2, 0.4, 2000)])
    pole = np.column_stack([rng.normal(15, 0.03, 800), rng.normal(2, 0.03, 800), rng.uniform(0.2, 2.0, 800)])
    pit = np.column_stack([rng.uniform(11.6, 12.4, 600), rng.uniform(7.6, 8.4, 600), rng.normal(-0.5, 0.01, 600)])
    return _cloud(np.concatenate([ground, box, pole, pit]))


def test_ransac_labels_by_height_above_the_plane(plaza_cloud):
    labels = label_ransac(plaza_cloud, 0.15, 0.05, 200)
    lab = labels.labels
    assert np.mean(lab[:40000] == TerrainClass.GROUND) > 0.999
    assert np.all(lab[40000:42800] == TerrainClass.OBSTACLE)
    assert np.all(lab[42800:] == TerrainClass.NEGATIVE)
    assert labels.height_above_ground_m[40000:42000].max() == pytest.approx(0.4, abs=0.03)


def test_ransac_flags_a_ramp_as_obstacle_which_is_its_known_limit():
    x = np.linspace(0, 20, 20000)
    ramp = np.column_stack([x, np.random.default_rng(0).uniform(0, 3, len(x)), np.clip(x - 10, 0, None) * 0.08])
    labels = label_ransac(_cloud(ramp), 0.15, 0.05, 200)
    # the upper part of an 8 % ramp rises more than 15 cm above the single plane
    assert labels.count(TerrainClass.OBSTACLE) > 0.2 * len(x)


def test_layers_are_valid_and_the_obstacles_are_where_they_were(plaza_cloud):
    labels = label_ransac(plaza_cloud, 0.15, 0.05, 200)
    layers = build_layers(plaza_cloud, labels, PolygonConfig())
    assert all(o.polygon.is_valid for o in layers.obstacles)
    assert layers.navigable.is_valid and layers.coverage.is_valid
    kinds = sorted((o.kind, round(o.polygon.centroid.x), round(o.polygon.centroid.y)) for o in layers.obstacles)
    assert kinds == [("negative", 12, 8), ("positive", 5, 5), ("positive", 15, 2)]
    box = next(o for o in layers.obstacles if round(o.polygon.centroid.x) == 5)
    assert box.area_m2 == pytest.approx(1.0, rel=0.5) and box.height_m == pytest.approx(0.4, abs=0.03)
    # navigable = coverage minus obstacles: no obstacle point is inside it
    assert not shapely.contains_xy(layers.navigable, 5.0, 5.0)
    assert layers.coverage.area == pytest.approx(200, rel=0.05)
    for p in layers.navigable.geoms:
        assert p.exterior.is_ccw


def test_grid_clustering_separates_objects_and_joins_neighbours():
    xy = np.array([[0.0, 0.0], [0.15, 0.0], [0.3, 0.05], [5.0, 5.0]])
    labels, n = cluster_points(xy, 0.2)
    assert n == 2 and labels[0] == labels[1] == labels[2] != labels[3]


def test_grid_clustering_gives_scipy_ndimage_labels():
    """The graph components number the clusters as scipy.ndimage.label (8-connected) does."""
    from scipy import ndimage

    rng = np.random.default_rng(1)
    for _ in range(50):
        xy = rng.uniform(0, rng.uniform(1, 30), size=(int(rng.integers(1, 3000)), 2))
        labels, n = cluster_points(xy, 0.2)
        grid = Grid.covering(xy, 0.2)
        comp, expected = ndimage.label(grid.count(xy) > 0, structure=np.ones((3, 3), dtype=bool))
        i, j = grid.index(xy)
        assert n == expected and np.array_equal(labels, comp[i, j] - 1)


def test_mask_to_polygon_is_exact():
    m = np.zeros((5, 6), dtype=bool)
    m[1:4, 1:5] = True
    m[2, 2] = False  # a hole
    poly = mask_to_polygon(m, Grid(10.0, 20.0, 0.5, 6, 5))
    assert poly.area == pytest.approx(11 * 0.25)
    assert len(poly.geoms) == 1 and len(poly.geoms[0].interiors) == 1
    assert poly.bounds == (10.5, 20.5, 12.5, 22.0)


def test_empty_cloud_gives_empty_layers():
    labels = label_ransac(PointCloud.empty(), 0.15, 0.05, 100)
    layers = build_layers(PointCloud.empty(), labels, PolygonConfig())
    assert layers.obstacles == () and layers.navigable.is_empty


def test_accumulation_uses_each_beams_own_time():
    """A laser looking straight down from a car moving at 1 m/s: beam k lands where the car was at its time."""
    spec = URG_04LX
    mount = LaserMount("inclined", spec, mount_matrix((0.0, 0.0, 1.0), (0.0, np.pi / 2, 0.0)))
    t = np.arange(0, 3_000_000_001, 10_000_000)
    traj = Trajectory.planar(t, t * 1e-9, np.zeros(len(t)), np.zeros(len(t)))
    scans = LaserScans("inclined", spec, np.array([1_000_000_000]), np.full((1, spec.beam_count), 1.0))
    cloud = accumulate(scans, mount, traj)
    k = np.argmin(np.abs(spec.angles_rad))  # the beam along the sensor's x axis points straight down
    assert cloud.xyz_m[k, 2] == pytest.approx(0.0, abs=1e-5)
    beam_time = 1.0 + k * spec.time_increment_s
    assert cloud.xyz_m[k, 0] == pytest.approx(beam_time, abs=1e-5)  # not 1.0, the scan's start
    assert cloud.stamp_ns[k] == 1_000_000_000 + spec.beam_offsets_ns[k]
    assert cloud.origin_m[k] == pytest.approx([beam_time, 0.0, 1.0], abs=1e-5)


def test_accumulation_drops_invalid_ranges():
    spec = URG_04LX
    mount = LaserMount("inclined", spec, np.eye(4))
    t = np.arange(0, 1_000_000_001, 10_000_000)
    traj = Trajectory.planar(t, np.zeros(len(t)), np.zeros(len(t)), np.zeros(len(t)))
    r = np.full((1, spec.beam_count), 2.0)
    r[0, :10] = np.nan
    r[0, 10:20] = np.inf
    r[0, 20:30] = -np.inf
    r[0, 30:40] = 0.001  # below range_min
    cloud = accumulate(LaserScans("inclined", spec, np.array([100_000_000]), r), mount, traj)
    assert len(cloud) == spec.beam_count - 40
    assert np.all(np.isfinite(cloud.xyz_m))


def test_as_multipolygon_keeps_polygons_nested_in_collections():
    from shapely.geometry import GeometryCollection, LineString, MultiPolygon, Polygon

    from navgis.geometry.raster import as_multipolygon

    sq = Polygon([(0, 0), (1, 0), (1, 1), (0, 1)])
    mp = MultiPolygon([Polygon([(2, 0), (3, 0), (3, 1)]), Polygon([(4, 0), (5, 0), (5, 1)])])
    got = as_multipolygon(GeometryCollection([mp, LineString([(0, 0), (9, 9)]), sq]))
    assert len(got.geoms) == 3 and got.area == pytest.approx(2.0)  # once, all three pieces were lost


def test_grid_method_follows_the_ramp_and_still_finds_obstacles_and_pits():
    from navgis.process.terrain_grid import label_grid

    rng = np.random.default_rng(2)
    n = 60000
    x, y = rng.uniform(0, 20, n), rng.uniform(0, 8, n)
    z = np.clip(x - 8, 0, 12) * 0.08 + rng.normal(0, 0.01, n)  # an 8 % ramp from x = 8
    pit = (x > 3) & (x < 4.2) & (y > 5) & (y < 6.2)
    z[pit] -= 0.6
    box = np.column_stack([rng.uniform(14.8, 15.2, 800), rng.uniform(1.8, 2.2, 800), 0.56 + rng.uniform(0.2, 1.0, 800)])
    xyz = np.concatenate([np.column_stack([x, y, z]), box])
    labels = label_grid(_cloud(xyz), 0.15, 15.0).labels
    ramp = (x > 9) & (x < 19) & ~pit
    assert np.mean(labels[:n][ramp] == TerrainClass.GROUND) > 0.98  # RANSAC flags most of this (test above)
    assert np.mean(labels[n:] == TerrainClass.OBSTACLE) > 0.9
    assert np.mean(labels[:n][pit] == TerrainClass.NEGATIVE) > 0.5
    assert np.mean(labels[:n][~pit & ~ramp] == TerrainClass.GROUND) > 0.97


def test_navigable_is_what_the_vehicle_can_reach_clear_of_grown_obstacles():
    rng = np.random.default_rng(3)
    left = np.column_stack([rng.uniform(0, 10, 30000), rng.uniform(0, 4, 30000), rng.normal(0, 0.01, 30000)])
    right = np.column_stack([rng.uniform(14, 20, 9000), rng.uniform(0, 4, 9000), rng.normal(0, 0.01, 9000)])
    pole = np.column_stack([rng.normal(5, 0.03, 500), rng.normal(2, 0.03, 500), rng.uniform(0.3, 1.5, 500)])
    cloud = _cloud(np.concatenate([left, right, pole]))
    labels = label_ransac(cloud, 0.15, 0.05, 200)
    path = np.column_stack([np.linspace(0.5, 9.5, 50), np.full(50, 1.0)])
    plain = build_layers(cloud, labels, PolygonConfig())
    reach = build_layers(cloud, labels, PolygonConfig(), grow_m=0.25, reach_from=path)
    assert shapely.contains_xy(plain.navigable, 17.0, 2.0)  # the baseline calls the unreachable island navigable
    assert not shapely.contains_xy(reach.navigable, 17.0, 2.0)
    assert shapely.contains_xy(reach.navigable, 2.0, 2.0)
    # the pole is grown by the half width: 0.2 m from its edge is no longer navigable
    assert shapely.contains_xy(plain.navigable, 5.0, 2.35) and not shapely.contains_xy(reach.navigable, 5.0, 2.35)


def test_unknown_is_what_no_beam_reached_and_never_navigable(short_result, short_sim, tmp_path):
    import fiona

    from navgis import pipeline

    layers = short_result.layers
    assert layers.unknown.area > 1.0 and layers.unknown.is_valid
    assert layers.unknown.intersection(layers.navigable).area < 0.01
    assert layers.unknown.intersection(layers.coverage).area < 0.05 * layers.unknown.area
    # inside the surveyed outline, with the coverage it fills the hull
    hull = layers.coverage.convex_hull
    assert (layers.unknown.area + layers.coverage.area) == pytest.approx(hull.area, rel=0.03)
    pipeline.export(short_result, short_sim[0], [tmp_path / "u.gpkg"])
    with fiona.open(tmp_path / "u.gpkg", layer="unknown") as src:
        assert len(src) == 1 and src.schema["geometry"] == "MultiPolygon"


def test_grid_terrain_takes_nans_and_empty_clouds_and_transients_take_no_rays():
    from navgis.process.terrain_grid import label_grid
    from navgis.process.transients import remove_transients

    rng = np.random.default_rng(2)
    xyz = np.column_stack([rng.uniform(0, 10, 5000), rng.uniform(0, 10, 5000), rng.normal(0, 0.01, 5000)])
    xyz[:3000:7] = np.nan                                    # a few NaN rows among good points
    xyz[10, 2] = np.inf
    n = len(xyz)
    cloud = PointCloud(xyz, np.arange(n), np.zeros(n, np.int32), np.zeros((n, 3)))
    lab = label_grid(cloud, 0.15, 15.0)
    bad = ~np.isfinite(xyz).all(axis=1)
    assert (lab.labels[bad] == TerrainClass.UNKNOWN).all() and (lab.labels[~bad] == TerrainClass.GROUND).all()
    assert len(label_grid(PointCloud.empty(), 0.15, 15.0).labels) == 0
    all_nan = PointCloud(np.full((4, 3), np.nan), np.arange(4), np.zeros(4, np.int32), np.zeros((4, 3)))
    assert (label_grid(all_nan, 0.15, 15.0).labels == TerrainClass.UNKNOWN).all()


@pytest.fixture(scope="module")
def canopy_cloud():
    """Ground seen everywhere, under a tree canopy at 2.5 m, a covered walkway's roof at 2.6 m on
    two posts, and a barrier arm at 1 m across the way."""
    rng = np.random.default_rng(3)
    ground = np.column_stack([rng.uniform(0, 24, 60000), rng.uniform(0, 10, 60000), rng.normal(0, 0.01, 60000)])
    canopy = np.column_stack([rng.uniform(4, 8, 4000), rng.uniform(3, 7, 4000), rng.uniform(2.4, 2.9, 4000)])
    roof = np.column_stack([rng.uniform(11, 15, 3000), rng.uniform(4, 6, 3000), rng.normal(2.6, 0.01, 3000)])
    posts = np.column_stack([rng.choice([11.05, 14.95], 600), rng.normal(4.05, 0.02, 600), rng.uniform(0, 2.6, 600)])
    arm = np.column_stack([rng.normal(19, 0.02, 800), rng.uniform(2, 8, 800), rng.normal(1.0, 0.01, 800)])
    return _cloud(np.concatenate([ground, canopy, roof, posts, arm]))


@pytest.mark.parametrize("height, passes", [(1.2, True), (3.0, False)])
def test_a_vehicle_passes_under_a_canopy_and_a_roof_lower_than_it_is_tall_but_not_a_barrier_arm(canopy_cloud, height,
                                                                                                 passes):
    from navgis import pipeline
    from navgis.config import load_config

    cfg = load_config(None, [f"vehicle.height_m={height}"])
    labels = pipeline.terrain(canopy_cloud, cfg)
    layers = build_layers(canopy_cloud, labels, cfg.polygons)
    under_canopy, under_roof = shapely.box(4.6, 3.6, 7.4, 6.4), shapely.box(11.6, 4.3, 14.4, 5.7)
    arm = shapely.box(18.9, 3.0, 19.1, 7.0)
    for place in (under_canopy, under_roof):
        share = layers.navigable.intersection(place).area / place.area
        assert (share > 0.95) if passes else (share < 0.05)
    assert layers.navigable.intersection(arm).area / arm.area < 0.05     # 1 m: lower than either vehicle
    posts = [o for o in layers.obstacles if o.polygon.distance(shapely.Point(11.05, 4.05)) < 0.2]
    assert posts, "the walkway's posts stay obstacles"
    overhead = int(np.count_nonzero(labels.labels == TerrainClass.OVERHEAD))
    if passes:
        assert overhead > 6000   # the canopy's and the roof's returns
    else:
        assert overhead == 0     # nothing here is higher than a 3 m vehicle


def test_overhead_returns_do_not_make_unseen_ground_navigable():
    """A canopy seen over ground the lasers never reached says nothing of that ground. (A canopy
    wider than the ground filter's largest window, 2.4 m, over unseen ground is taken for raised
    ground: a known limit, in the terrain issue's notes.)"""
    from navgis import pipeline
    from navgis.config import load_config

    rng = np.random.default_rng(4)
    ground = np.column_stack([rng.uniform(0, 20, 40000), rng.uniform(0, 10, 40000), rng.normal(0, 0.01, 40000)])
    ground = ground[~((ground[:, 0] > 13) & (ground[:, 0] < 15) & (ground[:, 1] > 2) & (ground[:, 1] < 8))]
    canopy = np.column_stack([rng.uniform(13, 15, 3000), rng.uniform(2, 8, 3000), rng.uniform(2.4, 2.8, 3000)])
    cloud = _cloud(np.concatenate([ground, canopy]))
    cfg = load_config(None, [])
    labels = pipeline.terrain(cloud, cfg)
    assert (labels.labels[-3000:] == TerrainClass.OVERHEAD).mean() > 0.95
    layers = build_layers(cloud, labels, cfg.polygons)
    gap = shapely.box(13.3, 2.5, 14.7, 7.5)
    assert layers.coverage.intersection(gap).area / gap.area < 0.05
    assert layers.navigable.intersection(gap).area / gap.area < 0.05


def test_a_walls_height_counts_its_returns_above_the_vehicle(canopy_cloud):
    from navgis import pipeline
    from navgis.config import load_config

    rng = np.random.default_rng(5)
    wall = np.column_stack([rng.uniform(1, 3, 3000), rng.normal(9.0, 0.02, 3000), rng.uniform(0, 3.0, 3000)])
    cloud = _cloud(np.concatenate([canopy_cloud.xyz_m, wall]))
    cfg = load_config(None, ["vehicle.height_m=1.2"])
    layers = build_layers(cloud, pipeline.terrain(cloud, cfg), cfg.polygons)
    (w,) = [o for o in layers.obstacles if o.polygon.intersects(shapely.Point(2.0, 9.0))]
    assert w.height_m > 2.8


def test_an_obstacle_is_the_cells_its_returns_fill_not_their_convex_hull():
    """An L-shaped wall (two 3 m legs, 0.1 m thick) and a diagonal row of bollards 0.2 m apart: the
    cells keep the L's inside free and draw the row as one obstacle; the convex hull fills the L."""
    from navgis.geometry.polygons import obstacle_polygons
    from navgis.model import TerrainLabels

    rng = np.random.default_rng(4)
    leg_x = np.column_stack([rng.uniform(0, 3, 1500), rng.uniform(0, 0.1, 1500)])
    leg_y = np.column_stack([rng.uniform(0, 0.1, 1500), rng.uniform(0, 3, 1500)])
    row = np.repeat(np.column_stack([np.arange(10) * 0.2 + 6.05, np.arange(10) * 0.2 + 0.05]), 30, axis=0)
    xy = np.vstack([leg_x, leg_y, row + rng.normal(0, 0.01, row.shape)])
    xyz = np.column_stack([xy, np.full(len(xy), 0.5)])
    labels = TerrainLabels(np.full(len(xy), TerrainClass.OBSTACLE, np.uint8), "grid", np.full(len(xy), 0.5, np.float32))
    cells = obstacle_polygons(_cloud(xyz), labels, PolygonConfig(hull="cells"))
    convex = obstacle_polygons(_cloud(xyz), labels, PolygonConfig(hull="convex"))
    wall = [o for o in cells if o.polygon.contains(shapely.Point(0.05, 1.5))]
    assert len(wall) == 1 and not wall[0].polygon.contains(shapely.Point(1.5, 1.5))
    assert 1.1 <= wall[0].polygon.area <= 2.4  # two 3 m legs, one or two 0.2 m cells thick
    assert any(o.polygon.contains(shapely.Point(1.5, 1.5)) for o in convex)  # the hull fills the corner
    assert len(cells) == 2 and all(o.kind == "positive" for o in cells)     # the row is one obstacle
    assert sorted(o.point_count for o in cells) == [300, 3000]


def test_a_planar_trajectory_s_fold_at_a_ramp_is_ground_in_its_own_time_slice(tmp_path):
    """On the ramp scene placed with the car level (the planar trajectory navgis localises), the
    ramp's foot and crest fold the ground into phantom obstacles; labelled against the ground of
    the few seconds each return was seen in, most go, and on the true trajectory nothing changes."""
    from navgis import pipeline
    from navgis.config import load_config
    from navgis.evaluate import evaluate
    from navgis.sim.simulate import SimOptions, simulate

    survey, truth = simulate(SimOptions(scene="ramp", seed=0, duration_s=60.0))
    tt = truth.trajectory
    planar = Trajectory(tt.stamp_ns, np.column_stack([tt.xyz_m[:, :2], np.zeros(len(tt))]),
                        np.column_stack([np.zeros((len(tt), 2)), tt.rpy_rad[:, 2]]), tt.quality, "planar truth")
    scores, labels = {}, {}
    for name, tr in (("true", tt), ("planar", planar)):
        for sl in (0, 4):
            cfg = load_config(None, [f"terrain.time_slice_s={sl}"])
            cloud, labels[name, sl], layers = pipeline.map_terrain(survey, tr, cfg)
            pipeline.export(pipeline.Result(tr, cloud, labels[name, sl], layers, truth.georef, cfg, "x"), survey,
                            [tmp_path / f"{name}{sl}.gpkg"])
            scores[name, sl] = evaluate(tmp_path / f"{name}{sl}.gpkg", truth)
    assert scores["planar", 0].aligned_false_obstacle_area_m2 > 0.5
    assert scores["planar", 4].aligned_false_obstacle_area_m2 < 0.4 * scores["planar", 0].aligned_false_obstacle_area_m2
    assert scores["planar", 4].aligned_obstacle_recall >= scores["planar", 0].aligned_obstacle_recall
    assert (labels["true", 4].labels == labels["true", 0].labels).mean() > 0.999


def test_the_reachable_truth_leaves_out_ground_behind_a_wall_the_path_never_crosses():
    """navgis exports only what the path can reach; the truth's navigable also holds ground behind
    a kerb or a screen. `reachable_navigable` is the part the path touches, obstacles grown by half
    the car's width: here the strip beyond a wall that spans the whole site, and not a pole's
    surroundings."""
    import shapely
    from shapely.geometry import MultiPolygon

    from navgis.evaluate import reachable_navigable
    from navgis.model import Georeference, Trajectory
    from navgis.sim.truth import SimTruth, TruthObstacle

    site = shapely.box(0, 0, 20, 10)
    wall = TruthObstacle("wall", "positive", shapely.box(0, 6, 20, 6.2), 1.0, 100, 100)
    pole = TruthObstacle("pole", "positive", shapely.Point(10, 4).buffer(0.1), 2.0, 50, 50)
    navigable = site.difference(shapely.union_all([wall.polygon, pole.polygon]))
    n = 50
    path = Trajectory(np.arange(n, dtype=np.int64) * 10**9, np.column_stack([np.linspace(1, 19, n), np.full(n, 2.0),
                      np.zeros(n)]), np.zeros((n, 3)), np.ones(n), "truth")
    truth = SimTruth("constructed", 0, Georeference(40.63, -8.66), path, (wall, pole), MultiPolygon([site]),
                     MultiPolygon(list(getattr(navigable, 'geoms', [navigable]))), MultiPolygon(), 0, 0, 0.0, 0.5)
    reach = reachable_navigable(truth)
    assert not reach.contains(shapely.Point(10, 8))                 # beyond the wall
    assert reach.contains(shapely.Point(10, 1)) and reach.contains(shapely.Point(10, 4.5))
    assert reach.area == pytest.approx(20 * 6 - 20 * 0.25 - np.pi * 0.35 ** 2, rel=0.02)


def test_a_strip_of_pavement_between_a_pit_and_the_edge_of_what_was_seen_is_ground():
    """random-7: a pit's floor 0.6 m down, then 0.6 m of pavement, then nothing seen. Every window
    over the strip reached into the pit, so its opening lay 0.3 m under the pavement, and the
    pavement, capped a step above that, was drawn as a 0.9 m² obstacle. A pit does not hold up
    the ground around it: with the pits filled to their rim, the strip is ground."""
    from navgis.process.terrain_grid import label_grid

    rng = np.random.default_rng(7)
    n = 40000
    x, y = rng.uniform(0, 12, n), rng.uniform(0, 3.6, n)
    pit = (x > 5) & (x < 6.8) & (y > 1.8) & (y < 3.0)  # 1.8 m by 1.2 m
    keep = ~pit | (rng.random(n) < 0.3)  # the pit's floor seen in part, as an inclined laser sees it
    x, y, pit = x[keep], y[keep], pit[keep]
    z = np.where(pit, -0.6, 0.0) + rng.normal(0, 0.01, len(x))
    labels = label_grid(_cloud(np.column_stack([x, y, z])), 0.15, 15.0).labels
    strip = (x > 5) & (x < 6.8) & (y > 3.05)
    assert strip.sum() > 500
    assert np.mean(labels[strip] == TerrainClass.GROUND) > 0.98
    assert np.mean(labels[pit] == TerrainClass.NEGATIVE) > 0.8
    assert np.mean(labels[~pit & ~strip & (y < 1.7)] == TerrainClass.GROUND) > 0.98


def test_coverage_beside_an_obstacle_reaches_only_where_returns_fell():
    """random-25's planter 11: ground returns up to a few centimetres from its unseen side made
    whole 0.25 m cells covered, and 0.11 m² of the planter was drawn navigable. Beside anything that
    is not ground the cells are split in four, and a quarter cell counts only where returns fell;
    elsewhere the coverage is the whole cells' as before."""
    from navgis.geometry.polygons import coverage_polygon
    from navgis.model import TerrainLabels

    rng = np.random.default_rng(25)
    # ground all round a 0.94 m planter at (5.03..5.97, 5.03..5.97), its returns up to 2 cm from it;
    # its top seen only on the half towards the car (y < 5.5)
    g = np.column_stack([rng.uniform(0, 12, 60000), rng.uniform(0, 12, 60000), np.zeros(60000)])
    g = g[~((g[:, 0] > 5.01) & (g[:, 0] < 5.99) & (g[:, 1] > 5.01) & (g[:, 1] < 5.99))]
    top = np.column_stack([rng.uniform(5.03, 5.97, 400), rng.uniform(5.03, 5.5, 400), np.full(400, 0.6)])
    xyz = np.concatenate([g, top])
    lab = np.r_[np.full(len(g), TerrainClass.GROUND), np.full(len(top), TerrainClass.OBSTACLE)].astype(np.uint8)
    labels = TerrainLabels(lab, "grid", xyz[:, 2].astype(np.float32))
    planter = shapely.box(5.03, 5.5, 5.97, 5.97)  # its unseen half
    split = coverage_polygon(_cloud(xyz), 0.25, labels)
    whole = coverage_polygon(_cloud(g), 0.25)  # no labels: the whole cells
    # cells of 0.25 m reach 0.22 m into it round its unseen half (0.32 m²); quarter cells 0.1 m
    assert whole.intersection(planter).area > 0.3
    assert split.intersection(planter).area < 0.55 * whole.intersection(planter).area
    assert split.intersection(shapely.box(5.15, 5.5, 5.85, 5.85)).area == 0  # nothing deeper in
    far = shapely.box(0, 0, 3, 12)                       # away from it: the same coverage
    assert abs(split.intersection(far).area - whole.intersection(far).area) < 1e-6
