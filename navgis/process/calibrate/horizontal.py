"""The horizontal laser's yaw, roll and pitch relative to base_link.

Yaw: scan matching finds the laser's motion; the rear-axle centre of a car that does not skid
never moves sideways, so a laser yawed by e sees the car drive e to one side of its forward axis.
Roll and pitch: a laser that tilts meets the ground, and its returns there must lie at z = 0; a
level laser over level ground never does, and then neither is observable (the report says so).
"""

from __future__ import annotations

import numpy as np

from ...model import LaserMount, LaserScans, Trajectory
from .estimate import Fit, fit_map
from .inclined import mount_with, sample_returns

PRIOR_SIGMA_YAW = np.deg2rad(3.0)
PRIOR_SIGMA_TILT = np.deg2rad(3.0)
STEP_S = 0.25


def laser_track(trajectory: Trajectory, mount: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The laser's planar positions (n, 2) and yaws along the trajectory."""
    yaw = np.unwrap(trajectory.yaw_rad)
    c, s = np.cos(yaw), np.sin(yaw)
    mx, my = mount[0, 3], mount[1, 3]
    pos = trajectory.xyz_m[:, :2] + np.column_stack([c * mx - s * my, s * mx + c * my])
    return pos, yaw + np.arctan2(mount[1, 0], mount[0, 0])


def rebase(trajectory: Trajectory, old: np.ndarray, new: np.ndarray) -> Trajectory:
    """The base_link trajectory the same laser poses give through another mount."""
    pos, lyaw = laser_track(trajectory, old)
    yaw = lyaw - np.arctan2(new[1, 0], new[0, 0])
    c, s = np.cos(yaw), np.sin(yaw)
    mx, my = new[0, 3], new[1, 3]
    xy = pos - np.column_stack([c * mx - s * my, s * mx + c * my])
    return Trajectory(trajectory.stamp_ns, np.column_stack([xy, trajectory.xyz_m[:, 2]]),
                      np.column_stack([trajectory.rpy_rad[:, :2], yaw]), trajectory.quality, trajectory.source)


def calibrate_yaw(trajectory: Trajectory, mount: LaserMount) -> Fit | None:
    """The change of the laser's yaw that makes the rear axle drive straight ahead; None if it never moved."""
    t = (trajectory.stamp_ns - trajectory.stamp_ns[0]) * 1e-9
    if len(t) < 4 or t[-1] < 2 * STEP_S:
        return None
    pos, lyaw = laser_track(trajectory, mount.mount)
    k = np.searchsorted(t, np.arange(0, t[-1], STEP_S))
    mx, my = mount.mount[0, 3], mount.mount[1, 3]
    a, b = k[:-1], k[1:]
    moved = np.linalg.norm(pos[b] - pos[a], axis=1) > 0.1
    a, b = a[moved], b[moved]
    if len(a) < 5:
        return None
    block = np.floor(t[a]).astype(np.int64)

    def cues(x: np.ndarray) -> list[np.ndarray]:
        yaw = lyaw - (np.arctan2(mount.mount[1, 0], mount.mount[0, 0]) + x[0])
        c, s = np.cos(yaw), np.sin(yaw)
        base = pos - np.column_stack([c * mx - s * my, s * mx + c * my])
        d = base[b] - base[a]
        mid = (yaw[a] + yaw[b]) / 2
        return [-np.sin(mid) * d[:, 0] + np.cos(mid) * d[:, 1]]   # sideways motion in the car's frame

    return fit_map(cues, [block], np.array([PRIOR_SIGMA_YAW]), floors=(0.002,), steps=np.array([1e-5]))


def calibrate_tilt(scans: LaserScans, mount: LaserMount) -> tuple[Fit, int]:
    """The change (droll, dpitch) that puts the laser's ground returns at z = 0, and how many there were."""
    returns = sample_returns(scans, mount.mount, 40_000)
    q = returns.p @ mount.mount[:3, :3].T + mount.mount[:3, 3]
    down = (returns.p / np.linalg.norm(returns.p, axis=1)[:, None]) @ mount.mount[2, :3]
    # Ground the beam reaches going down by a degree or more: a laser with no height in the rig (a CARMEN
    # log's sits at z = 0) or a level beam says nothing of the tilt, whatever z its returns have.
    ground = np.flatnonzero((np.abs(q[:, 2]) < 0.15) & (down < -0.017)) if mount.mount[2, 3] > 0.1 else np.zeros(0, int)
    p = returns.p[ground]

    def cues(x: np.ndarray) -> list[np.ndarray]:
        m = mount_with(mount.mount, np.array([0, 0, 0, x[0], x[1], 0.0]))
        qz = p @ m[2, :3] + m[2, 3]
        down = (p / np.linalg.norm(p, axis=1)[:, None]) @ m[2, :3]
        return [qz / np.minimum(down, -0.01)]

    fit = fit_map(cues, [returns.block[ground]], np.full(2, PRIOR_SIGMA_TILT), floors=(0.01,),
                  steps=np.array([1e-5, 1e-5]))
    return fit, len(ground)
