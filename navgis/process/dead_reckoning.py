"""Dead reckoning from wheel odometry with the kinematic bicycle model.

The thesis's eq. 3.2-3.7 print cos(phi) twice in dx; this integrates the correct model exactly
over each interval (a circular arc at constant speed and steering).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..model import PoseOdometry, Trajectory, WheelOdometry

# Quality of a dead-reckoned pose falls with distance travelled: after QUALITY_HALF_M metres it is
# 0.5 (odometry alone drifts without bound; the scan matcher will give a real figure).
QUALITY_HALF_M = 25.0


def integrate_bicycle(speed: np.ndarray, steering: np.ndarray, dt: np.ndarray, wheelbase_m: float,
                      x0: float = 0.0, y0: float = 0.0, yaw0: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses after each interval: yaw' = v tan(delta) / L, position along the arc (exact)."""
    w = speed * np.tan(steering) / wheelbase_m
    dyaw = w * dt
    yaw = yaw0 + np.concatenate([[0.0], np.cumsum(dyaw)])
    ds = speed * dt
    y_a, y_b = yaw[:-1], yaw[1:]
    straight = np.abs(dyaw) < 1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(straight, 0.0, ds / np.where(straight, 1.0, dyaw))
        dx = np.where(straight, ds * np.cos(y_a), r * (np.sin(y_b) - np.sin(y_a)))
        dy = np.where(straight, ds * np.sin(y_a), -r * (np.cos(y_b) - np.cos(y_a)))
    x = x0 + np.concatenate([[0.0], np.cumsum(dx)])
    y = y0 + np.concatenate([[0.0], np.cumsum(dy)])
    return x, y, yaw


def dead_reckon(odometry: WheelOdometry | None, wheelbase_m: float, rate_hz: float = 40.0,
                start_ns: int | None = None, end_ns: int | None = None) -> Trajectory:
    """base_link poses from odometry, resampled at `rate_hz`, the first pose at the local origin."""
    if odometry is None or len(odometry) < 2:
        raise InputError("dead reckoning needs wheel odometry, and this survey has none "
                         "(the scan-matching localiser works without it)")
    t = odometry.stamp_ns
    if np.any(np.diff(t) <= 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        raise InputError(f"odometry: time does not increase at record {k} ({t[k - 1]} -> {t[k]} ns)")
    speed = odometry.speed_mps.astype(np.float64)
    steer = odometry.steering_rad.astype(np.float64)
    if not (np.all(np.isfinite(speed)) and np.all(np.isfinite(steer))):
        k = int(np.flatnonzero(~(np.isfinite(speed) & np.isfinite(steer)))[0])
        raise InputError(f"odometry: record {k} has a non-finite speed or steering angle")
    dt = np.diff(t) * 1e-9
    x, y, yaw = integrate_bicycle(speed[:-1], steer[:-1], dt, wheelbase_m)
    return _resampled_local(t, x, y, yaw, rate_hz, start_ns, end_ns, "dead-reckoning")


def _resampled_local(t: np.ndarray, x: np.ndarray, y: np.ndarray, yaw: np.ndarray, rate_hz: float,
                     start_ns: int | None, end_ns: int | None, source: str, keep_own: bool = False) -> Trajectory:
    """Poses resampled at `rate_hz` and re-expressed in the frame of the first output pose; with
    `keep_own`, the records' own times are kept too, so the poses there are the records exactly."""
    t0 = int(t[0]) if start_ns is None else int(start_ns)
    t1 = int(t[-1]) if end_ns is None else int(end_ns)
    out_t = output_times(t, t0, t1, int(round(1e9 / rate_hz)))
    if keep_own:
        out_t = np.union1d(out_t, t[(t >= t0) & (t <= t1)])
    rel, tk = (out_t - t[0]).astype(np.float64), (t - t[0]).astype(np.float64)
    xs, ys, yaws = (np.interp(rel, tk, a) for a in (x, y, yaw))
    c, s = np.cos(-yaws[0]), np.sin(-yaws[0])
    dx, dy = xs - xs[0], ys - ys[0]
    lx, ly = c * dx - s * dy, s * dx + c * dy
    dist = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(lx), np.diff(ly)))])
    return Trajectory.planar(out_t, lx, ly, yaws - yaws[0], QUALITY_HALF_M / (QUALITY_HALF_M + dist), source)


GAP_NS = 2_000_000_000   # odometry silent this long: no poses are made up in between
MAX_POSES = 20_000_000    # 139 h at 40 Hz: beyond it the clock, not the survey, is what is long


def output_times(t: np.ndarray, t0: int, t1: int, step_ns: int) -> np.ndarray:
    """The `step_ns` grid from t0 to t1 where the odometry runs, and only the two ends of a gap.

    A uniform grid over the whole span allocated by the clock, not by the data: a forward jump
    of a day made 3.5 M poses, a wrapped 32-bit stamp a 1.25 TiB array. With no gap this is
    exactly np.arange(t0, t1 + 1, step_ns)."""
    knots = np.concatenate([[min(t0, int(t[0]))], t[(t >= t0) & (t <= t1)], [max(t1, int(t[-1]))]]).astype(np.int64)
    knots = np.clip(knots, t0, t1)
    gaps = np.flatnonzero(np.diff(knots) > GAP_NS)
    starts = np.concatenate([[knots[0]], knots[gaps + 1]])
    ends = np.concatenate([knots[gaps], [knots[-1]]])
    first = (starts - t0 + step_ns - 1) // step_ns   # the grid index at or after each start
    last = (ends - t0) // step_ns
    count = int(np.sum(np.maximum(last - first + 1, 0)))
    if count > MAX_POSES:
        raise InputError(f"odometry: {count:,} poses at this rate over {(t1 - t0) * 1e-9:,.0f} s of data; the "
                         "clock is likely broken (a wrapped or jumping timestamp)")
    parts = [t0 + step_ns * np.arange(a, b + 1, dtype=np.int64) for a, b in zip(first, last) if b >= a]
    parts += [starts[1:], ends[:-1]]   # each gap's two ends, so the poses either side of it are kept
    return np.unique(np.concatenate(parts))


def from_pose_odometry(odometry: PoseOdometry, rate_hz: float = 40.0, start_ns: int | None = None,
                       end_ns: int | None = None) -> Trajectory:
    """base_link poses from integrated odometry poses, re-expressed relative to the first pose."""
    t = odometry.stamp_ns
    if len(t) < 2:
        raise InputError("odometry: fewer than two poses")
    keep = np.concatenate([[True], np.diff(t) > 0])  # equal stamps: keep the first
    t = t[keep]
    x, y, yaw = odometry.x_m[keep], odometry.y_m[keep], np.unwrap(odometry.yaw_rad[keep])
    # Pose odometry is often recorded with each scan (CARMEN's FLASER fields, a bag's tf at the scan):
    # its own times are kept, so the matcher's prior at those scans is the record, not a blend of two
    # grid poses. On the Intel log, whose scans come in bursts 1 ms apart, the grid's blend turned
    # neighbouring scans' priors by up to 20 degrees the robot never turned.
    return _resampled_local(t, x, y, yaw, rate_hz, start_ns, end_ns, "odometry poses", keep_own=True)
