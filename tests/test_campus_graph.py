"""The campus's surveys solved as one pose graph (process/campus_graph.py): a drive that bent on its own
does not bend the drives registered onto it."""

import numpy as np

from navgis.process.campus_graph import solve, ties
from navgis.process.scanmatch.pose_graph import compose, relative


def _walkway(lane_m: float, turn_deg_per_m: float = 0.0, n: int = 121) -> tuple[np.ndarray, np.ndarray]:
    """A drive down a straight 60 m walkway on its lane: (true keyframes, the drive's own, whose heading
    drifts by turn_deg_per_m; both start at the truth's first pose)."""
    s = np.arange(n) * 0.5
    truth = np.column_stack([s, np.full(n, lane_m), np.zeros(n)])
    th = np.radians(turn_deg_per_m) * s
    step = np.column_stack([np.full(n - 1, 0.5), np.zeros(n - 1), np.diff(th)])
    own = [truth[0]]
    for d in step:
        own.append(compose(own[-1], d))
    return truth, np.asarray(own)


def _end_error(poses: np.ndarray, truth: np.ndarray) -> float:
    return float(np.hypot(*(poses[-1, :2] - truth[-1, :2])))


def test_two_straight_drives_are_not_bent_onto_the_one_that_turned():
    """The first drive turned 1 degree per 50 m on its own (0.44 m off at the walkway's end); two later
    drives on the lanes beside it, straight on their own, landed on its map and so took its bend. Solved
    together they keep to the two straight shapes: the map bends as the drives' majority, a third."""
    (t_a, own_a), (t_b, own_b), (t_c, own_c) = _walkway(0.0, 0.02), _walkway(1.0), _walkway(-1.2)
    near = [int(np.argmin(np.hypot(*(t_a[:, :2] - p[:2]).T))) for p in t_b]
    # where the later drives landed on the first drive's (bent) map: each keyframe as the walls around
    # the nearest of the first drive's keyframes see it
    on_map_b = compose(own_a[near], relative(t_a[near], t_b))
    on_map_c = compose(own_a[near], relative(t_a[near], t_c))
    tied = ties(1, on_map_b, [(0, own_a)]) + ties(2, on_map_c, [(0, own_a)])
    assert len(tied) == 2 * len(t_b) and all(t.b == 0 for t in tied)
    before = [_end_error(on_map_b, t_b), _end_error(on_map_c, t_c)]
    assert min(before) > 0.4                         # registered one after another: bent as the first
    a, b, c = solve([own_a, own_b, own_c], [own_a, on_map_b, on_map_c], tied)
    after = [_end_error(p, t) for p, t in ((a, t_a), (b, t_b), (c, t_c))]
    assert max(after) < 0.5 * min(before), (before, after)
    assert _end_error(a, t_a) < 0.5 * _end_error(own_a, t_a)   # and the first is straightened by the two
    # the lanes stay where the ties put them beside each other
    assert np.allclose(relative(a[near], b)[:, 1], 1.0, atol=0.03)


def test_a_keyframe_with_no_map_keyframe_near_is_not_tied():
    """A piece that landed 15 m from every keyframe the map was drawn from says nothing of any of them."""
    t_a, own_a = _walkway(0.0)
    targets = np.full((3, 3), np.nan)
    targets[0] = (10.0, 0.5, 0.0)
    targets[2] = (10.0, 15.0, 0.0)
    tied = ties(1, targets, [(0, own_a)])
    assert [(t.i, t.j) for t in tied] == [(0, 20)]
    assert np.allclose(tied[0].d, (0.0, 0.5, 0.0))
