"""Every survey of a campus in one pose graph: each survey's own motion between its keyframes, and the
ties its registration found (a keyframe of one survey that landed on the others' map, tied to the
nearest keyframe of the surveys that map was drawn from).

Registered one after another, each survey is bent onto the earlier ones as they already lie: a drive
good on its own takes its neighbour's errors where they share a walkway, and the bends add up along
the chain of blocks. Solved together, two drives that share a walkway meet where both their own
shapes say, and no survey is the fixed reference (the first keyframe only fixes the frame; the
campus's GPS places the whole afterwards).

The ties are made from the registrations' anchors, so a piece outvoted by its neighbours
(register_piecewise._consistent) ties nothing. The solver is the loop-closure graph's (relative
edges, soft-L1, sparse normal equations).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .register_piecewise import ANCHOR_SIGMA, chain_edges
from .scanmatch.pose_graph import Edge, gauss_newton, relative

# A tie is made to the map's nearest keyframe only this near: the two saw the same walls from about the
# same place, so the map is rigid between them (the registrations' maps agree to centimetres there).
TIE_REACH_M = 10.0


@dataclass(frozen=True)
class Tie:
    """Survey a's keyframe i, as seen from survey b's keyframe j (b's frame)."""

    a: int
    i: int
    b: int
    j: int
    d: tuple[float, float, float]


def ties(a: int, targets: np.ndarray, maps: Sequence[tuple[int, np.ndarray]]) -> list[Tie]:
    """Survey a's anchored keyframes (`targets`: where each belongs on the map, NaN where its piece did not
    land), each tied to the nearest keyframe of the surveys the map was drawn from (`maps`: each survey's
    index and its keyframes' poses on that map)."""
    has = np.flatnonzero(np.isfinite(targets[:, 0]))
    maps = [(b, p) for b, p in maps if len(p)]
    if not len(has) or not maps:
        return []
    poses = np.concatenate([p for _, p in maps])
    owner = np.concatenate([np.full(len(p), b) for b, p in maps])
    index = np.concatenate([np.arange(len(p)) for _, p in maps])
    dist, near = cKDTree(poses[:, :2]).query(targets[has, :2])
    seen = relative(poses[near], targets[has])
    return [Tie(a, int(i), int(owner[n]), int(index[n]), (float(r[0]), float(r[1]), float(r[2])))
            for i, n, r, d in zip(has, near, seen, dist) if d <= TIE_REACH_M]


def solve(own: Sequence[np.ndarray], start: Sequence[np.ndarray], tied: Sequence[Tie]) -> list[np.ndarray]:
    """Each survey's keyframe poses on the map, all solved together.

    `own`: each survey's keyframes along its own trajectory (its shape, any frame); `start`: where the
    registrations put them on the map (the first survey's first keyframe stays there). The surveys'
    steps are weighted as the piecewise registration weights them, the ties as its anchors."""
    base = np.concatenate([[0], np.cumsum([len(p) for p in own])]).astype(int)
    edges = [e for k, p in enumerate(own) for e in chain_edges(np.asarray(p, float), int(base[k]))]
    for t in tied:
        edges.append(Edge(int(base[t.b] + t.j), int(base[t.a] + t.i), t.d, ANCHOR_SIGMA, "loop"))
    poses = gauss_newton(np.concatenate([np.asarray(s, float) for s in start]), edges).poses
    return [poses[base[k]:base[k + 1]] for k in range(len(own))]
