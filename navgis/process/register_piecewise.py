"""A registered survey bent onto the earlier map where its own trajectory drifted: the rigid placement
(register.py) is refined piece by piece, then made one path again by a pose graph.

The later survey's keyframes are cut into pieces of SEGMENT_M of path. Each piece, as one rigid scan,
is searched for in the earlier map near where the rigid placement put it; a piece that lands on the
earlier map's walls (the same test as the whole survey's) anchors its keyframes there, unless its
correction is not its neighbours' (a row of parked cars 2.5 m apart, other cars on each day: the
piece lands one car along). A pose graph
over all keyframes then joins the anchors with the survey's own relative motion (robust: a place
where its own trajectory jumped may break, a piece matched wrongly is outvoted). Pieces that did
not land (ground the earlier survey never saw) follow their neighbours.

Solved by the loop closures' sparse Gauss-Newton (soft-L1): the graph is a chain with unary anchors,
a few thousand variables for an hour of driving.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .scanmatch.matcher import Mapper, voxel_filter
from .scanmatch.pose_graph import Edge, gauss_newton, relative

SEGMENT_M = 10.0
SEGMENT_WINDOW_M = 3.0
SEGMENT_WINDOW_DEG = 3.0
ANCHOR_SIGMA = (0.05, 0.05, math.radians(0.5))     # a piece's place on the earlier map
STEP_SIGMA_M, STEP_SIGMA_RAD = 0.01, math.radians(0.2)   # the survey's own motion between keyframes, per step
MIN_SEGMENT_HIT = 0.5
# A piece's correction further than this from the median of its own and its 2 anchored neighbours' on each
# side is a wrong match: the survey's own path cannot bend that much within 50 m and back. A median passes
# what drift does (a jump: a step; a heading error: a ramp, 0.5 m per piece for 3 degrees) and stops a spike.
OUTLIER_M, OUTLIER_RAD = 0.4, math.radians(1.5)
NEIGHBOURS = 2


@dataclass(frozen=True)
class Piecewise:
    poses: np.ndarray          # (n, 3) keyframe poses on the earlier map, refined
    anchored: int              # pieces that landed on the earlier map's walls
    pieces: int
    moved_m: float             # the most the refinement moved a keyframe from the rigid placement
    targets: np.ndarray | None = None   # (n, 3) where each anchored keyframe belongs on the map (NaN: not anchored)


def _se2(p: np.ndarray) -> tuple[float, float, float, float]:
    return math.cos(p[2]), math.sin(p[2]), p[0], p[1]


def _apply(pose: np.ndarray, pts: np.ndarray) -> np.ndarray:
    c, s, x, y = _se2(pose)
    return np.column_stack([x + c * pts[:, 0] - s * pts[:, 1], y + s * pts[:, 0] + c * pts[:, 1]])


def chain_edges(poses: np.ndarray, first: int = 0) -> list[Edge]:
    """A survey's own motion between consecutive keyframes (`poses`, nodes first, first + 1, ...) as
    graph edges, looser with each step's length: what holds its shape while anchors or ties bend it."""
    meas = relative(poses[:-1], poses[1:])
    grow = 1 + np.hypot(meas[:, 0], meas[:, 1])
    return [Edge(first + k, first + k + 1, (float(m[0]), float(m[1]), float(m[2])),
                 (STEP_SIGMA_M * g, STEP_SIGMA_M * g, STEP_SIGMA_RAD * g), "match")
            for k, (m, g) in enumerate(zip(meas, grow))]


def refine(grid: Mapper, scans: list[np.ndarray], rigid: np.ndarray, landed) -> Piecewise:  # noqa: ANN001 - register._landed
    """`scans`: each keyframe's wall points in base_link; `rigid`: the keyframes' poses on the map by the
    rigid registration; `landed(points_on_map_frame_rel, pose)` -> (hit, overlap) as register uses it."""
    n = len(rigid)
    step = np.hypot(*np.diff(rigid[:, :2], axis=0).T) if n > 1 else np.zeros(0)
    along = np.concatenate([[0.0], np.cumsum(step)])
    piece = np.floor(along / SEGMENT_M).astype(int)
    level = grid.levels[1] if len(grid.levels) > 1 else grid.levels[0]
    found: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []    # (keyframes, centre, pose) per landed piece
    for s in range(int(piece.max()) + 1 if n else 0):
        idx = np.flatnonzero(piece == s)
        world = [_apply(rigid[i], scans[i]) for i in idx if len(scans[i])]
        if not world:
            continue
        pts = np.concatenate(world)
        centre = pts.mean(axis=0)
        rel = voxel_filter(pts - centre, 0.05)
        if len(rel) < 50:
            continue
        l0 = grid.levels[0]   # coarse first over the whole window (a piece after a jump may be metres off), then finer
        x, y, th = grid.k.correlative_search(l0.prob, l0.ox, l0.oy, l0.res, rel, float(centre[0]), float(centre[1]), 0.0,
                                             SEGMENT_WINDOW_M, l0.res, math.radians(SEGMENT_WINDOW_DEG),
                                             math.radians(0.5))[:3]
        x, y, th = grid.k.correlative_search(level.prob, level.ox, level.oy, level.res, rel, x, y, th, l0.res,
                                             level.res / 2, math.radians(0.5), math.radians(0.1))[:3]
        pose, H, _ = grid.match(rel, np.array([x, y, th]))
        hit, overlap = landed(rel, pose)
        if hit < MIN_SEGMENT_HIT or overlap < 0.3 or not np.all(np.isfinite(H)) or np.linalg.eigvalsh(H)[0] <= 0:
            continue
        found.append((idx, centre, pose))
    targets = np.full((n, 3), np.nan)
    kept = _consistent([(centre, pose, rigid[idx, :2].mean(axis=0)) for idx, centre, pose in found])
    for (idx, centre, pose), keep in zip(found, kept):
        if not keep:
            continue
        # the piece's correction: about its centre, turned by pose[2] and moved to pose[:2]
        c, sn = math.cos(pose[2]), math.sin(pose[2])
        d = rigid[idx, :2] - centre
        targets[idx, 0] = pose[0] + c * d[:, 0] - sn * d[:, 1]
        targets[idx, 1] = pose[1] + sn * d[:, 0] + c * d[:, 1]
        targets[idx, 2] = rigid[idx, 2] + pose[2]
    anchored = int(sum(kept))
    pieces = int(piece.max()) + 1 if n else 0
    if anchored == 0 or n < 2:
        return Piecewise(rigid.copy(), anchored, pieces, 0.0, targets)
    poses = _solve(rigid, targets)
    return Piecewise(poses, anchored, pieces, float(np.max(np.hypot(*(poses[:, :2] - rigid[:, :2]).T))), targets)


def _consistent(found: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> list[bool]:
    """Per landed piece, in path order, (its points' centre, its pose found there, its keyframes' mean
    position): whether its correction agrees with the median of its window of anchored neighbours',
    each neighbour's correction applied to this piece's place (a turn about a far centre moves a place
    more than the centre). A window of fewer than 3 says nothing, and keeps it."""
    out = []
    for j, (_, _, at) in enumerate(found):
        window = found[max(0, j - NEIGHBOURS):j + NEIGHBOURS + 1]
        if len(window) < 3:
            out.append(True)
            continue
        moved = np.array([[*(_apply(pose, (at - centre)[None])[0] - at), pose[2]] for centre, pose, _ in window])
        me = moved[min(j, NEIGHBOURS)]
        med = np.median(moved, axis=0)
        out.append(bool(np.hypot(*(me[:2] - med[:2])) <= OUTLIER_M and abs(me[2] - med[2]) <= OUTLIER_RAD))
    return out


def _solve(rigid: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """The chain of keyframes with its anchors: each anchor an edge from a fixed node at the map's origin
    (node 0), so that the loop closures' sparse Gauss-Newton solves it (the same soft-L1 cost as scipy's
    least_squares with f_scale 2, which took 1.5 s of a campus drive's 10 s registration in LSMR)."""
    edges = chain_edges(rigid, first=1)
    edges += [Edge(0, int(i) + 1, (float(targets[i, 0]), float(targets[i, 1]), float(targets[i, 2])),
                   ANCHOR_SIGMA, "loop") for i in np.flatnonzero(np.isfinite(targets[:, 0]))]
    solved = gauss_newton(np.vstack([np.zeros(3), rigid]), edges, iterations=30, f_scale=2.0).poses
    return solved[1:]
