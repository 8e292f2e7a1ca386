"""Which horizontal returns ended on the ground, from what the inclined laser saw there.

A 2D matcher assumes a level laser over level ground. On a ramp or beside a grass bank half of the
UTM-30LX's beams end on the ground (measured on the simulator's ramp scene), and where those
endpoints fall depends on the car's pitch, so they are phantom walls that move and drag the
match. The inclined URG-04LX sweeps the ground 1.7 m ahead across a 10 m swath. A place it swept
and found without relief (nothing standing higher than `relief_m` above its ground within a cell
and its neighbours) cannot have stopped a beam 0.45 m above the ground: such a return hit the
ground, or a person who has since moved, and it is left out of matching and of the map.

Relief is compared within a place, so it does not need the car's pitch, which a planar
trajectory does not know: recovering absolute pitch from a laser looking ahead is unstable (an
error of d in pitch reappears as 3.3 d one wheelbase on), and the rig has no IMU.
"""

from __future__ import annotations

import math

import numpy as np

from ...columns import column_max, column_min
from .backend import DEFAULT, kernels

GROW_MARGIN_M = 20.0


class ReliefMap:
    """Lowest and highest inclined return per cell, growing with the survey."""

    def __init__(self, res: float = 0.2, backend: str = DEFAULT) -> None:
        self.res = res
        self.k = kernels(backend)
        self.ox = self.oy = -40.0
        self.zmin = np.full((int(80 / res), int(80 / res)), np.inf)
        self.zmax = np.full_like(self.zmin, -np.inf)

    def _ensure(self, lo: np.ndarray, hi: np.ndarray) -> None:
        ny, nx = self.zmin.shape
        x1, y1 = self.ox + nx * self.res, self.oy + ny * self.res
        if lo[0] >= self.ox and lo[1] >= self.oy and hi[0] < x1 and hi[1] < y1:
            return
        sj = int(math.ceil((self.ox - lo[0] + GROW_MARGIN_M) / self.res)) if lo[0] < self.ox else 0
        si = int(math.ceil((self.oy - lo[1] + GROW_MARGIN_M) / self.res)) if lo[1] < self.oy else 0
        ex = int(math.ceil((hi[0] - x1 + GROW_MARGIN_M) / self.res)) if hi[0] >= x1 else 0
        ey = int(math.ceil((hi[1] - y1 + GROW_MARGIN_M) / self.res)) if hi[1] >= y1 else 0
        shape = (ny + si + ey, nx + sj + ex)
        for name, fill in (("zmin", np.inf), ("zmax", -np.inf)):
            new = np.full(shape, fill)
            new[si:si + ny, sj:sj + nx] = getattr(self, name)
            setattr(self, name, new)
        self.ox -= sj * self.res
        self.oy -= si * self.res

    def rise_m(self) -> float:
        """How far the ground seen rises: the 1st to the 99th percentile of each cell's lowest return."""
        z = self.zmin[np.isfinite(self.zmin)]
        return float(np.percentile(z, 99) - np.percentile(z, 1)) if len(z) else 0.0

    def insert(self, xyz: np.ndarray) -> None:
        self.insert_finite(np.ascontiguousarray(xyz[np.all(np.isfinite(xyz), axis=1)]))

    def insert_finite(self, xyz: np.ndarray) -> None:
        """insert, for a C-contiguous (n, 3) float64 array known to hold no NaN or inf."""
        if len(xyz):
            self._ensure(column_min(xyz[:, :2]), column_max(xyz[:, :2]))
            self.k.insert_relief(self.zmin, self.zmax, self.ox, self.oy, self.res, xyz)

    def flat(self, xy: np.ndarray, relief_m: float, min_seen: int = 9) -> np.ndarray:
        """Places seen (their cell and `min_seen` of the 3x3 around it) without relief."""
        return self.k.flat_places(self.zmin, self.zmax, self.ox, self.oy, self.res, np.ascontiguousarray(xy), relief_m,
                                  min_seen)
