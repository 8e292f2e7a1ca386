"""The examples run, and the example config is the documented default."""

import subprocess
import sys
from pathlib import Path

from navgis.config import NavgisConfig, load_config

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_example_config_is_the_default():
    assert load_config(EXAMPLES / "navgis.toml") == NavgisConfig()


def test_process_survey_example(short_survey_file, tmp_path):
    out = subprocess.run([sys.executable, str(EXAMPLES / "process_survey.py"), str(short_survey_file), str(tmp_path),
                          "polygons.hull=concave"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "obstacles" in out.stdout and "m2 navigable" in out.stdout
    for name in ("map.gpkg", "map.kmz", "map.png"):
        assert (tmp_path / name).stat().st_size > 0


def test_screenshot_script_renders_the_real_window(short_survey_file, tmp_path):
    import os

    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen"}
    out = subprocess.run([sys.executable, str(EXAMPLES / "render_screenshots.py"), str(short_survey_file), str(tmp_path)],
                         capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr
    for name in ("gui-map.png", "gui-3d.png", "gui-web-basemap.png", "gui-measure.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, name
