"""The app's settings dialog: the tile cache's size, the default export CRS and the units of measures,
kept in the test session's own settings file."""

import numpy as np
import pytest

pytest.importorskip("PySide6")

from gui_helpers import processed_window  # noqa: E402
from navgis.gui.app import MainWindow  # noqa: E402
from navgis.gui.settings_dialog import AppSettings, SettingsDialog  # noqa: E402


def test_settings_persist_and_a_new_window_exports_in_the_default_crs(qtbot, tmp_path):
    w = MainWindow()
    qtbot.addWidget(w)
    assert w.app_settings == AppSettings()            # the tests' own settings: nothing from the user's
    w.apply_settings(AppSettings(cache_mb=50, default_crs="EPSG:3763", units="imperial"))
    other = MainWindow()
    qtbot.addWidget(other)
    assert other.app_settings == AppSettings(50, "EPSG:3763", "imperial")
    assert other.config.export.crs == "EPSG:3763"
    assert w.config.export.crs == "EPSG:3763"          # the open survey still had the old default


def test_a_smaller_cache_is_trimmed_and_an_unknown_crs_refused(qtbot):
    from navgis.geometry.tile_cache import TileCache

    cache = TileCache()
    for k in range(30):
        cache.put(f"http://tiles/{k}", bytes(1_000_000))
    w = MainWindow()
    qtbot.addWidget(w)
    w.apply_settings(AppSettings(cache_mb=10))
    assert TileCache().size() <= 10 * 2**20
    d = SettingsDialog(AppSettings(), 0, lambda: 0)
    qtbot.addWidget(d)
    d.crs.setText("EPSG:999999")
    d.accept()
    assert d.value is None and "not a CRS" in d.problem.text()
    d.crs.setText("utm")
    d.accept()
    assert d.value == AppSettings(500, "utm", "metric")


def test_measures_in_imperial_units_are_the_geodesic_answer_in_feet(qtbot, short_survey_file):
    from pyproj import Geod, Transformer

    w = processed_window(qtbot, short_survey_file)
    w.apply_settings(AppSettings(units="imperial"))
    lonlat = np.array([[-8.65900, 40.63300], [-8.65880, 40.63310]])
    en = np.column_stack(Transformer.from_crs(4326, w.result.georef.projected_crs, always_xy=True).transform(*lonlat.T))
    w.map_view.measure_button.setChecked(True)
    for e, n in en:
        w.map_clicked(float(e), float(n))
    feet = float(w.status.text().split("distance ")[1].split(" ft")[0])
    metres = Geod(ellps="WGS84").inv(*lonlat[0], *lonlat[1])[2]
    assert feet * 0.3048 == pytest.approx(metres, abs=1e-3)
