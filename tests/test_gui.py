"""The desktop window, driven offscreen with pytest-qt: open, process, cancel, export like the CLI."""

import fiona
import pytest
from click.testing import CliRunner

pytest.importorskip("PySide6")

from navgis.cli.main import cli  # noqa: E402
from navgis.gui.app import MainWindow  # noqa: E402


@pytest.fixture()
def window(qtbot):
    # Not shown: the logic and exports are what these tests drive; the screenshot test in
    # test_examples.py renders a shown window.
    w = MainWindow()
    qtbot.addWidget(w)
    return w


def _features(path, layer):
    with fiona.open(path, layer=layer) as src:
        return [(f.geometry.__geo_interface__ if f.geometry else None, dict(f.properties)) for f in src]


def test_open_process_and_export_equals_cli(window, qtbot, short_survey_file, tmp_path):
    assert window.open_survey(short_survey_file)
    with qtbot.waitSignal(window.progress.valueChanged, timeout=10_000):
        window.process()
    qtbot.waitUntil(lambda: window.result is not None, timeout=60_000)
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
    assert window.process_button.isEnabled()


def test_bad_survey_shows_a_message_and_keeps_the_window(window, qtbot, tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a survey" * 20)
    assert window.open_survey(junk)
    window.process()
    qtbot.waitUntil(lambda: not window.busy, timeout=60_000)
    assert "not a format navgis reads" in window.status.text()
    assert not window.open_survey(tmp_path / "missing.mcap")
    assert "no such survey" in window.status.text()
