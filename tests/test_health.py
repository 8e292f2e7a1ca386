"""`navgis info`: the capture health report on simulated and real recordings."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from navgis.cli.main import cli
from navgis.health import health_report
from navgis.model import LaserScans


def test_report_on_a_simulated_survey(short_sim):
    survey, truth = short_sim
    r = health_report(survey)
    h = r["lasers"]["horizontal"]
    assert h["scans"] == len(survey.horizontal) and h["mean_rate_hz"] == pytest.approx(40.0, rel=1e-3)
    assert h["beams"] == 1081 and h["field_of_view_deg"] == pytest.approx(270.0)
    assert 0 < h["no_return_share"] < 1 and h["gaps"] == []
    assert r["lasers"]["inclined"]["mean_rate_hz"] == pytest.approx(10.0, rel=1e-3)
    assert r["gps"]["fixes"] == len(survey.gps) and r["gps"]["quality_histogram"] == {"1": len(survey.gps)}
    assert r["odometry"]["wheel"] == len(survey.odometry)


def test_gaps_and_late_gps_are_warned_in_plain_words(short_sim):
    from dataclasses import replace

    survey, _ = short_sim
    h = survey.horizontal
    keep = np.ones(len(h), dtype=bool)
    keep[100:140] = False  # a one-second hole
    holed = LaserScans(h.sensor, h.spec, h.stamp_ns[keep], h.ranges_m[keep], h.intensities[keep])
    late = survey.gps.select((survey.gps.stamp_ns - survey.gps.stamp_ns[0]) > 8e9)
    r = health_report(replace(survey, horizontal=holed, gps=late))
    assert r["lasers"]["horizontal"]["gaps"] == [{"at_s": pytest.approx(2.475, abs=0.03), "length_s": pytest.approx(1.025, abs=0.01)}]
    text = " | ".join(r["warnings"])
    assert "horizontal laser: 1 gap > 0.5 s" in text
    assert "GPS: no fix for the first" in text


def test_real_recordings(shared_data):
    from navgis.formats.detect import open_survey

    intel = health_report(open_survey(shared_data / "carmen" / "intel.clf.bz2"))
    # the odometry is each FLASER line's own (one pose per scan), and the report says the ODOM lines were not used
    assert intel["lasers"]["horizontal"]["scans"] == 13631 and intel["odometry"]["poses"] == 13631
    assert any("out of time order" in w for w in intel["warnings"])
    assert any("the 26915 ODOM lines are not used" in w for w in intel["warnings"])
    nmea = health_report(open_survey(shared_data / "nmea" / "telit-he910.log"))
    assert nmea["gps"]["fixes"] == 187 and nmea["gps"]["nmea"]["epochs_without_fix"] == 37


def test_info_cli_text_and_json(short_survey_file, shared_data):
    runner = CliRunner()
    r = runner.invoke(cli, ["info", str(short_survey_file)])
    assert r.exit_code == 0 and "Hokuyo UTM-30LX" in r.output and "warnings" in r.output
    r = runner.invoke(cli, ["info", str(short_survey_file), "--json"])
    assert json.loads(r.output)["lasers"]["inclined"]["beams"] == 682
    r = runner.invoke(cli, ["info", str(shared_data / "rosbag" / "psenscan_template_success.bag")])
    assert r.exit_code == 0 and "LaserScan /laser_scanner/scan" in r.output
    r = runner.invoke(cli, ["info", str(shared_data / "kml-schema" / "ogckml22.xsd")])
    assert r.exit_code == 1 and "not a format navgis reads" in r.output
