"""`navgis localise`: the trajectory as TUM (for evo and the SLAM benchmarks) and CSV."""

from __future__ import annotations

import numpy as np
from click.testing import CliRunner

from navgis.cli.main import cli
from navgis.formats.trajectory_io import read_tum


def test_localise_writes_tum_and_csv_that_read_back_to_the_trajectory(short_survey_file, short_sim, tmp_path):
    _, truth = short_sim
    tum, csv = tmp_path / "t.tum", tmp_path / "t.csv"
    r = CliRunner().invoke(cli, ["localise", str(short_survey_file), "-o", str(tum), "-o", str(csv),
                                 "--set", "localisation.method=scan-matching"])
    assert r.exit_code == 0, r.output
    assert "poses" in r.output and "scan matching" in r.output
    rows = read_tum(tum)
    assert rows.shape[1] == 8 and np.all(np.diff(rows[:, 0]) > 0)
    assert np.allclose(np.linalg.norm(rows[:, 4:8], axis=1), 1.0, atol=1e-6)   # unit quaternions
    # positions against the simulator's truth at the same times (both start at the first pose)
    true_xyz, true_rpy = truth.trajectory.interpolate((rows[:, 0] * 1e9).astype(np.int64))
    assert np.sqrt(np.mean(np.sum((rows[:, 1:3] - true_xyz[:, :2]) ** 2, axis=1))) < 0.1
    yaw = 2 * np.arctan2(rows[:, 6], rows[:, 7])  # planar poses: q = (0, 0, sin(yaw/2), cos(yaw/2))
    assert np.abs((yaw - true_rpy[:, 2] + np.pi) % (2 * np.pi) - np.pi).max() < np.deg2rad(2)
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert csv.read_text().splitlines()[0] == "time_s,x_m,y_m,z_m,roll_deg,pitch_deg,yaw_deg,quality"
    assert np.allclose(table[:, :4], rows[:, :4], atol=1e-6) and ((0 <= table[:, 7]) & (table[:, 7] <= 1)).all()


def test_localise_refuses_other_suffixes_and_overwriting(short_survey_file, tmp_path):
    r = CliRunner().invoke(cli, ["localise", str(short_survey_file), "-o", str(tmp_path / "t.txt")])
    assert r.exit_code == 2 and "expected a .tum or .csv file" in r.output
    (tmp_path / "t.tum").write_text("keep me")
    r = CliRunner().invoke(cli, ["localise", str(short_survey_file), "-o", str(tmp_path / "t.tum")])
    assert r.exit_code == 2 and "add --overwrite" in r.output and (tmp_path / "t.tum").read_text() == "keep me"
