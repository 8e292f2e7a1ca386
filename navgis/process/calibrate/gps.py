"""The GPS antenna's lever arm (x, y in base_link) and the receiver's latency, from the fixes
against the localised trajectory.

Each fix is where the antenna was `latency` before it was stamped: the pose then, moved by the
lever arm turned with the car, then placed on the Earth by the survey's rotation and offset (fitted
with them). The receiver's error is not white: it wanders (first-order Gauss-Markov, the
georef.gps_bias_* settings), so the fit is generalised least squares with that covariance; treating
the fixes as independent would claim centimetres from a receiver that wanders by metres. A lever
arm shows where the car turns (it swings with the heading), a latency where the speed is high.
"""

from __future__ import annotations

import numpy as np

from ...model import Trajectory
from .estimate import Fit

NAMES = ("antenna x", "antenna y", "latency")
MAX_FIXES = 1500
OUTLIER_M = 5.0


def _model(x: np.ndarray, t: np.ndarray, traj_t: np.ndarray, traj_xy: np.ndarray, traj_yaw: np.ndarray,
           lever: np.ndarray) -> np.ndarray:
    """Fix positions (n, 2) for x = (gamma, tx, ty, d lever x, d lever y, latency)."""
    ts = t - x[5]
    px, py = np.interp(ts, traj_t, traj_xy[:, 0]), np.interp(ts, traj_t, traj_xy[:, 1])
    yaw = np.interp(ts, traj_t, traj_yaw)
    lx, ly = lever[0] + x[3], lever[1] + x[4]
    ax = px + np.cos(yaw) * lx - np.sin(yaw) * ly
    ay = py + np.sin(yaw) * lx + np.cos(yaw) * ly
    c, s = np.cos(x[0]), np.sin(x[0])
    return np.column_stack([c * ax - s * ay + x[1], s * ax + c * ay + x[2]])


def calibrate_gps(trajectory: Trajectory, stamp_ns: np.ndarray, en: np.ndarray, lever_m: np.ndarray,
                  latency_s: float, bias_sigma_m: float, bias_tau_s: float,
                  prior_sigma: tuple[float, float] = (0.3, 0.1)) -> tuple[Fit, int] | None:
    """The change (d lever x, d lever y, d latency) and how many fixes it used; None with too few."""
    t0 = trajectory.stamp_ns[0]
    traj_t = (trajectory.stamp_ns - t0) * 1e-9
    t = (stamp_ns - t0) * 1e-9
    inside = (t - latency_s > traj_t[0] + 0.5) & (t - latency_s < traj_t[-1] - 0.5)
    t, en = t[inside], en[inside]
    if len(t) > MAX_FIXES:
        pick = np.linspace(0, len(t) - 1, MAX_FIXES).round().astype(int)
        t, en = t[pick], en[pick]
    if len(t) < 10:
        return None
    xy, yaw = trajectory.xyz_m[:, :2], np.unwrap(trajectory.yaw_rad)
    x = np.zeros(6)
    x[5] = latency_s
    x[:3] = _rigid_start(_model(x, t, traj_t, xy, yaw, lever_m), en)
    keep = np.ones(len(t), bool)
    prior_info = np.diag([0, 0, 0, 1 / prior_sigma[0] ** 2, 1 / prior_sigma[0] ** 2, 1 / prior_sigma[1] ** 2])
    for it in range(6):
        r = (_model(x, t, traj_t, xy, yaw, lever_m) - en)
        if it < 3:  # outliers (multipath, a jump): gone before the covariance is built
            keep = np.linalg.norm(r - np.median(r[keep], axis=0), axis=1) < OUTLIER_M
        tk = t[keep]
        white = max(1.4826 * float(np.median(np.abs(np.diff(r[keep], axis=0)))) / np.sqrt(2), 0.05)
        cov = bias_sigma_m ** 2 * np.exp(-np.abs(tk[:, None] - tk[None, :]) / bias_tau_s) + white ** 2 * np.eye(len(tk))
        chol = np.linalg.cholesky(cov)
        jac = np.zeros((len(tk), 2, 6))
        for k in range(6):
            e = np.zeros(6)
            e[k] = 1e-4
            jac[:, :, k] = (_model(x + e, tk, traj_t, xy, yaw, lever_m) - _model(x - e, tk, traj_t, xy, yaw, lever_m)) / 2e-4
        # East and north wander independently with the same covariance: whiten each.
        h = prior_info.copy()
        g = prior_info @ (x - np.r_[0, 0, 0, 0, 0, latency_s])
        for axis in range(2):
            jw = np.linalg.solve(chol, jac[:, axis, :])
            rw = np.linalg.solve(chol, r[keep, axis])
            h += jw.T @ jw
            g += jw.T @ rw
        step = -np.linalg.solve(h + 1e-9 * np.eye(6), g)
        x = x + step
        if np.all(np.abs(step[3:]) < 1e-4):
            break
    cov_x = np.linalg.inv(h + 1e-9 * np.eye(6))
    change = np.array([x[3], x[4], x[5] - latency_s])
    return Fit(change, cov_x[3:, 3:], (white,), (int(keep.sum()),)), int(keep.sum())


def _rigid_start(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """gamma, tx, ty of the 2D rotation about the origin and shift that best take a onto b (Kabsch)."""
    ca, cb = a.mean(0), b.mean(0)
    m = (b - cb).T @ (a - ca)
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    r = u @ np.diag([1.0, d]) @ vt
    t = cb - r @ ca
    return np.array([np.arctan2(r[1, 0], r[0, 0]), t[0], t[1]])
