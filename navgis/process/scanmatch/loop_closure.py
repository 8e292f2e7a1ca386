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
from dataclasses import dataclass, replace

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
    # A long way round (a campus block, 600 m) brings the car back metres from where the front end
    # thinks it began (0.7 degrees of heading per 100 m on the simulated campus), beyond any window
    # above. With GPS, a wide round follows the first (offline.py): between visits more than
    # `wide_after_m` of path apart, the radius and the window grow by `drift_per_m` of the path
    # beyond it, the angle by `drift_deg_per_m`, up to `wide_max_m` and `wide_max_deg`. Searched on
    # the coarse grid at its own cell first. A closure found that wide is kept only where another
    # within `agree_path_m` of path agrees on the correction (`agree_m`, `agree_deg`), and the
    # round's closures only if the graph with them fits the fixes no worse (by `gps_worse_m`, or
    # `gps_worse_share` of the misfit without them, a receiver's wandering bias being metres: a
    # campus block's 2.2 m moved 2.3 cm with ten good closures that took its ATE 0.85 -> 0.2 m): a
    # straight walkway or two parallel facades match as well metres along, and on the Freiburg
    # campus log, which has no GPS to say otherwise, wide closures 5 m off agreed with each other.
    wide: bool = True
    wide_after_m: float = 150.0
    drift_per_m: float = 0.012
    drift_deg_per_m: float = 0.012
    wide_max_m: float = 8.0
    wide_max_deg: float = 12.0
    agree_path_m: float = 25.0
    agree_m: float = 0.4
    agree_deg: float = 1.0
    gps_worse_m: float = 0.02
    gps_worse_share: float = 0.02
    # A narrow round's submap is cut 20 m about the old keyframe, and a campus walkway's facades stand
    # 21 m either side, so four of the 18 drives of two simulated campuses closed no loop at all (ATE
    # 0.29-0.87 m). The wide round's submaps hold every return of their keyframes (_reach_m), and at
    # wide_min_eigen 300 one wide match need not be as sure as a narrow one (another must agree and the
    # GPS not object; eight tries in a row at a block's end agreed to 0.3 m and 0.6 degrees at 300-1100):
    # the 18 drives' aligned ATE median / p90 / worst 0.168 / 0.506 / 0.870 -> 0.163 / 0.252 / 0.462 m,
    # no scene or log without a wide round changed. It was off while the campus bent each drive onto the
    # ones before it (seed 1 recall 0.989 -> 0.862: a drive good alone bent onto a worse neighbour); solved
    # as one graph (process/campus_graph.py) the campus is as good with it. Every submap whole (the narrow
    # rounds' too): campus drives 0.145 / 0.211 / 0.282 m, 30 % slower, 30 random patches 6.5 / 20.0 /
    # 50.9 -> 6.9 / 21.8 / 50.9 cm.
    wide_whole_submaps: bool = True
    wide_min_eigen: float | None = 300.0   # None: min_eigen, as the narrow rounds


def path_length(poses: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))])


def match_in_submap(points: list[np.ndarray], poses: np.ndarray, scan: np.ndarray, guess: np.ndarray,
                    sensor_xy: np.ndarray, ms: MatcherSettings, ls: LoopSettings,
                    centre: np.ndarray | None = None, half_m: float | None = 20.0,
                    joins: list[np.ndarray] | None = None) -> tuple[np.ndarray, float] | None:
    """Where `scan` (base_link points) lies in a fresh submap of keyframe `points` at `poses`: a
    correlative search around `guess`, then Gauss-Newton. None unless most of the scan lands on
    the submap's walls and the match constrains all three directions. `half_m`: the submap's half
    side about `centre`; None: as far as its keyframes' returns reach (_reach_m)."""
    cx, cy = (guess if centre is None else centre)[:2]
    if half_m is None:
        half_m = _reach_m(points, poses, (float(cx), float(cy)), ls)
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
    if ls.window_m > 2.0 and len(sub.levels) > 2:   # wide: the coarse grid at its own cell and 2 degrees first
        coarse = sub.levels[0]
        x, y, th = sub.k.correlative_search(coarse.prob, coarse.ox, coarse.oy, coarse.res, pts, x, y, th, ls.window_m,
                                            coarse.res, math.radians(ls.window_deg), math.radians(2.0))[:3]
        ls = replace(ls, window_m=coarse.res, window_deg=2.0)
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


def _reach_m(points: list[np.ndarray], poses: np.ndarray, centre: tuple[float, float], ls: LoopSettings) -> float:
    """Half the side of a square submap about `centre` that holds every return of its keyframes, and the
    search window beyond: a fixed 20 m cut the walls of a campus walkway, 21 m either side, out of
    it, and the scan matched its near clutter alone (four of 18 campus drives closed no loop)."""
    far = 0.0
    for p, (x, y, th) in zip(points, poses):
        if len(p):
            c, s = math.cos(th), math.sin(th)
            dx = x + c * p[:, 0] - s * p[:, 1] - centre[0]
            dy = y + s * p[:, 0] + c * p[:, 1] - centre[1]
            far = max(far, float(np.max(np.abs(dx))), float(np.max(np.abs(dy))))
    return far + ls.window_m + 1.0


def find_loop_closures(fe: FrontEnd, sensor_xy: np.ndarray, ms: MatcherSettings = MatcherSettings(),
                       ls: LoopSettings = LoopSettings(), key_poses: np.ndarray | None = None,
                       skip: set[tuple[int, int]] | None = None, only: np.ndarray | None = None, wide: bool = False
                       ) -> list[tuple[int, int, np.ndarray, float]]:
    """(key a, key b, pose of b seen from a, hit ratio) for each accepted closure, indices into fe.key_index.

    `key_poses`: the keyframes' poses to search from and draw the submaps at (default: the front
    end's); `skip`: pairs (a, b) already closed; `only`: which keyframes to try (a mask); `wide`:
    only visits far apart along the path, searched as widely as the front end may have drifted
    between them (LoopSettings.wide_after_m), kept where two agree."""
    keys = fe.key_index
    if len(keys) < 3:
        return []
    kp = fe.poses[keys] if key_poses is None else key_poses
    kt = fe.stamp_ns[keys] * 1e-9
    s_path = path_length(kp)
    out = []
    last_try = -np.inf
    for b in range(len(keys)):
        if s_path[b] - last_try < ls.every_m or (only is not None and not only[b]):
            continue
        old = np.flatnonzero(kt < kt[b] - ls.min_gap_s)
        if len(old) == 0:
            continue
        d = np.hypot(kp[old, 0] - kp[b, 0], kp[old, 1] - kp[b, 1])
        extra = _drift_m(s_path[b] - s_path[old], ls) if wide else np.zeros(len(old))
        fits = (d <= ls.search_radius_m + extra) & ((extra > 0) if wide else True)
        if not fits.any():
            continue
        last_try = s_path[b]
        a = int(old[fits][np.argmin(d[fits])])
        if skip is not None and (a, b) in skip:
            continue
        here = ls
        if wide:
            gap = s_path[b] - s_path[a]
            here = replace(ls, min_eigen=ls.min_eigen if ls.wide_min_eigen is None else ls.wide_min_eigen,
                           window_m=ls.window_m + float(_drift_m(np.array([gap]), ls)[0]),
                           window_deg=ls.window_deg + min(ls.drift_deg_per_m * (gap - ls.wide_after_m), ls.wide_max_deg))
        near = np.flatnonzero((np.abs(s_path - s_path[a]) <= ls.submap_path_m) & (kt < kt[b] - ls.min_gap_s))
        near = near[::ls.submap_stride]
        found = match_in_submap([fe.key_points[k] for k in near], kp[near], fe.key_points[b], kp[b], sensor_xy, ms, here,
                                centre=kp[a], half_m=None if wide and ls.wide_whole_submaps else 20.0, joins=fe.joins_of(near))
        if found is None:
            continue
        pose, hit = found
        if np.hypot(*(pose[:2] - kp[b, :2])) > here.window_m * 1.5:
            continue
        out.append((a, b, relative(kp[a], pose), hit, pose - kp[b], s_path[b]))
    return [c[:4] for c in (_agreeing(out, ls) if wide else out)]


def _drift_m(path_m: np.ndarray, ls: LoopSettings) -> np.ndarray:
    """How far the front end may have drifted over `path_m` between two visits, beyond the usual radius."""
    return np.clip((np.asarray(path_m, dtype=np.float64) - ls.wide_after_m) * ls.drift_per_m, 0.0, ls.wide_max_m)


def _agreeing(found: list, ls: LoopSettings) -> list:
    """The closures that another near them along the path agrees with on the correction."""
    keep = []
    for i, c in enumerate(found):
        for j, e in enumerate(found):
            if i != j and abs(c[5] - e[5]) <= ls.agree_path_m and np.hypot(*(c[4][:2] - e[4][:2])) <= ls.agree_m \
                    and abs(math.remainder(c[4][2] - e[4][2], 2 * math.pi)) <= math.radians(ls.agree_deg):
                keep.append(c)
                break
    return keep


def loop_edges(closures: list[tuple[int, int, np.ndarray, float]], node_of_key: np.ndarray,
               ls: LoopSettings = LoopSettings()) -> list[Edge]:
    edges = []
    for a, b, rel, _ in closures:
        na, nb = int(node_of_key[a]), int(node_of_key[b])
        if na < 0 or nb < 0 or na == nb:
            continue
        edges.append(Edge(na, nb, tuple(float(v) for v in rel), (ls.sigma_xy_m, ls.sigma_xy_m, ls.sigma_theta_rad), "loop"))
    return edges
