"""GeoPackage for QGIS: one layer per product, EPSG:4326, provenance in the dataset metadata,
and a default QGIS style per layer so that QGIS opens it styled.

Written with pyogrio (GDAL's vectorised writer, ~4x fiona's writerecords); read back with
fiona and validated with GDAL's validate_gpkg.py in the tests.
"""

from __future__ import annotations

from pathlib import Path

import sqlite3

import numpy as np
import pyogrio.errors
import pyogrio.raw
import shapely

from ..errors import OutputError
from .atomic import atomic_path
from .features import LAYER_TITLES, LayerSet
from .qgis_metadata import add_layer_metadata
from .qgis_styles import add_layer_styles

# What QGIS shows as each layer's description (gpkg_contents.description); empty before.
LAYER_DESCRIPTIONS = {
    "coverage": "Ground the inclined laser observed",
    "unknown": "Inside the surveyed outline but never observed: neither navigable nor an obstacle",
    "navigable": "Observed ground the vehicle can drive: coverage minus obstacles, steps and steep ground",
    "obstacles": "Obstacles: positive (poles, benches, walls) and negative (drop-offs, pits), with height and area",
    "trajectory": "The vehicle's path as localised",
    "trajectory_poses": "The localised poses, with time and quality",
    "gps_fixes": "GPS fixes, with their residual against the georeferenced trajectory",
    "control_points": "Control points and their residuals",
    "edits": "Hand edits: areas a person marked obstacle, navigable or unknown, applied on top of the computed layers",
    "changes": "Obstacles that appeared or disappeared between two surveys of the same place, with both dates",
    "surveys": "The surveys fused into this map: each one's path, start, length and how it was placed",
}
# GeoPackage 1.2: what GDAL >= 2.2 and QGIS >= 3.22 (GDAL 3.6, Debian 12) open without a warning,
# and what Debian's validator accepts (GDAL 3.12 writes 1.4 by default, whose R-tree triggers
# the older validators reject: "Req 75: rtree_coverage_geom_update1 trigger missing").
GPKG_VERSION = "1.2"

GEOMETRY_TYPES = {"coverage": "MultiPolygon", "unknown": "MultiPolygon", "navigable": "MultiPolygon", "obstacles": "MultiPolygon",
                  "trajectory": "LineString", "trajectory_poses": "Point", "gps_fixes": "Point",
                  "control_points": "Point", "edits": "Polygon", "changes": "MultiPolygon", "surveys": "LineString"}


FIXED_STAMP = "2000-01-01T00:00:00.000Z"


def write_gpkg(layer_set: LayerSet, path: str | Path, overwrite: bool = True, crs: str = "EPSG:4326",
               stamp: str | None = None, name: str = "navgis survey", licence: str = "") -> Path:
    """`crs`: EPSG:4326, or a projected CRS (the features are reprojected from lon/lat with pyproj).

    `stamp` (ISO 8601, UTC) goes into every `last_change`: the survey's time, so that the same
    inputs give the same bytes (the app's and the CLI's exports are compared byte for byte);
    GDAL would write the clock's time otherwise. `name` and `licence` go into each layer's QGIS
    metadata (title, licence), with the survey's date and how the map was made and placed."""
    stamp = stamp or FIXED_STAMP
    target = Path(path)
    to_crs = None
    if crs != "EPSG:4326":
        from pyproj import Transformer

        to_crs = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    # No fsync per transaction: the file is a temporary one until the final rename.
    pyogrio.set_gdal_config_options({"OGR_SQLITE_SYNCHRONOUS": "OFF", "OGR_CURRENT_DATE": stamp})
    with atomic_path(target, overwrite) as tmp:
        try:
            _write_layers(layer_set, tmp, crs, to_crs)
            add_layer_styles(tmp, list(layer_set.order), stamp)
            add_layer_metadata(tmp, {layer: (f"{name}: {LAYER_TITLES[layer]}", LAYER_DESCRIPTIONS[layer])
                                     for layer in layer_set.order}, layer_set.metadata, stamp, licence)
        except (pyogrio.errors.DataSourceError, pyogrio.errors.DataLayerError, sqlite3.Error) as err:
            # GDAL's message may carry kilobytes of SQL: its first line is what the user needs
            first = str(err).strip().splitlines()[0][:200] if str(err).strip() else type(err).__name__
            kept = "; the previous file is kept" if target.exists() else ""
            raise OutputError(f"{target}: the GeoPackage could not be written ({first}; is the disk full?){kept}") from None
    return target


def _write_layers(layer_set: LayerSet, tmp: Path, crs: str, to_crs) -> None:  # noqa: ANN001 - a pyproj Transformer
    for k, layer in enumerate(layer_set.order):
        feats = layer_set.layers.get(layer, ())
        gtype = GEOMETRY_TYPES[layer]
        geoms = [f.geometry for f in feats]
        if to_crs is not None:
            geoms = [shapely.transform(g, lambda c: np.column_stack(to_crs.transform(c[:, 0], c[:, 1]))) for g in geoms]
        if gtype == "MultiPolygon":
            geoms = [g if g.geom_type == "MultiPolygon" else shapely.MultiPolygon([g]) for g in geoms]
        fields = layer_set.fields(layer)
        data = [np.array([f.properties[name] for f in feats], dtype=object if kind is str else kind) for name, kind in fields]
        wkb = np.empty(len(geoms), dtype=object)
        wkb[:] = list(shapely.to_wkb(geoms)) if geoms else []
        pyogrio.raw.write(
            str(tmp), wkb, data, [name for name, _ in fields], layer=layer, driver="GPKG",
            geometry_type=gtype, crs=crs, dataset_metadata=layer_set.metadata if k == 0 else None,
            layer_options={"SPATIAL_INDEX": "YES", "DESCRIPTION": LAYER_DESCRIPTIONS[layer]},
            dataset_options={"VERSION": GPKG_VERSION} if k == 0 else None,
        )
