"""Exports: KML valid against the OGC schema, GeoPackage valid for GDAL and readable by fiona."""

import re
import zipfile

import fiona
import numpy as np
import pytest
import shapely
from shapely.geometry import shape

from navgis import pipeline
from navgis.errors import OutputError
from validators import validate_gpkg, validate_kml


@pytest.fixture(scope="module")
def exported(tmp_path_factory, short_sim, short_result):
    survey, _ = short_sim
    folder = tmp_path_factory.mktemp("export")
    outs = [folder / "m.kml", folder / "m.kmz", folder / "m.gpkg", folder / "m.png"]
    pipeline.export(short_result, survey, outs)
    return folder


def test_kml_is_valid_ogc_kml_with_styles_and_attributes(exported):
    data = (exported / "m.kml").read_bytes()
    assert validate_kml(data) == []
    text = data.decode()
    assert "<Folder><name>Obstacles</name>" in text and "<Folder><name>Navigable</name>" in text
    assert "<PolyStyle><color>b30000ff</color>" in text  # obstacles red, aabbggrr
    assert '<Data name="height_m">' in text
    with zipfile.ZipFile(exported / "m.kmz") as z:
        assert z.namelist() == ["doc.kml"]
        assert z.read("doc.kml") == data


def test_kml_placemarks_have_names_and_descriptions_people_can_read(exported, short_sim):
    """Google Earth shows a placemark's name in the list and its description in the balloon: every
    placemark has both, obstacles say kind, height and area in words, and the Document says what
    the map is and when the survey was made instead of a dump of keys."""
    import datetime

    from lxml import etree

    doc = etree.fromstring((exported / "m.kml").read_bytes())
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    placemarks = doc.findall(".//k:Placemark", ns)
    assert placemarks and all(p.findtext("k:name", namespaces=ns) for p in placemarks)
    assert all(p.findtext("k:description", namespaces=ns) for p in placemarks)
    fixes = doc.xpath("//k:Folder[k:name='GPS fixes']/k:Placemark", namespaces=ns)
    assert fixes and fixes[0].findtext("k:name", namespaces=ns).startswith("GPS fix at ")
    obstacles = doc.xpath("//k:Folder[k:name='Obstacles']/k:Placemark/k:description/text()", namespaces=ns)
    assert any(re.match(r"Obstacle \(.*\): \d+\.\d\d m high, \d+\.\d\d m², from \d+ laser points", d) for d in obstacles)
    about = doc.findtext("k:Document/k:description", namespaces=ns)
    start = datetime.datetime.fromtimestamp(short_sim[0].time_span_ns()[0] * 1e-9, datetime.timezone.utc)
    assert about.startswith("Navigability map made by navgis") and f"Surveyed {start:%Y-%m-%d %H:%M}" in about
    assert "{" not in about   # the config is in the Document's ExtendedData, not in the text
    assert doc.xpath("//k:Document/k:ExtendedData/k:Data[@name='config']", namespaces=ns)


def test_geotiff_opens_as_classes_with_a_colour_table_names_and_float_heights(short_sim, short_result, tmp_path):
    """A GIS reader sees a classified raster: one UInt8 band with a colour table (never observed
    is nodata, so transparent), category names GDAL reads from the .aux.xml, a QGIS paletted style with labels;
    the heights as floats with NaN nodata in their own file; overviews when it is large."""
    import rasterio
    from lxml import etree

    from navgis.config import load_config
    from navgis.export.rasters import RASTER_CLASSES

    survey, _ = short_sim
    fine = pipeline.Result(**{**short_result.__dict__, "config": load_config(None, ["export.raster_cell_m=0.01"])})
    written = pipeline.export(fine, survey, [tmp_path / "m.tif"])
    assert [p.name for p in written] == ["m.tif", "m-height.tif", "m.qml", "m.tif.aux.xml"]
    with rasterio.open(tmp_path / "m.tif") as r:
        assert r.count == 1 and r.dtypes == ("uint8",) and r.crs.is_projected
        cmap = r.colormap(1)
        assert r.nodata == 0 and cmap[1] == (60, 200, 60, 255) and cmap[2] == (220, 30, 30, 255)
        assert "0 never observed" in r.descriptions[0] and "4 drop-off or pit" in r.descriptions[0]
        assert r.tags(1)["navgis_classes"].startswith("0 never observed; 1 navigable")  # GDAL read the .aux.xml
        assert max(r.width, r.height) > 1024 and r.overviews(1)[:2] == [2, 4]
        cls = r.read(1)
        assert set(np.unique(cls)) <= set(RASTER_CLASSES) and (cls == 1).sum() > 0 and (cls == 2).sum() > 0
    pam = etree.parse(str(tmp_path / "m.tif.aux.xml"))
    assert pam.xpath("//PAMRasterBand[@band='1']/CategoryNames/Category/text()") == [v[0] for v in RASTER_CLASSES.values()]
    style = etree.parse(str(tmp_path / "m.qml"))
    (renderer,) = style.xpath("//rasterrenderer")
    assert renderer.get("type") == "paletted" and renderer.get("band") == "1"
    labels = {int(e.get("value")): e.get("label") for e in style.xpath("//paletteEntry")}
    assert labels == {k: v[0] for k, v in RASTER_CLASSES.items()}
    with rasterio.open(tmp_path / "m-height.tif") as h:
        assert h.count == 2 and h.dtypes == ("float32", "float32") and np.isnan(h.nodata)
        z = h.read(1)
        assert np.isnan(z[cls == 0]).mean() > 0.9 and np.nanmedian(np.abs(z[cls == 1])) < 0.1


def test_gpkg_layers_carry_qgis_metadata_with_title_abstract_survey_date_and_licence(short_sim, short_result, tmp_path):
    """QGIS's Metadata tab reads one 'http://mrcc.com/qgis.dtd' record per layer from gpkg_metadata
    (GDAL's own key/value XML left it blank)."""
    import datetime
    import sqlite3

    from lxml import etree

    from navgis.config import load_config

    survey, _ = short_sim
    cfg = load_config(None, ["export.licence=CC-BY-4.0", "export.name=Campus north"])
    pipeline.export(pipeline.Result(**{**short_result.__dict__, "config": cfg}), survey, [tmp_path / "m.gpkg"])
    validate_gpkg(tmp_path / "m.gpkg")
    con = sqlite3.connect(tmp_path / "m.gpkg")
    try:
        rows = con.execute("SELECT r.table_name, m.metadata FROM gpkg_metadata m JOIN gpkg_metadata_reference r "
                           "ON r.md_file_id = m.id WHERE m.md_standard_uri = 'http://mrcc.com/qgis.dtd' "
                           "AND r.reference_scope = 'table'").fetchall()
        layers = {r[0] for r in con.execute("SELECT table_name FROM gpkg_contents WHERE data_type = 'features'")}
    finally:
        con.close()
    assert {t for t, _ in rows} == layers
    xml = {t: etree.fromstring(m.split("\n", 1)[1].encode()) for t, m in rows}
    ob = xml["obstacles"]
    assert ob.findtext("title") == "Campus north: Obstacles" and "drop-offs" in ob.findtext("abstract")
    assert ob.findtext("licenses/license") == "CC-BY-4.0"
    start = datetime.datetime.fromtimestamp(survey.time_span_ns()[0] * 1e-9, datetime.timezone.utc)
    assert ob.find("dates/date[@type='Created']").get("value").startswith(f"{start:%Y-%m-%dT%H:%M}")
    assert any("Georeferenced by" in h.text for h in ob.findall("history"))
    with fiona.open(tmp_path / "m.gpkg", layer="obstacles") as src:   # GDAL still reads it as before
        assert len(src) == len(short_result.layers.obstacles)


def test_kml_is_deterministic(short_sim, short_result, tmp_path):
    survey, _ = short_sim
    a, b = tmp_path / "a.kmz", tmp_path / "b.kmz"
    pipeline.export(short_result, survey, [a])
    pipeline.export(short_result, survey, [b])
    assert a.read_bytes() == b.read_bytes()


def test_gpkg_passes_gdal_validation_and_reads_back_with_fiona(exported, short_result):
    path = exported / "m.gpkg"
    validate_gpkg(path)
    layers = fiona.listlayers(path)
    for name in ("obstacles", "navigable", "trajectory", "coverage", "gps_fixes", "trajectory_poses"):
        assert name in layers
    with fiona.open(path, layer="obstacles") as src:
        assert src.crs.to_epsg() == 4326
        assert set(src.schema["properties"]) == {"kind", "height_m", "area_m2", "point_count"}
        feats = list(src)
    assert len(feats) == len(short_result.layers.obstacles)
    assert all(shape(f.geometry).is_valid for f in feats)
    assert {f.properties["kind"] for f in feats} <= {"positive", "negative"}
    with fiona.open(path, layer="trajectory") as src:
        line = shape(next(iter(src)).geometry)
        assert src.crs.to_epsg() == 4326
    lon, lat = np.asarray(line.coords).T
    assert 40.62 < lat.min() < lat.max() < 40.65 and -8.67 < lon.min() < lon.max() < -8.65  # Aveiro


def test_gpkg_metadata_carries_provenance(exported, short_result):
    import pyogrio

    meta = pyogrio.read_info(str(exported / "m.gpkg"), layer="obstacles")["dataset_metadata"]
    assert meta["survey_hash"] == short_result.survey_hash
    assert meta["terrain_method"] == short_result.layers.method == "grid"
    assert float(meta["georef_gamma_deg"]) == pytest.approx(short_result.georef.gamma_deg, abs=1e-6)


def test_kml_and_gpkg_carry_the_same_obstacles(exported):
    from lxml import etree

    doc = etree.fromstring((exported / "m.kml").read_bytes())
    ns = "{http://www.opengis.net/kml/2.2}"
    folder = [f for f in doc.iter(f"{ns}Folder") if f.find(f"{ns}name").text == "Obstacles"][0]
    kml_area = sum(shapely.Polygon([tuple(map(float, c.split(","))) for c in r.text.split()]).area
                   for r in folder.iter(f"{ns}coordinates"))
    with fiona.open(exported / "m.gpkg", layer="obstacles") as src:
        gpkg_area = sum(shape(f.geometry).area for f in src)
    assert kml_area == pytest.approx(gpkg_area, rel=1e-9)


def test_png_preview_is_a_picture(exported):
    data = (exported / "m.png").read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_failed_export_leaves_the_previous_file(short_sim, short_result, tmp_path, monkeypatch):
    survey, _ = short_sim
    target = tmp_path / "keep.gpkg"
    pipeline.export(short_result, survey, [target])
    before = target.read_bytes()
    import navgis.export.gpkg as gpkg

    def fail(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(gpkg.pyogrio.raw, "write", fail)
    with pytest.raises(OSError):
        pipeline.export(short_result, survey, [target])
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.gpkg"]


def test_refuses_to_overwrite_and_unknown_suffix(short_sim, short_result, tmp_path):
    from navgis.errors import InputError

    survey, _ = short_sim
    target = tmp_path / "x.kml"
    target.write_text("old")
    with pytest.raises(OutputError, match="--overwrite"):
        pipeline.export(short_result, survey, [target], overwrite=False)
    assert target.read_text() == "old"
    with pytest.raises(InputError, match=".shp"):
        pipeline.export(short_result, survey, [tmp_path / "x.shp"])
    with pytest.raises(OutputError, match="does not exist"):
        pipeline.export(short_result, survey, [tmp_path / "no" / "x.kml"])


def test_gpkg_carries_default_qgis_styles(exported):
    import sqlite3

    from lxml import etree

    con = sqlite3.connect(exported / "m.gpkg")
    rows = {r[0]: r[1:] for r in con.execute(
        "SELECT f_table_name, f_geometry_column, useAsDefault, styleQML FROM layer_styles")}
    assert set(rows) == {"coverage", "unknown", "navigable", "obstacles", "trajectory", "trajectory_poses", "gps_fixes",
                         "control_points", "edits"}
    geom_cols = dict(con.execute("SELECT table_name, column_name FROM gpkg_geometry_columns"))
    for layer, (geom, default, qml) in rows.items():
        assert default == 1 and geom == geom_cols[layer]
        doc = etree.fromstring(qml.split("'SYSTEM'>", 1)[1])
        assert doc.tag == "qgis" and doc.find("renderer-v2") is not None
    obstacles = etree.fromstring(rows["obstacles"][2].split("'SYSTEM'>", 1)[1]).find("renderer-v2")
    assert obstacles.get("type") == "categorizedSymbol" and obstacles.get("attr") == "kind"
    assert {c.get("value") for c in obstacles.iter("category")} == {"positive", "negative"}
    assert con.execute("SELECT data_type FROM gpkg_contents WHERE table_name = 'layer_styles'").fetchone() == ("attributes",)


def test_geojson_reads_back_with_the_same_features(short_sim, short_result, tmp_path):
    import json

    survey, _ = short_sim
    out = tmp_path / "m.geojson"
    pipeline.export(short_result, survey, [out, tmp_path / "m.gpkg"])
    doc = json.loads(out.read_text())
    assert doc["type"] == "FeatureCollection"
    obstacles = [f for f in doc["features"] if f["properties"]["layer"] == "obstacles"]
    with fiona.open(tmp_path / "m.gpkg", layer="obstacles") as src:
        gpkg = sorted(round(shape(f.geometry).area, 12) for f in src)
    assert sorted(round(shape(f["geometry"]).area, 12) for f in obstacles) == gpkg
    for f in obstacles:
        for poly in shapely.get_parts(shape(f["geometry"])):
            assert poly.exterior.is_ccw  # RFC 7946 right-hand rule
    with fiona.open(out) as src:  # GDAL reads it as GeoJSON in WGS84
        assert src.crs.to_epsg() == 4326 and len(src) == len(doc["features"])


def test_kml_beyond_google_limits_is_split_into_valid_parts(tmp_path):
    from shapely.geometry import Polygon

    from navgis.export.features import Feature, LayerSet
    from navgis.export.kml import MAX_FEATURES, write_kml
    from navgis.model import Georeference

    feats = tuple(Feature(shapely.orient_polygons(Polygon([(-8.65 + k * 1e-5, 40.63), (-8.65 + k * 1e-5 + 5e-6, 40.63),
                                                           (-8.65 + k * 1e-5, 40.63001)])),
                          {"kind": "positive", "height_m": 0.3, "area_m2": 1.0, "point_count": k}, f"o{k}")
                  for k in range(2500))
    ls = LayerSet({"obstacles": feats}, Georeference(40.63, -8.65), {})
    for suffix in (".kml", ".kmz"):
        written = write_kml(ls, tmp_path / f"big{suffix}", "big")
        parts, master = written[:-1], written[-1]
        assert [p.name for p in parts] == [f"big-part{k}{suffix}" for k in (1, 2, 3)]
        # the name asked for opens the whole map: a master of NetworkLinks to the parts beside it
        assert master == tmp_path / f"big{suffix}"
        data = master.read_bytes() if suffix == ".kml" else zipfile.ZipFile(master).read("doc.kml")
        assert validate_kml(data) == []
        hrefs = re.findall(rb"<href>([^<]+)</href>", data)
        assert [h.decode() for h in hrefs] == [p.name for p in parts] and all(p.exists() for p in parts)
        total = 0
        for p in parts:
            data = p.read_bytes() if suffix == ".kml" else zipfile.ZipFile(p).read("doc.kml")
            assert validate_kml(data) == []
            n = data.count(b"<Placemark>")
            assert n <= MAX_FEATURES
            total += n
        assert total == 2500  # nothing dropped
    small = write_kml(LayerSet({"obstacles": feats[:10]}, Georeference(40.63, -8.65), {}), tmp_path / "s.kml", "s")
    assert small == [tmp_path / "s.kml"]


def test_gpkg_is_version_1_2_with_the_legacy_rtree_triggers_and_layer_descriptions(exported):
    """GDAL 3.6 / QGIS 3.22 warn on a 1.4 GeoPackage, and older validators miss its R-tree triggers."""
    import sqlite3

    con = sqlite3.connect(exported / "m.gpkg")
    try:
        assert con.execute("PRAGMA user_version").fetchone()[0] == 10200
        names = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'trigger'")}
        assert "rtree_obstacles_geom_update1" in names
        desc = dict(con.execute("SELECT table_name, description FROM gpkg_contents"))
    finally:
        con.close()
    assert desc["obstacles"].startswith("Obstacles") and all(desc[k] for k in ("navigable", "coverage", "trajectory"))
