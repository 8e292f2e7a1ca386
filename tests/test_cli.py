"""The command line: each command works, and bad input gives one line and exit 1 or 2, never a traceback."""

import json
import subprocess
import sys

import pytest
from click.testing import CliRunner

from navgis.cli.main import cli


@pytest.fixture()
def runner():
    return CliRunner()


def _one_line_error(result, code=(1, 2)):
    assert result.exit_code in code, result.output
    assert "Traceback" not in result.output
    err = result.stderr if result.stderr else result.output
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert lines, "no error message"
    return lines[-1]


def test_simulate_export_evaluate(runner, tmp_path):
    survey = tmp_path / "s.mcap"
    r = runner.invoke(cli, ["simulate", "-o", str(survey), "--scene", "open", "--duration", "12", "-q"])
    assert r.exit_code == 0, r.output
    assert survey.exists() and (tmp_path / "s.truth.json").exists()
    out = tmp_path / "s.gpkg"
    r = runner.invoke(cli, ["export", str(survey), "-o", str(out), "-o", str(tmp_path / "s.kmz"), "--set", "polygons.hull=concave"])
    assert r.exit_code == 0, r.output
    assert "wrote" in r.output and out.exists() and (tmp_path / "s.kmz").exists()
    r = runner.invoke(cli, ["evaluate", str(out), "--truth", str(tmp_path / "s.truth.json"), "--json"])
    assert r.exit_code == 0, r.output
    scores = json.loads(r.output)
    assert 0.0 <= scores["navigable_iou"] <= 1.0 and scores["ate_m"] >= 0.0
    # refuse to overwrite without --overwrite, then accept with it
    r = runner.invoke(cli, ["export", str(survey), "-o", str(out)])
    assert "--overwrite" in _one_line_error(r)
    assert runner.invoke(cli, ["export", str(survey), "-o", str(out), "--overwrite", "--gamma", "12", "--offset", "1,2"]).exit_code == 0


def test_config_dump_is_valid_toml(runner):
    import tomllib

    r = runner.invoke(cli, ["config", "dump", "--set", "vehicle.width_m=0.8"])
    assert r.exit_code == 0
    assert tomllib.loads(r.output)["vehicle"]["width_m"] == 0.8


@pytest.mark.parametrize("args,needle", [
    (["export", "missing.mcap", "-o", "x.gpkg"], "not found"),
    (["export", "{junk}", "-o", "x.gpkg"], "not a format navgis reads"),
    (["export", "{survey}", "-o", "x.shp"], "unknown output format"),
    (["export", "{survey}", "-o", "x.gpkg", "--set", "vehicle.max_stp_m=1"], "max_stp_m"),
    (["export", "{survey}", "-o", "x.gpkg", "--config", "{badconfig}"], "terain"),
    (["export", "{survey}", "-o", "x.gpkg", "--offset", "north"], "E,N"),
    (["export", "{survey}", "-o", "x.gpkg", "--gamma", "abc"], "abc"),
    (["evaluate", "{survey}", "--truth", "{survey}"], "truth"),
    (["evaluate", "{junk}", "--truth", "{truth}"], "GeoPackage"),
    (["simulate", "-o", "x.bag"], ".mcap"),
    (["simulate", "-o", "x.mcap", "--scene", "moon"], "moon"),
    (["config", "dump", "--config", "missing.toml"], "not found"),
    (["demo", "-o", "{survey}"], "is a file"),
])
def test_bad_input_gives_one_line(runner, tmp_path, short_survey_file, args, needle):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x00\x01garbage" * 50)
    bad = tmp_path / "bad.toml"
    bad.write_text("[terain]\n")
    subs = {"{junk}": str(junk), "{survey}": str(short_survey_file), "{badconfig}": str(bad),
            "{truth}": str(short_survey_file.with_name("short.truth.json"))}
    args = [subs.get(a, a) for a in args]
    args = [str(tmp_path / a) if a.endswith((".gpkg", ".shp", ".bag")) or a in ("x.mcap", "missing.mcap", "missing.toml") else a for a in args]
    line = _one_line_error(runner.invoke(cli, args))
    assert needle in line


def test_installed_entry_point_reports_without_traceback(tmp_path):
    out = subprocess.run([sys.executable, "-m", "navgis", "export", str(tmp_path / "nope.mcap"), "-o", str(tmp_path / "o.gpkg")],
                         capture_output=True, text=True)
    assert out.returncode == 1
    assert out.stderr.strip().count("\n") == 0 and "Traceback" not in out.stderr
    assert out.stderr.startswith("navgis: error:")


def test_the_command_leaves_with_its_exit_code_and_all_its_output():
    """navgis skips the interpreter's teardown (cli.main._exit): what it printed must still arrive
    whole, and the exit code must be click's."""
    dump = subprocess.run([sys.executable, "-m", "navgis", "config", "dump"], capture_output=True, text=True)
    assert dump.returncode == 0 and len(dump.stdout) > 2000
    assert dump.stdout == CliRunner().invoke(cli, ["config", "dump"]).output
    assert subprocess.run([sys.executable, "-m", "navgis", "no-such-command"], capture_output=True).returncode == 2
    assert subprocess.run([sys.executable, "-m", "navgis", "--help"], capture_output=True).returncode == 0


def test_info_on_a_one_survey_project_reports_its_recording(short_survey_file, tmp_path):
    from navgis.config import NavgisConfig
    from navgis.project import save_project

    project = save_project(tmp_path / "one.toml", short_survey_file, NavgisConfig())
    direct = CliRunner().invoke(cli, ["info", str(short_survey_file)])
    r = CliRunner().invoke(cli, ["info", str(project)])
    assert r.exit_code == 0, r.output
    assert r.output == direct.output and "duration" in r.output
