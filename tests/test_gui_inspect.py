"""Identify, clear width and slope in the real window: what the panel and status line say is what the
layers and pyproj's geodesic say."""

import numpy as np
import pytest

pytest.importorskip("PySide6")

from gui_helpers import processed_window as _processed  # noqa: E402


@pytest.fixture(scope="module")
def ramp_file(tmp_path_factory):
    from navgis.formats.survey_mcap import write_survey
    from navgis.sim.simulate import SimOptions, simulate

    survey, truth = simulate(SimOptions(scene="ramp", seed=1, duration_s=40.0))
    return write_survey(survey, tmp_path_factory.mktemp("ramp") / "ramp.mcap"), truth


def _en(w, xy):
    from navgis.geometry.georef import local_to_projected

    return local_to_projected(np.atleast_2d(np.asarray(xy, dtype=float)), w.result.georef)


def test_a_click_identifies_the_obstacle_and_clear_width_is_geodesic(qtbot, short_survey_file):
    from pyproj import Geod
    from shapely.ops import nearest_points

    from navgis.geometry.georef import local_to_lonlat

    w = _processed(qtbot, short_survey_file)
    obstacles = w.result.layers.obstacles
    a, b = sorted(range(len(obstacles)), key=lambda i: -obstacles[i].area_m2)[:2]
    ca, cb = (obstacles[i].polygon.representative_point() for i in (a, b))
    e, n = _en(w, (ca.x, ca.y))[0]
    w.map_clicked(float(e), float(n))
    assert w.inspect.attributes["layer"] == "obstacles" and w.inspect.attributes["index"] == a
    assert w.inspect.attributes["height_m"] == obstacles[a].height_m
    assert "Obstacle (a pole, bench, wall or kerb)" in w.inspect.text.text()
    w.map_view.width_button.setChecked(True)
    for c in (ca, cb):
        e, n = _en(w, (c.x, c.y))[0]
        w.map_clicked(float(e), float(n))
    pa, pb = nearest_points(obstacles[a].polygon, obstacles[b].polygon)
    ll = local_to_lonlat(np.array([[pa.x, pa.y], [pb.x, pb.y]]), w.result.georef)
    want = Geod(ellps="WGS84").inv(ll[0, 0], ll[0, 1], ll[1, 0], ll[1, 1])[2]
    got = float(w.status.text().split("clear width ")[1].split(" m")[0])
    assert got == pytest.approx(want, abs=1e-3) and "width" in w.map_view.items
    w.map_view.slope_button.setChecked(True)        # one tool at a time
    assert not w.map_view.width_button.isChecked() and "width" not in w.map_view.items


def test_the_slope_tool_reads_the_ramp(qtbot, ramp_file):
    path, truth = ramp_file
    w = _processed(qtbot, path)
    assert w._absolute_z is not None and len(w._absolute_z) == len(w.result.cloud)
    xy = w.result.trajectory.xyz_m[:, :2]
    d = np.r_[0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    w.map_view.slope_button.setChecked(True)
    for p in xy[[np.argmin(abs(d - s)) for s in (2.0, 12.0, 28.0)]]:
        e, n = _en(w, p)[0]
        w.map_clicked(float(e), float(n))
    text = w.status.text()
    rise = float(text.split("rises ")[1].split(" m")[0])
    tz = truth.trajectory.xyz_m[:, 2]
    assert abs(rise - (tz.max() - tz.min())) < 0.25           # the 0.96 m climb
    assert w.inspect.profile.isVisibleTo(w.inspect) and "mean grade" in w.inspect.text.text()
    assert w.config.georef.control_points == [] and not w.config.edits.polygons   # inspecting changes nothing


def test_legend_north_and_a_scale_bar_that_follows_the_zoom(qtbot, short_survey_file):
    w = _processed(qtbot, short_survey_file)
    mv = w.map_view
    assert all(word in mv.legend.text() for word in ("navigable", "obstacle", "drop-off", "never observed"))
    assert mv.north.text().startswith("▲ N")
    for span, size in ((100.0, 20.0), (7.0, 1.0), (0.9, 0.1), (3000.0, 500.0)):
        mv.plot.getViewBox().setRange(xRange=(0.0, span), padding=0)
        mv._rescale_bar()
        assert mv.scale_bar.size == pytest.approx(size) and mv.scale_bar.text.toPlainText().endswith("m")


def test_zoom_to_a_layer_fits_the_view_to_it(qtbot, short_survey_file):
    from navgis.geometry.georef import local_to_projected

    w = _processed(qtbot, short_survey_file)
    mv = w.map_view
    en = local_to_projected(w.result.trajectory.xyz_m[:, :2], w.result.georef)
    mv.plot.getViewBox().setRange(xRange=(en[0, 0] + 500, en[0, 0] + 510), yRange=(0, 10), padding=0)
    assert mv.zoom_to("trajectory")
    (x0, x1), (y0, y1) = mv.plot.getViewBox().viewRange()
    assert x0 <= en[:, 0].min() and x1 >= en[:, 0].max() and y0 <= en[:, 1].min() and y1 >= en[:, 1].max()
    span = max(np.ptp(en[:, 0]), np.ptp(en[:, 1]))
    assert max(x1 - x0, y1 - y0) < 2.0 * span          # fitted, not just anywhere around it
    assert not mv.zoom_to("basemap")                    # none is drawn


def test_a_hand_edit_is_moved_by_two_clicks_with_undo(qtbot, short_survey_file):
    from pyproj import Transformer

    w = _processed(qtbot, short_survey_file)
    x0, y0, x1, y1 = w.result.layers.navigable.bounds
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    corners = _en(w, [[cx - 1, cy - 1], [cx + 1, cy - 1], [cx + 1, cy + 1]])
    w.edits.draw_button.setChecked(True)
    for e, n in corners:
        w.map_clicked(float(e), float(n))
    assert w.edits.finish()
    before = np.array(w.config.edits.polygons[0].lonlat)
    w.edits.table.selectRow(0)
    w.edits.move_button.setChecked(True)
    w.map_clicked(float(corners[0, 0]), float(corners[0, 1]))
    w.map_clicked(float(corners[0, 0] + 3.0), float(corners[0, 1] - 2.0))
    after = np.array(w.config.edits.polygons[0].lonlat)
    to_map = Transformer.from_crs("EPSG:4326", w.result.georef.projected_crs, always_xy=True)
    moved = np.column_stack(to_map.transform(*after.T)) - np.column_stack(to_map.transform(*before.T))
    assert np.allclose(moved, [3.0, -2.0], atol=1e-3) and not w.edits.move_button.isChecked()
    w.edits.undo_button.click()
    assert np.allclose(np.array(w.config.edits.polygons[0].lonlat), before, atol=1e-12)
