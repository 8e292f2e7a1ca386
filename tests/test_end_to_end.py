"""`navgis demo` end to end, and the baseline scores the README promises."""

import re
from pathlib import Path

import fiona
import pytest
from click.testing import CliRunner

from navgis.cli.main import cli
from validators import validate_gpkg, validate_kml

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    r = CliRunner().invoke(cli, ["demo", "-o", str(out)])
    assert r.exit_code == 0, r.output
    return out, r.output


def test_demo_writes_valid_kml_and_geopackage(demo_dir):
    out, text = demo_dir
    for name in ("demo.kml", "demo.kmz", "demo.gpkg", "demo.png", "demo.mcap", "demo.truth.json"):
        assert (out / name).exists(), name
        assert str(out / name) in text or name.endswith(("mcap", "json"))
    assert validate_kml((out / "demo.kml").read_bytes()) == []
    validate_gpkg(out / "demo.gpkg")
    for layer in ("obstacles", "navigable", "trajectory"):
        with fiona.open(out / "demo.gpkg", layer=layer) as src:
            assert src.crs.to_epsg() == 4326
            assert len(src) > 0
    assert "real time" in text


def _readme_scores() -> dict[str, float]:
    block = README.read_text().split("<!-- baseline-scores -->")[1]
    return {m.group(1): float(m.group(2)) for m in re.finditer(r"^\| `(\w+)` \| [^|]* \| ([-0-9.]+) \|", block, re.M)}


def test_readme_states_the_baseline_scores_of_the_demo(demo_dir):
    from navgis.evaluate import evaluate
    from navgis.sim.truth import SimTruth

    out, _ = demo_dir
    scores = evaluate(out / "demo.gpkg", SimTruth.load(out / "demo.truth.json")).as_dict()
    stated = _readme_scores()
    assert len(stated) >= 8
    for key, value in stated.items():
        assert scores[key] == pytest.approx(value, abs=6e-3), key


def test_better_example_config_beats_the_baseline_on_the_demo(demo_dir, tmp_path):
    """examples/better.toml (scan matching, grid terrain, automatic georeference) end to end."""
    from navgis.evaluate import evaluate
    from navgis.sim.truth import SimTruth

    out, _ = demo_dir
    better = Path(__file__).resolve().parents[1] / "examples" / "better.toml"
    r = CliRunner().invoke(cli, ["export", str(out / "demo.mcap"), "--config", str(better), "-o", str(tmp_path / "b.gpkg"),
                                 "-q"])
    assert r.exit_code == 0, r.output
    s = evaluate(tmp_path / "b.gpkg", SimTruth.load(out / "demo.truth.json")).as_dict()
    base = _readme_scores()
    print({k: v if v is None else round(v, 4) for k, v in s.items()})
    assert s["ate_local_m"] < 0.05 < base["ate_local_m"]
    assert s["georef_error_m"] < 1.5 and s["georef_error_m"] < base["georef_error_m"] / 2
    assert s["obstacle_recall"] > 0.9 and s["navigable_iou"] > 0.9 and s["phantom_people_area_m2"] < 1.0
    # with the GPS receiver's bias (0.7 m here) taken out, obstacles stay out of the navigable area
    assert s["aligned_obstacle_in_navigable"] < 0.01 < base["aligned_obstacle_in_navigable"]
    assert s["aligned_navigable_iou"] > 0.95
