"""Accumulated 3D points with where and when each was measured, and per-point terrain labels."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from .base import check_lengths, frozen


@dataclass(frozen=True, eq=False)
class PointCloud:
    """Points in the local frame; each keeps its time, scan index and the sensor origin it was seen from."""

    xyz_m: np.ndarray
    stamp_ns: np.ndarray
    scan_index: np.ndarray
    origin_m: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "xyz_m", frozen(self.xyz_m, np.float32, ndim=2, name="xyz_m"))
        object.__setattr__(self, "stamp_ns", frozen(self.stamp_ns, np.int64, ndim=1, name="stamp_ns"))
        object.__setattr__(self, "scan_index", frozen(self.scan_index, np.int32, ndim=1, name="scan_index"))
        object.__setattr__(self, "origin_m", frozen(self.origin_m, np.float32, ndim=2, name="origin_m"))
        check_lengths("PointCloud", xyz_m=self.xyz_m, stamp_ns=self.stamp_ns, scan_index=self.scan_index, origin_m=self.origin_m)

    def __len__(self) -> int:
        return len(self.stamp_ns)

    @classmethod
    def empty(cls) -> "PointCloud":
        return cls(np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros((0, 3)))


class TerrainClass(IntEnum):
    """Per-point / per-cell classes. UNKNOWN is never exported as navigable."""

    UNKNOWN = 0
    GROUND = 1
    OBSTACLE = 2
    NEGATIVE = 3
    TRANSIENT = 4
    OVERHEAD = 5   # above the vehicle's height over the ground (a canopy, a roof): it passes under


@dataclass(frozen=True, eq=False)
class TerrainLabels:
    """One TerrainClass per point of a PointCloud, with the method that produced them."""

    labels: np.ndarray
    method: str
    height_above_ground_m: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "labels", frozen(self.labels, np.uint8, ndim=1, name="labels"))
        if self.height_above_ground_m is not None:
            object.__setattr__(self, "height_above_ground_m",
                               frozen(self.height_above_ground_m, np.float32, ndim=1, name="height_above_ground_m"))

    def count(self, cls: TerrainClass) -> int:
        return int(np.count_nonzero(self.labels == cls))
