"""Loop closures: a keyframe scan matched against a submap built from the scans of an earlier visit.

The front end's map is one growing grid, so a revisit after drift meets a map already smeared
by it. Here the older visit gets a fresh grid of its own (its keyframes at their front-end
poses, about +-5 m of path), the newer scan is found in it by a brute-force correlative search
around its front-end pose and refined by Gauss-Newton, and the result is a relative-pose edge for
the pose graph. A closure is kept only if most of the scan lands on the submap's walls and the
match constrains all three directions (a corridor or an open field gives none).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .map_points import fill_surfaces
from .matcher import FrontEnd, Mapper, MatcherSettings
from .pose_graph import Edge, relative


@dataclass(frozen=True)
class LoopSettings:
    min_gap_s: float = 20.0      # a revisit, not the scan before
    search_radius_m: float = 4.0
    window_m: float = 0.8        # correlative search: +- this around the front-end guess
    window_deg: float = 6.0
    submap_path_m: float = 5.0   # the older visit: keyframes within this much path of the match
    # Every second of those keyframes (they are 0.4 m apart and see the same walls), tried every
    # 3 m of path rather than every keyframe's 2: building the submaps was half of the ramp's two
    # laps (153 s of survey in 14.7 s, now 10.0). Four seeds each, with and without odometry, cm:
    # ramp 4.1 -> 3.8 as placed (3.2 aligned either way), plaza 2.3 -> 2.2, open 4.7 -> 4.6;
    # the Intel log 0.114 -> 0.116 m with 79 closures instead of 127, in 11 s instead of 17.
    submap_stride: int = 2
    every_m: float = 3.0
    # The correlative search on the coarse grid first, then +-1 step on the next: ramp 10.0 ->
    # 9.3 s (ATE within the seeds' spread), Intel 0.116 -> 0.109 m, 77 closures, 9.7 s.
    coarse_search: bool = True
    min_hit_ratio: float = 0.55  # share of points on occupied cells after the match
    min_eigen: float = 1500.0    # smallest Hessian eigenvalue of the match (position)
    sigma_xy_m: float = 0.03
    sigma_theta_rad: float = 0.005
    # The front end's drift can put a revisit further from the old visit than the search window;
    # once the first closures have pulled the graph together, the keyframes the graph moved by
    # more than half the window are searched again from its poses (the submaps drawn there too),
    # and the graph solved with all of them. Simulated scenes: the graph moves nothing that far,
    # and nothing changes.
    rounds: int = 2


def _path_length(poses: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))])


def match_in_submap(points: list[np.ndarray], poses: np.ndarray, scan: np.ndarray, guess: np.ndarray,
                    sensor_xy: np.ndarray, ms: MatcherSettings, ls: LoopSettings,
                    centre: np.ndarray | None = None, half_m: float = 20.0,
                    joins: list[np.ndarray] | None = None) -> tuple[np.ndarray, float] | None:
    """Where `scan` (base_link points) lies in a fresh submap of keyframe `points` at `poses`: a
    correlative search around `guess`, then Gauss-Newton. None unless most of the scan lands on
    the submap's walls and the match constrains all three directions."""
    cx, cy = (guess if centre is None else centre)[:2]
    sub = Mapper(ms, sensor_xy, centre=(float(cx), float(cy)), half_m=half_m, grow=False)
    for k, (p, at) in enumerate(zip(points, poses)):
        sub.update(fill_surfaces(p.astype(np.float64), ms.fill_chord_m, ms.fill_step_m,
                                 None if joins is None else joins[k]), at, len(p))
    pts = scan.astype(np.float64)

    def search(level, x: float, y: float, th: float, half_m: float, half_deg: float, step_deg: float):
        """The best pose on `level` within +-half_m (at half its cell) and +-half_deg around (x, y, th)."""
        return sub.k.correlative_search(level.prob, level.ox, level.oy, level.res, pts, x, y, th, half_m, level.res / 2,
                                        math.radians(half_deg), math.radians(step_deg))[:3]

    x, y, th = guess[:3]
    if ls.coarse_search and len(sub.levels) > 2:
        # The whole window on the coarse grid at 1 degree, then +-1 step of it on the next grid:
        # an eighth of the poses of one fine search.
        coarse = sub.levels[0]
        x, y, th = search(coarse, x, y, th, ls.window_m, ls.window_deg, 1.0)
        x, y, th = search(sub.levels[1], x, y, th, coarse.res / 2, 1.0, 0.5)
    else:
        x, y, th = search(sub.levels[1] if len(sub.levels) > 1 else sub.levels[0], x, y, th,
                          ls.window_m, ls.window_deg, 0.5)
    pose, H, _ = sub.match(pts, np.array([x, y, th]))
    fine = sub.levels[-1]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    wx = pose[0] + c * pts[:, 0] - s * pts[:, 1]
    wy = pose[1] + s * pts[:, 0] + c * pts[:, 1]
    j = np.floor((wx - fine.ox) / fine.res).astype(int)
    i = np.floor((wy - fine.oy) / fine.res).astype(int)
    inside = (i >= 0) & (j >= 0) & (i < fine.prob.shape[0]) & (j < fine.prob.shape[1])
    hit = float(np.mean(fine.prob[i[inside], j[inside]] > 0.6)) * inside.mean() if inside.any() else 0.0
    if not np.all(np.isfinite(H)):
        return None
    ev = np.linalg.eigvalsh(H)
    if hit < ls.min_hit_ratio or ev[0] < ls.min_eigen * 1e-3 or np.linalg.eigvalsh(H[:2, :2])[0] < ls.min_eigen:
        return None
    return pose, hit


def find_loop_closures(fe: FrontEnd, sensor_xy: np.ndarray, ms: MatcherSettings = MatcherSettings(),
                       ls: LoopSettings = LoopSettings(), key_poses: np.ndarray | None = None,
                       skip: set[tuple[int, int]] | None = None, only: np.ndarray | None = None
                       ) -> list[tuple[int, int, np.ndarray, float]]:
    """(key a, key b, pose of b seen from a, hit ratio) for each accepted closure, indices into fe.key_index.

    `key_poses`: the keyframes' poses to search from and draw the submaps at (default: the front
    end's); `skip`: pairs (a, b) already closed; `only`: which keyframes to try (a mask)."""
    keys = fe.key_index
    if len(keys) < 3:
        return []
    kp = fe.poses[keys] if key_poses is None else key_poses
    kt = fe.stamp_ns[keys] * 1e-9
    s_path = _path_length(kp)
    out = []
    last_try = -np.inf
    for b in range(len(keys)):
        if s_path[b] - last_try < ls.every_m or (only is not None and not only[b]):
            continue
        old = np.flatnonzero(kt < kt[b] - ls.min_gap_s)
        if len(old) == 0:
            continue
        d = np.hypot(kp[old, 0] - kp[b, 0], kp[old, 1] - kp[b, 1])
        if d.min() > ls.search_radius_m:
            continue
        last_try = s_path[b]
        a = int(old[np.argmin(d)])
        if skip is not None and (a, b) in skip:
            continue
        near = np.flatnonzero((np.abs(s_path - s_path[a]) <= ls.submap_path_m) & (kt < kt[b] - ls.min_gap_s))
        near = near[::ls.submap_stride]
        found = match_in_submap([fe.key_points[k] for k in near], kp[near], fe.key_points[b], kp[b], sensor_xy, ms, ls,
                                centre=kp[a], joins=fe.joins_of(near))
        if found is None:
            continue
        pose, hit = found
        if np.hypot(*(pose[:2] - kp[b, :2])) > ls.window_m * 1.5:
            continue
        out.append((a, b, relative(kp[a], pose), hit))
    return out


def loop_edges(closures: list[tuple[int, int, np.ndarray, float]], node_of_key: np.ndarray,
               ls: LoopSettings = LoopSettings()) -> list[Edge]:
    edges = []
    for a, b, rel, _ in closures:
        na, nb = int(node_of_key[a]), int(node_of_key[b])
        if na < 0 or nb < 0 or na == nb:
            continue
        edges.append(Edge(na, nb, tuple(float(v) for v in rel), (ls.sigma_xy_m, ls.sigma_xy_m, ls.sigma_theta_rad), "loop"))
    return edges
