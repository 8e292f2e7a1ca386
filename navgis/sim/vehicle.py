"""The car: a kinematic bicycle (Ackermann) model following the scene's path by pure pursuit."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scene import Scene

RATE_HZ = 200.0


@dataclass(frozen=True, eq=False)
class TruePath:
    """Ground-truth motion in the scene frame at RATE_HZ (times in seconds from the start)."""

    t_s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    z: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray
    speed_mps: np.ndarray
    steering_rad: np.ndarray


def bicycle_step(x: float, y: float, yaw: float, v: float, delta: float, wheelbase: float, dt: float) -> tuple[float, float, float]:
    """Exact integration of the bicycle model over dt at constant speed and steering (a circular arc)."""
    w = v * np.tan(delta) / wheelbase
    if abs(w) < 1e-9:
        return x + v * dt * np.cos(yaw), y + v * dt * np.sin(yaw), yaw
    yaw1 = yaw + w * dt
    r = v / w
    return x + r * (np.sin(yaw1) - np.sin(yaw)), y - r * (np.cos(yaw1) - np.cos(yaw)), yaw1


def drive(scene: Scene, duration_s: float, wheelbase_m: float = 0.5, track_m: float = 0.4,
          cruise_mps: float = 1.0, lookahead_m: float = 1.0, max_steer_rad: float = np.deg2rad(30.0)) -> TruePath:
    path = scene.path
    seg = np.diff(path, axis=0)
    s_nodes = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))])
    dt = 1.0 / RATE_HZ
    n = int(duration_s * RATE_HZ) + 1
    x, y = path[0]
    yaw = float(np.arctan2(*(path[1] - path[0])[::-1]))
    v, delta = 0.0, 0.0
    out = np.zeros((n, 5))
    s_cur = 0.0
    for k in range(n):
        t = k * dt
        out[k] = (x, y, yaw, v, delta)
        # Progress along the path: nearest node ahead of the last one (the path never crosses itself nearby).
        win = np.searchsorted(s_nodes, [s_cur - 1.0, s_cur + 3.0])
        idx = np.arange(max(win[0], 0), min(win[1] + 1, len(path)))
        d2 = np.sum((path[idx] - (x, y)) ** 2, axis=1)
        s_cur = max(s_cur, float(s_nodes[idx[np.argmin(d2)]]))
        remaining = s_nodes[-1] - s_cur
        target_v = cruise_mps * min(1.0, t / 2.0) * min(1.0, remaining / 1.5)
        v += np.clip(target_v - v, -0.5 * dt, 0.5 * dt)  # 0.5 m/s^2 acceleration limit
        goal = np.array([np.interp(min(s_cur + lookahead_m, s_nodes[-1]), s_nodes, path[:, i]) for i in (0, 1)])
        alpha = np.arctan2(goal[1] - y, goal[0] - x) - yaw
        alpha = (alpha + np.pi) % (2 * np.pi) - np.pi
        want = np.arctan2(2.0 * wheelbase_m * np.sin(alpha), lookahead_m)
        delta += np.clip(np.clip(want, -max_steer_rad, max_steer_rad) - delta, -1.0 * dt, 1.0 * dt)  # 1 rad/s steering rate
        x, y, yaw = bicycle_step(x, y, yaw, v, delta, wheelbase_m, dt)
    t_s = np.arange(n) * dt
    xs, ys, yaws, vs, deltas = out.T
    yaws = np.unwrap(yaws)
    # Attitude from the ground under the four wheels (rear axle = base_link, front axle ahead).
    c, s = np.cos(yaws), np.sin(yaws)
    hl, ht = track_m / 2, wheelbase_m
    z_rl = scene.ground(xs - s * hl, ys + c * hl)
    z_rr = scene.ground(xs + s * hl, ys - c * hl)
    z_fl = scene.ground(xs + c * ht - s * hl, ys + s * ht + c * hl)
    z_fr = scene.ground(xs + c * ht + s * hl, ys + s * ht - c * hl)
    pitch = -np.arctan2((z_fl + z_fr) / 2 - (z_rl + z_rr) / 2, wheelbase_m)
    roll = np.arctan2((z_rl + z_fl) / 2 - (z_rr + z_fr) / 2, track_m)
    z = (z_rl + z_rr) / 2
    return TruePath(t_s, xs, ys, yaws, z, pitch, roll, vs, deltas)


def rotation_matrices(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    r = np.empty((len(roll), 3, 3))
    r[:, 0, 0] = cy * cp
    r[:, 0, 1] = cy * sp * sr - sy * cr
    r[:, 0, 2] = cy * sp * cr + sy * sr
    r[:, 1, 0] = sy * cp
    r[:, 1, 1] = sy * sp * sr + cy * cr
    r[:, 1, 2] = sy * sp * cr - cy * sr
    r[:, 2, 0] = -sp
    r[:, 2, 1] = cp * sr
    r[:, 2, 2] = cp * cr
    return r
