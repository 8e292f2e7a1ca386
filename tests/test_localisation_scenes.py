"""Localisation ATE on every simulated scene, with and without odometry (slow; run by `make bench`).

The issue asks ATE RMSE <= 5 cm over >= 100 m on every scene. ATE here is as the TUM benchmark and
evo define it, after the best SE(2) alignment; as placed (the first scan's pose taken as the
truth's) the margin is wider, because the first metres' error stays in the frame
(`tests/benchmarks/eval_scenes.py` gives both over more seeds).
"""

import numpy as np
import pytest

from navgis.evaluate import se2_ate
from navgis.process.dead_reckoning import dead_reckon
from navgis.process.scanmatch.matcher import GroundInputs
from navgis.process.scanmatch.offline import localise_offline
from navgis.sim.simulate import SimOptions, simulate


@pytest.mark.slow
@pytest.mark.parametrize("scene,laps", [("plaza", 1), ("ramp", 2), ("open", 1)])
def test_every_scene_within_five_centimetres(scene, laps):
    survey, truth = simulate(SimOptions(scene=scene, seed=0, laps=laps))
    h, tt = survey.horizontal, truth.trajectory
    assert tt.length_m() >= 100.0
    odo = dead_reckon(survey.odometry, survey.rig.wheelbase_m, 40.0, int(h.stamp_ns[0]), int(h.stamp_ns[-1]))
    for prior in (None, odo):
        r = localise_offline(h, survey.rig.horizontal, prior, ground=GroundInputs(survey.inclined, survey.rig.inclined))
        p, _ = r.trajectory.interpolate(tt.stamp_ns)
        placed = float(np.sqrt(np.mean(np.sum((p[:, :2] - tt.xyz_m[:, :2]) ** 2, axis=1))))
        assert se2_ate(p[:, :2], tt.xyz_m[:, :2]) <= 0.05, (scene, prior is not None)
        assert placed <= 0.06, (scene, prior is not None)


@pytest.mark.slow
def test_intel_log_against_its_corrected_trajectory(shared_data):
    """Real data (CARMEN, raw odometry): the Intel Research Lab's 45 minutes, 1-degree scans.

    Measured: odometry alone 24 m, scan matching with loop closures 0.091 m (after an SE(2)
    alignment, as the SLAM benchmarks score it; 0.08-0.17 over twelve start offsets), 0.188 m
    without them, with each scan's own FLASER odometry (with the ODOM lines, which the logger's
    bursty stamps misplace: 0.115-0.15 and 0.82-0.90 m). The bounds leave room for the chaos of
    one changed float, not for a map that tears."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent / "benchmarks"))
    from eval_intel import evaluate

    rows, at, ref, *_ = evaluate(shared_data / "carmen")
    ate = {name: se2_ate(p[at, :2], ref[:, :2]) for name, p, _, _ in rows}
    odometry, no_loops, loops = ate.values()
    assert loops <= 0.2 and no_loops <= 1.0, ate
    assert loops < no_loops < odometry / 5, ate
