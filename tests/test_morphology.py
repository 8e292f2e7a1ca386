"""The numba grey morphology and nearest fill answer as scipy does, on grids of every shape."""

import numpy as np
import pytest
from scipy import ndimage

from navgis.process import morphology


@pytest.mark.parametrize("k", [3, 5, 13, 33])
def test_opening_and_closing_equal_scipys_on_random_grids(k):
    rng = np.random.default_rng(k)
    for shape in [(1, 1), (1, 30), (40, 3), (7, 5), (86, 294)]:
        z = rng.normal(size=shape)
        assert np.array_equal(morphology.opening(z, k), ndimage.grey_opening(z, size=(k, k))), shape
        assert np.array_equal(morphology.closing(z, k), ndimage.grey_closing(z, size=(k, k))), shape
        assert np.array_equal(morphology.minimum(z, k), ndimage.minimum_filter(z, size=(k, k))), shape


def test_nearest_fill_takes_a_nearest_observed_cell_by_euclidean_distance():
    rng = np.random.default_rng(4)
    checked = 0
    for _ in range(200):
        ny, nx = rng.integers(1, 25, 2)
        observed = rng.random((ny, nx)) < rng.uniform(0.02, 0.9)
        if not observed.any():
            continue
        z = rng.normal(size=(ny, nx))
        got = morphology.fill_nearest(z, observed)
        assert np.array_equal(got[observed], z[observed])
        oy, ox = np.nonzero(observed)
        for y, x in zip(*np.nonzero(~observed)):
            d2 = (oy - y) ** 2 + (ox - x) ** 2
            nearest = d2 == d2.min()
            assert got[y, x] in set(z[oy[nearest], ox[nearest]])  # any of the tied nearest cells
            checked += 1
    assert checked > 10000
    # and where nothing ties, exactly scipy's answer
    observed = np.zeros((30, 40), bool)
    observed[3, 5] = observed[20, 31] = True
    z = rng.normal(size=observed.shape)
    idx = ndimage.distance_transform_edt(~observed, return_distances=False, return_indices=True)
    ties = np.isclose(np.hypot(*(np.indices(z.shape) - np.array([3, 5])[:, None, None])),
                      np.hypot(*(np.indices(z.shape) - np.array([20, 31])[:, None, None])))
    assert np.array_equal(morphology.fill_nearest(z, observed)[~ties], z[tuple(idx)][~ties])
