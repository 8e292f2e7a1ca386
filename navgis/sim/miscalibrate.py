"""A survey whose recorded rig is wrong: what a knock, a remount or a tape measure does. The data
stay as the true rig recorded them; only what the survey says of its rig changes (and, for a clock
offset, the inclined laser's stamps, as a late clock would write them)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..model import LaserMount, Survey
from ..model.rotation import matrix_rpy
from ..model.rig import mount_matrix


@dataclass(frozen=True)
class RigError:
    """How wrong the recorded rig is (degrees, metres, seconds)."""

    inclined_xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inclined_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inclined_clock_s: float = 0.0          # the inclined laser's stamps run this late
    horizontal_yaw_deg: float = 0.0
    antenna_xy_m: tuple[float, float] = (0.0, 0.0)
    odometry_clock_s: float = 0.0          # the wheel odometry's stamps run this late

    @classmethod
    def random(cls, rng: np.random.Generator, scale: float = 1.0) -> "RigError":
        """Within the issue's bounds: 3 deg pitch, 2 deg roll, 3 deg yaw, 5 cm, 50 ms, 0.3 m."""
        u = lambda a: float(rng.uniform(-a, a) * scale)  # noqa: E731
        return cls((u(0.05), u(0.05), u(0.05)), (u(2.0), u(3.0), u(3.0)), u(0.05), u(3.0), (u(0.3), u(0.3)), u(0.05))


def moved(mount: np.ndarray, xyz: tuple[float, float, float], rpy_deg: tuple[float, float, float]) -> np.ndarray:
    rpy = np.add(matrix_rpy(mount), np.deg2rad(rpy_deg))
    return mount_matrix(tuple(mount[:3, 3] + np.asarray(xyz)), tuple(rpy))


def miscalibrated(survey: Survey, err: RigError) -> Survey:
    rig = survey.rig
    inc, hor = rig.inclined, rig.horizontal
    assert inc is not None and hor is not None
    wrong = replace(rig, inclined=LaserMount(inc.sensor, inc.spec, moved(inc.mount, err.inclined_xyz_m, err.inclined_rpy_deg)),
                    horizontal=LaserMount(hor.sensor, hor.spec, moved(hor.mount, (0, 0, 0), (0, 0, err.horizontal_yaw_deg))),
                    gps_antenna_m=rig.gps_antenna_m + np.r_[err.antenna_xy_m, 0.0])
    inclined = survey.inclined
    if inclined is not None and err.inclined_clock_s:
        inclined = replace(inclined, stamp_ns=inclined.stamp_ns + int(round(err.inclined_clock_s * 1e9)))
    odometry = survey.odometry
    if odometry is not None and err.odometry_clock_s:
        odometry = replace(odometry, stamp_ns=odometry.stamp_ns + int(round(err.odometry_clock_s * 1e9)))
    return replace(survey, rig=wrong, inclined=inclined, odometry=odometry)


__all__ = ["RigError", "miscalibrated", "moved"]
