"""The matcher's kernels in plain numpy: the fallback where numba is not available.

Same arithmetic as kernels.py, vectorised over the points (and, for the map update, over every
cell of every ray at once), so that both give the same trajectories; tests/test_kernels_numpy.py
checks it. Select it with MatcherSettings(backend="numpy") or NAVGIS_KERNELS=numpy.
"""

from __future__ import annotations

import math

import numpy as np


def gauss_newton_step(prob, ox, oy, res, pts, x, y, th):
    """kernels.gauss_newton_step over all points at once; x and y handled as one (N, 2) array to
    halve numpy's per-call overhead, which dominates at a few hundred points."""
    ny, nx = prob.shape
    c, s = math.cos(th), math.sin(th)
    inv = 1.0 / res
    w = pts @ np.array([[c, s], [-s, c]])            # rotated into the map's axes
    f = (w + (x - ox, y - oy)) * inv - 0.5            # continuous cell coordinates (column, row)
    cell = np.floor(f)
    ab = f - cell
    cell = cell.astype(np.intp)
    ok = (cell[:, 0] >= 0) & (cell[:, 1] >= 0) & (cell[:, 0] + 1 < nx) & (cell[:, 1] + 1 < ny)
    if not ok.all():
        cell, ab, w = cell[ok], ab[ok], w[ok]
    flat = prob.reshape(-1)
    k = cell[:, 1] * nx + cell[:, 0]
    # float32 cells times float64 weights: promoted exactly, as numba does it
    m00, m01, m10, m11 = flat[k], flat[k + 1], flat[k + nx], flat[k + nx + 1]
    a, b = ab[:, 0], ab[:, 1]
    top = (1 - a) * m00 + a * m01
    bottom = (1 - a) * m10 + a * m11
    J = np.empty((len(k), 3))
    J[:, 0] = ((1 - b) * (m01 - m00) + b * (m11 - m10)) * inv
    J[:, 1] = ((1 - a) * (m10 - m00) + a * (m11 - m01)) * inv
    J[:, 2] = J[:, 1] * w[:, 0] - J[:, 0] * w[:, 1]
    r = 1.0 - ((1 - b) * top + b * bottom)
    return J.T @ J, J.T @ r, float(r @ r), int(len(k))


def _det3(m) -> float:
    return (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))


def _solve3(a, b):
    """Cramer's rule in Python floats, as kernels._solve3 (numpy.linalg costs more per call than the step)."""
    m = a.tolist()
    rhs = b.tolist()
    det = _det3(m)
    if abs(det) <= 1e-12:
        return np.zeros(3), False
    out = []
    for c in range(3):
        mc = [row[:] for row in m]
        for r in range(3):
            mc[r][c] = rhs[r]
        out.append(_det3(mc) / det)
    return np.array(out), True


def gauss_newton_level(prob, ox, oy, res, pts, x, y, th, n_iter, lam, gx, gy, gth, max_angle_step):
    H = np.zeros((3, 3))
    sq = 0.0
    for _ in range(n_iter):
        H, b, sq, used = gauss_newton_step(prob, ox, oy, res, pts, x, y, th)
        if used < 10:
            break
        rhs = b + np.array([lam[0, 0] * (gx - x), lam[1, 1] * (gy - y), lam[2, 2] * (gth - th)])
        d, ok = _solve3(H + lam, rhs)
        if not ok:
            break
        d[2] = max(-max_angle_step, min(max_angle_step, d[2]))
        x, y, th = x + d[0], y + d[1], th + d[2]
        if abs(d[0]) < 2e-4 and abs(d[1]) < 2e-4 and abs(d[2]) < 5e-5:  # converged: a fifth of a mm, 10 arcsec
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
