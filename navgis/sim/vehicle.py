"""The car: a kinematic bicycle (Ackermann) model following the scene's path by pure pursuit."""

from __future__ import annotations

import math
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
    w = v * math.tan(delta) / wheelbase
    if abs(w) < 1e-9:
        return x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw), yaw
    yaw1 = yaw + w * dt
    r = v / w
    return x + r * (math.sin(yaw1) - math.sin(yaw)), y - r * (math.cos(yaw1) - math.cos(yaw)), yaw1


def drive(scene: Scene, duration_s: float | None = None, wheelbase_m: float = 0.5, track_m: float = 0.4,
          cruise_mps: float = 1.0, lookahead_m: float = 1.0, max_steer_rad: float = math.radians(30.0),
          laps: int = 1) -> TruePath:
    """Drive the path `laps` times (stopping at its end, or after `duration_s`), then derive the
    attitude from the ground. The scenes' paths are loops, so a lap ends where the next begins."""
    path = np.concatenate([scene.path] + [scene.path[1:]] * (max(laps, 1) - 1))
    s_nodes = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    px, py = path[:, 0].tolist(), path[:, 1].tolist()
    total = float(s_nodes[-1])
    dt = 1.0 / RATE_HZ
    x, y = px[0], py[0]
    yaw = math.atan2(py[1] - py[0], px[1] - px[0])
    v, delta, node, k = 0.0, 0.0, 0, 0
    remaining_prev = total
    rows: list[tuple[float, float, float, float, float]] = []
    limit = math.inf if duration_s is None else duration_s
    while True:
        t = k * dt
        rows.append((x, y, yaw, v, delta))
        if t >= limit or (remaining_prev < 0.5 and v < 1e-3 and t > 3.0) or t > 3600.0:
            break
        # Progress along the path: the nearest node within a few metres ahead of the last one.
        best, best_d = node, math.inf
        for j in range(node, min(node + 16, len(px))):
            d = (px[j] - x) ** 2 + (py[j] - y) ** 2
            if d < best_d:
                best, best_d = j, d
        node = best
        s_cur = float(s_nodes[node])
        remaining = total - s_cur
        remaining_prev = remaining
        target_v = cruise_mps * min(1.0, t / 2.0) * min(1.0, max(remaining - 0.3, 0.0) / 1.5)
        v += max(-0.5 * dt, min(0.5 * dt, target_v - v))  # 0.5 m/s^2 acceleration limit
        s_goal = min(s_cur + lookahead_m, total)
        gx, gy = float(np.interp(s_goal, s_nodes, path[:, 0])), float(np.interp(s_goal, s_nodes, path[:, 1]))
        alpha = (math.atan2(gy - y, gx - x) - yaw + math.pi) % (2 * math.pi) - math.pi
        want = max(-max_steer_rad, min(max_steer_rad, math.atan2(2.0 * wheelbase_m * math.sin(alpha), lookahead_m)))
        delta += max(-dt, min(dt, want - delta))  # 1 rad/s steering rate
        x, y, yaw = bicycle_step(x, y, yaw, v, delta, wheelbase_m, dt)
        k += 1
    out = np.asarray(rows)
    n = len(out)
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
