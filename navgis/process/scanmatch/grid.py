"""Multi-resolution log-odds occupancy grids that grow with the survey (hector's map is a fixed square)."""

from __future__ import annotations

import math

import numpy as np

GROW_MARGIN_M = 20.0


def logit(p: float) -> float:
    return math.log(p / (1.0 - p))


class GridLevel:
    """One resolution: log-odds, probability (kept in step on touched cells) and a per-scan stamp."""

    def __init__(self, res: float, x0: float, y0: float, x1: float, y1: float) -> None:
        self.res = res
        self.ox = math.floor(x0 / res) * res
        self.oy = math.floor(y0 / res) * res
        nx = int(math.ceil((x1 - self.ox) / res)) + 1
        ny = int(math.ceil((y1 - self.oy) / res)) + 1
        self.logodds = np.zeros((ny, nx), dtype=np.float32)
        self.prob = np.full((ny, nx), 0.5, dtype=np.float32)
        self.stamp = np.full((ny, nx), -1, dtype=np.int32)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        ny, nx = self.logodds.shape
        return self.ox, self.oy, self.ox + nx * self.res, self.oy + ny * self.res

    def ensure(self, x0: float, y0: float, x1: float, y1: float) -> None:
        """Grow (by whole cells, keeping contents) so that the box fits with a margin."""
        bx0, by0, bx1, by1 = self.bounds
        if x0 >= bx0 and y0 >= by0 and x1 <= bx1 and y1 <= by1:
            return
        nx0 = min(bx0, x0 - GROW_MARGIN_M)
        ny0 = min(by0, y0 - GROW_MARGIN_M)
        nx1 = max(bx1, x1 + GROW_MARGIN_M)
        ny1 = max(by1, y1 + GROW_MARGIN_M)
        shift_j = int(round((bx0 - (math.floor(nx0 / self.res) * self.res)) / self.res))
        shift_i = int(round((by0 - (math.floor(ny0 / self.res) * self.res)) / self.res))
        old = (self.logodds, self.prob, self.stamp)
        oy_, ox_ = old[0].shape
        self.ox -= shift_j * self.res
        self.oy -= shift_i * self.res
        nx = int(math.ceil((nx1 - self.ox) / self.res)) + 1
        ny = int(math.ceil((ny1 - self.oy) / self.res)) + 1
        self.logodds = np.zeros((ny, nx), dtype=np.float32)
        self.prob = np.full((ny, nx), 0.5, dtype=np.float32)
        self.stamp = np.full((ny, nx), -1, dtype=np.int32)
        for new, o in zip((self.logodds, self.prob, self.stamp), old):
            new[shift_i:shift_i + oy_, shift_j:shift_j + ox_] = o
