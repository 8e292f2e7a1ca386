"""Odometry as information along the track (matcher._AlongTrack) and in heading (matcher._Heading):
a match that something moving holds back, or turns, cannot leave good wheel odometry behind.

The constructed case is the one real office logs show: a corridor, with little along its length,
and a person walking ahead of the car at its speed, the only thing across the beams. The match
keeps the car where the person says (still), the wheels say 1 m/s.
"""

import numpy as np
import pytest

from navgis.model import UTM_30LX, LaserMount, LaserScans, Trajectory
from navgis.process.scanmatch.matcher import MatcherSettings, _AlongTrack, _Heading, front_end

RATE_HZ = 40.0
SPEED = 1.0


def _cast(origin_x: float, person_x: float | None) -> np.ndarray:
    """UTM-30LX ranges from (origin_x, 0) looking along +x: corridor walls at y = +-1.5 with a door
    recess 1 m wide and 0.5 m deep every 6 m, the person a 0.5 m wide plate across it at person_x."""
    a = UTM_30LX.angles_rad
    c, s = np.cos(a), np.sin(a)
    r = np.full(len(a), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for wall, recess in ((1.5, 2.0), (-1.5, -2.0)):
            t = wall / s
            x = origin_x + t * c
            door = np.mod(x, 6.0) < 1.0
            t_back = recess / s
            x_back = origin_x + t_back * c
            back = door & (np.floor(x_back / 6.0) == np.floor(x / 6.0)) & (np.mod(x_back, 6.0) < 1.0)
            hit = np.where(door, np.where(back, t_back, np.inf), t)
            r = np.where((t > 0) & np.isfinite(hit), np.minimum(r, hit), r)
        if person_x is not None:
            t = (person_x - origin_x) / c
            y = t * s
            r = np.where((t > 0) & (np.abs(y) < 0.25), np.minimum(r, t), r)
    r[r > UTM_30LX.range_max_m] = np.inf
    return r.astype(np.float32)


def _corridor(seconds: float = 60.0, person_s: float = 30.0):
    """The car drives the corridor at 1 m/s; for the first `person_s` a person walks 6 m ahead."""
    n = int(seconds * RATE_HZ)
    t = np.arange(n) / RATE_HZ
    x = SPEED * t
    stamps = (t * 1e9).astype(np.int64) + 1_000_000_000
    spec = UTM_30LX
    scans = LaserScans("horizontal", spec, stamps,
                       np.stack([_cast(xi, xi + 6.0 if ti < person_s else None) for xi, ti in zip(x, t)]))
    mount = LaserMount("horizontal", spec, np.eye(4))
    zeros = np.zeros(n)
    odometry = Trajectory.planar(stamps, x, zeros, zeros, np.ones(n), "wheel odometry")
    return scans, mount, odometry, x


def test_a_person_walking_ahead_in_a_corridor_does_not_hold_the_car_back():
    """The doors every 6 m are all that says where along the corridor the car is, and the person
    ahead outvotes them; after 30 s the person steps into a room."""
    from navgis.process.scanmatch.offline import OfflineSettings, localise_offline

    scans, mount, odometry, x = _corridor()
    free = front_end(scans, mount, odometry, MatcherSettings(leash=False))
    lag_free = x[-1] - free.poses[-1, 0]
    assert lag_free > 2.0          # the case is hard: the person holds the plain match back by metres
    # (the odometry here is the truth, so the end's check would keep it whole: not what is tested)
    result = localise_offline(scans, mount, odometry, None, OfflineSettings(loop_closure=False, keep_better_odometry=False))
    lag_held = x[-1] - result.trajectory.xyz_m[-1, 0]
    assert not result.report["odometry_released"]
    assert abs(lag_held) < 0.5        # the leash allows 5 cm + 2 % of each 10 s: 0.25 m
    assert 0.0 < result.report["odometry_held_share"] < 0.2
    # the held stretch is flagged: its poses' quality is halved, in the app's track and the exports
    held = result.front.held_scans
    assert held.any() and result.trajectory.quality[held].max() <= 0.5 * result.front.quality[held].max() + 1e-6
    assert np.median(result.trajectory.quality[~held]) > np.median(result.trajectory.quality[held])


def test_wheels_that_are_wrong_everywhere_let_the_match_go_free():
    """Odometry 5 % long holds a good match on every scan; a wrong scale is everywhere, what holds a
    match back is local: with the odometry held on more than half the scans, the match runs free."""
    from navgis.process.dead_reckoning import dead_reckon
    from navgis.process.scanmatch.offline import OfflineSettings, localise_offline
    from navgis.sim.simulate import SimOptions, simulate

    survey, truth = simulate(SimOptions(scene="plaza", seed=0, duration_s=40.0, odometry_scale=1.05))
    h = survey.horizontal
    odo = dead_reckon(survey.odometry, survey.rig.wheelbase_m, 40.0, int(h.stamp_ns[0]), int(h.stamp_ns[-1]))
    result = localise_offline(h, survey.rig.horizontal, odo, None, OfflineSettings(loop_closure=False))
    assert result.report["odometry_released"] and result.report["odometry_held_share"] > 0.5
    tt = truth.trajectory
    p, _ = result.trajectory.interpolate(tt.stamp_ns)
    assert np.sqrt(np.mean(np.sum((p[:, :2] - tt.xyz_m[:, :2]) ** 2, axis=1))) < 0.05


def test_the_leash_holds_what_it_says_and_lets_agreeing_steps_through():
    along = _AlongTrack(window_s=10.0, m=0.05, per_m=0.02)
    step = 0.025   # 1 m/s at 40 Hz
    fixes = [along.hold(int(k * 25e6), (step, 0.0), (step, 0.0)) for k in range(400)]
    assert fixes == [0.0] * 400 and along.held == 0
    # a match that runs 50 % ahead: held to 5 cm + 2 % of the window's distance, no more
    along = _AlongTrack(window_s=10.0, m=0.05, per_m=0.02)
    total = 0.0
    for k in range(400):
        total += 1.5 * step + along.hold(int(k * 25e6), (step, 0.0), (1.5 * step, 0.0))
    odometry = 400 * step
    assert total - odometry <= (0.05 + 0.02 * 10.0) * (400 * 25e6 / 10e9 + 1)
    assert along.held > 0
    # standing still there is no track to hold a match along
    still = _AlongTrack(window_s=10.0, m=0.05, per_m=0.02)
    assert still.hold(0, (0.0, 0.0), (0.3, 0.0)) == 0.0


@pytest.mark.parametrize("sideways", [0.2, -0.2])
def test_the_leash_leaves_the_cross_track_to_the_match(sideways):
    """Only progress along the odometry's step is held: its heading drifts, the match's does not."""
    along = _AlongTrack(window_s=10.0, m=0.05, per_m=0.02)
    assert along.hold(0, (0.025, 0.0), (0.025, sideways)) == 0.0


def test_the_config_holds_the_rig_s_own_wheels_and_not_another_robot_s_pose_odometry(short_sim):
    """localisation.odometry_distance_error: unset, 2 % for speed-and-steering odometry and off for
    pose odometry (the CARMEN robots'); a number sets it; 0 turns it off."""
    import dataclasses

    from navgis import pipeline
    from navgis.config import load_config

    survey, _ = short_sim
    assert survey.odometry is not None
    default = pipeline.matcher_settings(survey, load_config(None))
    assert default.leash and default.leash_per_m == pytest.approx(0.02)
    wider = pipeline.matcher_settings(survey, load_config(None, ["localisation.odometry_distance_error=0.05"]))
    assert wider.leash and wider.leash_per_m == pytest.approx(0.05)
    off = pipeline.matcher_settings(survey, load_config(None, ["localisation.odometry_distance_error=0"]))
    assert not off.leash
    foreign = dataclasses.replace(survey, odometry=None)
    assert not pipeline.matcher_settings(foreign, load_config(None)).leash


def test_the_heading_leash_holds_a_turn_the_wheels_did_not_make_and_lets_their_turns_through():
    dt_ns = int(25e6)   # 40 Hz
    agree = _Heading(window_s=10.0, rad=0.035, per_rad=0.1)
    turn = np.deg2rad(90.0) / 200   # a 90-degree turn over 5 s, both agree
    assert [agree.hold(k * dt_ns, turn, turn) for k in range(200)] == [0.0] * 200 and agree.held == 0
    # the wheels go straight, the match turns 15 degrees in a second: held to 2 degrees
    held = _Heading(window_s=10.0, rad=0.035, per_rad=0.1)
    heading = 0.0
    for k in range(40):
        step = np.deg2rad(15.0) / 40
        heading += step + held.hold(k * dt_ns, 0.0, step)
    assert np.rad2deg(heading) == pytest.approx(2.0, abs=0.01) and held.held > 0
    # in a turn the budget grows by a tenth of it: a 90-degree turn may read 9 degrees more
    wide = _Heading(window_s=10.0, rad=0.035, per_rad=0.1)
    heading = 0.0
    for k in range(200):
        heading += 1.2 * turn + wide.hold(k * dt_ns, turn, 1.2 * turn)
    assert np.rad2deg(heading) == pytest.approx(90.0 + 2.0 + 9.0, abs=0.05)


def test_the_config_holds_the_heading_of_the_rig_s_own_wheels_only(short_sim):
    """localisation.odometry_heading_error_deg: unset, 2 degrees for speed-and-steering odometry and
    off without it; a number sets it; 0 turns it off."""
    import dataclasses

    from navgis import pipeline
    from navgis.config import load_config

    survey, _ = short_sim
    default = pipeline.matcher_settings(survey, load_config(None))
    assert default.heading_leash and np.rad2deg(default.heading_leash_rad) == pytest.approx(2.0, abs=0.01)
    wider = pipeline.matcher_settings(survey, load_config(None, ["localisation.odometry_heading_error_deg=5"]))
    assert wider.heading_leash and np.rad2deg(wider.heading_leash_rad) == pytest.approx(5.0)
    assert not pipeline.matcher_settings(survey, load_config(None, ["localisation.odometry_heading_error_deg=0"])).heading_leash
    assert not pipeline.matcher_settings(dataclasses.replace(survey, odometry=None), load_config(None)).heading_leash


def test_a_ramp_that_tips_the_level_laser_onto_the_ground_does_not_turn_the_car():
    """Random patch 27 (seed 27): as the car tips down a 12 % ramp, the level laser meets the ground
    ahead and the match turned 15 degrees in a second while the wheels went straight (96 cm ATE)."""
    from navgis import pipeline
    from navgis.config import load_config
    from navgis.evaluate import se2_ate
    from navgis.sim.simulate import SimOptions, simulate

    survey, truth = simulate(SimOptions(scene="random-27", seed=27, sensor_effects=True))
    t0, t1 = survey.time_span_ns()
    tt = truth.trajectory
    ate = {}
    for deg in ("2", "0"):
        tr = pipeline.localise(survey, load_config(None, [f"localisation.odometry_heading_error_deg={deg}"]), t0, t1)
        p, _ = tr.interpolate(tt.stamp_ns)
        ate[deg] = se2_ate(p[:, :2], tt.xyz_m[:, :2])
    # Without the hold the match turns (0.6-1.0 m); with it, 0.11-0.36 m, as chaotic in what the
    # front end does elsewhere (0.16 m carving each ray to its return, 0.15, 0.36 and 0.11 m leaving
    # two, three and four sigmas uncarved): the hold's own effect is what is barred here.
    assert ate["2"] < 0.6 * ate["0"] and ate["0"] > 0.5
