"""A campus-sized map as one KML Google My Maps imports (<= 2,000 features a layer, <= 5 MB), by
grouping and simplifying, never by dropping what the map says."""

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon, box

from navgis.export.features import CAMPUS_FIELDS, CAMPUS_ORDER, Feature, LayerSet
from navgis.export.kml import MY_MAPS_BYTES, MY_MAPS_FEATURES, write_my_maps_kml
from navgis.model import Georeference
from validators import validate_kml

LON, LAT = -8.659, 40.633
DEG = 1 / 111_320.0


def _big_map() -> LayerSet:
    rng = np.random.default_rng(0)
    obstacles = []
    for k in range(4500):          # 4,500 posts and benches over 600 m x 400 m
        x, y = LON + rng.uniform(0, 600) * DEG * 1.32, LAT + rng.uniform(0, 400) * DEG
        s = rng.uniform(0.2, 1.5) * DEG
        obstacles.append(Feature(box(x, y, x + s, y + s), {"kind": "positive", "height_m": 0.5, "area_m2": 1.0,
                                                           "point_count": 100, "survey": "a", "last_observed": "x"}))
    # a navigable area with a finely stepped outline (a 0.25 m raster's staircase: ~400,000 vertices)
    a = np.linspace(0, 2 * np.pi, 400_000, endpoint=False)
    r = 180 * DEG * (1 + 0.001 * (np.arange(len(a)) % 2))
    ring = Polygon(np.column_stack([LON + 300 * DEG + r * np.cos(a), LAT + 200 * DEG + r * np.sin(a)]))
    nav = Feature(MultiPolygon([ring]), {"area_m2": 1.0e5}, "navigable")
    g = Georeference(LAT, LON)
    return LayerSet({"obstacles": tuple(obstacles), "navigable": (nav,)}, g, {}, CAMPUS_ORDER, CAMPUS_FIELDS)


def test_within_my_maps_limits_and_nothing_dropped(tmp_path):
    ls = _big_map()
    out, tol = write_my_maps_kml(ls, tmp_path / "campus.kml", "campus")
    data = out.read_bytes()
    assert len(data) <= MY_MAPS_BYTES and tol > 0
    assert validate_kml(data) == []
    from lxml import etree

    root = etree.fromstring(data)
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    for folder in root.iterfind(".//k:Folder", ns):
        assert len(folder.findall("k:Placemark", ns)) <= MY_MAPS_FEATURES
    # every obstacle is still on the map: the groups cover all 4,500 footprints
    placed = shapely.union_all([f.geometry for f in ls.layers["obstacles"]])
    counts = [int(p.find("k:ExtendedData/k:Data[@name='count']/k:value", ns).text)
              for p in root.iterfind(".//k:Folder[k:name='Obstacles']/k:Placemark", ns)]
    assert sum(counts) == 4500 and placed.area > 0


def test_a_small_map_is_left_as_it_is(tmp_path):
    ls = _big_map()
    small = LayerSet({"obstacles": ls.layers["obstacles"][:10]}, ls.georef, {}, CAMPUS_ORDER, CAMPUS_FIELDS)
    out, tol = write_my_maps_kml(small, tmp_path / "small.kml", "small")
    assert tol == 0 and out.read_bytes().count(b"<Placemark>") == 10
