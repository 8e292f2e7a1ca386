"""GeoPackage for QGIS: one layer per product, EPSG:4326, provenance in the dataset metadata,
and a default QGIS style per layer so that QGIS opens it styled.

Written with pyogrio (GDAL's vectorised writer, ~4x fiona's writerecords); read back with
fiona and validated with GDAL's validate_gpkg.py in the tests.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyogrio.raw
import shapely

from .atomic import atomic_path
from .features import LAYER_FIELDS, LAYER_ORDER, LayerSet
from .qgis_styles import add_layer_styles

GEOMETRY_TYPES = {"coverage": "MultiPolygon", "unknown": "MultiPolygon", "navigable": "MultiPolygon", "obstacles": "MultiPolygon",
                  "trajectory": "LineString", "trajectory_poses": "Point", "gps_fixes": "Point",
                  "control_points": "Point"}


def write_gpkg(layer_set: LayerSet, path: str | Path, overwrite: bool = True, crs: str = "EPSG:4326") -> Path:
    """`crs`: EPSG:4326, or a projected CRS (the features are reprojected from lon/lat with pyproj)."""
    target = Path(path)
    to_crs = None
    if crs != "EPSG:4326":
        from pyproj import Transformer

        to_crs = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    # No fsync per transaction: the file is a temporary one until the final rename.
    pyogrio.set_gdal_config_options({"OGR_SQLITE_SYNCHRONOUS": "OFF"})
    with atomic_path(target, overwrite) as tmp:
        for k, layer in enumerate(LAYER_ORDER):
            feats = layer_set.layers.get(layer, ())
            gtype = GEOMETRY_TYPES[layer]
            geoms = [f.geometry for f in feats]
            if to_crs is not None:
                geoms = [shapely.transform(g, lambda c: np.column_stack(to_crs.transform(c[:, 0], c[:, 1]))) for g in geoms]
            if gtype == "MultiPolygon":
                geoms = [g if g.geom_type == "MultiPolygon" else shapely.MultiPolygon([g]) for g in geoms]
            fields = LAYER_FIELDS[layer]
            data = [np.array([f.properties[name] for f in feats], dtype=object if kind is str else kind) for name, kind in fields]
            wkb = np.empty(len(geoms), dtype=object)
            wkb[:] = list(shapely.to_wkb(geoms)) if geoms else []
            pyogrio.raw.write(
                str(tmp), wkb, data, [name for name, _ in fields], layer=layer, driver="GPKG",
                geometry_type=gtype, crs=crs, dataset_metadata=layer_set.metadata if k == 0 else None,
                layer_options={"SPATIAL_INDEX": "YES"},
            )
        add_layer_styles(tmp, list(LAYER_ORDER))
    return target
