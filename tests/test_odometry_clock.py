"""A pose odometry whose clock is off the laser's, and one whose messages come late: the offset read
from the matched turning, and a late value's jump counted once."""

from dataclasses import replace

import numpy as np
import pytest

from navgis.model import PoseOdometry
from navgis.process.odometry_clock import fit_clock, shifted


def _turning(t: np.ndarray) -> np.ndarray:
    """A robot's yaw turning left and right at up to 40 degrees a second, as an office robot does."""
    return 0.7 * np.sin(0.9 * t) + 0.25 * np.sin(2.3 * t + 1.0)


def _odometry(t: np.ndarray, yaw: np.ndarray) -> PoseOdometry:
    z = np.zeros(len(t))
    return PoseOdometry((t * 1e9).astype(np.int64), z, z, yaw, z, z)


@pytest.mark.parametrize("ahead_s", [0.1, 0.0, -0.06])
def test_the_offset_is_read_from_the_turning_through_late_values_and_bad_matches(ahead_s):
    rng = np.random.default_rng(4)
    scans = np.arange(0.0, 120.0, 0.2)                          # a 5 Hz laser, as MIT CSAIL's
    matched = _turning(scans) + rng.normal(0, np.deg2rad(0.3), len(scans))
    bad = rng.random(len(scans)) < 0.03                         # a few matches 20 degrees off
    matched[bad] += np.deg2rad(20.0)
    t = np.arange(0.0, 120.0, 0.05)                             # 20 Hz odometry, `ahead_s` ahead of the laser
    yaw = _turning(t + ahead_s)
    for a in range(7, len(t), 30):                              # late: a value held for 0.4 s now and then
        yaw[a:a + 8] = yaw[a - 1]
    fit = fit_clock((scans * 1e9).astype(np.int64), matched, _odometry(t, yaw))
    assert fit is not None and fit.pairs > 500
    assert fit.offset_s == pytest.approx(-ahead_s, abs=0.011)
    if ahead_s:
        assert fit.gain > 0.15     # the pipeline localises again above 0.1
    else:
        assert fit.gain < 0.05


def test_no_offset_is_claimed_for_a_robot_that_never_turns():
    t = np.arange(0.0, 30.0, 0.1)
    assert fit_clock((t * 1e9).astype(np.int64), np.zeros(len(t)), _odometry(t, np.zeros(len(t)))) is None
    assert fit_clock((t[:5] * 1e9).astype(np.int64), _turning(t[:5]), _odometry(t, _turning(t))) is None


def test_shifted_odometry_is_the_same_records_restamped():
    t = np.arange(0.0, 3.0, 0.5)
    odo = _odometry(t, _turning(t))
    moved = shifted(odo, -0.1)
    assert np.array_equal(moved.stamp_ns - odo.stamp_ns, np.full(len(t), 100_000_000))
    assert np.array_equal(moved.yaw_rad, odo.yaw_rad)


def test_the_localiser_finds_an_odometry_clock_running_ahead_and_says_so():
    """The truth as another robot's odometry, stamped 0.1 s early: a first pass reads the offset,
    the survey is localised again with it, and a given offset is used as given."""
    from navgis import pipeline
    from navgis.config import load_config
    from navgis.sim.simulate import SimOptions, simulate

    survey, truth = simulate(SimOptions(scene="ramp", seed=3, duration_s=40.0))   # a 180-degree turn
    tt = truth.trajectory
    n = len(tt)
    ahead = PoseOdometry(tt.stamp_ns - 100_000_000, tt.xyz_m[:, 0], tt.xyz_m[:, 1], np.unwrap(tt.rpy_rad[:, 2]),
                         np.zeros(n), np.zeros(n))
    s = replace(survey, odometry=None, pose_odometry=ahead)
    said: list[str] = []
    seen: list[float] = []
    pipeline.localise(s, load_config(None, []), *s.time_span_ns(), lambda stage, f: seen.append(f), said.append)
    assert any("clock is 0.10 s ahead of the laser's" in w for w in said), said
    # the two passes share one bar: it never goes back, and is full once, at the end
    assert seen and all(b >= a for a, b in zip(seen, seen[1:])) and seen[-1] == 1.0 and seen.count(1.0) <= 2
    assert any(0.4 < f < 0.6 for f in seen)
    said.clear()
    pipeline.localise(s, load_config(None, ["localisation.pose_odometry_time_offset_s=-0.1"]), *s.time_span_ns(), None,
                      said.append)
    assert not any("clock" in w for w in said)


def test_a_late_odometry_value_is_counted_once():
    """Odometry recorded with each scan that repeats its last value for four scans in every twelve
    (late messages), then jumps: the jump is measured from where the value first came, so the
    driving the scans already matched is not added again."""
    from navgis.process.dead_reckoning import from_pose_odometry
    from navgis.process.scanmatch.matcher import MatcherSettings, front_end
    from navgis.sim.simulate import SimOptions, simulate

    survey, truth = simulate(SimOptions(scene="plaza", seed=3, duration_s=20.0))
    scans = survey.horizontal
    xyz, rpy = truth.trajectory.interpolate(scans.stamp_ns)
    x, y, yaw = xyz[:, 0].copy(), xyz[:, 1].copy(), np.unwrap(rpy[:, 2])
    for a in range(4, len(x), 12):
        x[a:a + 4], y[a:a + 4], yaw[a:a + 4] = x[a - 1], y[a - 1], yaw[a - 1]
    n = len(x)
    odo = from_pose_odometry(PoseOdometry(scans.stamp_ns, x, y, yaw, np.zeros(n), np.zeros(n)), 40.0)
    c, s = np.cos(-rpy[0, 2]), np.sin(-rpy[0, 2])
    d = xyz[:, :2] - xyz[0, :2]
    true_xy = np.column_stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]])
    worst = {}
    for anchor in (False, True):
        fe = front_end(scans, survey.rig.horizontal, odo, MatcherSettings(stale_anchor=anchor, leash=False))
        worst[anchor] = float(np.hypot(*(np.diff(fe.poses[:, :2], axis=0) - np.diff(true_xy, axis=0)).T).max())
    assert worst[True] <= 0.03          # 0.013 m measured
    assert worst[False] > 0.04          # 0.064 m: the jumps counted twice
