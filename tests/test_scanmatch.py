"""The hector-style scan matcher (a first front end; see the localisation issue for what is still open)."""

import numpy as np
import pytest

from navgis.errors import InputError
from navgis.model import LaserScans
from navgis.process.scanmatch.grid import GridLevel
from navgis.process.scanmatch.matcher import Mapper, MatcherSettings, localise, scan_xy
from navgis.sim.simulate import SimOptions, simulate


@pytest.fixture(scope="module")
def plaza60():
    return simulate(SimOptions(scene="plaza", seed=5, duration_s=60.0))


def _ate(traj, truth):
    tt = truth.trajectory
    p, _ = traj.interpolate(tt.stamp_ns)
    return float(np.sqrt(np.mean(np.sum((p[:, :2] - tt.xyz_m[:, :2]) ** 2, axis=1))))


def test_plaza_without_odometry_is_centimetre_accurate(plaza60):
    survey, truth = plaza60
    traj = localise(survey.horizontal, survey.rig.horizontal)  # constant-velocity prior only
    assert traj.length_m() > 45
    assert _ate(traj, truth) < 0.05  # dead reckoning on the same drive is off by metres
    assert traj.source == "scan matching" and np.all((traj.quality >= 0) & (traj.quality <= 1))


def test_relocalisation_from_start_errors(plaza60):
    """Match scans against a map built along the true path, starting 0.2 m / 5 degrees off."""
    survey, truth = plaza60
    scans, mount = survey.horizontal, survey.rig.horizontal
    tt = truth.trajectory
    pos, rpy = tt.interpolate(scans.stamp_ns)
    mapper = Mapper(MatcherSettings(), mount.mount[:2, 3])
    for i in range(0, 1200, 8):
        mapper.update(scan_xy(scans, mount, i), np.array([pos[i, 0], pos[i, 1], rpy[i, 2]]))
    rng = np.random.default_rng(0)
    ok = 0
    trials = range(100, 1200, 11)
    for i in trials:
        true = np.array([pos[i, 0], pos[i, 1], rpy[i, 2]])
        guess = true + np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), np.deg2rad(rng.uniform(-5, 5))])
        est, _, _ = mapper.match(scan_xy(scans, mount, i), guess)
        ok += np.hypot(*(est[:2] - true[:2])) < 0.03 and abs(est[2] - true[2]) < np.deg2rad(0.5)
    assert ok / len(trials) >= 0.95


def test_grid_grows_and_keeps_what_it_had():
    g = GridLevel(0.1, -1.0, -1.0, 1.0, 1.0)
    g.logodds[5, 7] = 3.0
    cell_x, cell_y = g.ox + 7.5 * g.res, g.oy + 5.5 * g.res
    g.ensure(-100.0, -3.0, 250.0, 2.0)
    j, i = int((cell_x - g.ox) / g.res), int((cell_y - g.oy) / g.res)
    assert g.logodds[i, j] == 3.0 and g.logodds.sum() == 3.0
    x0, y0, x1, y1 = g.bounds
    assert x0 <= -100 and x1 >= 250


def test_scans_with_nothing_valid_are_carried_by_the_prior_and_flagged(plaza60):
    survey, _ = plaza60
    h = survey.horizontal
    r = h.ranges_m.copy()
    r[300:340] = np.inf  # a second of blinded laser
    blind = LaserScans(h.sensor, h.spec, h.stamp_ns, r)
    traj = localise(blind, survey.rig.horizontal)
    assert np.all(traj.quality[300:340] == 0.0) and traj.quality[200] > 0


def test_no_laser_and_time_backwards_are_errors(plaza60):
    survey, _ = plaza60
    with pytest.raises(InputError, match="horizontal laser"):
        localise(None, survey.rig.horizontal)
    h = survey.horizontal
    stamps = h.stamp_ns.copy()
    stamps[50] = stamps[10]
    with pytest.raises(InputError, match="backwards at scan 50"):
        localise(LaserScans(h.sensor, h.spec, stamps, h.ranges_m), survey.rig.horizontal)


def test_pipeline_option_uses_the_matcher(short_sim):
    from navgis import pipeline
    from navgis.config import load_config

    survey, truth = short_sim
    result = pipeline.run(survey, load_config(None, ["localisation.method=scan-matching"]))
    assert result.trajectory.source.startswith("scan matching")
    assert _ate(result.trajectory, truth) < 0.05


def test_odometry_scale_and_steering_bias_are_learned_and_corrected(plaza60):
    """The simulator's wheel odometry reads 1 % long and steers 0.1 degree off; the front end
    learns both from the steps the laser fixed well: the scale, and the steering's turn per metre."""
    from navgis.process.dead_reckoning import dead_reckon
    from navgis.process.scanmatch.matcher import front_end

    survey, truth = plaza60
    h, opts = survey.horizontal, SimOptions()
    odo = dead_reckon(survey.odometry, survey.rig.wheelbase_m, 40.0, int(h.stamp_ns[0]), int(h.stamp_ns[-1]))
    fe = front_end(h, survey.rig.horizontal, odo, MatcherSettings(turn_bias_per_m=True))
    assert fe.prior_scale == pytest.approx(1 / opts.odometry_scale, abs=0.003)
    turn_bias = np.tan(np.deg2rad(opts.steering_bias_deg)) / survey.rig.wheelbase_m   # rad per metre
    assert fe.prior_turn_bias == pytest.approx(-turn_bias, rel=0.3)
    per_s = front_end(h, survey.rig.horizontal, odo)          # another robot's odometry: per second
    speed = truth.trajectory.length_m() / survey.duration_s
    assert per_s.prior_turn_bias == pytest.approx(-turn_bias * speed, rel=0.3)
    off = front_end(h, survey.rig.horizontal, odo, MatcherSettings(calibrate_prior=False))
    assert (off.prior_scale, off.prior_turn_bias) == (1.0, 0.0)


def test_a_turn_the_odometry_got_wrong_by_15_degrees_is_found_by_the_turn_search(plaza60):
    """Odometry at a fast turn can be off by 10-20 degrees (MIT CSAIL at 5 Hz): Gauss-Newton from
    there settles in a wrong minimum; the correlative turn search, sized by the turn, finds the
    scan's place."""
    survey, truth = plaza60
    scans, mount = survey.horizontal, survey.rig.horizontal
    pos, rpy = truth.trajectory.interpolate(scans.stamp_ns)
    mapper = Mapper(MatcherSettings(), mount.mount[:2, 3])
    for i in range(0, 1200, 8):
        mapper.update(scan_xy(scans, mount, i), np.array([pos[i, 0], pos[i, 1], rpy[i, 2]]))
    rng = np.random.default_rng(1)
    plain = searched = 0
    trials = range(100, 1200, 23)
    for i in trials:
        true = np.array([pos[i, 0], pos[i, 1], rpy[i, 2]])
        err = np.deg2rad(rng.uniform(12, 18)) * rng.choice([-1, 1])
        guess = true + np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), err])
        pts = scan_xy(scans, mount, i)
        est, H, _ = mapper.match(pts, guess)
        plain += np.hypot(*(est[:2] - true[:2])) < 0.03 and abs(est[2] - true[2]) < np.deg2rad(0.5)
        est, _ = mapper.turn_search(pts, guess, est, H, turn=2 * abs(err))  # a turn twice the error
        searched += np.hypot(*(est[:2] - true[:2])) < 0.03 and abs(est[2] - true[2]) < np.deg2rad(0.5)
    assert searched / len(trials) >= 0.9
    assert plain / len(trials) <= 0.2   # the case is hard: without the search most trials fail


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_a_ray_leaves_its_last_cells_uncarved_when_told(backend):
    from navgis.process.scanmatch.backend import kernels

    k = kernels(backend)
    cut = {}
    for short in (np.zeros(0, dtype=np.int64), np.array([3], dtype=np.int64)):
        g = GridLevel(0.1, -1.0, -1.0, 3.0, 1.0)
        k.update_map(g.logodds, g.prob, g.stamp, 1, g.ox, g.oy, g.res, np.array([[2.05, 0.05]]), 0.0, 0.0, 0.0,
                     0.05, 0.05, -0.4, 0.9, 50.0, 1, 0, short)
        row = g.logodds[int((0.05 - g.oy) / g.res)]
        cut[len(short)] = np.flatnonzero(row < 0)
    whole, shortened = cut[0], cut[1]
    assert len(whole) == 20 and np.array_equal(shortened, whole[:-3])   # the ray's last three cells kept
    assert g.logodds[int((0.05 - g.oy) / g.res), int((2.05 - g.ox) / g.res)] > 0   # and its return marked


def _wall_offset_mm(uncarved: float, seed: int) -> float:
    """Drive 20 m along a wall 3 m to the left, its ranges as noisy as the UTM-30LX's, and return how
    far outwards the finest map draws the wall 22-38 m from the start: seen only at grazing angles."""
    from navgis.model.laser import UTM_30LX

    rng = np.random.default_rng(seed)
    m = Mapper(MatcherSettings(uncarved_sigmas=uncarved, range_noise=(UTM_30LX.range_sigma_m, UTM_30LX.range_sigma_per_m)),
               np.zeros(2))
    a = UTM_30LX.angles_rad
    r = np.full(len(a), np.inf)
    up = np.sin(a) > 0.01
    r[up] = 3.0 / np.sin(a[up])
    ok = r < 30.0
    for x in np.arange(0.0, 20.0, 0.4):
        rr = r[ok] + rng.normal(0.0, 1.0, ok.sum()) * UTM_30LX.range_sigma(r[ok])
        m.update(np.column_stack([rr * np.cos(a[ok]), rr * np.sin(a[ok])]), np.array([x, 0.0, 0.0]))
    g = m.levels[-1]
    xs = g.ox + (np.arange(g.prob.shape[1]) + 0.5) * g.res
    ys = g.oy + (np.arange(g.prob.shape[0]) + 0.5) * g.res
    rows, cols = (ys > 2.5) & (ys < 3.5), (xs > 22.0) & (xs < 38.0)
    w = np.clip(g.prob[np.ix_(rows, cols)].astype(np.float64) - 0.5, 0.0, None)
    have = w.sum(axis=0) > 0
    return float(((w * ys[rows, None]).sum(axis=0)[have] / w.sum(axis=0)[have]).mean() - 3.0) * 1000.0


def test_a_far_wall_seen_at_grazing_angles_is_not_pushed_away_by_its_own_noise():
    # Rays that overshoot a wall by their noise carve its near face, and far ahead, where every ray
    # meets it at a grazing angle, the wall drifts away from the car (what turned the campus's blocks
    # 0.7 degrees per 100 m). Leaving each ray's last sigmas uncarved takes some of that out (what
    # is left, 10 mm, is not this: it shrinks only slowly with more sigmas left, 8 mm at five).
    for seed in range(3):
        carved = _wall_offset_mm(0.0, seed)
        kept = _wall_offset_mm(MatcherSettings.uncarved_sigmas, seed)
        assert carved > 10.0 and kept < carved - 1.5
