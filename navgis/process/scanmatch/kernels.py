"""The hot loops of the matcher, compiled with numba.

Written by hand: hector_mapping is C++/ROS-only, and no Python library offers scan-to-map Gauss-
Newton on a bilinearly interpolated occupancy grid. The maths is hector's (Kohlbrecher et al.
2011; the thesis's eqs. 3.8-3.13): minimise sum (1 - M(S_i(xi)))^2 over the pose xi = (x, y, theta).
Grids use cell centres at origin + (index + 0.5) * res; row = y, column = x.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .branch_bound import search as _branch_and_bound

# whole-cell windows of at least this many cells each way are searched by branch and bound: narrower,
# the bounds' tables cost more than the brute force
BRANCH_AND_BOUND_FROM = 4


@numba.njit(cache=True, inline="always")
def _sample(prob, fx, fy):
    """Bilinear value and gradient (per cell) of `prob` at continuous cell coordinates."""
    ny, nx = prob.shape
    j0 = int(math.floor(fx))
    i0 = int(math.floor(fy))
    if j0 < 0 or i0 < 0 or j0 + 1 >= nx or i0 + 1 >= ny:
        return 0.0, 0.0, 0.0, False
    a = fx - j0
    b = fy - i0
    m00, m01 = prob[i0, j0], prob[i0, j0 + 1]
    m10, m11 = prob[i0 + 1, j0], prob[i0 + 1, j0 + 1]
    v = (1 - b) * ((1 - a) * m00 + a * m01) + b * ((1 - a) * m10 + a * m11)
    gx = (1 - b) * (m01 - m00) + b * (m11 - m10)
    gy = (1 - a) * (m10 - m00) + a * (m11 - m01)
    return v, gx, gy, True


@numba.njit(cache=True)
def gauss_newton_step(prob, ox, oy, res, pts, x, y, th):
    """One Gauss-Newton step. pts: (N, 2) in base_link. Returns H (3x3), b (3), residual sum, points used."""
    c, s = math.cos(th), math.sin(th)
    H = np.zeros((3, 3))
    bvec = np.zeros(3)
    sq = 0.0
    used = 0
    inv = 1.0 / res
    for k in range(pts.shape[0]):
        px, py = pts[k, 0], pts[k, 1]
        wx = c * px - s * py + x
        wy = s * px + c * py + y
        v, gx, gy, ok = _sample(prob, (wx - ox) * inv - 0.5, (wy - oy) * inv - 0.5)
        if not ok:
            continue
        gx *= inv
        gy *= inv
        r = 1.0 - v
        dth = gx * (-s * px - c * py) + gy * (c * px - s * py)
        J0, J1, J2 = gx, gy, dth
        H[0, 0] += J0 * J0
        H[0, 1] += J0 * J1
        H[0, 2] += J0 * J2
        H[1, 1] += J1 * J1
        H[1, 2] += J1 * J2
        H[2, 2] += J2 * J2
        bvec[0] += J0 * r
        bvec[1] += J1 * r
        bvec[2] += J2 * r
        sq += r * r
        used += 1
    H[1, 0] = H[0, 1]
    H[2, 0] = H[0, 2]
    H[2, 1] = H[1, 2]
    return H, bvec, sq, used


@numba.njit(cache=True, inline="always")
def _dda_step(q, r, two_d, two_n):
    r += two_d
    if r >= two_n:
        return q + 1, r - two_n
    if r < 0:
        return q - 1, r + two_n
    return q, r


@numba.njit(cache=True)
def update_map(logodds, prob, stamp, scan_id, ox, oy, res, pts, x, y, th, sx, sy, l_free, l_occ, l_max, n_rays, tail,
               short):
    """Ray-trace one scan into the log-odds grid: every cell a ray crosses is free once, every
    endpoint cell occupied once, and an endpoint beats a crossing (order-independent, so that the
    numpy fallback, which works on all cells of all rays at once, gives the same grid).

    Rays are walked by integer DDA: step k of n = max(|dj|, |di|) is at j0 + round(k dj / n),
    rounded half up, in integers (exact in numba and numpy alike).
    (sx, sy): sensor origin in base_link. Keeps `prob` (1 - 1/(1+e^l)) current on touched cells only.
    Rays to the first `n_rays` points are traced whole; to the rest (surface cells filled in
    between returns) only over their last `tail` cells: what lies in front of a far wall between
    two beams more than a cell apart, where no return's ray passes. A ray's last
    `short[k]` cells before its endpoint are not carved: its range may be that far off (an empty
    array: none).
    """
    ny, nx = logodds.shape
    c, s = math.cos(th), math.sin(th)
    inv = 1.0 / res
    x0w = c * sx - s * sy + x
    y0w = s * sx + c * sy + y
    j0 = int(math.floor((x0w - ox) * inv))
    i0 = int(math.floor((y0w - oy) * inv))
    if j0 < 0 or i0 < 0 or j0 >= nx or i0 >= ny:
        return
    free, end, done = 3 * scan_id, 3 * scan_id + 1, 3 * scan_id + 2  # this scan's marks, unlike any other's
    n_pts = pts.shape[0]
    ej = np.empty(n_pts, dtype=np.int64)
    ei = np.empty(n_pts, dtype=np.int64)
    for k in range(n_pts):
        px, py = pts[k, 0], pts[k, 1]
        ej[k] = int(math.floor((c * px - s * py + x - ox) * inv))
        ei[k] = int(math.floor((s * px + c * py + y - oy) * inv))
        if 0 <= ej[k] < nx and 0 <= ei[k] < ny:
            stamp[ei[k], ej[k]] = end
    for k in range(n_pts):
        j1, i1 = ej[k], ei[k]
        if j1 < 0 or i1 < 0 or j1 >= nx or i1 >= ny:
            continue
        dj, di = j1 - j0, i1 - i0
        n = max(abs(dj), abs(di))
        if n == 0:
            continue
        first = 0 if k < n_rays else max(0, n - tail)
        last = n - short[k] if short.shape[0] > 0 else n
        # floor((2 step d + n) / 2n) kept as quotient and remainder: no division per cell
        # (Python's // and %, which numba keeps: the remainder is never negative).
        two_n = 2 * n
        qj, rj = j0 + (2 * first * dj + n) // two_n, (2 * first * dj + n) % two_n
        qi, ri = i0 + (2 * first * di + n) // two_n, (2 * first * di + n) % two_n
        for step in range(first, last):
            if step > first:
                qj, rj = _dda_step(qj, rj, 2 * dj, two_n)
                qi, ri = _dda_step(qi, ri, 2 * di, two_n)
            j, i = qj, qi
            if stamp[i, j] != free and stamp[i, j] != end:
                stamp[i, j] = free
                l = max(logodds[i, j] + l_free, -l_max)
                logodds[i, j] = l
                prob[i, j] = 1.0 - 1.0 / (1.0 + math.exp(l))
    for k in range(n_pts):
        j1, i1 = ej[k], ei[k]
        if 0 <= j1 < nx and 0 <= i1 < ny and stamp[i1, j1] == end:
            stamp[i1, j1] = done  # once per scan
            l = min(logodds[i1, j1] + l_occ, l_max)
            logodds[i1, j1] = l
            prob[i1, j1] = 1.0 - 1.0 / (1.0 + math.exp(l))


@numba.njit(cache=True)
def correlative_search(prob, ox, oy, res, pts, x, y, th, half_xy, step_xy, half_th, step_th):
    """The best pose on a window around (x, y, th): the sum of occupancy at the endpoints.

    Olson's correlative matching, used where Gauss-Newton cannot be trusted to converge: a loop
    closure starts from a guess that can be off by a metre after a long drive. A wide window in
    whole cells is searched by branch and bound instead (branch_bound.py: the same answer).
    """
    n_xy = int(round(half_xy / step_xy))
    if step_xy == res and n_xy >= BRANCH_AND_BOUND_FROM and pts.shape[0] > 0:
        return _branch_and_bound(prob, ox, oy, res, pts, x, y, th, n_xy, int(round(half_th / step_th)), step_th)
    return brute_force_search(prob, ox, oy, res, pts, x, y, th, half_xy, step_xy, half_th, step_th)


@numba.njit(cache=True)
def brute_force_search(prob, ox, oy, res, pts, x, y, th, half_xy, step_xy, half_th, step_th):
    """Every pose of the window scored: the first of the best in the order angle, x, y."""
    ny, nx = prob.shape
    inv = 1.0 / res
    best, bx, by, bth = -1.0, x, y, th
    n_xy = int(round(half_xy / step_xy))
    n_th = int(round(half_th / step_th))
    rx = np.empty(pts.shape[0])
    ry = np.empty(pts.shape[0])
    for a in range(-n_th, n_th + 1):
        t = th + a * step_th
        c, s = math.cos(t), math.sin(t)
        for k in range(pts.shape[0]):
            rx[k] = c * pts[k, 0] - s * pts[k, 1]
            ry[k] = s * pts[k, 0] + c * pts[k, 1]
        for u in range(-n_xy, n_xy + 1):
            cx = x + u * step_xy
            for v in range(-n_xy, n_xy + 1):
                cy = y + v * step_xy
                sc = 0.0
                for k in range(pts.shape[0]):
                    j = int(math.floor((rx[k] + cx - ox) * inv))
                    i = int(math.floor((ry[k] + cy - oy) * inv))
                    if i >= 0 and j >= 0 and i < ny and j < nx:
                        sc += prob[i, j]
                if sc > best:
                    best, bx, by, bth = sc, cx, cy, t
    return bx, by, bth, best / max(pts.shape[0], 1)


@numba.njit(cache=True)
def _solve3(a, b):
    """3x3 solve by Cramer's rule (a Python-level np.linalg.solve costs more than the whole GN step)."""
    det = (a[0, 0] * (a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]) - a[0, 1] * (a[1, 0] * a[2, 2] - a[1, 2] * a[2, 0])
           + a[0, 2] * (a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]))
    out = np.zeros(3)
    if abs(det) <= 1e-12:
        return out, False
    for c in range(3):
        m = a.copy()
        for r in range(3):
            m[r, c] = b[r]
        out[c] = (m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]) - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
                  + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0])) / det
    return out, True


@numba.njit(cache=True)
def gauss_newton_level(prob, ox, oy, res, pts, x, y, th, n_iter, lam, gx, gy, gth, max_angle_step):
    """n_iter Gauss-Newton steps on one level, with the prior Lambda (xi_prior - xi) in the normal equations."""
    H = np.zeros((3, 3))
    sq = 0.0
    for _ in range(n_iter):
        H, b, sq, used = gauss_newton_step(prob, ox, oy, res, pts, x, y, th)
        if used < 10:
            break
        rhs = b.copy()
        rhs[0] += lam[0, 0] * (gx - x)
        rhs[1] += lam[1, 1] * (gy - y)
        rhs[2] += lam[2, 2] * (gth - th)
        d, ok = _solve3(H + lam, rhs)
        if not ok:
            break
        d[2] = max(-max_angle_step, min(max_angle_step, d[2]))
        x, y, th = x + d[0], y + d[1], th + d[2]
        if abs(d[0]) < 2e-4 and abs(d[1]) < 2e-4 and abs(d[2]) < 5e-5:  # converged: a fifth of a mm, 10 arcsec
            break
    return x, y, th, H, sq


@numba.njit(cache=True)
def insert_relief(zmin, zmax, ox, oy, res, xyz):  # pragma: no cover - numba
    ny, nx = zmin.shape
    inv = 1.0 / res
    for k in range(xyz.shape[0]):
        j = int(math.floor((xyz[k, 0] - ox) * inv))
        i = int(math.floor((xyz[k, 1] - oy) * inv))
        if i < 0 or j < 0 or i >= ny or j >= nx:
            continue
        z = xyz[k, 2]
        if z < zmin[i, j]:
            zmin[i, j] = z
        if z > zmax[i, j]:
            zmax[i, j] = z


@numba.njit(cache=True, inline="always")
def _flat_one(zmin, zmax, ox, oy, inv, x, y, relief, min_seen):  # pragma: no cover - numba
    ny, nx = zmin.shape
    j = int(math.floor((x - ox) * inv))
    i = int(math.floor((y - oy) * inv))
    if i < 1 or j < 1 or i >= ny - 1 or j >= nx - 1 or zmin[i, j] > zmax[i, j]:
        return False
    lo, hi = np.inf, -np.inf
    seen = 0
    for di in range(-1, 2):
        for dj in range(-1, 2):
            a, b = zmin[i + di, j + dj], zmax[i + di, j + dj]
            if a <= b:
                seen += 1
                lo = min(lo, a)
                hi = max(hi, b)
    return seen >= min_seen and hi - lo < relief


@numba.njit(cache=True)
def flat_places(zmin, zmax, ox, oy, res, xy, relief, min_seen):  # pragma: no cover - numba
    """True where the cell of a point and at least `min_seen` of the 3x3 around it were seen, and
    nothing in the seen ones stands out."""
    inv = 1.0 / res
    out = np.zeros(xy.shape[0], dtype=np.bool_)
    for k in range(xy.shape[0]):
        out[k] = _flat_one(zmin, zmax, ox, oy, inv, xy[k, 0], xy[k, 1], relief, min_seen)
    return out


@numba.njit(cache=True)
def matcher_points(ranges, directions, offset, lo, hi, zmin, zmax, ox, oy, res, x, y, th, relief, min_seen,
                   use_ground, vx, vy, vth, beam_dt):  # pragma: no cover - numba
    """A scan's returns within [lo, hi] in base_link (x, y) at the scan's stamp, without those
    that end on flat ground when `use_ground` (placed at the guess x, y, th): matcher.scan_xy and
    the ground test in one pass, because per scan their dozen numpy calls cost more than the work.
    Beam k left `k * beam_dt` after the stamp, while base_link moved at (vx, vy, vth) in its own
    frame: each return is carried back to where base_link was at the stamp. Returns the points,
    their beam numbers and how many returns were left out as ground."""
    n = ranges.shape[0]
    out = np.empty((n, 2))
    beam = np.empty(n, dtype=np.int64)
    c, s = math.cos(th), math.sin(th)
    inv = 1.0 / res
    m = 0
    n_ground = 0
    for k in range(n):
        r = np.float64(ranges[k])
        if not (r >= lo and r <= hi):  # NaN and inf compare False
            continue
        px = r * directions[k, 0] + offset[0]
        py = r * directions[k, 1] + offset[1]
        # a = vth * tau is at most a few hundredths of a radian: two terms of each series are exact
        # to 1e-9, and written out they are the same floats in the numpy fallback
        tau = k * beam_dt
        a = vth * tau
        ca, sa = 1.0 - 0.5 * a * a, a - a * a * a / 6.0
        bx = ca * px - sa * py + vx * tau
        by = sa * px + ca * py + vy * tau
        if use_ground and _flat_one(zmin, zmax, ox, oy, inv, x + c * bx - s * by, y + s * bx + c * by, relief, min_seen):
            n_ground += 1
            continue
        out[m, 0] = bx
        out[m, 1] = by
        beam[m] = k
        m += 1
    return out[:m].copy(), beam[:m].copy(), n_ground


@numba.njit(cache=True)
def voxel_first(pts, cell, stamp, half, scan_id):  # pragma: no cover - numba
    """Indices of the first point in each cell, in order: matcher.voxel_filter without sorting.

    `stamp` is a (2 half, 2 half) grid around base_link marked with the scan's id, so it is
    reused scan after scan without clearing; points outside it are kept."""
    n = pts.shape[0]
    keep = np.empty(n, dtype=np.int64)
    m = 0
    inv = 1.0 / cell
    for k in range(n):
        j = int(math.floor(pts[k, 0] * inv)) + half
        i = int(math.floor(pts[k, 1] * inv)) + half
        if i < 0 or j < 0 or i >= stamp.shape[0] or j >= stamp.shape[1]:
            keep[m] = k
            m += 1
        elif stamp[i, j] != scan_id:
            stamp[i, j] = scan_id
            keep[m] = k
            m += 1
    return keep[:m]


@numba.njit(cache=True)
def mark_moved(old, mx, my, ma, rp, a0, inc, sx, sy, margin, per_m, grid, half, cell, stamp_id):  # pragma: no cover
    """Mark (3x3 cells of `grid`, in the car's frame, with `stamp_id`) the returns of an older scan
    that this scan saw through: `old` (its returns in its own car frame) carried to this car frame,
    which sits at (mx, my, ma) in the older one, and compared with this scan's planar ranges `rp`
    (NaN: no return) at their bearing from the sensor (sx, sy); beam k looks along a0 + k inc.
    Each is marked where it was in the car's frame. Returns how many were seen through.
    (Marking the whole way from where it would stand to there, for things that move slower than the
    car, was worse: over 16 random patches and the named scenes, ATE p90 164 cm against 118.)"""
    c, s = math.cos(ma), math.sin(ma)
    n = rp.shape[0]
    inv = 1.0 / cell
    two_pi = 2.0 * math.pi
    count = 0
    for k in range(old.shape[0]):
        dx = old[k, 0] - mx
        dy = old[k, 1] - my
        qx = c * dx + s * dy - sx
        qy = -s * dx + c * dy - sy
        rho = math.hypot(qx, qy)
        d = (math.atan2(qy, qx) - a0) % two_pi
        if inc < 0.0 and d > 0.0:
            d -= two_pi
        j = int(math.floor(d / inc))
        if j < 0 or j + 1 >= n:
            continue
        r1 = rp[j]
        r2 = rp[j + 1]
        if not (r1 > 0.0 and r2 > 0.0) or min(r1, r2) <= rho + margin + per_m * rho:
            continue
        ci = int(math.floor(old[k, 1] * inv)) + half
        cj = int(math.floor(old[k, 0] * inv)) + half
        for i in range(max(ci - 1, 0), min(ci + 2, grid.shape[0])):
            for jj in range(max(cj - 1, 0), min(cj + 2, grid.shape[1])):
                grid[i, jj] = stamp_id
        count += 1
    return count


@numba.njit(cache=True)
def marked(pts, grid, half, cell, stamp_id):  # pragma: no cover - numba
    """Which points (car frame) fall in a cell of `grid` marked with `stamp_id`."""
    out = np.zeros(pts.shape[0], dtype=np.bool_)
    inv = 1.0 / cell
    for k in range(pts.shape[0]):
        i = int(math.floor(pts[k, 1] * inv)) + half
        j = int(math.floor(pts[k, 0] * inv)) + half
        if 0 <= i < grid.shape[0] and 0 <= j < grid.shape[1]:
            out[k] = grid[i, j] == stamp_id
    return out
