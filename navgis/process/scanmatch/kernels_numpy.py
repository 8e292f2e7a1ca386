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
        # cells are counted from 1 (see step), so the corners' flat offsets start one row and column back
        self.corners = np.array([0, 1, nx, nx + 1], dtype=np.intp) - (nx + 1)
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
        q = self.flat[(cell[:, 0] + cell[:, 1] * self.nx)[:, None] + self.corners]  # float32, promoted exactly below
        rot[0, 0], rot[0, 1], rot[1, 0], rot[1, 1] = c, s, -s, c
        w = w @ rot                                     # the point in the map's axes
        a_, b_ = ab[:, 0], ab[:, 1]
        d = q[:, 1::2] - q[:, 0::2]                     # along x: m01 - m00, m11 - m10
        e0 = q[:, 2] - q[:, 0]
        jr = np.empty((len(q), 4))
        gx, gy = jr[:, 0], jr[:, 1]
        np.multiply(b_, d[:, 1] - d[:, 0], out=gx)
        gx += d[:, 0]
        np.multiply(a_, q[:, 3] - q[:, 1] - e0, out=gy)
        gy += e0
        jr[:, 2] = gy * w[:, 0] - gx * w[:, 1]
        jr[:, 3] = 1.0 - (q[:, 0] + a_ * d[:, 0] + b_ * gy)
        m = jr.T @ jr
        # the gradients above are per cell; per metre they are inv times larger
        return m[:3, :3] * (inv * inv), m[:3, 3] * inv, float(m[3, 3]), int(len(q))


def gauss_newton_step(prob, ox, oy, res, pts, x, y, th):
    return _Level(prob, ox, oy, res, pts).step(x, y, th)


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
    H = np.zeros((3, 3))
    sq = 0.0
    level = _Level(prob, ox, oy, res, pts)
    lm = lam.tolist()
    for _ in range(n_iter):
        H, b, sq, used = level.step(x, y, th)
        if used < 10:
            break
        h = H.tolist()
        b0, b1, b2 = b.tolist()
        rhs = (b0 + lm[0][0] * (gx - x), b1 + lm[1][1] * (gy - y), b2 + lm[2][2] * (gth - th))
        d = _solve3([[h[r][c] + lm[r][c] for c in range(3)] for r in range(3)], rhs)
        if d is None:
            break
        d0, d1, d2 = d
        d2 = max(-max_angle_step, min(max_angle_step, d2))
        x, y, th = x + d0, y + d1, th + d2
        if abs(d0) < 2e-4 and abs(d1) < 2e-4 and abs(d2) < 5e-5:  # converged: a fifth of a mm, 10 arcsec
            break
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
    step = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
    nn = n[ray]
    cj = j0 + (2 * step * dj[ray] + nn) // (2 * nn)
    ci = i0 + (2 * step * di[ray] + nn) // (2 * nn)
    ends = ei * nx + ej
    crossed = ci * nx + cj
    flat_stamp, flat_l, flat_p = stamp.reshape(-1), logodds.reshape(-1), prob.reshape(-1)
    end_mark = 3 * scan_id + 1
    flat_stamp[ends] = end_mark
    crossed = crossed[flat_stamp[crossed] != end_mark]
    # A cell listed twice gets the same value twice: each is updated once, without sorting for unique.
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


def flat_places(zmin, zmax, ox, oy, res, xy, relief):
    ny, nx = zmin.shape
    inv = 1.0 / res
    j = np.floor((xy[:, 0] - ox) * inv).astype(np.int64)
    i = np.floor((xy[:, 1] - oy) * inv).astype(np.int64)
    out = np.zeros(len(xy), dtype=bool)
    ok = (i >= 1) & (j >= 1) & (i < ny - 1) & (j < nx - 1)
    ii = i[ok][:, None] + np.repeat(np.arange(-1, 2), 3)[None, :]
    jj = j[ok][:, None] + np.tile(np.arange(-1, 2), 3)[None, :]
    lo, hi = zmin[ii, jj], zmax[ii, jj]
    seen = np.all(lo <= hi, axis=1)
    out[ok] = seen & (hi.max(axis=1) - lo.min(axis=1) < relief)
    return out


def voxel_first(pts, cell, stamp, half, scan_id):
    """kernels.voxel_first: the first point per cell, in order (the stamp grid is not needed here)."""
    key = np.floor(pts / cell).astype(np.int64)
    _, first = np.unique(key[:, 0] * 1_000_003 + key[:, 1], return_index=True)
    return np.sort(first)
