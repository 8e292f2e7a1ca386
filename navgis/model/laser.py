"""Laser scans: one block of scans per sensor, stored as a 2D range array (scans x beams)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .base import check_lengths, frozen


@dataclass(frozen=True)
class LaserSpec:
    """A 2D laser's scan geometry, as in sensor_msgs/LaserScan (ROS REP 103/117 conventions)."""

    model: str
    angle_min_rad: float
    angle_increment_rad: float
    beam_count: int
    range_min_m: float
    range_max_m: float
    scan_period_s: float
    time_increment_s: float
    range_sigma_m: float = 0.01
    # The range noise grows with range where the maker says so: sigma(r) = max(range_sigma_m,
    # range_sigma_per_m * r). The simulator draws its noise from it and the matcher leaves each
    # ray's last sigmas uncarved (MatcherSettings.uncarved_sigmas).
    range_sigma_per_m: float = 0.0

    def range_sigma(self, r: np.ndarray) -> np.ndarray:
        """The 1-sigma range noise at ranges `r` (m)."""
        return np.maximum(self.range_sigma_m, self.range_sigma_per_m * np.asarray(r, dtype=np.float64))

    @property
    def angle_max_rad(self) -> float:
        return self.angle_min_rad + (self.beam_count - 1) * self.angle_increment_rad

    @property
    def angles_rad(self) -> np.ndarray:
        return self.angle_min_rad + self.angle_increment_rad * np.arange(self.beam_count)

    @property
    def beam_offsets_ns(self) -> np.ndarray:
        """Time of each beam after beam 0."""
        return np.round(np.arange(self.beam_count) * self.time_increment_s * 1e9).astype(np.int64)

    @property
    def sweep_duration_s(self) -> float:
        return (self.beam_count - 1) * self.time_increment_s


# Hokuyo UTM-30LX: 1440 steps per revolution, 25 ms per revolution, steps 0..1080 with the
# front at step 540 (SCIP 2.0 `PP` answer of the real sensor).
UTM_30LX = LaserSpec(
    model="Hokuyo UTM-30LX",
    angle_min_rad=float(-540 * 2 * np.pi / 1440),
    angle_increment_rad=float(2 * np.pi / 1440),
    beam_count=1081,
    range_min_m=0.023,
    range_max_m=30.0,
    scan_period_s=0.025,
    time_increment_s=0.025 / 1440,
    # 10 mm, growing past 4 m: 50 mm at 20 m, 75 mm at 30 m (the datasheet: +-30 mm to 10 m,
    # +-50 mm to 30 m)
    range_sigma_m=0.01,
    range_sigma_per_m=0.0025,
)

# Hokuyo URG-04LX: 1024 steps per revolution, 100 ms per revolution, steps 44..725 with the
# front at step 384 (its `PP` answer): 682 beams over 239.8 degrees.
URG_04LX = LaserSpec(
    model="Hokuyo URG-04LX",
    angle_min_rad=float((44 - 384) * 2 * np.pi / 1024),
    angle_increment_rad=float(2 * np.pi / 1024),
    beam_count=682,
    range_min_m=0.02,
    range_max_m=5.6,
    scan_period_s=0.1,
    time_increment_s=0.1 / 1024,
    # as the UTM-30LX's; its datasheet says +-10 mm to 1 m and 1 % of the range beyond, worse than this
    range_sigma_m=0.01,
    range_sigma_per_m=0.0025,
)

LASER_MODELS = {spec.model: spec for spec in (UTM_30LX, URG_04LX)}


@dataclass(frozen=True, eq=False)
class LaserScans:
    """All scans of one laser. `stamp_ns[i]` is the time of beam 0 of scan i.

    Ranges follow ROS REP 117: +inf = no return within range, -inf = too close, NaN = invalid.
    """

    sensor: str
    spec: LaserSpec
    stamp_ns: np.ndarray
    ranges_m: np.ndarray
    intensities: np.ndarray | None = None
    frame_id: str = field(default="")

    def __post_init__(self) -> None:
        object.__setattr__(self, "stamp_ns", frozen(self.stamp_ns, np.int64, ndim=1, name="stamp_ns"))
        ranges = frozen(self.ranges_m, np.float32, ndim=2, name="ranges_m")
        if ranges.shape[0] and ranges.shape[1] != self.spec.beam_count:
            raise ValueError(
                f"{self.sensor}: scans have {ranges.shape[1]} beams, the {self.spec.model} has {self.spec.beam_count}"
            )
        object.__setattr__(self, "ranges_m", ranges)
        if self.intensities is not None:
            inten = frozen(self.intensities, np.float32, ndim=2, name="intensities")
            if inten.shape != ranges.shape:
                raise ValueError(f"{self.sensor}: intensities {inten.shape} do not match ranges {ranges.shape}")
            object.__setattr__(self, "intensities", inten)
        check_lengths(self.sensor, stamp_ns=self.stamp_ns, ranges_m=self.ranges_m)
        if not self.frame_id:
            object.__setattr__(self, "frame_id", self.sensor)

    def __len__(self) -> int:
        return len(self.stamp_ns)

