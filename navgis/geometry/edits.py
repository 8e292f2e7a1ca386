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
from ..model import Georeference, MapLayers, Obstacle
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
