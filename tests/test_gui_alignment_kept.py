"""An exact alignment is never moved by anything else: aligned by control points on the simulator's
truth, then every kind of parameter changed and reprocessed, saved, reopened and exported by the CLI,
the map stays where the points put it (to 1 mm), and the app's export is the CLI's byte for byte."""

import numpy as np
import pytest

pytest.importorskip("PySide6")

from click.testing import CliRunner  # noqa: E402
from gui_helpers import processed_window  # noqa: E402
from navgis.cli.main import cli  # noqa: E402


def _placement_error_m(w, truth):
    """How far the map puts the estimated poses from where the car really was (mean, metres)."""
    from pyproj import Geod

    from navgis.geometry.georef import local_to_lonlat

    est = w.result.trajectory
    true_xy, _ = truth.trajectory.interpolate(est.stamp_ns)
    placed = local_to_lonlat(est.xyz_m[:, :2], w.result.georef)
    real = local_to_lonlat(true_xy[:, :2], truth.georef)
    return float(np.mean(Geod(ellps="WGS84").inv(placed[:, 0], placed[:, 1], real[:, 0], real[:, 1])[2]))


def _moved_m(g, g0, trajectory):
    """How far `g` puts the survey's poses from where `g0` does (worst, metres)."""
    from pyproj import Geod

    from navgis.geometry.georef import local_to_lonlat

    a, b = local_to_lonlat(trajectory.xyz_m[:, :2], g), local_to_lonlat(trajectory.xyz_m[:, :2], g0)
    return float(np.max(Geod(ellps="WGS84").inv(a[:, 0], a[:, 1], b[:, 0], b[:, 1])[2]))


def _set(w, key, value):
    from PySide6.QtWidgets import QComboBox, QLineEdit

    editor = w.parameters.editors[key]
    if isinstance(editor, QComboBox):
        editor.setCurrentText(value)
    elif isinstance(editor, QLineEdit):
        editor.setText(value)
        editor.editingFinished.emit()
    else:
        editor.setValue(value)


# one key per kind of stage a change re-runs from (localisation is left out: a new trajectory is a new
# local frame, which control points in it cannot pin to the millimetre)
CHANGES = [("accumulation.max_range_m", 5.0), ("vehicle.max_step_m", 0.2), ("terrain.method", "ransac"),
           ("polygons.simplify_m", 0.1), ("georef.min_fix_quality", 2), ("export.crs", "utm")]


def test_an_exact_alignment_survives_every_parameter_save_reopen_and_the_cli(qtbot, short_survey_file, short_sim,
                                                                             tmp_path):
    from navgis.geometry.georef import local_to_lonlat

    _, truth = short_sim
    w = processed_window(qtbot, short_survey_file)
    est = w.result.trajectory
    for k in np.linspace(0, len(est) - 1, 4).astype(int):   # control points where the car really was
        true_xy, _ = truth.trajectory.interpolate(est.stamp_ns[k:k + 1])
        lon, lat = local_to_lonlat(true_xy[:, :2], truth.georef)[0]
        w.add_control_point(float(est.xyz_m[k, 0]), float(est.xyz_m[k, 1]), float(lon), float(lat))
    err0 = _placement_error_m(w, truth)
    assert err0 < 0.1
    g0 = w.result.georef
    for key, value in CHANGES:
        before = w.result
        _set(w, key, value)
        w.process()
        qtbot.waitUntil(lambda: not w.busy and (w.result is not before or "nothing to re-run" in w.status.text()),
                        timeout=120_000)
        assert _moved_m(w.result.georef, g0, est) < 1e-3, key          # where the map lies, not how it is written
        assert abs(_placement_error_m(w, truth) - err0) < 1e-3, key
    project = w.save_project(tmp_path / "aligned.toml")
    again = processed_window(qtbot, project=project)
    assert _moved_m(again.result.georef, g0, est) < 1e-3
    assert abs(_placement_error_m(again, truth) - err0) < 1e-3
    outputs = again.export([tmp_path / "app.kml", tmp_path / "app.gpkg"])
    r = CliRunner().invoke(cli, ["export", "--project", str(project), "-o", str(tmp_path / "cli.kml"), "-q"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "cli.kml").read_bytes() == outputs[0].read_bytes()
