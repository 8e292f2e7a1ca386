"""The README's per-scene baseline table, recomputed (slow: three full surveys; run by `make bench`)."""

import re
from pathlib import Path

import pytest

from navgis import pipeline
from navgis.config import load_config
from navgis.evaluate import evaluate
from navgis.sim.simulate import SimOptions, simulate

README = Path(__file__).resolve().parents[1] / "README.md"


def _table() -> dict[str, list[float]]:
    rows = {}
    text = README.read_text()
    section = text[text.index("The same baseline on the other scenes"):]
    section = section[:section.index("\n\n", section.index("| scene"))]
    for m in re.finditer(r"^\| (plaza|ramp|open) \| (.+) \|$", section, re.M):
        rows[m.group(1)] = [float(v) for v in re.findall(r"[0-9.]+", m.group(2))]
    return rows


@pytest.mark.slow
@pytest.mark.parametrize("scene", ["plaza", "ramp", "open"])
def test_baseline_scores_per_scene_match_the_readme(scene, tmp_path):
    survey, truth = simulate(SimOptions(scene=scene))
    result = pipeline.run(survey, load_config(preset="thesis"))   # the table is the thesis's baseline
    pipeline.export(result, survey, [tmp_path / "r.gpkg"])
    s = evaluate(tmp_path / "r.gpkg", truth)
    got = [s.ate_m, s.georef_error_m, s.obstacle_recall, s.aligned_obstacle_recall, s.obstacle_in_navigable,
           s.navigable_iou, s.aligned_navigable_iou, s.false_obstacle_area_m2]
    stated = _table()[scene]
    assert got == pytest.approx(stated, abs=0.051)
