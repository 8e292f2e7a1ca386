"""Self-calibration of the rig from a survey (`navgis calibrate`), the [rig] corrections every stage
uses, and `navgis info`'s mount check. The surveys are simulated with the true rig and then given a
wrong recorded rig (the data untouched), as a knock or a tape measure would leave them."""

from __future__ import annotations

import json
import numpy as np
import pytest
from click.testing import CliRunner

from navgis.config import NavgisConfig, load_config
from navgis.model.rotation import matrix_rpy
from navgis.process.calibrate.estimate import fit_map
from navgis.process.calibrate.inclined import sample_returns
from navgis.rig_settings import config_mount, with_rig_config
from navgis.sim.miscalibrate import RigError, miscalibrated
from navgis.sim.simulate import SimOptions, simulate

ERROR = RigError(inclined_xyz_m=(0.03, -0.02, 0.03), inclined_rpy_deg=(1.0, 2.0, 1.5), inclined_clock_s=0.03,
                 horizontal_yaw_deg=1.0, antenna_xy_m=(0.2, -0.1), odometry_clock_s=0.04)


# dead_reckon holds each odometry reading over the interval after it, so the motion it integrates
# lags by half the 50 Hz period: the clock offset that makes the trajectory right includes that.
ODOMETRY_HOLD_S = 0.01


@pytest.fixture(scope="module")
def plaza():
    return simulate(SimOptions(scene="plaza", seed=11, duration_s=60.0))


@pytest.fixture(scope="module")
def calibrated(plaza):
    from navgis.process.calibrate.run import calibrate

    survey, _ = plaza
    bad = miscalibrated(survey, ERROR)
    return bad, calibrate(bad, NavgisConfig())


def true_values(survey, error: RigError = ERROR) -> dict[str, float]:
    """Each calibrated parameter's true value: the simulator's rig, odometry and receiver."""
    rig = survey.rig
    i = np.r_[rig.inclined.mount[:3, 3], np.rad2deg(matrix_rpy(rig.inclined.mount))]
    h = np.rad2deg(matrix_rpy(rig.horizontal.mount))
    return {"inclined x": i[0], "inclined y": i[1], "inclined z": i[2], "inclined roll": i[3], "inclined pitch": i[4],
            "inclined yaw": i[5], "inclined time offset": -error.inclined_clock_s, "horizontal roll": h[0],
            "horizontal pitch": h[1], "horizontal yaw": h[2], "odometry scale": SimOptions.odometry_scale,
            "steering bias": SimOptions.steering_bias_deg, "odometry time offset": -error.odometry_clock_s - ODOMETRY_HOLD_S, "antenna x": rig.gps_antenna_m[0],
            "antenna y": rig.gps_antenna_m[1], "GPS latency": SimOptions.gps_latency_s}


def ground_error_m(true_mount: np.ndarray, mount: np.ndarray, scans) -> float:
    """How far from level (90th percentile of |height| in base_link), through `mount`, the returns lie
    that are on level ground through the true mount (within 1 cm: the range noise)."""
    r = sample_returns(scans, true_mount, 30_000)
    q = r.p @ true_mount[:3, :3].T + true_mount[:3, 3]
    on = np.abs(q[:, 2]) < 0.01
    return float(np.percentile(np.abs(r.p[on] @ mount[2, :3] + mount[2, 3]), 90))


def test_every_parameter_called_observable_is_recovered_within_its_tolerance(plaza, calibrated):
    survey, _ = plaza
    bad, cal = calibrated
    truth = true_values(survey)
    seen = set(cal.observable)
    # What a 60 s loop past pillars and palms must show: the inclined mount, both clocks, the odometry.
    assert {"inclined roll", "inclined yaw", "inclined y", "horizontal yaw", "odometry scale", "steering bias"} <= seen
    for p in cal.parameters:
        if p.observable:
            assert abs(p.value - truth[p.name]) <= p.tolerance, (p.name, p.value, truth[p.name], p.sigma)
    # A level laser over level ground never meets it: its tilt is not observable and keeps its recorded value.
    for name in ("horizontal roll", "horizontal pitch"):
        p = cal.parameter(name)
        assert not p.observable and p.value == p.prior
    # The recorded rig was wrong by more than each tolerance, so this is a real recovery.
    assert abs(cal.parameter("inclined roll").prior - truth["inclined roll"]) > 0.9


def test_the_ground_through_the_calibrated_mount_is_level_again(plaza, calibrated):
    survey, _ = plaza
    bad, cal = calibrated
    true_mount = survey.rig.inclined.mount
    before = ground_error_m(true_mount, bad.rig.inclined.mount, survey.inclined)
    after = ground_error_m(true_mount, config_mount(cal.config.rig, "inclined"), survey.inclined)
    assert before > 0.03
    assert after < 0.012


def test_too_little_excitation_is_reported_and_never_made_worse(plaza):
    """Eight seconds of straight driving past nothing but ground: most of the rig is not observable."""
    from navgis.process.calibrate.report import format_calibration
    from navgis.process.calibrate.run import calibrate

    survey, _ = simulate(SimOptions(scene="open", seed=2, duration_s=8.0))
    bad = miscalibrated(survey, ERROR)
    cal = calibrate(bad, NavgisConfig())
    truth = true_values(survey)
    unseen = [p for p in cal.parameters if not p.observable]
    assert len(unseen) >= 8
    for p in cal.parameters:
        if p.observable:
            assert abs(p.value - truth[p.name]) <= p.tolerance, p.name
        elif "prior kept" in p.note:
            assert p.value == p.prior, p.name
    # Never worse: the ground is no further from level than through the recorded mount.
    true_mount = survey.rig.inclined.mount
    before = ground_error_m(true_mount, bad.rig.inclined.mount, survey.inclined)
    after = ground_error_m(true_mount, config_mount(cal.config.rig, "inclined"), survey.inclined)
    assert after <= before + 0.002
    text = format_calibration(cal)
    assert "not observable" in text and f"{len(cal.observable)} of {len(cal.parameters)}" in text


def test_the_calibration_is_a_config_that_every_stage_uses(plaza, calibrated, tmp_path):
    """The calibrated [rig] is applied when the survey is opened: mounts, clock offset, odometry."""
    from navgis.formats.detect import open_survey
    from navgis.formats.survey_mcap import write_survey
    from navgis.cli.main import cli

    bad, cal = calibrated
    path = write_survey(bad, tmp_path / "bad.mcap")
    out, fig = tmp_path / "rig.toml", tmp_path / "ground.png"
    res = CliRunner().invoke(cli, ["calibrate", str(path), "-o", str(out), "--figure", str(fig), "-q"])
    assert res.exit_code == 0, res.output
    cfg = load_config(out)
    assert cfg.rig.mounts_from == "config"
    assert fig.stat().st_size > 10_000 and fig.read_bytes()[:4] == b"\x89PNG"
    opened = open_survey(path, cfg)
    np.testing.assert_allclose(opened.rig.inclined.mount, config_mount(cal.config.rig, "inclined"), atol=1e-4)
    shift = int(round(cfg.rig.inclined_time_offset_s * 1e9))
    np.testing.assert_array_equal(opened.inclined.stamp_ns, bad.inclined.stamp_ns + shift)
    np.testing.assert_allclose(opened.odometry.speed_mps, bad.odometry.speed_mps / np.float32(cfg.rig.odometry_scale), rtol=1e-6)
    assert cfg.georef.gps_latency_s == pytest.approx(cal.config.georef.gps_latency_s)
    # Without the calibration the survey opens with its recorded rig, untouched.
    plain = open_survey(path, NavgisConfig())
    np.testing.assert_allclose(plain.rig.inclined.mount, bad.rig.inclined.mount)
    # The same report as JSON, for scripts.
    res = CliRunner().invoke(cli, ["calibrate", str(path), "--json", "-q"])
    rows = json.loads(res.output)["parameters"]
    assert {r["name"] for r in rows} == {p.name for p in cal.parameters}


def test_rig_keys_each_do_what_they_say(short_sim):
    from navgis.config import RigConfig

    survey, _ = short_sim
    assert with_rig_config(survey, RigConfig()) is survey
    moved = with_rig_config(survey, RigConfig(inclined={"xyz_m": (0.4, 0.0, 0.8), "rpy_deg": (0.0, 25.0, 0.0)}))
    np.testing.assert_array_equal(moved.rig.inclined.mount, survey.rig.inclined.mount)  # the recording wins...
    cfg = RigConfig(mounts_from="config", inclined={"xyz_m": (0.4, 0.0, 0.8), "rpy_deg": (0.0, 25.0, 0.0)},
                    gps_antenna_m=(0.1, 0.2, 0.9), inclined_time_offset_s=-0.02, odometry_scale=1.25,
                    steering_bias_deg=1.0, odometry_time_offset_s=0.01)
    s = with_rig_config(survey, cfg)                                                    # ...unless told otherwise
    assert np.rad2deg(matrix_rpy(s.rig.inclined.mount)[1]) == pytest.approx(25.0)
    np.testing.assert_allclose(s.rig.inclined.mount[:3, 3], (0.4, 0.0, 0.8))
    np.testing.assert_array_equal(s.rig.horizontal.mount, survey.rig.horizontal.mount)  # not in the table: kept
    np.testing.assert_allclose(s.rig.gps_antenna_m, (0.1, 0.2, 0.9))
    np.testing.assert_array_equal(s.inclined.stamp_ns, survey.inclined.stamp_ns - 20_000_000)
    np.testing.assert_allclose(s.odometry.speed_mps, survey.odometry.speed_mps / 1.25, rtol=1e-6)
    np.testing.assert_allclose(s.odometry.steering_rad, survey.odometry.steering_rad - np.deg2rad(1.0), atol=1e-6)
    np.testing.assert_array_equal(s.odometry.stamp_ns, survey.odometry.stamp_ns + 10_000_000)


def test_the_sandwich_sigma_is_honest_when_residuals_share_errors():
    """A mean of blocks that share an error: the stated uncertainty must cover the truth at about its
    rate (95 % within 2 sigma; 40 blocks give a t-like spread), where treating the residuals as
    independent claims 7x too little and covers it a fifth of the time."""
    rng = np.random.default_rng(0)
    z, z_independent = [], []
    for _ in range(200):
        shared = np.repeat(rng.normal(0, 0.01, 40), 50)            # 40 blocks of 50 residuals
        data = 0.3 + shared + rng.normal(0, 0.005, 2000)
        for blocks, out in ((np.repeat(np.arange(40), 50), z), (np.arange(2000), z_independent)):
            fit = fit_map(lambda x: [data - x[0]], [blocks], np.array([10.0]), floors=(1e-4,), start=np.array([0.0]))
            out.append((fit.x[0] - 0.3) / np.sqrt(fit.cov[0, 0]))
    assert 0.88 <= np.mean(np.abs(z) < 2.0) <= 0.99
    assert np.mean(np.abs(z_independent) < 2.0) < 0.4


def test_info_warns_of_a_wrong_mount_and_says_nothing_of_a_right_one(short_sim):
    from navgis.health import health_report

    survey, _ = short_sim
    good = health_report(survey)
    assert abs(good["inclined_mount"]["ground_height_m"]) < 0.01
    assert not [w for w in good["warnings"] if w.startswith("inclined laser: ")]
    bad = health_report(miscalibrated(survey, ERROR))
    said = [w for w in bad["warnings"] if "mount" in w]
    assert said and "navgis calibrate" in said[0]


def test_info_finds_a_knock_and_when_it_happened(plaza):
    from navgis.health import format_report, health_report

    survey, _ = simulate(SimOptions(scene="plaza", seed=4, duration_s=60.0, knock_at_s=33.0,
                                    knock=(0.0, 0.0, -0.02, 0.0, 1.5, 0.0)))
    report = health_report(survey)
    at = report["inclined_mount"]["moved_at_s"]
    assert at is not None and abs(at - 33.0) <= 3.0
    assert any("moved at" in w for w in report["warnings"])
    assert "moved at" in format_report(report)
    steady = health_report(plaza[0])     # the same scene without a knock: nothing moved
    assert steady["inclined_mount"]["moved_at_s"] is None


def test_a_laser_without_a_height_says_nothing_of_its_tilt(short_sim):
    """A CARMEN log's laser sits at z = 0 in its rig: every return is 'at ground height', and the
    tilt fit once called roll and pitch observable to 0.000 degrees on ACES."""
    from navgis.model import LaserMount, mount_matrix
    from navgis.process.calibrate.horizontal import calibrate_tilt

    survey, _ = short_sim
    flat = LaserMount("horizontal", survey.horizontal.spec, mount_matrix((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    fit, used = calibrate_tilt(survey.horizontal, flat)
    assert used == 0
    np.testing.assert_allclose(np.sqrt(np.diag(fit.cov)), np.deg2rad(3.0), rtol=1e-6)
