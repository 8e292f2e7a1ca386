"""One survey of a campus aligned by hand: the app drags the survey as the campus draws it, and what the
drag means becomes that survey's own georeference (`georef.method = manual`) in the campus project, so
`navgis export --project` and the app rebuild it alike. Or a control point is picked on it (a place on
the survey, and where it belongs) and joins the campus's (campus_control.py).

A survey placed by hand is where registration starts from (it snaps onto the surveys it overlaps when
the drag put it within registration's window) and where it stays when none takes it; the surveys
registered with it are not moved by their GPS any more (`campus._hand_placed`). Only its placement
changes, so it is not processed again (`campus.placed_by_config`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .config import PLACEMENT_KEYS
from .errors import InputError
from .geometry.align import weighted_similarity
from .geometry.georef import from_wgs84, local_to_lonlat, lonlat_to_local
from .model import Georeference


def dragged_placement(path_xy: np.ndarray, placed: Georeference, frame: Georeference,
                      dragged: Georeference) -> Georeference:
    """Where a survey goes when the campus, drawn on `frame`, is dragged to `dragged` for it alone: the
    survey's local points `path_xy`, placed by `placed`, land where the drag put them. Returned on the
    survey's own plane (its origin kept), a rigid placement that a manual config reproduces exactly."""
    if len(path_xy) < 2 or np.ptp(path_xy, axis=0).max() < 1.0:
        raise InputError("a survey shorter than a metre cannot be aligned by hand: there is no heading to turn")
    on_frame = lonlat_to_local(local_to_lonlat(path_xy, placed), frame)
    lonlat = local_to_lonlat(on_frame, dragged)
    own = Georeference(placed.origin_lat_deg, placed.origin_lon_deg)
    e, n = from_wgs84(own.projected_crs).transform(lonlat[:, 0], lonlat[:, 1])
    # the drag is rigid on the campus's plane; on the survey's own plane (its tangent at its origin)
    # that is rigid to well under a millimetre over a kilometre, so a rigid fit recovers it
    r, t, _ = weighted_similarity(path_xy, np.column_stack([e, n]), np.ones(len(path_xy)))
    gamma = float(np.degrees(np.arctan2(r[1, 0], r[0, 0])))
    return Georeference(placed.origin_lat_deg, placed.origin_lon_deg, gamma, float(t[0]), float(t[1]), 1.0,
                        "manual: aligned by hand in the campus")


def placement_table(g: Georeference) -> dict[str, object]:
    """The georeference keys that put a survey at `g` (origin, gamma, offsets), as a config table."""
    return {"method": "manual", "origin_lat_deg": g.origin_lat_deg, "origin_lon_deg": g.origin_lon_deg,
            "gamma_deg": g.gamma_deg, "offset_e_m": g.offset_e_m, "offset_n_m": g.offset_n_m}


def set_hand_placement(project: Path, name: str, g: Georeference | None) -> None:
    """The campus project with survey `name` placed at `g` by hand, or (None) placed as the campus places
    it again: its own georeference keys set or taken out, its other settings kept; written atomically."""
    from dataclasses import replace

    from .project import load_campus_project, save_campus_project

    proj = load_campus_project(project)
    names = [s.name for s in proj.surveys]
    if name not in names:
        raise InputError(f"{project}: no survey named {name!r} (it has {', '.join(names)})")
    listed = []
    for s in proj.surveys:
        if s.name == name:
            own = dict(s.overrides or {})
            geo = {k: v for k, v in dict(own.get("georef", {})).items() if k not in PLACEMENT_KEYS}
            if g is not None:
                geo.update(placement_table(g))
            own = {**own, "georef": geo} if geo else {k: v for k, v in own.items() if k != "georef"}
            s = replace(s, overrides=own)
        listed.append(s)
    save_campus_project(project, proj.table or {}, listed)


def add_campus_point(project: Path, survey: str, x_m: float, y_m: float, lon_deg: float, lat_deg: float) -> str:
    """A control point on `survey` (its local frame, as the campus places it) joined to the campus
    project's, written atomically; its name is returned."""
    from .config import ControlPointConfig
    from .project import load_campus_project, save_campus_project

    proj = load_campus_project(project)
    if survey not in [s.name for s in proj.surveys]:
        raise InputError(f"{project}: no survey named {survey!r}")
    table = dict(proj.table or {})
    geo = dict(table.get("georef", {}))
    points = list(geo.get("control_points", []))
    name = f"point {len(points) + 1}"
    points.append(ControlPointConfig(name=name, survey=survey, x_m=x_m, y_m=y_m, lon_deg=lon_deg,
                                     lat_deg=lat_deg).model_dump(mode="json"))
    table["georef"] = {**geo, "control_points": points}
    save_campus_project(project, table, list(proj.surveys))
    return name
