"""Trajectories out: TUM (what evo, the TUM RGB-D tools and most SLAM benchmarks read) and CSV.

TUM: one pose per line, `timestamp tx ty tz qx qy qz qw`, seconds and metres, space-separated,
`#` comments. CSV adds roll/pitch/yaw in degrees and the per-pose quality for spreadsheets.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..export.atomic import atomic_write_bytes
from ..model import Trajectory
from ..model.rotation import rpy_quaternions


def write_tum(trajectory: Trajectory, path: str | Path, overwrite: bool = True) -> Path:
    q = rpy_quaternions(trajectory.rpy_rad)
    t = trajectory.stamp_ns.astype(np.float64) * 1e-9
    buf = io.StringIO()
    buf.write(f"# navgis trajectory ({trajectory.source}): timestamp tx ty tz qx qy qz qw\n")
    np.savetxt(buf, np.column_stack([t, trajectory.xyz_m, q]), fmt=["%.9f"] + ["%.6f"] * 3 + ["%.9f"] * 4)
    return atomic_write_bytes(Path(path), buf.getvalue().encode(), overwrite)


def write_trajectory_csv(trajectory: Trajectory, path: str | Path, overwrite: bool = True) -> Path:
    buf = io.StringIO()
    buf.write("time_s,x_m,y_m,z_m,roll_deg,pitch_deg,yaw_deg,quality\n")
    t = trajectory.stamp_ns.astype(np.float64) * 1e-9
    np.savetxt(buf, np.column_stack([t, trajectory.xyz_m, np.rad2deg(trajectory.rpy_rad), trajectory.quality]),
               fmt=["%.9f"] + ["%.6f"] * 3 + ["%.5f"] * 3 + ["%.4f"], delimiter=",")
    return atomic_write_bytes(Path(path), buf.getvalue().encode(), overwrite)


def read_tum(path: str | Path) -> np.ndarray:
    """(N, 8) rows of a TUM file, for tests and comparisons."""
    return np.loadtxt(path, comments="#", ndmin=2)
