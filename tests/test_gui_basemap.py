"""The app's basemaps (GeoTIFF, world-file image, MBTiles, XYZ folder), recent files and export formats."""

import sqlite3
from io import BytesIO

import numpy as np
import pytest

pytest.importorskip("PySide6")

from navgis.geometry.basemap import _tile_xy, corners_in, load_basemap  # noqa: E402
from gui_helpers import processed_window  # noqa: E402
from navgis.gui.app import EXPORT_FILTER, MainWindow  # noqa: E402


@pytest.fixture()
def processed(qtbot, short_survey_file):
    return processed_window(qtbot, short_survey_file)


def _geotiff(path, west_east_south_north, crs="EPSG:32629", size=(200, 300)):
    import rasterio
    from rasterio.transform import from_bounds

    w, e, s, n = west_east_south_north
    rows, cols = size
    img = np.zeros((3, rows, cols), np.uint8)
    img[0] = np.linspace(0, 255, cols, dtype=np.uint8)[None, :]  # red grows to the east
    with rasterio.open(path, "w", driver="GTiff", width=cols, height=rows, count=3, dtype="uint8", crs=crs,
                       transform=from_bounds(w, s, e, n, cols, rows)) as dst:
        dst.write(img)


def _survey_box_utm(window, margin=30.0):
    from pyproj import Transformer

    from navgis.geometry.georef import local_to_lonlat

    x0, y0, x1, y1 = window.result.layers.coverage.bounds
    ll = local_to_lonlat(np.array([[x0, y0], [x1, y1], [x0, y1], [x1, y0]]), window.result.georef)
    e, n = Transformer.from_crs("EPSG:4326", "EPSG:32629", always_xy=True).transform(ll[:, 0], ll[:, 1])
    return e.min() - margin, e.max() + margin, n.min() - margin, n.max() + margin


def test_geotiff_is_drawn_under_the_survey_where_it_belongs(processed, tmp_path):
    box = _survey_box_utm(processed)
    _geotiff(tmp_path / "ortho.tif", box)
    assert processed.open_basemap(tmp_path / "ortho.tif")
    item = processed.map_view.items["basemap"]
    drawn = [i for n, i in processed.map_view.items.items() if n != "basemap"]
    z = [m.zValue() for i in drawn for m in getattr(i, "members", [i])]
    assert item.zValue() < min(z)  # under every survey layer
    # the image's corners, through the item's transform, are the GeoTIFF's corners in the view's CRS
    from pyproj import Transformer

    to_view = Transformer.from_crs("EPSG:32629", processed.result.georef.projected_crs, always_xy=True)
    t = item.transform()
    rows, cols = item.image.shape[:2]
    for (c, r), (e, n) in (((0, 0), (box[0], box[3])), ((cols, rows), (box[1], box[2]))):
        p = t.map(float(c), float(r))
        ve, vn = to_view.transform(e, n)
        assert abs(p[0] - ve) < 0.05 and abs(p[1] - vn) < 0.05
    processed.map_view.toggles["basemap"].setChecked(False)
    assert not item.isVisible()


def test_image_with_world_file_and_one_without(processed, tmp_path):
    from PIL import Image
    from pyproj import CRS

    box = _survey_box_utm(processed)
    rows, cols = 100, 150
    Image.fromarray(np.full((rows, cols, 3), 120, np.uint8)).save(tmp_path / "plan.png")
    res_x, res_y = (box[1] - box[0]) / cols, (box[3] - box[2]) / rows
    (tmp_path / "plan.pgw").write_text(f"{res_x}\n0\n0\n{-res_y}\n{box[0] + res_x / 2}\n{box[3] - res_y / 2}\n")
    (tmp_path / "plan.prj").write_text(CRS.from_epsg(32629).to_wkt())
    assert processed.open_basemap(tmp_path / "plan.png")
    before = processed.map_view.items["basemap"]
    Image.fromarray(np.zeros((10, 10, 3), np.uint8)).save(tmp_path / "bare.png")
    assert not processed.open_basemap(tmp_path / "bare.png")
    assert "not georeferenced" in processed.status.text() and "world file" in processed.status.text()
    assert processed.map_view.items["basemap"] is before  # the open basemap is untouched
    assert not processed.open_basemap(tmp_path / "missing.tif") and "no such basemap" in processed.status.text()


def _tile_png(value: int) -> bytes:
    from PIL import Image

    buf = BytesIO()
    Image.fromarray(np.full((256, 256, 3), value, np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def test_mbtiles_and_xyz_folder_mosaic_the_tiles_over_the_survey(processed, tmp_path):
    from navgis.geometry.georef import local_to_lonlat

    lon, lat = local_to_lonlat(np.array([[0.0, 0.0]]), processed.result.georef)[0]
    z = 17
    tx, ty = (int(v) for v in _tile_xy(lon, lat, z))
    db = sqlite3.connect(tmp_path / "campus.mbtiles")
    db.execute("CREATE TABLE tiles (zoom_level integer, tile_column integer, tile_row integer, tile_data blob)")
    folder = tmp_path / "xyz"
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            data = _tile_png(100 + 10 * dx + dy)
            db.execute("INSERT INTO tiles VALUES (?, ?, ?, ?)", (z, tx + dx, 2 ** z - 1 - (ty + dy), data))
            (folder / str(z) / str(tx + dx)).mkdir(parents=True, exist_ok=True)
            (folder / str(z) / str(tx + dx) / f"{ty + dy}.png").write_bytes(data)
    db.commit()
    db.close()
    for source in (tmp_path / "campus.mbtiles", folder):
        assert processed.open_basemap(source), processed.status.text()
        bm = processed.map_view.basemap
        assert bm.crs == "EPSG:3857" and "zoom 17" in bm.source
        # the tile holding the survey's origin is where the origin is
        corners = corners_in(bm, "EPSG:4326")
        assert corners[0, 0] <= lon <= corners[1, 0] and corners[2, 1] <= lat <= corners[0, 1]
        fx, fy = _tile_xy(lon, lat, z)
        left_tile = int(_tile_xy(corners[0, 0] + 1e-9, lat, z)[0])
        top_tile = int(_tile_xy(lon, corners[0, 1] - 1e-9, z)[1])
        row, col = int((fy - top_tile) * 256), int((fx - left_tile) * 256)
        assert bm.rgba[row, col, 0] == 100  # the origin's pixel is in the (tx, ty) tile, by its grey level
    empty = tmp_path / "empty"
    (empty / "3").mkdir(parents=True)
    assert not processed.open_basemap(empty) and "no tile covers the survey" in processed.status.text()


def test_tiles_before_processing_ask_for_the_survey(qtbot, tmp_path):
    w = MainWindow()
    qtbot.addWidget(w)
    (tmp_path / "t" / "3").mkdir(parents=True)
    assert not w.open_basemap(tmp_path / "t") and "process or open a survey first" in w.status.text()


def test_recent_files_are_kept_newest_first_and_reopen(qtbot, short_survey_file, tmp_path):
    w = MainWindow()
    qtbot.addWidget(w)
    assert w.open_survey(short_survey_file)
    project = tmp_path / "p.toml"
    assert w.save_project(project)
    assert w.open_project(project)
    qtbot.waitUntil(lambda: not w.busy, timeout=60_000)
    assert w.recent()[:2] == [str(project.resolve()), str(short_survey_file.resolve())]
    again = MainWindow()  # a new window (next start of the app) sees the same list
    qtbot.addWidget(again)
    assert [a.text() for a in again.recent_menu.actions()][:2] == w.recent()[:2]
    again.recent_menu.actions()[1].trigger()
    assert again.survey_path == short_survey_file.resolve()


def test_export_dialog_offers_every_format_the_cli_writes():
    from navgis import pipeline

    for suffix in pipeline.EXPORT_SUFFIXES:
        assert f"*{suffix}" in EXPORT_FILTER
