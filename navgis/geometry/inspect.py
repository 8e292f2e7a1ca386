"""What a user asks of a map by pointing at it: which feature is here, how wide the gap between two
obstacles is, how steep the ground is along a line. All in the survey's local frame (metres); the
app turns clicks into it and distances into geodesic ones."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Point

from ..model import MapLayers, PointCloud, TerrainLabels
from ..model.cloud import TerrainClass

PICK_TOLERANCE_M = 0.3   # a click this close to an obstacle's outline picks it (a pole is 10 cm across)


def identify(layers: MapLayers, xy: tuple[float, float], tolerance_m: float = PICK_TOLERANCE_M) -> tuple[str, dict] | None:
    """The feature at `xy`, as (layer, attributes): an obstacle (the nearest within `tolerance_m`:
    drawn on top, they are what a click means), else the part of navigable, unknown or coverage
    that holds the point; None outside the survey."""
    i = _obstacle_near(layers, xy, tolerance_m)
    if i is not None:
        o = layers.obstacles[i]
        return "obstacles", {"index": i, "kind": o.kind, "height_m": o.height_m, "area_m2": o.area_m2,
                             "point_count": o.point_count}
    p = Point(xy)
    for name in ("navigable", "unknown", "coverage"):
        for part in shapely.get_parts(getattr(layers, name)):
            if part.covers(p):
                return name, {"area_m2": float(part.area)}
    return None


def _obstacle_near(layers: MapLayers, xy: tuple[float, float], tolerance_m: float) -> int | None:
    if not layers.obstacles:
        return None
    d = shapely.distance([o.polygon for o in layers.obstacles], Point(xy))
    i = int(np.argmin(d))
    return i if d[i] <= tolerance_m else None


@dataclass(frozen=True)
class ClearWidth:
    """The narrowest gap between two obstacles: its two ends, one on each outline."""
    first: int                        # the obstacles' indices in MapLayers.obstacles
    second: int
    a_xy: tuple[float, float]
    b_xy: tuple[float, float]

    @property
    def width_m(self) -> float:
        return float(np.hypot(self.b_xy[0] - self.a_xy[0], self.b_xy[1] - self.a_xy[1]))


def clear_width(layers: MapLayers, a_xy: tuple[float, float], b_xy: tuple[float, float],
                tolerance_m: float = 1.0) -> ClearWidth | None:
    """The gap between the obstacle picked at `a_xy` and the one at `b_xy` (None unless two different
    ones are picked): what a wheelchair or the car has to pass through."""
    from shapely.ops import nearest_points

    i, j = _obstacle_near(layers, a_xy, tolerance_m), _obstacle_near(layers, b_xy, tolerance_m)
    if i is None or j is None or i == j:
        return None
    pa, pb = nearest_points(layers.obstacles[i].polygon, layers.obstacles[j].polygon)
    return ClearWidth(i, j, (pa.x, pa.y), (pb.x, pb.y))


@dataclass(frozen=True, eq=False)
class SlopeProfile:
    """The ground's height along a line: at `distance_m` along it, `height_m` (NaN where the lasers saw
    no ground), and `grade` (rise over run, over `window_m`) where both ends of the window have ground."""
    distance_m: np.ndarray
    height_m: np.ndarray
    grade: np.ndarray
    window_m: float

    @property
    def length_m(self) -> float:
        return float(self.distance_m[-1]) if len(self.distance_m) else 0.0

    @property
    def max_grade(self) -> float:
        """The steepest grade along the line, signed (NaN if no ground was seen)."""
        g = self.grade[np.isfinite(self.grade)]
        return float(g[np.argmax(np.abs(g))]) if len(g) else float("nan")

    @property
    def rise_m(self) -> float:
        """Height at the last ground sample minus at the first."""
        h = self.height_m[np.isfinite(self.height_m)]
        return float(h[-1] - h[0]) if len(h) >= 2 else float("nan")

    @property
    def seen_fraction(self) -> float:
        return float(np.mean(np.isfinite(self.height_m))) if len(self.height_m) else 0.0


def slope_profile(cloud: PointCloud, labels: TerrainLabels, line_xy: np.ndarray, step_m: float = 0.25,
                  radius_m: float = 0.35, window_m: float = 1.0) -> SlopeProfile:
    """Sample the ground points along the polyline `line_xy` every `step_m`: the median height of the
    ground points within `radius_m` of each sample (a median: a stray return does not make a step),
    then the grade over about `window_m` (a whole number of steps; a kerb is a step, a ramp a grade:
    1 m tells them apart)."""
    from scipy.spatial import cKDTree

    line = LineString(np.asarray(line_xy, dtype=np.float64))
    s = np.arange(0.0, line.length + 1e-9, step_m)
    if len(s) == 0 or s[-1] < line.length:
        s = np.append(s, line.length)
    pts = shapely.get_coordinates(shapely.line_interpolate_point(line, s))
    ground = cloud.xyz_m[labels.labels == TerrainClass.GROUND]
    h = np.full(len(s), np.nan)
    if len(ground):
        tree = cKDTree(ground[:, :2])
        for k, near in enumerate(tree.query_ball_point(pts, radius_m)):
            if len(near) >= 3:
                h[k] = float(np.median(ground[near, 2]))
    half = max(1, int(round(window_m / 2 / step_m)))
    grade = np.full(len(s), np.nan)
    if len(s) > 2 * half:
        grade[half:-half] = (h[2 * half:] - h[:-2 * half]) / (s[2 * half:] - s[:-2 * half])
    return SlopeProfile(s, h, grade, 2 * half * step_m)  # the window the samples allow
