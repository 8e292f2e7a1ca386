"""`navgis calibrate`: the rig estimated from a survey, written as a config the other commands take."""

from __future__ import annotations

import json
from pathlib import Path

import click

from .common import StageBar, load_survey, report_errors


@click.command()
@click.argument("survey", type=click.Path(path_type=Path))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the configuration in force with the calibrated [rig] (and georef.gps_latency_s) to this "
                   "TOML file; give it to export, localise and info with --config.")
@click.option("--figure", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="PNG of the inclined laser's ground through the recorded and the calibrated rig.")
@click.option("--config", type=click.Path(path_type=Path), default=None,
              help="TOML configuration; its [rig] is the prior (the rig to start from).")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override one config key. Repeatable.")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option("--overwrite", is_flag=True, help="Replace existing outputs.")
@click.option("-q", "--quiet", is_flag=True)
@report_errors
def calibrate(survey: Path, output: Path | None, figure: Path | None, config: Path | None, overrides: tuple[str, ...],
              as_json: bool, overwrite: bool, quiet: bool) -> None:
    """Estimate the rig from SURVEY itself: the inclined laser's mount and clock, the horizontal laser's
    yaw (and tilt, where it meets level ground), the odometry's scale and steering bias, the GPS lever arm
    and latency; with which of them this survey can see. What it cannot see keeps its recorded value."""
    from ..config import dump_config, load_config
    from ..export.atomic import atomic_path
    from ..process.calibrate.report import format_calibration
    from ..process.calibrate.run import calibrate as run_calibration
    from .main import _check_outputs

    for path, suffix in ((output, ".toml"), (figure, ".png")):
        if path is not None and path.suffix.lower() != suffix:
            raise click.BadParameter(f"{path}: expected a {suffix} file")
    _check_outputs([p for p in (output, figure) if p is not None], [survey, config], overwrite)
    cfg = load_config(config, list(overrides))
    s = load_survey(survey, cfg)
    bar = StageBar(quiet or as_json)
    cal = run_calibration(s, cfg, bar)
    bar.close()
    if as_json:
        click.echo(json.dumps({"parameters": [p.row() for p in cal.parameters], "notes": list(cal.notes),
                               "stats": cal.stats}, indent=2))
    elif not quiet:
        click.echo(format_calibration(cal))
    if output is not None:
        text = dump_config(cal.config)
        header = "\n".join(f"# {line}" for line in format_calibration(cal).splitlines())
        with atomic_path(output, overwrite=True) as tmp:
            tmp.write_text(f"# navgis calibrate {survey.name}\n{header}\n\n{text}", encoding="utf-8")
        if not quiet and not as_json:
            click.echo(f"wrote {output} (use it with --config {output})")
    if figure is not None and s.inclined is not None and s.rig.inclined is not None:
        from ..process.calibrate.inclined import sample_returns
        from ..process.calibrate.report import write_figure
        from ..rig_settings import config_mount

        views = []
        for m in (s.rig.inclined.mount, config_mount(cal.config.rig, "inclined")):
            r = sample_returns(s.inclined, m, 40_000)
            views.append(r.p @ m[:3, :3].T + m[:3, 3])
        write_figure(figure, views[0], views[1], f"{survey.name}: the inclined laser's returns in base_link")
        if not quiet and not as_json:
            click.echo(f"wrote {figure}")
