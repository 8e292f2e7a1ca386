"""KML / KMZ for Google Earth and Google Maps.

Written with ElementTree rather than simplekml: simplekml numbers every element from a global
counter, so two exports in one process differ byte for byte, and its output is twice the size
and ~7x slower (../shared/PERFORMANCE.md section 5.10). Elements are emitted in the order the
OGC KML 2.2 schema requires, styles inline on each placemark (colours are aabbggrr), outer rings
counter-clockwise, coordinates rounded once upstream.
"""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Point, Polygon

from ..errors import OutputError

from .atomic import atomic_path
from .features import LAYER_TITLES, Feature, LayerSet

KML_NS = "http://www.opengis.net/kml/2.2"

# (line colour, fill colour, line width) per layer; KML colours are aabbggrr.
STYLES: dict[str, tuple[str, str, float]] = {
    "coverage": ("ffc0c0c0", "20c0c0c0", 1.0),
    "unknown": ("ff505050", "99505050", 1.0),
    "navigable": ("ff00b000", "6600ff00", 1.0),
    "obstacles": ("ff0000ff", "b30000ff", 1.5),
    "negative": ("ff8b008b", "b38b008b", 1.5),
    "trajectory": ("ffff5500", "00000000", 3.0),
    "gps_fixes": ("ff00ffff", "ff00ffff", 1.0),
    "control_points": ("ffff00ff", "ffff00ff", 1.2),
    "edits": ("ff00a5ff", "00000000", 2.5),   # orange outlines over the layers they change
    "appeared": ("ff00d7ff", "6600d7ff", 2.5),     # gold: new since the earlier survey
    "disappeared": ("ffffff00", "33ffff00", 2.5),  # cyan outline: gone since the earlier survey
    "surveys": ("ffff5500", "00000000", 2.5),
}


def kml_layers(layer_set: LayerSet) -> tuple[str, ...]:
    """Every layer but the poses (a point every half second would bury the map in Google Earth)."""
    return tuple(name for name in layer_set.order if name != "trajectory_poses")
ICON = "http://maps.google.com/mapfiles/kml/shapes/placemark_circle.png"


def _sub(parent: ET.Element, tag: str, text: str | None = None) -> ET.Element:
    e = ET.SubElement(parent, tag)
    if text is not None:
        e.text = text
    return e


def _coords(seq) -> str:
    return " ".join(f"{x!r},{y!r}" for x, y in ((float(c[0]), float(c[1])) for c in seq))


def _polygon(parent: ET.Element, p: Polygon) -> None:
    pe = _sub(parent, "Polygon")
    ring = _sub(_sub(pe, "outerBoundaryIs"), "LinearRing")
    _sub(ring, "coordinates", _coords(p.exterior.coords))
    for hole in p.interiors:
        _sub(_sub(_sub(pe, "innerBoundaryIs"), "LinearRing"), "coordinates", _coords(hole.coords))


def _geometry(parent: ET.Element, g: shapely.Geometry) -> None:
    if isinstance(g, Polygon):
        _polygon(parent, g)
    elif isinstance(g, MultiPolygon):
        if len(g.geoms) == 1:
            _polygon(parent, g.geoms[0])
        else:
            mg = _sub(parent, "MultiGeometry")
            for p in g.geoms:
                _polygon(mg, p)
    elif isinstance(g, LineString):
        ls = _sub(parent, "LineString")
        _sub(ls, "tessellate", "1")
        _sub(ls, "coordinates", _coords(g.coords))
    elif isinstance(g, Point):
        _sub(_sub(parent, "Point"), "coordinates", _coords(g.coords))
    else:
        raise TypeError(f"KML export: unsupported geometry {g.geom_type}")


def _style(parent: ET.Element, key: str, point: bool, colour: str = "") -> None:
    line, fill, width = STYLES[key]
    if colour.startswith("#") and len(colour) == 7:   # #rrggbb, as a feature's own colour (a survey's)
        line = "ff" + colour[5:7] + colour[3:5] + colour[1:3]
    st = _sub(parent, "Style")
    if point:
        icon = _sub(st, "IconStyle")
        _sub(icon, "color", line)
        _sub(icon, "scale", "0.6")
        _sub(_sub(icon, "Icon"), "href", ICON)
        if key == "gps_fixes":   # hundreds of fixes: their names in the balloon, not on the map
            _sub(_sub(st, "LabelStyle"), "scale", "0")
        return
    ls = _sub(st, "LineStyle")
    _sub(ls, "color", line)
    _sub(ls, "width", f"{width:g}")
    ps = _sub(st, "PolyStyle")
    _sub(ps, "color", fill)


def _num(v: object, fmt: str) -> str:
    try:
        x = float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return "?"
    return "?" if x != x else format(x, fmt)


def describe(layer: str, p: dict) -> str:
    """The short text a balloon shows: what the feature is, in words, with its numbers."""
    if layer == "obstacles":
        if p.get("kind") == "negative":
            return (f"Drop-off or pit: {_num(p.get('height_m'), '.2f')} m deep, {_num(p.get('area_m2'), '.2f')} m², "
                    f"from {p.get('point_count', '?')} laser points. Not drivable.")
        return (f"Obstacle (a pole, bench, wall or kerb): {_num(p.get('height_m'), '.2f')} m high, "
                f"{_num(p.get('area_m2'), '.2f')} m², from {p.get('point_count', '?')} laser points.")
    if layer in ("coverage", "navigable", "unknown"):
        what = {"coverage": "Ground the lasers saw", "navigable": "Navigable: seen by the lasers and drivable",
                "unknown": "Never observed: the lasers did not see it, so nothing is known"}[layer]
        return f"{what}; {_num(p.get('area_m2'), ',.0f')} m²."
    if layer == "trajectory":
        return (f"The car's path, {_num(p.get('length_m'), '.1f')} m, found by {p.get('source', '?')}; "
                f"mean pose quality {_num(p.get('mean_quality'), '.2f')} (0-1).")
    if layer == "gps_fixes":
        return (f"GPS fix at {_num(p.get('time_s'), '.1f')} s: quality {p.get('quality', '?')}, HDOP "
                f"{_num(p.get('hdop'), '.1f')}, {p.get('satellites', '?')} satellites; "
                f"{_num(p.get('residual_m'), '.2f')} m from where the map puts the antenna.")
    if layer == "edits":
        what = {"obstacle": "an obstacle", "navigable": "navigable", "unknown": "unknown"}.get(p.get("kind"), "?")
        return (f"Hand edit: marked {what}{' on ' + p['date'] if p.get('date') else ''}"
                f"{' (' + p['reason'] + ')' if p.get('reason') else ''}; {_num(p.get('area_m2'), ',.1f')} m².")
    if layer == "control_points":
        return f"Control point {p.get('name', '')}: the map puts it {_num(p.get('residual_m'), '.2f')} m from here."
    if layer == "changes":
        what = "an obstacle" if p.get("kind") == "positive" else "a drop-off or pit"
        if p.get("change") == "appeared":
            return (f"Appeared: {what} of {_num(p.get('area_m2'), '.2f')} m² not there on {p.get('before', '?')} "
                    f"({p.get('before_survey', '?')}), seen on {p.get('after', '?')} ({p.get('after_survey', '?')}).")
        return (f"Disappeared: {what} of {_num(p.get('area_m2'), '.2f')} m² seen on {p.get('before', '?')} "
                f"({p.get('before_survey', '?')}), gone on {p.get('after', '?')} ({p.get('after_survey', '?')}).")
    if layer == "surveys":
        return (f"Survey {p.get('name', '?')}: started {p.get('start', '?')}, {_num(p.get('duration_s'), '.0f')} s, "
                f"{_num(p.get('length_m'), '.0f')} m; placed by {p.get('placed_by', '?')} "
                f"(moved {_num(p.get('moved_m'), '.2f')} m from where its own GPS put it).")
    return ""


def _last_seen(p: dict) -> str:
    """What a fused map says of an obstacle beyond its size: when and by which survey it was last seen."""
    return f" Last observed {p['last_observed']} ({p.get('survey', '?')})." if p.get("last_observed") else ""


def _placemark(folder: ET.Element, layer: str, f: Feature) -> None:
    pm = _sub(folder, "Placemark")
    name = f.name or (f"GPS fix at {_num(f.properties.get('time_s'), '.1f')} s" if layer == "gps_fixes" else "")
    if name:
        _sub(pm, "name", name)
    text = describe(layer, f.properties) + (_last_seen(f.properties) if layer == "obstacles" else "")
    if text:
        _sub(pm, "description", text)
    key = "negative" if layer == "obstacles" and f.properties.get("kind") == "negative" else layer
    if layer == "changes":
        key = f.properties.get("change", "appeared")
    _style(pm, key, isinstance(f.geometry, Point), str(f.properties.get("colour", "")) if layer == "surveys" else "")
    if f.properties:
        ed = _sub(pm, "ExtendedData")
        for k, v in f.properties.items():
            d = _sub(ed, "Data")
            d.set("name", k)
            _sub(d, "value", str(v))
    _geometry(pm, f.geometry)


# Google Maps' documented KmlLayer limits (developers.google.com/kml/documentation/mapsSupport).
MAX_FEATURES = 1000
MAX_BYTES = 10 * 1024 * 1024
MAX_KMZ_BYTES = 3 * 1024 * 1024


def kml_document(layer_set: LayerSet, name: str) -> bytes:
    return _serialised(_document(layer_set, name))


def _serialised(root: ET.Element) -> bytes:
    buf = io.BytesIO()
    ET.ElementTree(root).write(buf, encoding="UTF-8", xml_declaration=True)
    return buf.getvalue()


def _document(layer_set: LayerSet, name: str) -> ET.Element:
    """The <kml> element of `layer_set`: its Document, description, record and a Folder per layer."""
    ET.register_namespace("", KML_NS)
    root = ET.Element("kml", xmlns=KML_NS)
    doc = _sub(root, "Document")
    _sub(doc, "name", name)
    _sub(doc, "description", document_description(layer_set.metadata))
    if layer_set.metadata:   # the whole record (config included), for programs rather than people
        ed = _sub(doc, "ExtendedData")
        for k, v in sorted(layer_set.metadata.items()):
            d = _sub(ed, "Data")
            d.set("name", k)
            _sub(d, "value", str(v))
    for layer in kml_layers(layer_set):
        feats = layer_set.layers.get(layer, ())
        if not feats:
            continue
        folder = _sub(doc, "Folder")
        _sub(folder, "name", LAYER_TITLES[layer])
        for f in feats:
            _placemark(folder, layer, f)
    return root


def document_description(meta: dict[str, str]) -> str:
    """What the map is, when the survey was made and how it was placed, in a few lines."""
    if not meta:
        return "Navigability map made by navgis."
    lines = [f"Navigability map made by navgis {meta.get('navgis_version', '')}".rstrip() + "."]
    if meta.get("survey_start_utc"):
        lines.append(f"Surveyed {meta['survey_start_utc']} (UTC), for {meta.get('survey_duration_s', '?')} s.")
    lines.append(f"Trajectory: {meta.get('localisation', '?')}. Terrain: {meta.get('terrain_method', '?')}.")
    geo = f"Placed by {meta.get('georef_method', '?')} georeference"
    if meta.get("georef_rmse_m"):
        geo += f", GPS fit RMSE {meta['georef_rmse_m']} m"
    if meta.get("georef_position_sigma_m"):
        geo += f" (±{meta['georef_position_sigma_m']} m, ±{meta.get('georef_gamma_sigma_deg', '?')}° in rotation)"
    lines.append(geo + ".")
    if meta.get("basemap"):
        lines.append(f"Aligned against the basemap {meta['basemap']}"
                     + (f" ({meta['basemap_attribution']})" if meta.get("basemap_attribution") else "") + ".")
    lines.append("Green: navigable. Red: obstacles. Purple: drop-offs and pits. Grey: never observed.")
    return "\n".join(lines)


def _master(name: str, parts: list[Path]) -> bytes:
    """A document of NetworkLinks to the parts, so the name asked for opens the whole map."""
    ET.register_namespace("", KML_NS)
    root = ET.Element("kml", xmlns=KML_NS)
    doc = _sub(root, "Document")
    _sub(doc, "name", name)
    _sub(doc, "description", f"{name}: {len(parts)} parts, each within Google Maps' limits; this file opens them all.")
    for k, part in enumerate(parts):
        link = _sub(doc, "NetworkLink")
        _sub(link, "name", f"{name} (part {k + 1} of {len(parts)})")
        _sub(_sub(link, "Link"), "href", part.name)   # beside this file
    return _serialised(root)


def _kmz(data: bytes) -> bytes:
    buf = io.BytesIO()
    info = zipfile.ZipInfo("doc.kml", date_time=(2000, 1, 1, 0, 0, 0))  # fixed date: byte-identical files
    info.compress_type = zipfile.ZIP_DEFLATED
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr(info, data)
    return buf.getvalue()


def _chunks(layer_set: LayerSet, size: int) -> list[LayerSet]:
    """Consecutive slices of the features, `size` at most in each, layers kept in order."""
    flat = [(layer, f) for layer in kml_layers(layer_set) for f in layer_set.layers.get(layer, ())]
    out = []
    for k in range(0, max(len(flat), 1), size):
        part: dict[str, list[Feature]] = {}
        for layer, f in flat[k:k + size]:
            part.setdefault(layer, []).append(f)
        out.append(LayerSet({key: tuple(v) for key, v in part.items()}, layer_set.georef, layer_set.metadata,
                            layer_set.order, layer_set.schema))
    return out


def write_kml(layer_set: LayerSet, path: str | Path, name: str, overwrite: bool = True) -> list[Path]:
    """`.kml`, or `.kmz` (doc.kml zipped, as Google Earth expects), written atomically.

    Within Google Maps' limits (1,000 features, 10 MB, 3 MB zipped) it is one file. Beyond them it
    is split into NAME-part1.kml, NAME-part2.kml, and so on, each within the limits (features are
    never dropped or simplified here), and NAME.kml itself is a master file of NetworkLinks to
    them, so Google Earth opens the whole map from the name asked for. Returns every path written
    (the parts, then the master).
    """
    target = Path(path)
    kmz = target.suffix.lower() == ".kmz"

    def encode(ls: LayerSet, title: str) -> bytes:
        data = kml_document(ls, title)
        return _kmz(data) if kmz else data

    def fits(blob: bytes, raw_len: int) -> bool:
        return raw_len <= MAX_BYTES and (not kmz or len(blob) <= MAX_KMZ_BYTES)

    count = sum(len(layer_set.layers.get(layer, ())) for layer in kml_layers(layer_set))
    whole = kml_document(layer_set, name)
    if count <= MAX_FEATURES and fits(_kmz(whole) if kmz else whole, len(whole)):
        blobs = [(target, _kmz(whole) if kmz else whole)]
    else:
        size = MAX_FEATURES
        while True:
            parts = _chunks(layer_set, size)
            docs = [kml_document(p, f"{name} (part {k + 1} of {len(parts)})") for k, p in enumerate(parts)]
            blobs = [(target.with_name(f"{target.stem}-part{k + 1}{target.suffix}"), _kmz(d) if kmz else d)
                     for k, d in enumerate(docs)]
            if all(fits(b, len(d)) for (_, b), d in zip(blobs, docs)) or size == 1:
                break
            size = max(1, size // 2)
        master = _master(name, [p for p, _ in blobs])
        blobs.append((target, _kmz(master) if kmz else master))
    for out, _blob in blobs:
        if out.exists() and not overwrite:
            raise OutputError(f"{out}: exists and won't be overwritten without --overwrite")
    written = []
    for out, blob in blobs:
        with atomic_path(out, overwrite) as tmp:
            tmp.write_bytes(blob)
        written.append(out)
    return written


# A super-overlay's tile is drawn once its square is this many pixels across on screen, so Google
# Earth opens a campus at a glance and loads the features of what is in view as one zooms in.
TILE_MIN_LOD_PIXELS = 256


def _region(parent: ET.Element, bbox: tuple[float, float, float, float]) -> None:
    west, south, east, north = bbox
    region = _sub(parent, "Region")
    box = _sub(region, "LatLonAltBox")
    for tag, v in (("north", north), ("south", south), ("east", east), ("west", west)):
        _sub(box, tag, repr(float(v)))
    lod = _sub(region, "Lod")
    _sub(lod, "minLodPixels", str(TILE_MIN_LOD_PIXELS))
    _sub(lod, "maxLodPixels", "-1")


def super_overlay_root(root: LayerSet, tiles: list[tuple[str, tuple[float, float, float, float]]], name: str) -> bytes:
    """doc.kml of a super-overlay: `root`'s layers, then a NetworkLink per tile loaded on its Region."""
    doc = _document(root, name)
    folder = _sub(doc[0], "Folder")   # inside its Document
    _sub(folder, "name", f"Map tiles ({len(tiles)})")
    for tile, bbox in tiles:
        link = _sub(folder, "NetworkLink")
        _sub(link, "name", f"tile {tile}")
        _region(link, bbox)
        ln = _sub(link, "Link")
        _sub(ln, "href", f"tiles/{tile}.kml")
        _sub(ln, "viewRefreshMode", "onRegion")
    return _serialised(doc)


def write_super_overlay(root: LayerSet, tiles: list[tuple[str, tuple[float, float, float, float], LayerSet]],
                        path: str | Path, name: str, overwrite: bool = True) -> Path:
    """A KMZ whose doc.kml holds `root`'s layers (the surveys, the changes) and a NetworkLink per tile
    with its Region (west, south, east, north), each tile's features in tiles/NAME.kml inside the
    KMZ. A tile's file depends on its own features only, so a tile nothing touched keeps its bytes."""
    import zipfile

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for entry, data in [("doc.kml", super_overlay_root(root, [(t, b) for t, b, _ in tiles], name))] + [
                (f"tiles/{t}.kml", kml_document(ls, f"{name}: tile {t}")) for t, _, ls in tiles]:
            info = zipfile.ZipInfo(entry, date_time=(2000, 1, 1, 0, 0, 0))   # fixed date: byte-identical files
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, data)
    target = Path(path)
    with atomic_path(target, overwrite) as tmp:
        tmp.write_bytes(buf.getvalue())
    return target


# Google My Maps' import limits (support.google.com/mymaps/answer/3024836): 2,000 features a layer, 5 MB a file.
MY_MAPS_FEATURES = 2000
MY_MAPS_BYTES = 5 * 1024 * 1024
M_PER_DEG = 111_320.0


def _grouped(feats: tuple[Feature, ...], limit: int) -> tuple[Feature, ...]:
    """At most `limit` features: neighbours (in a grid, its cells doubled until few enough) as one
    multi-part feature each, with their count and summed area. Nothing is dropped."""
    if len(feats) <= limit:
        return feats
    xy = np.array([[f.geometry.centroid.x, f.geometry.centroid.y] for f in feats])
    cell = 10.0 / M_PER_DEG
    while True:
        keys = np.floor(xy / cell).astype(np.int64)
        _, which = np.unique(keys, axis=0, return_inverse=True)
        if which.max() + 1 <= limit:
            break
        cell *= 2
    out = []
    for g in range(int(which.max()) + 1):
        members = [feats[k] for k in np.flatnonzero(which == g)]
        geom = shapely.union_all([m.geometry for m in members])
        kinds = {m.properties.get("kind") for m in members}
        props = {"kind": kinds.pop() if len(kinds) == 1 else "mixed", "count": len(members),
                 "area_m2": round(sum(float(m.properties.get("area_m2", 0.0)) for m in members), 3)}
        out.append(Feature(shapely.orient_polygons(geom), props, f"{len(members)} features"))
    return tuple(out)


def my_maps_sized(layer_set: LayerSet, name: str) -> tuple[LayerSet, float]:
    """The layers within My Maps' limits, by simplification, never by dropping a feature: a layer of more
    features than it takes is grouped (_grouped), then outlines are simplified (Douglas-Peucker, from
    5 cm, doubling) until the document fits. Returns the layers and the tolerance used (m; 0 = none)."""
    layers = {k: _grouped(v, MY_MAPS_FEATURES) for k, v in layer_set.layers.items()}
    ls = LayerSet(layers, layer_set.georef, layer_set.metadata, layer_set.order, layer_set.schema)
    tol = 0.0
    while len(kml_document(ls, name)) > MY_MAPS_BYTES:
        tol = 0.05 if tol == 0 else tol * 2
        if tol > 50:
            raise OutputError(f"{name}: does not fit Google My Maps' 5 MB even with outlines simplified by 50 m")
        simpler = {k: tuple(Feature(shapely.simplify(f.geometry, tol / M_PER_DEG, preserve_topology=True)
                                    if not isinstance(f.geometry, Point) else f.geometry, f.properties, f.name)
                            for f in v) for k, v in layers.items()}
        ls = LayerSet(simpler, layer_set.georef, layer_set.metadata, layer_set.order, layer_set.schema)
    return ls, tol


def write_my_maps_kml(layer_set: LayerSet, path: str | Path, name: str, overwrite: bool = True) -> tuple[Path, float]:
    """One .kml Google My Maps imports (≤ 2,000 features a layer, ≤ 5 MB); the tolerance used is returned."""
    ls, tol = my_maps_sized(layer_set, name)
    target = Path(path)
    with atomic_path(target, overwrite) as tmp:
        tmp.write_bytes(kml_document(ls, name))
    return target, tol
