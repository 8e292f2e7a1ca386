"""The inclined laser's mount (x, y, z, roll, pitch, yaw) and clock offset, from the survey itself.

Two cues, both free of any reference the rig does not carry:
- Ground under the car: base_link is the rear-axle centre on the ground, so a return on ground
  that is level with the car's footprint lies at z = 0 in base_link whatever the car's pose. This
  sees height and roll (a rolled laser tilts the ground across the swath), and pitch and height
  together: on level ground they trade off exactly (the ground line moves, the height does not).
- Vertical surfaces both lasers see: the horizontal laser, placed along the localised trajectory,
  draws each wall and post to millimetres; the inclined laser's returns on them must lie on those
  lines. Their height along the wall separates pitch from height, their spread along the path
  gives x, y and yaw, and speed changes separate the clock offset from x.
Returns that are neither (obstacle tops, people, slope changes) are down-weighted by the robust fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...model import LaserMount, LaserScans, Trajectory, mount_matrix
from ...model.rotation import matrix_rpy, rpy_matrices
from .estimate import Fit, fit_map

NAMES = ("x", "y", "z", "roll", "pitch", "yaw", "time offset")
PRIOR_SIGMA = np.array([0.05, 0.05, 0.05, np.deg2rad(3.0), np.deg2rad(3.0), np.deg2rad(3.0), 0.05])
STEPS = np.array([1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4])
MAX_POINTS = 60_000
BLOCK_S = 3.0            # residuals within 3 s share errors: the trajectory's, and the object they fall on
# Coarse to fine: a rig 3 degrees off puts a wall 3 m away 15 cm from where the horizontal laser drew it.
GROUND_GATES_M = (0.20, 0.12, 0.08, 0.06, 0.05)
WALL_RADII_M = (0.30, 0.20, 0.12, 0.08, 0.08)
REF_CELL_M = 0.02
MIN_SEEN_SPAN_S = 2.0
MIN_RANGE_SPAN_M = 1.5
WALL_MIN_HEIGHT_M = 0.08
# What each block's residuals share and cannot show: paving is level to 3 mm over a car's length, and
# the horizontal laser draws a surface to 2 mm (its averaged returns, through the localised trajectory).
SHARED_M = (0.003, 0.002)


def mount_with(mount: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The 4x4 mount moved by x = (dx, dy, dz, droll, dpitch, dyaw)."""
    rpy = np.add(matrix_rpy(mount), x[3:6])
    return mount_matrix(tuple(mount[:3, 3] + x[:3]), tuple(rpy))


@dataclass(frozen=True, eq=False)
class Returns:
    """A sample of the inclined laser's returns: in the sensor frame, and their times (s, survey clock)."""

    p: np.ndarray        # (n, 3) sensor frame
    t_s: np.ndarray      # (n,)
    block: np.ndarray    # (n,) which second each belongs to


def sample_returns(scans: LaserScans, mount: np.ndarray, max_points: int = MAX_POINTS, t0_ns: int = 0) -> Returns:
    """Every return that stands above the ground (the few that see walls and posts), and of the
    ground an even sample, up to `max_points` in all."""
    spec = scans.spec
    r = scans.ranges_m
    ok = np.isfinite(r) & (r > max(spec.range_min_m, 0.1)) & (r < spec.range_max_m * 0.98)
    si, bi = np.nonzero(ok)
    a = spec.angles_rad[bi]
    rr = r[si, bi].astype(np.float64)
    p = np.column_stack([rr * np.cos(a), rr * np.sin(a), np.zeros(len(rr))])
    z = p @ mount[2, :3] + mount[2, 3]
    ground = float(np.median(z)) if len(z) else 0.0   # most returns are ground, wherever a wrong mount puts it
    high = np.flatnonzero(z > ground + 0.06)
    high = high[:: max(1, int(np.ceil(len(high) / (max_points // 2))))]
    low = np.flatnonzero(z <= ground + 0.06)
    low = low[:: max(1, int(np.ceil(len(low) / (max_points - len(high)))))]
    keep = np.sort(np.concatenate([high, low]))
    t = (scans.stamp_ns[si[keep]] - t0_ns) * 1e-9 + bi[keep] * spec.time_increment_s
    return Returns(p[keep], t, np.floor(t / BLOCK_S).astype(np.int64))


class Poses:
    """Planar base_link poses at any time (linear in position, unwrapped yaw), on the survey clock."""

    def __init__(self, trajectory: Trajectory, t0_ns: int) -> None:
        self.t = (trajectory.stamp_ns - t0_ns) * 1e-9
        self.x, self.y = trajectory.xyz_m[:, 0], trajectory.xyz_m[:, 1]
        self.yaw = np.unwrap(trajectory.rpy_rad[:, 2])

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.interp(t, self.t, self.x), np.interp(t, self.t, self.y), np.interp(t, self.t, self.yaw)

    def covers(self, t: np.ndarray) -> np.ndarray:
        return (t >= self.t[0] + 0.1) & (t <= self.t[-1] - 0.1)


def place(returns: Returns, mount: np.ndarray, poses: Poses, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Returns in base_link (n, 3) and in the local frame (n, 2)."""
    q = returns.p @ mount[:3, :3].T + mount[:3, 3]
    x, y, yaw = poses.at(returns.t_s + dt)
    c, s = np.cos(yaw), np.sin(yaw)
    return q, np.column_stack([x + c * q[:, 0] - s * q[:, 1], y + s * q[:, 0] + c * q[:, 1]])


@dataclass(frozen=True, eq=False)
class WallLines:
    """The horizontal laser's surfaces near a set of returns: a point, a unit normal and a curvature each,
    so that the surface across the normal is u = a + b s + c s^2 (s along the surface, u along the normal):
    a straight line would put a return on a 0.19 m palm trunk a centimetre off."""

    index: np.ndarray    # which returns
    centre: np.ndarray   # (m, 2)
    normal: np.ndarray   # (m, 2)
    coef: np.ndarray     # (m, 3): a, b, c

    @classmethod
    def none(cls) -> "WallLines":
        return cls(np.zeros(0, int), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 3)))

    def residual(self, w: np.ndarray) -> np.ndarray:
        d = w - self.centre
        u = np.einsum("ij,ij->i", d, self.normal)
        s = d[:, 0] * -self.normal[:, 1] + d[:, 1] * self.normal[:, 0]
        return u - (self.coef[:, 0] + self.coef[:, 1] * s + self.coef[:, 2] * s * s)


def surface_reference(xy: np.ndarray, t_s: np.ndarray | None = None, range_m: np.ndarray | None = None,
                      cell_m: float = REF_CELL_M) -> np.ndarray:
    """The horizontal laser's returns averaged per cell: a surface drawn with a millimetre's noise
    where the laser saw it many times. Only cells that stood for it:
    - seen over MIN_SEEN_SPAN_S or longer: a person crossing ahead fills a cell for a fraction of a
      second and would draw a phantom wall along their track;
    - seen from ranges MIN_RANGE_SPAN_M apart or more: a wall is seen from near and far as the car
      drives by, while ground that a pitching car's laser grazes (a ramp, a bank) is met at one range.
    """
    if len(xy) == 0:
        return np.zeros((0, 2))
    key = np.floor(xy / cell_m).astype(np.int64)
    _, inv, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    sums = np.zeros((len(count), 2))
    np.add.at(sums, inv, xy)
    keep = count >= 2
    for values, least in ((t_s, MIN_SEEN_SPAN_S), (range_m, MIN_RANGE_SPAN_M)):
        if values is None:
            continue
        lo = np.full(len(count), np.inf)
        hi = np.full(len(count), -np.inf)
        np.minimum.at(lo, inv, values)
        np.maximum.at(hi, inv, values)
        keep &= (hi - lo) >= least
    return sums[keep] / count[keep, None]


def wall_lines(tree, ref_xy: np.ndarray, w: np.ndarray, candidates: np.ndarray, radius_m: float) -> WallLines:  # noqa: ANN001 - cKDTree
    """A local quadratic through the nearest horizontal surface points of each candidate; kept where
    they form a curve (not a corner, not a blob)."""
    idx = np.flatnonzero(candidates)
    k = 10
    if len(idx) == 0 or len(ref_xy) < k:
        return WallLines.none()
    dist, nb = tree.query(w[idx], k=k, distance_upper_bound=radius_m)
    valid = np.isfinite(dist)
    enough = valid.sum(axis=1) >= 6
    idx, nb, valid = idx[enough], np.where(valid, nb, 0)[enough], valid[enough].astype(np.float64)
    n = valid.sum(axis=1)
    pts = ref_xy[nb]                                     # (m, k, 2), the missing ones weighted 0
    c = (pts * valid[..., None]).sum(axis=1) / n[:, None]
    d = (pts - c[:, None, :]) * valid[..., None]
    sxx, syy, sxy = ((d[..., 0] ** 2).sum(1) / n, (d[..., 1] ** 2).sum(1) / n, (d[..., 0] * d[..., 1]).sum(1) / n)
    # The 2x2 covariance's eigen-decomposition in closed form: the normal is the small axis.
    half_tr, det = (sxx + syy) / 2, sxx * syy - sxy ** 2
    disc = np.sqrt(np.maximum(half_tr ** 2 - det, 0.0))
    small, large = half_tr - disc, half_tr + disc
    angle = 0.5 * np.arctan2(2 * sxy, sxx - syy)          # direction of the large axis
    normal = np.column_stack([-np.sin(angle), np.cos(angle)])
    along = np.column_stack([np.cos(angle), np.sin(angle)])
    ok = (small < 0.2 * large) & (large > 0.015 ** 2)
    # u = a + b s + c s^2 by weighted least squares, one 3x3 system per return.
    s_ = np.einsum("mkj,mj->mk", d, along)
    u_ = np.einsum("mkj,mj->mk", d, normal)
    basis = np.stack([np.ones_like(s_), s_, s_ * s_], axis=-1) * valid[..., None]
    ata = np.einsum("mki,mkj->mij", basis, basis) + 1e-9 * np.eye(3)
    atb = np.einsum("mki,mk->mi", basis, u_)
    coef = np.linalg.solve(ata, atb[..., None])[..., 0]
    fit = np.sqrt(np.einsum("mk,mk->m", (u_ - np.einsum("mki,mi->mk", basis, coef)) ** 2 * valid, np.ones_like(u_)) / n)
    ok &= fit < 0.01
    return WallLines(idx[ok], c[ok], normal[ok], coef[ok])


def level_blocks(block: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Which ground returns come from seconds when the ground ahead was level with the car.

    A mount error lifts the ground ahead by the same amount all survey long; the foot or crest of a
    ramp lifts it for the second or two the car takes to reach it. Seconds whose median height
    stands out from the survey's are those, and are left out (they would read as pitch).
    """
    if len(z) == 0:
        return np.zeros(0, bool)
    ids, inv = np.unique(block, return_inverse=True)
    med = np.array([np.median(z[inv == k]) for k in range(len(ids))])
    centre = np.median(med)
    spread = max(1.4826 * float(np.median(np.abs(med - centre))), 0.004)
    return (np.abs(med - centre) <= 3.0 * spread)[inv]


def tall_cells(w: np.ndarray, z: np.ndarray, t_s: np.ndarray, cell_m: float = 0.05, min_span_m: float = 0.10,
               pass_s: float = 3.0) -> np.ndarray:
    """Returns in cells where the inclined laser's own returns span a height within one pass (a few
    seconds): surfaces that stand (walls, posts, trunks). Not a bank or a ramp: its cells span a
    height only between passes, because a planar trajectory does not know the car's pitch, and the
    horizontal laser, grazing the bank at one height, draws it as a wall that a mount error would
    be measured against through the bank's slope."""
    key = np.column_stack([np.floor(w / cell_m).astype(np.int64), np.floor(t_s / pass_s).astype(np.int64)])
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.ravel()
    lo = np.full(inv.max() + 1, np.inf)
    hi = np.full(inv.max() + 1, -np.inf)
    np.minimum.at(lo, inv, z)
    np.maximum.at(hi, inv, z)
    return (hi - lo)[inv] >= min_span_m


def calibrate_inclined(scans: LaserScans, mount: LaserMount, trajectory: Trajectory, ref_xy: np.ndarray,
                       t0_ns: int) -> tuple[Fit, dict]:
    """The change (dx, dy, dz, droll, dpitch, dyaw, dt) from `mount` and the survey's clock, and counts."""
    from scipy.spatial import cKDTree

    returns = sample_returns(scans, mount.mount, MAX_POINTS, t0_ns)
    poses = Poses(trajectory, t0_ns)
    inside = poses.covers(returns.t_s)
    returns = Returns(returns.p[inside], returns.t_s[inside], returns.block[inside])
    tree = cKDTree(ref_xy) if len(ref_xy) else None
    x = np.zeros(7)
    fit = None
    stats: dict = {}
    for gate, radius in zip(GROUND_GATES_M, WALL_RADII_M):
        m = mount_with(mount.mount, x[:6])
        q, w = place(returns, m, poses, x[6])
        near_wall = np.zeros(len(q), bool)
        if tree is not None:
            d, _ = tree.query(w, k=1, distance_upper_bound=0.3)
            near_wall = np.isfinite(d)
        ground = np.flatnonzero((np.abs(q[:, 2]) < gate) & ~near_wall)
        ground = ground[level_blocks(returns.block[ground], q[ground, 2])]
        upright = (q[:, 2] > WALL_MIN_HEIGHT_M) & (q[:, 2] < 1.5) & tall_cells(w, q[:, 2], returns.t_s)
        walls = wall_lines(tree, ref_xy, w, upright, radius) if tree is not None else WallLines.none()

        def cues(xx: np.ndarray, ground=ground, walls=walls) -> list[np.ndarray]:
            mm = mount_with(mount.mount, xx[:6])
            pg = returns.p[ground]
            qg = pg @ mm[:3, :3].T + mm[:3, 3]
            # In range, not in height: how far along its beam the return is from the plane z = 0. A
            # height residual can be shrunk by tilting the laser flat (which hides range noise too).
            down = (pg / np.linalg.norm(pg, axis=1)[:, None]) @ mm[2, :3]
            range_error = qg[:, 2] / np.minimum(down, -0.05)
            on = Returns(returns.p[walls.index], returns.t_s[walls.index], returns.block[walls.index])
            _, ww = place(on, mm, poses, xx[6])
            return [range_error, walls.residual(ww)]

        blocks = [returns.block[ground], returns.block[walls.index]]
        fit = fit_map(cues, blocks, PRIOR_SIGMA, floors=(0.005, 0.005), steps=STEPS, start=x, shared=SHARED_M)
        x = fit.x
        stats = {"ground returns": len(ground), "wall returns": len(walls.index), "sigma ground m": fit.sigma_data[0],
                 "sigma walls m": fit.sigma_data[1]}
    assert fit is not None
    return fit, stats
