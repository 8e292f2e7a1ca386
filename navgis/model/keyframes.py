"""A survey's horizontal-laser keyframes: what registering it onto another survey needs of it.

Made once, where the survey is processed (a campus's worker process), and kept with its run, so that
registering surveys never reads a recording again (on a 60-minute campus the parent spent a fifth
of its build reading recordings only for these scans).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import check_lengths, frozen
from .trajectory import Trajectory


@dataclass(frozen=True, eq=False)
class KeyframeScans:
    """Scans taken every so often along the path: their returns in base_link (x, y), all keyframes'
    concatenated (`offsets[k]:offsets[k+1]` are keyframe k's), when each was taken, where the trajectory
    they were chosen along puts it (x, y, yaw, local), and which returns the survey's own map has as
    walls (what a drive the other way would see too)."""

    points_xy: np.ndarray    # (m, 2) float32
    offsets: np.ndarray      # (n + 1,) int64
    stamp_ns: np.ndarray     # (n,)
    poses: np.ndarray        # (n, 3)
    walls: np.ndarray        # (m,) bool
    sensor_xy: tuple[float, float]   # the horizontal laser's place on the car (the map's rays start there)
    source: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "points_xy", frozen(self.points_xy, np.float32, ndim=2, name="points_xy"))
        object.__setattr__(self, "offsets", frozen(self.offsets, np.int64, ndim=1, name="offsets"))
        object.__setattr__(self, "stamp_ns", frozen(self.stamp_ns, np.int64, ndim=1, name="stamp_ns"))
        object.__setattr__(self, "poses", frozen(self.poses.reshape(-1, 3), np.float64, ndim=2, name="poses"))
        object.__setattr__(self, "walls", frozen(self.walls, bool, ndim=1, name="walls"))
        check_lengths("KeyframeScans", stamp_ns=self.stamp_ns, poses=self.poses)
        check_lengths("KeyframeScans points", points_xy=self.points_xy, walls=self.walls)
        if len(self.offsets) != len(self.stamp_ns) + 1 or self.offsets[-1] != len(self.points_xy):
            raise ValueError(f"KeyframeScans: {len(self.offsets)} offsets for {len(self.stamp_ns)} keyframes "
                             f"and {len(self.points_xy)} points")

    def __len__(self) -> int:
        return len(self.stamp_ns)

    def scans(self) -> list[np.ndarray]:
        """Each keyframe's returns, float64."""
        pts = self.points_xy.astype(np.float64)
        return [pts[a:b] for a, b in zip(self.offsets[:-1], self.offsets[1:])]

    def along(self, trajectory: Trajectory) -> "KeyframeScans":
        """The same keyframes where another trajectory of the survey puts them (a bent one)."""
        xyz, rpy = trajectory.interpolate(self.stamp_ns)
        poses = np.column_stack([xyz[:, :2], rpy[:, 2]])
        return KeyframeScans(self.points_xy, self.offsets, self.stamp_ns, poses, self.walls, self.sensor_xy, self.source)
