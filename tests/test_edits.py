"""Hand edits: an area marked obstacle, navigable or unknown changes the exported map exactly inside its
polygon, is kept in lon/lat (so it stays on the ground when the survey is processed again), and travels
in the project to the CLI."""

from __future__ import annotations

from dataclasses import replace

import fiona
import numpy as np
import pytest
import shapely
from click.testing import CliRunner
from shapely.geometry import Polygon, shape

from navgis import pipeline
from navgis.cli.main import cli
from navgis.config import NavgisConfig, load_config
from navgis.errors import ConfigError
from navgis.geometry.edits import apply_edits, edit_polygon
from navgis.geometry.georef import local_to_lonlat


def _square(result, half_m=1.5):
    x0, y0, x1, y1 = result.layers.navigable.bounds
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    sq = np.array([[cx - half_m, cy - half_m], [cx + half_m, cy - half_m], [cx + half_m, cy + half_m], [cx - half_m, cy + half_m]])
    return sq, local_to_lonlat(sq, result.georef).tolist()


def _with_edits(config, edits):
    return NavgisConfig.model_validate({**config.model_dump(), "edits": {"polygons": edits}})


@pytest.mark.parametrize("kind", ["obstacle", "navigable", "unknown"])
def test_an_edit_changes_the_layers_exactly_inside_its_polygon(short_result, kind):
    r = short_result
    sq, ll = _square(r)
    cfg = _with_edits(r.config, [{"kind": kind, "lonlat": ll}])
    area = edit_polygon(cfg.edits.polygons[0], r.georef)
    assert shapely.symmetric_difference(area, Polygon(sq)).area < 1e-6       # lon/lat there and back: sub-millimetre
    before, after = r.layers, apply_edits(r.layers, list(cfg.edits.polygons), r.georef)
    obstacles = lambda layers: shapely.unary_union([o.polygon for o in layers.obstacles])  # noqa: E731
    for get in (lambda m: m.navigable, lambda m: m.unknown, obstacles):
        changed = shapely.symmetric_difference(get(before), get(after))
        assert shapely.difference(changed, area.buffer(1e-6)).area < 1e-6  # nothing changes outside it
    inside = {"obstacle": obstacles(after), "navigable": after.navigable, "unknown": after.unknown}
    assert inside[kind].intersection(area).area == pytest.approx(area.area, rel=1e-6)  # all of it is what it says
    for other, layer in inside.items():
        if other != kind:
            assert layer.intersection(area).area < 1e-6                       # and nothing else


def test_edits_travel_in_the_project_survive_reprocessing_and_are_their_own_layer(short_result, short_survey_file, tmp_path):
    from navgis.project import save_project

    r = short_result
    _, ll = _square(r)
    edits = [{"kind": "obstacle", "lonlat": ll, "reason": "works: fenced off", "date": "2026-12-18"}]
    cfg = _with_edits(r.config, edits)
    project = save_project(tmp_path / "p.toml", short_survey_file, cfg)
    runner = CliRunner()
    out = tmp_path / "edited.gpkg"
    res = runner.invoke(cli, ["export", "--project", str(project), "-o", str(out), "-o", str(tmp_path / "e.kml"), "-q"])
    assert res.exit_code == 0, res.output
    (e,) = list(fiona.open(out, layer="edits"))
    assert e["properties"]["kind"] == "obstacle" and e["properties"]["reason"] == "works: fenced off"
    drawn = Polygon(ll)
    assert shapely.symmetric_difference(shape(e["geometry"]), drawn).area < 0.01 * drawn.area  # as drawn, to 1e-7°
    navigable = shapely.unary_union([shape(f["geometry"]) for f in fiona.open(out, layer="navigable")])
    obstacles = [shape(f["geometry"]) for f in fiona.open(out, layer="obstacles")]
    assert navigable.intersection(drawn).area < 0.01 * drawn.area  # slivers of the 1e-7° rounding
    assert any(o.intersection(drawn).area > 0.99 * drawn.area for o in obstacles)
    assert "Hand edits" in (tmp_path / "e.kml").read_text() and "works: fenced off" in (tmp_path / "e.kml").read_text()
    # processed again another way (dead reckoning: another local frame), the edit is still on the same ground
    res = runner.invoke(cli, ["export", "--project", str(project), "--set", "localisation.method=dead-reckoning",
                              "-o", str(tmp_path / "dr.gpkg"), "-q"])
    assert res.exit_code == 0, res.output
    obstacles = [shape(f["geometry"]) for f in fiona.open(tmp_path / "dr.gpkg", layer="obstacles")]
    assert any(o.intersection(drawn).area > 0.99 * drawn.area for o in obstacles)


def test_a_project_without_edits_exports_an_empty_edits_layer(short_result, short_sim, tmp_path):
    survey, _ = short_sim
    (p,) = pipeline.export(short_result, survey, [tmp_path / "plain.gpkg"])
    assert "edits" in fiona.listlayers(p) and len(fiona.open(p, layer="edits")) == 0


@pytest.mark.parametrize("value, says", [
    ('[{kind = "tree", lonlat = [[0, 0], [1, 0], [1, 1]]}]', "kind"),
    ('[{kind = "obstacle", lonlat = [[0, 0], [1, 0]]}]', "lonlat"),
    ('[{kind = "obstacle", lonlat = [[0, 0], [1, 0], [200, 95]]}]', "lon, lat"),
])
def test_a_bad_edit_is_refused_in_one_line(value, says):
    with pytest.raises(ConfigError, match=says):
        load_config(None, [f"edits.polygons={value}"])


@pytest.mark.parametrize("kind", ["obstacle", "navigable", "unknown"])
def test_an_edit_relabels_the_exported_cloud_exactly_inside_its_polygon(short_result, short_sim, tmp_path, kind):
    import laspy

    from navgis.model.cloud import TerrainClass

    r = short_result
    survey, _ = short_sim
    sq, ll = _square(r, half_m=3.0)
    edited = replace(r, config=_with_edits(r.config, [{"kind": kind, "lonlat": ll}]))
    plain = laspy.read(pipeline.export(r, survey, [tmp_path / "plain.laz"])[0])
    laz = laspy.read(pipeline.export(edited, survey, [tmp_path / "edited.laz"])[0])
    xy = r.cloud.xyz_m[:, :2]
    inside = shapely.contains_xy(Polygon(sq), xy[:, 0], xy[:, 1])
    assert inside.sum() > 100
    np.testing.assert_array_equal(np.asarray(laz.classification)[~inside], np.asarray(plain.classification)[~inside])
    from navgis.export.rasters import ASPRS as code_of   # the writer's own class codes

    codes = np.asarray(plain.classification)
    rule = {"obstacle": {TerrainClass.GROUND: TerrainClass.OBSTACLE},
            "navigable": {TerrainClass.OBSTACLE: TerrainClass.GROUND, TerrainClass.NEGATIVE: TerrainClass.GROUND},
            "unknown": {c: TerrainClass.UNKNOWN for c in TerrainClass}}[kind]
    want = np.array([rule.get(TerrainClass(c), TerrainClass(c)) for c in r.labels.labels[inside]])
    np.testing.assert_array_equal(np.asarray(laz.classification)[inside], [code_of[c] for c in want])
    assert (np.asarray(laz.classification)[inside] != codes[inside]).any()   # the edit changed something
