"""Wheel odometry of a car-like vehicle: speed and front-wheel steering angle."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import check_lengths, frozen


@dataclass(frozen=True, eq=False)
class WheelOdometry:
    """Measured speed of the rear axle centre and the steering angle (bicycle model).

    float32, as in ackermann_msgs/AckermannDrive, so a survey file round-trips exactly.
    """

    stamp_ns: np.ndarray
    speed_mps: np.ndarray
    steering_rad: np.ndarray

    def __post_init__(self) -> None:
        for name, dtype in (("stamp_ns", np.int64), ("speed_mps", np.float32), ("steering_rad", np.float32)):
            object.__setattr__(self, name, frozen(getattr(self, name), dtype, ndim=1, name=name))
        check_lengths("WheelOdometry", stamp_ns=self.stamp_ns, speed_mps=self.speed_mps, steering_rad=self.steering_rad)

    def __len__(self) -> int:
        return len(self.stamp_ns)


@dataclass(frozen=True, eq=False)
class PoseOdometry:
    """Odometry as integrated poses in the odometry frame (CARMEN ODOM, nav_msgs/Odometry), with velocities."""

    stamp_ns: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    yaw_rad: np.ndarray
    speed_mps: np.ndarray
    yaw_rate_radps: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "stamp_ns", frozen(self.stamp_ns, np.int64, ndim=1, name="stamp_ns"))
        for name in ("x_m", "y_m", "yaw_rad", "speed_mps", "yaw_rate_radps"):
            object.__setattr__(self, name, frozen(getattr(self, name), np.float64, ndim=1, name=name))
        check_lengths("PoseOdometry", stamp_ns=self.stamp_ns, x_m=self.x_m, y_m=self.y_m, yaw_rad=self.yaw_rad,
                      speed_mps=self.speed_mps, yaw_rate_radps=self.yaw_rate_radps)

    def __len__(self) -> int:
        return len(self.stamp_ns)
