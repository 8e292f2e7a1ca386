"""The simulator's ray casting against geometry with a known answer."""

import numpy as np
import pytest
from shapely.geometry import box

from navgis.sim.raycast import cast_rays, rasterise
from navgis.sim.scene import Person, Prism, Scene


def _scene(terrain=lambda x, y: np.zeros_like(x)):
    return Scene("test", "walls and a pit", (-1.0, -6.0, 13.0, 6.0), terrain,
                 (Prism("wall", box(10.0, -5.0, 11.0, 5.0), 2.0, "wall"),), (), (), np.zeros((2, 2)), 0.0)


@pytest.fixture(scope="module")
def raster():
    return rasterise(_scene())


def _cast(raster, origin, direction, tmax=30.0, **people):
    d = np.array(direction, dtype=float)
    d /= np.linalg.norm(d)
    r, ids = cast_rays(raster, np.array([origin], dtype=float), d[None, :], 0.02, tmax, **people)
    return r[0], ids[0]


def test_level_beam_hits_the_wall_at_its_distance(raster):
    r, hit = _cast(raster, (0.0, 0.0, 0.5), (1, 0, 0))
    assert r == pytest.approx(10.0, abs=1e-3)
    assert hit == 1  # the first prism


def test_oblique_beam_hits_the_wall_where_trigonometry_says(raster):
    r, _ = _cast(raster, (0.0, 0.0, 0.5), (np.cos(np.deg2rad(25)), np.sin(np.deg2rad(25)), 0))
    assert r == pytest.approx(10.0 / np.cos(np.deg2rad(25)), abs=2e-3)


def test_tilted_beam_hits_flat_ground(raster):
    pitch = np.deg2rad(30)
    r, hit = _cast(raster, (0.0, 0.0, 0.7), (np.cos(pitch), 0, -np.sin(pitch)))
    assert r == pytest.approx(0.7 / np.sin(pitch), abs=1e-3)
    assert hit == 0  # ground


def test_beam_over_the_wall_and_upwards_gives_no_return(raster):
    assert np.isinf(_cast(raster, (0.0, 0.0, 2.5), (1, 0, 0))[0])
    assert np.isinf(_cast(raster, (0.0, 0.0, 0.5), (1, 0, 0.3))[0])
    # beyond the maximum range there is no return either
    assert np.isinf(_cast(raster, (0.0, 0.0, 0.5), (1, 0, 0), tmax=5.0)[0])


def test_beam_falls_into_a_pit_and_meets_its_far_wall():
    pit = lambda x, y: np.where((x >= 3.0) & (x < 5.0), -0.5, 0.0)  # noqa: E731
    raster = rasterise(_scene(pit))
    slope = 0.7 / 3.5  # would meet z = 0 at x = 3.5, inside the pit
    d = np.array([1.0, 0.0, -slope])
    r, _ = _cast(raster, (0.0, 0.0, 0.7), d)
    # at x = 5 the beam is at z = -0.3, above the pit floor: it hits the pit's vertical far wall
    assert r == pytest.approx(5.0 * np.linalg.norm(d), abs=2e-3)


def test_person_blocks_the_beam_but_not_above_their_head(raster):
    people = dict(people_xy=np.array([[[5.0, 0.0]]]), people_r=np.array([0.25]),
                  people_base=np.array([[0.0]]), people_top=np.array([[1.75]]))
    r, hit = _cast(raster, (0.0, 0.0, 0.5), (1, 0, 0), **people)
    assert r == pytest.approx(4.75, abs=1e-6)
    assert hit == -1
    r, hit = _cast(raster, (0.0, 0.0, 1.9), (1, 0, 0), **people)
    assert r == pytest.approx(10.0, abs=1e-3) and hit == 1


def test_person_walks_back_and_forth():
    p = Person((0.0, 0.0), (10.0, 0.0), speed_mps=1.0)
    xy = p.position(np.array([0.0, 5.0, 10.0, 15.0, 20.0]))
    assert xy[:, 0] == pytest.approx([0.0, 5.0, 10.0, 5.0, 0.0])


def test_a_survey_cast_in_windows_is_the_survey_cast_in_the_whole_raster(monkeypatch, short_sim):
    """A campus is too big to rasterise whole at 2 cm: it is cast in windows around the car. Forced on
    a small scene, with windows barely bigger than the lasers' reach, every range comes out the same."""
    import navgis.sim.raycast as raycast
    from navgis.sim.simulate import SimOptions, simulate

    built = []
    real = raycast.rasterise
    monkeypatch.setattr(raycast, "WHOLE_SCENE_MAX_CELLS", 0)
    monkeypatch.setattr(raycast, "WINDOW_MARGIN_M", 2.0)
    monkeypatch.setattr(raycast, "rasterise", lambda *a, **k: built.append(a[2]) or real(*a, **k))
    survey, truth = simulate(SimOptions(scene="plaza", seed=3, duration_s=20.0))
    whole, whole_truth = short_sim
    assert len(built) >= 4   # the car drove out of its window several times
    assert None not in built   # never the whole scene
    np.testing.assert_array_equal(survey.horizontal.ranges_m, whole.horizontal.ranges_m)
    np.testing.assert_array_equal(survey.inclined.ranges_m, whole.inclined.ranges_m)
    assert [o.inclined_hits for o in truth.obstacles] == [o.inclined_hits for o in whole_truth.obstacles]
