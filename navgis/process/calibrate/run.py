"""`calibrate`: the rig estimated from one survey, with which parameters the survey could see.

Order matters: the horizontal laser's yaw first (it turns base_link, and so everything placed
through it), then the inclined laser against the horizontal laser's surfaces, the odometry against
the trajectory, and the GPS lever arm and latency against the trajectory on the Earth.
A parameter the survey pins within its tolerance is "observable". The fit is a MAP with the
recorded rig as prior, so it moves parameters only along what the data see: one the data do not
touch at all keeps its recorded value exactly; one seen only in a combination (pitch with height on
level ground: the ground line moves, its height does not) moves with that combination, which is
what puts the ground level, and the report says so.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ...config import MountConfig, NavgisConfig
from ...model import LaserMount, LaserScans, Survey, Trajectory
from ...model.rotation import matrix_rpy
from .estimate import Fit, Parameter
from .horizontal import calibrate_tilt, calibrate_yaw, rebase
from .inclined import calibrate_inclined, mount_with, surface_reference

UNSEEN = 0.7   # posterior sigma over prior sigma above which the survey barely saw a parameter
# What the cues' models cannot know better than, whatever the data (added to each sigma), set from the
# calibration benchmark's failures (30 surveys): a planar trajectory does not know the car's pitch on a
# ramp (2 mm, 0.05 deg of the inclined mount there); the localised trajectory's own timing against the
# laser stamps is known to a few milliseconds (the odometry clock came out 6 ms off in 3 of 30), and the
# inclined mount's x trades with its clock at the car's speed (1 ms at 1.5 m/s: 1.5 mm; with the 2 mm and the
# benchmark's one 3-sigma miss at 2.5 mm: 3).
INCLINED_FLOOR = np.array([0.003, 0.003, 0.003, np.deg2rad(0.05), np.deg2rad(0.05), np.deg2rad(0.05), 0.001])
ODOMETRY_FLOOR = np.array([0.0, 0.0, 0.0025])

Progress = Callable[[str, float], None]


@dataclass(frozen=True, eq=False)
class Calibration:
    parameters: tuple[Parameter, ...]
    config: NavgisConfig             # the input config with the calibrated rig in it
    notes: tuple[str, ...] = ()
    stats: dict = field(default_factory=dict)

    def parameter(self, name: str) -> Parameter:
        return next(p for p in self.parameters if p.name == name)

    @property
    def observable(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters if p.observable)

    @property
    def kept(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters if p.value == p.prior)


def _params(prefix: str, names: tuple[str, ...], prior: np.ndarray, fit: Fit | None, prior_sigma: np.ndarray,
            scale: np.ndarray, units: tuple[str, ...], tol: np.ndarray, note: str = "",
            floor: np.ndarray | None = None) -> list[Parameter]:
    """Parameters in display units; one the survey did not see keeps its prior exactly. `floor` (solver
    units) is what the cues' models cannot know better than, whatever the data: added to each sigma."""
    out = []
    if fit is not None and floor is not None:
        fit = Fit(fit.x, fit.cov + np.diag(np.asarray(floor, dtype=np.float64) ** 2), fit.sigma_data, fit.counts)
    for k, name in enumerate(names):
        if fit is None:
            out.append(Parameter(f"{prefix}{name}", units[k], prior[k] * scale[k], prior[k] * scale[k],
                                 prior_sigma[k] * scale[k], prior_sigma[k] * scale[k], tol[k], note or "no data"))
            continue
        sigma = float(np.sqrt(max(fit.cov[k, k], 0.0)))
        # The fit moves a parameter only along what the data see (the prior holds the rest): one
        # with no information of its own moved only with a combination it is part of (pitch with
        # height on level ground), which is what puts the ground right. One the data do not touch
        # at all keeps its recorded value exactly.
        seen = sigma < UNSEEN * prior_sigma[k]
        untouched = sigma > 0.95 * prior_sigma[k]
        value = prior[k] + (0.0 if untouched else fit.x[k])
        note = "" if seen else ("not seen by this survey: prior kept" if untouched else
                                "not observable alone: moved only with the combination the survey sees")
        p = Parameter(f"{prefix}{name}", units[k], prior[k] * scale[k], value * scale[k], prior_sigma[k] * scale[k],
                      sigma * scale[k], tol[k], note)
        out.append(p)
    return out


def _correlated_notes(params: list[Parameter], fit: Fit, names: tuple[str, ...], prefix: str) -> list[str]:
    """For each parameter seen but not pinned, the one it trades off with (|correlation| > 0.8)."""
    sd = np.sqrt(np.maximum(np.diag(fit.cov), 1e-30))
    corr = fit.cov / np.outer(sd, sd)
    notes, said = [], set()
    for k, name in enumerate(names):
        p = next(q for q in params if q.name == f"{prefix}{name}")
        if p.observable or p.value == p.prior:
            continue
        j = int(np.argmax(np.where(np.arange(len(names)) == k, 0, np.abs(corr[k]))))
        if abs(corr[k, j]) > 0.8 and frozenset((k, j)) not in said:
            said.add(frozenset((k, j)))
            notes.append(f"{p.name} and {prefix}{names[j]} are seen together only (correlation {corr[k, j]:+.2f}): "
                         f"the survey fixed their combination, not each")
    return notes


def calibrate(survey: Survey, config: NavgisConfig, progress: Progress | None = None,
              trajectory: Trajectory | None = None) -> Calibration:
    """Estimate the rig from `survey` (opened with `config`'s [rig] applied: that rig is the prior)."""
    from ... import pipeline
    from ..accumulate import accumulate
    from .gps import calibrate_gps
    from .odometry import calibrate_odometry

    step = progress or (lambda stage, fraction: None)
    rig = survey.rig
    if survey.horizontal is None or rig.horizontal is None or not len(survey.horizontal):
        from ...errors import InputError

        raise InputError("calibration needs the horizontal laser: it localises the survey every other cue is measured against")
    t0, t1 = survey.time_span_ns()
    step("localise", 0.0)
    if trajectory is None:
        trajectory = pipeline.localise(survey, config, t0, t1, progress)
    params: list[Parameter] = []
    notes: list[str] = []
    stats: dict = {}
    deg, rad = np.rad2deg(1.0), np.deg2rad(1.0)

    step("calibrate horizontal", 0.0)
    h_mount = rig.horizontal.mount
    h_rpy = np.array(matrix_rpy(h_mount))
    yaw_fit = calibrate_yaw(trajectory, rig.horizontal)
    tilt_fit, ground_hits = calibrate_tilt(survey.horizontal, rig.horizontal)
    stats["horizontal ground returns"] = ground_hits
    h_params = _params("horizontal ", ("roll", "pitch"), h_rpy[:2], tilt_fit, np.full(2, np.deg2rad(3.0)),
                       np.full(2, deg), ("deg", "deg"), np.full(2, 0.2))
    h_params += _params("horizontal ", ("yaw",), h_rpy[2:], yaw_fit, np.array([np.deg2rad(3.0)]),
                        np.array([deg]), ("deg",), np.array([0.2]), "the car never moved")
    params += h_params
    if ground_hits < 50:
        notes.append(f"horizontal roll and pitch: {ground_hits} returns from level ground below the laser: not observable "
                     "(a level laser over level ground never meets it, and a rig without the laser's height cannot say)")
    new_rpy = np.array([next(p.value for p in h_params if p.name == f"horizontal {n}") for n in ("roll", "pitch", "yaw")]) * rad
    new_h = mount_with(h_mount, np.r_[0, 0, 0, new_rpy - h_rpy])
    trajectory = rebase(trajectory, h_mount, new_h)

    new_i = None
    if survey.inclined is not None and rig.inclined is not None and len(survey.inclined):
        step("calibrate inclined", 0.0)
        h = survey.horizontal
        sub = LaserScans(h.sensor, h.spec, h.stamp_ns[::4], h.ranges_m[::4])
        seen = accumulate(sub, LaserMount(h.sensor, h.spec, new_h), trajectory, 0.1, 20.0)
        ref = surface_reference(seen.xyz_m[:, :2].astype(np.float64), seen.stamp_ns * 1e-9,
                                np.linalg.norm(seen.xyz_m - seen.origin_m, axis=1))
        fit, st = calibrate_inclined(survey.inclined, rig.inclined, trajectory, ref, t0)
        stats.update({f"inclined {k}": v for k, v in st.items()})
        i_prior = np.r_[rig.inclined.mount[:3, 3], matrix_rpy(rig.inclined.mount), config.rig.inclined_time_offset_s]
        from .inclined import NAMES, PRIOR_SIGMA

        scale = np.array([1, 1, 1, deg, deg, deg, 1])
        units = ("m", "m", "m", "deg", "deg", "deg", "s")
        tol = np.array([0.01, 0.01, 0.01, 0.2, 0.2, 0.2, 0.005])
        i_params = _params("inclined ", NAMES, i_prior, fit, PRIOR_SIGMA, scale, units, tol, floor=INCLINED_FLOOR)
        params += i_params
        notes += _correlated_notes(i_params, fit, NAMES, "inclined ")
        v = np.array([p.value for p in i_params]) / scale
        new_i = (v[:3], v[3:6], float(v[6]))

    odo_scale, odo_bias = config.rig.odometry_scale, np.deg2rad(config.rig.steering_bias_deg)
    odo_clock = config.rig.odometry_time_offset_s
    if survey.odometry is not None and len(survey.odometry) > 2:
        step("calibrate odometry", 0.0)
        from .odometry import NAMES as O_NAMES, PRIOR_SIGMA as O_SIGMA

        fit = calibrate_odometry(survey.odometry, rig.wheelbase_m, trajectory)
        o_params = _params("", O_NAMES, np.zeros(3), fit, O_SIGMA, np.array([1.0, deg, 1.0]), ("", "deg", "s"),
                           np.array([0.005, 0.1, 0.005]), "less than two seconds of odometry", floor=ODOMETRY_FLOOR)
        # Shown as totals: the config's correction times (or plus) what this survey adds.
        o_params = [_shift(o_params[0], odo_scale, multiply=True), _shift(o_params[1], np.rad2deg(odo_bias)),
                    _shift(o_params[2], config.rig.odometry_time_offset_s)]
        params += o_params
        odo_scale, odo_bias, odo_clock = o_params[0].value, np.deg2rad(o_params[1].value), o_params[2].value

    lever, latency = rig.gps_antenna_m.copy(), config.georef.gps_latency_s or 0.0
    if len(survey.gps) >= 10:
        step("calibrate GPS", 0.0)
        from ...geometry.align import fixes_on_plane

        ok = np.flatnonzero(survey.gps.quality >= config.georef.min_fix_quality)
        res = None
        if len(ok) >= 10:
            _, en = fixes_on_plane(survey.gps, ok)
            res = calibrate_gps(trajectory, survey.gps.stamp_ns[ok], en, lever[:2], latency,
                                config.georef.gps_bias_sigma_m, config.georef.gps_bias_tau_s)
        fit = res[0] if res else None
        g_params = _params("", ("antenna x", "antenna y", "GPS latency"), np.r_[lever[:2], latency], fit,
                           np.array([0.3, 0.3, 0.1]), np.ones(3), ("m", "m", "s"), np.array([0.05, 0.05, 0.005]),
                           "fewer than 10 usable fixes")
        params += g_params
        lever[:2] = [g_params[0].value, g_params[1].value]
        latency = g_params[2].value
        stats["GPS fixes used"] = res[1] if res else 0

    step("calibrate", 1.0)
    new_cfg = _calibrated_config(config, survey, new_h, new_i, lever, latency, (odo_scale, odo_bias, odo_clock))
    return Calibration(tuple(params), new_cfg, tuple(notes), stats)


def _shift(p: Parameter, base: float, multiply: bool = False) -> Parameter:
    from dataclasses import replace

    if multiply:
        return replace(p, prior=base, value=base * (1.0 + p.value), sigma=base * p.sigma, prior_sigma=base * p.prior_sigma)
    return replace(p, prior=base, value=base + p.value)


def _calibrated_config(config: NavgisConfig, survey: Survey, h_mount: np.ndarray,
                       inclined: tuple[np.ndarray, np.ndarray, float] | None, lever: np.ndarray, latency: float,
                       odometry: tuple[float, float, float]) -> NavgisConfig:
    def mount_cfg(m: np.ndarray) -> MountConfig:
        return MountConfig(xyz_m=tuple(round(float(v), 5) for v in m[:3, 3]),
                           rpy_deg=tuple(round(float(np.rad2deg(a)), 4) for a in matrix_rpy(m)))

    rig = config.rig.model_dump()
    rig["mounts_from"] = "config"
    rig["horizontal"] = mount_cfg(h_mount).model_dump()
    if inclined is not None:
        from ...model import mount_matrix

        rig["inclined"] = mount_cfg(mount_matrix(tuple(inclined[0]), tuple(inclined[1]))).model_dump()
        rig["inclined_time_offset_s"] = round(inclined[2], 5)
    elif survey.rig.inclined is not None:
        rig["inclined"] = mount_cfg(survey.rig.inclined.mount).model_dump()
    rig["gps_antenna_m"] = tuple(round(float(v), 4) for v in lever)
    rig["wheelbase_m"] = survey.rig.wheelbase_m
    rig["odometry_scale"] = round(float(odometry[0]), 5)
    rig["steering_bias_deg"] = round(float(np.rad2deg(odometry[1])), 4)
    rig["odometry_time_offset_s"] = round(float(odometry[2]), 5)
    data = config.model_dump()
    data["rig"] = rig
    data["georef"]["gps_latency_s"] = round(float(latency), 4)
    return NavgisConfig.model_validate(data)
