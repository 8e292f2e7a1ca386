"""Localisation on the real CARMEN logs as `navgis localise` runs them (the defaults): the logs whose
clocks are broken (Freiburg campus: all zero; the Infinite Corridor: negative, then a stuck 32-bit
value), a log with its odometry only in the FLASER lines (MIT CSAIL), and good odometry kept good."""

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
    # 0.041 +- 0.037 m with the turn search (0.053 +- 0.107 before); over three voxel sizes 0.041-0.049
    assert aces["navgis (defaults)"]["trans_m"] <= 0.055 and aces["navgis (defaults)"]["trans_std_m"] <= 0.1
    assert aces["navgis (defaults)"]["rot_deg"] <= 0.45
    csail = {r["method"]: r for r in eval_carmen.evaluate_log("csail", shared_data / "carmen")}
    # 0.39 m with the turn search (2.2 m before, raw odometry 8.7); over three voxel sizes 0.31-0.54
    assert csail["navgis (defaults)"]["ate_m"] <= 0.8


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
