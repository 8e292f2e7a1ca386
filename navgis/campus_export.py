"""A campus map's layers and files: the fused layers, each obstacle with the survey that last saw it,
the changes between surveys with their dates, and each survey's path (KML, KMZ, GeoPackage, GeoJSON)."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from shapely.geometry import LineString, MultiPolygon, Point

from . import __version__, pipeline
from .campus import Campus, change_dates, colour, duration_s, path_length_m
from .config import NavgisConfig
from .errors import InputError
from .export.features import (CAMPUS_FIELDS, CAMPUS_ORDER, Feature, LayerSet, area_features, edit_features,
                               lonlat_areas, obstacle_features)
from .geometry.georef import local_to_lonlat
from .model import GpsFixes, MapLayers, Trajectory

_NO_PATH = Trajectory(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), "none")

CAMPUS_SUFFIXES = (".gpkg", ".kmz", ".kml", ".geojson", ".png")


def campus_layers(campus: Campus, config: NavgisConfig) -> tuple[MapLayers, list[dict]]:
    """The fused layers with the campus's hand edits on top, and each obstacle's provenance."""
    from .geometry.edits import apply_edits

    layers, seen = campus.fused.layers, campus.fused.last_seen
    edits, g = list(config.edits.polygons), campus.georef
    about = [{"survey": campus.surveys[k].name, "last_observed": campus.surveys[k].start} for k in seen]
    if not edits:
        return layers, about
    empty = MultiPolygon()
    kept, kept_about = [], []
    for ob, a in zip(layers.obstacles, about):   # one at a time, so each piece keeps its survey
        for part in apply_edits(MapLayers((ob,), empty, empty), edits, g).obstacles:
            if part.point_count or not math.isnan(part.height_m):
                kept.append(part)
                kept_about.append(a)
    whole = apply_edits(layers, edits, g)
    drawn = [o for o in whole.obstacles if o.point_count == 0 and math.isnan(o.height_m)]
    date = {"survey": "hand edit", "last_observed": ""}
    return replace(whole, obstacles=tuple(kept + drawn)), kept_about + [date] * len(drawn)


def campus_layer_set(campus: Campus, config: NavgisConfig,
                     edited: tuple[MapLayers, list[dict]] | None = None) -> LayerSet:
    """`edited`: campus_layers' answer, when the caller has it already."""
    g, d = campus.georef, config.export.decimals
    layers, about = edited or campus_layers(campus, config)
    out: dict[str, tuple[Feature, ...]] = {
        "coverage": area_features("laser coverage", layers.coverage, g, d),
        "navigable": area_features("navigable", layers.navigable, g, d),
        "unknown": area_features("unknown (never observed)", layers.unknown, g, d),
        "obstacles": obstacle_features(layers.obstacles, g, d, about),
    }
    changes = []
    for n, c in enumerate(sorted(campus.fused.changes, key=lambda c: (c.after, c.change, -c.polygon.area))):
        before, after = change_dates(campus, c)
        ll = lonlat_areas(c.polygon, g, d)
        changes.append(Feature(ll, {"change": c.change, "kind": c.kind, "before": before, "after": after,
                                    "before_survey": campus.surveys[c.before].name,
                                    "after_survey": campus.surveys[c.after].name, "area_m2": round(c.polygon.area, 3)},
                               f"{c.change} {n + 1} ({before[:10]} → {after[:10]})"))
    out["changes"] = tuple(changes)
    out["surveys"] = tuple(_survey_feature(campus, k, d) for k in range(len(campus.surveys))
                           if len(campus.surveys[k].run.trajectory) >= 2)
    out["edits"] = edit_features(tuple(config.edits.polygons), d)
    # drawn where they belong (the basemap's lon/lat); residual_m says how far off the campus put them
    out["control_points"] = tuple(
        Feature(Point(round(c.lon_deg, d), round(c.lat_deg, d)),
                {"name": c.name or f"control point {k + 1}", "x_m": c.x_m, "y_m": c.y_m, "residual_m": round(r, 3),
                 "survey": c.survey}, f"{c.name or f'control point {k + 1}'} ({c.survey})")
        for k, (c, r) in enumerate(zip(campus.control_points, campus.control_residuals_m)))
    return LayerSet(out, g, _metadata(campus, config), CAMPUS_ORDER, CAMPUS_FIELDS)


def _survey_feature(campus: Campus, k: int, decimals: int) -> Feature:
    p = campus.surveys[k]
    ll = np.round(local_to_lonlat(p.run.trajectory.xyz_m[:, :2], p.georef), decimals)
    return Feature(LineString(ll), {"name": p.name, "start": p.start, "duration_s": round(duration_s(p), 1),
                                    "length_m": round(path_length_m(p), 1), "placed_by": p.placed_by,
                                    "moved_m": round(p.moved_m(), 3), "colour": colour(k), "note": p.note},
                   f"{p.name} ({p.start[:10]})")


def _metadata(campus: Campus, config: NavgisConfig) -> dict[str, str]:
    g = campus.georef
    first, last = campus.surveys[0], campus.surveys[-1]
    return {
        "navgis_version": __version__,
        "campus_surveys": json.dumps([{"name": p.name, "start": p.start, "hash": p.run.survey_hash,
                                       "placed_by": p.placed_by} for p in campus.surveys]),
        "survey_start_utc": first.start.replace("T", " ").rstrip("Z"),
        "survey_duration_s": f"{sum(duration_s(p) for p in campus.surveys):.1f}",
        "terrain_method": campus.fused.layers.method,
        "localisation": f"{len(campus.surveys)} surveys, {first.start[:10]} to {last.start[:10]}, registered together",
        "georef_method": g.method,
        "georef_origin": f"{g.origin_lat_deg:.8f},{g.origin_lon_deg:.8f}",
        "georef_gamma_deg": f"{g.gamma_deg:.6f}",
        "georef_offset_en_m": f"{g.offset_e_m:.4f},{g.offset_n_m:.4f}",
        "campus_gps_shift_en_m": f"{campus.gps_shift_m[0]:.3f},{campus.gps_shift_m[1]:.3f}",
        "georef_projected_crs": g.projected_crs,
        "config": json.dumps(config.model_dump(mode="json"), sort_keys=True),
    }


def _preview(campus: Campus, config: NavgisConfig, layers: MapLayers, out: Path, overwrite: bool) -> Path:
    """The fused map (`layers`, edited) with every survey's path in its colour and the changes outlined."""
    from .export.preview import MapPanel, write_panels
    from .geometry.georef import lonlat_to_local

    g = campus.georef
    paths = tuple((lonlat_to_local(local_to_lonlat(p.run.trajectory.xyz_m[:, :2], p.georef), g), colour(k),
                   f"{p.name} ({p.start[:10]})") for k, p in enumerate(campus.surveys) if len(p.run.trajectory))
    first, last = campus.surveys[0].start[:10], campus.surveys[-1].start[:10]
    title = (f"{config.export.name}: {len(campus.surveys)} surveys, {first} to {last}; "
             f"{len(campus.fused.changes)} changes")
    panel = MapPanel(layers, _NO_PATH, GpsFixes.empty(), g, title, paths, tuple((c.polygon, c.change) for c in campus.fused.changes))
    return write_panels(out, [panel], overwrite)


TILE_LAYERS = ("coverage", "unknown", "navigable", "obstacles")


def ls_root(ls: LayerSet) -> LayerSet:
    """What a super-overlay's root document draws itself: every layer but the tiled ones."""
    return LayerSet({k: v for k, v in ls.layers.items() if k not in TILE_LAYERS}, ls.georef, ls.metadata,
                    tuple(k for k in ls.order if k not in TILE_LAYERS), ls.schema)


def tile_layer_sets(campus: Campus, config: NavgisConfig) -> list[tuple[str, tuple[float, float, float, float], LayerSet]]:
    """Each tile's own features (cut at its edges), from its stored document alone."""
    import shapely

    from .geometry.campus_tiles import tile_bounds
    from .model import Obstacle
    from .geometry.raster import as_multipolygon

    g, d, out = campus.georef, config.export.decimals, []
    for doc in campus.tiles:
        name = doc["tile"]
        obs = [Obstacle(shapely.from_wkb(o["wkb"]), o["kind"], math.nan if o["height_m"] is None else o["height_m"],
                        o["points"]) for o in doc["obstacles"]]
        about = [{"survey": o["survey"], "last_observed": o["start"]} for o in doc["obstacles"]]
        layers = {"obstacles": obstacle_features(tuple(obs), g, d, about)}
        for k, title in (("coverage", "laser coverage"), ("navigable", "navigable"), ("unknown", "unknown (never observed)")):
            layers[k] = area_features(title, as_multipolygon(shapely.from_wkb(doc[k])), g, d)
        x0, y0, x1, y1 = tile_bounds(name, g, config.export.tile_m)
        corners = local_to_lonlat(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), g)
        bbox = (float(corners[:, 0].min()), float(corners[:, 1].min()), float(corners[:, 0].max()), float(corners[:, 1].max()))
        out.append((name, bbox, LayerSet(layers, g, {}, TILE_LAYERS, CAMPUS_FIELDS)))
    return out


def campus_stamp(campus: Campus) -> str | None:
    """When the newest survey ended (ISO 8601 UTC): the file's date, fixed by its inputs."""
    return pipeline.iso_stamp(max(p.run.end_ns for p in campus.surveys))


def export_campus(campus: Campus, config: NavgisConfig, outputs: list[Path], overwrite: bool = True,
                  progress: pipeline.Progress | None = None) -> list[Path]:
    from .export.geojson import write_geojson
    from .export.gpkg import write_gpkg
    from .export.kml import write_my_maps_kml, write_super_overlay
    from .geometry.georef import resolve_crs

    for out in outputs:
        if out.suffix.lower() not in CAMPUS_SUFFIXES:
            raise InputError(f"{out}: a map of several surveys is written as {', '.join(CAMPUS_SUFFIXES)}; "
                             f"{out.suffix!r} is made per survey for now (export each survey on its own for it)")
    edited = campus_layers(campus, config)   # once, for the layer set and the picture
    ls = campus_layer_set(campus, config, edited)
    name = config.export.name
    written: list[Path] = []
    for k, out in enumerate(outputs):
        suffix = out.suffix.lower()
        if suffix == ".kmz":
            written.append(write_super_overlay(ls_root(ls), tile_layer_sets(campus, config), out, name, overwrite))
        elif suffix == ".kml":   # one file Google My Maps imports whole (the KMZ is for Google Earth)
            written.append(write_my_maps_kml(ls, out, name, overwrite)[0])
        elif suffix == ".png":
            written.append(_preview(campus, config, edited[0], out, overwrite))
        elif suffix == ".gpkg":
            written.append(write_gpkg(ls, out, overwrite, resolve_crs(config.export.crs, campus.georef),
                                      campus_stamp(campus), name, config.export.licence))
        else:
            written.append(write_geojson(ls, out, name, overwrite))
        if progress is not None:
            progress("export", (k + 1) / len(outputs))
    return written
