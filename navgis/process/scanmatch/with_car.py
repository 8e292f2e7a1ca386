"""Returns that move with the car: left out of matching and of the map.

A level laser on a gentle ramp meets the ground 15-20 m ahead, beyond anything the inclined laser
has swept (so ground.py cannot tell), and draws a line of returns that stays where it is in the
car's frame while the car drives on; so does a person walking alongside. In a sparse place that
line outvotes the few posts and holds the match back: on a random patch with a 2.3 % ramp the
front end lost 0.45 m in half a second and 2.5 m in five (ATE 1.38 m; 0.026 m with the ramp flat).

The test needs only the odometry: a return is "with the car" when, half a second back, the scan
had a return at the same place in the car's frame, but none where a static point would have been
(this scan's point carried back by the odometry's motion). A wall along the motion is continuous,
so its carried-back points land on it and it is kept; a wall ahead moved nearer, so it is kept.

By hand on cell keys (np.isin on sorted int64 codes), because a k-d tree per scan costs more than
the scan's whole match.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

CELL_M = 0.1
LAG_S = 0.5
MIN_MOTION_M = 0.25
_SPAN = 1 << 20
_NEIGHBOURS = np.array([dy * _SPAN + dx for dy in (-1, 0, 1) for dx in (-1, 0, 1)], dtype=np.int64)


def _keys(xy: np.ndarray) -> np.ndarray:
    ij = np.floor(xy / CELL_M).astype(np.int64) + _SPAN // 2
    return ij[:, 1] * _SPAN + ij[:, 0]


class WithCar:
    """The last LAG_S of scans (in their own car frame) and the odometry pose each was taken at."""

    def __init__(self) -> None:
        self._past: deque[tuple[float, tuple[float, float, float], np.ndarray]] = deque()
        self.left_out = 0

    def filter(self, t_s: float, odo: tuple[float, float, float], pts: np.ndarray) -> np.ndarray:
        """A mask of the points to keep; remembers this scan."""
        keep = np.ones(len(pts), dtype=bool)
        ref = None
        while self._past and self._past[0][0] < t_s - 1.5 * LAG_S:
            self._past.popleft()
        for past in self._past:
            if past[0] <= t_s - LAG_S:
                ref = past
        if ref is not None and len(pts):
            _, (x0, y0, a0), cells = ref
            c, s = math.cos(a0), math.sin(a0)
            dx, dy = odo[0] - x0, odo[1] - y0
            mx, my, ma = c * dx + s * dy, -s * dx + c * dy, odo[2] - a0   # this scan's car in the old car's frame
            if math.hypot(mx, my) >= MIN_MOTION_M:
                cm, sm = math.cos(ma), math.sin(ma)
                carried = np.column_stack([mx + cm * pts[:, 0] - sm * pts[:, 1], my + sm * pts[:, 0] + cm * pts[:, 1]])
                same = np.isin(_keys(pts), cells, assume_unique=False)
                static = np.isin(_keys(carried), cells, assume_unique=False)
                keep = ~(same & ~static)
                self.left_out += int((~keep).sum())
        if len(pts):
            self._past.append((t_s, odo, np.unique((_keys(pts)[:, None] + _NEIGHBOURS[None, :]).ravel())))
        return keep
