"""The Calibration panel, driven offscreen: calibrate in the worker, read the report, apply with undo,
and the same rig as `navgis calibrate` writes for the same survey."""

import pytest
from click.testing import CliRunner

pytest.importorskip("PySide6")

from navgis.cli.main import cli  # noqa: E402
from navgis.config import load_config  # noqa: E402
from navgis.gui.app import MainWindow  # noqa: E402


@pytest.fixture(scope="module")
def wrong_rig_file(tmp_path_factory, short_sim):
    from navgis.formats.survey_mcap import write_survey
    from navgis.sim.miscalibrate import RigError, miscalibrated

    survey, _ = short_sim
    bad = miscalibrated(survey, RigError(inclined_xyz_m=(0.0, 0.0, 0.03), inclined_rpy_deg=(1.5, 1.0, 0.0)))
    return write_survey(bad, tmp_path_factory.mktemp("cal") / "wrong-rig.mcap")


def test_calibrate_apply_undo_in_the_app_and_the_same_rig_as_the_cli(qtbot, wrong_rig_file, tmp_path):
    w = MainWindow()
    qtbot.addWidget(w)
    assert w.open_survey(wrong_rig_file)
    recorded = w.config.rig
    assert recorded.mounts_from == "recording"
    w.calibration.run_button.click()
    qtbot.waitUntil(lambda: w.calibration.proposal is not None and w._run is None, timeout=120_000)
    text = w.calibration.report_text
    assert "inclined roll" in text and "observable" in text
    names = [w.calibration.table.item(k, 0).text() for k in range(w.calibration.table.rowCount())]
    assert "inclined roll" in names and len(names) == len(text.split("observable in this survey")[0].splitlines()) - 4
    for k, row in enumerate(w.calibration.rows):        # each row's verdict is the report's
        verdict = w.calibration.table.item(k, 3).text()
        assert (verdict == "observable") == row["observable"], row["name"]
        assert (verdict == "kept (not seen)") == (not row["observable"] and row["value"] == row["prior"]), row["name"]
    assert "observable in this survey" in w.calibration.summary.text()
    assert w.config.rig == recorded                     # nothing changes before Apply
    w.calibration.apply_button.click()
    applied = w.config.rig
    assert applied.mounts_from == "config" and applied.inclined is not None
    out = tmp_path / "rig.toml"
    r = CliRunner().invoke(cli, ["calibrate", str(wrong_rig_file), "-o", str(out), "-q"])
    assert r.exit_code == 0, r.output
    assert load_config(out).rig == applied              # the app's calibration is the CLI's
    w.calibration.undo_button.click()
    assert w.config.rig == recorded
    w.calibration.redo_button.click()
    assert w.config.rig == applied
    assert "calibrated rig in use" in w.status.text()
