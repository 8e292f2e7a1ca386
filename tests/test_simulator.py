"""The simulator: deterministic, real sensor conventions, realistic GPS and odometry errors."""

import numpy as np
import pynmea2
import pytest

from navgis.model import values_equal
from navgis.process.accumulate import accumulate
from navgis.sim.scene import AVEIRO_LAT_DEG, AVEIRO_LON_DEG, SCENES
from navgis.sim.simulate import SimOptions, simulate


def test_same_seed_same_survey_other_seed_differs(short_sim):
    again, _ = simulate(SimOptions(scene="plaza", seed=3, duration_s=20.0))
    assert values_equal(short_sim[0], again)
    other, _ = simulate(SimOptions(scene="plaza", seed=4, duration_s=20.0))
    assert not values_equal(short_sim[0].horizontal.ranges_m, other.horizontal.ranges_m)


def test_lasers_follow_their_specs_and_ros_conventions(short_sim):
    survey, _ = short_sim
    h, i = survey.horizontal, survey.inclined
    assert h.ranges_m.shape[1] == 1081 and i.ranges_m.shape[1] == 682
    assert np.diff(h.stamp_ns).mean() == pytest.approx(25e6, rel=1e-6)  # 40 Hz
    assert np.diff(i.stamp_ns).mean() == pytest.approx(100e6, rel=1e-6)  # 10 Hz
    for scans in (h, i):
        finite = scans.ranges_m[np.isfinite(scans.ranges_m)]
        assert finite.min() >= scans.spec.range_min_m and finite.max() <= scans.spec.range_max_m
        assert np.isposinf(scans.ranges_m).any()  # no return within range = +inf (REP 117)
        nan_share = np.isnan(scans.ranges_m).mean()
        assert 0 < nan_share < 0.005  # rare invalid readings
        # millimetre resolution, as the sensor reports
        assert np.allclose(finite * 1000, np.round(finite * 1000), atol=0.02)


def test_gps_error_model_statistics():
    from navgis.sim.gnss import gps_errors

    rng = np.random.default_rng(0)
    t = np.arange(0.0, 20000.0)
    err, outlier = gps_errors(t, rng)
    clean = err[~outlier]
    sigma = np.sqrt(np.mean(np.sum(clean**2, axis=1)) / 2)
    assert 1.0 < sigma < 3.0  # sigma 1-3 m per axis
    assert 0.02 < outlier.mean() < 0.04
    assert np.all(np.hypot(*err[outlier].T) > 4.0)
    # the bias wanders slowly: consecutive errors are strongly correlated, distant ones are not
    lag1 = np.corrcoef(clean[:-1, 0], clean[1:, 0])[0, 1]
    lag600 = np.corrcoef(clean[:-600, 0], clean[600:, 0])[0, 1]
    assert lag1 > 0.6 and abs(lag600) < 0.1


def test_simulated_nmea_is_valid_and_near_the_truth(short_sim):
    survey, truth = short_sim
    for line in survey.nmea.sentences:
        pynmea2.parse(line, check=True)  # every checksum is right
    assert {line[3:6] for line in survey.nmea.sentences} == {"GGA", "RMC"}
    from navgis.geometry.georef import lonlat_to_local

    g = survey.gps
    local = lonlat_to_local(np.column_stack([g.lon_deg, g.lat_deg]), truth.georef)
    tt = truth.trajectory
    xy = np.column_stack([np.interp(g.stamp_ns, tt.stamp_ns, tt.xyz_m[:, k]) for k in (0, 1)])
    err = np.hypot(*(local - xy).T)
    assert 0.3 < np.median(err) < 5.0
    assert abs(AVEIRO_LAT_DEG - g.lat_deg.mean()) < 0.001 and abs(AVEIRO_LON_DEG - g.lon_deg.mean()) < 0.001


def test_odometry_has_scale_and_steering_bias():
    survey, truth = simulate(SimOptions(scene="plaza", seed=0, duration_s=30.0, odometry_scale=1.05, steering_bias_deg=1.0))
    o = survey.odometry
    t = (o.stamp_ns - o.stamp_ns[0]) * 1e-9
    cruising = t > 5
    assert np.median(o.speed_mps[cruising]) == pytest.approx(1.05, abs=0.01)
    assert truth.trajectory.length_m() == pytest.approx(np.sum(o.speed_mps[:-1] * np.diff(t)) / 1.05, rel=0.02)


def test_accumulated_ground_lies_on_the_scene_ground():
    """The survey's inclined scans, placed along the true trajectory, land on the true ramp and bank."""
    survey, truth = simulate(SimOptions(scene="ramp", seed=2, duration_s=40.0, people=False))
    cloud = accumulate(survey.inclined, survey.rig.inclined, truth.trajectory)
    scene = SCENES["ramp"]()
    # back to the scene frame: the local frame is the true start pose
    from navgis.sim.vehicle import drive

    path = drive(scene, 40.0)
    c, s = np.cos(path.yaw[0]), np.sin(path.yaw[0])
    p = cloud.xyz_m.astype(float)
    x = path.x[0] + c * p[:, 0] - s * p[:, 1]
    y = path.y[0] + s * p[:, 0] + c * p[:, 1]
    z = p[:, 2] + path.z[0]
    dz = np.abs(z - scene.ground(x, y))
    on_ground = dz < 0.1  # the rest hit bollards, lamps and walls
    assert on_ground.mean() > 0.8
    assert np.median(dz[on_ground]) < 0.012  # range noise is 1 cm
    assert np.ptp(z[on_ground]) > 0.9  # it climbed the ramp
