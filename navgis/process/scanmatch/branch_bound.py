"""Correlative search by branch and bound: the same answer as the brute-force window, found faster.

Hess et al. 2016 (Cartographer's "fast correlative scan matching"): over a window of whole-cell
offsets, a square of 2^h × 2^h offsets cannot score more than the sum, over the points, of the
highest cell each point can reach within it. Those maxima are precomputed per height h, the
window is cut into squares, and a square is opened (into four) only while its bound beats the
best pose found so far. Written by hand: no Python library has it, and the brute force it replaces
took a campus registration 6 s per survey and its pieces another 4 s.

It returns what `kernels.correlative_search` returns: leaves sum the same cells in the same order,
and among equal scores it keeps the first in the brute force's order (angle, then x, then y). A
point's cell at each offset is its cell at the window's corner plus whole cells, which can differ
from the brute force's own rounding only for a point within 1e-12 of a cell edge.
"""

from __future__ import annotations

import math

import numba
import numpy as np

MAX_HEIGHT = 6   # squares of up to 64 × 64 offsets: 12.8 m on a 0.2 m grid


@numba.njit(cache=True)
def _maxima(local, height):  # pragma: no cover - numba
    """levels[h - 1][i, j]: the largest of local[i:i + 2^h, j:j + 2^h] (zero beyond its edge), in
    float32 rounded up (a bound is never below what it bounds, and a campus-wide window fits)."""
    ny, nx = local.shape
    levels = np.zeros((max(height, 1), ny, nx), np.float32)
    for h in range(1, height + 1):
        d = 1 << (h - 1)
        for i in range(ny):
            for j in range(nx):
                if h == 1:
                    m = local[i, j]
                    if i + 1 < ny:
                        m = max(m, local[i + 1, j])
                    if j + 1 < nx:
                        m = max(m, local[i, j + 1])
                    if i + 1 < ny and j + 1 < nx:
                        m = max(m, local[i + 1, j + 1])
                    v = np.float32(m)
                    levels[0, i, j] = v if v >= m else np.nextafter(v, np.float32(np.inf))
                else:
                    f = levels[h - 2, i, j]
                    if i + d < ny:
                        f = max(f, levels[h - 2, i + d, j])
                    if j + d < nx:
                        f = max(f, levels[h - 2, i, j + d])
                    if i + d < ny and j + d < nx:
                        f = max(f, levels[h - 2, i + d, j + d])
                    levels[h - 1, i, j] = f
    return levels


@numba.njit(cache=True)
def _bound(levels, local, ii, jj, a, u, v, h):  # pragma: no cover - numba
    """The square (u, v, h) of angle a: its bound, or at h = 0 the exact score (float64, in point order)."""
    s = 0.0
    if h == 0:
        for k in range(ii.shape[1]):
            s += local[ii[a, k] + v, jj[a, k] + u]
    else:
        for k in range(ii.shape[1]):
            s += levels[h - 1, ii[a, k] + v, jj[a, k] + u]
    return s


@numba.njit(cache=True)
def _first(a, u, v, ba, bu, bv):  # pragma: no cover - numba
    return a < ba or (a == ba and (u < bu or (u == bu and v < bv)))


@numba.njit(cache=True)
def search(prob, ox, oy, res, pts, x, y, th, n_xy, n_th, step_th):  # pragma: no cover - numba
    """The best of the (2 n_xy + 1)^2 whole-cell offsets around (x, y) at each of the 2 n_th + 1 angles
    around th: (x, y, th, mean occupancy), as kernels.correlative_search with step_xy = res."""
    ny, nx = prob.shape
    inv = 1.0 / res
    m = pts.shape[0]
    na, side = 2 * n_th + 1, 2 * n_xy + 1
    height = 0
    while (1 << height) < side and height < MAX_HEIGHT:
        height += 1
    top = 1 << height
    span = ((side + top - 1) // top) * top
    x0, y0 = x - n_xy * res, y - n_xy * res
    ii = np.empty((na, m), np.int64)
    jj = np.empty((na, m), np.int64)
    for a in range(na):
        t = th + (a - n_th) * step_th
        c, s = math.cos(t), math.sin(t)
        for k in range(m):
            jj[a, k] = int(math.floor((c * pts[k, 0] - s * pts[k, 1] + x0 - ox) * inv))
            ii[a, k] = int(math.floor((s * pts[k, 0] + c * pts[k, 1] + y0 - oy) * inv))
    i_lo, i_hi, j_lo, j_hi = ii.min(), ii.max(), jj.min(), jj.max()
    # the occupancy every point can reach, with zeros where the grid ends (the brute force skips those)
    local = np.zeros((i_hi - i_lo + span + 1, j_hi - j_lo + span + 1))
    for i in range(local.shape[0]):
        gi = i + i_lo
        if 0 <= gi < ny:
            for j in range(local.shape[1]):
                gj = j + j_lo
                if 0 <= gj < nx:
                    local[i, j] = prob[gi, gj]
    ii -= i_lo
    jj -= j_lo
    levels = _maxima(local, height)
    n_roots = na * (span // top) ** 2
    roots = np.empty((n_roots, 3), np.int64)
    bounds = np.empty(n_roots)
    r = 0
    for a in range(na):
        for u in range(0, span, top):
            for v in range(0, span, top):
                roots[r, 0], roots[r, 1], roots[r, 2] = a, u, v
                bounds[r] = _bound(levels, local, ii, jj, a, u, v, height)
                r += 1
    best, ba, bu, bv = -1.0, na, span, span
    stack = np.empty((4 * height + 8, 5))
    for r in np.argsort(-bounds, kind="mergesort"):
        stack[0, 0], stack[0, 1], stack[0, 2], stack[0, 3], stack[0, 4] = roots[r, 0], roots[r, 1], roots[r, 2], height, bounds[r]
        depth = 1
        while depth:
            depth -= 1
            a, u, v, h = int(stack[depth, 0]), int(stack[depth, 1]), int(stack[depth, 2]), int(stack[depth, 3])
            b = stack[depth, 4]
            if b < best or (b == best and not _first(a, u, v, ba, bu, bv)):
                continue
            if h == 0:
                best, ba, bu, bv = b, a, u, v
                continue
            half = 1 << (h - 1)
            kids = np.empty((4, 5))
            n = 0
            for du in (0, half):
                for dv in (0, half):
                    if u + du < side and v + dv < side:
                        kids[n, 0], kids[n, 1], kids[n, 2], kids[n, 3] = a, u + du, v + dv, h - 1
                        kids[n, 4] = _bound(levels, local, ii, jj, a, u + du, v + dv, h - 1)
                        n += 1
            for q in np.argsort(kids[:n, 4], kind="mergesort"):   # the most promising popped first
                stack[depth, :] = kids[q, :]
                depth += 1
    return x + (bu - n_xy) * res, y + (bv - n_xy) * res, th + (ba - n_th) * step_th, best / max(m, 1)
