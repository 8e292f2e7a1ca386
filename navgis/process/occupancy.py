"""An occupancy grid of the horizontal laser along any trajectory: the map people check a localisation by.

Ray-traced with the scan matcher's own kernels (log-odds, hits beat crossings), one scan per
`every_m` of travel, so that a drive that went back and forth does not over-count a corridor.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..model import LaserMount, LaserScans, Trajectory
from .scanmatch.grid import GridLevel
from .scanmatch.matcher import Mapper, MatcherSettings, scan_xy


def occupancy_grid(scans: LaserScans | None, mount: LaserMount | None, trajectory: Trajectory, res_m: float = 0.05,
                   every_m: float = 0.2, max_range_m: float = 29.0) -> GridLevel:
    if scans is None or mount is None or len(scans) == 0:
        raise InputError("an occupancy map needs the horizontal laser, and this survey has none")
    settings = MatcherSettings(resolutions_m=(res_m,), max_range_m=max_range_m)
    xyz, rpy = trajectory.interpolate(scans.stamp_ns)
    inside = (scans.stamp_ns >= trajectory.stamp_ns[0]) & (scans.stamp_ns <= trajectory.stamp_ns[-1])
    poses = np.column_stack([xyz[:, :2], rpy[:, 2]])
    mapper = Mapper(settings, mount.mount[:2, 3])
    last = None
    for i in np.flatnonzero(inside):
        if last is not None and np.hypot(*(poses[i, :2] - last[:2])) < every_m and abs(poses[i, 2] - last[2]) < 0.1:
            continue
        pts = scan_xy(scans, mount, int(i), settings)
        if len(pts) >= 20:
            mapper.update(pts, poses[i])
            last = poses[i]
    return mapper.levels[0]
