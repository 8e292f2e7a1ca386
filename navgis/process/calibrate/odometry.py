"""Wheel odometry's scale and steering bias, from the localised trajectory.

Over each second, the distance the wheels report (divided by the scale) must equal the distance
the scan-matched trajectory moved, and the bicycle model's turn, v tan(steering - bias) / L, must
equal its turn. Straight stretches give the scale, turns of both hands the bias.
"""

from __future__ import annotations

import numpy as np

from ...model import Trajectory, WheelOdometry
from .estimate import MIN_BLOCKS, Fit, fit_map

NAMES = ("odometry scale", "steering bias", "odometry time offset")
PRIOR_SIGMA = np.array([0.05, np.deg2rad(2.0), 0.05])
WINDOW_S = 1.0
SCALE_FLOOR = 0.001


def calibrate_odometry(odometry: WheelOdometry, wheelbase_m: float, trajectory: Trajectory) -> Fit | None:
    """The change (d scale, d bias rad, d clock s) from the odometry as given; None without enough overlap."""
    t_o = odometry.stamp_ns
    lo, hi = max(t_o[0], trajectory.stamp_ns[0]) + int(0.5e9), min(t_o[-1], trajectory.stamp_ns[-1]) - int(0.5e9)
    if hi - lo < 2 * WINDOW_S * 1e9:
        return None
    base = trajectory.stamp_ns[0]
    edges = (np.arange(lo, hi, int(WINDOW_S * 1e9)) - base) * 1e-9
    xy = trajectory.xyz_m[:, :2]
    t_t = (trajectory.stamp_ns - base) * 1e-9
    # The trajectory's path length and turn per window (40 Hz poses: the chord sum is the arc).
    seg = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    dist = np.diff(np.interp(edges, t_t, seg))
    turn = np.diff(np.interp(edges, t_t, np.unwrap(trajectory.yaw_rad)))
    v = odometry.speed_mps.astype(np.float64)[:-1]
    steer = odometry.steering_rad.astype(np.float64)[:-1]
    dt = np.diff(t_o) * 1e-9
    t_od = (t_o - base) * 1e-9
    moving = dist > 0.05
    block = np.arange(len(dist))

    def cues(x: np.ndarray) -> list[np.ndarray]:
        # Cumulative distance and turn, read at the window edges on the odometry's corrected clock:
        # smooth in the clock offset, where counting records per window would step.
        speed = v / (1.0 + x[0])
        d_cum = np.concatenate([[0.0], np.cumsum(speed * dt)])
        w_cum = np.concatenate([[0.0], np.cumsum(speed * np.tan(steer - x[1]) / wheelbase_m * dt)])
        at = edges - x[2]
        d_odo, w_odo = np.diff(np.interp(at, t_od, d_cum)), np.diff(np.interp(at, t_od, w_cum))
        return [(d_odo - dist)[moving], (w_odo - turn)[moving]]

    fit = fit_map(cues, [block[moving], block[moving]], PRIOR_SIGMA, floors=(0.002, np.deg2rad(0.05)),
                  steps=np.array([1e-4, 1e-5, 1e-4]), min_residuals=MIN_BLOCKS)
    # The trajectory is planar: on a slope it is the drive's horizontal projection (0.3 % short on an
    # 8 % ramp) while the wheels measure along the ground, so its scale is not known better than this.
    cov = fit.cov.copy()
    cov[0, 0] += SCALE_FLOOR ** 2
    return Fit(fit.x, cov, fit.sigma_data, fit.counts)
