"""Does the inclined laser's data agree with its recorded mount, and did the mount move? For
`navgis info`: no localisation, only the mount, so it takes a fraction of a second.

Through a right mount, the ground ahead of a car standing on level ground lies at z = 0 in
base_link and level across it. Per second of the survey: the ground's median height and its tilt
across the car (the slope of height against y). A wrong mount puts them off 0 all survey long; a
knock changes them at one moment and for good, where a ramp's foot changes them for a second or two.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...model import LaserMount, LaserScans
from .inclined import sample_returns

HEIGHT_WARN_M = 0.02
TILT_WARN_DEG = 0.5
STEP_HEIGHT_M = 0.012
STEP_TILT_DEG = 0.4
MIN_SIDE_S = 8


@dataclass(frozen=True)
class MountCheck:
    ground_height_m: float          # median over the survey
    ground_tilt_deg: float          # across the car, positive: higher on the left
    seconds: int                    # seconds with enough ground
    moved_at_s: float | None        # when a knock changed the mount (None: it did not)
    height_step_m: float = 0.0
    tilt_step_deg: float = 0.0

    def warnings(self) -> list[str]:
        out = []
        if self.moved_at_s is not None:
            out.append(f"inclined laser: its mount seems to have moved at {self.moved_at_s:.0f} s: the ground it sees "
                       f"changed by {self.height_step_m * 100:+.1f} cm in height and {self.tilt_step_deg:+.2f} deg in "
                       "tilt, for good (a knock?); calibrate each part (navgis calibrate) or check the mount")
        elif abs(self.ground_height_m) > HEIGHT_WARN_M or abs(self.ground_tilt_deg) > TILT_WARN_DEG:
            out.append(f"inclined laser: through its recorded mount the ground lies {self.ground_height_m * 100:+.1f} cm "
                       f"from base_link's and tilts {self.ground_tilt_deg:+.2f} deg across the car: the mount's height, "
                       "pitch or roll is off; run navgis calibrate")
        return out


def per_second(scans: LaserScans, mount: LaserMount, t0_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Seconds, and per second the ground's median height (m) and tilt across the car (rad)."""
    r = sample_returns(scans, mount.mount, 80_000, t0_ns)
    q = r.p @ mount.mount[:3, :3].T + mount.mount[:3, 3]
    centre = float(np.median(q[:, 2])) if len(q) else 0.0
    near = np.abs(q[:, 2] - centre) < 0.15
    q, block = q[near], np.floor(r.t_s[near]).astype(np.int64)
    secs, heights, tilts = [], [], []
    for b in np.unique(block):
        sel = block == b
        if sel.sum() < 30:
            continue
        y, z = q[sel, 1], q[sel, 2]
        if np.ptp(y) < 1.0:
            continue
        slope, icpt = np.polyfit(y, z, 1)
        secs.append(int(b))
        heights.append(float(np.median(z)))
        tilts.append(float(np.arctan(slope)))
    return np.array(secs), np.array(heights), np.array(tilts)


def _step(series: np.ndarray) -> tuple[int, float]:
    """The split that best divides a series into two constant levels (medians), and the step there."""
    best, step, best_score = -1, 0.0, 0.0
    n = len(series)
    for k in range(MIN_SIDE_S, n - MIN_SIDE_S + 1, max(1, n // 400)):  # 400 splits at most: hours of survey
        a, b = np.median(series[:k]), np.median(series[k:])
        spread = np.median(np.abs(series[:k] - a)) + np.median(np.abs(series[k:] - b))
        score = abs(b - a) - 2.0 * spread
        if score > best_score:
            best, step, best_score = k, float(b - a), score
    return best, step


def check_mount(scans: LaserScans | None, mount: LaserMount | None, t0_ns: int) -> MountCheck | None:
    if scans is None or mount is None or len(scans) < 20:
        return None
    secs, h, tilt = per_second(scans, mount, t0_ns)
    if len(secs) < 2 * MIN_SIDE_S:
        return None
    moved = None
    kh, dh = _step(h)
    kt, dt = _step(np.rad2deg(tilt))
    hstep = tstep = 0.0
    if kh >= 0 and abs(dh) > STEP_HEIGHT_M:
        moved, hstep = float(secs[kh]), dh
        tstep = float(np.median(np.rad2deg(tilt[kh:])) - np.median(np.rad2deg(tilt[:kh])))
    elif kt >= 0 and abs(dt) > STEP_TILT_DEG:
        moved, tstep = float(secs[kt]), dt
        hstep = float(np.median(h[kt:]) - np.median(h[:kt]))
    return MountCheck(float(np.median(h)), float(np.rad2deg(np.median(tilt))), len(secs), moved, hstep, tstep)
