"""Control points for a whole campus: a place on one survey (its local x, y, as navgis draws that survey
alone) and where it belongs (lon/lat read off an orthophoto or surveyed). Each group of surveys
registered together moves as one, rigidly, so that its points land where they belong: one point
shifts it, two or more turn it too. A group with no point keeps what the GPS of all its surveys says.

The points are the campus configuration's `georef.control_points` that name their survey. The campus
table is merged into every survey's own, so they are taken out of each survey's config first: there,
a survey's own control points are in its own frame and place it alone.
"""

from __future__ import annotations

import numpy as np

from .config import ControlPointConfig, NavgisConfig
from .errors import ConfigError, InputError
from .geometry.align import weighted_similarity


def campus_points(configs: list[NavgisConfig], names: list[str]
                  ) -> tuple[list[NavgisConfig], tuple[ControlPointConfig, ...]]:
    """Each config without the campus's control points, and those points (each once, in order)."""
    points: list[ControlPointConfig] = []
    out = []
    for cfg in configs:
        mine = [p for p in cfg.georef.control_points if not p.survey]
        points += [p for p in cfg.georef.control_points if p.survey and p not in points]
        out.append(cfg if len(mine) == len(cfg.georef.control_points) else
                   cfg.model_copy(update={"georef": cfg.georef.model_copy(update={"control_points": mine})}))
    unknown = sorted({p.survey for p in points} - set(names))
    if unknown:
        raise InputError(f"control point {next(p.name for p in points if p.survey == unknown[0])!r} names survey "
                         f"{unknown[0]!r}, which the campus does not have (it has {', '.join(names)})")
    return out, tuple(points)


def rigid_motion(at: np.ndarray, to: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) with R @ at + t closest to `to` (one plane): a shift for one point or points closer than a
    metre together (they say nothing of a turn), else a rigid least-squares fit."""
    if len(at) < 2 or np.ptp(at, axis=0).max() < 1.0:
        return np.eye(2), np.mean(to - at, axis=0)
    r, t, _ = weighted_similarity(at, to, np.ones(len(at)))
    return r, t


def need_surveys(points: list[ControlPointConfig] | tuple[ControlPointConfig, ...], where: str) -> None:
    """A campus's own control points must each say which survey's frame they are in."""
    bare = [p for p in points if not p.survey]
    if bare:
        raise ConfigError(f"{where}: control point {bare[0].name or 1!r} names no survey; a campus's control points say "
                          "which survey's local frame x_m, y_m are in (survey = NAME, or a survey column in the CSV)")
