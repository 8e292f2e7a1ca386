"""The localisation back end: pose graph, loop closures, GPS priors, the ground filter."""

import numpy as np
import pytest

from navgis.evaluate import se2_ate
from navgis.process.scanmatch.matcher import front_end
from navgis.process.scanmatch.offline import OfflineSettings, _first_scan_in_map, localise_offline
from navgis.process.scanmatch.pose_graph import Edge, GpsPriors, compose, optimise, relative
from navgis.sim.simulate import SimOptions, simulate


def _square_loop(n_side: int = 20, step: float = 0.5) -> np.ndarray:
    poses = [np.zeros(3)]
    for k in range(4 * n_side - 1):
        turn = np.pi / 2 if (k + 1) % n_side == 0 else 0.0
        poses.append(compose(poses[-1], np.array([step, 0.0, turn])))
    return np.array(poses)


def _chain(truth: np.ndarray, rng, drift_rad: float) -> tuple[list[Edge], np.ndarray]:
    """Odometry-like edges with a steady heading drift, and the drifted dead-reckoned poses."""
    edges, est = [], [truth[0]]
    for k in range(len(truth) - 1):
        d = relative(truth[k], truth[k + 1]) + np.array([rng.normal(0, 0.002), rng.normal(0, 0.002), drift_rad])
        edges.append(Edge(k, k + 1, tuple(d), (0.01, 0.01, 0.005), "match"))
        est.append(compose(est[-1], d))
    return edges, np.array(est)


def test_a_loop_closure_pulls_a_drifted_square_back_and_a_wrong_one_is_shrugged_off():
    rng = np.random.default_rng(1)
    truth = _square_loop()
    edges, drifted = _chain(truth, rng, drift_rad=0.004)
    end = len(truth) - 1
    before = np.sqrt(np.mean(np.sum((drifted[:, :2] - truth[:, :2]) ** 2, axis=1)))
    closure = Edge(end, 0, tuple(relative(truth[end], truth[0])), (0.02, 0.02, 0.005), "loop")
    wrong = Edge(30, 70, tuple(relative(truth[30], truth[70]) + np.array([3.0, -2.0, 0.5])), (0.02, 0.02, 0.005), "loop")
    fixed = optimise(drifted, edges + [closure, wrong]).poses
    after = np.sqrt(np.mean(np.sum((fixed[:, :2] - truth[:, :2]) ** 2, axis=1)))
    assert before > 0.5  # 0.23 degrees per step of heading drift bends a 40 m square by a metre
    assert after < 0.1 * before
    np.testing.assert_allclose(fixed[0], truth[0], atol=1e-6)  # the local frame stays on the first pose


def test_gps_priors_place_the_frame_and_hold_a_degenerate_stretch():
    rng = np.random.default_rng(2)
    truth = _square_loop()
    edges, _ = _chain(truth, rng, drift_rad=0.0)
    # Steps 10-30 say nothing along the drive (a corridor): only GPS can fix where the car went.
    for k in range(10, 30):
        e = edges[k]
        edges[k] = Edge(e.i, e.j, (e.d[0] * 0.7, e.d[1], e.d[2]), (5.0, 0.01, 0.005), "match")
    start = np.array(truth)
    start[11:, :2] += 3.0
    gamma, east, north = np.deg2rad(30.0), 500.0, -200.0
    c, s = np.cos(gamma), np.sin(gamma)
    k = np.arange(0, len(truth) - 1)
    en = truth[k, :2] @ np.array([[c, s], [-s, c]]) + np.array([east, north]) + rng.normal(0, 0.5, (len(k), 2))
    gps = GpsPriors(k, np.zeros(len(k)), en, 0.5, np.zeros(2))
    result = optimise(start, edges, gps, max_nfev=200)
    assert abs(np.rad2deg(result.frame[0]) - 30.0) < 1.5  # 3 sigma for 0.5 m fixes over a 10 m square
    assert np.hypot(result.frame[1] - east, result.frame[2] - north) < 0.5
    err = np.hypot(*(result.poses[:, :2] - truth[:, :2]).T)
    assert np.sqrt(np.mean(err ** 2)) < 0.4 and err[30] < 1.0
    alone = optimise(start, edges).poses  # without the fixes the corridor stretch stays 30 % (3 m) short
    assert np.hypot(*(alone[30, :2] - truth[30, :2])) > 2.0


@pytest.fixture(scope="module")
def plaza_full():
    return simulate(SimOptions(scene="plaza", seed=3))


def _aligned(traj, truth) -> float:
    p, _ = traj.interpolate(truth.trajectory.stamp_ns)
    return se2_ate(p[:, :2], truth.trajectory.xyz_m[:, :2])


def _ate(traj, truth) -> float:
    tt = truth.trajectory
    p, _ = traj.interpolate(tt.stamp_ns)
    return float(np.sqrt(np.mean(np.sum((p[:, :2] - tt.xyz_m[:, :2]) ** 2, axis=1))))


def test_plaza_loop_closes_with_closures_that_agree_with_the_truth(plaza_full):
    survey, truth = plaza_full
    assert truth.trajectory.length_m() > 95
    r = localise_offline(survey.horizontal, survey.rig.horizontal)
    assert r.closures >= 1 and r.report["loop_closures_consistent"] == r.closures
    assert _ate(r.trajectory, truth) < 0.05
    # the closures do not bend the shape (aligned: as placed, they also move the start, which the
    # front end's first scan fixes; four seeds, 0.012-0.014 m with closures against 0.013-0.015)
    assert _aligned(r.trajectory, truth) <= _aligned(r.front.trajectory(), truth) + 0.005
    assert "loop closures" in r.trajectory.source


def test_ground_filter_flags_ground_hits_and_not_obstacles():
    """Horizontal returns on the ramp and the bank are flagged from the inclined laser's relief map."""
    from navgis.model.rotation import rpy_matrices
    from navgis.process.accumulate import accumulate
    from navgis.process.scanmatch.ground import ReliefMap
    from navgis.sim.scene import SCENES

    survey, truth = simulate(SimOptions(scene="ramp", seed=0, people=False))
    tt = truth.trajectory
    planar = type(tt).planar(tt.stamp_ns, tt.xyz_m[:, 0], tt.xyz_m[:, 1], tt.yaw_rad)  # as the matcher places it
    relief = ReliefMap(0.2)
    relief.insert(accumulate(survey.inclined, survey.rig.inclined, planar, 0.1, 5.6).xyz_m)
    scene = SCENES["ramp"]()
    h, m = survey.horizontal, survey.rig.horizontal
    pos, rpy = tt.interpolate(h.stamp_ns)
    rot = rpy_matrices(rpy[:, 0], rpy[:, 1], rpy[:, 2])
    a = h.spec.angles_rad
    flagged, on_ground, both = np.zeros(2), 0, np.zeros(2)
    for i in range(len(h) // 2, len(h), 40):  # the return leg: the outgoing one swept the bank
        r = h.ranges_m[i].astype(float)
        ok = np.isfinite(r)
        local = np.column_stack([r[ok] * np.cos(a[ok]), r[ok] * np.sin(a[ok]), np.zeros(ok.sum())])
        base = local @ m.mount[:3, :3].T + m.mount[:3, 3]
        true_xyz = base @ rot[i].T + pos[i]
        ground_z = scene.ground(true_xyz[:, 0] + scene.path[0][0], true_xyz[:, 1] + scene.path[0][1])
        hit_ground = np.abs(true_xyz[:, 2] - ground_z) < 0.08
        c, s_ = np.cos(rpy[i, 2]), np.sin(rpy[i, 2])
        wxy = np.column_stack([pos[i, 0] + c * base[:, 0] - s_ * base[:, 1], pos[i, 1] + s_ * base[:, 0] + c * base[:, 1]])
        on_ground += hit_ground.sum()
        for k, min_seen in enumerate((9, 7)):  # all of the 3x3 seen, or the matcher's default
            f = relief.flat(wxy, 0.3, min_seen)
            flagged[k] += f.sum()
            both[k] += (f & hit_ground).sum()
    precision, recall = both / flagged, both / on_ground
    print(f"flagged {flagged}, precision {precision.round(3)}, recall {recall.round(3)}")
    assert on_ground > 0.3 * flagged.max() and flagged.min() > 0
    assert (precision > 0.98).all()      # what is flagged did hit the ground, not a post or a wall
    assert recall[0] > 0.6 and recall[1] > recall[0] + 0.02  # the default catches more of it


def test_offline_settings_switch_parts_off(plaza_full):
    survey, _ = plaza_full
    r = localise_offline(survey.horizontal, survey.rig.horizontal, settings=OfflineSettings(loop_closure=False))
    assert r.closures == 0 and "loop closures" not in r.trajectory.source


def test_ramp_is_matched_again_with_the_whole_surveys_relief_and_level_ground_is_not():
    """The level laser meets the ramp 13 m ahead, where the inclined laser has not yet looked: a
    second pass, with the relief the first pass placed, leaves those returns out from the start."""
    from navgis.process.scanmatch.matcher import GroundInputs

    survey, truth = simulate(SimOptions(scene="ramp", seed=0))
    h, m = survey.horizontal, survey.rig.horizontal
    g = GroundInputs(survey.inclined, survey.rig.inclined)
    one = localise_offline(h, m, ground=g, settings=OfflineSettings(ground_passes=1))
    two = localise_offline(h, m, ground=g)
    assert one.report["passes"] == 1 and two.report["passes"] == 2
    assert two.front.ground_beams.mean() > one.front.ground_beams.mean()  # more ground found where it was not yet seen
    print(f"ramp ATE one pass {_ate(one.trajectory, truth):.3f} m, two {_ate(two.trajectory, truth):.3f} m")
    assert _ate(two.trajectory, truth) < 0.75 * _ate(one.trajectory, truth)
    assert _ate(two.trajectory, truth) < 0.15


def test_level_ground_takes_one_pass(plaza_full):
    from navgis.process.scanmatch.matcher import GroundInputs

    survey, _ = plaza_full
    r = localise_offline(survey.horizontal, survey.rig.horizontal, ground=GroundInputs(survey.inclined, survey.rig.inclined))
    assert r.report["passes"] == 1 and r.report["ground_beams_left_out"] < 30


def test_the_first_scan_is_found_again_in_the_final_map(plaza_full):
    """The frame is the first scan's: matched again at the end against the keyframes around it,
    it moves the whole trajectory by one translation, and it finds where the frame's origin lies
    in the map the survey built."""
    survey, truth = plaza_full
    h, m = survey.horizontal, survey.rig.horizontal
    plain = localise_offline(h, m, settings=OfflineSettings(reanchor=False))
    moved = localise_offline(h, m)
    assert moved.report["reanchored"] and not plain.report["reanchored"]
    shift = moved.trajectory.xyz_m[:, :2] - plain.trajectory.xyz_m[:, :2]
    assert np.ptp(shift, axis=0).max() < 1e-9 and 0.002 < np.hypot(*shift[0]) < 0.1  # one translation, of cm
    np.testing.assert_array_equal(moved.trajectory.yaw_rad, plain.trajectory.yaw_rad)
    print(f"ATE as placed {_ate(plain.trajectory, truth):.4f} -> {_ate(moved.trajectory, truth):.4f} m")
    # Two front ends started 27 cm apart build maps 27 cm apart; the first scan is found in each
    # where its start was, to a centimetre (what both share, the cell quantisation's bias, cancels).
    st = OfflineSettings()
    found = []
    for start in ((0.12, -0.08, 0.0), (-0.10, 0.07, 0.0)):
        fe = front_end(h, m, settings=st.matcher, start=start)
        found.append(_first_scan_in_map(fe, fe.poses, m.mount[:2, 3], st))
    assert found[0] is not None and found[1] is not None
    assert np.hypot(found[0][0] - found[1][0] - 0.22, found[0][1] - found[1][1] + 0.15) < 0.01


def test_a_wide_search_finds_a_revisit_metres_off_and_keeps_it_only_where_two_agree(plaza_full):
    """A campus block brings the front end back metres from where it began: the wide round searches
    as far as the path between the visits could have drifted, and keeps what two closures agree on."""
    from dataclasses import replace

    from navgis.process.scanmatch.loop_closure import LoopSettings, find_loop_closures

    survey, _ = plaza_full
    fe = front_end(survey.horizontal, survey.rig.horizontal)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(fe.poses[:, :2], axis=0).T))])
    drift = np.column_stack([2.5 * s / s[-1], -1.0 * s / s[-1], np.zeros_like(s)])   # 2.7 m off by the lap's end
    drifted = replace(fe, poses=fe.poses + drift)
    ls = LoopSettings(wide_after_m=20.0, drift_per_m=0.05)
    sensor = survey.rig.horizontal.mount[:2, 3]
    assert find_loop_closures(drifted, sensor, ls=ls) == []          # the usual window is 0.8 m
    wide = find_loop_closures(drifted, sensor, ls=ls, wide=True)
    assert len(wide) >= 2
    kp = drifted.poses[drifted.key_index]
    for a, b, rel, hit in wide:
        want = -(drift[drifted.key_index[b], :2] - drift[drifted.key_index[a], :2])
        np.testing.assert_allclose(compose(kp[a], rel)[:2] - kp[b, :2], want, atol=0.12)
        assert hit >= ls.min_hit_ratio
    assert find_loop_closures(drifted, sensor, ls=replace(ls, agree_m=0.0), wide=True) == []


def test_the_gps_misfit_of_a_track_grows_when_it_is_bent_and_not_with_outliers():
    from navgis.process.scanmatch.loop_closure import LoopSettings
    from navgis.process.scanmatch.offline import _gps_misfit_m

    rng = np.random.default_rng(4)
    truth = np.column_stack([np.linspace(0, 200, 201), np.zeros(201), np.zeros(201)])
    k = np.arange(0, 200, 2)
    en = truth[k, :2] @ np.array([[0.6, 0.8], [-0.8, 0.6]]) + (50.0, -20.0) + rng.normal(0, 0.8, (len(k), 2))
    en[::17] += 20.0   # outliers
    fixes = GpsPriors(k, np.zeros(len(k)), en, 2.5, np.zeros(2))
    bent = truth.copy()
    bent[100:, 1] = np.linspace(0, 10.0, 101)   # a false closure 10 m off, bending the second half
    straight, wrong = _gps_misfit_m(truth, fixes), _gps_misfit_m(bent, fixes)
    margin = 10 * LoopSettings().gps_worse_m   # what the wide round tolerates, ten times over
    assert wrong > straight + margin
    # each outlier counts as 3 sigma whatever the track (truncated), so it neither hides a bend nor
    # makes one: without them the straight track fits to the receiver's noise
    clean = GpsPriors(k[1::2], np.zeros(len(k[1::2])), en[1::2] - np.where(np.arange(len(k))[1::2, None] % 17 == 0, 20.0, 0.0),
                      2.5, np.zeros(2))
    assert _gps_misfit_m(truth, clean) < 1.3 < _gps_misfit_m(bent, clean) - margin


def _room_seen_from(pose: np.ndarray, max_range_m: float = 29.0) -> np.ndarray:
    """The walls of an empty 44 x 44 m square (x -17..27, y -22..22) every 5 cm, as a laser at `pose`
    sees them (in its frame, within range): every wall is more than 20 m from the middle."""
    t = np.arange(-22.0, 22.0, 0.05)
    walls = np.concatenate([np.column_stack([t + 5.0, np.full_like(t, -22.0)]), np.column_stack([t + 5.0, np.full_like(t, 22.0)]),
                            np.column_stack([np.full_like(t, -17.0), t]), np.column_stack([np.full_like(t, 27.0), t])])
    d = walls - pose[:2]
    d = d[np.hypot(*d.T) <= max_range_m]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]]).astype(np.float32)


def test_a_loop_closure_submap_holds_walls_beyond_20_m():
    """A revisit found in a submap of walls 22 m from the path (a campus walkway's facades), as the
    wide round draws it: as large as its keyframes' returns reach. Cut at 20 m, as the narrow
    rounds' are, there is nothing left to match against."""
    from navgis.process.scanmatch.loop_closure import LoopSettings, match_in_submap
    from navgis.process.scanmatch.matcher import MatcherSettings

    old = np.column_stack([np.arange(0.0, 10.5, 0.5), np.zeros(21), np.zeros(21)])
    truth = np.array([5.3, 0.2, 0.01])
    scan = _room_seen_from(truth)
    args = ([_room_seen_from(p) for p in old], old, scan, np.array([5.0, 0.0, 0.0]), np.zeros(2), MatcherSettings(),
            LoopSettings())
    found = match_in_submap(*args, centre=old[10], half_m=None)
    assert found is not None
    assert np.hypot(*(found[0][:2] - truth[:2])) < 0.05 and abs(found[0][2] - truth[2]) < 0.003   # the finest cell
    assert match_in_submap(*args, centre=old[10]) is None
