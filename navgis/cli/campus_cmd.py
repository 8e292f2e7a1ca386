"""`navgis export A B C -o campus.gpkg` and `navgis export --project campus.toml [--add D]`: several
surveys of one place as one map (navgis/campus.py); the export command hands over to this."""

from __future__ import annotations

import os
from pathlib import Path

import click

from .common import StageBar


def export_campus(surveys: tuple[Path, ...], project: Path | None, add: tuple[Path, ...], note: str,
                  outputs: tuple[Path, ...], config: Path | None, preset: str | None, extra: list[str],
                  save_project: Path | None, jobs: int | None, rebuild: bool, overwrite: bool, quiet: bool) -> None:
    from ..campus import SurveyInput, build_campus
    from ..campus_export import export_campus as write
    from ..config import load_config
    from ..project import ProjectSurvey, load_campus_project, save_campus_project
    from .main import _check_outputs, _warn_all

    if project is not None and project.exists():
        if config is not None or preset is not None:
            raise click.UsageError("--project carries its own configuration; give --config/--preset or --project, not both")
        proj = load_campus_project(project, extra)
        table, listed, campus_cfg = proj.table or {}, list(proj.surveys), proj.config
    else:
        if project is not None and not add:
            raise click.UsageError(f"{project} does not exist; create it with --add SURVEY (or list the SURVEYs)")
        campus_cfg = load_config(config, extra, preset=preset)
        table, listed = campus_cfg.model_dump(mode="json", exclude_none=True), []
    from ..campus_control import need_surveys

    need_surveys(campus_cfg.georef.control_points, "the campus's configuration")
    have = {s.path.resolve() for s in listed}
    for path in list(surveys) + list(add):
        if not path.exists():
            raise click.BadParameter(f"{path}: no such survey", param_hint="SURVEY")
        if path.resolve() in have:
            raise click.UsageError(f"{path} is listed twice" + (f" (it is in {project.name} already)" if project else ""))
        have.add(path.resolve())
        listed.append(ProjectSurvey(path.resolve(), path.stem, campus_cfg, note if path in add else ""))
    target = save_project if save_project is not None else (project if add else None)
    _check_outputs(list(outputs) + ([save_project] if save_project is not None else []),
                   [s.path for s in listed] + [project], overwrite)
    bar = StageBar(quiet)
    items = [SurveyInput(s.name, s.config, path=s.path, note=s.note) for s in listed]
    from ..formats.campus_store import CampusStore

    store = CampusStore.beside(target or project) if (target or project) is not None else None
    campus = build_campus(items, jobs=jobs or min(len(items), os.cpu_count() or 1), progress=bar, store=store,
                          rebuild=rebuild, tile_m=campus_cfg.export.tile_m)
    written = write(campus, campus_cfg, list(outputs), overwrite=True, progress=bar)
    bar.close()
    _warn_all(campus.warnings)
    if target is not None:
        written.append(save_campus_project(target, table, listed, overwrite=True))
    if not quiet:
        for p in campus.surveys:
            how = "processed" if p.name in campus.processed else "from the store"
            click.echo(f"{p.name}: {p.start}, {how}, placed by {p.placed_by} (moved {p.moved_m():.2f} m from its own GPS)")
        for c, r in zip(campus.control_points, campus.control_residuals_m):
            click.echo(f"control point {c.name or '?'} on {c.survey}: residual {r:.3f} m")
        click.echo(f"{len(campus.tiles)} tiles of {campus_cfg.export.tile_m:g} m, {len(campus.rebuilt)} fused this time")
        appeared = sum(c.change == "appeared" for c in campus.fused.changes)
        click.echo(f"{len(campus.fused.layers.obstacles)} obstacles; {appeared} appeared and "
                   f"{len(campus.fused.changes) - appeared} disappeared between surveys")
        for p in written:
            click.echo(f"wrote {p}")
