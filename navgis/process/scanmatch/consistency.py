"""How well a trajectory's scans agree with each other: the share of each keyframe's points that
fall in a cell where a keyframe of the other parity put a point (even
keyframes against the odd ones and the other way round, so that no scan meets its own points).

Locally any trajectory looks consistent (scan matching drifts smoothly); where the survey passes a
place again, a drifted trajectory draws its walls twice and the share drops. It is how the
localiser tells which of two hypotheses, the scan matching's or the odometry's, to keep. Scan
matching, odometry (and the truth) at 0.1 m cells: plaza 0.986, 0.946 (0.987); open 0.975, 0.954
(0.981); ACES 0.944, 0.851; Intel 0.958, 0.881; MIT CSAIL 0.888, 0.772; and where the odometry is
the corrected one, Freiburg campus 0.795, 0.819 and the Infinite Corridor 0.832, 0.859.

By hand, on sorted cell keys (np.unique / np.searchsorted), because only where the points fell
matters, not the free space a map carves: a log-odds map of every keyframe, twice, cost 3.4 s of
the plaza's 5.7; this costs milliseconds.
"""

from __future__ import annotations

import numpy as np

from .matcher import FrontEnd

_SPAN = 1 << 31   # cell keys: row * _SPAN + column, for surveys up to 200,000 km at 0.1 m


def _world(fe: FrontEnd, keys: np.ndarray, key_poses: np.ndarray) -> np.ndarray:
    parts = []
    for k in keys:
        x, y, th = key_poses[k]
        p = fe.key_points[k].astype(np.float64)
        c, s = np.cos(th), np.sin(th)
        parts.append(np.column_stack([x + c * p[:, 0] - s * p[:, 1], y + s * p[:, 0] + c * p[:, 1]]))
    return np.concatenate(parts) if parts else np.zeros((0, 2))


def _cells(xy: np.ndarray, cell_m: float) -> np.ndarray:
    ij = np.floor(xy / cell_m).astype(np.int64) + (_SPAN // 2)
    return ij[:, 1] * _SPAN + ij[:, 0]


def map_consistency(fe: FrontEnd, key_poses: np.ndarray, cell_m: float = 0.1, every: int = 3) -> float:
    """Mean share, over every `every`-th keyframe, of its points in cells the other parity's points fell in.
    (Counting the cells beside them too made every trajectory score 0.98-0.99: no longer telling.)"""
    keys = np.arange(len(fe.key_index))
    if len(keys) < 4:
        return float("nan")
    occupied = []
    for parity in (0, 1):
        occupied.append(np.unique(_cells(_world(fe, keys[parity::2], key_poses), cell_m)))
    shares = []
    for k in keys[::every]:
        other = occupied[1 - k % 2]
        cells = _cells(_world(fe, keys[k:k + 1], key_poses), cell_m)
        at = np.clip(np.searchsorted(other, cells), 0, len(other) - 1)
        shares.append(float(np.mean(other[at] == cells)) if len(cells) else 0.0)
    return float(np.mean(shares))
