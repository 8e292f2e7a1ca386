"""GeoJSON (RFC 7946): every layer in one FeatureCollection, each feature tagged with its layer.

WGS84 lon/lat, counter-clockwise outer rings (the RFC's right-hand rule), the same rounded
coordinates as the KML and the GeoPackage. Written with json, not pyogrio's GeoJSON driver
(RFC7946=YES): that driver writes one layer per file, and this is every layer in one collection;
it would also round the coordinates again with its own precision.
"""

from __future__ import annotations

import json
from pathlib import Path

import shapely

from .atomic import atomic_write_text
from .features import LayerSet


def write_geojson(layer_set: LayerSet, path: str | Path, name: str, overwrite: bool = True) -> Path:
    features = []
    for layer in layer_set.order:
        for f in layer_set.layers.get(layer, ()):
            features.append({"type": "Feature", "geometry": shapely.geometry.mapping(f.geometry),
                             "properties": {"layer": layer, "name": f.name, **f.properties}})
    doc = {"type": "FeatureCollection", "name": name, "features": features,
           "navgis": dict(sorted(layer_set.metadata.items()))}
    return atomic_write_text(Path(path), json.dumps(doc, separators=(",", ":")), overwrite)
