"""navgis's own methods are the defaults everywhere; the thesis's method is the named preset `thesis`."""

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from navgis import pipeline
from navgis.cli.main import cli
from navgis.config import NavgisConfig, dump_config, load_config, preset_of
from navgis.presets import PRESETS

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
THESIS_SETS = ["--set", "localisation.method=dead-reckoning", "--set", "terrain.method=ransac",
               "--set", "georef.method=first-fix", "--set", "polygons.hull=convex"]
NAVGIS_SETS = ["--set", "localisation.method=scan-matching", "--set", "terrain.method=grid",
               "--set", "georef.method=auto", "--set", "polygons.hull=cells"]


def test_every_default_is_navgis_s_own_method():
    c = NavgisConfig()
    assert (c.localisation.method, c.terrain.method, c.georef.method) == ("scan-matching", "grid", "auto")
    assert c.terrain.remove_transients and c.terrain.missing_ground and c.localisation.loop_closure
    assert preset_of(c) == "navgis"
    assert load_config(preset="navgis") == c


def test_the_thesis_preset_and_its_example_file_are_the_same_config():
    t = load_config(preset="thesis")
    assert (t.localisation.method, t.terrain.method, t.georef.method) == ("dead-reckoning", "ransac", "first-fix")
    assert load_config(EXAMPLES / "thesis.toml") == t
    assert preset_of(t) == "thesis"
    # a config file and --set go on top of a preset, key by key
    mixed = load_config(None, ["terrain.method=grid", "vehicle.max_step_m=0.1"], preset="thesis")
    assert mixed.localisation.method == "dead-reckoning" and mixed.terrain.method == "grid"
    assert mixed.vehicle.max_step_m == 0.1 and preset_of(mixed) is None


def test_config_dump_says_which_preset_is_in_force():
    assert "# Preset: navgis" in dump_config(NavgisConfig())
    assert "# Preset: thesis" in dump_config(load_config(preset="thesis"))
    r = CliRunner().invoke(cli, ["config", "dump", "--preset", "thesis"])
    assert r.exit_code == 0 and 'method = "dead-reckoning"' in r.output
    assert "--preset thesis" in CliRunner().invoke(cli, ["config", "dump"]).output


def test_the_preset_names_the_cli_offers_are_the_config_s():
    r = CliRunner().invoke(cli, ["export", "--help"])
    for name in PRESETS:
        assert name in r.output
    r = CliRunner().invoke(cli, ["export", "x.mcap", "-o", "x.gpkg", "--preset", "hector"])
    assert r.exit_code == 2 and "hector" in r.output


def _export(args, out: Path) -> bytes:
    r = CliRunner().invoke(cli, ["export", *args, "-o", str(out), "-q"])
    assert r.exit_code == 0, r.output
    return out.read_bytes()


def test_export_with_no_option_is_navgis_s_methods_and_the_preset_is_the_thesis_s(short_survey_file, tmp_path):
    s = str(short_survey_file)
    for suffix in (".kml", ".gpkg"):
        plain = _export([s], tmp_path / f"plain{suffix}")
        assert plain == _export([s, *NAVGIS_SETS], tmp_path / f"navgis{suffix}")
        assert plain == _export([s, "--preset", "navgis"], tmp_path / f"navgis-preset{suffix}")
        thesis = _export([s, "--preset", "thesis"], tmp_path / f"thesis{suffix}")
        assert thesis == _export([s, *THESIS_SETS], tmp_path / f"sets{suffix}")
        assert thesis == _export([s, "--config", str(EXAMPLES / "thesis.toml")], tmp_path / f"toml{suffix}")
        assert thesis != plain
    from navgis.evaluate import _metadata as read_metadata

    meta = read_metadata(tmp_path / "plain.gpkg")
    assert meta["terrain_method"] == "grid" and meta["localisation"].startswith("scan matching")
    assert meta["georef_method"].startswith("automatic")
    meta = read_metadata(tmp_path / "thesis.gpkg")
    assert meta["terrain_method"] == "ransac" and meta["localisation"] == "dead-reckoning"


def test_a_project_saved_with_either_preset_exports_the_same_bytes(short_survey_file, tmp_path):
    s = str(short_survey_file)
    for preset in PRESETS:
        direct = _export([s, "--preset", preset, "--save-project", str(tmp_path / f"{preset}.toml")],
                         tmp_path / f"{preset}.kml")
        assert direct == _export(["--project", str(tmp_path / f"{preset}.toml")], tmp_path / f"{preset}-again.kml")
    r = CliRunner().invoke(cli, ["export", "--project", str(tmp_path / "thesis.toml"), "--preset", "navgis",
                                 "-o", str(tmp_path / "x.kml")])
    assert r.exit_code == 2 and "not both" in r.output


def test_localise_with_no_option_uses_scan_matching(short_survey_file, tmp_path):
    r = CliRunner().invoke(cli, ["localise", str(short_survey_file), "-o", str(tmp_path / "t.tum")])
    assert r.exit_code == 0, r.output
    assert "scan matching" in r.output
    r = CliRunner().invoke(cli, ["localise", str(short_survey_file), "-o", str(tmp_path / "d.tum"), "--preset", "thesis"])
    assert r.exit_code == 0 and "dead-reckoning" in r.output


def test_scan_matching_without_odometry_runs_at_constant_velocity(short_sim):
    from dataclasses import replace

    survey, truth = short_sim
    blind = replace(survey, odometry=None, pose_odometry=None)
    t0, t1 = blind.time_span_ns()
    tr = pipeline.localise(blind, NavgisConfig(), t0, t1)
    true_xy, _ = truth.trajectory.interpolate(tr.stamp_ns)
    assert np.sqrt(np.mean(np.sum((tr.xyz_m[:, :2] - true_xy[:, :2]) ** 2, axis=1))) < 0.1
    with pytest.raises(Exception, match="dead reckoning needs odometry"):
        pipeline.localise(blind, load_config(preset="thesis"), t0, t1)


def test_auto_georeference_with_too_few_fixes_falls_back_to_the_first_fix_with_a_warning(short_sim):
    from dataclasses import replace

    survey, _ = short_sim
    few = replace(survey, gps=survey.gps.select(np.arange(len(survey.gps)) < 2))
    result = pipeline.run(few, NavgisConfig())
    assert result.georef.method.startswith("first fix")
    assert len(result.warnings) == 1 and "only 2 usable GPS fix" in result.warnings[0]
    assert "placed by the first fix" in result.warnings[0]
    full = pipeline.run(survey, NavgisConfig())
    assert full.warnings == () and full.georef.method.startswith("automatic")


def test_the_fallback_warning_reaches_the_command_line(short_sim, tmp_path):
    from dataclasses import replace

    from navgis.formats.survey_mcap import write_survey
    from navgis.model import NmeaLog

    survey, _ = short_sim
    keep = [k for k, text in enumerate(survey.nmea.sentences) if "GGA" in text][:2]
    nmea = NmeaLog(survey.nmea.stamp_ns[keep], tuple(survey.nmea.sentences[k] for k in keep))
    path = write_survey(replace(survey, nmea=nmea, gps=survey.gps.select(np.arange(len(survey.gps)) < 2)),
                        tmp_path / "few.mcap")
    r = CliRunner().invoke(cli, ["export", str(path), "-o", str(tmp_path / "f.kml"), "-q"])
    assert r.exit_code == 0, r.stderr
    assert "navgis: warning: georeference: only" in r.stderr
