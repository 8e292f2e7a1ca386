"""Hand edits: areas a person marked obstacle, navigable or unknown, applied on top of the computed layers.

An edit is stored in lon/lat (config `edits.polygons`), not in the survey's local frame: the local
frame moves when the survey is localised again, the lon/lat of a bench does not. At export each
edit is brought into the local frame of the georeference in force and, in order, decides what the
map is inside its polygon: exactly there and nowhere else.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

from ..config import HandEditConfig
from ..model import Georeference, MapLayers, Obstacle, TerrainLabels
from ..model.cloud import TerrainClass
from .georef import lonlat_to_local
from .raster import as_multipolygon


def edit_polygon(edit: HandEditConfig, g: Georeference) -> shapely.Geometry:
    """The edit's area in the local frame; a self-crossing outline is made valid (its areas kept)."""
    poly = Polygon(lonlat_to_local(np.asarray(edit.lonlat, dtype=np.float64), g))
    return poly if poly.is_valid else shapely.make_valid(poly)


def _minus(geom: shapely.Geometry, area: shapely.Geometry) -> MultiPolygon:
    return as_multipolygon(shapely.difference(geom, area))


def apply_edits(layers: MapLayers, edits: list[HandEditConfig], g: Georeference) -> MapLayers:
    """The layers with each edit applied in order: inside an edit's polygon the map is what it says."""
    for edit in edits:
        area = edit_polygon(edit, g)
        if area.is_empty:
            continue
        kept = []
        for ob in layers.obstacles:
            rest = shapely.difference(ob.polygon, area)
            for part in shapely.get_parts(as_multipolygon(rest)):
                if part.area > 1e-9:
                    kept.append(replace(ob, polygon=part))
        navigable, unknown = _minus(layers.navigable, area), _minus(layers.unknown, area)
        if edit.kind == "obstacle":
            for part in shapely.get_parts(as_multipolygon(area)):
                kept.append(Obstacle(part, "positive", math.nan, 0))
        elif edit.kind == "navigable":
            navigable = as_multipolygon(shapely.union(navigable, area))
        else:
            unknown = as_multipolygon(shapely.union(unknown, area))
        layers = replace(layers, obstacles=tuple(kept), navigable=navigable, unknown=unknown)
    return layers


# what an edit makes of the points inside it, in the classified cloud (LAZ): the map's word, with
# the evidence kept where it agrees (a person's "navigable" does not turn a bench's top into ground
# in a cloud someone may measure; it says the ground there is drivable, and obstacle points go)
_RELABEL = {"obstacle": {TerrainClass.GROUND: TerrainClass.OBSTACLE},
            "navigable": {TerrainClass.OBSTACLE: TerrainClass.GROUND, TerrainClass.NEGATIVE: TerrainClass.GROUND},
            "unknown": {c: TerrainClass.UNKNOWN for c in TerrainClass}}


def edited_labels(labels: TerrainLabels, xy: np.ndarray, edits: list[HandEditConfig], g: Georeference) -> TerrainLabels:
    """The cloud's labels with each edit applied in order, as the layers are: inside an obstacle edit
    ground points become obstacle points, inside a navigable one obstacle and drop-off points become
    ground, inside an unknown one every point becomes unknown."""
    if not edits or len(xy) == 0:
        return labels
    out = labels.labels.copy()
    x, y = np.asarray(xy, dtype=np.float64).T
    for edit in edits:
        area = edit_polygon(edit, g)
        if area.is_empty:
            continue
        shapely.prepare(area)
        inside = shapely.contains_xy(area, x, y)
        for old, new in _RELABEL[edit.kind].items():
            out[inside & (out == old)] = new
    return replace(labels, labels=out, method=labels.method + " + hand edits")
