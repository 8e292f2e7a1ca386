"""Returns that move with the car: left out of matching and of the map.

A level laser on a gentle ramp meets the ground 15-20 m ahead, beyond anything the inclined laser
has swept (so ground.py cannot tell), and draws a line of returns that stays where it is in the
car's frame while the car drives on; so does a person walking alongside. In a sparse place that
line outvotes the few posts and holds the match back: on a random patch with a 2.3 % ramp the
front end lost 0.45 m in half a second and 2.5 m in five (ATE 1.38 m; 0.026 m with the ramp flat).

The test needs only the odometry and free-space evidence. A return of an older scan (the newest
at least `min_motion_m` of driving back), carried by the odometry's motion to where it would be
now if it stood still, that this scan's beams passed through, did not stand still. This scan's
returns where such a return was in the car's frame are the same thing again: they moved with the
car. A wall along the motion is not seen through, however sparsely its grazing beams sample it
(the test reads this scan's ranges on the two beams either side, not cells), so it is kept; a
return hidden behind something nearer now is no evidence either way, so it is kept.

An earlier version asked the opposite (a return is kept only if the older scan had one where a
standing point would have been): at grazing angles a sparse far wall fails that, and it cost
the open scene 1.6 cm of ATE and a third of the front end's time (np.isin per scan).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from .backend import DEFAULT as DEFAULT_BACKEND
from .backend import kernels

CELL_M = 0.1


class WithCar:
    """Recent scans' returns (each in its own car frame) and the odometry pose each was taken at."""

    def __init__(self, directions: np.ndarray, sensor_xy: np.ndarray, lo: float, hi: float,
                 min_motion_m: float = 0.75, max_age_s: float = 3.0, margin_m: float = 0.1,
                 margin_per_m: float = 0.01, backend: str = DEFAULT_BACKEND) -> None:
        self.k = kernels(backend)
        d = np.asarray(directions, dtype=np.float64)
        self.horizontal = np.hypot(d[:, 0], d[:, 1])
        bearing = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        self.a0 = float(bearing[0])
        self.inc = float((bearing[-1] - bearing[0]) / max(len(bearing) - 1, 1))
        # the beams must be evenly spread in bearing (a level laser's are), else this is not the test
        self.usable = len(bearing) > 2 and abs(self.inc) > 0 and bool(
            np.abs(bearing - (self.a0 + self.inc * np.arange(len(bearing)))).max() < 0.25 * abs(self.inc))
        self.sensor = (float(sensor_xy[0]), float(sensor_xy[1]))
        self.lo, self.hi = lo, hi
        self.min_motion_m, self.max_age_s = min_motion_m, max_age_s
        self.margin_m, self.margin_per_m = margin_m, margin_per_m
        half = int(math.ceil((hi + 2.0) / CELL_M))
        self.half = half
        self.grid = np.full((2 * half, 2 * half), -1, dtype=np.int64)
        self._past: deque[tuple[float, tuple[float, float, float], np.ndarray]] = deque()
        self.scans = 0
        self.left_out = 0

    def filter(self, t_s: float, odo: tuple[float, float, float], pts: np.ndarray, ranges: np.ndarray) -> np.ndarray:
        """A mask of `pts` (this scan's returns in its car frame) to keep; remembers them.
        `odo`: the odometry's pose now; `ranges`: this scan's ranges, every beam."""
        self.scans += 1
        keep = np.ones(len(pts), dtype=bool)
        while self._past and self._past[0][0] < t_s - self.max_age_s:
            self._past.popleft()
        ref = None
        for past in reversed(self._past):
            if math.hypot(odo[0] - past[1][0], odo[1] - past[1][1]) >= self.min_motion_m:
                ref = past
                break
        if ref is not None and len(pts) and self.usable:
            _, (x0, y0, a0), old = ref
            c, s = math.cos(a0), math.sin(a0)
            dx, dy = odo[0] - x0, odo[1] - y0
            r = np.asarray(ranges, dtype=np.float64)
            with np.errstate(invalid="ignore"):   # no return (+inf, past the range): free as far as the laser reaches
                rp = np.where(r >= self.lo, r * self.horizontal, np.nan)
            n_moved = self.k.mark_moved(old, c * dx + s * dy, -s * dx + c * dy, odo[2] - a0, rp, self.a0, self.inc,
                                        self.sensor[0], self.sensor[1], self.margin_m, self.margin_per_m, self.grid,
                                        self.half, CELL_M, self.scans)
            if n_moved:
                keep = ~self.k.marked(pts, self.grid, self.half, CELL_M, self.scans)
                self.left_out += int(len(keep) - keep.sum())
        if len(pts):
            self._past.append((t_s, odo, np.ascontiguousarray(pts, dtype=np.float64)))
        return keep
