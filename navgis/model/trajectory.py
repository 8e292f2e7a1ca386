"""The vehicle's path: base_link poses in the local survey frame, with a quality per pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import check_lengths, frozen


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Poses of base_link in the local frame (x forward at the start, y left, z up; metres, radians).

    `quality` is in [0, 1]: 1 = well constrained, 0 = no information (dead reckoning gives a
    value that decays with distance travelled). `source` names the stage that made it.
    """

    stamp_ns: np.ndarray
    xyz_m: np.ndarray
    rpy_rad: np.ndarray
    quality: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "stamp_ns", frozen(self.stamp_ns, np.int64, ndim=1, name="stamp_ns"))
        object.__setattr__(self, "xyz_m", frozen(self.xyz_m, np.float64, ndim=2, name="xyz_m"))
        object.__setattr__(self, "rpy_rad", frozen(self.rpy_rad, np.float64, ndim=2, name="rpy_rad"))
        object.__setattr__(self, "quality", frozen(self.quality, np.float32, ndim=1, name="quality"))
        check_lengths("Trajectory", stamp_ns=self.stamp_ns, xyz_m=self.xyz_m, rpy_rad=self.rpy_rad, quality=self.quality)

    def __len__(self) -> int:
        return len(self.stamp_ns)

    @classmethod
    def planar(cls, stamp_ns: np.ndarray, x: np.ndarray, y: np.ndarray, yaw: np.ndarray,
               quality: np.ndarray | None = None, source: str = "") -> "Trajectory":
        n = len(stamp_ns)
        xyz = np.column_stack([x, y, np.zeros(n)])
        rpy = np.column_stack([np.zeros(n), np.zeros(n), yaw])
        return cls(stamp_ns, xyz, rpy, np.ones(n) if quality is None else quality, source)

    @property
    def yaw_rad(self) -> np.ndarray:
        return self.rpy_rad[:, 2]

    def length_m(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.xyz_m[:, :2], axis=0), axis=1)))

    def interpolate(self, stamp_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position and roll/pitch/yaw at arbitrary times (linear; angles unwrapped); clamps at the ends."""
        t = (np.asarray(stamp_ns) - self.stamp_ns[0]).astype(np.float64)
        tk = (self.stamp_ns - self.stamp_ns[0]).astype(np.float64)
        xyz = np.stack([np.interp(t, tk, self.xyz_m[:, i]) for i in range(3)], axis=-1)
        rpy = np.stack([np.interp(t, tk, np.unwrap(self.rpy_rad[:, i])) for i in range(3)], axis=-1)
        return xyz, rpy
