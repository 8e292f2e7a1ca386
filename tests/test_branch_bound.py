"""Branch and bound finds the brute-force correlative search's answer, ties included (its speed:
tests/benchmarks/bench_localise.py)."""

import math

import numpy as np
import pytest

from navgis.process.scanmatch import kernels as compiled
from navgis.process.scanmatch import kernels_numpy as brute


def _walls(rng: np.random.Generator, ny: int, nx: int, n: int, length: int) -> np.ndarray:
    prob = np.full((ny, nx), 0.5)
    prob[rng.random((ny, nx)) < 0.4] = 0.1           # seen free
    for _ in range(n):
        i, j = rng.integers(0, ny), rng.integers(0, nx)
        prob[i, max(0, j - length):j + length] = 0.9 + 0.09 * rng.random()
        prob[max(0, i - length):i + length, j] = 0.9 + 0.09 * rng.random()
    return prob


@pytest.mark.parametrize("seed", range(12))
def test_the_same_pose_as_the_brute_force(seed):
    rng = np.random.default_rng(seed)
    ny, nx = (int(v) for v in rng.integers(40, 160, 2))
    prob = rng.random((ny, nx)) if seed % 2 else _walls(rng, ny, nx, 10, 12)
    res = (0.05, 0.1, 0.2)[seed % 3]
    ox, oy = rng.normal(0, 3, 2)
    pts = rng.normal(0, 8 * res, (int(rng.integers(20, 400)), 2))
    x, y, th = ox + nx * res / 2 + rng.normal(), oy + ny * res / 2 + rng.normal(), rng.normal()
    n_xy, n_th, step = int(rng.integers(4, 60)), int(rng.integers(0, 6)), math.radians(0.5)
    args = (prob, ox, oy, res, pts, x, y, th, n_xy * res, res, n_th * step, step)
    fast, slow, numpy = compiled.correlative_search(*args), compiled.brute_force_search(*args), brute.correlative_search(*args)
    assert fast == slow     # the same sums in the same order: equal to the last bit
    assert fast[:3] == numpy[:3] and fast[3] == pytest.approx(numpy[3], rel=1e-12)


def test_among_equal_scores_the_first_in_the_brute_force_s_order():
    """On a grid all unknown every pose scores the same: both take the window's first corner."""
    prob = np.full((80, 80), 0.5)
    pts = np.random.default_rng(1).normal(0, 0.3, (50, 2))
    args = (prob, 0.0, 0.0, 0.1, pts, 4.0, 4.0, 0.2, 1.0, 0.1, math.radians(2), math.radians(1))
    fast, slow = compiled.correlative_search(*args), compiled.brute_force_search(*args)
    assert fast == slow == brute.correlative_search(*args)
    assert fast[:3] == (3.0, 3.0, 0.2 - math.radians(2)) and fast[3] == 0.5
