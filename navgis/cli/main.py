"""`navgis` command group. Heavy imports stay inside the commands so `--help` is instant."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from .. import __version__
from .common import StageBar, config_options, load_survey, report_errors

SCENE_NAMES = ("plaza", "ramp", "open")


class SceneName(click.ParamType):
    """A named scene, random-SEED (a random campus patch) or campus-SEED (a whole campus)."""

    name = "scene"

    def convert(self, value, param, ctx):  # noqa: ANN001, ANN201 - click's signature
        v = str(value)
        if value in SCENE_NAMES or any(v.startswith(p) and v[len(p):].isdigit() for p in ("random-", "campus-")):
            return value
        self.fail(f"{value!r}: expected one of {', '.join(SCENE_NAMES)}, random-SEED (a random campus patch, "
                  "e.g. random-7) or campus-SEED (a whole campus, driven a block per survey with --route)", param, ctx)

    def get_metavar(self, param, ctx=None):  # noqa: ANN001, ANN201 - click's signature
        return "[" + "|".join(SCENE_NAMES) + "|random-SEED|campus-SEED]"
ROLE_OPTIONS = ("horizontal_topic", "inclined_topic", "gps_topic", "odometry_topic")


def role_options(fn):  # noqa: ANN001, ANN201 - a click decorator
    """--horizontal-topic and friends: the [imports] config keys, for one run."""
    for name in reversed(ROLE_OPTIONS):
        fn = click.option(f"--{name.replace('_', '-')}", name, default=None, metavar="TOPIC",
                          help=f"Override imports.{name} (ROS bags).")(fn)
    return fn


def preset_option(fn):  # noqa: ANN001, ANN201 - a click decorator
    """--preset NAME: a method set as a whole, under any --config and --set."""
    from ..presets import PRESET_HELP, PRESETS

    names = "; ".join(f"'{k}': {v}" for k, v in PRESET_HELP.items())
    return click.option("--preset", type=click.Choice(list(PRESETS)), default=None,
                        help=f"Start from a named method set ({names}). Default: navgis.")(fn)


def _warn_all(messages) -> None:  # noqa: ANN001 - an iterable of str
    for m in messages:
        click.echo(f"navgis: warning: {m}", err=True)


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
@click.option("--scene", type=SceneName(), default="plaza", show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--duration", type=click.FloatRange(min=1.0), default=None, help="Seconds to drive (default: the whole path).")
@click.option("--laps", type=click.IntRange(1, 20), default=1, show_default=True, help="Times round the scene's loop.")
@click.option("--sensor-effects", is_flag=True, help="Real Hokuyos' ways: mixed pixels at edges, glass and dark paint "
              "without returns, foliage, noise that grows with range.")
@click.option("--wrong-rig", "wrong_rig", type=int, default=None, metavar="SEED",
              help="Record a rig wrong by a random error from SEED (up to 3 deg, 5 cm, 50 ms, a 0.3 m lever arm), "
                   "the data as the true rig saw them: a survey to try navgis calibrate on.")
@click.option("--days-later", type=click.FloatRange(min=0.0), default=0.0, show_default=True,
              help="Start this many days after the simulator's first survey (a later survey of the same place).")
@click.option("--start-at", type=click.FloatRange(0.0, 1.0), default=0.0, show_default=True,
              help="Start this far round the scene's loop (0.5: from its other end).")
@click.option("--reverse", is_flag=True, help="Drive the loop the other way round.")
@click.option("--route", type=click.IntRange(min=0), default=None, metavar="K",
              help="A campus scene's K-th drive, once round one of its blocks (0-7; each shares a walkway with "
                   "the one before it).")
@click.option("--change", "changes", multiple=True, metavar="SPEC",
              help="Change the scene before this survey: 'move NAME DX,DY', 'remove NAME' or 'add NAME X,Y W,D H' "
                   "(metres, in the scene's frame). Repeatable.")
@click.option("--overwrite", is_flag=True, help="Replace existing files.")
@click.option("-q", "--quiet", is_flag=True)
@report_errors
def simulate(output: Path, scene: str, seed: int, duration: float | None, laps: int, sensor_effects: bool,
             wrong_rig: int | None, days_later: float, start_at: float, reverse: bool, route: int | None,
             changes: tuple[str, ...], overwrite: bool, quiet: bool) -> None:
    """Simulate a survey of a campus scene, with its ground truth."""
    from ..formats.survey_mcap import write_survey
    from ..sim.simulate import SimOptions
    from ..sim.simulate import simulate as run_sim

    _check_suffix(output, ".mcap")
    _check_outputs([output, truth_path_for(output)], [], overwrite)   # the truth beside it too, before simulating
    bar = StageBar(quiet)
    opts = SimOptions(scene=scene, seed=seed, duration_s=duration, laps=laps, sensor_effects=sensor_effects,
                      days_later=days_later, start_fraction=start_at, reverse=reverse, changes=changes, route=route)
    from ..sim.campus_scene import on_route
    from ..sim.scene import changed, scene_named

    if route is not None:
        try:
            on_route(scene_named(scene), route)
        except ValueError as err:
            raise click.BadParameter(str(err), param_hint="--route") from None
    if changes:
        try:   # before simulating: a change that does not apply is the user's words, named
            changed(scene_named(scene), changes)
        except ValueError as err:
            raise click.BadParameter(str(err), param_hint="--change") from None
    survey, truth = run_sim(opts, bar)
    if wrong_rig is not None:
        import numpy as np

        from ..sim.miscalibrate import RigError, miscalibrated

        survey = miscalibrated(survey, RigError.random(np.random.default_rng(wrong_rig)))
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


def _config(config: Path | None, overrides: tuple[str, ...], preset: str | None = None):  # noqa: ANN202
    from ..config import load_config

    return load_config(config, list(overrides), preset=preset)


@cli.command("export")
@click.argument("surveys", nargs=-1, type=click.Path(path_type=Path))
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
@click.option("--crs", default=None, metavar="CRS", help="CRS of the .gpkg (EPSG:4326 by default), utm, or any EPSG code such as EPSG:3763; .tif and "
                   ".laz need metres, so they are in the survey's UTM zone unless this is a projected CRS.")
@click.option("--save-project", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also save the survey and the configuration in force as a project file.")
@click.option("--add", "add", multiple=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Add this survey to the campus --project (created if missing), then rebuild. Repeatable.")
@click.option("--note", default="", help="With --add: a note kept with the added survey (what changed, who drove).")
@click.option("--jobs", type=click.IntRange(1, 64), default=None,
              help="Worker processes for several surveys (default: one per core).")
@click.option("--rebuild", is_flag=True, help="Campus project: place every survey again (the GPS of all of them "
              "moves the campus), instead of keeping the placed ones where they are.")
@click.option("--overwrite", is_flag=True, help="Replace existing outputs.")
@click.option("-q", "--quiet", is_flag=True)
@preset_option
@role_options
@report_errors
def export_cmd(surveys: tuple[Path, ...], outputs: tuple[Path, ...], project: Path | None, config: Path | None,
               overrides: tuple[str, ...], gamma: float | None, offset: str | None, control_csv: Path | None,
               crs: str | None, save_project: Path | None, add: tuple[Path, ...], note: str, jobs: int | None,
               rebuild: bool, overwrite: bool, quiet: bool, preset: str | None, **roles: str | None) -> None:
    """Process SURVEY (any recording navgis reads) or a --project, and write maps. Several SURVEYs, or a
    campus project, are registered together and fused into one map, the newest survey deciding where
    the place changed, with a layer of what changed."""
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
    from ..project import is_campus_project

    if len(surveys) > 1 or add or (project is not None and project.exists() and is_campus_project(project)):
        from .campus_cmd import export_campus

        return export_campus(surveys, project, add, note, outputs, config, preset, extra, save_project, jobs,
                             rebuild, overwrite, quiet)
    survey = surveys[0] if surveys else None
    if project is not None:
        from ..project import load_project

        if config is not None or preset is not None:
            raise click.UsageError("--project carries its own configuration; give --config/--preset or --project, "
                                   "not both (--set still applies on top of the project)")
        proj = load_project(project, extra)
        survey, cfg = survey or proj.survey, proj.config
    else:
        if survey is None:
            raise click.UsageError("give a SURVEY or a --project")
        cfg = _config(config, tuple(extra), preset)
    from ..export.rasters import geotiff_side_files

    beside = [f for o in outputs if o.suffix.lower() == ".tif" for f in geotiff_side_files(o)]
    _check_outputs(list(outputs) + beside + ([save_project] if save_project is not None else []), [survey, project],
                   overwrite)
    if save_project is not None and save_project.suffix.lower() != ".toml":
        raise click.BadParameter(f"{save_project}: a project is a .toml file", param_hint="--save-project")
    bar = StageBar(quiet)
    from ..formats.detect import CLOUD_SUFFIXES

    if survey.suffix.lower() in CLOUD_SUFFIXES:
        s, result = _cloud_result(survey, cfg, bar)
    else:
        s = load_survey(survey, cfg)
        result = pipeline.run(s, cfg, bar)
    written = pipeline.export(result, s, list(outputs), overwrite=True, progress=bar)
    bar.close()
    _warn_all(result.warnings)
    if save_project is not None:
        from ..project import save_project as save

        written.append(save(save_project, survey, cfg, overwrite=overwrite))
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


def _check_outputs(outputs: list[Path], inputs: list[Path | None], overwrite: bool) -> None:
    """Before any work: no output is an input or another output, and none exists unless --overwrite."""
    seen: dict[Path, Path] = {}
    sources = {p.resolve(): p for p in inputs if p is not None and p.exists()}
    for out in outputs:
        key = out.resolve()
        if key in sources:
            raise click.UsageError(f"{out} is the input {sources[key]}; navgis never writes over what it reads")
        if key in seen:
            raise click.UsageError(f"{out} is given twice as an output ({seen[key]} and {out})")
        seen[key] = out
        if out.exists() and not overwrite:
            raise click.UsageError(f"{out} exists; add --overwrite to replace it")
        if not out.parent.is_dir() and str(out.parent):
            raise click.UsageError(f"{out}: folder {out.parent} does not exist")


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
                   "(.pgw), a ROS map_server YAML (.yaml), and, when the survey has GPS to place it, its CRS for GDAL and "
                   "QGIS (.png.aux.xml) and for ESRI readers (.prj). Cropped to what the laser saw.")
@click.option("--map-cell", type=click.FloatRange(min=0.01, max=1.0), default=0.05, show_default=True,
              help="Occupancy grid cell (m).")
@config_options()
@preset_option
@role_options
@report_errors
def localise(survey: Path, outputs: tuple[Path, ...], map_png: Path | None, map_cell: float, config: Path | None,
             overrides: tuple[str, ...], overwrite: bool, quiet: bool, preset: str | None, **roles: str | None) -> None:
    """Localise SURVEY and write its trajectory (TUM or CSV), without the terrain stages."""
    from .. import pipeline
    from ..formats.trajectory_io import write_trajectory_csv, write_tum

    for out in outputs:
        if out.suffix.lower() not in (".tum", ".csv"):
            raise click.BadParameter(f"{out}: expected a .tum or .csv file", param_hint="-o/--output")
    if map_png is not None and map_png.suffix.lower() != ".png":
        raise click.BadParameter(f"{map_png}: expected a .png file", param_hint="--map")
    from ..formats.occupancy_io import side_files

    _check_outputs(list(outputs) + ([map_png, *side_files(map_png)] if map_png is not None else []), [survey], overwrite)
    cfg = _config(config, tuple(overrides) + tuple(_role_overrides(roles)), preset)
    s = load_survey(survey, cfg)
    bar = StageBar(quiet)
    t0, t1 = s.time_span_ns()
    said: list[str] = []
    trajectory = pipeline.localise(s, cfg, t0, t1, bar, said.append)
    bar.close()
    _warn_all(said)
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
            georef = pipeline.georeference(trajectory, s, cfg, said.append)
            _warn_all(w for w in said if w.startswith("georeference:"))
        except InputError as e:
            georef = None
            if not quiet:
                click.echo(f"the map stays in the survey's local frame: {e}", err=True)
        _, (width, height) = write_occupancy_png(grid, map_png, georef, overwrite=True)
        if not quiet:
            where = f"placed by {georef.method.split(':')[0]}" if georef is not None else "local frame"
            click.echo(f"wrote {map_png} ({width} x {height} cells of {map_cell} m, {where}) and "
                       f"{map_png.with_suffix('.yaml').name} for ROS map_server")


@cli.command()
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=Path("navgis-demo"),
              show_default=True, help="Folder for the demo's survey and maps.")
@click.option("--scene", type=SceneName(), default="plaza", show_default=True)
@click.option("--duration", type=click.FloatRange(min=5.0), default=None, help="Seconds to drive (default: the whole path).")
@click.option("-q", "--quiet", is_flag=True)
@report_errors
def demo(out_dir: Path, scene: str, duration: float | None, quiet: bool) -> None:
    """Simulate a survey; process it with navgis's defaults and with the thesis's preset; score both."""
    from ..demo import difference_line, georeference_note, run_demo, score_table, speed_line

    bar = StageBar(quiet)
    d = run_demo(out_dir, scene, duration, bar)
    bar.close()
    if quiet:
        return
    click.echo(f"survey:  {d.survey_path} ({d.survey.summary()})")
    click.echo(f"truth:   {d.truth_path}")
    for r in d.runs:
        click.echo(f"{r.key + ':':<8} " + ", ".join(str(p) for p in r.outputs))
    click.echo(f"points:  {d.control_points_path} (the control points, as if read off an orthophoto)")
    click.echo(f"picture: {d.picture} (navgis beside the thesis, the truth in black)")
    click.echo("")
    click.echo(score_table(d))
    click.echo("")
    click.echo(difference_line(d))
    click.echo(georeference_note(d))
    click.echo(speed_line(d))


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
        "aligned_false_obstacle_area_m2": "false obstacle area, aligned (m2)",
        "aligned_phantom_people_area_m2": "  of which from people, aligned (m2)",
        "aligned_negative_recall": "negative obstacle recall, aligned",
        "aligned_reachable_iou": "navigable IoU, aligned, of reachable ground",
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
    """Health report of a recording: streams, rates, gaps, GPS quality, clocks, warnings. Of a campus
    project: its surveys, how each was placed, its control points' residuals, its tiles."""
    from ..formats.detect import open_survey
    from ..health import format_report, health_report

    roles_set = tuple(overrides) + tuple(_role_overrides(roles))
    if survey.suffix == ".toml":
        from ..project import is_campus_project, load_project

        if is_campus_project(survey):
            from ..campus_info import campus_report, format_campus_report

            report, fmt = campus_report(survey), format_campus_report
        else:   # a one-survey project: its recording, read as the project reads it
            proj = load_project(survey, list(roles_set))
            report, fmt = health_report(open_survey(proj.survey, proj.config)), format_report
    else:
        report, fmt = health_report(open_survey(survey, _config(config, roles_set))), format_report
    click.echo(json.dumps(report, indent=2) if as_json else fmt(report))


@cli.group()
def config() -> None:
    """Inspect the configuration."""


@config.command("dump")
@click.option("--config", "path", type=click.Path(path_type=Path), default=None, help="Start from this TOML file.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE")
@preset_option
@report_errors
def config_dump(path: Path | None, overrides: tuple[str, ...], preset: str | None) -> None:
    """Print the configuration in force as commented TOML (the defaults: navgis's own methods)."""
    from ..config import dump_config

    click.echo(dump_config(_config(path, overrides, preset)))


@cli.command()
@click.argument("survey", required=False, type=click.Path(path_type=Path))
def gui(survey: Path | None) -> None:
    """Open the desktop app."""
    from ..gui.app import main as gui_main

    sys.exit(gui_main([str(survey)] if survey else []))


from .calibrate_cmd import calibrate  # noqa: E402 - after the group it joins
from .capture_cmds import capture, emulate  # noqa: E402 - after the group they join
from .register_cmd import register  # noqa: E402

cli.add_command(calibrate)
cli.add_command(capture)
cli.add_command(emulate)
cli.add_command(register)


def _stop_cleanly(signum: int, _frame) -> None:  # noqa: ANN001 - a signal handler
    """SIGTERM, SIGHUP: unwind like an error, so every half-written temporary file is removed and
    the previous outputs stay as they were."""
    import signal

    click.echo(f"navgis: stopped by {signal.Signals(signum).name}; nothing was half-written", err=True)
    raise SystemExit(128 + signum)


def _stop_at_exit(signum: int, _frame) -> None:  # noqa: ANN001 - a signal handler
    import os
    import signal

    try:
        sys.stderr.write(f"navgis: stopped by {signal.Signals(signum).name} as it finished; its outputs were complete\n")
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
    os._exit(128 + signum)


def main() -> None:
    import signal

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _stop_cleanly)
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
    import signal
    import threading

    # From here every output is in place: a stop now ends the process at once. Unwinding (the
    # handler above) inside an exit handler printed "Exception ignored in atexit callback" and a
    # traceback, when a SIGTERM came in the last moments of an export.
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _stop_at_exit)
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
