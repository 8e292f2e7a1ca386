"""How well a trajectory's scans agree with each other: the share of each keyframe's points that
land on occupied cells of the map the other keyframes make (even keyframes in the odd ones' map
and the other way round, so that no scan meets its own points).

Locally any trajectory looks consistent (scan matching drifts smoothly); where the survey passes a
place again, a drifted trajectory draws its walls twice and the share drops. It is how the
localiser tells which of two hypotheses, the scan matching's or the odometry's, to keep: on the
simulated scenes the scan matching scores as the truth does (plaza 0.978 against 0.979) and the
odometry 0.68; on the Freiburg campus log, whose odometry is already corrected, the odometry
scores 0.744 and the scan matching, 2.4 m off, 0.705.
"""

from __future__ import annotations

import numpy as np

from .matcher import FrontEnd, Mapper, MatcherSettings


def map_consistency(fe: FrontEnd, key_poses: np.ndarray, sensor_xy: np.ndarray, cell_m: float = 0.1,
                    every: int = 3) -> float:
    """Mean share of keyframe points on occupied cells of the other parity's map (0..1)."""
    keys = np.arange(len(fe.key_index))
    if len(keys) < 4:
        return float("nan")
    ms = MatcherSettings(resolutions_m=(cell_m,))
    maps = []
    for parity in (0, 1):
        m = Mapper(ms, sensor_xy, centre=(float(key_poses[0, 0]), float(key_poses[0, 1])))
        for k in keys[parity::2]:
            m.update(fe.key_points[k].astype(np.float64), key_poses[k])
        maps.append(m.levels[0])
    shares = []
    for k in keys[::every]:
        g = maps[1 - k % 2]
        x, y, th = key_poses[k]
        pts = fe.key_points[k].astype(np.float64)
        c, s = np.cos(th), np.sin(th)
        j = np.floor((x + c * pts[:, 0] - s * pts[:, 1] - g.ox) / g.res).astype(np.int64)
        i = np.floor((y + s * pts[:, 0] + c * pts[:, 1] - g.oy) / g.res).astype(np.int64)
        ok = (i >= 0) & (j >= 0) & (i < g.prob.shape[0]) & (j < g.prob.shape[1])
        shares.append(float(np.mean(g.prob[i[ok], j[ok]] > 0.6)) if ok.any() else 0.0)
    return float(np.mean(shares))
