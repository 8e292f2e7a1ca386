"""Georeferencing: proper projections, exact manual transforms, and the thesis formulas' shear."""

import numpy as np
import pytest
from pyproj import Geod

from navgis.config import GeorefConfig
from navgis.geometry.georef import (baseline_georeference, local_to_lonlat, local_to_projected, lonlat_to_local,
                                    projected_to_local)
from navgis.model import Georeference, GpsFixes, Trajectory

AVEIRO = (40.63314, -8.65937)
GEOD = Geod(ellps="WGS84")


def test_round_trip_is_sub_millimetre_over_two_kilometres():
    g = Georeference(*AVEIRO, gamma_deg=37.0, offset_e_m=5.0, offset_n_m=-3.0)
    rng = np.random.default_rng(0)
    xy = rng.uniform(-1000, 1000, (1000, 2))
    back = lonlat_to_local(local_to_lonlat(xy, g), g)
    assert np.abs(back - xy).max() < 1e-6


def test_distances_are_true_on_the_ellipsoid():
    g = Georeference(*AVEIRO)
    a, b = local_to_lonlat(np.array([[0.0, 0.0], [800.0, 600.0]]), g)
    _, _, dist = GEOD.inv(a[0], a[1], b[0], b[1])
    assert dist == pytest.approx(1000.0, abs=0.01)  # scale 1 tangent plane: 1 cm in 1 km


def test_gamma_and_offset_move_points_exactly():
    g = Georeference(*AVEIRO, gamma_deg=90.0, offset_e_m=10.0, offset_n_m=20.0)
    en = local_to_projected(np.array([[1.0, 0.0], [0.0, 2.0]]), g)
    assert en == pytest.approx(np.array([[10.0, 21.0], [8.0, 20.0]]))  # x -> north, y -> west
    assert projected_to_local(en, g) == pytest.approx(np.array([[1.0, 0.0], [0.0, 2.0]]))
    # and a point 100 m along local x lies due north of the origin's projection
    o, p = local_to_lonlat(np.array([[0.0, 0.0], [100.0, 0.0]]), g)
    az, _, dist = GEOD.inv(o[0], o[1], p[0], p[1])
    assert az == pytest.approx(0.0, abs=1e-3) and dist == pytest.approx(100.0, abs=1e-4)


def thesis_eq_5_1_to_5_3(x_east, y_north, lat0_deg, lon0_deg):
    """The thesis's formulas (kept as a reference only): a spherical Earth, and the absolute
    longitude divided by cos of each point's latitude."""
    r = 6371000.0
    lat = lat0_deg + np.rad2deg(y_north / r)
    lon = (lon0_deg + np.rad2deg(x_east / r)) / np.cos(np.deg2rad(lat)) * np.cos(np.deg2rad(lat0_deg))
    return lon, lat


def test_thesis_formulas_shear_the_map_and_ours_do_not():
    lat0, lon0 = AVEIRO
    g = Georeference(lat0, lon0)
    square = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 100.0]])
    lon, lat = thesis_eq_5_1_to_5_3(square[:, 0], square[:, 1], lat0, lon0)
    # 100 m north, the thesis moves the point east by lon0 * (cos(lat0)/cos(lat) - 1): an east shift
    # that grows with |longitude| and with the northing, i.e. a shear
    az, _, _ = GEOD.inv(lon[0], lat[0], lon[2], lat[2])
    assert abs(az) > 0.5  # no longer due north
    ours = local_to_lonlat(square, g)
    az_ours, _, d_ours = GEOD.inv(ours[0, 0], ours[0, 1], ours[2, 0], ours[2, 1])
    assert abs(az_ours) < 1e-6 and d_ours == pytest.approx(100.0, abs=1e-4)


def _gps_along(traj: Trajectory, g: Georeference) -> GpsFixes:
    idx = np.arange(0, len(traj), 40)
    ll = local_to_lonlat(traj.xyz_m[idx, :2], g)
    n = len(idx)
    return GpsFixes(traj.stamp_ns[idx], ll[:, 1], ll[:, 0], np.zeros(n), np.ones(n), np.ones(n), np.full(n, 9))


def test_baseline_recovers_gamma_from_clean_gps():
    t = np.arange(0, 60 * 40) * 25_000_000
    x = np.arange(len(t)) * 0.025
    traj = Trajectory.planar(t, x, 0.1 * x, np.full(len(t), np.arctan(0.1)))
    truth = Georeference(*AVEIRO, gamma_deg=23.0, offset_e_m=4.0, offset_n_m=-2.0)
    est = baseline_georeference(traj, _gps_along(traj, truth), GeorefConfig())
    assert est.gamma_deg == pytest.approx(23.0, abs=1e-3)
    moved = lonlat_to_local(local_to_lonlat(traj.xyz_m[:, :2], est), truth)
    assert np.abs(moved - traj.xyz_m[:, :2]).max() < 0.01
    manual = baseline_georeference(traj, _gps_along(traj, truth), GeorefConfig(gamma_deg=10.0))
    assert manual.gamma_deg == 10.0 and "configured" in manual.method


def test_baseline_without_gps_says_how_to_georeference():
    from navgis.errors import InputError

    traj = Trajectory.planar(np.array([0, 1]), np.zeros(2), np.zeros(2), np.zeros(2))
    with pytest.raises(InputError, match="gamma_deg"):
        baseline_georeference(traj, GpsFixes.empty(), GeorefConfig())


def test_survey_without_gps_says_how_to_place_it_and_manual_placement_works(short_sim):
    from dataclasses import replace

    from navgis import pipeline
    from navgis.config import load_config
    from navgis.errors import InputError
    from navgis.model import NmeaLog

    survey, _ = short_sim
    blind = replace(survey, nmea=NmeaLog(np.zeros(0, np.int64), ()), gps=GpsFixes.empty())
    with pytest.raises(InputError, match="georef.origin_lat_deg"):
        pipeline.run(blind, load_config(None, []))
    r = pipeline.run(blind, load_config(None, ["georef.method=manual", "georef.origin_lat_deg=40.63",
                                               "georef.origin_lon_deg=-8.66", "georef.gamma_deg=90"]))
    o, p = local_to_lonlat(np.array([[0.0, 0.0], [100.0, 0.0]]), r.georef)
    assert o == pytest.approx([-8.66, 40.63])
    az, _, d = GEOD.inv(o[0], o[1], p[0], p[1])
    assert az == pytest.approx(0.0, abs=1e-3) and d == pytest.approx(100.0, abs=1e-3)  # local x points north


def test_control_points_place_the_map_when_no_gps_fix_is_usable(short_sim, short_result):
    """Two points or more need no GPS: a quality threshold no fix meets used to stop the georeference."""
    from pyproj import Geod

    from navgis import pipeline
    from navgis.config import NavgisConfig
    from navgis.errors import InputError
    from navgis.geometry.georef import local_to_lonlat

    survey, truth = short_sim
    est = short_result.trajectory
    pts = []
    for k in np.linspace(0, len(est) - 1, 3).astype(int):
        true_xy, _ = truth.trajectory.interpolate(est.stamp_ns[k:k + 1])
        lon, lat = local_to_lonlat(true_xy[:, :2], truth.georef)[0]
        pts.append({"name": f"p{k}", "x_m": float(est.xyz_m[k, 0]), "y_m": float(est.xyz_m[k, 1]),
                    "lon_deg": float(lon), "lat_deg": float(lat)})
    usable = NavgisConfig.model_validate({"georef": {"control_points": pts}})
    none_usable = NavgisConfig.model_validate({"georef": {"control_points": pts, "min_fix_quality": 5}})
    said = []
    g1 = pipeline.georeference(est, survey, usable)
    g2 = pipeline.georeference(est, survey, none_usable, said.append)
    a, b = local_to_lonlat(est.xyz_m[:, :2], g1), local_to_lonlat(est.xyz_m[:, :2], g2)
    assert np.max(Geod(ellps="WGS84").inv(a[:, 0], a[:, 1], b[:, 0], b[:, 1])[2]) < 1e-6
    assert any("control points place the map alone" in s for s in said)
    one = NavgisConfig.model_validate({"georef": {"control_points": pts[:1], "min_fix_quality": 5}})
    with pytest.raises(InputError, match="quality >= 5"):
        pipeline.georeference(est, survey, one)
