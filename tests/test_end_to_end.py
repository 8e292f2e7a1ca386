"""`navgis demo` end to end: navgis's defaults beside the thesis's preset, and the README's tables
that come from it."""

import re
from pathlib import Path

import fiona
import pytest
from click.testing import CliRunner

from navgis.cli.main import cli
from validators import validate_gpkg, validate_kml

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """The demo as `navgis demo` runs it, kept for the README checks."""
    from navgis.demo import run_demo

    out = tmp_path_factory.mktemp("demo")
    return run_demo(out)


@pytest.fixture(scope="module")
def demo_cli(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo-cli")
    r = CliRunner().invoke(cli, ["demo", "-o", str(out), "--duration", "30"])
    assert r.exit_code == 0, r.output
    return out, r.output


def test_demo_command_prints_both_columns_and_writes_valid_maps(demo_cli):
    out, text = demo_cli
    for name in ("demo.kml", "demo.kmz", "demo.gpkg", "demo-thesis.gpkg", "demo-thesis.kml", "demo.png",
                 "demo.mcap", "demo.truth.json", "demo-control-points.csv", "demo-control-points.gpkg"):
        assert (out / name).exists(), name
    assert validate_kml((out / "demo.kml").read_bytes()) == []
    validate_gpkg(out / "demo.gpkg")
    for layer in ("obstacles", "navigable", "trajectory"):
        with fiona.open(out / "demo.gpkg", layer=layer) as src:
            assert src.crs.to_epsg() == 4326
            assert len(src) > 0
    header = next(line for line in text.splitlines() if "navgis (defaults)" in line)
    assert "thesis" in header and "control points" in header
    assert "real-time factor" in text and "processing + export time (s)" in text
    assert "navgis finds" in text and "receiver's slowly wandering bias" in text
    from PIL import Image

    with Image.open(out / "demo.png") as im:  # two maps side by side
        assert im.width > 1.8 * im.height


def test_defaults_beat_the_thesis_on_the_demo_and_control_points_remove_the_gps_bias(demo_run):
    n, c, t = (demo_run.run(k).scores for k in ("navgis", "control", "thesis"))
    print({k: v for k, v in n.as_dict().items()})
    # the issue's bar for the defaults' column, on the map as its trajectory draws it. As placed on
    # the Earth every obstacle is also moved by the receiver's bias, 0.65 m here against the 0.25 m
    # a detection allows: which obstacles still fall within it is the bias's direction's luck (0.84,
    # then 0.68 after a front-end change that moved the map by millimetres), so it is no bar. The
    # control points' column, below, is the bar as placed: the same map, the bias taken out.
    assert n.aligned_obstacle_recall >= 0.95 and n.navigable_iou >= 0.9
    assert n.obstacle_recall < n.aligned_obstacle_recall
    # the receiver's bias (0.67 m on this drive) shifts every obstacle; without it, and with three
    # control points, the false obstacle area is within 2 m2
    assert n.aligned_false_obstacle_area_m2 <= 2.0 and c.false_obstacle_area_m2 <= 2.0
    assert c.georef_error_m < 0.1 < n.georef_error_m
    assert c.obstacle_recall >= 0.95 and c.navigable_iou >= 0.95
    # the thesis's column is the baseline every later change is measured against
    assert t.obstacle_recall < 0.5 and t.ate_local_m > 1.0 and t.false_obstacle_area_m2 > 10
    assert n.ate_local_m < 0.05


def _readme_block(name: str) -> str:
    return README.read_text().split(f"<!-- {name} -->")[1].split(f"<!-- /{name} -->")[0].strip()


def test_readme_demo_table_is_what_the_demo_prints(demo_run):
    from navgis.demo import markdown_table

    assert _readme_block("demo-scores") == markdown_table(demo_run, with_time=False)


def test_readme_demo_sentence_is_the_demos(demo_run):
    from navgis.demo import difference_line, georeference_note

    block = _readme_block("demo-summary")
    assert difference_line(demo_run) in block
    assert georeference_note(demo_run) in block


def _readme_speed() -> dict[str, float]:
    block = _readme_block("demo-summary")
    m = re.search(r"navgis's defaults in ([0-9.]+) s \(([0-9]+)× real time\), the thesis's preset in ([0-9.]+) s "
                  r"\(([0-9]+)×\), for ([0-9]+) s of survey", block)
    assert m, "the README states both times, their real-time factors and the survey's length"
    return dict(zip(("navgis", "navgis_x", "thesis", "thesis_x", "survey"), map(float, m.groups())))


def test_readme_demo_speed_is_consistent_and_meets_the_bar(demo_run):
    """What the README says of the demo's speed: the survey it timed is the demo's, each real-time
    factor is that survey's length over its time, and the defaults meet the brief's 20x. Not a
    timing of this run: times vary with the machine and its load (3x of an absolute time failed
    whenever benchmarks shared the cores); `make bench` compares them (the slow test below)."""
    r = _readme_speed()
    assert r["survey"] == round(demo_run.survey.duration_s)
    for k in ("navgis", "thesis"):  # the printed values are rounded: the factor within its rounding
        lo, hi = r["survey"] - 0.5, r["survey"] + 0.5
        assert lo / (r[k] + 0.005) - 0.5 <= r[f"{k}_x"] <= hi / (r[k] - 0.005) + 0.5, k
    assert r["navgis_x"] >= 20


@pytest.mark.slow
def test_readme_says_the_demo_speed_within_reason(demo_run):
    """Times vary from machine to machine: the README's must be within 3x of this run's (in
    `make bench`, which runs alone; in the suite it failed whenever other work shared the cores)."""
    said = _readme_speed()["navgis"]
    assert said / 3 < demo_run.run("navgis").seconds < 3 * said
