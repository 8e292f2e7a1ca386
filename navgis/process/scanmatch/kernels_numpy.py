"""The matcher's kernels in plain numpy: the fallback where numba is not available.

Same arithmetic as kernels.py, vectorised over the points (and, for the map update, over every
cell of every ray at once), so that both give the same trajectories; tests/test_kernels_numpy.py
checks it. Select it with MatcherSettings(backend="numpy") or NAVGIS_KERNELS=numpy.
"""

from __future__ import annotations

import math

import numpy as np


_last_scan: list = [None, None, 0.0]


def _per_scan(pts):
    """The points as rows (x, y, 1), and their reach, shared by the three levels of one match
    (the same array object): built per level they cost a tenth of the matching."""
    if _last_scan[0] is not pts:
        h = np.empty((3, len(pts)))
        h[:2] = pts.T
        h[2] = 1.0
        _last_scan[:] = [pts, h, float(np.sqrt((h[0] * h[0] + h[1] * h[1]).max())) if len(pts) else 0.0]
    return _last_scan[1], _last_scan[2]


class _Level:
    """What every step on one grid shares: numpy's per-call overhead (a few µs, more than the
    arithmetic at a few hundred points) makes even a tuple-to-array conversion count. The points
    are kept as rows (3, N), so that every array below is contiguous."""

    def __init__(self, prob, ox, oy, res, pts):
        ny, nx = prob.shape
        self.flat, self.ox, self.oy, self.inv, self.nx, self.ny = prob.reshape(-1), ox, oy, 1.0 / res, nx, ny
        self.hi = np.array([[nx - 1], [ny - 1]], dtype=np.float64)
        self.pts_h, reach_m = _per_scan(pts)
        self.reach = reach_m / res + 1.0
        self.a = np.zeros((4, 3))
        self.stride = np.array([1.0, float(nx)])

    def step(self, x, y, th):
        """kernels.gauss_newton_step over all points at once: one product places every point in
        cell units and turns it into the map's axes, four gathers take the corners, one product
        sums H, b and the squared residual."""
        c, s, inv = math.cos(th), math.sin(th), self.inv
        a = self.a
        a[0, 0], a[0, 1], a[1, 0], a[1, 1] = c * inv, -s * inv, s * inv, c * inv
        a[0, 2], a[1, 2] = (x - self.ox) * inv - 0.5, (y - self.oy) * inv - 0.5
        a[2, 0], a[2, 1], a[3, 0], a[3, 1] = c, -s, s, c
        fw = np.dot(a, self.pts_h)                       # (4, N): column, row; then the rotated point
        f = fw[:2]
        # every point lies within `reach` cells of the pose: when that circle is inside, so are they;
        # else a cell and its +1 neighbours must be inside (and f >= 0, where truncation is floor)
        if not (self.reach < a[0, 2] < self.nx - self.reach and self.reach < a[1, 2] < self.ny - self.reach) and (
                f.min() < 0 or not (f < self.hi).all()):
            fw = fw[:, (f >= 0).all(axis=0) & (f < self.hi).all(axis=0)]
            f = fw[:2]
        whole = np.trunc(f)
        a_, b_ = f - whole
        # the flat index as a product of exact integers in float64: one cast instead of three int ops
        k = np.dot(self.stride, whole).astype(np.intp)
        flat, nx = self.flat, self.nx
        # four gathers of contiguous corners: an (N, 4) index built by broadcasting, or a strided
        # (2, 2) view of the grid, cost twice as much
        m00, m01, m10, m11 = flat[k], flat[k + 1], flat[k + nx], flat[k + (nx + 1)]  # float32, as numba reads them
        dx0 = m01 - m00
        dy0 = m10 - m00
        cross = m11 - m10
        cross -= dx0                                     # the bilinear's a b term
        jr = np.empty((4, len(k)))
        gx, gy, gth, val = jr
        np.multiply(b_, cross, out=gx)
        gx += dx0
        np.multiply(a_, cross, out=gy)
        gy += dy0
        np.multiply(gy, fw[2], out=gth)
        gth -= gx * fw[3]
        np.multiply(a_, dx0, out=val)
        val += m00
        val += b_ * gy
        val -= 1.0                                      # minus the residual 1 - M(S(xi))
        return np.dot(jr, jr.T), int(len(k))


def _scaled(m, inv):
    """H, b and the squared residual from jr @ jr.T: gradients are per cell (inv times smaller than
    per metre) and the residual's sign is flipped."""
    return m[:3, :3] * (inv * inv), m[:3, 3] * -inv, float(m[3, 3])


def gauss_newton_step(prob, ox, oy, res, pts, x, y, th):
    m, used = _Level(prob, ox, oy, res, pts).step(x, y, th)
    return (*_scaled(m, 1.0 / res), used)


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
        # H + Lambda and b + Lambda (xi_prior - xi), solved by Cramer's rule written out in
        # kernels._solve3's order of operations (function calls cost more than the arithmetic here)
        a, b, c = h00 * i2 + l0, h01 * i2, h02 * i2
        e, f, i = h11 * i2 + l1, h12 * i2, h22 * i2 + l2
        d, g, h = b, c, f
        r0, r1, r2 = -r0 * inv + l0 * (gx - x), -r1 * inv + l1 * (gy - y), -r2 * inv + l2 * (gth - th)
        det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
        if abs(det) <= 1e-12:
            break
        d0 = (r0 * (e * i - f * h) - b * (r1 * i - f * r2) + c * (r1 * h - e * r2)) / det
        d1 = (a * (r1 * i - f * r2) - r0 * (d * i - f * g) + c * (d * r2 - r1 * g)) / det
        d2 = (a * (e * r2 - r1 * h) - b * (d * r2 - r1 * g) + r0 * (d * h - e * g)) / det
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


def update_map(logodds, prob, stamp, scan_id, ox, oy, res, pts, x, y, th, sx, sy, l_free, l_occ, l_max, n_rays, tail,
               short):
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
    whole = np.arange(len(pts)) < n_rays
    ej, ei, whole = ej[inside], ei[inside], whole[inside]
    dj, di = ej - j0, ei - i0
    n = np.maximum(np.abs(dj), np.abs(di))
    first = np.where(whole, 0, np.maximum(n - tail, 0))
    count = np.maximum(n - short[inside] - first, 0) if len(short) else n - first
    # The DDA's floor((2 step d + n) / 2n) is step * sign(d) along the major axis (|d| = n), so only
    # the minor axis needs it. In float64, not int64, whose division costs four times as much:
    # numerator and denominator are exact integers, so the correctly rounded quotient is exact
    # where it is an integer and at least 1/2n away from one elsewhere, and its floor is the
    # integer division's. Each cell is then start + step * major stride + minor * minor stride
    # (exact below 2^53), cast once; in place throughout, as temporaries cost as much as the arithmetic.
    major_j = np.abs(dj) >= np.abs(di)
    sgn_j, sgn_i = np.sign(dj), np.sign(di)
    major_stride = np.where(major_j, sgn_j, sgn_i * nx).astype(np.float64)
    minor_stride = np.where(major_j, nx, 1).astype(np.float64)
    minor_d = np.where(major_j, di, dj).astype(np.float64)
    nf = n.astype(np.float64)
    step = np.arange(int(count.sum()), dtype=np.float64)
    step -= np.repeat((np.cumsum(count) - count - first).astype(np.float64), count)
    # (step d + n/2) / n: numerator and denominator halved, the same quotient
    minor = np.repeat(minor_d, count)
    minor *= step
    minor += np.repeat(nf * 0.5, count)
    minor /= np.repeat(nf, count)
    np.floor(minor, out=minor)
    minor *= np.repeat(minor_stride, count)
    step *= np.repeat(major_stride, count)
    step += minor
    step += float(i0 * nx + j0)
    crossed = step.astype(np.intp)
    ends = ei * nx + ej
    flat_stamp, flat_l, flat_p = stamp.reshape(-1), logodds.reshape(-1), prob.reshape(-1)
    # Rays overlap (each cell is listed 2-8 times): each listing writes its own position, negative
    # so that no mark of a scan equals it; the endpoints then overwrite theirs, and a listing that
    # still finds its own position is the last of a crossed cell that is no endpoint.
    pos = np.arange(-1, -1 - len(crossed), -1, dtype=stamp.dtype)
    flat_stamp[crossed] = pos
    flat_stamp[ends] = 3 * scan_id + 1
    crossed = crossed[flat_stamp[crossed] == pos]
    lf = flat_l[crossed].astype(np.float64)             # float64 then stored, as numba does
    lf += l_free
    np.maximum(lf, -l_max, out=lf)
    flat_l[crossed] = lf
    np.exp(lf, out=lf)                                   # 1 - 1 / (1 + e^l), in numba's order
    lf += 1.0
    np.divide(1.0, lf, out=lf)
    np.subtract(1.0, lf, out=lf)
    flat_p[crossed] = lf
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
    """kernels.flat_places."""
    return _flat(zmin, zmax, ox, oy, res, xy[:, 0], xy[:, 1], relief, min_seen)


def _flat(zmin, zmax, ox, oy, res, wx, wy, relief, min_seen):
    """Unseen cells hold +inf (lowest) and -inf (highest), so the minimum and maximum over the 3x3
    leave them out by themselves."""
    ny, nx = zmin.shape
    inv = 1.0 / res
    j = np.floor((wx - ox) * inv).astype(np.int64)
    i = np.floor((wy - oy) * inv).astype(np.int64)
    out = np.zeros(len(wx), dtype=bool)
    ok = (i >= 1) & (j >= 1) & (i < ny - 1) & (j < nx - 1)
    # (9, N): the reductions then run across rows, which numpy does far faster than along short rows
    idx = np.array([-nx - 1, -nx, -nx + 1, -1, 0, 1, nx - 1, nx, nx + 1])[:, None] + (i[ok] * nx + j[ok])
    lo, hi = zmin.reshape(-1)[idx], zmax.reshape(-1)[idx]
    seen = lo <= hi
    # a byte sum counts the nine at a third of count_nonzero's cost
    n_seen = seen.view(np.uint8).sum(axis=0, dtype=np.uint8)
    out[ok] = seen[4] & (n_seen >= min_seen) & (hi.max(axis=0) - lo.min(axis=0) < relief)
    return out


def matcher_points(ranges, directions, offset, lo, hi, zmin, zmax, ox, oy, res, x, y, th, relief, min_seen, use_ground,
                   vx, vy, vth, beam_dt):
    """kernels.matcher_points, on columns: the same expressions in the same order, so the same floats."""
    r = ranges.astype(np.float64)
    beam = np.flatnonzero((r >= lo) & (r <= hi))  # NaN compares False, silently
    r = r[beam]
    bx = r * directions[beam, 0]
    bx += offset[0]
    by = r * directions[beam, 1]
    by += offset[1]
    if beam_dt != 0.0 and (vx != 0.0 or vy != 0.0 or vth != 0.0):
        tau = beam * beam_dt
        a = vth * tau
        ca, sa = 1.0 - 0.5 * a * a, a - a * a * a / 6.0   # kernels.matcher_points' series
        bx, by = ca * bx - sa * by + vx * tau, sa * bx + ca * by + vy * tau
    if use_ground:
        c, s = math.cos(th), math.sin(th)
        keep = ~_flat(zmin, zmax, ox, oy, res, x + c * bx - s * by, y + s * bx + c * by, relief, min_seen)
        n_ground = len(beam) - int(np.count_nonzero(keep))
        bx, by, beam = bx[keep], by[keep], beam[keep]
    else:
        n_ground = 0
    out = np.empty((len(beam), 2))
    out[:, 0] = bx
    out[:, 1] = by
    return out, beam, n_ground


def voxel_first(pts, cell, stamp, half, scan_id):
    """kernels.voxel_first: the first point per cell, in order (the stamp grid is not needed here)."""
    key = np.floor(pts / cell).astype(np.int64)
    _, first = np.unique(key[:, 0] * 1_000_003 + key[:, 1], return_index=True)
    return np.sort(first)


def mark_moved(old, mx, my, ma, rp, a0, inc, sx, sy, margin, per_m, grid, half, cell, stamp_id):
    """kernels.mark_moved, on columns."""
    c, s = math.cos(ma), math.sin(ma)
    n = rp.shape[0]
    two_pi = 2.0 * math.pi
    dx = old[:, 0] - mx
    dy = old[:, 1] - my
    qx = c * dx + s * dy - sx
    qy = -s * dx + c * dy - sy
    rho = np.hypot(qx, qy)
    d = np.mod(np.arctan2(qy, qx) - a0, two_pi)
    if inc < 0.0:
        d = np.where(d > 0.0, d - two_pi, d)
    j = np.floor(d / inc).astype(np.int64)
    inside = (j >= 0) & (j + 1 < n)
    jc = np.clip(j, 0, max(n - 2, 0))
    r1, r2 = rp[jc], rp[jc + 1]
    with np.errstate(invalid="ignore"):
        hit = inside & (r1 > 0.0) & (r2 > 0.0) & (np.minimum(r1, r2) > rho + margin + per_m * rho)
    inv = 1.0 / cell
    ci = np.floor(old[hit, 1] * inv).astype(np.int64) + half
    cj = np.floor(old[hit, 0] * inv).astype(np.int64) + half
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            i, jj = ci + di, cj + dj
            ok = (i >= 0) & (i < grid.shape[0]) & (jj >= 0) & (jj < grid.shape[1])
            grid[i[ok], jj[ok]] = stamp_id
    return int(hit.sum())


def marked(pts, grid, half, cell, stamp_id):
    """kernels.marked, on columns."""
    inv = 1.0 / cell
    i = np.floor(pts[:, 1] * inv).astype(np.int64) + half
    j = np.floor(pts[:, 0] * inv).astype(np.int64) + half
    ok = (i >= 0) & (i < grid.shape[0]) & (j >= 0) & (j < grid.shape[1])
    out = np.zeros(len(pts), dtype=bool)
    out[ok] = grid[i[ok], j[ok]] == stamp_id
    return out
