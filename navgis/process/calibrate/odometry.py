"""Wheel odometry's scale and steering bias, from the localised trajectory.

Over each second, the distance the wheels report (divided by the scale) must equal the distance
the scan-matched trajectory moved, and the bicycle model's turn, v tan(steering - bias) / L, must
equal its turn. Straight stretches give the scale, turns of both hands the bias.
"""

from __future__ import annotations

import numpy as np

from ...model import Trajectory, WheelOdometry
from .estimate import MIN_BLOCKS, Fit, fit_map

NAMES = ("odometry scale", "steering bias")
PRIOR_SIGMA = np.array([0.05, np.deg2rad(2.0)])
WINDOW_S = 1.0
SCALE_FLOOR = 0.001


def calibrate_odometry(odometry: WheelOdometry, wheelbase_m: float, trajectory: Trajectory) -> Fit | None:
    """The change (d scale, d bias rad) from the odometry as given; None without a second of overlap."""
    t_o = odometry.stamp_ns
    lo, hi = max(t_o[0], trajectory.stamp_ns[0]), min(t_o[-1], trajectory.stamp_ns[-1])
    if hi - lo < 2 * WINDOW_S * 1e9:
        return None
    edges = np.arange(lo, hi, int(WINDOW_S * 1e9))
    xy = trajectory.xyz_m[:, :2]
    yaw = np.unwrap(trajectory.yaw_rad)
    t_t = trajectory.stamp_ns
    # The trajectory's path length and turn per window (40 Hz poses: the chord sum is the arc).
    seg = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    dist = np.diff(np.interp(edges, t_t, seg))
    turn = np.diff(np.interp(edges, t_t, yaw))
    v = odometry.speed_mps.astype(np.float64)[:-1]
    steer = odometry.steering_rad.astype(np.float64)[:-1]
    dt = np.diff(t_o) * 1e-9
    which = np.searchsorted(edges, t_o[:-1], side="right") - 1
    keep = (which >= 0) & (which < len(edges) - 1)
    which, v, steer, dt = which[keep], v[keep], steer[keep], dt[keep]
    moving = np.bincount(which, v * dt, len(edges) - 1) > 0.05
    block = np.arange(len(edges) - 1)

    def cues(x: np.ndarray) -> list[np.ndarray]:
        speed = v / (1.0 + x[0])
        d_odo = np.bincount(which, speed * dt, len(edges) - 1)
        w_odo = np.bincount(which, speed * np.tan(steer - x[1]) / wheelbase_m * dt, len(edges) - 1)
        return [(d_odo - dist)[moving], (w_odo - turn)[moving]]

    fit = fit_map(cues, [block[moving], block[moving]], PRIOR_SIGMA, floors=(0.002, np.deg2rad(0.05)),
                  steps=np.array([1e-4, 1e-5]), min_residuals=MIN_BLOCKS)
    # The trajectory is planar: on a slope it is the drive's horizontal projection (0.3 % short on an
    # 8 % ramp) while the wheels measure along the ground, so its scale is not known better than this.
    cov = fit.cov.copy()
    cov[0, 0] += SCALE_FLOOR ** 2
    return Fit(fit.x, cov, fit.sigma_data, fit.counts)
