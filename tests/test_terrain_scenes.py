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
    """Accumulate, label, (remove transients,) build polygons and export on the true trajectory."""
    cfg = load_config(None, [f"terrain.method={method}"])
    tr, a = truth.trajectory, cfg.accumulation
    cloud = pipeline.accumulate(survey.inclined, survey.rig.inclined, tr, a.min_range_m, a.max_range_m)
    labels = pipeline.terrain(cloud, cfg)
    if method == "grid":
        labels = pipeline.without_transients(cloud, labels, survey, tr, cfg)
        layers = pipeline.build_layers(cloud, labels, cfg.polygons, cfg.vehicle.width_m / 2, tr.xyz_m[:, :2])
    else:
        layers = pipeline.build_layers(cloud, labels, cfg.polygons)
    pipeline.export(pipeline.Result(tr, cloud, labels, layers, truth.georef, cfg, "truth"), survey, [out])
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
