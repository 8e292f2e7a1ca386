"""The exported layers as plain features in WGS84, built once and written by every exporter.

Building them once is what makes the KML and the GeoPackage carry the same geometries and
attributes, whichever writer (CLI or GUI) asked for them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Point, Polygon

from ..geometry.georef import geometry_to_lonlat, local_to_lonlat
from ..geometry.raster import as_multipolygon
from ..model import Georeference, GpsFixes, MapLayers, Trajectory

# Layer order is drawing order in Google Earth: areas first, then lines and points on top.
LAYER_ORDER = ("coverage", "unknown", "navigable", "obstacles", "edits", "trajectory", "trajectory_poses", "gps_fixes",
               "control_points")
LAYER_TITLES = {"coverage": "Laser coverage", "unknown": "Unknown (never observed)", "navigable": "Navigable",
                "obstacles": "Obstacles", "trajectory": "Trajectory", "trajectory_poses": "Trajectory poses",
                "gps_fixes": "GPS fixes", "control_points": "Control points", "edits": "Hand edits"}
# Attribute schema of each layer, so an empty layer is still written with its columns.
LAYER_FIELDS: dict[str, tuple[tuple[str, type], ...]] = {
    "coverage": (("area_m2", float),),
    "navigable": (("area_m2", float),),
    "unknown": (("area_m2", float),),
    "obstacles": (("kind", str), ("height_m", float), ("area_m2", float), ("point_count", int)),
    "trajectory": (("length_m", float), ("source", str), ("mean_quality", float)),
    "trajectory_poses": (("time_s", float), ("heading_deg", float), ("quality", float)),
    "gps_fixes": (("time_s", float), ("quality", int), ("hdop", float), ("satellites", int), ("residual_m", float)),
    "control_points": (("name", str), ("x_m", float), ("y_m", float), ("residual_m", float)),
    "edits": (("kind", str), ("reason", str), ("date", str), ("area_m2", float)),
}
# A map fused from several surveys (campus.py): no single trajectory, but each survey's path with its
# date, what changed between them, and each obstacle with the survey that last saw it.
CAMPUS_ORDER = ("coverage", "unknown", "navigable", "obstacles", "changes", "edits", "surveys", "control_points")
CAMPUS_FIELDS: dict[str, tuple[tuple[str, type], ...]] = {
    "obstacles": LAYER_FIELDS["obstacles"] + (("survey", str), ("last_observed", str)),
    "changes": (("change", str), ("kind", str), ("before", str), ("after", str), ("before_survey", str),
                ("after_survey", str), ("area_m2", float)),
    "surveys": (("name", str), ("start", str), ("duration_s", float), ("length_m", float), ("placed_by", str),
                ("moved_m", float), ("colour", str), ("note", str)),
    "control_points": LAYER_FIELDS["control_points"] + (("survey", str),),
}
LAYER_TITLES.update({"changes": "Changes between surveys", "surveys": "Surveys"})


@dataclass(frozen=True)
class Feature:
    geometry: shapely.Geometry  # lon/lat, EPSG:4326
    properties: dict[str, Any]
    name: str = ""


@dataclass(frozen=True)
class LayerSet:
    layers: dict[str, tuple[Feature, ...]]
    georef: Georeference
    metadata: dict[str, str]
    order: tuple[str, ...] = LAYER_ORDER          # the layers written, in drawing order (every one, empty or not)
    schema: dict[str, tuple[tuple[str, type], ...]] | None = None   # fields that differ from LAYER_FIELDS

    def count(self) -> int:
        return sum(len(v) for v in self.layers.values())

    def fields(self, layer: str) -> tuple[tuple[str, type], ...]:
        return (self.schema or {}).get(layer, LAYER_FIELDS.get(layer, ()))


def _rounded(geom: shapely.Geometry, decimals: int) -> shapely.Geometry:
    # Rounding is done once here so that every writer emits the same coordinates.
    return shapely.transform(geom, lambda c: np.round(c, decimals))


def lonlat_areas(geom: shapely.Geometry, g: Georeference, decimals: int) -> MultiPolygon:
    """Local polygons as rounded lon/lat, outer rings counter-clockwise. Rounding to ~1 cm can pinch a
    ring; make_valid may then return a collection, of which the areal parts are kept (as_multipolygon
    looks inside nested multipolygons too)."""
    return shapely.orient_polygons(as_multipolygon(_rounded(geometry_to_lonlat(geom, g), decimals)))


def area_features(name: str, geom: MultiPolygon, g: Georeference, decimals: int) -> tuple[Feature, ...]:
    if geom.is_empty:
        return ()
    return (Feature(lonlat_areas(geom, g, decimals), {"area_m2": round(float(geom.area), 2)}, name),)


def obstacle_features(obstacles: tuple, g: Georeference, decimals: int, extra: list[dict] | None = None
                      ) -> tuple[Feature, ...]:
    """Obstacles by kind, then largest first; `extra`: more attributes of each (a fused map's provenance)."""
    feats = []
    order = sorted(range(len(obstacles)), key=lambda k: (obstacles[k].kind, -obstacles[k].area_m2))
    for n, k in enumerate(order):
        ob = obstacles[k]
        ll = shapely.orient_polygons(_rounded(geometry_to_lonlat(ob.polygon, g), decimals))
        if not ll.is_valid:
            ll = shapely.orient_polygons(as_multipolygon(ll))
        label = "height_m" if ob.kind == "positive" else "depth_m"
        title = (f"{ob.kind} obstacle {n + 1} ({label} {ob.height_m:.2f})" if ob.point_count
                 else f"obstacle {n + 1} (drawn by hand)")
        feats.append(Feature(ll, {"kind": ob.kind, "height_m": ob.height_m, "area_m2": round(ob.area_m2, 3),
                                  "point_count": ob.point_count, **(extra[k] if extra else {})}, title))
    return tuple(f for f in feats if not f.geometry.is_empty)


def build_layer_set(layers: MapLayers, trajectory: Trajectory, gps: GpsFixes, g: Georeference,
                    metadata: dict[str, str], decimals: int = 7, pose_rate_hz: float = 2.0,
                    gps_residuals_m: np.ndarray | None = None, control_points: tuple = (),
                    control_residuals_m: np.ndarray | None = None, edits: tuple = ()) -> LayerSet:
    out: dict[str, tuple[Feature, ...]] = {}
    out["coverage"] = area_features("laser coverage", layers.coverage, g, decimals)
    out["navigable"] = area_features("navigable", layers.navigable, g, decimals)
    out["unknown"] = area_features("unknown (never observed)", layers.unknown, g, decimals)
    out["obstacles"] = obstacle_features(layers.obstacles, g, decimals)
    if len(trajectory) >= 2:
        ll = np.round(local_to_lonlat(trajectory.xyz_m[:, :2], g), decimals)
        out["trajectory"] = (Feature(LineString(ll), {"length_m": round(trajectory.length_m(), 2),
                                                       "source": trajectory.source,
                                                       "mean_quality": round(float(np.mean(trajectory.quality)), 3)},
                                     "trajectory"),)
        t0 = trajectory.stamp_ns[0]
        step = max(1, int(round(len(trajectory) / max(1.0, (trajectory.stamp_ns[-1] - t0) * 1e-9 * pose_rate_hz))))
        idx = np.arange(0, len(trajectory), step)
        heading = (90.0 - np.rad2deg(trajectory.yaw_rad[idx] + np.deg2rad(g.gamma_deg))) % 360.0
        out["trajectory_poses"] = tuple(
            Feature(Point(ll[i]), {"time_s": round(float((trajectory.stamp_ns[i] - t0) * 1e-9), 3),
                                   "heading_deg": round(float(h), 2), "quality": round(float(trajectory.quality[i]), 3)})
            for i, h in zip(idx, heading))
    else:
        out["trajectory"] = ()
        out["trajectory_poses"] = ()
    residuals = gps_residuals_m if gps_residuals_m is not None else np.full(len(gps), np.nan)
    out["gps_fixes"] = tuple(
        Feature(Point(round(float(gps.lon_deg[i]), decimals), round(float(gps.lat_deg[i]), decimals)),
                {"time_s": round(float((gps.stamp_ns[i] - (trajectory.stamp_ns[0] if len(trajectory) else gps.stamp_ns[0])) * 1e-9), 3),
                 "quality": int(gps.quality[i]), "hdop": round(float(gps.hdop[i]), 2), "satellites": int(gps.satellites[i]),
                 "residual_m": round(float(residuals[i]), 3)})
        for i in range(len(gps)))
    # Control points are drawn where they belong (the basemap's lon/lat); residual_m says how far off the map put them.
    cres = control_residuals_m if control_residuals_m is not None else np.full(len(control_points), np.nan)
    out["control_points"] = tuple(
        Feature(Point(round(p.lon_deg, decimals), round(p.lat_deg, decimals)),
                {"name": p.name or f"control point {k + 1}", "x_m": p.x_m, "y_m": p.y_m, "residual_m": round(float(cres[k]), 3)},
                p.name or f"control point {k + 1}")
        for k, p in enumerate(control_points))
    out["edits"] = edit_features(edits, decimals)
    return LayerSet(out, g, metadata)


def edit_features(edits: tuple, decimals: int) -> tuple[Feature, ...]:
    """The hand edits as drawn (lon/lat), each with what it says the place is and why."""
    from pyproj import Geod

    geod = Geod(ellps="WGS84")
    return tuple(
        Feature(shapely.orient_polygons(Polygon(np.round(np.asarray(e.lonlat, dtype=np.float64), decimals))),
                {"kind": e.kind, "reason": e.reason, "date": e.date,
                 "area_m2": round(abs(geod.polygon_area_perimeter(*np.asarray(e.lonlat, dtype=np.float64).T)[0]), 3)},
                f"{e.kind} (edit {k + 1}{': ' + e.reason if e.reason else ''})")
        for k, e in enumerate(edits))
