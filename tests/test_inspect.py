"""Pointing at the map: identify a feature, the clear width between two obstacles, the slope along a
line, and the car's height and pitch from the ground it drove over (what makes slopes right)."""

import numpy as np
import pytest
from shapely.geometry import MultiPolygon, box

from navgis.geometry.inspect import clear_width, identify, slope_profile
from navgis.model import MapLayers, Obstacle, PointCloud, TerrainLabels
from navgis.model.cloud import TerrainClass


def _layers():
    a, b = box(0, 0, 1, 1), box(2.5, 0.2, 3.0, 0.8)   # 1.5 m apart
    return MapLayers(obstacles=(Obstacle(a, "positive", 0.5, 120), Obstacle(b, "negative", 0.3, 40)),
                     navigable=MultiPolygon([box(-5, -5, 10, 10).difference(a).difference(b)]),
                     coverage=MultiPolygon([box(-5, -5, 10, 10)]), unknown=MultiPolygon([box(20, 20, 30, 30)]))


def test_identify_picks_the_obstacle_then_the_area_that_holds_the_point():
    layers = _layers()
    assert identify(layers, (0.5, 0.5)) == ("obstacles", {"index": 0, "kind": "positive", "height_m": 0.5,
                                                           "area_m2": 1.0, "point_count": 120})
    assert identify(layers, (3.2, 0.5))[1]["index"] == 1          # 0.2 m from its outline: picked
    assert identify(layers, (3.5, 0.5))[0] == "navigable"          # 0.5 m away: the ground around it
    assert identify(layers, (25.0, 25.0)) == ("unknown", {"area_m2": 100.0})
    assert identify(layers, (100.0, 0.0)) is None


def test_clear_width_is_the_narrowest_gap_between_the_two_picked_obstacles():
    gap = clear_width(_layers(), (0.5, 0.5), (2.7, 0.5))
    assert gap.width_m == pytest.approx(1.5) and (gap.first, gap.second) == (0, 1)
    assert gap.a_xy[0] == pytest.approx(1.0) and gap.b_xy[0] == pytest.approx(2.5)
    assert clear_width(_layers(), (0.5, 0.5), (0.2, 0.2)) is None     # the same obstacle twice
    assert clear_width(_layers(), (0.5, 0.5), (6.0, 6.0)) is None     # no obstacle at the second click


def _ground(fn, x0=0.0, x1=20.0, seed=0, holes=()):
    rng = np.random.default_rng(seed)
    xy = np.column_stack([rng.uniform(x0, x1, 40_000), rng.uniform(-1, 1, 40_000)])
    for a, b in holes:
        xy = xy[(xy[:, 0] < a) | (xy[:, 0] > b)]
    z = fn(xy[:, 0]) + rng.normal(0, 0.01, len(xy))
    n = len(xy)
    cloud = PointCloud(np.column_stack([xy, z]), np.arange(n), np.zeros(n), np.zeros((n, 3)))
    return cloud, TerrainLabels(np.full(n, TerrainClass.GROUND, np.uint8), "test")


def test_slope_profile_reads_a_ramp_a_kerb_and_a_gap():
    ramp = lambda x: np.clip(x - 5, 0, 10) * 0.08  # noqa: E731 - 8 % from x = 5 to 15
    cloud, labels = _ground(ramp)
    p = slope_profile(cloud, labels, np.array([[1.0, 0.0], [19.0, 0.0]]))
    assert p.length_m == pytest.approx(18.0)
    assert p.rise_m == pytest.approx(0.8, abs=0.02)
    on_ramp = p.grade[(p.distance_m > 5.5) & (p.distance_m < 13.5)]
    assert np.all(np.abs(on_ramp - 0.08) < 0.01)
    assert abs(p.max_grade - 0.08) < 0.01 and p.seen_fraction == 1.0
    kerb, labels = _ground(lambda x: np.where(x > 10, 0.12, 0.0))
    k = slope_profile(kerb, labels, np.array([[2.0, 0.0], [18.0, 0.0]]))
    assert k.max_grade == pytest.approx(0.12, abs=0.02)           # a 12 cm step read over 1 m
    gap, labels = _ground(lambda x: 0 * x, holes=[(8, 12)])
    g = slope_profile(gap, labels, np.array([[2.0, 0.0], [18.0, 0.0]]))
    assert np.isnan(g.height_m[(g.distance_m > 6.5) & (g.distance_m < 9.5)]).all()
    assert 0.7 < g.seen_fraction < 0.85     # 3.3 of 16 m unseen (the gap, less the sampling radius)
    nothing = slope_profile(PointCloud.empty(), TerrainLabels(np.zeros(0, np.uint8), "t"), np.array([[0, 0], [1, 0.0]]))
    assert np.isnan(nothing.rise_m) and np.isnan(nothing.max_grade)


@pytest.fixture(scope="module")
def ramp_run():
    from navgis import pipeline
    from navgis.config import NavgisConfig
    from navgis.sim.simulate import SimOptions, simulate

    survey, truth = simulate(SimOptions(scene="ramp", seed=1, duration_s=40.0))
    return survey, truth, pipeline.run(survey, NavgisConfig())


def test_ground_following_puts_the_car_up_the_ramp(ramp_run):
    from navgis.process.ground_follow import ground_following

    survey, truth, r = ramp_run
    posed = ground_following(r.trajectory, r.cloud, r.labels, survey.rig.wheelbase_m)
    tz = np.interp(posed.stamp_ns, truth.trajectory.stamp_ns, truth.trajectory.xyz_m[:, 2])
    tp = np.interp(posed.stamp_ns, truth.trajectory.stamp_ns, truth.trajectory.rpy_rad[:, 1])
    assert np.ptp(tz) > 0.9                                   # the truth climbs 0.96 m
    assert np.sqrt(np.mean((posed.xyz_m[:, 2] - tz) ** 2)) < 0.15
    assert np.rad2deg(np.sqrt(np.mean((posed.rpy_rad[:, 1] - tp) ** 2))) < 1.5
    np.testing.assert_array_equal(posed.xyz_m[:, :2], r.trajectory.xyz_m[:, :2])  # x, y, yaw untouched
    np.testing.assert_array_equal(posed.rpy_rad[:, 2], r.trajectory.rpy_rad[:, 2])
    assert np.all(r.trajectory.xyz_m[:, 2] == 0)              # the planar trajectory knew none of it


def test_the_height_raster_and_the_slope_follow_the_ramp(ramp_run, tmp_path):
    import rasterio

    from navgis import pipeline
    from navgis.geometry.georef import local_to_projected, resolve_crs

    survey, truth, r = ramp_run
    tif = pipeline.export(r, survey, [tmp_path / "ramp.tif"])[0]
    height = tif.with_name("ramp-height.tif")
    xy = r.trajectory.xyz_m[:, :2]
    d = np.r_[0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    leg = xy[(d > 1) & (d < 30)]
    en = local_to_projected(leg, r.georef)
    assert resolve_crs(r.config.export.crs, r.georef)
    with rasterio.open(height) as src:
        from pyproj import Transformer

        to = Transformer.from_crs(r.georef.projected_crs, src.crs, always_xy=True)
        e, n = to.transform(en[:, 0], en[:, 1])
        z = np.array([v[0] for v in src.sample(zip(e, n), indexes=1)], dtype=float)
    z = z[np.isfinite(z) & (z > -100)]
    assert np.percentile(z, 95) - np.percentile(z, 5) > 0.7   # the ramp's 0.96 m, not the car's flat plane
    cloud = pipeline.absolute_cloud(r, survey)
    p = slope_profile(cloud, r.labels, leg[::10])
    up = p.grade[np.isfinite(p.grade) & (p.grade > 0.04)]
    assert len(up) > 20 and abs(np.median(up) - 0.08) < 0.02  # the 8 % ramp, read as 8 +- 2 %
    flat = slope_profile(r.cloud, r.labels, leg[::10])         # through the planar trajectory: no ramp at all
    assert abs(flat.rise_m) < 0.1
