import dataclasses

import numpy as np
import pytest

from navgis.model import URG_04LX, UTM_30LX, GpsFixes, LaserScans, Trajectory, mount_matrix, values_equal
from navgis.model.rig import atlas_2000, matrix_rpy


def test_arrays_are_read_only_and_values_frozen():
    scans = LaserScans("h", UTM_30LX, np.array([0, 25_000_000]), np.ones((2, 1081)))
    with pytest.raises(ValueError):
        scans.ranges_m[0, 0] = 3.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        scans.sensor = "x"


def test_wrong_beam_count_and_length_mismatch_are_refused():
    with pytest.raises(ValueError, match="682"):
        LaserScans("i", URG_04LX, np.array([0]), np.ones((1, 1081)))
    with pytest.raises(ValueError, match="differ in length"):
        GpsFixes(np.zeros(2), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))


def test_laser_specs_are_the_real_sensors():
    assert UTM_30LX.beam_count == 1081
    assert np.rad2deg(UTM_30LX.angle_max_rad - UTM_30LX.angle_min_rad) == pytest.approx(270.0)
    # steps 44..725 of 1024 per revolution: 681 increments of 0.3516 degrees
    assert np.rad2deg(URG_04LX.angle_max_rad - URG_04LX.angle_min_rad) == pytest.approx(681 * 360 / 1024)
    # the URG-04LX sweeps its 682 beams in about 67 ms of its 100 ms revolution
    assert URG_04LX.sweep_duration_s == pytest.approx(0.0665, abs=5e-4)


def test_mount_matrix_round_trips_rpy():
    m = mount_matrix((0.1, 0.2, 0.3), (0.05, np.deg2rad(30), -0.4))
    assert matrix_rpy(m) == pytest.approx((0.05, np.deg2rad(30), -0.4))
    # a 30 degree downward pitch sends the x axis below the horizon
    assert m[2, 0] == pytest.approx(-0.5)


def test_rig_dict_round_trip():
    rig = atlas_2000()
    again = type(rig).from_dict(rig.to_dict())
    assert values_equal(rig, again)
    assert np.rad2deg(again.inclined.pitch_rad) == pytest.approx(30.0)


def test_a_rig_written_before_the_range_noise_model_takes_it_from_its_lasers_datasheet():
    d = atlas_2000().to_dict()
    for laser in ("horizontal", "inclined"):
        del d[laser]["spec"]["range_sigma_per_m"]
    d["horizontal"]["spec"]["range_sigma_m"] = 0.02          # what the file says still wins
    old = type(atlas_2000()).from_dict(d)
    assert old.horizontal.spec.range_sigma_per_m == 0.0025 and old.horizontal.spec.range_sigma_m == 0.02
    np.testing.assert_allclose(old.horizontal.spec.range_sigma(np.array([2.0, 20.0])), [0.02, 0.05])
    d["horizontal"]["spec"]["model"] = "someone's laser"        # unknown: the field's default, a constant noise
    assert type(atlas_2000()).from_dict(d).horizontal.spec.range_sigma_per_m == 0.0


def test_trajectory_interpolation_unwraps_yaw():
    t = Trajectory.planar(np.array([0, 10]), np.array([0.0, 1.0]), np.array([0.0, 0.0]), np.array([3.1, -3.1]))
    _, rpy = t.interpolate(np.array([5]))
    assert abs(np.cos(rpy[0, 2]) + 1) < 1e-3  # halfway across the +-pi seam, not through zero


def test_values_equal_sees_nan_and_dtype():
    a = np.array([1.0, np.nan])
    assert values_equal(a, a.copy())
    assert not values_equal(a, a.astype(np.float32))


def test_hand_written_rotations_equal_scipys():
    """rotation.py writes out what scipy's Rotation computes (it costs 0.43 s of import): the
    matrices, the inverse and the quaternions are the same, over random attitudes."""
    from scipy.spatial.transform import Rotation

    from navgis.model.rotation import matrix_rpy, rpy_matrices, rpy_quaternions

    rpy = np.random.default_rng(7).uniform([-3.1, -1.5, -3.1], [3.1, 1.5, 3.1], (500, 3))
    ref = Rotation.from_euler("xyz", rpy)
    assert np.abs(rpy_matrices(*rpy.T) - ref.as_matrix()).max() < 1e-12
    q, r = rpy_quaternions(rpy), ref.as_quat()
    same = np.minimum(np.abs(q - r).max(axis=1), np.abs(q + r).max(axis=1))   # q and -q: one rotation
    assert same.max() < 1e-12 and np.allclose(np.linalg.norm(q, axis=1), 1.0)
    assert np.abs(np.array([matrix_rpy(m) for m in ref.as_matrix()]) - rpy).max() < 1e-9
