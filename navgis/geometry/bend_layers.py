"""A survey's layers carried along when its trajectory is bent: each vertex moved as the trajectory moved
where it passed nearest.

Mapping the survey again along the bent path (pipeline.map_terrain) is the exact answer, and the cost of
reading the recording and labelling its whole cloud again; a campus solved as one graph bends every
survey it registered, each by a correction that changes over tens of metres of path (the bends of a
front end's drift), while the terrain stage's polygons are drawn within metres of where the car was.
So each vertex takes the rigid corrections of the K nearest places of the trajectory, blended by
distance: the same answer to the smoothness of the correction, for milliseconds instead of seconds.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import shapely
from scipy.spatial import cKDTree

from ..model import MapLayers, Trajectory
from .raster import as_multipolygon

SPACING_M = 0.25    # the trajectory's places, this far apart along the path
K = 4


def bend_layers(layers: MapLayers, own: Trajectory, bent: Trajectory) -> MapLayers:
    """`layers`, drawn along `own`, moved to where `bent` (the same stamps, another path) would draw them."""
    if not np.array_equal(own.stamp_ns, bent.stamp_ns):
        raise ValueError("bend_layers: the bent trajectory must have the own one's stamps")
    a, b = own.xyz_m[:, :2], bent.xyz_m[:, :2]
    path = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(a, axis=0).T))])
    keep = np.unique(np.searchsorted(path, np.arange(0.0, path[-1] + SPACING_M, SPACING_M)).clip(0, len(a) - 1))
    turn = np.angle(np.exp(1j * (bent.rpy_rad[keep, 2] - own.rpy_rad[keep, 2])))
    c, s = np.cos(turn), np.sin(turn)
    pa = a[keep]
    tx = b[keep, 0] - (c * pa[:, 0] - s * pa[:, 1])
    ty = b[keep, 1] - (s * pa[:, 0] + c * pa[:, 1])
    tree, k = cKDTree(pa), min(K, len(pa))

    def move(xy: np.ndarray) -> np.ndarray:
        if not len(xy):
            return xy
        d, i = tree.query(xy, k=k)
        d, i = d.reshape(len(xy), k), i.reshape(len(xy), k)
        w = 1.0 / (d + 0.5)
        w /= w.sum(axis=1, keepdims=True)
        x = np.sum(w * (c[i] * xy[:, :1] - s[i] * xy[:, 1:] + tx[i]), axis=1)
        y = np.sum(w * (s[i] * xy[:, :1] + c[i] * xy[:, 1:] + ty[i]), axis=1)
        return np.column_stack([x, y])

    def carried(g: shapely.Geometry) -> shapely.MultiPolygon:
        return as_multipolygon(shapely.transform(g, move))

    obstacles = []
    for o in layers.obstacles:   # a footprint stays one polygon (a fold, if any, is a sliver)
        parts = carried(o.polygon).geoms
        if parts:
            obstacles.append(replace(o, polygon=max(parts, key=lambda p: p.area)))
    return replace(layers, obstacles=tuple(obstacles), navigable=carried(layers.navigable),
                   coverage=carried(layers.coverage), unknown=carried(layers.unknown))
