"""Scan-to-map localisation: coarse-to-fine Gauss-Newton with a motion prior, on growing grids.

Each scan starts from the previous pose moved by the motion prior (wheel odometry when the
survey has it, else constant velocity; hector uses the previous pose alone). It is matched
against 0.2, 0.1 and 0.05 m grids in turn, and the map is updated after enough motion.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ...model import LaserMount, LaserScans, Trajectory
from .grid import GridLevel, logit
from .kernels import gauss_newton_step, update_map

Progress = Callable[[str, float], None]


@dataclass(frozen=True)
class MatcherSettings:
    resolutions_m: tuple[float, ...] = (0.2, 0.1, 0.05)
    iterations: tuple[int, ...] = (8, 6, 6)  # hector: 4, 4, 6; more coarse steps recover 100 % from 0.2 m / 5 deg
    min_range_m: float = 0.3
    max_range_m: float = 29.0
    update_distance_m: float = 0.2
    update_angle_rad: float = 0.06
    p_hit: float = 0.9   # hector's update_factor_occupied
    p_miss: float = 0.4  # hector's update_factor_free
    max_angle_step_rad: float = 0.2
    max_correction_m: float = 1.0     # a match further than this from the prior is rejected
    prior_weight: float = 0.0         # pull towards the motion prior, per point (0: initial guess only)


def scan_points(scans: LaserScans, mount: LaserMount, i: int, s: MatcherSettings = MatcherSettings()) -> np.ndarray:
    """Valid returns of scan i in base_link (x, y), within the matcher's range limits."""
    r = scans.ranges_m[i].astype(np.float64)
    ok = np.isfinite(r) & (r >= s.min_range_m) & (r <= s.max_range_m)
    a = scans.spec.angles_rad[ok]
    local = np.column_stack([r[ok] * np.cos(a), r[ok] * np.sin(a), np.zeros(ok.sum())])
    base = local @ mount.mount[:3, :3].T + mount.mount[:3, 3]
    return np.ascontiguousarray(base[:, :2])


class Mapper:
    """The growing multi-resolution map, and matching a scan against it."""

    def __init__(self, settings: MatcherSettings, sensor_xy: np.ndarray) -> None:
        self.s = settings
        self.levels = [GridLevel(r, -40.0, -40.0, 40.0, 40.0) for r in settings.resolutions_m]
        self.sensor = np.asarray(sensor_xy, dtype=np.float64)
        self.l_occ, self.l_free = logit(settings.p_hit), logit(settings.p_miss)
        self.updates = 0

    def match(self, pts: np.ndarray, guess: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Coarse to fine Gauss-Newton from `guess`; returns pose, the finest Hessian and residual."""
        s = self.s
        x, y, th = guess
        H = np.zeros((3, 3))
        sq = 0.0
        # The motion prior as a Gaussian factor: Lambda (xi_prior - xi) joins the normal equations.
        lam = np.diag([1.0, 1.0, 4.0]) * s.prior_weight * len(pts)
        for level, n_iter in zip(self.levels, s.iterations):
            for _ in range(n_iter):
                H, b, sq, used = gauss_newton_step(level.prob, level.ox, level.oy, level.res, pts, x, y, th)
                if used < 10:
                    break
                Hp = H + lam
                if np.linalg.det(Hp) <= 1e-12:
                    break
                d = np.linalg.solve(Hp, b + lam @ (guess - np.array([x, y, th])))
                d[2] = max(-s.max_angle_step_rad, min(s.max_angle_step_rad, d[2]))
                x, y, th = x + d[0], y + d[1], th + d[2]
        return np.array([x, y, th]), H, sq

    def update(self, pts: np.ndarray, pose: np.ndarray) -> None:
        c, sn = math.cos(pose[2]), math.sin(pose[2])
        w = pts @ np.array([[c, sn], [-sn, c]]) + pose[:2]
        lo, hi = w.min(axis=0), w.max(axis=0)
        self.updates += 1
        for level in self.levels:
            level.ensure(lo[0], lo[1], hi[0], hi[1])
            update_map(level.logodds, level.prob, level.stamp, self.updates, level.ox, level.oy, level.res, pts,
                       pose[0], pose[1], pose[2], self.sensor[0], self.sensor[1], self.l_free, self.l_occ, 50.0)


def localise(scans: LaserScans | None, mount: LaserMount | None, prior: Trajectory | None = None,
             settings: MatcherSettings = MatcherSettings(), progress: Progress | None = None) -> Trajectory:
    """base_link pose at every scan of the horizontal laser, in the local frame of the first scan.

    `prior` (e.g. dead reckoning) supplies the motion between scans; without it the last motion
    is repeated (constant velocity).
    """
    if scans is None or mount is None or len(scans) == 0:
        raise InputError("scan matching needs the horizontal laser, and this survey has none")
    s = settings
    mapper = Mapper(s, mount.mount[:2, 3])
    n = len(scans)
    poses = np.zeros((n, 3))
    quality = np.zeros(n, dtype=np.float32)
    flagged = np.zeros(n, dtype=bool)
    last_update = None
    prior_xyz = prior_rpy = None
    if prior is not None and len(prior) >= 2:
        prior_xyz, prior_rpy = prior.interpolate(scans.stamp_ns)
    stamps = scans.stamp_ns
    velocity = np.zeros(3)
    for i in range(n):
        pts = scan_points(scans, mount, i, s)
        if i == 0:
            pose = np.zeros(3)
        else:
            prev = poses[i - 1]
            dt = (stamps[i] - stamps[i - 1]) * 1e-9
            if dt < 0:
                raise InputError(f"horizontal laser: time goes backwards at scan {i}")
            if prior_xyz is not None:
                # the prior's motion, expressed in the previous pose's frame, applied to our estimate
                d = prior_xyz[i, :2] - prior_xyz[i - 1, :2]
                a0 = prior_rpy[i - 1, 2]
                dl = np.array([math.cos(a0) * d[0] + math.sin(a0) * d[1], -math.sin(a0) * d[0] + math.cos(a0) * d[1]])
                dth = prior_rpy[i, 2] - a0
            else:
                dl, dth = velocity[:2] * dt, velocity[2] * dt
            c, sn = math.cos(prev[2]), math.sin(prev[2])
            guess = np.array([prev[0] + c * dl[0] - sn * dl[1], prev[1] + sn * dl[0] + c * dl[1], prev[2] + dth])
            if len(pts) < 20:  # nothing to match: keep the prior and say so
                pose = guess
                flagged[i] = True
            else:
                pose, H, _ = mapper.match(pts, guess)
                if not np.all(np.isfinite(pose)) or np.hypot(*(pose[:2] - guess[:2])) > s.max_correction_m:
                    pose = guess  # diverged: keep the prior, flag the pose
                    flagged[i] = True
                    H = np.zeros((3, 3))
                ev = np.linalg.eigvalsh(H[:2, :2]) if np.all(np.isfinite(H)) else np.zeros(2)
                quality[i] = float(ev[0] / (ev[0] + 200.0)) if ev[0] > 0 else 0.0
            if dt > 0:
                c0, s0 = math.cos(prev[2]), math.sin(prev[2])
                dxy = pose[:2] - prev[:2]
                velocity = np.array([(c0 * dxy[0] + s0 * dxy[1]) / dt, (-s0 * dxy[0] + c0 * dxy[1]) / dt, (pose[2] - prev[2]) / dt])
        poses[i] = pose
        moved = last_update is None or (np.hypot(*(pose[:2] - last_update[:2])) > s.update_distance_m
                                        or abs(pose[2] - last_update[2]) > s.update_angle_rad)
        if moved and len(pts) >= 20:
            mapper.update(pts, pose)
            last_update = pose.copy()
        if progress is not None and i % 200 == 0:
            progress("localise", i / n)
    quality[0] = quality[1] if n > 1 else 1.0
    quality[flagged] = 0.0  # poses carried by the prior alone: no information from the laser
    return Trajectory.planar(stamps, poses[:, 0], poses[:, 1], poses[:, 2], quality, "scan matching")
