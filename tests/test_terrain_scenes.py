"""The README's terrain table, recomputed: the terrain stage alone (on the true trajectory and
georeference, so localisation and GPS errors are out), `ransac` (the thesis) against `grid`.
Slow: three full surveys; run by `make bench`."""

import re
from pathlib import Path

import pytest

from navgis import pipeline
from navgis.config import load_config
from navgis.evaluate import evaluate
from navgis.sim.simulate import SimOptions, simulate

README = Path(__file__).resolve().parents[1] / "README.md"


def terrain_scores(survey, truth, method: str, out: Path):
    """The pipeline's terrain stages on the true trajectory, exported with the true georeference."""
    thesis = ["polygons.hull=convex"] if method == "ransac" else []  # the thesis drew convex hulls
    cfg = load_config(None, [f"terrain.method={method}", *thesis])
    cloud, labels, layers = pipeline.map_terrain(survey, truth.trajectory, cfg)
    result = pipeline.Result(truth.trajectory, cloud, labels, layers, truth.georef, cfg, "truth")
    pipeline.export(result, survey, [out])
    return evaluate(out, truth)


def _table() -> dict[tuple[str, str], list[float]]:
    text = README.read_text()
    block = text[text.index("<!-- terrain-table -->"):text.index("<!-- /terrain-table -->")]
    return {(m.group(1), m.group(2)): [float(v) for v in re.findall(r"[0-9.]+", m.group(3))]
            for m in re.finditer(r"^\| (plaza|ramp|open) \| (ransac|grid)[^|]*\| (.+) \|$", block, re.M)}


@pytest.mark.slow
@pytest.mark.parametrize("scene", ["plaza", "ramp", "open"])
def test_terrain_scores_per_scene_match_the_readme(scene, tmp_path):
    survey, truth = simulate(SimOptions(scene=scene))
    table = _table()
    for method in ("ransac", "grid"):
        s = terrain_scores(survey, truth, method, tmp_path / f"{method}.gpkg")
        got = [s.obstacle_recall, s.obstacle_in_navigable, s.navigable_iou, s.false_obstacle_area_m2, s.phantom_people_area_m2]
        assert got == pytest.approx(table[(scene, method)], abs=0.051), method
