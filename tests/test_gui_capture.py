"""The app's capture panel, recording from emulated sensors on ptys (the SCIP 2.0 and NMEA emulators)."""

import pytest

pytest.importorskip("PySide6")

from navgis.formats.survey_mcap import read_survey  # noqa: E402
from navgis.gui.app import MainWindow  # noqa: E402

pytestmark = pytest.mark.timeout(120)


def test_record_with_live_status_then_the_survey_opens(qtbot, rig_devices, tmp_path):
    devices = rig_devices(gps={"rate_hz": 5.0})
    w = MainWindow()
    qtbot.addWidget(w)
    panel = w.capture
    for role, d in zip(("horizontal", "inclined", "gps"), devices):
        panel.ports[role].setText(str(d.path))
    out = tmp_path / "rec.mcap"
    panel.output.setText(str(out))
    assert panel.start()
    qtbot.waitUntil(lambda: " Hz" in panel.lines["horizontal"].text() and "ok" in panel.lines["gps"].text(),
                    timeout=20_000)
    qtbot.wait(1500)
    assert float(panel.lines["horizontal"].text().split()[2]) > 20  # the UTM-30LX at 40 Hz
    assert panel.lines["inclined"].text().startswith("inclined ok")
    panel.stop()
    qtbot.waitUntil(lambda: not panel.recording and w.survey_path == out, timeout=20_000)
    rec = read_survey(out)
    assert len(rec.horizontal) > 40 and len(rec.inclined) > 10 and len(rec.gps) >= 3
    assert "recorded" in panel.elapsed.text() and panel.start_button.isEnabled()


def test_a_missing_device_is_reported_and_nothing_is_written(qtbot, tmp_path):
    w = MainWindow()
    qtbot.addWidget(w)
    w.capture.ports["horizontal"].setText(str(tmp_path / "no-such-port"))
    w.capture.output.setText(str(tmp_path / "rec.mcap"))
    assert not w.capture.start()
    assert "error:" in w.capture.elapsed.text() and "no such device" in w.status.text()
    assert not (tmp_path / "rec.mcap").exists()
