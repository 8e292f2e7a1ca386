"""The car's height and pitch from the ground it drives over: what a planar trajectory leaves out.

Scan matching gives x, y and yaw; the cloud is placed with the car level at z = 0, so on a ramp every
return is measured from a tilted car and heights mean "above the car's plane". Terrain
classification does not mind (it works cell by cell), but a height map, a slope along a line and a
ramp's grade do. The inclined laser meets level ground about 1.7 m ahead, before the car gets there, so
the car's pose can be followed in time: the ground under its axles, measured earlier and placed
with the car's pose then, gives its height and pitch now, which place what it sees now. Errors
grow with distance along a long climb (each step inherits the last), the way odometry's do; roll
is left at zero (the Atlas's track is too narrow to measure it well).

The grade is only weakly observed: the ground ahead says how it tilts against the car, not against
gravity, so a grade error is carried forward unchanged (a tilted world is as consistent). What
matters is to add no bias per step: heights are read from a plane through the returns around the
point (_HeightGrid), not from cell means. Tried and not kept: solving the whole drive's heights and
grades at once (sparse least squares with each cell's plane eliminated, robust weights). The same
weakness let it spread a few centimetres of misfit at each change of grade along the whole drive:
0.8 m z RMS on the ramp scene against the chain's 0.12 m.
"""

from __future__ import annotations

import numpy as np

from ..model import PointCloud, TerrainLabels, Trajectory
from ..model.cloud import TerrainClass
from ..model.rotation import rpy_matrices

CHUNK_S = 0.5        # the poses of one chunk read the ground of earlier ones (seen ~1.7 m ahead)
CELL_M = 0.2
AXLE_MARGIN_M = 0.5   # the ground is read from behind the rear axle to past the front
MAX_GRADE = 0.5
MAX_AHEAD_M = 2.5     # returns farther ahead are left out: a pitch error's leverage grows with range
# A ridge on the plane's slope (in cell^2 per return; a full block's own spread is 0.75): with the URG's
# noise a plane through a half-seen block tilts freely. 0.1 was best of 0.03 / 0.1 / 0.3 / 1 over 39
# cached surveys (the named scenes' seeds 0-5 and 21 random patches, 12 of them held out)
PLANE_RIDGE = 0.1
MAX_GRADE_RATE = 0.5  # per second: a car's pitch changes over its wheelbase, not in one scan


def ground_following(trajectory: Trajectory, cloud: PointCloud, labels: TerrainLabels, wheelbase_m: float) -> Trajectory:
    """`trajectory` with z and pitch (ROS convention: nose up is negative pitch) from the ground."""
    n = len(trajectory)
    ground = labels.labels == TerrainClass.GROUND
    if n < 2 or not ground.any():
        return trajectory
    xyz, t = cloud.xyz_m[ground].astype(np.float64), cloud.stamp_ns[ground]
    order = np.argsort(t, kind="stable")
    xyz, t = xyz[order], t[order]
    grid = _HeightGrid(xyz[:, :2], CELL_M)
    pos, yaw = trajectory.xyz_m[:, :2], trajectory.rpy_rad[:, 2]
    z, grade = np.zeros(n), np.zeros(n)
    edges = np.arange(trajectory.stamp_ns[0], trajectory.stamp_ns[-1] + int(CHUNK_S * 1e9), int(CHUNK_S * 1e9))
    last = (0.0, 0.0)
    for a, b in zip(edges[:-1], edges[1:]):
        lo, hi = np.searchsorted(trajectory.stamp_ns, [a, b])
        # every pose of the chunk reads the ground of earlier chunks: their fits at once, then the rate
        # limit in order (it is the only step that depends on the pose before)
        z0, slope = _rest_on(grid, pos[lo:hi], yaw[lo:hi], wheelbase_m)
        for k, i in enumerate(range(lo, hi)):
            if np.isfinite(z0[k]):
                dt = (trajectory.stamp_ns[i] - trajectory.stamp_ns[i - 1]) * 1e-9 if i else 0.0
                step = MAX_GRADE_RATE * dt
                last = (float(z0[k]), float(np.clip(slope[k], last[1] - step, last[1] + step)))
            z[i], grade[i] = last
        plo, phi = np.searchsorted(t, [a, b])
        if phi > plo and hi > 0:
            grid.add(xyz[plo:phi, :2], _absolute_z(xyz[plo:phi], t[plo:phi], trajectory, z[:hi], grade[:hi], hi))
    pitch = -np.arctan(_smoothed(grade, trajectory.stamp_ns))
    rpy = trajectory.rpy_rad.copy()
    rpy[:, 1] = pitch
    out = trajectory.xyz_m.copy()
    out[:, 2] = _smoothed(z, trajectory.stamp_ns)
    return Trajectory(trajectory.stamp_ns, out, rpy, trajectory.quality, trajectory.source + " + ground following")


def _rest_on(grid: "_HeightGrid", p: np.ndarray, yaw: np.ndarray, wheelbase_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Per pose (rows of `p`, headings `yaw`): the height at the rear axle and the grade of a line
    fitted to the ground along the car; NaN where too little of it has been seen."""
    s = np.linspace(-AXLE_MARGIN_M, wheelbase_m + AXLE_MARGIN_M, 9)
    heading = np.column_stack([np.cos(yaw), np.sin(yaw)])
    pts = p[:, None, :] + s[None, :, None] * heading[:, None, :]
    h = grid.height(pts.reshape(-1, 2)).reshape(len(p), len(s))
    ok = np.isfinite(h)
    enough = (ok.sum(axis=1) >= 5) & ok[:, :3].any(axis=1) & ok[:, -3:].any(axis=1)
    # least squares h = z0 + slope s over each row's seen samples (np.polyfit's line, all rows at once)
    w = ok.astype(float)
    hw = np.where(ok, h, 0.0)
    n, sx, sy = w.sum(axis=1), (w * s).sum(axis=1), hw.sum(axis=1)
    sxx, sxy = (w * s * s).sum(axis=1), (hw * s).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = (n * sxy - sx * sy) / (n * sxx - sx * sx)
        z0 = (sy - slope * sx) / n
    slope = np.where(enough, np.clip(slope, -MAX_GRADE, MAX_GRADE), np.nan)
    return np.where(enough, z0, np.nan), slope


def _absolute_z(xyz: np.ndarray, t: np.ndarray, trajectory: Trajectory, z: np.ndarray, grade: np.ndarray,
                upto: int) -> np.ndarray:
    """The points' heights as a car at height z and grade `grade` measured them (placed planar)."""
    stamps = trajectory.stamp_ns[:upto].astype(np.float64)
    tt = t.astype(np.float64)
    zc, gc = np.interp(tt, stamps, z), np.interp(tt, stamps, grade)
    pos, rpy = trajectory.interpolate(t)
    forward = np.cos(rpy[:, 2]) * (xyz[:, 0] - pos[:, 0]) + np.sin(rpy[:, 2]) * (xyz[:, 1] - pos[:, 1])
    alpha = np.arctan(gc)
    z = zc + forward * np.sin(alpha) + xyz[:, 2] * np.cos(alpha)
    return np.where(forward <= MAX_AHEAD_M, z, np.nan)


def _smoothed(v: np.ndarray, stamp_ns: np.ndarray, window_s: float = 0.25) -> np.ndarray:
    if len(v) < 3:
        return v
    dt = float(np.median(np.diff(stamp_ns))) * 1e-9 or 0.025
    k = max(1, int(round(window_s / dt)) | 1)
    padded = np.pad(v, k // 2, mode="edge")
    return np.convolve(padded, np.ones(k) / k, mode="valid")


class _HeightGrid:
    """Ground heights per cell, read as a plane fitted to the returns of the 3x3 cells around a point and
    evaluated there. A cell's mean alone is the height of wherever in it its returns fell: on an 8 %
    ramp up to 8 mm off at a 0.2 m cell, and the chain turned those errors into a grade that sank
    along the ramp (on noiseless returns, 0.08 read as 0.056 after 10 m and the plateau 0.5 m low)."""

    def __init__(self, xy: np.ndarray, cell_m: float) -> None:
        self.cell = cell_m
        self.x0, self.y0 = xy.min(axis=0) - 2.0
        nx, ny = (np.ptp(xy, axis=0) / cell_m).astype(int) + int(4.0 / cell_m) + 1
        self.shape = (int(ny), int(nx))
        # per cell: n, then sums of u, v, z, uu, uv, vv, uz, vz (u, v: from the cell's centre)
        self.sums = np.zeros((9,) + self.shape)

    def _index(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = np.floor((xy[:, 0] - self.x0) / self.cell).astype(np.int64)
        r = np.floor((xy[:, 1] - self.y0) / self.cell).astype(np.int64)
        ok = (r >= 1) & (r < self.shape[0] - 1) & (c >= 1) & (c < self.shape[1] - 1)
        return r, c, ok

    def _offsets(self, xy: np.ndarray, r: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return xy[:, 0] - (self.x0 + (c + 0.5) * self.cell), xy[:, 1] - (self.y0 + (r + 0.5) * self.cell)

    def add(self, xy: np.ndarray, z: np.ndarray) -> None:
        r, c, ok = self._index(xy)
        ok &= np.isfinite(z)
        r, c, z = r[ok], c[ok], z[ok]
        u, v = self._offsets(xy[ok], r, c)
        for k, term in enumerate((np.ones_like(z), u, v, z, u * u, u * v, v * v, u * z, v * z)):
            np.add.at(self.sums[k], (r, c), term)

    def height(self, xy: np.ndarray) -> np.ndarray:
        r, c, ok = self._index(xy)
        r, c = r[ok], c[ok]
        u0, v0 = self._offsets(xy[ok], r, c)     # the point, from its own cell's centre
        s = np.zeros((9, len(r)))
        for dr in (-1, 0, 1):      # the 3x3 block around each cell, all points at once, moved to the point
            for dc in (-1, 0, 1):
                n, su, sv, sz, suu, suv, svv, suz, svz = self.sums[:, r + dr, c + dc]
                du, dv = dc * self.cell - u0, dr * self.cell - v0    # this cell's centre, from the point
                su2, sv2 = su + n * du, sv + n * dv
                s += np.stack([n, su2, sv2, sz, suu + 2 * du * su + n * du * du,
                               suv + du * sv + dv * su + n * du * dv, svv + 2 * dv * sv + n * dv * dv,
                               suz + du * sz, svz + dv * sz])
        n, su, sv, sz, suu, suv, svv, suz, svz = s
        # the plane z = h + a u + b v through the block's returns, read at u = v = 0 (the point)
        ridge = PLANE_RIDGE * n * self.cell ** 2
        m = np.stack([np.stack([n, su, sv], -1), np.stack([su, suu + ridge, suv], -1), np.stack([sv, suv, svv + ridge], -1)], -2)
        rhs = np.stack([sz, suz, svz], -1)
        out = np.full(len(xy), np.nan)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(n >= 3, sz / n, np.nan)
            flat = np.linalg.det(m) > 1e-9 * np.maximum(n, 1) ** 3 * self.cell ** 4
            h = mean.copy()
            if flat.any():
                h[flat] = np.linalg.solve(m[flat], rhs[flat][..., None])[:, 0, 0]
        out[ok] = np.where(n >= 3, h, np.nan)
        return out


def reposed(cloud: PointCloud, planar: Trajectory, posed: Trajectory) -> PointCloud:
    """The cloud's points moved from where the planar trajectory placed them to where the posed one
    (same x, y, yaw; with z and pitch) would have: p' = pos'(t) + R'(t) Rz(t)^T (p - pos(t))."""
    if len(cloud) == 0:
        return cloud
    pos, rpy = planar.interpolate(cloud.stamp_ns)
    pos3, rpy3 = posed.interpolate(cloud.stamp_ns)
    c, s = np.cos(rpy[:, 2]), np.sin(rpy[:, 2])
    rot = rpy_matrices(rpy3[:, 0], rpy3[:, 1], rpy3[:, 2])

    def move(p: np.ndarray) -> np.ndarray:
        d = p.astype(np.float64) - pos
        v = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]])
        return pos3 + np.einsum("nij,nj->ni", rot, v)

    return PointCloud(move(cloud.xyz_m), cloud.stamp_ns, cloud.scan_index, move(cloud.origin_m))
