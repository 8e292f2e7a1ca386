"""The app opens a campus project: its surveys listed with their dates and colours, each one's path on
the map (shown or hidden), a survey added and the campus built again, and exports that are the CLI's
byte for byte."""

import zipfile

import pytest
from click.testing import CliRunner
from PySide6.QtCore import Qt

from gui_helpers import mouse_drag
from navgis.cli.main import cli


@pytest.fixture(scope="module")
def drives(tmp_path_factory):
    d = tmp_path_factory.mktemp("campus")
    for name, args in (("mon", ["--seed", "3"]), ("thu", ["--seed", "4", "--days-later", "3", "--start-at", "0.5",
                                                          "--reverse", "--change", "move bench1 0,-2.5"]),
                       ("sat", ["--seed", "6", "--days-later", "5"])):
        r = CliRunner().invoke(cli, ["simulate", "-o", str(d / f"{name}.mcap"), "--scene", "plaza", "--duration", "40",
                                     "-q"] + args)
        assert r.exit_code == 0, r.output
    project = d / "campus.toml"
    r = CliRunner().invoke(cli, ["export", str(d / "mon.mcap"), str(d / "thu.mcap"), "-o", str(d / "cli.gpkg"),
                                 "--save-project", str(project), "-q"])
    assert r.exit_code == 0, r.output
    return d, project


def _built(qtbot, w, before=None):  # noqa: ANN001, ANN202
    from pytestqt.exceptions import TimeoutError as QtTimeout

    try:
        qtbot.waitUntil(lambda: w.campus is not None and w.campus is not before and w._run is None, timeout=180_000)
    except QtTimeout:
        raise AssertionError(f"no campus built; the window says: {w.status.text()}") from None
    return w.campus


def test_the_app_lists_and_draws_a_campus_and_exports_what_the_cli_does(qtbot, drives, tmp_path):
    from navgis.gui.app import MainWindow

    d, project = drives
    w = MainWindow()
    qtbot.addWidget(w)
    assert w.open_project(project)
    campus = _built(qtbot, w)
    table = w.campus_panel.table
    assert table.rowCount() == 2
    assert [table.item(k, 1).text() for k in range(2)] == ["mon", "thu"]
    assert table.item(1, 2).text() == "2026-05-15 10:15:00" and "registered onto mon" in table.item(1, 4).text()
    assert table.item(0, 0).background().color().name() != table.item(1, 0).background().color().name()
    path = w.map_view.items["survey:thu"]
    assert path.isVisible() and len(path.xData) > 10
    # hidden and shown again from its row's box
    table.item(1, 0).setCheckState(Qt.CheckState.Unchecked)
    assert not w.map_view.items["survey:thu"].isVisible()
    table.item(1, 0).setCheckState(Qt.CheckState.Checked)
    assert w.map_view.items["survey:thu"].isVisible()
    # the app's exports are the CLI's, byte for byte
    app_files = w.export([tmp_path / "app.gpkg", tmp_path / "app.kmz"])
    r = CliRunner().invoke(cli, ["export", "--project", str(project), "-o", str(tmp_path / "cli.gpkg"),
                                 "-o", str(tmp_path / "cli.kmz"), "-q"])
    assert r.exit_code == 0, r.output
    assert app_files[0].read_bytes() == (tmp_path / "cli.gpkg").read_bytes()
    a, b = zipfile.ZipFile(app_files[1]), zipfile.ZipFile(tmp_path / "cli.kmz")
    assert a.namelist() == b.namelist() and all(a.read(n) == b.read(n) for n in a.namelist())
    # a survey added from the app: it alone is processed, and it is listed
    w.add_campus_survey(d / "sat.mcap")
    campus2 = _built(qtbot, w, campus)
    assert campus2.processed == ("sat",) and table.rowCount() == 3
    assert "sat.mcap" in project.read_text()
    assert "survey:sat" in w.map_view.items


def test_a_broken_campus_project_is_said_and_the_window_stays(qtbot, tmp_path):
    from navgis.gui.app import MainWindow

    p = tmp_path / "campus.toml"
    p.write_text('schema_version = 2\n[[surveys]]\npath = "gone.mcap"\n')
    w = MainWindow()
    qtbot.addWidget(w)
    assert not w.open_project(p)
    assert "gone.mcap is not there" in w.status.text() and w.campus is None


def _on(campus, name):  # noqa: ANN001, ANN202
    """A survey's path (east, north) on the first campus's map frame."""
    from navgis.geometry.georef import local_to_lonlat, local_to_projected, lonlat_to_local

    p = next(p for p in campus.surveys if p.name == name)
    return lambda frame: local_to_projected(lonlat_to_local(local_to_lonlat(p.run.trajectory.xyz_m[:, :2], p.georef),
                                                            frame), frame)


def _mon_and_thu(qtbot, drives, tmp_path):  # noqa: ANN001, ANN202
    """A window with a new campus project of mon and thu opened and built: (window, project, campus)."""
    from navgis.gui.app import MainWindow

    d, _ = drives
    project = tmp_path / "two.toml"
    r = CliRunner().invoke(cli, ["export", str(d / "mon.mcap"), str(d / "thu.mcap"), "-o", str(tmp_path / "two.gpkg"),
                                 "--save-project", str(project), "-q"])
    assert r.exit_code == 0, r.output
    w = MainWindow()
    qtbot.addWidget(w)
    assert w.open_project(project)
    return w, project, _built(qtbot, w)


def test_a_survey_aligned_by_hand_in_the_app_lands_where_it_was_dragged(qtbot, drives, tmp_path):
    import numpy as np

    from navgis.project import load_campus_project

    w, project, first = _mon_and_thu(qtbot, drives, tmp_path)
    frame, panel, view = first.georef, w.campus_panel, w.map_view
    assert not panel.align_button.isEnabled()          # nothing selected

    def drag(name, by):  # noqa: ANN001, ANN202 - survey name, (east, north) m: a real mouse drag, then placed
        panel.select(name)
        panel.align_button.click()
        assert panel.aligning == name and view.handles["move"].isVisible()
        path = view.items[f"survey:{name}"]
        before = path.mapToScene(path.boundingRect().center()).toTuple()
        c = np.array(view.handles["move"].pos())
        mouse_drag(qtbot, view, view.handles["move"], (c[0] + by[0], c[1] + by[1]))
        assert path.mapToScene(path.boundingRect().center()).toTuple() != before   # the preview moved its path
        panel.align_button.click()

    def moved(a, b, name):  # noqa: ANN001, ANN202
        return np.mean(_on(a, name)(frame) - _on(b, name)(frame), axis=0)

    # thu dragged 3 m off mon: registration puts it back onto mon, and its GPS still counts in the campus's
    drag("thu", (3.0, 2.0))
    second = _built(qtbot, w, first)
    assert second.processed == ()                      # only its placement changed: nothing processed again
    assert load_campus_project(project).surveys[1].config.georef.method == "manual"
    assert "registered onto mon" in panel.table.item(1, 4).text()
    assert np.hypot(*moved(second, first, "thu")) < 0.1 and np.hypot(*moved(second, first, "mon")) < 0.05
    # its hand placement cleared: where the campus placed it, to the millimetre
    panel.select("thu")
    panel.unalign_button.click()
    third = _built(qtbot, w, second)
    assert load_campus_project(project).surveys[1].config.georef.method == "auto"
    assert all(np.abs(_on(third, n)(frame) - _on(first, n)(frame)).max() < 1e-3 for n in ("mon", "thu"))
    # mon, the reference, dragged 6 m east and 4 m south against the basemap: the campus follows it
    drag("mon", (6.0, -4.0))
    fourth = _built(qtbot, w, third)
    assert fourth.processed == () and "by hand" in panel.table.item(0, 4).text()
    assert np.hypot(*(moved(fourth, first, "mon") - [6.0, -4.0])) < 0.5   # within a few pixels of the mouse
    assert np.hypot(*(moved(fourth, first, "thu") - moved(fourth, first, "mon"))) < 0.1   # registered onto it


def test_a_campus_control_point_picked_in_the_app_moves_the_campus_onto_it(qtbot, drives, tmp_path):
    import numpy as np

    from navgis.project import load_campus_project

    w, project, first = _mon_and_thu(qtbot, drives, tmp_path)
    frame, panel = first.georef, w.campus_panel
    # a place on thu, and where it belongs: 2 m east and 1 m north of where the campus draws it
    panel.select("thu")
    panel.point_button.click()
    e, n = _on(first, "thu")(frame)[40]
    w.map_clicked(e, n)
    assert "now click where it belongs" in w.status.text()
    w.map_clicked(e + 2.0, n + 1.0)
    second = _built(qtbot, w, first)
    points = load_campus_project(project).config.georef.control_points
    assert [(p.name, p.survey) for p in points] == [("point 1", "thu")]
    assert second.processed == () and second.control_residuals_m[0] < 0.01
    for name in ("mon", "thu"):                       # one point: the whole campus shifted onto it
        assert np.allclose(np.mean(_on(second, name)(frame) - _on(first, name)(frame), axis=0), [2.0, 1.0], atol=0.05)
    assert not panel.point_button.isChecked()
