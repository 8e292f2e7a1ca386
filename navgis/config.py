"""Configuration: validated pydantic models, read from TOML, every key documented.

A misspelt key is an error that names it (extra="forbid"), so a typo never silently falls back
to a default.
"""

from __future__ import annotations

import difflib
import tomllib
from pathlib import Path
from typing import Any, Literal

import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .errors import ConfigError
from .presets import PRESET_HELP, PRESETS


class _Section(BaseModel):
    # allow_inf_nan: no key means anything with NaN or inf (a control point at NaN placed the map nowhere)
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _no_bools_for_numbers(cls, data: Any) -> Any:
        """pydantic turns true into 1.0; `vehicle.width_m = true` is a mistake, not a metre."""
        if isinstance(data, dict):
            for key, value in data.items():
                field = cls.model_fields.get(key)
                if isinstance(value, bool) and field is not None and field.annotation in (int, float, int | None,
                                                                                          float | None):
                    raise ValueError(f"{key} = {str(value).lower()}: expected a number, not true/false")
        return data


class LocalisationConfig(_Section):
    method: Literal["dead-reckoning", "scan-matching"] = Field(
        "scan-matching",
        description="How base_link poses are found: 'scan-matching' of the horizontal laser against a growing map "
                    "(hector style, with loop closures; wheel odometry as the motion prior when the survey has it, "
                    "constant velocity when not), or 'dead-reckoning' from wheel odometry alone (bicycle model, the "
                    "thesis's method: 2.5 m of drift after 100 m on the demo).",
    )
    rate_hz: float = Field(40.0, gt=0, le=1000, description="Rate of the output trajectory when integrating odometry.")
    prior_weight: float = Field(0.0, ge=0, le=1e5, description="Scan matching: pull towards the odometry prior, per point "
                                                                "(0: the prior only starts each match).")
    map_update_distance_m: float = Field(0.4, gt=0, le=10, description="Scan matching: motion between map updates.")
    loop_closure: bool = Field(True, description="Scan matching: look for revisits and close the loops in a pose graph.")
    gps_priors: bool = Field(False, description="Scan matching: GPS fixes as robust priors in the pose graph, for long "
                                                "open stretches; off by default: on a 100 m loop the receiver's wandering "
                                                "bias bends a well-matched drive (plaza: ATE 2.2 cm without, 4.7 cm with).")
    gps_sigma_m: float = Field(2.5, gt=0, le=100, description="Scan matching: GPS fix standard deviation in the pose graph.")
    ground_filter: bool = Field(True, description="Scan matching: leave out horizontal returns that ended on ground "
                                                  "the inclined laser saw flat (ramps, banks, people who moved).")
    deskew: bool = Field(True, description="Scan matching: place each return of a sweep where base_link was when that beam "
                                           "left (the UTM-30LX takes 19 ms a sweep; turning, that is 0.6 degrees).")
    transient_filter: bool = Field(True, description="Scan matching: keep out of the map what the next keyframe's beams "
                                                     "passed through (people walking by).")
    calibrate_odometry: bool = Field(True, description="Scan matching with wheel odometry: learn its scale and yaw-rate "
                                                       "bias from the steps the laser fixed well, over the last 30 m, "
                                                       "and correct the motion prior with them (open scene with odometry: "
                                                       "4.9 -> 4.0 cm).")
    fill_surfaces: bool = Field(True, description="Scan matching: mark the map's cells between neighbouring returns on one "
                                                  "surface, so that a far wall is a line, not dots 10-20 cm apart.")
    odometry_distance_error: float | None = Field(
        None, ge=0, le=1,
        description="Scan matching with odometry: how far the odometry's distance can be off, per metre. Over every "
                    "10 s the matched track's progress is held within this (plus 5 cm) of the odometry's, so that a "
                    "match a moving ground line or a person walking ahead holds back cannot leave good wheels behind "
                    "(16 random patches, ATE p90 105 -> 37 cm). Unset: 0.02 for the rig's own speed and steering "
                    "odometry, not held for another robot's pose odometry (the CARMEN robots' is off by 6-9 % over "
                    "10 s); 0: never held.")
    odometry_heading_error_deg: float | None = Field(
        None, ge=0, le=45,
        description="Scan matching with odometry: how far the odometry's heading can be off over every 10 s, in "
                    "degrees, plus 10 % of what it turned. The matched heading is held within it, so that a match "
                    "a ramp's ground line turns cannot leave good wheels behind (random patches, aligned ATE worst "
                    "96 -> 26 cm). Unset: 2 for the rig's own speed and steering odometry, not held for another "
                    "robot's pose odometry; 0: never held.")
    pose_odometry_time_offset_s: float | None = Field(
        None, ge=-1, le=1,
        description="Scan matching with another robot's pose odometry (CARMEN, a bag's nav_msgs/Odometry): the odometry "
                    "at t + this is the robot at the laser's t. Unset: read from a first pass, by where the odometry's "
                    "turning agrees best with the matched turning, and the survey localised again with it if that "
                    "helps (MIT CSAIL's is 0.1 s ahead); 0: the stamps are trusted.")
    ground_passes: int = Field(2, ge=1, le=5, description="Scan matching with the ground filter: match the survey again "
                                                          "with the inclined laser's relief of the whole survey, where many "
                                                          "level beams ended on the ground (ramp scene: 30 -> 8 cm); "
                                                          "level surveys (few level beams on the ground, and the "
                                                          "ground rising less than 0.3 m) take one pass whatever "
                                                          "this says.")


class AccumulationConfig(_Section):
    min_range_m: float = Field(0.1, ge=0, description="Inclined-laser returns nearer than this are dropped (the car itself).")
    max_range_m: float = Field(5.6, gt=0, description="Inclined-laser returns farther than this are dropped.")

    @model_validator(mode="after")
    def _a_window(self) -> "AccumulationConfig":
        if self.min_range_m >= self.max_range_m:
            raise ValueError(f"min_range_m ({self.min_range_m}) must be below max_range_m ({self.max_range_m}): "
                             "otherwise every return is dropped and the map is empty")
        return self


class VehicleConfig(_Section):
    @model_validator(mode="before")
    @classmethod
    def _retired_keys(cls, data: Any) -> Any:
        """`clearance_m` was read by nothing (the body's clearance between the wheels is not modelled:
        a step the wheels climb, max_step_m, is what stops the vehicle); files that still carry it load."""
        if isinstance(data, dict) and "clearance_m" in data:
            data = {k: v for k, v in data.items() if k != "clearance_m"}
        return data

    max_step_m: float = Field(0.15, gt=0, le=2, description="Highest step the vehicle can climb; higher (or deeper) is an obstacle.")
    max_slope_deg: float = Field(15.0, gt=0, lt=90, description="Steepest slope the vehicle can drive.")
    width_m: float = Field(0.5, gt=0, le=10, description="Vehicle width; obstacles are grown by half of it.")
    height_m: float = Field(1.2, gt=0, le=10, description="Height of the vehicle (grid terrain): returns higher than this "
                                                         "above the local ground (a tree canopy, a covered walkway's "
                                                         "roof, a building on pilotis) are overhead, not obstacles, as "
                                                         "the vehicle passes under them; the ground beneath must still "
                                                         "have been seen for it to be navigable.")


class TerrainConfig(_Section):
    method: Literal["ransac", "grid"] = Field(
        "grid", description="Ground model. 'grid': a local ground that follows slopes (2.5D grid, progressive grey "
                            "opening), with negative obstacles, steep cells, people removed and missing ground; "
                            "'ransac': the thesis's single RANSAC plane (open3d segment_plane), which calls ramps "
                            "and banks obstacles."
    )
    plane_distance_m: float = Field(0.05, gt=0, le=1, description="RANSAC inlier distance when fitting the ground plane.")
    plane_iterations: int = Field(1000, ge=10, le=100000, description="RANSAC iterations for the ground plane.")
    seed: int = Field(0, ge=0, description="Seed of the RANSAC sampler, so runs are reproducible.")
    remove_transients: bool = Field(True, description="Grid: drop obstacles the horizontal laser saw free at other "
                                                      "times (people walking by).")
    time_slice_s: float = Field(4.0, ge=0, le=600, description="Grid, on a survey: an obstacle or drop must also be "
                                "one against the ground of the few seconds its return was seen in (with half this "
                                "either side). The planar trajectory folds the ground where the grade changes; "
                                "over 33 scenes, end to end, phantoms p90 12.8 -> 9.2 m2 per 1000 m2, and nothing "
                                "changes on the true trajectory. 0: off.")
    missing_ground: bool = Field(True, description="Grid: inclined beams that should have met drivable ground but "
                                                   "returned long or nothing mark a drop (a negative obstacle).")
    reachable_levels: bool = Field(True, description="Grid: ground the vehicle cannot drive onto from its path (a "
                                                    "platform behind a kerb higher than max_step_m, a sunken court's "
                                                    "floor) is an obstacle or a drop, not navigable.")
    transient_scan_stride: int = Field(8, ge=1, le=100, description="Grid: use every n-th horizontal scan to test "
                                                                     "for free space (8: 5 Hz of a 40 Hz laser; "
                                                                     "the inclined laser's scans are all used).")


class PolygonConfig(_Section):
    cluster_cell_m: float = Field(0.2, ge=0.01, le=5, description="Grid cell for Euclidean clustering of obstacle points "
                                                                  "(at least 1 cm: finer than the lasers' noise, and "
                                                                  "1e-4 ran out of memory).")
    min_cluster_points: int = Field(8, ge=1, description="Clusters with fewer points are dropped as noise.")
    hull: Literal["cells", "convex", "concave"] = Field(
        "cells", description="Footprint of each obstacle cluster: 'cells', the clustering cells its points fall in; "
                             "'convex', their convex hull (the thesis's: it fills an L-shaped wall's corner and "
                             "joins a passer-by to a planter); 'concave', shapely's concave hull at concave_ratio.")
    concave_ratio: float = Field(0.3, gt=0, le=1, description="shapely concave_hull ratio when hull = 'concave'.")
    coverage_cell_m: float = Field(0.25, ge=0.01, le=5, description="Cell size of the laser-coverage raster "
                                                                   "(halved beside returns that are not ground).")
    simplify_m: float = Field(0.05, ge=0, le=5, description="Douglas-Peucker tolerance applied to exported polygons.")


class ControlPointConfig(_Section):
    name: str = Field("", description="A label, e.g. 'NE corner of the library'.")
    x_m: float = Field(description="The point in the survey's local frame (metres, as drawn by navgis).")
    y_m: float = Field(description="The point in the survey's local frame (metres).")
    lon_deg: float = Field(ge=-180, le=180, description="Where it belongs: longitude read off a basemap (WGS84).")
    lat_deg: float = Field(ge=-90, le=90, description="Where it belongs: latitude (WGS84).")
    survey: str = Field("", max_length=200, description="In a campus: the survey whose local frame x_m, y_m are in "
                                                         "(its name); the surveys registered with it move as one to "
                                                         "put the point where it belongs. Empty: the survey's own frame.")


class GeorefConfig(_Section):
    method: Literal["first-fix", "auto", "manual"] = Field(
        "auto", description="'auto': a robust fit of the whole trajectory to the time-matched GPS fixes (falls back "
                            "to first-fix, with a warning, when the drive has fewer than 3 usable fixes); "
                            "'first-fix': the thesis's origin at the first GPS fix plus gamma; "
                            "'manual': the local origin at origin_lat_deg/origin_lon_deg, rotated by gamma_deg.")
    origin_lat_deg: float | None = Field(None, ge=-90, le=90, description="Manual: latitude of the local origin (the first pose).")
    origin_lon_deg: float | None = Field(None, ge=-180, le=180, description="Manual: longitude of the local origin.")
    gps_latency_s: float | None = Field(0.1, ge=0, le=2, description="Auto: how late the receiver reports a fix. "
                                                                      "Unset: estimated (weak at walking speed).")
    gamma_deg: float | None = Field(
        None, ge=-360, le=360,
        description="Rotation from the local frame's x axis to east, counter-clockwise. Unset: estimated (first-fix: from "
                    "two fixes; auto: by the fit). Set with auto: kept as given, and only the offset is fitted to GPS.",
    )
    offset_e_m: float = Field(0.0, ge=-1e5, le=1e5, description="Extra shift to the east after rotation (with "
                                                                   "manual: part of the placement, which control "
                                                                   "points then refine; otherwise applied last).")
    offset_n_m: float = Field(0.0, ge=-1e5, le=1e5, description="Extra shift to the north after rotation.")
    min_fix_quality: int = Field(1, ge=1, le=5, description="GGA quality below this is not used for georeferencing.")
    gps_bias_sigma_m: float = Field(1.5, gt=0, le=50, description="Auto: the receiver's slowly wandering error (1-sigma, "
                                                                   "per axis); sets the reported uncertainty.")
    gps_bias_tau_s: float = Field(90.0, gt=0, le=3600, description="Auto: how long that error takes to wander (correlation time).")
    control_points: list[ControlPointConfig] = Field(
        [], description="Pairs of a local point and its lon/lat on a basemap. One point shifts the map; two or more "
                        "replace gamma and the offset by a fit (then the offsets above still apply on top).")
    control_fit: Literal["rigid", "similarity"] = Field(
        "rigid", description="Fit to two or more control points: 'rigid' (rotation + shift, the laser's scale is "
                             "trusted) or 'similarity' (also a scale, e.g. to match an orthophoto's).")

    def by_hand(self) -> bool:
        """Placed by the user (a manual origin, or the survey's own control points), not by its GPS; a
        campus's points (those that name their survey) place the campus, not this survey."""
        return self.method == "manual" or any(not p.survey for p in self.control_points)


# The georeference keys that say where a survey is by the user's hand (a manual origin, gamma and offsets,
# control points) rather than by its GPS: what the campus's hand alignment sets, and what it takes away
# to ask a survey's GPS alone where it is
PLACEMENT_KEYS = ("method", "origin_lat_deg", "origin_lon_deg", "gamma_deg", "offset_e_m", "offset_n_m",
                  "control_points")


class ExportConfig(_Section):
    name: str = Field("navgis survey", description="Document name written into KML and GeoPackage metadata.")
    decimals: int = Field(7, ge=5, le=12, description="Decimal places of exported longitudes/latitudes (7 = about 1 cm).")
    crs: str = Field("EPSG:4326", description="CRS of GeoPackage layers, rasters and LAZ: EPSG:4326, 'utm' (the survey's "
                                              "UTM zone), or any CRS pyproj knows, e.g. EPSG:3763 (Portugal's PT-TM06). "
                                              "KML and GeoJSON are always WGS84, as their specifications require.")
    licence: str = Field("", max_length=200, description="Licence of the exported map (e.g. 'CC-BY-4.0'), written "
                                                          "into each GeoPackage layer's metadata, which QGIS shows.")
    raster_cell_m: float = Field(0.1, ge=0.01, le=10, description="Cell size of GeoTIFF exports (NAME.tif the classes, NAME-height.tif the height and slope).")
    tile_m: float = Field(100.0, ge=20, le=1000, description="Side (m) of the squares of the UTM zone a map of several "
                                                              "surveys is fused, kept and written in (KMZ regions).")


class ImportConfig(_Section):
    horizontal_topic: str | None = Field(None, description="LaserScan topic of the horizontal laser. Unset: found from the tf pitch.")
    inclined_topic: str | None = Field(None, description="LaserScan topic of the inclined laser. Unset: the scan pitched more than inclined_min_pitch_deg.")
    gps_topic: str | None = Field(None, description="NavSatFix or nmea_msgs/Sentence topic. Unset: the first one found.")
    odometry_topic: str | None = Field(None, description="nav_msgs/Odometry topic. Unset: the first one found.")
    inclined_min_pitch_deg: float = Field(5.0, ge=0, le=90, description="A laser pitched by more than this (from tf) is the inclined one.")


class MountConfig(_Section):
    xyz_m: tuple[float, float, float] = Field(description="Sensor position in base_link (x forward, y left, z up).")
    rpy_deg: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="Sensor roll, pitch, yaw in base_link.")


class RigConfig(_Section):
    horizontal: MountConfig | None = Field(None, description="Mount of the horizontal laser, used when a recording has no tf for it.")
    inclined: MountConfig | None = Field(None, description="Mount of the inclined laser, used when a recording has no tf for it.")
    gps_antenna_m: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="GPS antenna position in base_link.")
    wheelbase_m: float = Field(0.5, gt=0, le=10, description="Distance between the axles (bicycle model).")
    mounts_from: Literal["recording", "config"] = Field(
        "recording", description="Whose mounts and antenna win when both the recording (its tf or rig metadata) and "
                                 "this table give them: 'config' for a calibration (navgis calibrate writes it).")
    inclined_time_offset_s: float = Field(0.0, ge=-1, le=1, description="Added to every inclined-laser stamp to put "
                                                                         "it on the horizontal laser's clock (negative: its clock is late).")
    odometry_scale: float = Field(1.0, ge=0.5, le=2, description="How much too fast the wheel odometry reads: "
                                                                 "its speeds are divided by this.")
    steering_bias_deg: float = Field(0.0, ge=-10, le=10, description="What the steering angle reads when the car "
                                                                     "drives straight: subtracted from every reading.")
    odometry_time_offset_s: float = Field(0.0, ge=-1, le=1, description="Added to every wheel-odometry stamp to put "
                                                                         "it on the horizontal laser's clock.")


class HandEditConfig(_Section):
    kind: Literal["obstacle", "navigable", "unknown"] = Field(
        description="What the area is, whatever the survey made of it: an obstacle, navigable ground, or unknown.")
    lonlat: list[tuple[float, float]] = Field(
        min_length=3, description="The polygon's corners as [lon, lat] pairs (WGS84), so that the edit stays on the "
                                  "ground when the survey is processed again or aligned anew.")
    reason: str = Field("", description="Why, in a few words (kept in the edits layer).")
    date: str = Field("", description="When the edit was made or the place checked, e.g. 2026-12-18.")

    @model_validator(mode="after")
    def _on_the_earth(self) -> "HandEditConfig":
        bad = [p for p in self.lonlat if not (-180 <= p[0] <= 180 and -90 <= p[1] <= 90)]
        if bad:
            raise ValueError(f"corner {list(bad[0])} is not a [lon, lat] pair in degrees")
        return self


class EditsConfig(_Section):
    polygons: list[HandEditConfig] = Field(
        default_factory=list, description="Hand corrections, applied in order on top of the computed layers at export "
                                          "(a later one wins where they overlap), and exported as the 'edits' layer.")


class BasemapConfig(_Section):
    """What the app draws under the survey to align it by; it changes no layer navgis computes, and its
    attribution goes into the exports' metadata (the map was placed against it)."""
    kind: Literal["none", "file", "xyz", "tms", "wmts", "wms"] = Field(
        "none", description="none; file (a GeoTIFF, a world-filed image, an MBTiles file or a folder of z/x/y "
                            "tiles); xyz or tms (a tile URL template with {z}, {x}, {y}); wmts (its capabilities "
                            "URL); wms (its GetMap URL).")
    source: str = Field("", max_length=2000, description="The file's path or the service's URL.")
    name: str = Field("", max_length=200, description="What the app calls it (e.g. 'OpenStreetMap').")
    layer: str = Field("", max_length=200, description="WMTS/WMS layer; unset for WMTS: its first layer.")
    attribution: str = Field("", max_length=500, description="Shown on the map and written into exports' metadata.")
    max_zoom: int = Field(19, ge=0, le=24, description="Deepest zoom level of an XYZ/TMS service.")
    crs: str = Field("EPSG:3857", max_length=200, description="CRS a WMS image is asked in.")
    image_format: str = Field("image/png", max_length=100, description="WMS/WMTS image format.")
    opacity: float = Field(1.0, ge=0.0, le=1.0, description="How opaque the basemap is drawn (0 to 1).")

    @model_validator(mode="after")
    def _source_given(self) -> "BasemapConfig":
        if self.kind != "none" and not self.source.strip():
            raise ValueError(f"basemap.kind = {self.kind!r} needs basemap.source (a path or a URL)")
        if self.kind in ("xyz", "tms") and not all(k in self.source for k in ("{z}", "{x}", "{y}")):
            raise ValueError(f"basemap.source {self.source!r}: a tile URL template needs {{z}}, {{x}} and {{y}}")
        return self


class NavgisConfig(_Section):
    localisation: LocalisationConfig = LocalisationConfig()
    accumulation: AccumulationConfig = AccumulationConfig()
    vehicle: VehicleConfig = VehicleConfig()
    terrain: TerrainConfig = TerrainConfig()
    polygons: PolygonConfig = PolygonConfig()
    georef: GeorefConfig = GeorefConfig()
    export: ExportConfig = ExportConfig()
    imports: ImportConfig = ImportConfig()
    rig: RigConfig = RigConfig()
    edits: EditsConfig = EditsConfig()
    basemap: BasemapConfig = BasemapConfig()


def preset_table(name: str) -> dict[str, dict[str, Any]]:
    """The keys of preset `name` as a config table (a copy)."""
    import copy

    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; expected one of {', '.join(PRESETS)}")
    return copy.deepcopy(PRESETS[name])


def preset_of(config: NavgisConfig) -> str | None:
    """The preset whose keys `config` has, if any (what the app's chooser shows)."""
    for name, table in PRESETS.items():
        if all(getattr(getattr(config, sec), key) == v for sec, keys in table.items() for key, v in keys.items()):
            return name
    return None


def merged(base: dict[str, Any], top: dict[str, Any]) -> dict[str, Any]:
    """`top` over `base`, table by table (a config file over a preset keeps the preset's other keys)."""
    out = dict(base)
    for key, value in top.items():
        out[key] = merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def _explain(err: ValidationError, source: str, model: type[BaseModel]) -> str:
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"])
        if e["type"] == "extra_forbidden":
            known = _keys_at(model, e["loc"][:-1])
            hint = difflib.get_close_matches(str(e["loc"][-1]), known, n=1)
            lines.append(f"{source}: unknown key '{loc}'" + (f" (did you mean '{hint[0]}'?)" if hint else f"; known keys: {', '.join(known)}"))
        else:
            lines.append(f"{source}: '{loc}' = {e.get('input')!r}: {e['msg']}")
    return "; ".join(lines)


def _keys_at(model: type[BaseModel], loc: tuple[Any, ...]) -> list[str]:
    for part in loc:
        field = model.model_fields.get(str(part))
        if field is None or not (isinstance(field.annotation, type) and issubclass(field.annotation, BaseModel)):
            return []
        model = field.annotation
    return list(model.model_fields)


def config_from_dict(data: dict[str, Any], source: str = "config") -> NavgisConfig:
    try:
        return NavgisConfig.model_validate(data)
    except ValidationError as err:
        raise ConfigError(_explain(err, source, NavgisConfig)) from None


def load_config(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = (),
                base: dict[str, Any] | None = None, base_source: str = "defaults",
                preset: str | None = None) -> NavgisConfig:
    """The defaults, then `preset`'s keys, then `base` or the TOML file at `path` (table by table),
    then `KEY=VALUE` overrides (TOML values): each later one wins."""
    import copy

    data: dict[str, Any] = preset_table(preset) if preset else {}
    source = f"preset {preset}" if preset else base_source
    if base:
        data = merged(data, copy.deepcopy(base))
        source = base_source
    if path is not None:
        from .inputs import regular_file

        p = regular_file(path, "a TOML config file", 10_000_000, ConfigError)
        source = str(p)
        try:
            data = merged(data, tomllib.loads(p.read_text(encoding="utf-8-sig")))   # a BOM is an editor's, not an error
        except FileNotFoundError:
            raise ConfigError(f"{p}: config file not found") from None
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"{p}: not valid TOML: {err}") from None
        except UnicodeDecodeError:
            raise ConfigError(f"{p}: not a text file; expected TOML") from None
        except RecursionError:
            raise ConfigError(f"{p}: tables or arrays nested too deep; expected a navgis config") from None
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, for example terrain.plane_distance_m=0.04")
        if "\n" in raw or "\r" in raw or "\x00" in raw:
            raise ConfigError(f"--set {key.strip()}: the value has a line break or NUL in it; give one line")
        if len(raw) > 100_000:
            raise ConfigError(f"--set {key.strip()}: a value of {len(raw):,} characters; expected a TOML value")
        try:
            value = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()  # a bare word such as `concave` is taken as a string
        except ValueError as err:   # a 5,000-digit integer exceeds Python's conversion limit
            raise ConfigError(f"--set {key.strip()}: {str(err)[:120]}") from None
        node = data
        parts = key.strip().split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--set {item!r}: '{part}' is not a section")
        node[parts[-1]] = value
        source = f"{source} + --set" if "--set" not in source else source
    return config_from_dict(data, source)


def _literal(value: Any) -> str:
    """A TOML value on one line (tomli-w spreads arrays over several)."""
    if isinstance(value, BaseModel):
        value = value.model_dump(mode="json")
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_literal(v)}" for k, v in value.items()) + " }"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_literal(v) for v in value) + "]"
    return tomli_w.dumps({"v": value})[4:].strip()


def dump_config(config: NavgisConfig) -> str:
    """TOML of `config` with each key's description as a comment (tomli-w writes no comments)."""
    preset = preset_of(config)
    out = ["# navgis configuration. Every key is optional; these are the values in force.",
           "# Every default is navgis's own method; the thesis's method is `--preset thesis` (examples/thesis.toml).",
           f"# Preset: {preset} ({PRESET_HELP[preset]})." if preset else
           "# Preset: none (the methods are a mix of the presets' keys).", ""]
    for section_name in NavgisConfig.model_fields:
        section = getattr(config, section_name)
        out.append(f"[{section_name}]")
        for key, field in type(section).model_fields.items():
            out.append(f"# {field.description}")
            value = getattr(section, key)
            if value is None:
                out.append(f"# {key} =   (unset)")
            else:
                out.append(f"{key} = {_literal(value)}")
        out.append("")
    return "\n".join(out)
