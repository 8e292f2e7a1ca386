"""The config's [rig] corrections applied to a survey as it is opened, so that every stage (and the
app, and every export) sees one rig: a calibration's mounts, time offset and odometry corrections.

The recording's own data are not changed on disk; the survey in memory is what the rig says it was.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .config import RigConfig
from .model import LaserMount, Survey, WheelOdometry, mount_matrix


def config_mount(cfg: RigConfig, role: str) -> np.ndarray | None:
    m = getattr(cfg, role)
    return None if m is None else mount_matrix(m.xyz_m, tuple(np.deg2rad(m.rpy_deg)))


def with_rig_config(survey: Survey, cfg: RigConfig) -> Survey:
    """`survey` with the [rig] table's corrections; the survey itself when the table changes nothing."""
    rig = survey.rig
    changes: dict = {}
    if cfg.mounts_from == "config":
        lasers = {}
        for role in ("horizontal", "inclined"):
            have: LaserMount | None = getattr(rig, role)
            m = config_mount(cfg, role)
            if have is not None and m is not None:
                lasers[role] = LaserMount(have.sensor, have.spec, m)
        antenna = np.asarray(cfg.gps_antenna_m, dtype=np.float64)
        rig = replace(rig, **lasers, gps_antenna_m=antenna, wheelbase_m=cfg.wheelbase_m)
        changes["rig"] = rig
    if cfg.inclined_time_offset_s and survey.inclined is not None:
        shift = int(round(cfg.inclined_time_offset_s * 1e9))
        changes["inclined"] = replace(survey.inclined, stamp_ns=survey.inclined.stamp_ns + shift)
    if (cfg.odometry_scale != 1.0 or cfg.steering_bias_deg or cfg.odometry_time_offset_s) and survey.odometry is not None:
        o = survey.odometry
        shift = int(round(cfg.odometry_time_offset_s * 1e9))
        changes["odometry"] = WheelOdometry(o.stamp_ns + shift, o.speed_mps / cfg.odometry_scale,
                                            o.steering_rad - np.float32(np.deg2rad(cfg.steering_bias_deg)))
    return replace(survey, **changes) if changes else survey
