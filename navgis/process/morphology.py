"""Grey morphology and nearest-cell fill on small 2.5D grids, in numba.

By hand because scipy's filters cost about 0.25 ms of set-up per call on a 25k-cell grid, four
times the work itself, and the ground model makes a dozen of them per survey. The answers are
scipy's: a flat k×k window with scipy's default 'reflect' border (for a minimum or maximum this is
the window clipped to the grid, since the reflected cells are already inside it), and the
nearest observed cell by exact Euclidean distance, as `distance_transform_edt(return_indices=True)`
up to ties.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, inline="always")
def _pick(a, b, take_max):  # pragma: no cover - numba
    if take_max:
        return a if a > b else b
    return a if a < b else b


@njit(cache=True, nogil=True)
def _line(p, m, k, take_max, g, h, dst, n):  # pragma: no cover - numba
    """van Herk / Gil-Werman: running extrema forward and backward within blocks of k, so that any
    window of k is one comparison of a suffix and a prefix, whatever k is."""
    for b0 in range(0, m, k):
        b1 = min(b0 + k, m)
        acc = p[b0]
        g[b0] = acc
        for i in range(b0 + 1, b1):
            acc = _pick(acc, p[i], take_max)
            g[i] = acc
        acc = p[b1 - 1]
        h[b1 - 1] = acc
        for i in range(b1 - 2, b0 - 1, -1):
            acc = _pick(acc, p[i], take_max)
            h[i] = acc
    for i in range(n):
        dst[i] = _pick(h[i], g[i + k - 1], take_max)


@njit(cache=True, nogil=True)
def _rows_transposed(a, out, k, take_max, p, g, h, res):  # pragma: no cover - numba
    """Filter each row and write it as a column of `out`: the next pass reads rows again."""
    ny, nx = a.shape
    r = k // 2
    for y in range(ny):
        for i in range(r):
            p[i] = a[y, 0]
            p[nx + r + i] = a[y, nx - 1]
        for i in range(nx):
            p[r + i] = a[y, i]
        _line(p, nx + 2 * r, k, take_max, g, h, res, nx)
        for x in range(nx):
            out[x, y] = res[x]


@njit(cache=True, nogil=True)
def _extremum(a, k, take_max):  # pragma: no cover - numba
    ny, nx = a.shape
    size = max(nx, ny) + 2 * (k // 2)
    p, g, h = np.empty(size, a.dtype), np.empty(size, a.dtype), np.empty(size, a.dtype)
    res = np.empty(max(nx, ny), a.dtype)
    tmp = np.empty((nx, ny), a.dtype)
    _rows_transposed(a, tmp, k, take_max, p, g, h, res)
    out = np.empty_like(a)
    _rows_transposed(tmp, out, k, take_max, p, g, h, res)
    return out


def minimum(a: np.ndarray, k: int) -> np.ndarray:
    return _extremum(np.ascontiguousarray(a), int(k), False)


def maximum(a: np.ndarray, k: int) -> np.ndarray:
    return _extremum(np.ascontiguousarray(a), int(k), True)


def opening(a: np.ndarray, k: int) -> np.ndarray:
    """Removes what is narrower than k cells and higher than its surroundings."""
    return maximum(minimum(a, k), k)


def closing(a: np.ndarray, k: int) -> np.ndarray:
    """Fills what is narrower than k cells and lower than its surroundings."""
    return minimum(maximum(a, k), k)


@njit(cache=True, nogil=True)
def _nearest_fill(z, observed):  # pragma: no cover - numba
    """Felzenszwalb & Huttenlocher's exact distance transform, carrying the nearest cell's value:
    down each column the nearest observed row, then along each row the lower envelope of the
    parabolas (x - q)² + dy(q)²."""
    ny, nx = z.shape
    big = (nx + ny + 1) ** 2
    dy2 = np.empty((ny, nx), np.int64)
    row = np.empty((ny, nx), np.int64)
    for x in range(nx):
        last = -1
        for y in range(ny):
            if observed[y, x]:
                last = y
            row[y, x] = last
        last = -1
        for y in range(ny - 1, -1, -1):
            if observed[y, x]:
                last = y
            if last >= 0 and (row[y, x] < 0 or last - y < y - row[y, x]):
                row[y, x] = last
            dy2[y, x] = big if row[y, x] < 0 else (row[y, x] - y) ** 2
    out = z.copy()
    v = np.empty(nx, np.int64)
    zb = np.empty(nx + 1, np.float64)
    for y in range(ny):
        f = dy2[y]
        n_env = 0
        for q in range(nx):
            if f[q] >= big:
                continue
            while n_env > 0:
                p = v[n_env - 1]
                s = ((f[q] + q * q) - (f[p] + p * p)) / (2.0 * (q - p))
                if s <= zb[n_env - 1]:
                    n_env -= 1
                else:
                    break
            v[n_env] = q
            zb[n_env] = -np.inf if n_env == 0 else ((f[q] + q * q) - (f[v[n_env - 1]] + v[n_env - 1] ** 2)) / (
                2.0 * (q - v[n_env - 1]))
            n_env += 1
        if n_env == 0:
            continue
        j = 0
        for x in range(nx):
            while j + 1 < n_env and zb[j + 1] < x:
                j += 1
            q = v[j]
            if not observed[y, x]:
                out[y, x] = z[row[y, q], q]
    return out


def fill_nearest(z: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """Unobserved cells take the value of their nearest observed cell (all of `z` when none is)."""
    if observed.all() or not observed.any():
        return z
    return _nearest_fill(np.ascontiguousarray(z, dtype=np.float64), np.ascontiguousarray(observed))
