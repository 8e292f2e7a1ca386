"""The app's web basemaps against a local map server: drawn off the UI thread at the right place,
with their attribution and opacity, saved in the project, reopened from the cache with the server
gone, a failing service named while the map stays as it was, and the attribution in the exports."""

import time

import numpy as np
import pytest

pytest.importorskip("PySide6")

from map_server import HALF, MapServer  # noqa: E402
from navgis.config import BasemapConfig  # noqa: E402
from gui_helpers import processed_window as _window  # noqa: E402


@pytest.fixture()
def server():
    s = MapServer()
    yield s
    s.stop()


def _wait_basemap(qtbot, w):
    qtbot.waitUntil(lambda: w._basemap_job is None and "basemap" in w.map_view.items, timeout=30_000)


def _xyz(server, **kw):
    return BasemapConfig(kind="xyz", source=server.base + "/xyz/{z}/{x}/{y}.png", name="Test tiles",
                         attribution="© test tiles", **kw)


def _check_under_the_survey(w):
    """Where the trajectory runs, the item shows the tile and pixel the XYZ grid puts there."""
    from pyproj import Transformer

    from navgis.geometry.georef import local_to_lonlat

    item = w.map_view.items["basemap"]
    z = int(w.map_view.basemap.source.rsplit("zoom ", 1)[1].rstrip(")"))
    g = w.result.georef
    to_view = Transformer.from_crs("EPSG:4326", g.projected_crs, always_xy=True)
    to_merc = Transformer.from_crs("EPSG:4326", "EPSG:3857", always_xy=True)
    inv, ok = item.transform().inverted()
    assert ok
    xy = w.result.trajectory.xyz_m[::25, :2]
    ll = local_to_lonlat(xy, g)
    for lon, lat in ll:
        ve, vn = to_view.transform(lon, lat)
        c, r = inv.map(float(ve), float(vn))
        px = item.image[int(r), int(c)]
        x, y = to_merc.transform(lon, lat)
        fx, fy = (x + HALF) / (2 * HALF) * 2 ** z, (HALF - y) / (2 * HALF) * 2 ** z
        tx, ty = int(fx), int(fy)
        assert px[2] == (tx + 7 * ty + 31 * z) % 256
        assert abs(int(px[0]) - (fx - tx) * 256) <= 1.5 and abs(int(px[1]) - (fy - ty) * 256) <= 1.5


def test_a_web_basemap_is_drawn_off_the_ui_thread_where_it_belongs(qtbot, server, short_survey_file):
    w = _window(qtbot, short_survey_file)
    server.delay_s = 0.5   # each tile: a slow service
    ticks = []
    from PySide6.QtCore import QTimer

    timer = QTimer()
    timer.setInterval(10)
    timer.timeout.connect(lambda: ticks.append(time.perf_counter()))
    timer.start()
    assert w.set_basemap(_xyz(server))
    _wait_basemap(qtbot, w)
    timer.stop()
    assert len(server.requests) >= 2
    assert max(np.diff(ticks)) < 0.4  # the UI thread never waited on a tile
    _check_under_the_survey(w)
    assert w.map_view.attribution.isVisibleTo(w.map_view) and w.map_view.attribution.text() == "© test tiles"
    assert w.config.basemap == _xyz(server)


def test_opacity_and_the_service_are_saved_and_reopen_offline(qtbot, server, short_survey_file, tmp_path):
    w = _window(qtbot, short_survey_file)
    w.set_basemap(_xyz(server))
    _wait_basemap(qtbot, w)
    w.map_view.opacity.setValue(40)
    assert w.map_view.items["basemap"].opacity() == pytest.approx(0.4)
    assert w.config.basemap.opacity == pytest.approx(0.4)
    first = w.map_view.items["basemap"].image.copy()
    project = w.save_project(tmp_path / "campus.toml")
    assert 'kind = "xyz"' in project.read_text() and "opacity = 0.4" in project.read_text()
    server.stop()   # reopened with the service gone: the shared cache has the tiles
    again = _window(qtbot, project=project)
    _wait_basemap(qtbot, again)
    np.testing.assert_array_equal(again.map_view.items["basemap"].image, first)
    assert again.map_view.items["basemap"].opacity() == pytest.approx(0.4)
    assert again.map_view.opacity.value() == 40
    assert again.config.basemap == w.config.basemap


def test_a_failing_service_is_said_and_the_map_stays(qtbot, server, short_survey_file):
    w = _window(qtbot, short_survey_file)
    w.set_basemap(_xyz(server))
    _wait_basemap(qtbot, w)
    drawn = w.map_view.items["basemap"]
    server.mode = "error"
    broken = BasemapConfig(kind="wms", source=server.base + "/wms", layer="ortho", name="Broken WMS")
    assert w.set_basemap(broken)
    qtbot.waitUntil(lambda: w._basemap_job is None, timeout=30_000)
    assert w.status.text().startswith("error: basemap Broken WMS: ") and "HTTP 500" in w.status.text()
    assert w.map_view.items["basemap"] is drawn and w.config.basemap == _xyz(server)
    assert w.process_button.isEnabled() and w.export_button.isEnabled()


def test_the_attribution_goes_into_the_exports(qtbot, server, short_survey_file, tmp_path):
    from click.testing import CliRunner

    from navgis.cli.main import cli

    w = _window(qtbot, short_survey_file)
    w.set_basemap(_xyz(server))
    _wait_basemap(qtbot, w)
    kml, gpkg = w.export([tmp_path / "m.kml", tmp_path / "m.gpkg"])
    assert "Aligned against the basemap Test tiles (© test tiles)." in kml.read_text()
    import sqlite3

    with sqlite3.connect(gpkg) as db:
        md = [r[0] for r in db.execute("SELECT metadata FROM gpkg_metadata WHERE md_standard_uri = 'http://mrcc.com/qgis.dtd'")]
    assert md and all("Aligned against the basemap Test tiles (© test tiles)." in m for m in md)
    project = w.save_project(tmp_path / "p.toml")   # the CLI's export of the project is the app's
    r = CliRunner().invoke(cli, ["export", "--project", str(project), "-o", str(tmp_path / "cli.kml"), "-q"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "cli.kml").read_bytes() == kml.read_bytes()


def test_the_add_service_dialog_checks_what_it_is_given(qtbot):
    from navgis.gui.basemap_dialog import ServiceDialog

    d = ServiceDialog()
    qtbot.addWidget(d)
    d.kind.setCurrentText("XYZ tiles")
    d.url.setText("https://tiles.example.org/tiles.png")
    d.accept()
    assert d.value is None and "{z}, {x} and {y}" in d.problem.text()
    d.kind.setCurrentText("WMTS")
    d.url.setText("https://example.org/wmts/WMTSCapabilities.xml")
    d.attribution.setText("© Example")
    d.accept()
    assert d.value == BasemapConfig(kind="wmts", source="https://example.org/wmts/WMTSCapabilities.xml",
                                    attribution="© Example")
    again = ServiceDialog(current=d.value)       # reopened on the service in use: its fields filled in
    qtbot.addWidget(again)
    assert again.kind.currentText() == "WMTS" and again.url.text() == d.value.source
