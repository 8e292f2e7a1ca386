"""Automatic georeferencing: a robust fit to GPS (a first version; see the georeferencing issue)."""

import numpy as np
import pytest

from navgis.geometry.align import align_to_gps
from navgis.geometry.georef import local_to_lonlat, lonlat_to_local
from navgis.model import GpsFixes
from navgis.sim.simulate import SimOptions, simulate


@pytest.fixture(scope="module")
def plaza():
    return simulate(SimOptions(scene="plaza", seed=0))


def test_fit_to_clean_gps_is_exact(plaza):
    survey, truth = plaza
    tt = truth.trajectory
    idx = np.arange(0, len(tt), 50)
    ll = local_to_lonlat(tt.xyz_m[idx, :2], truth.georef)
    n = len(idx)
    gps = GpsFixes(tt.stamp_ns[idx], ll[:, 1], ll[:, 0], np.zeros(n), np.ones(n), np.ones(n), np.full(n, 9))
    al = align_to_gps(tt, gps, np.zeros(3), latency_s=0.0)
    assert (al.georef.gamma_deg - truth.georef.gamma_deg + 180) % 360 - 180 == pytest.approx(0.0, abs=1e-4)
    moved = lonlat_to_local(local_to_lonlat(tt.xyz_m[:, :2], al.georef), truth.georef)
    assert np.abs(moved - tt.xyz_m[:, :2]).max() < 0.01
    assert al.georef.rmse_m < 0.01


def test_noisy_gps_with_outliers_and_a_wandering_bias(plaza):
    survey, truth = plaza
    al = align_to_gps(truth.trajectory, survey.gps, survey.rig.gps_antenna_m)
    tt = truth.trajectory
    moved = lonlat_to_local(local_to_lonlat(tt.xyz_m[:, :2], al.georef), truth.georef)
    err = np.sqrt(np.mean(np.sum((moved - tt.xyz_m[:, :2]) ** 2, axis=1)))
    # sigma 1.7 m per fix and a bias that barely wanders in 100 s: the bias is what is left
    assert err < 1.5
    assert abs((al.georef.gamma_deg - truth.georef.gamma_deg + 180) % 360 - 180) < 1.5
    rejected = np.setdiff1d(np.arange(len(al.used)), al.inliers)
    assert len(rejected) >= truth.gps_outliers  # the outliers the simulator injected are left out
    assert np.all(al.residuals_m[rejected] > 5.0)


def test_too_few_fixes_say_what_to_do(plaza):
    from navgis.errors import InputError

    survey, truth = plaza
    with pytest.raises(InputError, match="gamma_deg"):
        align_to_gps(truth.trajectory, survey.gps.select(np.arange(len(survey.gps)) < 2), np.zeros(3))


def test_better_methods_beat_the_baseline_end_to_end(plaza, tmp_path):
    from navgis import pipeline
    from navgis.config import load_config
    from navgis.evaluate import evaluate

    survey, truth = plaza
    scores = {}
    for name, preset in (("baseline", "thesis"), ("better", "navgis")):
        result = pipeline.run(survey, load_config(preset=preset))
        pipeline.export(result, survey, [tmp_path / f"{name}.gpkg"])
        scores[name] = evaluate(tmp_path / f"{name}.gpkg", truth)
    b, n = scores["baseline"], scores["better"]
    assert n.ate_local_m < 0.05 < b.ate_local_m
    assert n.ate_m < b.ate_m / 3 and n.obstacle_recall > b.obstacle_recall
    # recall where the trajectory draws the obstacles; as placed on the Earth, both carry the
    # receiver's bias (0.67 m on this drive, against the 0.25 m a detection allows)
    assert n.aligned_obstacle_recall > 0.9 > b.aligned_obstacle_recall
    assert n.aligned_obstacle_in_navigable < 0.02


def test_gps_fixes_layer_carries_residuals(plaza, tmp_path):
    import fiona

    from navgis import pipeline
    from navgis.config import load_config

    survey, truth = plaza
    result = pipeline.run(survey, load_config(None, ["localisation.method=scan-matching", "georef.method=auto"]))
    pipeline.export(result, survey, [tmp_path / "r.gpkg"])
    with fiona.open(tmp_path / "r.gpkg", layer="gps_fixes") as src:
        res = np.array([f.properties["residual_m"] for f in src])
    assert len(res) == len(survey.gps)
    assert 0.5 < np.median(res) < 3.0  # the receiver's 1-3 m
    assert np.sum(res > 8.0) >= truth.gps_outliers - 1  # the injected outliers stand out


def test_the_reported_uncertainty_is_honest_about_a_wandering_bias(plaza):
    """Monte Carlo over receivers (sigma 2 m white, 1.5 m bias wandering over 90 s): the true
    error falls within the reported 2-sigma about as often as 2-sigma promises. On a 100 s loop
    that sigma is ~1.5 deg and ~1.8 m: the receiver's own bias, which no fit to it can remove."""
    from pyproj import Transformer

    from navgis.geometry.georef import local_to_projected
    from navgis.sim.gnss import gps_errors

    _, truth = plaza
    tt = truth.trajectory
    idx = np.flatnonzero(np.diff(tt.stamp_ns // 1_000_000_000, prepend=-1) > 0)  # 1 Hz
    t_s = (tt.stamp_ns[idx] - tt.stamp_ns[0]) * 1e-9
    to_ll = Transformer.from_crs(truth.georef.projected_crs, 4326, always_xy=True)
    centre = tt.xyz_m[:, :2].mean(axis=0, keepdims=True)
    within_gamma = within_pos = 0
    trials = 30
    for seed in range(trials):
        err, _ = gps_errors(t_s, np.random.default_rng(seed), bias_sigma_m=1.5, bias_tau_s=90.0, white_sigma_m=2.0)
        en = local_to_projected(tt.xyz_m[idx, :2], truth.georef) + err
        lon, lat = to_ll.transform(en[:, 0], en[:, 1])
        n = len(idx)
        g = align_to_gps(tt, GpsFixes(tt.stamp_ns[idx], lat, lon, np.zeros(n), np.ones(n), np.ones(n), np.full(n, 9)),
                         np.zeros(3), latency_s=0.0).georef
        d_gamma = abs((g.gamma_deg - truth.georef.gamma_deg + 180) % 360 - 180)
        d_pos = np.linalg.norm(lonlat_to_local(local_to_lonlat(centre, g), truth.georef) - centre)
        within_gamma += d_gamma <= 2 * g.gamma_sigma_deg
        within_pos += d_pos <= 2 * g.position_sigma_m
        assert 0.5 < g.gamma_sigma_deg < 4 and 0.7 < g.position_sigma_m < 4
    assert within_gamma >= 0.8 * trials and within_pos >= 0.85 * trials


def _campus_drive(length_m: float = 20_000.0, speed_mps: float = 1.2, rate_hz: float = 2.0):
    """A 20 km survey of a 600 m campus, street by street (the product's real job, not a demo loop)."""
    from navgis.model import Trajectory

    rows, row_len = int(length_m // 618), 600.0
    pts = []
    for k in range(rows):
        y = 18.0 * k
        xs = np.array([0.0, row_len]) if k % 2 == 0 else np.array([row_len, 0.0])
        pts += [(xs[0], y), (xs[1], y)]
    pts = np.array(pts)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.r_[0, np.cumsum(seg)]
    t = np.arange(0, s[-1] / speed_mps, 1 / rate_hz)
    xy = np.column_stack([np.interp(t * speed_mps, s, pts[:, 0]), np.interp(t * speed_mps, s, pts[:, 1])])
    d = np.gradient(xy, axis=0)
    yaw = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    n = len(t)
    return Trajectory((t * 1e9).astype(np.int64), np.column_stack([xy, np.zeros(n)]),
                      np.column_stack([np.zeros(n), np.zeros(n), yaw]), np.ones(n))


def test_on_a_campus_length_survey_the_gps_fit_is_within_half_a_metre_and_half_a_degree():
    """The same receiver (sigma 2 m white, 1.5 m bias wandering over 90 s, 3 % outliers of 8-25 m)
    over a 20 km survey: the bias averages out, and the fit meets 0.5 m / 0.5 deg, as its reported
    sigma says it will. (On a 100 s loop no fit can: see the test above.)"""
    from pyproj import Transformer

    from navgis.geometry.georef import local_to_projected
    from navgis.model import Georeference
    from navgis.sim.gnss import gps_errors

    tt = _campus_drive()
    truth = Georeference(40.63314, -8.65937, 31.0, 0.0, 0.0)
    idx = np.arange(0, len(tt), 2)  # 1 Hz fixes
    t_s = (tt.stamp_ns[idx] - tt.stamp_ns[0]) * 1e-9
    to_ll = Transformer.from_crs(truth.projected_crs, 4326, always_xy=True)
    centre = tt.xyz_m[:, :2].mean(axis=0, keepdims=True)
    for seed in range(3):
        err, outliers = gps_errors(t_s, np.random.default_rng(seed), bias_sigma_m=1.5, bias_tau_s=90.0, white_sigma_m=2.0)
        en = local_to_projected(tt.xyz_m[idx, :2], truth) + err
        lon, lat = to_ll.transform(en[:, 0], en[:, 1])
        n = len(idx)
        g = align_to_gps(tt, GpsFixes(tt.stamp_ns[idx], lat, lon, np.zeros(n), np.ones(n), np.ones(n), np.full(n, 9)),
                         np.zeros(3), latency_s=0.0).georef
        d_gamma = abs((g.gamma_deg - truth.gamma_deg + 180) % 360 - 180)
        d_pos = np.linalg.norm(lonlat_to_local(local_to_lonlat(centre, g), truth) - centre)
        assert outliers.sum() > 300 and d_gamma < 0.5 and d_pos < 0.5
        assert g.position_sigma_m < 0.25 and g.gamma_sigma_deg < 0.05


def test_a_given_gamma_is_kept_and_only_the_offset_is_fitted(plaza):
    from navgis import pipeline
    from navgis.config import load_config

    survey, truth = plaza
    tt = truth.trajectory
    for given in (truth.georef.gamma_deg, truth.georef.gamma_deg + 3.0):
        al = align_to_gps(tt, survey.gps, survey.rig.gps_antenna_m, gamma_deg=given)
        assert al.georef.gamma_deg == given  # exactly as specified
    # with the true gamma, the offset fit is as good as the free fit's, or better
    free = align_to_gps(tt, survey.gps, survey.rig.gps_antenna_m)
    fixed = align_to_gps(tt, survey.gps, survey.rig.gps_antenna_m, gamma_deg=truth.georef.gamma_deg)
    centre = tt.xyz_m[:, :2].mean(axis=0, keepdims=True)
    err = lambda g: np.linalg.norm(lonlat_to_local(local_to_lonlat(centre, g), truth.georef) - centre)  # noqa: E731
    assert err(fixed.georef) <= err(free.georef) + 0.2
    # and through the pipeline: --gamma with georef.method=auto
    cfg = load_config(None, ["georef.method=auto", f"georef.gamma_deg={truth.georef.gamma_deg + 3.0!r}"])
    g = pipeline.georeference(tt, survey, cfg)
    assert g.gamma_deg == pytest.approx(truth.georef.gamma_deg + 3.0, abs=1e-12)
