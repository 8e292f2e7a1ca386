"""How far a pose odometry's clock is off the horizontal laser's, read from a trajectory the laser
placed.

Another robot's odometry, recorded with its scans, is rarely stamped on the laser's clock. MIT
CSAIL's FLASER lines carry an odometry 0.1 s ahead of the scan they sit on; ACES's lags by 0.04 s.
At 5 Hz in a 50-degree-a-second turn, 0.1 s is 5 degrees the matcher has to find on its own, and a
match whose prior is that far off settles in a wrong minimum (CSAIL's single scans 9-19 degrees
off, found by the map fitting them worse than the corrected log's poses do). The offset is what
makes the odometry's turning agree best with the matched turning, over pairs of scans half a second
apart: a turn is what a clock error shows in, and a matched turn is good to a fraction of a degree
even where the match's position slides.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..model.odometry import PoseOdometry

SEARCH_S = 0.3     # the widest offset looked for: beyond it the stamps are broken, not late
STEP_S = 0.01
PAIR_S = 0.5       # yaw increments over this much time (a 5 Hz log's neighbours are too noisy alone)
CAP_RAD = np.deg2rad(10.0)   # a pair off by more is a bad match, not a clock: it counts as this much


@dataclass(frozen=True)
class ClockFit:
    offset_s: float          # the odometry at t + offset_s is the robot at the laser's t
    misfit_rad: float        # RMS of the capped yaw-increment differences there
    misfit_at_zero_rad: float
    pairs: int

    @property
    def gain(self) -> float:
        """The share of the misfit at zero offset that the offset takes away."""
        return 1.0 - self.misfit_rad / self.misfit_at_zero_rad if self.misfit_at_zero_rad > 0 else 0.0


def _knots(odometry: PoseOdometry) -> tuple[np.ndarray, np.ndarray]:
    """The odometry's yaw at its own times, where a value repeated over several records is kept only
    at the first of them. A late message repeats the last value while the robot turns on: kept at the
    last record too, it made a clock 0.1 s ahead read as 0.06 (held 0.4 s in every 1.5). A robot at
    rest loses nothing by it, as its yaw hardly changes when it sets off."""
    t = odometry.stamp_ns.astype(np.float64) * 1e-9
    yaw = np.unwrap(odometry.yaw_rad)
    keep = np.concatenate([[True], np.diff(yaw) != 0])
    keep[-1] = True
    t, yaw = t[keep], yaw[keep]
    ok = np.concatenate([[True], np.diff(t) > 0])
    return t[ok], yaw[ok]


def fit_clock(scan_stamp_ns: np.ndarray, matched_yaw_rad: np.ndarray, odometry: PoseOdometry) -> ClockFit | None:
    """The offset in [-SEARCH_S, SEARCH_S] that best explains the matched yaw by the odometry's;
    None where there are too few pairs of scans to say (under 20) or the odometry never turns."""
    ts = scan_stamp_ns.astype(np.float64) * 1e-9
    tk, yk = _knots(odometry)
    if len(tk) < 2 or len(ts) < 2 or np.ptp(yk) == 0:
        return None
    later = np.searchsorted(ts, ts + PAIR_S)
    a = np.flatnonzero(later < len(ts))
    b = later[a]
    inside = (ts[a] - SEARCH_S >= tk[0]) & (ts[b] + SEARCH_S <= tk[-1])
    a, b = a[inside], b[inside]
    if len(a) < 20:
        return None
    ym = np.unwrap(matched_yaw_rad)
    matched = ym[b] - ym[a]
    offsets = np.arange(-SEARCH_S, SEARCH_S + STEP_S / 2, STEP_S)
    misfit = np.empty(len(offsets))
    for k, off in enumerate(offsets):
        yo = np.interp(ts + off, tk, yk)
        d = (yo[b] - yo[a]) - matched
        d = (d + np.pi) % (2 * np.pi) - np.pi
        misfit[k] = np.sqrt(np.mean(np.minimum(np.abs(d), CAP_RAD) ** 2))
    if not np.isfinite(misfit).all():
        return None
    best = int(np.argmin(misfit))
    zero = int(np.argmin(np.abs(offsets)))
    return ClockFit(float(round(offsets[best], 3)), float(misfit[best]), float(misfit[zero]), int(len(a)))


def shifted(odometry: PoseOdometry, offset_s: float) -> PoseOdometry:
    """The odometry restamped so that its record for the laser's time t is at t."""
    return replace(odometry, stamp_ns=odometry.stamp_ns - int(round(offset_s * 1e9)))
