"""`navgis register`: a later survey placed on an earlier one's map, as control points in a config."""

from __future__ import annotations

from pathlib import Path

import click

from .common import StageBar, config_options, load_survey, report_errors


@click.command()
@click.argument("earlier", type=click.Path(path_type=Path))
@click.argument("later", type=click.Path(path_type=Path))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the configuration in force with the control points that put LATER on EARLIER's map to "
                   "this TOML file; export LATER with --config it.")
@click.option("--window", type=float, default=8.0, show_default=True,
              help="How far (m) LATER may lie from where its GPS puts it, relative to EARLIER.")
@config_options("TOML configuration for both surveys.")
@report_errors
def register(earlier: Path, later: Path, output: Path | None, window: float, config: Path | None,
             overrides: tuple[str, ...], overwrite: bool, quiet: bool) -> None:
    """Place LATER where it belongs on EARLIER's map: each is localised and placed by its own GPS,
    then LATER's laser map is found in EARLIER's where they overlap (a few centimetres, where their
    GPS put them metres apart)."""
    from .. import pipeline
    from ..config import GeorefConfig, dump_config, load_config
    from ..export.atomic import atomic_path
    from ..process.register import register as run_register
    from .main import _check_outputs

    if output is not None and output.suffix.lower() != ".toml":
        raise click.BadParameter(f"{output}: expected a .toml file")
    _check_outputs([output] if output else [], [earlier, later, config], overwrite)
    cfg = load_config(config, list(overrides))
    bar = StageBar(quiet)
    placed = []
    for path in (earlier, later):
        s = load_survey(path, cfg)
        t0, t1 = s.time_span_ns()
        tr = pipeline.localise(s, cfg, t0, t1, bar)
        placed.append((s, tr, pipeline.georeference(tr, s, cfg)))
    bar.close()
    reg = run_register(placed[0], placed[1], window_m=window)
    if not quiet:
        e, n = reg.shift_m
        click.echo(f"{later.name} on {earlier.name}: moved {(e * e + n * n) ** 0.5:.2f} m (east {e:+.3f}, north {n:+.3f} m) "
                   f"and turned {reg.turn_deg:+.3f}°; {reg.hit_ratio:.0%} of its {reg.points:,} points land on "
                   f"{earlier.name}'s walls, over {reg.overlap:.0%} of it")
    if output is not None:
        geo = GeorefConfig.model_validate({**cfg.georef.model_dump(), "control_points": [c.model_dump() for c in
                                                                                          reg.control_points],
                                           "control_fit": "rigid"})
        text = dump_config(cfg.model_copy(update={"georef": geo}))
        with atomic_path(output, overwrite=True) as tmp:
            tmp.write_text(f"# navgis register {earlier.name} {later.name}: {len(reg.control_points)} control points "
                           f"put {later.name} on {earlier.name}'s map\n\n{text}", encoding="utf-8")
        if not quiet:
            click.echo(f"wrote {output} (export {later.name} with --config {output})")
