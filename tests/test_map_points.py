"""What a keyframe puts into the map: surfaces filled between beams, and nothing that moved."""

import numpy as np

from navgis.model import LaserScans
from navgis.process.scanmatch.map_points import BeamLookup, fill_surfaces, kept_joins, to_world
from navgis.process.scanmatch.matcher import GroundInputs, MatcherSettings, front_end


def _wall_and_post():
    """Returns of a wall at y = 25 m seen from the origin, then a post 3 m away in front of it."""
    a = np.deg2rad(np.arange(60.0, 120.0, 0.25))
    r = 25.0 / np.sin(a)
    pts = np.column_stack([r * np.cos(a), r * np.sin(a)])
    post = np.array([[0.0, 3.0], [0.01, 3.0]])
    return np.vstack([pts[:100], post, pts[100:]])


def test_a_far_wall_is_filled_and_a_depth_jump_is_not():
    pts = _wall_and_post()
    filled = fill_surfaces(pts, 0.6, 0.05)
    extra = filled[len(pts):]
    # at 25 m the beams are 11-13 cm apart along the wall: every gap is filled to 5 cm or finer
    assert len(extra) > len(pts)
    on_wall = extra[np.abs(extra[:, 1] - 25.0) < 1e-6]
    assert len(on_wall) == len(extra)              # nothing between the wall and the post 22 m nearer
    xs = np.sort(np.concatenate([pts[np.abs(pts[:, 1] - 25.0) < 1e-6, 0], on_wall[:, 0]]))
    gaps = np.diff(xs)
    assert gaps.max() < 0.7 and np.sort(gaps)[-2] < 0.06  # the only wide gap is the one the post hides


def test_no_fill_across_returns_that_were_left_out():
    pts = _wall_and_post()[:50]
    joins = np.ones(len(pts) - 1, dtype=bool)
    joins[20] = False                              # points 20 and 21: a ground return between them was dropped
    a = fill_surfaces(pts, 0.6, 0.05)
    b = fill_surfaces(pts, 0.6, 0.05, joins)
    lo, hi = sorted((pts[20, 0], pts[21, 0]))
    assert ((a[len(pts):, 0] > lo) & (a[len(pts):, 0] < hi)).any()
    assert not ((b[len(pts):, 0] > lo) & (b[len(pts):, 0] < hi)).any()
    assert len(b) == len(a) - int(((a[len(pts):, 0] > lo) & (a[len(pts):, 0] < hi)).sum())


def test_kept_joins_break_where_a_point_goes():
    joins = np.array([True, True, True, False, True])
    keep = np.array([True, True, False, True, True, True])
    assert kept_joins(joins, keep).tolist() == [True, False, False, True]


def test_a_place_the_beams_now_pass_is_seen_through_and_a_wall_is_not():
    a = np.linspace(-np.pi * 0.75, np.pi * 0.75, 1081)
    directions = np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])
    lookup = BeamLookup(directions, np.array([0.5, 0.0]))
    ranges = np.full(1081, 10.0, dtype=np.float32)   # a circular wall 10 m round the sensor
    ranges[:40] = np.inf                              # no return behind on the right: free to the range
    ranges[600] = np.nan                              # a beam that saw nothing
    pose = (2.0, 1.0, 0.3)
    sensor = to_world(np.array([[0.5, 0.0]]), pose)[0]

    def at(rho, bearing):
        return sensor + rho * np.array([[np.cos(pose[2] + bearing), np.sin(pose[2] + bearing)]])

    assert lookup.seen_through(at(6.0, 0.2), pose, ranges, 0.15, 0.02)[0]        # a person who walked on
    assert not lookup.seen_through(at(10.0, 0.2), pose, ranges, 0.15, 0.02)[0]   # the wall itself
    assert not lookup.seen_through(at(9.9, 0.2), pose, ranges, 0.15, 0.02)[0]    # within the margin
    assert lookup.seen_through(at(20.0, a[20]), pose, ranges, 0.15, 0.02)[0]     # no return: free
    assert not lookup.seen_through(at(6.0, a[600]), pose, ranges, 0.15, 0.02)[0]  # unknown is not free
    assert not lookup.seen_through(at(6.0, np.pi), pose, ranges, 0.15, 0.02)[0]  # behind, outside the sweep


def test_people_stay_out_of_the_map_and_the_first_metres_hold(short_sim):
    """On the simulator's plaza (people walk through it), confirmation leaves points out, and it
    does so without costing accuracy; the map of a keyframe a later scan saw through is smaller."""
    survey, truth = short_sim
    h = survey.horizontal
    h = LaserScans(h.sensor, h.spec, h.stamp_ns[:1200], h.ranges_m[:1200])
    g = GroundInputs(survey.inclined, survey.rig.inclined)
    on = front_end(h, survey.rig.horizontal, settings=MatcherSettings(), ground=g)
    off = front_end(h, survey.rig.horizontal, settings=MatcherSettings(confirm_updates=False), ground=g)
    assert on.transient_points > 50 and off.transient_points == 0
    assert sum(map(len, on.key_points)) < sum(map(len, off.key_points))
    pos, _ = truth.trajectory.interpolate(h.stamp_ns)
    err = np.hypot(on.poses[:, 0] - pos[:, 0], on.poses[:, 1] - pos[:, 1])
    assert np.sqrt(np.mean(err ** 2)) < 0.04
