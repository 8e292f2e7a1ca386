"""Localisation on the real CARMEN logs as `navgis localise` runs them (the defaults): the logs whose
clocks are broken (Freiburg campus: all zero; the Infinite Corridor: negative, then a stuck 32-bit
value), a log with its odometry only in the FLASER lines (MIT CSAIL), and good odometry kept good."""

import re
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "benchmarks"))


@pytest.mark.slow
@pytest.mark.parametrize("log", ["freiburg", "corridor"])
def test_broken_clocks_are_localised_end_to_end_within_15_cm_of_the_corrected_odometry(shared_data, log):
    import eval_carmen

    rows = {r["method"]: r for r in eval_carmen.evaluate_log(log, shared_data / "carmen")}
    assert any("rebuilt from the file's order" in w for w in rows["navgis (defaults)"]["warnings"])
    assert rows["navgis (defaults)"]["ate_m"] <= 0.15
    assert rows["navgis, no loop closure"]["ate_m"] <= 0.15


@pytest.mark.slow
def test_aces_and_csail_keep_the_scan_matching_and_stay_where_they_were(shared_data):
    import eval_carmen

    aces = {r["method"]: r for r in eval_carmen.evaluate_log("aces", shared_data / "carmen")}
    # 0.045 +- 0.051 m, 0.41 degrees (0.053 +- 0.107 before the turn search); over twelve start
    # offsets 0.039-0.049 m, 0.37-0.43 degrees (eval_carmen_offsets.py)
    assert aces["navgis (defaults)"]["trans_m"] <= 0.055 and aces["navgis (defaults)"]["trans_std_m"] <= 0.1
    assert aces["navgis (defaults)"]["rot_deg"] <= 0.45
    csail = {r["method"]: r for r in eval_carmen.evaluate_log("csail", shared_data / "carmen")}
    # 0.117 m with its odometry's clock read, late values counted once and the gate widened with the
    # turn (0.39 before, 2.2 before the turn search, raw odometry 8.7); over twelve start offsets
    # 0.11-0.35 (eval_carmen_offsets.py)
    assert csail["navgis (defaults)"]["ate_m"] <= 0.4
    clock = [re.search(r"clock is ([0-9.]+) s ahead", w) for w in csail["navgis (defaults)"]["warnings"]]
    assert any(m and 0.07 <= float(m.group(1)) <= 0.16 for m in clock)   # 0.10-0.13 s


@pytest.mark.slow
def test_intel_takes_each_scans_own_odometry_and_its_yaw_holds(shared_data):
    """The Intel logger stamps scans in bursts (a third of its intervals under a quarter of the
    median): the ODOM lines, placed between scans by those stamps, turned the priors by up to 20
    degrees the robot never turned, and the yaw RMSE was 3.7 degrees."""
    import eval_carmen

    intel = {r["method"]: r for r in eval_carmen.evaluate_log("intel", shared_data / "carmen")}
    best = intel["navgis (defaults)"]
    assert any("FLASER lines' odometry fields" in w for w in best["warnings"])
    assert not any("clock is" in w for w in best["warnings"])
    assert best["yaw_rmse_deg"] <= 1.3      # 0.99 (twelve start offsets: 0.81-1.12)
    assert best["ate_m"] <= 0.2             # 0.091 (0.077-0.174)


def test_near_perfect_odometry_is_never_made_worse(short_sim):
    """The truth as the odometry (a survey whose odometry is already good): the localisation ends
    within 5 cm of it, whatever the scan matching alone would have done."""
    from dataclasses import replace

    from navgis import pipeline
    from navgis.config import NavgisConfig
    from navgis.model import PoseOdometry

    survey, truth = short_sim
    tt = truth.trajectory
    yaw = tt.rpy_rad[:, 2]
    n = len(tt)
    perfect = PoseOdometry(tt.stamp_ns, tt.xyz_m[:, 0], tt.xyz_m[:, 1], yaw, np.zeros(n), np.zeros(n))
    s = replace(survey, odometry=None, pose_odometry=perfect)
    t0, t1 = s.time_span_ns()
    tr = pipeline.localise(s, NavgisConfig(), t0, t1)
    p, _ = tr.interpolate(tt.stamp_ns)
    assert np.sqrt(np.mean(np.sum((p[:, :2] - tt.xyz_m[:, :2]) ** 2, axis=1))) <= 0.05


def test_a_ramp_seen_from_afar_gets_the_second_ground_pass():
    """The truth as odometry on the ramp scene (seed 3, 40 s): the horizontal laser sees the ramp
    from 5-8 m, before the inclined one reaches it, so the first pass flags only 14 beams a scan as
    ground and called the survey level; the match slid 0.5 m along it and the result ended 0.44 m
    off. The inclined laser saw the ground rise by a metre, and that now earns the second pass:
    0.17 m. (Not yet the 5 cm a near-perfect prior should keep: see the localisation issue.)"""
    from dataclasses import replace

    from navgis import pipeline
    from navgis.config import NavgisConfig
    from navgis.model import PoseOdometry
    from navgis.sim.simulate import SimOptions, simulate

    survey, truth = simulate(SimOptions(scene="ramp", seed=3, duration_s=40.0))
    tt = truth.trajectory
    n = len(tt)
    perfect = PoseOdometry(tt.stamp_ns, tt.xyz_m[:, 0], tt.xyz_m[:, 1], np.unwrap(tt.rpy_rad[:, 2]), np.zeros(n),
                           np.zeros(n))
    s = replace(survey, odometry=None, pose_odometry=perfect)
    tr = pipeline.localise(s, NavgisConfig(), *s.time_span_ns())
    p, _ = tr.interpolate(tt.stamp_ns)
    assert np.sqrt(np.mean(np.sum((p[:, :2] - tt.xyz_m[:, :2]) ** 2, axis=1))) <= 0.25


def test_bad_odometry_never_replaces_good_scan_matching(short_sim):
    """The other side of the choice: odometry 5 % long and turning 2 degrees a second too much is
    seen to disagree with the scans, and the scan matching stays."""
    from navgis.process.dead_reckoning import from_pose_odometry
    from navgis.model import PoseOdometry
    from navgis.process.scanmatch.consistency import map_consistency
    from navgis.process.scanmatch.offline import OfflineSettings, localise_offline

    survey, truth = short_sim
    tt = truth.trajectory
    n = len(tt)
    odo = from_pose_odometry(PoseOdometry(tt.stamp_ns, tt.xyz_m[:, 0], tt.xyz_m[:, 1], tt.rpy_rad[:, 2], np.zeros(n),
                                          np.zeros(n)), 40.0)
    # a wrong odometry: 5 % long and turning 2 degrees a second too much
    t = (odo.stamp_ns - odo.stamp_ns[0]) * 1e-9
    wrong = from_pose_odometry(PoseOdometry(odo.stamp_ns, odo.xyz_m[:, 0] * 1.05, odo.xyz_m[:, 1] * 1.05,
                                            odo.rpy_rad[:, 2] + np.deg2rad(2.0) * t, np.zeros(len(t)),
                                            np.zeros(len(t))), 40.0)
    for prior, keeps in ((odo, None), (wrong, False)):
        r = localise_offline(survey.horizontal, survey.rig.horizontal, prior, None, OfflineSettings())
        assert r.report["consistency_scan_matching"] > 0.9
        if keeps is False:   # bad odometry: the scans disagree along it, and scan matching stays
            assert not r.report.get("kept_odometry", False)
            assert r.report["consistency_odometry"] < r.report["consistency_scan_matching"] - 0.05
