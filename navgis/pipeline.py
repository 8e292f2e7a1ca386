"""The pipeline: the stages in order, each a plain function on values. CLI and GUI both call this."""

from __future__ import annotations

import hashlib
import json

import numpy as np
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from . import __version__
from .config import NavgisConfig
from .errors import InputError, NavgisError
from .export.features import LayerSet, build_layer_set
from .geometry.georef import baseline_georeference
from .geometry.polygons import build_layers
from .model import Georeference, GpsFixes, MapLayers, PointCloud, Survey, TerrainLabels, Trajectory
from .process.accumulate import accumulate
from .process.dead_reckoning import dead_reckon, from_pose_odometry
from .process.odometry_clock import fit_clock, shifted
from .process.terrain_ransac import label_ransac

STAGES = ("localise", "accumulate", "terrain", "polygons", "georeference")
EXPORT_SUFFIXES = (".gpkg", ".kmz", ".kml", ".geojson", ".tif", ".laz", ".png")
CLOCK_MIN_S = 0.02     # a pose odometry's clock offset worth a second pass (see process/odometry_clock.py)
CLOCK_MIN_GAIN = 0.1

Progress = Callable[[str, float], None]
Warn = Callable[[str], None]


def _ignore(message: str) -> None:
    """Where a caller does not collect warnings."""


class Cancelled(NavgisError):
    """The user cancelled processing."""


@dataclass(frozen=True, eq=False)
class Result:
    trajectory: Trajectory
    cloud: PointCloud
    labels: TerrainLabels
    layers: MapLayers
    georef: Georeference
    config: NavgisConfig
    survey_hash: str
    warnings: tuple[str, ...] = ()  # what the run chose instead of what was asked, in plain words


def survey_hash(survey: Survey) -> str:
    """A content hash of the recorded streams, for provenance."""
    h = hashlib.sha256()
    for scans in (survey.horizontal, survey.inclined):
        if scans is not None:
            h.update(scans.stamp_ns.tobytes())
            h.update(scans.ranges_m.tobytes())
    h.update("\n".join(survey.nmea.sentences).encode())
    if survey.odometry is not None:
        h.update(survey.odometry.speed_mps.tobytes())
        h.update(survey.odometry.steering_rad.tobytes())
    return h.hexdigest()[:16]


def localise(survey: Survey, config: NavgisConfig, t0: int, t1: int, progress: Progress | None = None,
             warn: Warn = _ignore) -> Trajectory:
    loc = config.localisation
    odometry = None
    if survey.odometry is not None:
        odometry = dead_reckon(survey.odometry, survey.rig.wheelbase_m, loc.rate_hz, t0, t1)
    elif survey.pose_odometry is not None:
        odometry = _pose_prior(survey, loc.pose_odometry_time_offset_s, loc.rate_hz, t0, t1)
    if loc.method == "dead-reckoning":
        if odometry is None:
            raise InputError("dead reckoning needs odometry, and this survey has none; "
                             "use --set localisation.method=scan-matching")
        return odometry
    if survey.horizontal is None or len(survey.horizontal) == 0:
        if odometry is None:
            raise InputError("scan matching needs the horizontal laser, and this survey has neither it nor odometry "
                             "to dead-reckon from: there is no way to place its scans")
        warn("localisation: the survey has no horizontal laser scans: localised by dead reckoning from the wheel odometry")
        return odometry
    from .process.scanmatch.matcher import GroundInputs
    from .process.scanmatch.offline import OfflineSettings, localise_offline

    settings = OfflineSettings(matcher=matcher_settings(survey, config),
                               loop_closure=loc.loop_closure, use_gps=loc.gps_priors, ground_passes=loc.ground_passes)
    ground = None
    if loc.ground_filter and survey.inclined is not None and survey.rig.inclined is not None and len(survey.inclined):
        ground = GroundInputs(survey.inclined, survey.rig.inclined)
    gps = _gps_on_plane(survey, config)   # priors in the graph only with gps_priors; else a check on wide loop closures
    clock = _another_robots_odometry(survey) and loc.pose_odometry_time_offset_s is None
    # reading the odometry's clock may take a second pass: each fills half the bar, not all of it twice
    result = localise_offline(survey.horizontal, survey.rig.horizontal, odometry, gps, settings, ground,
                              _part(progress, 0.0, 0.5) if clock else progress)
    if clock:
        fit = fit_clock(survey.horizontal.stamp_ns, result.trajectory.interpolate(survey.horizontal.stamp_ns)[1][:, 2],
                        survey.pose_odometry)
        if fit is not None and abs(fit.offset_s) >= CLOCK_MIN_S and fit.gain >= CLOCK_MIN_GAIN:
            warn(f"localisation: the odometry's clock is {abs(fit.offset_s):.2f} s {'ahead of' if fit.offset_s < 0 else 'behind'} "
                 f"the laser's (its turning agrees with the matched turning {100 * fit.gain:.0f} % better so); localised "
                 f"again with it restamped (set localisation.pose_odometry_time_offset_s to fix it, 0 to trust the stamps)")
            odometry = _pose_prior(survey, fit.offset_s, loc.rate_hz, t0, t1)
            result = localise_offline(survey.horizontal, survey.rig.horizontal, odometry, gps, settings, ground,
                                      _part(progress, 0.5, 1.0))
        if progress is not None:
            progress("localise", 1.0)
    if result.report.get("odometry_released"):
        warn(f"localisation: the match disagreed with the odometry's distance on "
             f"{100 * result.report['odometry_held_share']:.0f} % of the scans, so it was left free of it: the "
             "odometry's scale is likely off (`navgis calibrate` measures it), or set "
             "localisation.odometry_distance_error")
    return result.trajectory


def _part(progress: Progress | None, lo: float, hi: float) -> Progress | None:
    """`progress` with the localise stage's fraction mapped into [lo, hi]."""
    if progress is None:
        return None
    return lambda stage, f: progress(stage, lo + (hi - lo) * f if stage == "localise" else f)


def _another_robots_odometry(survey: Survey) -> bool:
    """The survey's odometry is another robot's poses (a CARMEN log, a bag's nav_msgs/Odometry), not
    the rig's own speed and steering."""
    return survey.odometry is None and survey.pose_odometry is not None


def _pose_prior(survey: Survey, offset_s: float | None, rate_hz: float, t0: int, t1: int) -> Trajectory:
    """The pose odometry as the matcher's prior, restamped by `offset_s` (see odometry_clock.py)."""
    odometry = shifted(survey.pose_odometry, offset_s) if offset_s else survey.pose_odometry
    return from_pose_odometry(odometry, rate_hz, t0, t1)


def matcher_settings(survey: Survey, config: NavgisConfig):  # noqa: ANN201 - MatcherSettings
    """The scan matcher's settings from the config's localisation section, for this survey."""
    from .process.scanmatch.matcher import MatcherSettings

    loc = config.localisation
    with_odometry = survey.odometry is not None or survey.pose_odometry is not None
    # the rig's own wheels are the car's (1-2 % on distance); another robot's pose odometry is unknown
    distance_error = loc.odometry_distance_error
    if distance_error is None:
        distance_error = MatcherSettings.leash_per_m if survey.odometry is not None else 0.0
    heading_error = loc.odometry_heading_error_deg
    if heading_error is None:
        heading_error = np.rad2deg(MatcherSettings.heading_leash_rad) if survey.odometry is not None else 0.0
    # Another robot's odometry (5 Hz CARMEN logs that turn 40 degrees between scans) errs in proportion
    # to its turn, so the per-scan gate on the match widens with it: 0.3 rad per rad and 0.2 m per rad.
    # Over twelve start offsets of each log (median, worst; eval_carmen_offsets.py): ACES 0.042 / 0.126
    # -> 0.044 / 0.049 m, Intel 0.112 / 0.593 -> 0.105 / 0.174 m, MIT CSAIL 0.169 / 2.67 -> 0.136 / 0.354 m
    # (its yaw RMSE 2.2 -> 3.1 degrees). Not for the rig's own wheels: over 30 random patches the ATE
    # p90 went 66 -> 93 cm and the ramp's seed 0 4.0 -> 5.3 cm, past the 5 cm every named scene holds.
    per_turn = _another_robots_odometry(survey)
    return MatcherSettings(correction_per_rad=0.3 if per_turn else 0.0, correction_per_rad_m=0.2 if per_turn else 0.0,
                           prior_weight=loc.prior_weight if with_odometry else 0.0,
                           leash=distance_error > 0, leash_per_m=distance_error or MatcherSettings.leash_per_m,
                           heading_leash=heading_error > 0,
                           heading_leash_rad=float(np.deg2rad(heading_error)) or MatcherSettings.heading_leash_rad,
                           update_distance_m=loc.map_update_distance_m, deskew=loc.deskew,
                           confirm_updates=loc.transient_filter, calibrate_prior=loc.calibrate_odometry,
                           fill_chord_m=MatcherSettings.fill_chord_m if loc.fill_surfaces else 0.0)


def _gps_on_plane(survey: Survey, config: NavgisConfig):
    """The usable fixes on the tangent plane at the first of them (as the automatic georeference does)."""
    from .geometry.align import fixes_on_plane
    from .process.scanmatch.offline import GpsInput

    g = config.georef
    ok = np.flatnonzero(survey.gps.quality >= g.min_fix_quality) if len(survey.gps) else np.zeros(0, int)
    if len(ok) < 3:
        return None
    _, en = fixes_on_plane(survey.gps, ok)
    return GpsInput(survey.gps.stamp_ns[ok], en, survey.rig.gps_antenna_m,
                    config.localisation.gps_sigma_m, g.gps_latency_s if g.gps_latency_s is not None else 0.0)


def terrain(cloud: PointCloud, config: NavgisConfig) -> TerrainLabels:
    t, v = config.terrain, config.vehicle
    if t.method == "grid":
        from .process.terrain_grid import label_grid

        return label_grid(cloud, v.max_step_m, v.max_slope_deg, vehicle_height_m=v.height_m)
    return label_ransac(cloud, v.max_step_m, t.plane_distance_m, t.plane_iterations, t.seed)


def without_transients(cloud: PointCloud, labels: TerrainLabels, survey: Survey, trajectory: Trajectory,
                       config: NavgisConfig) -> TerrainLabels:
    """The horizontal laser's beams, as free-space evidence against obstacles that moved."""
    from .process.transients import remove_transients

    k = config.terrain.transient_scan_stride
    lasers = [(survey.horizontal, survey.rig.horizontal, k), (survey.inclined, survey.rig.inclined, 1)]
    return remove_transients(cloud, labels, lasers, trajectory, config.vehicle.max_step_m)


def georeference(trajectory: Trajectory, survey: Survey, config: NavgisConfig, warn: Warn = _ignore) -> Georeference:
    """The method's georeference, then control points (when given), then the manual offsets on top."""
    return georeference_from(trajectory, survey.gps, np.asarray(survey.rig.gps_antenna_m), config, warn)


def georeference_from(trajectory: Trajectory, gps: GpsFixes, antenna_m: np.ndarray, config: NavgisConfig,
                      warn: Warn = _ignore) -> Georeference:
    """`georeference` from what it reads of a survey: its fixes and where the antenna sits on the car (a
    campus places a stored run again this way when only its georeference settings changed)."""
    g = config.georef
    if not g.control_points:
        return _method_georeference(trajectory, gps, antenna_m, config, warn)
    from dataclasses import replace

    from .geometry.control_points import fit_control_points

    prior = None
    if len(g.control_points) == 1 or len(gps) or g.method == "manual":
        try:
            prior = _method_georeference(trajectory, gps, antenna_m, config, warn)
        except InputError as err:
            if len(g.control_points) == 1 or g.method == "manual":
                raise
            # two points or more place the map by themselves: GPS that cannot is not needed
            warn(f"georeference: {str(err).removeprefix('georeference: ')}; the {len(g.control_points)} control points "
                 "place the map alone")
    if g.method == "manual":
        # A manual georeference's offsets are part of where it puts the survey (the app's alignment
        # tool stores its drags there): the points refine that placement, and adding the offsets
        # again after the fit moved the map by them (3.2 m on the plaza).
        return fit_control_points(list(g.control_points), prior, g.control_fit)
    if prior is not None:
        prior = replace(prior, offset_e_m=prior.offset_e_m - g.offset_e_m, offset_n_m=prior.offset_n_m - g.offset_n_m)
    fitted = fit_control_points(list(g.control_points), prior, g.control_fit)
    return replace(fitted, offset_e_m=fitted.offset_e_m + g.offset_e_m, offset_n_m=fitted.offset_n_m + g.offset_n_m)


def _method_georeference(trajectory: Trajectory, gps: GpsFixes, antenna_m: np.ndarray, config: NavgisConfig,
                         warn: Warn) -> Georeference:
    g = config.georef
    if g.method == "manual" or (len(gps) == 0 and g.origin_lat_deg is not None):
        if g.origin_lat_deg is None or g.origin_lon_deg is None:
            raise InputError("georef.method=manual needs georef.origin_lat_deg and georef.origin_lon_deg "
                             "(where the first pose is), and optionally georef.gamma_deg")
        return Georeference(g.origin_lat_deg, g.origin_lon_deg, g.gamma_deg or 0.0, g.offset_e_m, g.offset_n_m, 1.0,
                            "manual: configured origin and gamma")
    if len(gps) == 0:
        raise InputError("the survey has no GPS fix, so it cannot be placed on the Earth automatically; give the "
                         "first pose's position by hand: --set georef.method=manual --set georef.origin_lat_deg=LAT "
                         "--set georef.origin_lon_deg=LON [--gamma DEG]")
    from .geometry.align import align_to_gps, usable_fixes

    n = len(usable_fixes(trajectory, gps, g.min_fix_quality)) if g.method == "auto" and len(gps) else 3
    if n < 3:
        warn(f"georeference: only {n} usable GPS fix(es) during the drive, and the automatic fit needs 3; "
             "placed by the first fix instead (metres off: add control points, or georef.gamma_deg)")
        return baseline_georeference(trajectory, gps, g)
    if g.method == "first-fix":
        return baseline_georeference(trajectory, gps, g)
    from dataclasses import replace

    fit = align_to_gps(trajectory, gps, antenna_m, g.min_fix_quality, g.gps_latency_s,
                       bias_sigma_m=g.gps_bias_sigma_m, bias_tau_s=g.gps_bias_tau_s, gamma_deg=g.gamma_deg).georef
    return replace(fit, offset_e_m=fit.offset_e_m + g.offset_e_m, offset_n_m=fit.offset_n_m + g.offset_n_m)


def map_terrain(survey: Survey, trajectory: Trajectory, config: NavgisConfig,
                step: Callable[[str, float], None] | None = None) -> tuple[PointCloud, TerrainLabels, MapLayers]:
    """Accumulate the inclined laser along `trajectory`, label the terrain, build the polygons."""
    step = step or (lambda stage, fraction: None)
    step("accumulate", 0.0)
    a = config.accumulation
    cloud = accumulate(survey.inclined, survey.rig.inclined, trajectory, a.min_range_m, a.max_range_m)
    step("terrain", 0.0)
    labels = terrain(cloud, config)
    grid = config.terrain.method == "grid"
    if grid and config.terrain.time_slice_s > 0:
        from .process.terrain_grid import consistent_in_time

        v = config.vehicle
        labels = consistent_in_time(cloud, labels, v.max_step_m, v.max_slope_deg, config.terrain.time_slice_s,
                                    config.terrain.time_slice_s / 2, v.height_m)
    if grid and config.terrain.remove_transients:
        labels = without_transients(cloud, labels, survey, trajectory, config)
    if grid and config.terrain.missing_ground:
        from .process.missing_ground import add_missing_ground

        cloud, labels = add_missing_ground(cloud, labels, survey.inclined, survey.rig.inclined, trajectory,
                                           config.vehicle.max_slope_deg, config.vehicle.max_step_m)
    if grid and config.terrain.reachable_levels:
        from .process.reachable_levels import unreachable_levels

        labels = unreachable_levels(cloud, labels, trajectory, config.vehicle.max_step_m,
                                    slice_s=config.terrain.time_slice_s)
    step("polygons", 0.0)
    if grid:  # the new model: grown obstacles and reachability
        layers = build_layers(cloud, labels, config.polygons, config.vehicle.width_m / 2, trajectory.xyz_m[:, :2])
    else:  # the thesis: coverage minus obstacles
        layers = build_layers(cloud, labels, config.polygons)
    return cloud, labels, layers


def run(survey: Survey, config: NavgisConfig, progress: Progress | None = None,
        cancelled: Callable[[], bool] | None = None) -> Result:
    def step(stage: str, fraction: float) -> None:
        if progress is not None:
            progress(stage, fraction)
        if cancelled is not None and cancelled():
            raise Cancelled(f"cancelled during {stage}")

    if survey.inclined is None or survey.rig.inclined is None:
        raise InputError("the survey has no inclined laser: there is nothing to build a terrain map from")
    step("localise", 0.0)
    t0, t1 = survey.time_span_ns()
    said: list[str] = []
    trajectory = localise(survey, config, t0, t1, progress, said.append)
    cloud, labels, layers = map_terrain(survey, trajectory, config, step)
    step("georeference", 0.0)
    georef = georeference(trajectory, survey, config, said.append)
    step("georeference", 1.0)
    return Result(trajectory, cloud, labels, layers, georef, config, survey_hash(survey), tuple(said))


# Which stage each config section feeds first; a change re-runs from there (the app's re-run).
# The rig moves sensors (everything); imports only change how a file is read (everything).
SECTION_STAGE = {"localisation": "localise", "rig": "localise", "imports": "localise", "accumulation": "accumulate",
                 "vehicle": "terrain", "terrain": "terrain", "polygons": "polygons", "georef": "georeference",
                 "export": None, "edits": None,  # edits are applied at export, on the georeference in force
                 "basemap": None}  # what the app draws under the survey: no layer depends on it


def first_affected_stage(before: NavgisConfig, after: NavgisConfig) -> str | None:
    """The earliest stage whose inputs differ between two configs (None: only export settings changed)."""
    changed = [SECTION_STAGE[name] for name in SECTION_STAGE if getattr(before, name) != getattr(after, name)]
    stages = [st for st in changed if st is not None]
    return min(stages, key=STAGES.index) if stages else None


def rerun(survey: Survey, previous: Result, config: NavgisConfig, from_stage: str,
          progress: Progress | None = None, cancelled: Callable[[], bool] | None = None) -> Result:
    """`run` from `from_stage` on, reusing what `previous` computed before it (same survey)."""
    if from_stage == "localise" or previous.survey_hash != survey_hash(survey):
        return run(survey, config, progress, cancelled)

    def step(stage: str, fraction: float) -> None:
        if progress is not None:
            progress(stage, fraction)
        if cancelled is not None and cancelled():
            raise Cancelled(f"cancelled during {stage}")

    trajectory = previous.trajectory
    cloud, labels, layers = previous.cloud, previous.labels, previous.layers
    if from_stage != "georeference":
        cloud, labels, layers = map_terrain(survey, trajectory, config, step)
    step("georeference", 0.0)
    said = [w for w in previous.warnings if w.startswith("localisation:")]  # the trajectory is reused, and so are they
    georef = georeference(trajectory, survey, config, said.append)
    step("georeference", 1.0)
    return Result(trajectory, cloud, labels, layers, georef, config, previous.survey_hash, tuple(said))


def run_cloud(cloud: PointCloud, georef: Georeference, config: NavgisConfig, source: str,
              progress: Progress | None = None) -> Result:
    """The terrain and polygon stages on a cloud the user already has (no localisation)."""
    if progress is not None:
        progress("terrain", 0.0)
    if len(cloud) == 0:
        raise InputError(f"{source}: the point cloud is empty")
    labels = terrain(cloud, config)
    if progress is not None:
        progress("polygons", 0.0)
    layers = build_layers(cloud, labels, config.polygons)
    h = hashlib.sha256(cloud.xyz_m.tobytes()).hexdigest()[:16]
    empty = Trajectory(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), "none (point cloud)")
    return Result(empty, cloud, labels, layers, georef, config, h)


def layer_set(result: Result, survey: Survey) -> LayerSet:
    g = result.georef
    meta = {
        "navgis_version": __version__,
        "survey_hash": result.survey_hash,
        "terrain_method": result.layers.method,
        "localisation": result.trajectory.source,
        "georef_method": g.method,
        "georef_origin": f"{g.origin_lat_deg:.8f},{g.origin_lon_deg:.8f}",
        "georef_gamma_deg": f"{g.gamma_deg:.6f}",
        "georef_offset_en_m": f"{g.offset_e_m:.4f},{g.offset_n_m:.4f}",
        "config": json.dumps(result.config.model_dump(mode="json"), sort_keys=True),
    }
    t0, t1 = survey.time_span_ns()
    start = calendar(t0)
    if start is not None and t1 >= t0:
        meta["survey_start_utc"] = start.strftime("%Y-%m-%d %H:%M:%S")
        meta["survey_duration_s"] = f"{(t1 - t0) * 1e-9:.1f}"
    from .geometry.align import gps_residuals

    latency = result.config.georef.gps_latency_s if result.config.georef.method == "auto" else 0.0
    residuals = gps_residuals(result.trajectory, survey.gps, survey.rig.gps_antenna_m, g, latency or 0.0)
    meta["georef_rmse_m"] = f"{g.rmse_m:.3f}" if g.rmse_m is not None else ""
    if g.gamma_sigma_deg is not None:
        meta["georef_gamma_sigma_deg"] = f"{g.gamma_sigma_deg:.3f}"
        meta["georef_position_sigma_m"] = f"{g.position_sigma_m:.3f}"
    meta["georef_projected_crs"] = g.projected_crs
    if result.config.basemap.kind != "none":  # what the map was aligned against, and whose terms apply to it
        bm = result.config.basemap
        meta["basemap"] = bm.name or bm.source
        meta["basemap_attribution"] = bm.attribution
    from .geometry.control_points import control_point_residuals

    points = tuple(result.config.georef.control_points)
    return build_layer_set(edited_layers(result), result.trajectory, survey.gps, g, meta, result.config.export.decimals,
                           gps_residuals_m=residuals, control_points=points,
                           control_residuals_m=control_point_residuals(list(points), g),
                           edits=tuple(result.config.edits.polygons))


def edited_layers(result: Result) -> MapLayers:
    """The computed layers with the hand edits on top, placed by the georeference in force."""
    from .geometry.edits import apply_edits

    return apply_edits(result.layers, list(result.config.edits.polygons), result.georef)


def calendar(t_ns: int):  # noqa: ANN201 - a datetime, imported here
    """A stamp as a UTC datetime (to the millisecond); None for a clock that is not a calendar
    (before 2000: a log's relative clock, from t = 0)."""
    from datetime import datetime, timezone

    if t_ns < 946_684_800 * 10**9:
        return None
    return datetime.fromtimestamp(t_ns // 10**6 / 1e3, timezone.utc)


def iso_stamp(t_ns: int) -> str | None:
    """A stamp as ISO 8601 UTC to the millisecond; None for a clock that is not a calendar (a log from t = 0)."""
    when = calendar(t_ns)
    return None if when is None else when.strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z"


def survey_stamp(survey: Survey) -> str | None:
    """When the survey ended, as ISO 8601 UTC (None: its clock is not a calendar)."""
    return iso_stamp(survey.time_span_ns()[1])


def absolute_cloud(result: Result, survey: Survey) -> PointCloud:
    """The cloud with the car's height and pitch from the ground it drove over (ground_follow.py):
    heights above the start, not above the car's tilted plane, for what shows heights (the height
    raster, the LAZ, a slope along a line). A trajectory with its own z or pitch is used as it is."""
    from .process.ground_follow import ground_following, reposed

    tr = result.trajectory
    if len(tr) < 2 or tr.xyz_m[:, 2].any() or tr.rpy_rad[:, :2].any():
        return result.cloud
    return reposed(result.cloud, tr, ground_following(tr, result.cloud, result.labels, survey.rig.wheelbase_m))


def export(result: Result, survey: Survey, outputs: list[Path], overwrite: bool = True,
           progress: Progress | None = None) -> list[Path]:
    """Write each output by its suffix: .kml/.kmz, .gpkg, .geojson, .tif, .laz, .png."""
    from .export.gpkg import write_gpkg
    from .export.kml import write_kml
    from .export.preview import write_preview

    from .export.geojson import write_geojson

    suffixes = set(EXPORT_SUFFIXES)
    for out in outputs:
        if out.suffix.lower() not in suffixes:
            raise InputError(f"{out}: unknown output format {out.suffix!r}; expected one of {', '.join(sorted(suffixes))}")
    ls = layer_set(result, survey)
    from .geometry.georef import resolve_crs

    crs = resolve_crs(result.config.export.crs, result.georef)
    heights: list[PointCloud] = []   # the cloud with heights above the start: made once, for .tif and .laz alike

    def cloud() -> PointCloud:
        if not heights:
            heights.append(absolute_cloud(result, survey))
        return heights[0]

    written = []
    for k, out in enumerate(outputs):
        suffix = out.suffix.lower()
        if suffix in (".kml", ".kmz"):
            written.extend(write_kml(ls, out, result.config.export.name, overwrite))
        elif suffix == ".gpkg":
            written.append(write_gpkg(ls, out, overwrite, crs, survey_stamp(survey), result.config.export.name,
                                      result.config.export.licence))
        elif suffix == ".geojson":
            written.append(write_geojson(ls, out, result.config.export.name, overwrite))
        elif suffix == ".tif":
            from .export.rasters import write_geotiff

            written.extend(write_geotiff(out, edited_layers(result), cloud(), result.georef, result.config.export.crs,
                                         result.config.export.raster_cell_m, ls.metadata, overwrite))
        elif suffix == ".laz":
            from .export.rasters import write_laz

            from .geometry.edits import edited_labels

            labels = edited_labels(result.labels, result.cloud.xyz_m[:, :2], list(result.config.edits.polygons),
                                   result.georef)
            written.append(write_laz(out, cloud(), labels, result.georef, result.config.export.crs, overwrite))
        else:
            written.append(write_preview(out, edited_layers(result), result.trajectory, survey.gps, result.georef,
                                         f"{result.config.export.name}: {result.layers.method} terrain, {result.trajectory.source}",
                                         overwrite))
        if progress is not None:
            progress("export", (k + 1) / len(outputs))
    return written
