"""The desktop window, driven offscreen with pytest-qt: open, process, cancel, export like the CLI."""

import fiona
import numpy as np
import pytest
from click.testing import CliRunner

pytest.importorskip("PySide6")

from navgis.cli.main import cli  # noqa: E402
from gui_helpers import mouse_drag  # noqa: E402
from navgis.gui.app import MainWindow  # noqa: E402


@pytest.fixture()
def window(qtbot):
    # Not shown: the logic and exports are what these tests drive; the screenshot test in
    # test_examples.py renders a shown window.
    w = MainWindow()
    qtbot.addWidget(w)
    return w


@pytest.fixture()
def shown_processed(qtbot, short_survey_file):
    """A shown window (mouse events need it on screen) that has processed the short survey."""
    w = MainWindow()
    qtbot.addWidget(w)
    w.show()
    qtbot.waitExposed(w)
    assert w.open_survey(short_survey_file)
    w.process()
    qtbot.waitUntil(lambda: w.result is not None and not w.busy, timeout=60_000)
    return w


def _features(path, layer):
    with fiona.open(path, layer=layer) as src:
        return [(f.geometry.__geo_interface__ if f.geometry else None, dict(f.properties)) for f in src]


def test_open_process_and_export_equals_cli(window, qtbot, short_survey_file, tmp_path):
    assert window.open_survey(short_survey_file)
    with qtbot.waitSignal(window.progress.valueChanged, timeout=10_000):
        window.process()
    qtbot.waitUntil(lambda: window.result is not None and not window.busy, timeout=60_000)
    assert window.progress.value() == 100
    items = window.map_view.items
    assert {"coverage", "navigable", "obstacles", "trajectory", "gps"} <= set(items)
    assert items["navigable"].path().boundingRect().width() > 10  # metres of navigable ground drawn
    window.map_view.toggles["navigable"].setChecked(False)
    assert not items["navigable"].isVisible()
    assert "obstacles" in window.status.text()
    gui_out = tmp_path / "gui.gpkg"
    gui_kml = tmp_path / "gui.kml"
    window.export([gui_out, gui_kml])
    cli_out, cli_kml = tmp_path / "cli.gpkg", tmp_path / "cli.kml"
    r = CliRunner().invoke(cli, ["export", str(short_survey_file), "-o", str(cli_out), "-o", str(cli_kml), "-q"])
    assert r.exit_code == 0, r.output
    assert gui_kml.read_bytes() == cli_kml.read_bytes()
    for layer in fiona.listlayers(cli_out):
        assert _features(gui_out, layer) == _features(cli_out, layer), layer


def test_cancel_stops_processing(window, qtbot, short_survey_file):
    window.open_survey(short_survey_file)
    window.process()
    window.cancel()
    qtbot.waitUntil(lambda: not window.busy, timeout=60_000)
    assert window.result is None
    assert "cancelled" in window.status.text().lower()
    assert not window.status.text().startswith("error")     # what the user asked for is not an error
    assert window.process_button.isEnabled()


def test_the_window_fits_a_small_screen(window):
    avail = window.screen().availableGeometry()
    assert window.width() <= avail.width() and window.height() <= avail.height()


def test_bad_survey_shows_a_message_and_keeps_the_window(window, qtbot, tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a survey" * 20)
    assert window.open_survey(junk)
    window.process()
    qtbot.waitUntil(lambda: not window.busy, timeout=60_000)
    assert "not a format navgis reads" in window.status.text()
    assert not window.open_survey(tmp_path / "missing.mcap")
    assert "no such survey" in window.status.text()


def test_the_parameters_panel_is_generated_from_the_config_models(window):
    from PySide6.QtWidgets import QComboBox, QDoubleSpinBox, QSpinBox

    from navgis.config import NavgisConfig

    editors = window.parameters.editors
    # every scalar key of every section has an editor; the description is its tooltip, with the key for --set
    for section in NavgisConfig.model_fields:
        for key, field in type(getattr(window.config, section)).model_fields.items():
            if field.annotation in (bool, int, float, str) or key == "method":
                assert f"{section}.{key}" in editors, key
                tip = editors[f"{section}.{key}"].toolTip()
                assert tip.startswith(field.description or "") and f"--set {section}.{key}=" in tip
    from PySide6.QtWidgets import QFormLayout, QLabel

    form = editors["vehicle.max_step_m"].parentWidget().layout()
    label = form.labelForField(editors["vehicle.max_step_m"])
    assert isinstance(form, QFormLayout) and isinstance(label, QLabel)
    assert label.text() == "Max step (m)" and label.toolTip() == editors["vehicle.max_step_m"].toolTip()
    step = editors["vehicle.max_step_m"]
    assert isinstance(step, QDoubleSpinBox) and (step.minimum(), step.maximum()) == (0.0001, 2.0)  # Field(gt=0, le=2)
    assert isinstance(editors["terrain.method"], QComboBox) and editors["terrain.method"].count() == 2
    assert isinstance(editors["terrain.transient_scan_stride"], QSpinBox)
    assert editors["georef.gamma_deg"].text() == "unset"  # optional keys show their unset state
    editors["terrain.method"].setCurrentText("grid")
    step.setValue(0.2)
    editors["georef.gamma_deg"].setValue(12.5)
    assert window.config.terrain.method == "grid" and window.config.vehicle.max_step_m == 0.2
    assert window.config.georef.gamma_deg == 12.5


def test_a_project_saved_by_the_app_exports_in_the_cli_exactly_as_in_the_app(window, qtbot, short_survey_file, tmp_path):
    assert window.open_survey(short_survey_file)
    window.parameters.editors["polygons.hull"].setCurrentText("concave")
    window.parameters.editors["georef.gamma_deg"].setValue(-7.25)
    project = window.save_project(tmp_path / "plaza.navgis.toml")
    window.process()
    qtbot.waitUntil(lambda: window.result is not None and not window.busy, timeout=60_000)
    window.export([tmp_path / "gui.kml"])
    r = CliRunner().invoke(cli, ["export", "--project", str(project), "-o", str(tmp_path / "cli.kml"), "-q"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "gui.kml").read_bytes() == (tmp_path / "cli.kml").read_bytes()
    # a fresh window opens the project with the same settings
    other = MainWindow()
    qtbot.addWidget(other)
    assert other.open_project(project)
    assert other.config == window.config and other.survey_path == short_survey_file.resolve()
    assert other.parameters.editors["georef.gamma_deg"].value() == -7.25
    # it is processed as it opens (it was not: the old map stayed and Export was off)
    qtbot.waitUntil(lambda: other.result is not None and not other.busy, timeout=60_000)
    assert other.export_button.isEnabled() and other.result.config == window.config
    # a project whose survey moved: a message, and the open project is untouched
    moved = tmp_path / "moved.navgis.toml"
    moved.write_text(project.read_text().replace('survey = "', 'survey = "gone/'))
    assert not other.open_project(moved)
    assert "is not there any more" in other.status.text() and other.project_path == project


@pytest.fixture(scope="module")
def survey_100s(tmp_path_factory):
    from navgis.formats.survey_mcap import write_survey
    from navgis.sim.simulate import SimOptions, simulate

    survey, _ = simulate(SimOptions(scene="plaza", seed=0, duration_s=100.0))
    return write_survey(survey, tmp_path_factory.mktemp("survey100") / "plaza100.mcap")


def test_the_ui_thread_never_pauses_100_ms_while_processing_and_drawing_a_100_s_survey(window, qtbot, survey_100s):
    """It paused 3.4 s when the result was drawn: the result read off the pipe on the UI thread (0.24 s),
    the cloud as 460k pyqtgraph scatter points with a brush each (2.7 s). Now a thread reads it, the
    worker makes the cloud's picture, and the 3D view is drawn when its tab is shown."""
    import time

    from PySide6.QtCore import QTimer

    window.resize(1400, 800)
    window.show()
    qtbot.waitExposed(window)
    window.open_survey(survey_100s)
    gaps, busy, last = [], [], [time.perf_counter(), time.thread_time()]

    def tick():
        now, cpu = time.perf_counter(), time.thread_time()
        gaps.append(now - last[0])
        busy.append(cpu - last[1])
        last[:] = [now, cpu]

    timer = QTimer()
    timer.setInterval(10)
    timer.timeout.connect(tick)
    timer.start()
    window.process()
    last[:] = [time.perf_counter(), time.thread_time()]
    qtbot.waitUntil(lambda: window.result is not None and not window.busy, timeout=120_000)
    qtbot.wait(300)  # the paint of the new map, and what follows it
    timer.stop()
    assert len(window.result.cloud) > 300_000 and "cloud" in window.map_view.items
    # The UI thread's own work between two ticks stays under 100 ms (its CPU time: 40-70 ms at most
    # here). Wall-clock pauses are the same on an idle machine (65 ms measured); with another process
    # taking a core they grow by what the scheduler takes, so they are held to 200 ms.
    assert len(gaps) > 100 and max(busy) < 0.1 and max(gaps) < 0.2, \
        f"longest pauses {sorted(gaps)[-3:]}, UI thread busy {sorted(busy)[-3:]}"
    # the 3D view, drawn when first shown, and an orbit step: each within the same bound, in the UI
    # thread's own CPU time (a wall-clock bound here would measure the machine's other load)
    t = time.thread_time()
    window.views.setCurrentWidget(window.view3d)
    shown = time.thread_time() - t
    window.view3d.set_view(30.0, 40.0)
    orbit = time.thread_time() - t - shown
    assert window.view3d.image is not None and shown < 0.1 and orbit < 0.1, (shown, orbit)


def test_the_alignment_tool_moves_the_map_with_undo_and_the_cli_exports_the_same(window, qtbot, short_survey_file, tmp_path):
    from navgis.geometry.georef import local_to_projected

    assert window.open_survey(short_survey_file)
    window.process()
    qtbot.waitUntil(lambda: window.result is not None and not window.busy, timeout=60_000)
    start = window.result.georef
    nav = window.map_view.items["navigable"]
    a = window.alignment
    a.gamma.setValue(start.gamma_deg + 5.0)
    a.east.setValue(start.offset_e_m + 2.0)
    g = window.result.georef
    assert g.gamma_deg == pytest.approx(start.gamma_deg + 5.0, abs=1e-6)
    assert g.offset_e_m == pytest.approx(start.offset_e_m + 2.0, abs=1e-4)
    # the preview: the drawn layer sits exactly where the new georeference puts it
    x, y = 10.0, 3.0
    p = nav.transform().map(x, y)
    assert (p[0], p[1]) == pytest.approx(tuple(local_to_projected(np.array([[x, y]]), g)[0]), abs=1e-6)
    a.stack.undo()   # the east edit; what the gamma edit left (it turned the survey about the cross) stays
    turned_e = window.result.georef.offset_e_m
    assert turned_e != pytest.approx(start.offset_e_m + 2.0, abs=1e-3)
    assert a.east.value() == pytest.approx(turned_e, abs=1e-4)
    a.stack.undo()
    assert window.result.georef.offset_e_m == pytest.approx(start.offset_e_m, abs=1e-4)
    a.stack.redo()
    a.stack.redo()
    assert window.result.georef.offset_e_m == pytest.approx(start.offset_e_m + 2.0, abs=1e-4)
    window.auto_align()  # GPS fit, undoable
    assert window.result.georef.gamma_deg != pytest.approx(start.gamma_deg + 5.0, abs=0.5)
    a.stack.undo()
    assert window.result.georef.gamma_deg == pytest.approx(start.gamma_deg + 5.0, abs=1e-6)
    project = window.save_project(tmp_path / "aligned.navgis.toml")
    window.export([tmp_path / "gui.kml"])
    r = CliRunner().invoke(cli, ["export", "--project", str(project), "-o", str(tmp_path / "cli.kml"), "-q"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "gui.kml").read_bytes() == (tmp_path / "cli.kml").read_bytes()


def test_control_points_by_clicking_place_the_map_and_export_like_the_cli(window, qtbot, short_survey_file, short_sim, tmp_path):
    from pyproj import Transformer

    from navgis.geometry.georef import local_to_lonlat, local_to_projected

    _, truth = short_sim
    assert window.open_survey(short_survey_file)
    window.process()
    qtbot.waitUntil(lambda: window.result is not None and not window.busy, timeout=60_000)
    est = window.result.trajectory
    for count, k in enumerate(np.linspace(0, len(est) - 1, 3).astype(int), start=1):
        window.alignment.pick_button.setChecked(True)                        # one press, one pair
        g = window.result.georef
        here = local_to_projected(est.xyz_m[k:k + 1, :2], g)[0]             # click the survey's pose...
        window.map_clicked(*here)
        assert "pick" in window.map_view.items                               # a marker where it was picked
        assert "now click where it belongs" in window.status.text()
        true_xy, _ = truth.trajectory.interpolate(est.stamp_ns[k:k + 1])
        lon, lat = local_to_lonlat(true_xy[:, :2], truth.georef)[0]           # ...then where it really is
        e, n = Transformer.from_crs(4326, g.projected_crs, always_xy=True).transform(lon, lat)
        window.map_clicked(e, n)
        assert "pick" not in window.map_view.items and not window.alignment.pick_button.isChecked()
        assert f"control point {count} added" in window.status.text()
        assert len(window.map_view.items["cp_target"].data) == count         # every point drawn where it belongs
        window.map_clicked(*here)                                            # the mode is off: nothing happens
        assert len(window.config.georef.control_points) == count and "pick" not in window.map_view.items
    g = window.result.georef
    assert g.method.startswith("control points: rigid fit to 3 points")
    assert window.alignment.points.rowCount() == 3
    residuals = [float(window.alignment.points.item(r, 3).text()) for r in range(3)]
    assert max(residuals) < 0.3                                  # dead reckoning over 20 s, fitted rigidly
    from navgis.geometry.georef import lonlat_to_local

    start_true, _ = truth.trajectory.interpolate(est.stamp_ns[:1])
    start_placed = lonlat_to_local(local_to_lonlat(est.xyz_m[:1, :2], g), truth.georef)
    assert np.linalg.norm(start_placed[0] - start_true[0, :2]) < 0.3   # the map now sits where the survey was
    project = window.save_project(tmp_path / "cp.navgis.toml")
    window.export([tmp_path / "gui.kml"])
    r = CliRunner().invoke(cli, ["export", "--project", str(project), "-o", str(tmp_path / "cli.kml"), "-q"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "gui.kml").read_bytes() == (tmp_path / "cli.kml").read_bytes()


def test_dragging_the_handles_moves_and_turns_the_survey_with_undo(qtbot, shown_processed):
    from navgis.geometry.georef import local_to_projected

    w = shown_processed
    view = w.map_view
    start = w.result.georef
    move = view.handles["move"]
    c0 = np.array(move.pos())
    mouse_drag(qtbot, view, move, (c0[0] + 6.0, c0[1] - 4.0))
    g = w.result.georef
    moved = np.array([g.offset_e_m - start.offset_e_m, g.offset_n_m - start.offset_n_m])
    assert np.hypot(*(moved - [6.0, -4.0])) < 0.5  # within a few screen pixels of where the mouse let go
    assert g.gamma_deg == pytest.approx(start.gamma_deg, abs=1e-9) and g.method.startswith("manual")
    # the circle turns the survey about the cross
    rot = view.handles["rotate"]
    c = np.array(view.handles["move"].pos())
    r = np.array(rot.pos()) - c
    turn = np.deg2rad(20.0)
    target = c + [np.cos(turn) * r[0] - np.sin(turn) * r[1], np.sin(turn) * r[0] + np.cos(turn) * r[1]]
    mouse_drag(qtbot, view, rot, tuple(target))
    g2 = w.result.georef
    assert g2.gamma_deg - g.gamma_deg == pytest.approx(20.0, abs=1.5)
    centre_local = np.array([view._local_anchor()[0]])
    assert np.allclose(local_to_projected(centre_local, g2), local_to_projected(centre_local, g), atol=0.05)
    w.alignment.stack.undo()
    w.alignment.stack.undo()
    assert w.result.georef.offset_e_m == pytest.approx(start.offset_e_m, abs=1e-6)
    assert np.allclose(view.handles["move"].pos(), c0, atol=1e-6)  # the handles follow undo


def test_typed_gamma_turns_about_the_cross_and_a_small_drag_turns_a_little(qtbot, shown_processed):
    from navgis.geometry.georef import local_to_projected

    w = shown_processed
    view = w.map_view
    g0 = w.result.georef
    cross = np.array([view.pivot_local()])
    w.alignment.east.setValue(w.alignment.east.value() + 1.0)   # another box typed: gamma keeps every digit
    assert w.result.georef.gamma_deg == g0.gamma_deg and w.result.georef.offset_n_m == g0.offset_n_m
    g0 = w.result.georef
    w.alignment.gamma.setValue(g0.gamma_deg + 7.5)
    g1 = w.result.georef
    assert g1.gamma_deg == pytest.approx(g0.gamma_deg + 7.5, abs=1e-6)   # the box shows 6 decimals
    # the cross stays where it was on the map (the handle turns about it too); the origin moves
    assert np.allclose(local_to_projected(cross, g1), local_to_projected(cross, g0), atol=1e-6)
    assert not np.allclose((g1.offset_e_m, g1.offset_n_m), (g0.offset_e_m, g0.offset_n_m), atol=1e-3)
    assert np.allclose(view.handles["move"].pos(), local_to_projected(cross, g0)[0], atol=1e-6)
    # a drag of 3 pixels on the circle turns the survey (Qt's ~10 px drag threshold swallowed it)
    vb = view.plot.getPlotItem().getViewBox()
    rot, c = view.handles["rotate"], np.array(view.handles["move"].pos())
    r = np.array(rot.pos()) - c
    px = abs(vb.viewPixelSize()[0])
    normal = np.array([-r[1], r[0]]) / np.hypot(*r)
    mouse_drag(qtbot, view, rot, tuple(np.array(rot.pos()) + normal * 3 * px))
    turned = w.result.georef.gamma_deg - g1.gamma_deg
    expect = np.rad2deg(3 * px / np.hypot(*r))
    assert 0.3 * expect < turned < 2.0 * expect and expect < 1.0   # a fraction of a degree per pixel


def test_a_changed_parameter_reruns_only_from_the_stage_it_feeds(window, qtbot, short_survey_file):
    assert window.open_survey(short_survey_file)
    window.process()
    qtbot.waitUntil(lambda: window.result is not None and not window.busy, timeout=60_000)
    assert window.stages_seen[:2] == ["read", "localise"]
    first = window.result
    window._on_parameters(window.config.model_copy(update={
        "vehicle": window.config.vehicle.model_copy(update={"max_step_m": 0.3})}))
    window.process()
    assert "re-running from terrain" in window.status.text()
    qtbot.waitUntil(lambda: window.result is not first and not window.busy, timeout=60_000)
    assert "localise" not in window.stages_seen and "accumulate" in window.stages_seen
    assert np.array_equal(window.result.trajectory.xyz_m, first.trajectory.xyz_m)  # reused, not recomputed
    assert window.result.config.vehicle.max_step_m == 0.3
    assert len(window.result.layers.obstacles) != len(first.layers.obstacles) or \
        window.result.layers.navigable.area != first.layers.navigable.area
    window.process()  # nothing changed
    assert "nothing to re-run" in window.status.text()
    second = window.result
    window._on_parameters(window.config.model_copy(update={
        "georef": window.config.georef.model_copy(update={"offset_e_m": 3.0})}))
    window.process()
    qtbot.waitUntil(lambda: window.result is not second and not window.busy, timeout=60_000)
    assert window.stages_seen == ["read", "georeference"]
    assert window.result.georef.offset_e_m == pytest.approx(second.georef.offset_e_m + 3.0, abs=1e-6)


def test_rerun_equals_a_full_run_with_the_same_config(short_sim):
    from navgis import pipeline
    from navgis.config import load_config

    survey, _ = short_sim
    base = pipeline.run(survey, load_config(None, []))
    changed = load_config(None, ["vehicle.max_step_m=0.25", "polygons.simplify_m=0.2"])
    assert pipeline.first_affected_stage(base.config, changed) == "terrain"
    again = pipeline.rerun(survey, base, changed, "terrain")
    full = pipeline.run(survey, changed)
    assert again.layers.navigable.equals(full.layers.navigable)
    assert [o.polygon.wkt for o in again.layers.obstacles] == [o.polygon.wkt for o in full.layers.obstacles]
    assert pipeline.first_affected_stage(base.config, load_config(None, ["export.crs=utm"])) is None
    assert pipeline.first_affected_stage(base.config, load_config(None, ["localisation.rate_hz=20"])) == "localise"


def test_3d_view_shows_the_classified_cloud_and_orbits(shown_processed):
    from PySide6.QtCore import QPoint, Qt
    from PySide6.QtTest import QTest

    from navgis.gui.view3d import view_matrix
    from navgis.model import TerrainClass

    w = shown_processed
    v = w.view3d
    w.views.setCurrentWidget(v)
    im = v.image  # the cloud splatted into one picture, far points first
    assert im is not None and np.array_equal(v.points.image, im.rgba)
    colours = {tuple(c) for c in im.rgba.reshape(-1, 4)[im.rgba.reshape(-1, 4)[:, 3] > 0]}
    from navgis.gui.palette import CLASS_COLOURS

    shown = {int(c) for c in np.unique(w.result.labels.labels)}
    assert colours == {CLASS_COLOURS[c] for c in shown}  # every class present is drawn, nothing else
    assert w.result.labels.count(TerrainClass.OBSTACLE) > 0
    # every obstacle point's pixel is red, or covered by a nearer point
    sx = v.projected(v._xyz)
    ij = np.floor((sx - [im.x0, im.y0]) / im.cell).astype(int)
    red = np.all(im.rgba[ij[:, 1], ij[:, 0]] == CLASS_COLOURS[int(TerrainClass.OBSTACLE)], axis=1)
    obstacle = np.all(v._colours == CLASS_COLOURS[int(TerrainClass.OBSTACLE)], axis=1)
    assert red[obstacle].mean() > 0.5 and red[~obstacle].mean() < 0.2
    # from straight above, the screen shows x and y; from the side (elevation 0, looking north), x and z
    v.set_view(-90.0, 89.0)
    top = v.projected(np.array([[1.0, 2.0, 3.0]]))[0]
    assert top == pytest.approx([1.0, 2.0], abs=0.06)
    v.set_view(-90.0, 0.0)
    side = v.projected(np.array([[1.0, 2.0, 3.0]]))[0]
    assert side == pytest.approx([1.0, 3.0], abs=1e-9)
    assert np.allclose(view_matrix(30, 20) @ view_matrix(30, 20).T, np.eye(3))
    # a mouse drag orbits
    az = v.azimuth
    vp = v.plot.viewport()
    QTest.mousePress(vp, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, QPoint(100, 100))
    QTest.mouseMove(vp, QPoint(150, 100))
    QTest.mouseRelease(vp, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, QPoint(150, 100))
    assert v.azimuth == pytest.approx((az - 20.0) % 360.0, abs=1e-6)
    # the wheel zooms (it raised a TypeError on every wheel event)
    from PySide6.QtCore import QPointF
    from PySide6.QtGui import QWheelEvent

    before = v.plot.getViewBox().viewRange()
    wheel = QWheelEvent(QPointF(100, 100), QPointF(100, 100), QPoint(0, 0), QPoint(0, 120), Qt.MouseButton.NoButton,
                        Qt.KeyboardModifier.NoModifier, Qt.ScrollPhase.NoScrollPhase, False)
    assert v.eventFilter(vp, wheel)
    after = v.plot.getViewBox().viewRange()
    assert np.ptp(after[0]) == pytest.approx(0.85 * np.ptp(before[0]), rel=1e-6)


def test_map_shows_the_cloud_by_class_and_gps_residuals_that_follow_the_alignment(window, qtbot, short_survey_file):
    from navgis.geometry.align import gps_residuals  # what the exported gps_fixes layer carries

    assert window.open_survey(short_survey_file)
    window.process()
    qtbot.waitUntil(lambda: window.result is not None and not window.busy, timeout=60_000)
    view = window.map_view
    from navgis.gui.palette import CLASS_COLOURS
    from navgis.model import TerrainClass

    im = view.cloud_image  # the cloud from above at 5 cm, obstacles over the ground
    assert np.array_equal(view.items["cloud"].image, im.rgba) and im.cell == pytest.approx(0.05) and "cloud" in view.toggles
    painted = im.rgba[..., 3] > 0
    assert painted.sum() > 1000
    cloud, labels = window.result.cloud, window.result.labels.labels
    ij = np.floor((cloud.xyz_m[:, :2] - [im.x0, im.y0]) / im.cell).astype(int)
    at_obstacles = im.rgba[ij[labels == TerrainClass.OBSTACLE, 1], ij[labels == TerrainClass.OBSTACLE, 0]]
    assert np.all(at_obstacles == CLASS_COLOURS[int(TerrainClass.OBSTACLE)], axis=1).mean() > 0.95
    expected = gps_residuals(window.result.trajectory, window.survey.gps, window.survey.rig.gps_antenna_m,
                             window.result.georef)
    np.testing.assert_allclose(view.gps_residuals_m, expected[np.isfinite(expected)], atol=1e-6)
    before = view.gps_residuals_m.copy()
    window.alignment.east.setValue(window.alignment.east.value() + 10.0)  # the map moves 10 m east
    assert np.median(view.gps_residuals_m) > np.median(before) + 5.0


def test_the_app_opens_on_the_defaults_with_a_preset_chooser(window):
    from navgis.config import NavgisConfig

    assert window.config == NavgisConfig()
    chooser = window.parameters.preset
    assert chooser.currentText() == "navgis"
    seen = []
    window.parameters.changed.connect(seen.append)
    chooser.setCurrentText("thesis")
    c = window.config
    assert (c.localisation.method, c.terrain.method, c.georef.method) == ("dead-reckoning", "ransac", "first-fix")
    assert window.parameters.editors["terrain.method"].currentText() == "ransac" and len(seen) == 1
    window.parameters.editors["terrain.method"].setCurrentText("grid")   # a mix of the two
    assert chooser.currentText() == "custom"
    chooser.setCurrentText("navgis")
    assert window.config == NavgisConfig()


def test_a_project_saved_with_the_thesis_preset_in_the_app_exports_as_the_cli_preset(window, short_survey_file, tmp_path):
    assert window.open_survey(short_survey_file)
    window.parameters.preset.setCurrentText("thesis")
    project = window.save_project(tmp_path / "thesis.navgis.toml")
    outs = []
    for args, name in ((["--project", str(project)], "p.kml"), ([str(short_survey_file), "--preset", "thesis"], "c.kml")):
        r = CliRunner().invoke(cli, ["export", *args, "-o", str(tmp_path / name), "-q"])
        assert r.exit_code == 0, r.output
        outs.append((tmp_path / name).read_bytes())
    assert outs[0] == outs[1]


def test_editing_any_parameter_never_rounds_the_georeference(window):
    """The panel showed the origin to 4 decimals and wrote it back (40.6331 for 40.63307533: 2.8 m)."""
    from navgis.config import load_config

    cfg = load_config(None, ["georef.method=manual", "georef.origin_lat_deg=40.63307533",
                             "georef.origin_lon_deg=-8.659371234", "georef.gamma_deg=23.123456789",
                             "georef.offset_e_m=1.23456789"])
    window.config = cfg
    window.parameters.set_config(cfg)
    window.parameters.editors["vehicle.max_step_m"].setValue(0.2)
    window.parameters.editors["localisation.method"].setCurrentText("dead-reckoning")
    g = window.config.georef
    assert (g.origin_lat_deg, g.origin_lon_deg, g.gamma_deg, g.offset_e_m) == (40.63307533, -8.659371234,
                                                                               23.123456789, 1.23456789)
    assert window.config.vehicle.max_step_m == 0.2 and window.config.localisation.method == "dead-reckoning"
    assert window.parameters.editors["georef.origin_lat_deg"].text().startswith("40.63307533")
    # an unset topic stays unset (projects stored horizontal_topic = "None")
    window.parameters.editors["polygons.simplify_m"].setValue(0.1)
    assert window.config.imports.horizontal_topic is None
    assert window.parameters.editors["imports.horizontal_topic"].text() == ""


def test_control_points_after_a_hand_alignment_are_not_offset_twice_and_match_the_cli(window, qtbot, short_survey_file,
                                                                                       short_sim, tmp_path):
    """A survey nudged by hand (georef manual, offsets) and then pinned by three points: the
    residuals are the CLI's to 1 mm, and the table follows every change."""
    from pyproj import Transformer

    from navgis.geometry.georef import local_to_lonlat, local_to_projected

    _, truth = short_sim
    assert window.open_survey(short_survey_file)
    window.process()
    qtbot.waitUntil(lambda: window.result is not None and not window.busy, timeout=60_000)
    window.alignment.east.setValue(window.alignment.east.value() + 0.85)   # 0.85 m off by hand
    assert window.config.georef.method == "manual" and abs(window.config.georef.offset_e_m) > 0.5
    est = window.result.trajectory
    for k in np.linspace(0, len(est) - 1, 3).astype(int):
        window.alignment.pick_button.setChecked(True)   # one press per pair
        g = window.result.georef
        window.map_clicked(*local_to_projected(est.xyz_m[k:k + 1, :2], g)[0])
        true_xy, _ = truth.trajectory.interpolate(est.stamp_ns[k:k + 1])
        lon, lat = local_to_lonlat(true_xy[:, :2], truth.georef)[0]
        window.map_clicked(*Transformer.from_crs(4326, g.projected_crs, always_xy=True).transform(lon, lat))
    shown = [float(window.alignment.points.item(r, 3).text()) for r in range(3)]
    assert max(shown) < 0.1          # scan matching over 20 s: centimetres, not the 3.2 m of a doubled offset
    project = window.save_project(tmp_path / "cp.navgis.toml")
    r = CliRunner().invoke(cli, ["export", "--project", str(project), "-o", str(tmp_path / "cli.kml")])
    assert r.exit_code == 0, r.output
    import re

    cli_res = [float(v) for v in re.findall(r"residual ([0-9.]+) m", r.output)]
    assert cli_res == pytest.approx(shown, abs=1e-3)
    # reprocessing and reopening keep the table in step with the georeference
    window.parameters.editors["vehicle.max_step_m"].setValue(0.2)
    window.process()
    qtbot.waitUntil(lambda: window.result is not None and not window.busy and window.result.config.vehicle.max_step_m == 0.2,
                    timeout=60_000)
    assert [float(window.alignment.points.item(r, 3).text()) for r in range(3)] == pytest.approx(shown, abs=1e-3)


def test_the_test_suite_never_writes_the_user_s_settings(window, short_survey_file):
    import os
    from pathlib import Path

    window.open_survey(short_survey_file)
    where = Path(window._settings().fileName())
    assert where.parent == Path(os.environ["NAVGIS_SETTINGS_DIR"]) and where.exists()
    assert str(Path.home()) not in str(where)


def test_undo_keys_menus_a_new_survey_and_a_rerun(window, qtbot, short_survey_file, tmp_path):
    """Ctrl+Z / Ctrl+Shift+Z undo and redo alignment edits; no raw pyqtgraph menu; a re-run keeps the
    zoom and the undo history; another survey starts from a clean map and the default georeference."""
    import shutil

    from PySide6.QtGui import QKeySequence

    assert window.open_survey(short_survey_file)
    window.process()
    qtbot.waitUntil(lambda: window.result is not None and not window.busy, timeout=60_000)
    assert not window.map_view.plot.getPlotItem().vb.menuEnabled() and window.map_view.plot.scene().contextMenu == []
    e0 = window.alignment.georef.offset_e_m
    window.alignment.east.setValue(e0 + 2.0)
    assert window.undo_action.shortcut() == QKeySequence(QKeySequence.StandardKey.Undo)
    window.undo_action.trigger()
    assert window.alignment.east.value() == pytest.approx(e0, abs=1e-4) and window.config.georef.offset_e_m == pytest.approx(e0)
    window.redo_action.trigger()
    assert window.config.georef.offset_e_m == pytest.approx(e0 + 2.0, abs=1e-4)
    vb = window.map_view.plot.getViewBox()
    vb.setRange(xRange=(10.0, 20.0), yRange=(10.0, 20.0), padding=0)
    zoomed = vb.viewRange()
    first = window.result
    window.config = window.config.model_copy(update={"vehicle": window.config.vehicle.model_copy(update={"max_step_m": 0.2})})
    window.process()
    qtbot.waitUntil(lambda: window.result is not first and not window.busy, timeout=60_000)
    assert np.allclose(vb.viewRange(), zoomed, atol=0.5)  # the zoom stayed
    assert window.alignment.stack.canUndo()                                     # and so did the history
    other = tmp_path / "other.mcap"
    shutil.copyfile(short_survey_file, other)
    window.config = window.config.model_copy(update={"georef": window.config.georef.model_copy(update={
        "control_points": [{"name": "a", "x_m": 1.0, "y_m": 2.0, "lon_deg": -8.65, "lat_deg": 40.63}]})})
    assert window.open_survey(other)
    g = window.config.georef
    assert g.method == "auto" and g.offset_e_m == 0.0 and not g.control_points and g.origin_lat_deg is None
    assert window.config.vehicle.max_step_m == 0.2                  # the user's own parameters stay
    assert not window.map_view.items and not window.alignment.isEnabled() and not window.alignment.stack.canUndo()


def test_an_edit_drawn_in_the_app_survives_process_save_reopen_and_exports_as_the_cli(window, qtbot, short_survey_file,
                                                                                      tmp_path):
    """Draw an area on the map, mark it an obstacle: the export changes inside it, the edit is kept through
    a re-run, a saved and reopened project, and the CLI's export of that project is the app's, byte for byte."""
    from navgis.geometry.georef import local_to_projected

    assert window.open_survey(short_survey_file)
    window.process()
    qtbot.waitUntil(lambda: window.result is not None and not window.busy, timeout=60_000)
    x0, y0, x1, y1 = window.result.layers.navigable.bounds
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    corners = local_to_projected(np.array([[cx - 1, cy - 1], [cx + 1, cy - 1], [cx + 1, cy + 1], [cx - 1, cy + 1]]),
                                 window.result.georef)
    panel = window.edits
    panel.kind.setCurrentText("obstacle")
    panel.reason.setText("works")
    panel.draw_button.setChecked(True)
    assert not window.alignment.pick_button.isChecked()
    for e, n in corners:
        window.map_clicked(e, n)
    assert "draft" in window.map_view.items and panel.finish_button.isEnabled()
    assert panel.finish()
    (edit,) = window.config.edits.polygons
    assert edit.kind == "obstacle" and edit.reason == "works" and len(edit.lonlat) == 4
    assert len(window.map_view.items["edits"]) == 1 and "draft" not in window.map_view.items
    panel.undo_button.click()
    assert not window.config.edits.polygons
    panel.redo_button.click()
    assert len(window.config.edits.polygons) == 1
    # a re-run from another parameter keeps it
    first = window.result
    window.config = window.config.model_copy(update={"vehicle": window.config.vehicle.model_copy(update={"max_step_m": 0.2})})
    window.process()
    qtbot.waitUntil(lambda: window.result is not first and not window.busy, timeout=60_000)
    assert len(window.config.edits.polygons) == 1 and len(window.map_view.items["edits"]) == 1
    project = window.save_project(tmp_path / "edited.toml")
    other = MainWindow()
    qtbot.addWidget(other)
    assert other.open_project(project)
    assert other.config.edits == window.config.edits and other.edits.table.rowCount() == 1
    qtbot.waitUntil(lambda: other.result is not None and not other.busy, timeout=60_000)
    window.export([tmp_path / "gui.kml", tmp_path / "gui.gpkg"])
    r = CliRunner().invoke(cli, ["export", "--project", str(project), "-o", str(tmp_path / "cli.kml"),
                                 "-o", str(tmp_path / "cli.gpkg"), "-q"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "gui.kml").read_bytes() == (tmp_path / "cli.kml").read_bytes()
    assert len(fiona.open(tmp_path / "cli.gpkg", layer="edits")) == 1
    for layer in fiona.listlayers(tmp_path / "cli.gpkg"):
        assert _features(tmp_path / "gui.gpkg", layer) == _features(tmp_path / "cli.gpkg", layer), layer


def test_measuring_gives_pyproj_s_geodesic_answer_and_the_cursor_its_place(shown_processed):
    from pyproj import Geod, Transformer

    w = shown_processed
    g = w.result.georef
    lonlat = np.array([[-8.65900, 40.63300], [-8.65880, 40.63310], [-8.65870, 40.63290]])
    en = np.column_stack(Transformer.from_crs(4326, g.projected_crs, always_xy=True).transform(*lonlat.T))
    w.map_view.measure_button.setChecked(True)
    for e, n in en:
        w.map_clicked(float(e), float(n))
    geod = Geod(ellps="WGS84")
    length = sum(geod.inv(*lonlat[k], *lonlat[k + 1])[2] for k in range(2))
    area = abs(geod.polygon_area_perimeter(lonlat[:, 0], lonlat[:, 1])[0])
    said = w.status.text()
    got_length = float(said.split("distance ")[1].split(" m")[0])
    got_area = float(said.split("area ")[1].split(" m²")[0])
    assert got_length == pytest.approx(length, abs=1e-3) and got_area == pytest.approx(area, abs=1e-3)
    assert len(w.config.georef.control_points) == 0 and not w.config.edits.polygons  # measuring changes nothing
    w.map_view.measure_button.setChecked(False)
    assert "measure" not in w.map_view.items
    lat, lon = (float(v.rstrip(",")) for v in w.map_view.cursor_text(*en[0]).split()[:2])
    assert abs(lat - 40.633) < 1e-7 and abs(lon - -8.659) < 1e-7
