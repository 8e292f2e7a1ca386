"""Control points, output CRSs, rasters, LAZ and project files: known transforms, files read back."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from navgis.config import ControlPointConfig, load_config
from navgis.errors import InputError
from navgis.geometry.control_points import control_point_residuals, fit_control_points
from navgis.geometry.georef import local_to_lonlat, local_to_projected
from navgis.model import Georeference

TRUE = Georeference(40.63314, -8.65937, 23.5, 4.2, -7.9, 1.0, "truth")
LOCAL = np.array([[0.0, 0.0], [35.0, 4.0], [12.0, 28.0], [-6.0, 15.0]])


def _points(g: Georeference, local: np.ndarray = LOCAL) -> list[ControlPointConfig]:
    ll = local_to_lonlat(local, g)
    return [ControlPointConfig(name=f"p{k}", x_m=x, y_m=y, lon_deg=lon, lat_deg=lat)
            for k, ((x, y), (lon, lat)) in enumerate(zip(local, ll))]


def test_a_rigid_fit_recovers_a_known_transform_exactly():
    prior = Georeference(40.63314, -8.65937, 0.0, 0.0, 0.0, 1.0, "a wrong first guess")
    g = fit_control_points(_points(TRUE), prior, "rigid")
    assert g.gamma_deg == pytest.approx(23.5, abs=1e-7)
    assert (g.offset_e_m, g.offset_n_m) == pytest.approx((4.2, -7.9), abs=1e-6)
    assert g.scale == 1.0 and g.rmse_m < 1e-6
    assert control_point_residuals(_points(TRUE), g).max() < 1e-6


def test_a_similarity_fit_finds_the_orthophotos_scale_and_reports_residuals():
    stretched = Georeference(40.63314, -8.65937, -12.0, 1.0, 2.0, 1.004, "orthophoto 0.4 % large")
    pts = _points(stretched)
    g = fit_control_points(pts, None, "similarity")
    assert g.scale == pytest.approx(1.004, abs=1e-7) and g.rmse_m < 1e-5
    rigid = fit_control_points(pts, None, "rigid")
    res = control_point_residuals(pts, rigid)
    assert rigid.scale == 1.0 and 0.01 < res.max() < 0.2  # a rigid fit cannot absorb 0.4 % over 40 m
    # a point read off wrongly by 3 m shows up in its own residual
    bad = pts[:3] + [pts[3].model_copy(update={"lon_deg": pts[3].lon_deg + 3.0 / 84_500})]
    res = control_point_residuals(bad, fit_control_points(bad, None, "rigid"))
    assert int(np.argmax(res)) == 3 and res[3] > 1.5


def test_one_control_point_moves_the_map_and_keeps_the_rotation():
    prior = Georeference(40.63314, -8.65937, 23.5, 0.0, 0.0)
    g = fit_control_points(_points(TRUE)[:1], prior)
    assert g.gamma_deg == 23.5 and (g.offset_e_m, g.offset_n_m) == pytest.approx((4.2, -7.9), abs=1e-6)
    with pytest.raises(InputError, match="one point gives a position but no rotation"):
        fit_control_points(_points(TRUE)[:1], None)
    with pytest.raises(InputError, match="less than 1 m apart"):
        fit_control_points(_points(TRUE, np.array([[0.0, 0.0], [0.2, 0.1]])), None)


def test_manual_gamma_offset_and_control_points_move_the_export_as_specified(short_sim, tmp_path):
    import fiona

    from navgis import pipeline

    survey, truth = short_sim
    base = pipeline.run(survey, load_config(None, ["georef.method=manual", "georef.origin_lat_deg=40.63314",
                                                   "georef.origin_lon_deg=-8.65937", "georef.gamma_deg=10.0"]))
    moved = pipeline.georeference(base.trajectory, survey, load_config(None, [
        "georef.method=manual", "georef.origin_lat_deg=40.63314", "georef.origin_lon_deg=-8.65937",
        "georef.gamma_deg=10.0", "georef.offset_e_m=2.5", "georef.offset_n_m=-1.0"]))
    xy = base.trajectory.xyz_m[:, :2]
    assert np.abs(local_to_projected(xy, moved) - local_to_projected(xy, base.georef) - [2.5, -1.0]).max() < 1e-9
    # control points taken from the true georeference put the dead-reckoned map on it, wherever GPS said
    pts = _points(truth.georef, xy[[0, len(xy) // 3, 2 * len(xy) // 3]])
    cfg = load_config(None, ["georef.control_points=" + "[" + ", ".join(
        f"{{ name = '{p.name}', x_m = {p.x_m!r}, y_m = {p.y_m!r}, lon_deg = {p.lon_deg!r}, lat_deg = {p.lat_deg!r} }}"
        for p in pts) + "]"])
    result = pipeline.run(survey, cfg)
    assert result.georef.method.startswith("control points: rigid fit to 3")
    assert result.georef.rmse_m < 1e-6
    pipeline.export(result, survey, [tmp_path / "cp.gpkg", tmp_path / "cp.kml"])
    with fiona.open(tmp_path / "cp.gpkg", layer="control_points") as src:
        feats = list(src)
    assert [f.properties["name"] for f in feats] == ["p0", "p1", "p2"]
    assert max(f.properties["residual_m"] for f in feats) < 1e-3
    from validators import validate_gpkg, validate_kml

    kml = (tmp_path / "cp.kml").read_bytes()
    assert validate_kml(kml) == [] and kml.count(b"<name>p1</name>") == 1
    assert "error" not in validate_gpkg(tmp_path / "cp.gpkg").lower()


def test_gpkg_in_a_projected_crs_and_rasters_and_laz_read_back(short_result, short_sim, tmp_path):
    import fiona
    import laspy
    import rasterio
    from pyproj import Transformer

    from navgis import pipeline

    survey, _ = short_sim
    cfg = load_config(None, ["export.crs=utm"])
    result = pipeline.Result(**{**short_result.__dict__, "config": cfg})
    pipeline.export(result, survey, [tmp_path / "m.gpkg", tmp_path / "w.gpkg", tmp_path / "m.tif", tmp_path / "m.laz"])
    pipeline.export(short_result, survey, [tmp_path / "w.gpkg"])
    with fiona.open(tmp_path / "m.gpkg", layer="trajectory") as utm, fiona.open(tmp_path / "w.gpkg", layer="trajectory") as wgs:
        assert utm.crs.to_epsg() == 32629 and wgs.crs.to_epsg() == 4326
        e, n = np.array(next(iter(utm)).geometry["coordinates"]).T
        lon, lat = np.array(next(iter(wgs)).geometry["coordinates"]).T
    e2, n2 = Transformer.from_crs(4326, 32629, always_xy=True).transform(lon, lat)
    assert np.abs(e - e2).max() < 0.02 and np.abs(n - n2).max() < 0.02  # the same line, 7-decimal rounding aside
    with rasterio.open(tmp_path / "m.tif") as r, rasterio.open(tmp_path / "m-height.tif") as h:
        assert r.crs.to_epsg() == 32629 and r.res == (0.1, 0.1) and r.count == 1
        assert h.crs == r.crs and h.transform == r.transform and h.count == 2
        cls, z = r.read(1), h.read(1)
        # halfway along, the car stands on ground the inclined laser saw a moment before: navigable
        mid = short_result.trajectory.xyz_m[len(short_result.trajectory) // 2:][:1, :2]
        lon0, lat0 = local_to_lonlat(mid, short_result.georef)[0]
        e0, n0 = Transformer.from_crs(4326, 32629, always_xy=True).transform(lon0, lat0)
        row, col = r.index(e0, n0)
        assert set(np.unique(cls)) <= {0, 1, 2, 3, 4} and (cls == 2).sum() > 50 and (cls == 1).sum() > 1000
        assert (cls[max(0, row - 3):row + 4, max(0, col - 3):col + 4] == 1).any()
        assert np.nanmedian(np.abs(z[cls == 1])) < 0.1  # navigable ground is at ground level
    las = laspy.read(tmp_path / "m.laz")
    assert las.header.parse_crs().to_epsg() == 32629 and len(las.points) == len(short_result.cloud)
    assert set(np.unique(las.classification)) <= {0, 2, 64, 65, 66, 67} and (las.classification == 2).mean() > 0.5


def test_laz_is_valid_las_14_with_gps_time_wkt1_and_classes_that_mean_what_they_say(short_result, short_sim, tmp_path):
    """Each point one return of one; GPS time as the header says (adjusted standard: GPS seconds
    minus 1e9, leap seconds in); the CRS as WKT1; obstacles, drop-offs and people in the user
    classes (64-66), named in a VLR, not as 'unclassified' (1) or 'low noise' (7)."""
    import datetime

    import laspy
    from pyproj import CRS

    from navgis import pipeline
    from navgis.model import TerrainClass
    from validators import las14_problems

    survey, _ = short_sim
    pipeline.export(short_result, survey, [tmp_path / "m.laz"])
    assert las14_problems(tmp_path / "m.laz") == []
    las = laspy.read(tmp_path / "m.laz")
    assert las.header.global_encoding.gps_time_type == laspy.header.GpsTimeType.STANDARD
    # the first point's time, back to UTC: GPS runs 18 s ahead of UTC since 2017
    first = float(las.gps_time[0]) + 1e9 + 315_964_800 - 18
    stamp_s = short_result.cloud.stamp_ns[0] * 1e-9
    assert first == pytest.approx(stamp_s, abs=1e-3)
    assert datetime.datetime.fromtimestamp(first, datetime.timezone.utc).year >= 2017
    wkt = next(v for v in las.header.vlrs if v.record_id == 2112).string
    assert wkt.startswith("PROJCS[") and CRS.from_wkt(wkt).to_epsg() == 32629
    labels = short_result.labels.labels
    expect = {int(TerrainClass.GROUND): 2, int(TerrainClass.OBSTACLE): 64, int(TerrainClass.NEGATIVE): 65}
    for ours, asprs in expect.items():
        if (labels == ours).any():
            assert (np.asarray(las.classification)[labels == ours] == asprs).all()
    assert (np.asarray(las.classification) == 64).sum() > 0 and not np.isin(las.classification, [1, 7]).any()
    names = next(v for v in las.header.vlrs if v.user_id == "navgis").record_data.decode()
    assert "64 obstacle" in names and "65 negative obstacle" in names


def test_a_bad_crs_is_named(short_result, short_sim, tmp_path):
    from navgis import pipeline

    result = pipeline.Result(**{**short_result.__dict__, "config": load_config(None, ["export.crs=EPSG:99999"])})
    with pytest.raises(InputError, match="export.crs = 'EPSG:99999': not a CRS pyproj knows"):
        pipeline.export(result, short_sim[0], [tmp_path / "x.gpkg"])
    assert not (tmp_path / "x.gpkg").exists()


def test_a_project_round_trips_and_exports_what_the_cli_exports(short_survey_file, tmp_path):
    from navgis.project import load_project, save_project

    cfg = load_config(None, ["georef.gamma_deg=12.5", "georef.offset_e_m=1.0", "polygons.hull=concave"])
    p = save_project(tmp_path / "survey.navgis.toml", short_survey_file, cfg)
    proj = load_project(p)
    assert proj.survey == short_survey_file.resolve() and proj.config == cfg
    run = lambda *a: subprocess.run([sys.executable, "-m", "navgis", "export", *a], capture_output=True, text=True)  # noqa: E731
    r1 = run("--project", str(p), "-o", str(tmp_path / "a.kml"))
    r2 = run(str(short_survey_file), "--set", "georef.gamma_deg=12.5", "--set", "georef.offset_e_m=1.0",
             "--set", "polygons.hull=concave", "-o", str(tmp_path / "b.kml"))
    assert r1.returncode == 0 and r2.returncode == 0, r1.stderr + r2.stderr
    assert (tmp_path / "a.kml").read_bytes() == (tmp_path / "b.kml").read_bytes()
    # a project whose survey moved says so, and names both
    text = p.read_text()
    (tmp_path / "moved.navgis.toml").write_text(text.replace('survey = "', 'survey = "gone/'))
    r3 = run("--project", str(tmp_path / "moved.navgis.toml"), "-o", str(tmp_path / "c.kml"))
    assert r3.returncode == 1 and "moved.navgis.toml: its survey" in r3.stderr and "is not there any more" in r3.stderr
    (tmp_path / "future.navgis.toml").write_text(text.replace("schema_version = 1", "schema_version = 7"))
    r4 = run("--project", str(tmp_path / "future.navgis.toml"), "-o", str(tmp_path / "d.kml"))
    assert r4.returncode == 1 and "schema_version 7; this navgis reads version 1" in r4.stderr


def test_control_points_from_csv(short_survey_file, tmp_path):
    from navgis.formats.control_points import read_control_points

    csv = tmp_path / "cp.csv"
    csv.write_text("name,x_m,y_m,lon_deg,lat_deg\nlamp,0,0,-8.6594,40.6331\nbench,30,5,-8.6591,40.6333\n")
    cfg = load_config(None, ["georef.control_points=" + read_control_points(csv)])
    assert [p.name for p in cfg.georef.control_points] == ["lamp", "bench"]
    csv.write_text("name,x_m,y_m,lon_deg,lat_deg\nlamp,0,zero,-8.6594,40.6331\n")
    with pytest.raises(InputError, match="cp.csv, line 2: .* must be numbers"):
        read_control_points(csv)
    csv.write_text("x,y\n1,2\n")
    with pytest.raises(InputError, match="expected a header row with columns name,x_m,y_m,lon_deg,lat_deg"):
        read_control_points(csv)


def test_control_points_put_the_exported_obstacles_within_half_a_metre_of_the_truth(short_sim, tmp_path):
    """A user clicks three places in the survey and where they are on an orthophoto (here: the
    simulator's truth); the obstacles then land where they are, which GPS alone cannot do."""
    from navgis import pipeline
    from navgis.evaluate import evaluate

    survey, truth = short_sim
    first = pipeline.run(survey, load_config(None, ["localisation.method=scan-matching", "terrain.method=grid"]))
    est, tt = first.trajectory, truth.trajectory
    picks = np.linspace(0, len(est) - 1, 3).astype(int)
    true_xy, _ = tt.interpolate(est.stamp_ns[picks])
    pts = _points(truth.georef, true_xy[:, :2])
    pts = [p.model_copy(update={"x_m": float(x), "y_m": float(y)}) for p, (x, y) in zip(pts, est.xyz_m[picks, :2])]
    sets = ["localisation.method=scan-matching", "terrain.method=grid", "georef.control_points=[" + ", ".join(
        f"{{ x_m = {p.x_m!r}, y_m = {p.y_m!r}, lon_deg = {p.lon_deg!r}, lat_deg = {p.lat_deg!r} }}" for p in pts) + "]"]
    scores = {}
    for name, cfg in (("gps", load_config(None, sets[:2] + ["georef.method=auto"])), ("control", load_config(None, sets))):
        result = pipeline.run(survey, cfg)
        pipeline.export(result, survey, [tmp_path / f"{name}.gpkg"])
        scores[name] = evaluate(tmp_path / f"{name}.gpkg", truth)
    cp = scores["control"]
    assert cp.georef_error_m < 0.1 and cp.ate_m < 0.1
    assert cp.obstacle_recall >= 0.95                      # every observed obstacle within 0.25 m of where it is
    assert scores["gps"].georef_error_m > 3 * cp.georef_error_m


def test_control_points_out_of_range_name_the_csv_line(tmp_path):
    from navgis.errors import InputError
    from navgis.formats.control_points import read_control_points

    p = tmp_path / "cp.csv"
    p.write_text("name,x_m,y_m,lon_deg,lat_deg\na,1,2,-8.65,40.63\nb,3,4,-8.65,440.63\n")
    with pytest.raises(InputError, match=r"cp.csv, line 3: lon_deg, lat_deg = -8.65, 440.63: expected degrees"):
        read_control_points(p)
