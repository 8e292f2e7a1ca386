"""Control points for a whole campus (#20): points on one survey move every survey registered with it,
their residuals are reported and exported, and a point that does not say its survey is refused."""

import fiona
import numpy as np
import pytest

from navgis.campus import SurveyInput, build_campus
from navgis.campus_control import rigid_motion
from navgis.campus_export import export_campus
from navgis.config import ControlPointConfig, NavgisConfig
from navgis.errors import ConfigError, InputError
from navgis.evaluate import placement_error, placement_shift
from navgis.geometry.georef import local_to_lonlat, lonlat_to_local
from navgis.project import load_campus_project
from navgis.sim.simulate import SimOptions, simulate


def test_one_point_shifts_two_turn_and_points_together_only_shift():
    at = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 5.0]])
    c, s = np.cos(0.1), np.sin(0.1)
    to = at @ np.array([[c, -s], [s, c]]).T + [3.0, -2.0]
    r, t = rigid_motion(at, to)
    assert np.allclose(r @ at.T + t[:, None], to.T, atol=1e-9)
    r, t = rigid_motion(at[:1], to[:1])
    assert np.allclose(r, np.eye(2)) and np.allclose(t, to[0] - at[0])
    close = np.array([[0.0, 0.0], [0.3, 0.2]])          # 0.36 m apart: they say nothing of a turn
    r, _ = rigid_motion(close, close @ np.array([[c, -s], [s, c]]).T)
    assert np.allclose(r, np.eye(2))


@pytest.fixture(scope="module")
def drives():
    sa, ta = simulate(SimOptions(scene="plaza", seed=3, duration_s=40))
    sb, tb = simulate(SimOptions(scene="plaza", seed=4, duration_s=40, days_later=3))
    return (sa, ta), (sb, tb)


def _off_m(campus, truths) -> list[float]:
    """Each survey's median misplacement of its own true path (m), against the truth."""
    out = []
    for p, truth in zip(campus.surveys, truths):
        g = campus.georef
        at = lonlat_to_local(local_to_lonlat(truth.trajectory.xyz_m[::20, :2], truth.georef), g)
        out.append(float(np.median(np.hypot(*placement_shift(at, placement_error(p.run.trajectory, p.georef, truth, g)).T))))
    return out


def test_control_points_on_one_survey_place_the_whole_campus(drives, tmp_path):
    (sa, ta), (sb, tb) = drives
    items = [SurveyInput("mon", NavgisConfig(), survey=sa), SurveyInput("thu", NavgisConfig(), survey=sb)]
    by_gps = build_campus(items)
    # three places on mon's map, where they truly are (as if read off an orthophoto)
    mon = by_gps.surveys[0].run.trajectory
    pick = np.linspace(0, len(mon) - 1, 3).astype(int)
    true_xy, _ = ta.trajectory.interpolate(mon.stamp_ns[pick])
    ll = local_to_lonlat(true_xy[:, :2], ta.georef)
    points = [ControlPointConfig(name=f"corner {k}", survey="mon", x_m=float(x), y_m=float(y), lon_deg=float(lo),
                                 lat_deg=float(la))
              for k, ((x, y), (lo, la)) in enumerate(zip(mon.xyz_m[pick, :2], ll))]
    cfg = NavgisConfig().model_copy(update={"georef": NavgisConfig().georef.model_copy(update={"control_points": points})})
    pinned = build_campus([SurveyInput(it.name, cfg, survey=it.survey) for it in items])
    before, after = _off_m(by_gps, (ta, tb)), _off_m(pinned, (ta, tb))
    assert min(before) > 0.3                      # where GPS put them (the receiver's bias)
    assert max(after) < 0.1                       # both, the one registered onto mon too
    assert len(pinned.control_residuals_m) == 3 and max(pinned.control_residuals_m) < 0.1
    assert all("3 control points" in p.georef.method for p in pinned.surveys)
    # not a survey's own: neither is placed by hand, nor fitted to them alone
    assert [p.placed_by for p in pinned.surveys] == ["the reference", "registered onto mon"]
    # exported where they belong, each with its residual and its survey
    gpkg, = export_campus(pinned, cfg, [tmp_path / "campus.gpkg"])
    with fiona.open(gpkg, layer="control_points") as layer:
        rows = [f.properties for f in layer]
    assert [r["name"] for r in rows] == ["corner 0", "corner 1", "corner 2"] and {r["survey"] for r in rows} == {"mon"}
    assert np.allclose([r["residual_m"] for r in rows], pinned.control_residuals_m, atol=1e-3)


def test_a_campus_point_must_name_a_survey_it_has(drives, tmp_path):
    (sa, _), _ = drives
    wrong = ControlPointConfig(name="gate", survey="tue", x_m=0.0, y_m=0.0, lon_deg=-8.66, lat_deg=40.63)
    cfg = NavgisConfig().model_copy(update={"georef": NavgisConfig().georef.model_copy(update={"control_points": [wrong]})})
    with pytest.raises(InputError, match="'gate' names survey 'tue', which the campus does not have"):
        build_campus([SurveyInput("mon", cfg, survey=sa)])
    (tmp_path / "a.mcap").write_bytes(b"")
    (tmp_path / "campus.toml").write_text(
        'schema_version = 2\n[config.georef]\ncontrol_points = [{ name = "gate", x_m = 0.0, y_m = 0.0, lon_deg = -8.66, '
        'lat_deg = 40.63 }]\n[[surveys]]\npath = "a.mcap"\n')
    with pytest.raises(ConfigError, match="control point 'gate' names no survey"):
        load_campus_project(tmp_path / "campus.toml")


def test_a_csv_with_a_survey_column_gives_campus_points(tmp_path):
    from navgis.config import load_config
    from navgis.formats.control_points import read_control_points

    csv = tmp_path / "points.csv"
    csv.write_text("name,survey,x_m,y_m,lon_deg,lat_deg\ngate,mon,1.5,-2.0,-8.659,40.633\nbin,,3.0,4.0,-8.658,40.634\n")
    cfg = load_config(None, [f"georef.control_points={read_control_points(csv)}"])
    assert [(p.name, p.survey) for p in cfg.georef.control_points] == [("gate", "mon"), ("bin", "")]
    assert cfg.georef.control_points[0].x_m == 1.5


def test_the_cli_takes_campus_points_from_a_csv_and_says_their_residuals(tmp_path):
    from click.testing import CliRunner

    from navgis.cli.main import cli

    run = CliRunner()
    for name, seed in (("a", "3"), ("b", "4")):
        r = run.invoke(cli, ["simulate", "-o", str(tmp_path / f"{name}.mcap"), "--scene", "plaza", "--duration", "30",
                             "--seed", seed, "-q"])
        assert r.exit_code == 0, r.output
    bare = tmp_path / "bare.csv"
    bare.write_text("name,x_m,y_m,lon_deg,lat_deg\ngate,0.0,0.0,-8.6589,40.6330\n")
    args = ["export", str(tmp_path / "a.mcap"), str(tmp_path / "b.mcap"), "-o", str(tmp_path / "campus.gpkg")]
    r = run.invoke(cli, args + ["--control-points", str(bare)])
    assert r.exit_code != 0 and "control point 'gate' names no survey" in r.output and "Traceback" not in r.output
    named = tmp_path / "named.csv"
    named.write_text("name,survey,x_m,y_m,lon_deg,lat_deg\ngate,a,0.0,0.0,-8.6589,40.6330\n")
    r = run.invoke(cli, args + ["--control-points", str(named), "--save-project", str(tmp_path / "campus.toml")])
    assert r.exit_code == 0, r.output
    assert "control point gate on a: residual 0.000 m" in r.output     # one point: the campus shifted onto it
    assert load_campus_project(tmp_path / "campus.toml").config.georef.control_points[0].survey == "a"
    with fiona.open(tmp_path / "campus.gpkg", layer="control_points") as layer:
        assert [(f.properties["name"], f.properties["survey"]) for f in layer] == [("gate", "a")]
    # navgis info on the project: its surveys as the last build placed them, its point's residual
    r = run.invoke(cli, ["info", str(tmp_path / "campus.toml")])
    assert r.exit_code == 0, r.output
    assert "a: " in r.output and "run stored; placed by the reference" in r.output
    assert "placed by registered onto a" in r.output and "control point gate on a: residual 0.000 m" in r.output
    import json

    report = json.loads(run.invoke(cli, ["info", str(tmp_path / "campus.toml"), "--json"]).output)
    assert [s["name"] for s in report["surveys"]] == ["a", "b"] and all(s["stored"] for s in report["surveys"])
    assert report["control_points"][0]["residual_m"] == pytest.approx(0.0, abs=1e-3)
