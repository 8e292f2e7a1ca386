"""A survey's layers carried along a bend of its trajectory (geometry/bend_layers.py), against mapping
the survey again along the bent path."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from navgis import pipeline
from navgis.config import NavgisConfig
from navgis.geometry.bend_layers import bend_layers


def _bent(tr, deg_per_m: float, stretch: float, turn0_deg: float = 0.0, shift=(0.0, 0.0)):  # noqa: ANN001, ANN202
    """The trajectory turned about its start by turn0 + deg_per_m per metre of path so far, and moved
    forward by `stretch` per metre: a front end's heading drift and a wheel's scale error, corrected."""
    xy = tr.xyz_m[:, :2]
    path = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    a = np.radians(turn0_deg + deg_per_m * path)
    c, s = np.cos(a), np.sin(a)
    d = xy - xy[0]
    xyz = tr.xyz_m.copy()
    xyz[:, 0] = xy[0, 0] + c * d[:, 0] - s * d[:, 1] + stretch * path + shift[0]
    xyz[:, 1] = xy[0, 1] + s * d[:, 0] + c * d[:, 1] + shift[1]
    rpy = tr.rpy_rad.copy()
    rpy[:, 2] += a
    return replace(tr, xyz_m=xyz, rpy_rad=rpy)


def _centroids(layers) -> np.ndarray:  # noqa: ANN001
    return np.array([[o.polygon.centroid.x, o.polygon.centroid.y] for o in layers.obstacles])


def test_a_rigid_move_carries_every_vertex_exactly(short_result):
    tr, layers = short_result.trajectory, short_result.layers
    moved = bend_layers(layers, tr, _bent(tr, 0.0, 0.0, turn0_deg=2.0, shift=(0.4, -0.3)))
    a = np.radians(2.0)
    x0, y0 = tr.xyz_m[0, 0], tr.xyz_m[0, 1]
    for o, p in zip(layers.obstacles, moved.obstacles):
        xy = np.asarray(o.polygon.exterior.coords)
        want = np.column_stack([x0 + np.cos(a) * (xy[:, 0] - x0) - np.sin(a) * (xy[:, 1] - y0) + 0.4,
                                y0 + np.sin(a) * (xy[:, 0] - x0) + np.cos(a) * (xy[:, 1] - y0) - 0.3])
        assert np.allclose(np.asarray(p.polygon.exterior.coords), want, atol=1e-9)
    assert moved.navigable.area == pytest.approx(layers.navigable.area, rel=1e-9)


def test_a_bend_carried_lands_where_mapping_again_puts_the_obstacles(short_sim, short_result):
    """0.02 degrees per metre and 0.3 % of stretch over the plaza's 19 m: the far obstacles move 8-12 cm.
    Carried, they are where the survey mapped again along the bent path draws them, to the terrain
    grid's own quantisation (what mapping again itself moves by); left where they were, they are not."""
    survey, _ = short_sim
    tr, layers = short_result.trajectory, short_result.layers
    bent = _bent(tr, 0.02, 0.003)
    again = _centroids(pipeline.map_terrain(survey, bent, NavgisConfig())[2])
    carried = cKDTree(_centroids(bend_layers(layers, tr, bent))).query(again)[0]
    stayed = cKDTree(_centroids(layers)).query(again)[0]
    assert len(again) >= 5
    assert np.median(carried) <= 0.04 and np.median(carried) < 0.5 * np.median(stayed), (carried, stayed)
    assert carried.max() < stayed.max()


def test_another_trajectory_s_stamps_are_refused(short_result):
    tr = short_result.trajectory
    with pytest.raises(ValueError, match="stamps"):
        bend_layers(short_result.layers, tr, replace(tr, stamp_ns=tr.stamp_ns + 1))
