"""The matcher's kernels in plain numpy: the fallback where numba is not available.

Same arithmetic as kernels.py, vectorised over the points (and, for the map update, over every
cell of every ray at once), so that both give the same trajectories; tests/test_kernels_numpy.py
checks it. Select it with MatcherSettings(backend="numpy") or NAVGIS_KERNELS=numpy.
"""

from __future__ import annotations

import math

import numpy as np


class _Level:
    """What every step on one grid shares: numpy's per-call overhead (a few µs, more than the
    arithmetic at a few hundred points) makes even a tuple-to-array conversion count."""

    def __init__(self, prob, ox, oy, res, pts):
        ny, nx = prob.shape
        self.flat, self.ox, self.oy, self.inv, self.nx = prob.reshape(-1), ox, oy, 1.0 / res, nx
        self.hi = np.array([nx, ny], dtype=np.intp)
        self.stride = np.array([1, nx], dtype=np.intp)
        self.pts = pts
        self.pts_h = np.column_stack([pts, np.ones(len(pts))])
        self.reach = float(np.sqrt((pts ** 2).sum(axis=1).max())) / res + 1.0 if len(pts) else 0.0
        self.ny = ny
        self.a = np.zeros((3, 2))
        self.r = np.zeros((2, 2))

    def step(self, x, y, th):
        """kernels.gauss_newton_step over all points at once: one product places every point in
        cell units, one gather takes the four corners, one product sums H, b and the squared residual."""
        c, s, inv = math.cos(th), math.sin(th), self.inv
        a, rot = self.a, self.r
        a[0, 0], a[0, 1], a[1, 0], a[1, 1] = c * inv, s * inv, -s * inv, c * inv
        # + 0.5 rather than - 0.5: one cell more, so that truncation is floor + 1 wherever a point can
        # be inside (floor(f) >= 0), and the bounds test is on integers
        a[2, 0], a[2, 1] = (x - self.ox) * inv + 0.5, (y - self.oy) * inv + 0.5
        f = self.pts_h @ a
        cell = f.astype(np.intp)
        w = self.pts
        # every point lies within `reach` cells of the pose: when that circle is inside, so are they
        if not (self.reach < a[2, 0] < self.nx - self.reach and self.reach < a[2, 1] < self.ny - self.reach) and (
                cell.min() < 1 or not (cell < self.hi).all()):  # a cell and its +1 neighbours must be inside
            ok = (cell >= 1).all(axis=1) & (cell < self.hi).all(axis=1)
            f, cell, w = f[ok], cell[ok], w[ok]
        ab = f - cell
        k = cell @ self.stride - (self.nx + 1)          # cells are counted from 1 here
        # four gathers of contiguous corners: an (N, 4) index built by broadcasting cost twice as much
        flat, nx = self.flat, self.nx
        m00, m01, m10, m11 = flat[k], flat[k + 1], flat[k + nx], flat[k + (nx + 1)]  # float32, as numba reads them
        rot[0, 0], rot[0, 1], rot[1, 0], rot[1, 1] = c, s, -s, c
        w = w @ rot                                     # the point in the map's axes
        a_, b_ = ab[:, 0], ab[:, 1]
        dx0 = m01 - m00
        dy0 = m10 - m00
        jr = np.empty((4, len(k)))
        gx, gy, gth, val = jr
        np.multiply(b_, (m11 - m10) - dx0, out=gx)
        gx += dx0
        np.multiply(a_, (m11 - m01) - dy0, out=gy)
        gy += dy0
        np.multiply(gy, w[:, 0], out=gth)
        gth -= gx * w[:, 1]
        np.multiply(a_, dx0, out=val)
        val += m00
        val += b_ * gy
        val -= 1.0                                      # minus the residual 1 - M(S(xi))
        return jr @ jr.T, int(len(k))


def _scaled(m, inv):
    """H, b and the squared residual from jr @ jr.T: gradients are per cell (inv times smaller than
    per metre) and the residual's sign is flipped."""
    H = m[:3, :3] * (inv * inv)
    return H, m[:3, 3] * -inv, float(m[3, 3])


def gauss_newton_step(prob, ox, oy, res, pts, x, y, th):
    m, used = _Level(prob, ox, oy, res, pts).step(x, y, th)
    return (*_scaled(m, 1.0 / res), used)


def _det3(a00, a01, a02, a10, a11, a12, a20, a21, a22):
    return a00 * (a11 * a22 - a12 * a21) - a01 * (a10 * a22 - a12 * a20) + a02 * (a10 * a21 - a11 * a20)


def _solve3(m, r):
    """Cramer's rule in Python floats, in kernels._solve3's order (numpy.linalg costs more per call
    than the step)."""
    (a, b, c), (d, e, f), (g, h, i) = m
    r0, r1, r2 = r
    det = _det3(a, b, c, d, e, f, g, h, i)
    if abs(det) <= 1e-12:
        return None
    return (_det3(r0, b, c, r1, e, f, r2, h, i) / det, _det3(a, r0, c, d, r1, f, g, r2, i) / det,
            _det3(a, b, r0, d, e, r1, g, h, r2) / det)


def gauss_newton_level(prob, ox, oy, res, pts, x, y, th, n_iter, lam, gx, gy, gth, max_angle_step):
    """kernels.gauss_newton_level; the prior Lambda is diagonal (Mapper.match builds it so)."""
    H = np.zeros((3, 3))
    sq = 0.0
    level = _Level(prob, ox, oy, res, pts)
    l0, l1, l2 = float(lam[0, 0]), float(lam[1, 1]), float(lam[2, 2])
    inv = level.inv
    i2 = inv * inv
    m = None
    for _ in range(n_iter):
        m, used = level.step(x, y, th)
        if used < 10:
            break
        (h00, h01, h02, r0), (_, h11, h12, r1), (_, _, h22, r2), _ = m.tolist()
        h00, h01, h02, h11, h12, h22 = h00 * i2, h01 * i2, h02 * i2, h11 * i2, h12 * i2, h22 * i2
        d = _solve3(((h00 + l0, h01, h02), (h01, h11 + l1, h12), (h02, h12, h22 + l2)),
                    (-r0 * inv + l0 * (gx - x), -r1 * inv + l1 * (gy - y), -r2 * inv + l2 * (gth - th)))
        if d is None:
            break
        d0, d1, d2 = d
        d2 = max(-max_angle_step, min(max_angle_step, d2))
        x, y, th = x + d0, y + d1, th + d2
        if abs(d0) < 2e-4 and abs(d1) < 2e-4 and abs(d2) < 5e-5:  # converged: a fifth of a mm, 10 arcsec
            break
    if m is not None:
        H, _, sq = _scaled(m, inv)
    return x, y, th, H, sq


def _endpoint_cells(pts, x, y, th, ox, oy, inv):
    c, s = math.cos(th), math.sin(th)
    ej = np.floor((c * pts[:, 0] - s * pts[:, 1] + x - ox) * inv).astype(np.int64)
    ei = np.floor((s * pts[:, 0] + c * pts[:, 1] + y - oy) * inv).astype(np.int64)
    return ej, ei


def update_map(logodds, prob, stamp, scan_id, ox, oy, res, pts, x, y, th, sx, sy, l_free, l_occ, l_max):
    """kernels.update_map on all cells of all rays at once: the same integer DDA, the same rule."""
    ny, nx = logodds.shape
    c, s = math.cos(th), math.sin(th)
    inv = 1.0 / res
    j0 = int(math.floor((c * sx - s * sy + x - ox) * inv))
    i0 = int(math.floor((s * sx + c * sy + y - oy) * inv))
    if j0 < 0 or i0 < 0 or j0 >= nx or i0 >= ny:
        return
    ej, ei = _endpoint_cells(pts, x, y, th, ox, oy, inv)
    inside = (ej >= 0) & (ei >= 0) & (ej < nx) & (ei < ny)
    ej, ei = ej[inside], ei[inside]
    dj, di = ej - j0, ei - i0
    n = np.maximum(np.abs(dj), np.abs(di))
    ray = np.repeat(np.arange(len(n)), n)
    step = np.arange(int(n.sum()), dtype=np.float64) - np.repeat((np.cumsum(n) - n).astype(np.float64), n)
    # floor((2 step d + n) / 2n) in float64: numerator and denominator are exact integers, so the
    # correctly rounded quotient is exact where it is an integer and at least 1/2n away from one
    # elsewhere; its floor is the integer division's, at a quarter of int64 division's cost.
    two_n = (2.0 * n)[ray]
    nn = n[ray].astype(np.float64)
    cj = j0 + np.floor((2.0 * step * dj[ray] + nn) / two_n).astype(np.intp)
    ci = i0 + np.floor((2.0 * step * di[ray] + nn) / two_n).astype(np.intp)
    ends = ei * nx + ej
    crossed = ci * nx + cj
    flat_stamp, flat_l, flat_p = stamp.reshape(-1), logodds.reshape(-1), prob.reshape(-1)
    end_mark = 3 * scan_id + 1
    flat_stamp[ends] = end_mark
    crossed = crossed[flat_stamp[crossed] != end_mark]
    # Rays near the sensor share most cells: one entry per cell, found by letting every entry write
    # its own number into the stamp grid and keeping those whose number stayed (numba needs no such
    # step: it checks the stamp cell by cell).
    mark = -1 - np.arange(len(crossed))
    flat_stamp[crossed] = mark
    crossed = crossed[flat_stamp[crossed] == mark]
    lf = np.maximum(flat_l[crossed].astype(np.float64) + l_free, -l_max)  # float64 then stored, as numba does
    flat_l[crossed] = lf
    flat_p[crossed] = 1.0 - 1.0 / (1.0 + np.exp(lf))
    flat_stamp[crossed] = 3 * scan_id
    lo = np.minimum(flat_l[ends].astype(np.float64) + l_occ, l_max)
    flat_l[ends] = lo
    flat_p[ends] = 1.0 - 1.0 / (1.0 + np.exp(lo))
    flat_stamp[ends] = 3 * scan_id + 2


def correlative_search(prob, ox, oy, res, pts, x, y, th, half_xy, step_xy, half_th, step_th):
    ny, nx = prob.shape
    inv = 1.0 / res
    n_xy = int(round(half_xy / step_xy))
    n_th = int(round(half_th / step_th))
    offs = np.arange(-n_xy, n_xy + 1)
    best, bx, by, bth = -1.0, x, y, th
    for a in range(-n_th, n_th + 1):
        t = th + a * step_th
        c, s = math.cos(t), math.sin(t)
        rx = c * pts[:, 0] - s * pts[:, 1]
        ry = s * pts[:, 0] + c * pts[:, 1]
        for u in offs:
            cx = x + u * step_xy
            j = np.floor((rx + cx - ox) * inv).astype(np.int64)
            cy = y + offs[:, None] * step_xy
            i = np.floor((ry[None, :] + cy - oy) * inv).astype(np.int64)
            jj = np.broadcast_to(j, i.shape)
            ok = (i >= 0) & (jj >= 0) & (i < ny) & (jj < nx)
            vals = np.where(ok, prob[np.clip(i, 0, ny - 1), np.clip(jj, 0, nx - 1)], 0.0).sum(axis=1)
            v = int(np.argmax(vals))
            if vals[v] > best:
                best, bx, by, bth = float(vals[v]), cx, y + offs[v] * step_xy, t
    return bx, by, bth, best / max(pts.shape[0], 1)


def insert_relief(zmin, zmax, ox, oy, res, xyz):
    ny, nx = zmin.shape
    j = np.floor((xyz[:, 0] - ox) / res).astype(np.int64)
    i = np.floor((xyz[:, 1] - oy) / res).astype(np.int64)
    ok = (i >= 0) & (j >= 0) & (i < ny) & (j < nx)
    np.minimum.at(zmin, (i[ok], j[ok]), xyz[ok, 2])
    np.maximum.at(zmax, (i[ok], j[ok]), xyz[ok, 2])


def flat_places(zmin, zmax, ox, oy, res, xy, relief, min_seen):
    ny, nx = zmin.shape
    inv = 1.0 / res
    j = np.floor((xy[:, 0] - ox) * inv).astype(np.int64)
    i = np.floor((xy[:, 1] - oy) * inv).astype(np.int64)
    out = np.zeros(len(xy), dtype=bool)
    ok = (i >= 1) & (j >= 1) & (i < ny - 1) & (j < nx - 1)
    ii = i[ok][:, None] + np.repeat(np.arange(-1, 2), 3)[None, :]
    jj = j[ok][:, None] + np.tile(np.arange(-1, 2), 3)[None, :]
    lo, hi = zmin[ii, jj], zmax[ii, jj]
    seen = lo <= hi
    lo = np.where(seen, lo, np.inf)
    hi = np.where(seen, hi, -np.inf)
    out[ok] = seen[:, 4] & (seen.sum(axis=1) >= min_seen) & (hi.max(axis=1) - lo.min(axis=1) < relief)
    return out


def matcher_points(ranges, directions, offset, lo, hi, zmin, zmax, ox, oy, res, x, y, th, relief, min_seen, use_ground):
    """kernels.matcher_points."""
    r = ranges.astype(np.float64)
    with np.errstate(invalid="ignore"):
        ok = (r >= lo) & (r <= hi)
    base = r[ok, None] * directions[ok, :2] + offset[:2]
    if not use_ground:
        return np.ascontiguousarray(base), 0
    c, s = math.cos(th), math.sin(th)
    wxy = base @ np.array([[c, s], [-s, c]]) + (x, y)
    on_ground = flat_places(zmin, zmax, ox, oy, res, wxy, relief, min_seen)
    return np.ascontiguousarray(base[~on_ground]), int(on_ground.sum())


def voxel_first(pts, cell, stamp, half, scan_id):
    """kernels.voxel_first: the first point per cell, in order (the stamp grid is not needed here)."""
    key = np.floor(pts / cell).astype(np.int64)
    _, first = np.unique(key[:, 0] * 1_000_003 + key[:, 1], return_index=True)
    return np.sort(first)
