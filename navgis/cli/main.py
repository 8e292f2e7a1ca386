"""`navgis` command group. Heavy imports stay inside the commands so `--help` is instant."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from .. import __version__
from .common import StageBar, load_survey, report_errors

SCENE_NAMES = ("plaza", "ramp", "open")
ROLE_OPTIONS = ("horizontal_topic", "inclined_topic", "gps_topic", "odometry_topic")


def role_options(fn):  # noqa: ANN001, ANN201 - a click decorator
    """--horizontal-topic and friends: the [imports] config keys, for one run."""
    for name in reversed(ROLE_OPTIONS):
        fn = click.option(f"--{name.replace('_', '-')}", name, default=None, metavar="TOPIC",
                          help=f"Override imports.{name} (ROS bags).")(fn)
    return fn


def _role_overrides(roles: dict[str, str | None]) -> list[str]:
    return [f"imports.{k}={json.dumps(v)}" for k, v in roles.items() if v is not None]


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="navgis")
@click.option("--debug", is_flag=True, hidden=True, help="Show tracebacks of internal errors.")
def cli(debug: bool) -> None:
    """Turn a campus survey into georeferenced navigability maps (KML, GeoPackage)."""


@cli.command()
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Survey file to write (.mcap); the truth goes beside it as NAME.truth.json.")
@click.option("--scene", type=click.Choice(SCENE_NAMES), default="plaza", show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--duration", type=click.FloatRange(min=1.0), default=None, help="Seconds to drive (default: the whole path).")
@click.option("--laps", type=click.IntRange(1, 20), default=1, show_default=True, help="Times round the scene's loop.")
@click.option("--overwrite", is_flag=True, help="Replace existing files.")
@click.option("-q", "--quiet", is_flag=True)
@report_errors
def simulate(output: Path, scene: str, seed: int, duration: float | None, laps: int, overwrite: bool, quiet: bool) -> None:
    """Simulate a survey of a campus scene, with its ground truth."""
    from ..formats.survey_mcap import write_survey
    from ..sim.simulate import SimOptions
    from ..sim.simulate import simulate as run_sim

    _check_suffix(output, ".mcap")
    bar = StageBar(quiet)
    survey, truth = run_sim(SimOptions(scene=scene, seed=seed, duration_s=duration, laps=laps), bar)
    write_survey(survey, output, overwrite=overwrite)
    truth_path = truth.save(truth_path_for(output))
    bar.close()
    if not quiet:
        click.echo(f"survey: {output} ({survey.summary()})")
        click.echo(f"truth:  {truth_path}")


def truth_path_for(survey_path: Path) -> Path:
    return survey_path.with_name(survey_path.stem + ".truth.json")


def _check_suffix(path: Path, suffix: str) -> None:
    if path.suffix.lower() != suffix:
        raise click.BadParameter(f"{path}: expected a {suffix} file", param_hint="-o/--output")


def _config(config: Path | None, overrides: tuple[str, ...]):  # noqa: ANN202
    from ..config import load_config

    return load_config(config, list(overrides))


@cli.command("export")
@click.argument("survey", required=False, type=click.Path(path_type=Path))
@click.option("-o", "--output", "outputs", multiple=True, required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Output file; format from the suffix (.gpkg, .kml, .kmz, .geojson, .tif, .laz, .png). Repeatable.")
@click.option("--project", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="A navgis project (survey + config + georeference), as the desktop app saves it.")
@click.option("--config", type=click.Path(path_type=Path), default=None, help="TOML configuration.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override one config key. Repeatable.")
@click.option("--gamma", type=float, default=None, help="Rotation of the local frame to east, degrees (overrides config).")
@click.option("--offset", default=None, metavar="E,N", help="Extra east,north shift in metres.")
@click.option("--control-points", "control_csv", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="CSV of control points: name,x_m,y_m,lon_deg,lat_deg (local point, where it belongs).")
@click.option("--crs", default=None, metavar="CRS", help="CRS of .gpkg/.tif/.laz outputs: EPSG:4326 (default), utm, EPSG:3763...")
@click.option("--save-project", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also save the survey and the configuration in force as a project file.")
@click.option("--overwrite", is_flag=True, help="Replace existing outputs.")
@click.option("-q", "--quiet", is_flag=True)
@role_options
@report_errors
def export_cmd(survey: Path | None, outputs: tuple[Path, ...], project: Path | None, config: Path | None,
               overrides: tuple[str, ...], gamma: float | None, offset: str | None, control_csv: Path | None,
               crs: str | None, save_project: Path | None, overwrite: bool, quiet: bool, **roles: str | None) -> None:
    """Process SURVEY (any recording navgis reads) or a --project, and write maps."""
    from .. import pipeline

    extra = list(overrides) + _role_overrides(roles)
    if gamma is not None:
        extra.append(f"georef.gamma_deg={gamma!r}")
    if offset is not None:
        try:
            e, n = (float(v) for v in offset.split(","))
        except ValueError:
            raise click.BadParameter(f"{offset!r}: expected two numbers E,N in metres, e.g. 1.5,-2", param_hint="--offset") from None
        extra += [f"georef.offset_e_m={e!r}", f"georef.offset_n_m={n!r}"]
    if control_csv is not None:
        from ..formats.control_points import read_control_points

        extra.append(f"georef.control_points={read_control_points(control_csv)}")
    if crs is not None:
        extra.append(f"export.crs={json.dumps(crs)}")
    if project is not None:
        from ..project import load_project

        if config is not None:
            raise click.UsageError("--project carries its own configuration; give --config or --project, not both")
        proj = load_project(project, extra)
        survey, cfg = survey or proj.survey, proj.config
    else:
        if survey is None:
            raise click.UsageError("give a SURVEY or a --project")
        cfg = _config(config, tuple(extra))
    for out in outputs:
        if out.exists() and not overwrite:
            raise click.UsageError(f"{out} exists; add --overwrite to replace it")
    bar = StageBar(quiet)
    from ..formats.detect import CLOUD_SUFFIXES

    if survey.suffix.lower() in CLOUD_SUFFIXES:
        s, result = _cloud_result(survey, cfg, bar)
    else:
        s = load_survey(survey, cfg)
        result = pipeline.run(s, cfg, bar)
    written = pipeline.export(result, s, list(outputs), overwrite=True, progress=bar)
    bar.close()
    if save_project is not None:
        from ..project import save_project as save

        written.append(save(save_project, survey, cfg))
    if not quiet:
        for p in written:
            click.echo(f"wrote {p}")
        if cfg.georef.control_points:
            from ..geometry.control_points import control_point_residuals

            res = control_point_residuals(list(cfg.georef.control_points), result.georef)
            for cp, r in zip(cfg.georef.control_points, res):
                click.echo(f"control point {cp.name or '?'}: residual {r:.3f} m")
    parts = [p for p in written if "-part" in p.stem and p.suffix.lower() in (".kml", ".kmz")]
    if parts:
        click.echo(f"navgis: note: KML split into {len(parts)} files to stay within Google Maps' limits "
                   "(1,000 features, 10 MB, 3 MB zipped per file)", err=True)


def _cloud_result(path: Path, cfg, bar):  # noqa: ANN001, ANN202
    """A point cloud the user already has: terrain and polygons only, placed by the cloud's own CRS."""
    import numpy as np

    from .. import pipeline
    from ..errors import InputError
    from ..formats.pointcloud import cloud_georeference, read_cloud
    from ..model import GpsFixes, NmeaLog, Rig, Survey

    imported = read_cloud(path)
    georef = cloud_georeference(imported)
    if georef is None:
        raise InputError(f"{path}: the cloud has no CRS, so navgis cannot place it on the Earth; "
                         "use a LAS/LAZ file with its CRS")
    empty = Survey(Rig(f"point cloud {path.name}", None, None), None, None, NmeaLog(np.zeros(0, np.int64), ()), GpsFixes.empty())
    return empty, pipeline.run_cloud(imported.cloud, georef, cfg, str(path), bar)


@cli.command()
@click.argument("survey", type=click.Path(path_type=Path))
@click.option("-o", "--output", "outputs", multiple=True, required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Trajectory file: .tum (timestamp x y z qx qy qz qw, for evo) or .csv. Repeatable.")
@click.option("--map", "map_png", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write the horizontal laser's occupancy grid along the trajectory: a PNG with a world file "
                   "(.pgw, and .prj when the survey has GPS to place it).")
@click.option("--map-cell", type=click.FloatRange(min=0.01, max=1.0), default=0.05, show_default=True,
              help="Occupancy grid cell (m).")
@click.option("--config", type=click.Path(path_type=Path), default=None, help="TOML configuration.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override one config key. Repeatable.")
@click.option("--overwrite", is_flag=True, help="Replace existing outputs.")
@click.option("-q", "--quiet", is_flag=True)
@role_options
@report_errors
def localise(survey: Path, outputs: tuple[Path, ...], map_png: Path | None, map_cell: float, config: Path | None,
             overrides: tuple[str, ...], overwrite: bool, quiet: bool, **roles: str | None) -> None:
    """Localise SURVEY and write its trajectory (TUM or CSV), without the terrain stages."""
    from .. import pipeline
    from ..formats.trajectory_io import write_trajectory_csv, write_tum

    for out in outputs:
        if out.suffix.lower() not in (".tum", ".csv"):
            raise click.BadParameter(f"{out}: expected a .tum or .csv file", param_hint="-o/--output")
        if out.exists() and not overwrite:
            raise click.UsageError(f"{out} exists; add --overwrite to replace it")
    if map_png is not None:
        if map_png.suffix.lower() != ".png":
            raise click.BadParameter(f"{map_png}: expected a .png file", param_hint="--map")
        if map_png.exists() and not overwrite:
            raise click.UsageError(f"{map_png} exists; add --overwrite to replace it")
    cfg = _config(config, tuple(overrides) + tuple(_role_overrides(roles)))
    s = load_survey(survey, cfg)
    bar = StageBar(quiet)
    t0, t1 = s.time_span_ns()
    trajectory = pipeline.localise(s, cfg, t0, t1, bar)
    bar.close()
    for out in outputs:
        written = (write_tum if out.suffix.lower() == ".tum" else write_trajectory_csv)(trajectory, out, overwrite=True)
        if not quiet:
            click.echo(f"wrote {written} ({len(trajectory)} poses, {trajectory.length_m():.1f} m, {trajectory.source})")
    if map_png is not None:
        from ..errors import InputError
        from ..formats.occupancy_io import write_occupancy_png
        from ..process.occupancy import occupancy_grid

        grid = occupancy_grid(s.horizontal, s.rig.horizontal, trajectory, map_cell)
        try:
            georef = pipeline.georeference(trajectory, s, cfg)
        except InputError as e:
            georef = None
            if not quiet:
                click.echo(f"the map stays in the survey's local frame: {e}", err=True)
        write_occupancy_png(grid, map_png, georef, overwrite=True)
        if not quiet:
            where = f"placed by {georef.method.split(':')[0]}" if georef is not None else "local frame"
            click.echo(f"wrote {map_png} ({grid.prob.shape[1]} x {grid.prob.shape[0]} cells of {map_cell} m, {where})")


@cli.command()
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=Path("navgis-demo"),
              show_default=True, help="Folder for the demo's survey and maps.")
@click.option("--scene", type=click.Choice(SCENE_NAMES), default="plaza", show_default=True)
@click.option("--duration", type=click.FloatRange(min=5.0), default=None, help="Seconds to drive (default: the whole path).")
@click.option("-q", "--quiet", is_flag=True)
@report_errors
def demo(out_dir: Path, scene: str, duration: float | None, quiet: bool) -> None:
    """Simulate a survey, process it end to end, write demo.kml, demo.gpkg and demo.png."""
    import time

    from .. import pipeline
    from ..config import NavgisConfig
    from ..evaluate import evaluate
    from ..formats.survey_mcap import read_survey, write_survey
    from ..sim.simulate import SimOptions
    from ..sim.simulate import simulate as run_sim

    out_dir.mkdir(parents=True, exist_ok=True)
    bar = StageBar(quiet)
    survey, truth = run_sim(SimOptions(scene=scene, duration_s=duration), bar)
    survey_path = write_survey(survey, out_dir / "demo.mcap")
    truth_path = truth.save(out_dir / "demo.truth.json")
    t0 = time.perf_counter()
    s = read_survey(survey_path)
    result = pipeline.run(s, NavgisConfig(), bar)
    outputs = [out_dir / "demo.kml", out_dir / "demo.kmz", out_dir / "demo.gpkg"]
    pipeline.export(result, s, outputs, progress=bar)
    elapsed = time.perf_counter() - t0
    bar.close()
    outputs.append(_truth_preview(out_dir / "demo.png", result, s, truth))
    scores = evaluate(out_dir / "demo.gpkg", truth)
    if not quiet:
        click.echo(f"survey:  {survey_path} ({s.summary()})")
        click.echo(f"truth:   {truth_path}")
        for p in outputs:
            click.echo(f"map:     {p}")
        click.echo(f"processed in {elapsed:.2f} s ({s.duration_s / elapsed:.0f}x real time)")
        click.echo(_score_table(scores.as_dict()))


def _truth_preview(path: Path, result, survey, truth) -> Path:  # noqa: ANN001
    """The map with the simulator's truth drawn over it, so the baseline's errors show."""
    import shapely

    from ..export.preview import write_preview
    from ..geometry.georef import geometry_to_lonlat

    outlines = geometry_to_lonlat(shapely.union_all([o.polygon for o in truth.obstacles if o.observed]), truth.georef)
    path_ll = geometry_to_lonlat(shapely.LineString(truth.trajectory.xyz_m[:, :2]), truth.georef)
    title = f"navgis demo: {result.layers.method} terrain, {result.trajectory.source} (black: simulator truth)"
    return write_preview(path, result.layers, result.trajectory, survey.gps, result.georef, title, reference=(outlines, path_ll))


def _score_table(d: dict) -> str:
    labels = {
        "ate_m": "trajectory ATE, georeferenced (m)",
        "ate_local_m": "trajectory ATE after SE(2) alignment (m)",
        "georef_error_m": "georeference error (m)",
        "obstacle_recall": "observed obstacle recall",
        "positive_recall": "  positive",
        "negative_recall": "  negative",
        "obstacle_in_navigable": "true obstacle area inside navigable",
        "navigable_iou": "navigable IoU over observed ground",
        "false_obstacle_area_m2": "false obstacle area (m2)",
        "phantom_people_area_m2": "  of which from people (m2)",
        "aligned_obstacle_recall": "obstacle recall, trajectory-aligned",
        "aligned_obstacle_in_navigable": "obstacle area in navigable, aligned",
        "aligned_navigable_iou": "navigable IoU, aligned",
        "observed_obstacles": "observed true obstacles",
        "predicted_obstacles": "exported obstacles",
    }
    return "\n".join(f"{labels[k]:<42} {'n/a (none to score)' if v is None else v}" for k, v in d.items())


@cli.command("evaluate")
@click.argument("result", type=click.Path(path_type=Path))
@click.option("--truth", type=click.Path(path_type=Path), required=True, help="NAME.truth.json from `navgis simulate`.")
@click.option("--json", "as_json", is_flag=True, help="Print the scores as JSON.")
@report_errors
def evaluate_cmd(result: Path, truth: Path, as_json: bool) -> None:
    """Score RESULT (a navgis GeoPackage) against simulator truth."""
    from ..evaluate import evaluate
    from ..sim.truth import SimTruth

    scores = evaluate(result, SimTruth.load(truth)).as_dict()
    click.echo(json.dumps(scores, indent=2) if as_json else _score_table(scores))


@cli.command()
@click.argument("survey", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option("--config", type=click.Path(path_type=Path), default=None, help="TOML configuration (import roles, rig).")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE")
@role_options
@report_errors
def info(survey: Path, as_json: bool, config: Path | None, overrides: tuple[str, ...], **roles: str | None) -> None:
    """Health report of a recording: streams, rates, gaps, GPS quality, clocks, warnings."""
    from ..formats.detect import open_survey
    from ..health import format_report, health_report

    report = health_report(open_survey(survey, _config(config, tuple(overrides) + tuple(_role_overrides(roles)))))
    click.echo(json.dumps(report, indent=2) if as_json else format_report(report))


@cli.group()
def config() -> None:
    """Inspect the configuration."""


@config.command("dump")
@click.option("--config", "path", type=click.Path(path_type=Path), default=None, help="Start from this TOML file.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE")
@report_errors
def config_dump(path: Path | None, overrides: tuple[str, ...]) -> None:
    """Print the configuration in force as commented TOML."""
    from ..config import dump_config

    click.echo(dump_config(_config(path, overrides)))


@cli.command()
@click.argument("survey", required=False, type=click.Path(path_type=Path))
def gui(survey: Path | None) -> None:
    """Open the desktop app."""
    from ..gui.app import main as gui_main

    sys.exit(gui_main([str(survey)] if survey else []))


from .capture_cmds import capture, emulate  # noqa: E402 - after the group they join

cli.add_command(capture)
cli.add_command(emulate)


def main() -> None:
    try:
        cli(prog_name="navgis")
    except SystemExit as done:   # click ends every command this way
        code = done.code
    else:
        code = 0
    if isinstance(code, str):
        click.echo(code, err=True)
        code = 1
    _exit(code or 0)


def _exit(code: int) -> None:
    """Leave without the interpreter's teardown of every module: with numba, scipy, GDAL and
    pyproj loaded it took 0.3 s of the 5.4 s that `navgis export` with scan matching takes on the
    demo survey. Non-daemon threads are still waited for and the exit handlers still run
    (logging, tqdm), and every output is already closed and renamed into place."""
    import atexit
    import os
    import threading

    for t in threading.enumerate():   # as the interpreter would: wait for the non-daemon threads
        if t is not threading.current_thread() and not t.daemon:
            t.join()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe (`navgis info | head`) or stream
            pass
    os._exit(code)
