"""Ray casting against a scene: a fine height raster for static geometry plus analytic people.

The scene is rasterised once at 2 cm (cell tops are flat, so walls and steps are truly vertical)
and every beam is marched through it with a coarse max-height grid to skip empty air, then the
hit is refined by bisection. Written by hand because no library here casts rays into a 2.5D
raster; numba keeps the 5 M rays of a 100 s survey to a few seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import shapely

from .scene import Scene

# numba's TBB layer needs a newer TBB than some machines have: prefer OpenMP, then its own queue.
numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]

FINE_M = 0.02
BLOCK = 25  # coarse cell = 25 fine cells = 0.5 m

GROUND_ID = 0


@dataclass(frozen=True, eq=False)
class HeightRaster:
    """Heights (z top of each 2 cm cell), the id of what occupies it (0 ground, k = prism k-1)."""

    x0: float
    y0: float
    res: float
    height: np.ndarray   # (ny, nx) float32
    ids: np.ndarray      # (ny, nx) int16
    coarse_max: np.ndarray  # (ceil(ny/B), ceil(nx/B)) float32

    def lookup(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        j = np.clip(((np.asarray(x) - self.x0) / self.res).astype(np.int64), 0, self.height.shape[1] - 1)
        i = np.clip(((np.asarray(y) - self.y0) / self.res).astype(np.int64), 0, self.height.shape[0] - 1)
        return self.height[i, j], self.ids[i, j]


def rasterise(scene: Scene, res: float = FINE_M, window: tuple[float, float, float, float] | None = None,
              prisms: np.ndarray | None = None) -> HeightRaster:
    """The scene's heights at `res`, or those of the part of it `window` (xmin, ymin, xmax, ymax) covers.

    A window is cut from the whole scene's grid, its corner on a coarse block, so the cells it holds
    and the coarse maxima over them are the whole raster's exactly and a ray cast in it ends where it
    would in the whole one. `prisms`: indices of the prisms that may reach the window (all if None)."""
    xmin, ymin, xmax, ymax = scene.extent
    nx_all, ny_all = int(np.ceil((xmax - xmin) / res)), int(np.ceil((ymax - ymin) / res))
    j0 = i0 = 0
    nx, ny = nx_all, ny_all
    if window is not None:
        step = res * BLOCK
        j0 = max(int((window[0] - xmin) // step) * BLOCK, 0)
        i0 = max(int((window[1] - ymin) // step) * BLOCK, 0)
        nx = min(int(np.ceil((window[2] - xmin) / res)) + 1, nx_all) - j0
        ny = min(int(np.ceil((window[3] - ymin) / res)) + 1, ny_all) - i0
        if nx <= 0 or ny <= 0:
            raise ValueError(f"window {window} lies outside the scene's extent {scene.extent}")
    xs = xmin + (np.arange(j0, j0 + nx) + 0.5) * res
    ys = ymin + (np.arange(i0, i0 + ny) + 0.5) * res
    height = np.empty((ny, nx), dtype=np.float32)
    on_grid = getattr(scene.terrain, "on_grid", None)   # a terrain that can do a grid faster (a campus's)
    for r0 in range(0, ny, 256):  # rows in blocks to bound the temporaries
        if on_grid is not None:
            height[r0:r0 + 256] = on_grid(xs, ys[r0:r0 + 256])
            continue
        yy, xx = np.meshgrid(ys[r0:r0 + 256], xs, indexing="ij")
        height[r0:r0 + 256] = scene.ground(xx, yy)
    ids = np.zeros((ny, nx), dtype=np.int16)
    for k in (range(len(scene.prisms)) if prisms is None else np.sort(prisms)):
        prism = scene.prisms[k]
        bx0, by0, bx1, by1 = prism.footprint.bounds
        a0 = max(int((bx0 - xmin) / res), j0) - j0
        a1 = min(int(np.ceil((bx1 - xmin) / res)) + 1, j0 + nx) - j0
        b0 = max(int((by0 - ymin) / res), i0) - i0
        b1 = min(int(np.ceil((by1 - ymin) / res)) + 1, i0 + ny) - i0
        if a0 >= a1 or b0 >= b1:
            continue
        inside = _inside(prism.footprint, xs[a0:a1], ys[b0:b1])
        sub, sub_ids = height[b0:b1, a0:a1], ids[b0:b1, a0:a1]
        if on_grid is not None:   # cells that still hold the bare ground are raised (float32: 0.1 mm at 1 km)
            bare = inside & (sub_ids == 0)
            sub[bare] += np.float32(prism.height_m)
            sub_ids[bare] = k + 1
            inside &= ~bare
        if inside.any():
            yy, xx = np.meshgrid(ys[b0:b1], xs[a0:a1], indexing="ij")
            sub[inside] = scene.ground(xx[inside], yy[inside]) + prism.height_m
        sub_ids[inside] = k + 1
    cny, cnx = -(-ny // BLOCK), -(-nx // BLOCK)
    padded = np.full((cny * BLOCK, cnx * BLOCK), -np.inf, dtype=np.float32)
    padded[:ny, :nx] = height
    coarse = padded.reshape(cny, BLOCK, cnx, BLOCK).max(axis=(1, 3))
    return HeightRaster(xmin + j0 * res, ymin + i0 * res, res, height, ids, coarse)


def _inside(footprint: shapely.Polygon, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Which cell centres of the grid ys x xs lie inside the footprint (strictly, as contains_xy):
    a box's from its bounds, which on a campus of buildings is most of the time spent."""
    bx0, by0, bx1, by1 = footprint.bounds
    if len(footprint.exterior.coords) == 5 and not footprint.interiors \
            and abs(footprint.area - (bx1 - bx0) * (by1 - by0)) <= 1e-9 * max(footprint.area, 1e-9):
        return ((ys > by0) & (ys < by1))[:, None] & ((xs > bx0) & (xs < bx1))[None, :]
    yy, xx = np.meshgrid(ys, xs, indexing="ij")
    return shapely.contains_xy(footprint, xx, yy)


WHOLE_SCENE_MAX_CELLS = 60_000_000   # 360 MB at 6 bytes a cell: a bigger scene is rasterised in windows
WINDOW_MARGIN_M = 25.0               # how far a window reaches past what a chunk of scans needs


class RasterWindows:
    """The raster a chunk of rays needs: the whole scene when it is small, else a window around the
    rays' origins grown by their range, kept while later chunks still fit in it (a campus at 2 cm
    would be 3.6 GB for 600 x 400 m; a window of 110 m is 180 MB)."""

    def __init__(self, scene: Scene, res: float = FINE_M) -> None:
        self.scene, self.res = scene, res
        xmin, ymin, xmax, ymax = scene.extent
        self.whole = (xmax - xmin) * (ymax - ymin) / res ** 2 <= WHOLE_SCENE_MAX_CELLS
        self._tree = None if self.whole else shapely.STRtree([p.footprint for p in scene.prisms])
        self._current: HeightRaster | None = None
        self.built = 0

    def covering(self, origins: np.ndarray, reach_m: float) -> HeightRaster:
        if self.whole:
            if self._current is None:
                self._current, self.built = rasterise(self.scene, self.res), 1
            return self._current
        lo, hi = origins[:, :2].min(axis=0) - reach_m, origins[:, :2].max(axis=0) + reach_m
        r = self._current
        if r is not None:
            ny, nx = r.height.shape
            x1, y1 = r.x0 + nx * r.res, r.y0 + ny * r.res
            xmin, ymin, xmax, ymax = self.scene.extent
            if (lo[0] >= r.x0 or r.x0 <= xmin) and (lo[1] >= r.y0 or r.y0 <= ymin) \
                    and (hi[0] <= x1 or x1 >= xmax - self.res) and (hi[1] <= y1 or y1 >= ymax - self.res):
                return r
        window = (lo[0] - WINDOW_MARGIN_M, lo[1] - WINDOW_MARGIN_M, hi[0] + WINDOW_MARGIN_M, hi[1] + WINDOW_MARGIN_M)
        near = self._tree.query(shapely.box(*window))
        self._current = None   # free the old window before the new one is made
        self._current = rasterise(self.scene, self.res, window, near)
        self.built += 1
        return self._current


@numba.njit(cache=True, fastmath=False)
def _cylinder_hit(ox, oy, oz, dx, dy, dz, cx, cy, r, zb, zt, tmax):
    """Nearest t in (0, tmax] where the ray meets a vertical cylinder (side or top), else inf."""
    best = np.inf
    fx, fy = ox - cx, oy - cy
    a = dx * dx + dy * dy
    if a > 1e-12:
        b = 2.0 * (fx * dx + fy * dy)
        c = fx * fx + fy * fy - r * r
        disc = b * b - 4.0 * a * c
        if disc >= 0.0:
            sq = np.sqrt(disc)
            for t in ((-b - sq) / (2.0 * a), (-b + sq) / (2.0 * a)):
                if 0.0 < t <= tmax:
                    z = oz + dz * t
                    if zb <= z <= zt and t < best:
                        best = t
                    break  # only the entry point can be the first hit on the side
    if dz < -1e-12:
        t = (zt - oz) / dz
        if 0.0 < t <= tmax and t < best:
            px, py = ox + dx * t - cx, oy + dy * t - cy
            if px * px + py * py <= r * r:
                best = t
    return best


@numba.njit(cache=True, parallel=True)
def cast(origins, dirs, tmin, tmax, height, ids, x0, y0, res, coarse, block,
         people_xy, people_r, people_base, people_top):
    """Range and hit id of each ray. ids: >= 0 static (0 ground, k prism k-1), -(p+1) person p, -32768 none.

    origins, dirs: (N, 3); people_xy: (N, P, 2), people_base/top: (N, P) z of feet and head.
    """
    n = origins.shape[0]
    ny, nx = height.shape
    out_t = np.full(n, np.inf)
    out_id = np.full(n, -32768, dtype=np.int32)
    step = res
    cres = res * block
    for k in numba.prange(n):
        ox, oy, oz = origins[k, 0], origins[k, 1], origins[k, 2]
        dx, dy, dz = dirs[k, 0], dirs[k, 1], dirs[k, 2]
        limit = tmax
        hit_id = -32768
        for p in range(people_xy.shape[1]):
            tp = _cylinder_hit(ox, oy, oz, dx, dy, dz, people_xy[k, p, 0], people_xy[k, p, 1],
                               people_r[p], people_base[k, p], people_top[k, p], limit)
            if tp < limit:
                limit = tp
                hit_id = -(p + 1)
        t = tmin
        found = False
        while t < limit:
            px, py, pz = ox + dx * t, oy + dy * t, oz + dz * t
            fj = (px - x0) / res
            fi = (py - y0) / res
            if fj < 0.0 or fi < 0.0 or fj >= nx or fi >= ny:
                break
            cj, ci = int(fj) // block, int(fi) // block
            # Exit of this coarse cell along the ray.
            texit = limit
            if dx > 1e-12:
                texit = min(texit, (x0 + (cj + 1) * cres - ox) / dx)
            elif dx < -1e-12:
                texit = min(texit, (x0 + cj * cres - ox) / dx)
            if dy > 1e-12:
                texit = min(texit, (y0 + (ci + 1) * cres - oy) / dy)
            elif dy < -1e-12:
                texit = min(texit, (y0 + ci * cres - oy) / dy)
            zexit = oz + dz * texit
            if min(pz, zexit) > coarse[ci, cj]:
                t = max(texit, t) + 1e-7
                continue
            tn = min(t + step, limit)
            qx, qy, qz = ox + dx * tn, oy + dy * tn, oz + dz * tn
            qj, qi = int((qx - x0) / res), int((qy - y0) / res)
            if qj < 0 or qi < 0 or qj >= nx or qi >= ny:
                break
            if qz <= height[qi, qj]:
                lo, hi = t, tn
                for _ in range(16):
                    mid = 0.5 * (lo + hi)
                    mj, mi = int((ox + dx * mid - x0) / res), int((oy + dy * mid - y0) / res)
                    if oz + dz * mid <= height[mi, mj]:
                        hi = mid
                    else:
                        lo = mid
                hj, hi_ = int((ox + dx * hi - x0) / res), int((oy + dy * hi - y0) / res)
                out_t[k] = hi
                out_id[k] = ids[hi_, hj]
                found = True
                break
            t = tn
        if not found and hit_id != -32768:
            out_t[k] = limit
            out_id[k] = hit_id
    return out_t, out_id


def cast_rays(raster: HeightRaster, origins: np.ndarray, dirs: np.ndarray, tmin: float, tmax: float,
              people_xy: np.ndarray | None = None, people_r: np.ndarray | None = None,
              people_base: np.ndarray | None = None, people_top: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Python entry point with empty people defaults; `dirs` must be unit vectors."""
    n = len(origins)
    if people_xy is None:
        people_xy = np.zeros((n, 0, 2))
        people_r = np.zeros(0)
        people_base = np.zeros((n, 0))
        people_top = np.zeros((n, 0))
    return cast(np.ascontiguousarray(origins, dtype=np.float64), np.ascontiguousarray(dirs, dtype=np.float64),
                float(tmin), float(tmax), raster.height, raster.ids, raster.x0, raster.y0, raster.res,
                raster.coarse_max, BLOCK, np.ascontiguousarray(people_xy, dtype=np.float64),
                np.ascontiguousarray(people_r, dtype=np.float64), np.ascontiguousarray(people_base, dtype=np.float64),
                np.ascontiguousarray(people_top, dtype=np.float64))
