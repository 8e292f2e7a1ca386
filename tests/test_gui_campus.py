"""The app opens a campus project: its surveys listed with their dates and colours, each one's path on
the map (shown or hidden), a survey added and the campus built again, and exports that are the CLI's
byte for byte."""

import zipfile

import pytest
from click.testing import CliRunner
from PySide6.QtCore import Qt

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
    qtbot.waitUntil(lambda: w.campus is not None and w.campus is not before and w._run is None, timeout=180_000)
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
