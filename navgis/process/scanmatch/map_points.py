"""What a keyframe puts into the map: surfaces filled in between beams, and nothing that moved.

Two things hector's map update does not do, both measured on the simulator's open scene, where a
far wall 24-30 m away and three objects are all the laser has (ATE over six seeds, with and
without odometry; see the localisation notes):

- Filling. At 25 m the UTM-30LX's beams are 11-22 cm apart on a wall seen obliquely, so one scan
  marks every second to fourth 5 cm cell: a dotted line. A later scan's points fall between the
  dots, and the bilinear gradient pulls them along the wall, towards the dots. Consecutive
  returns that lie close together (a chord of at most `chord_m`) are on one surface, and the
  cells between them are marked too. With filling the yaw error of the open scene's first
  straight went from 0.2-0.4 degrees to under 0.05.
- Confirmation. A person walking beside the car is hit by many scans in a row; put into the map,
  their last position pulls the next scan (a 0.36 degree jump where one crossed the open scene's
  path). A keyframe's points wait for the next keyframe, and those that its beams now pass
  through (something that has moved) are left out. Written by hand, like transients.py, which
  asks the same question of the inclined laser's points: this one needs one scan's ranges.
"""

from __future__ import annotations

import math

import numpy as np


def fill_surfaces(pts: np.ndarray, chord_m: float, step_m: float, joins: np.ndarray | None = None) -> np.ndarray:
    """The points, and points every `step_m` between consecutive ones less than `chord_m` apart.

    `joins[k]`: points k and k+1 came from neighbouring beams (none left out between them as ground
    or as invalid); without it, two returns either side of a run of left-out ground hits would be
    joined across the ground they were left out for.
    """
    if chord_m <= 0 or len(pts) < 2:
        return pts
    d = np.diff(pts, axis=0)
    length = np.hypot(d[:, 0], d[:, 1])
    join = (length > step_m) & (length <= chord_m)
    if joins is not None:
        join &= joins
    k = np.flatnonzero(join)
    if len(k) == 0:
        return pts
    parts = np.ceil(length[k] / step_m).astype(np.int64)   # segments per chord: parts - 1 new points
    chord = np.repeat(np.arange(len(k)), parts - 1)
    first = np.repeat(np.cumsum(parts - 1) - (parts - 1), parts - 1)
    f = ((np.arange(len(chord)) - first + 1) / parts[chord])[:, None]
    return np.ascontiguousarray(np.concatenate([pts, pts[k[chord]] + f * d[k[chord]]]))


class BeamLookup:
    """Which beam of a scan points at a place, from the beams' directions in base_link."""

    def __init__(self, directions: np.ndarray, sensor_xy: np.ndarray) -> None:
        ang = np.unwrap(np.arctan2(directions[:, 1], directions[:, 0]))
        self.a0 = float(ang[0])
        self.inc = float((ang[-1] - ang[0]) / max(len(ang) - 1, 1))
        self.n = len(ang)
        self.sensor = np.asarray(sensor_xy, dtype=np.float64)[:2]

    def seen_through(self, world_xy: np.ndarray, pose: tuple[float, float, float], ranges: np.ndarray,
                     margin_m: float, margin_per_m: float) -> np.ndarray:
        """True where the scan taken at `pose` saw past the place: the beam aimed at it and both its
        neighbours ended beyond it by more than the margin (a beam with no return saw free space;
        an invalid one, NaN, saw nothing). Three beams, so that a surface seen at a grazing angle,
        where neighbouring beams end metres apart, is never taken for free space."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        d = (world_xy - (pose[0], pose[1])) @ np.array([[c, -s], [s, c]]) - self.sensor
        rho = np.hypot(d[:, 0], d[:, 1])
        a = np.arctan2(d[:, 1], d[:, 0]) - self.a0
        a = np.mod(a, 2 * np.pi) if self.inc > 0 else -np.mod(-a, 2 * np.pi)
        b = np.rint(a / self.inc).astype(np.int64)
        inside = (b >= 1) & (b < self.n - 1)
        b = np.clip(b, 1, self.n - 2)
        r = np.minimum(np.minimum(ranges[b - 1], ranges[b]), ranges[b + 1]).astype(np.float64)
        with np.errstate(invalid="ignore"):
            return inside & (r > rho * (1.0 + margin_per_m) + margin_m)   # NaN compares False


def to_world(pts: np.ndarray, pose) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return pts @ np.array([[c, s], [-s, c]]) + (pose[0], pose[1])


def kept_joins(joins: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """`joins` of the points that `keep` keeps: a pair stays joined only if neither was dropped."""
    both = joins & keep[:-1] & keep[1:]
    return both[np.flatnonzero(keep)[:-1]]
