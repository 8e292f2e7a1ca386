"""Score an exported result (a navgis GeoPackage) against simulator truth.

Everything is compared in the truth's local survey frame, reached from the exported WGS84
coordinates through the true georeference, so georeferencing errors count where they should.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pyogrio
import shapely
from pyogrio.errors import DataLayerError, DataSourceError

from .errors import FormatError
from .geometry.georef import geometry_to_local, local_to_lonlat, lonlat_to_local
from .geometry.raster import overlay
from .model import Georeference
from .sim.truth import SimTruth

MIN_HITS_OBSERVED = 5     # inclined-laser returns an obstacle needs to count as observed
MATCH_TOLERANCE_M = 0.25  # a predicted obstacle this close to a true one detects it


@dataclass(frozen=True)
class Scores:
    ate_m: float                      # trajectory RMSE, absolute (georeferenced), metres
    ate_local_m: float                # trajectory RMSE after the best SE(2) alignment
    georef_error_m: float             # RMS displacement of the true path by the result's georeference
    obstacle_recall: float            # observed true obstacles (positive and negative) detected
    positive_recall: float
    negative_recall: float
    obstacle_in_navigable: float      # share of observed true obstacle area inside exported navigable
    navigable_iou: float              # over observed ground
    false_obstacle_area_m2: float     # predicted obstacle area away from every true obstacle
    phantom_people_area_m2: float     # of which where people walked
    aligned_obstacle_recall: float    # the same three after the trajectory's SE(2) alignment:
    aligned_obstacle_in_navigable: float  # what the terrain stage achieves apart from
    aligned_navigable_iou: float      # localisation and georeferencing errors
    aligned_false_obstacle_area_m2: float
    aligned_phantom_people_area_m2: float  # of which where people walked, aligned
    aligned_negative_recall: float
    aligned_reachable_iou: float      # navigable IoU against the truth's ground the path can reach
    observed_obstacles: int
    predicted_obstacles: int

    def as_dict(self) -> dict[str, float | int | None]:
        """Rounded; NaN (nothing to score, e.g. no negative obstacle in the scene) becomes None."""
        return {k: (None if isinstance(v, float) and v != v else round(v, 4) if isinstance(v, float) else v)
                for k, v in asdict(self).items()}


@dataclass(frozen=True)
class _TerrainScores:
    recall: float
    positive: float
    negative: float
    in_navigable: float
    iou: float
    false_area: float
    phantom: float
    reachable_iou: float


def reachable_navigable(truth: SimTruth):  # noqa: ANN201 - a shapely geometry
    """The truth's navigable ground the car can get to: the parts its path touches once the true
    obstacles are grown by half its width. navgis exports only what the path can reach; the truth's
    `navigable` also holds ground behind a kerb it cannot climb or a screen it cannot pass."""
    grown = shapely.union_all([o.polygon for o in truth.obstacles]).buffer(truth.vehicle_width_m / 2, quad_segs=4)
    free = overlay("difference", truth.navigable, grown)
    path = shapely.LineString(truth.trajectory.xyz_m[:, :2])
    return shapely.union_all([g for g in getattr(free, "geoms", [free]) if g.intersects(path)])


def _iou(nav, obs, truth_nav) -> float:
    pred = overlay("intersection", nav, obs)
    union = overlay("union", pred, truth_nav).area
    return float(overlay("intersection", pred, truth_nav).area / union) if union > 0 else float("nan")


def _terrain_scores(predicted: list, nav, truth: SimTruth, reachable) -> _TerrainScores:  # noqa: ANN001
    tree = shapely.STRtree(predicted) if predicted else None
    observed = [o for o in truth.obstacles if o.inclined_hits >= MIN_HITS_OBSERVED]

    def detected(o) -> bool:
        return tree is not None and len(tree.query(o.polygon.buffer(MATCH_TOLERANCE_M), predicate="intersects")) > 0

    hits = {o.name: detected(o) for o in observed}

    def recall(group) -> float:
        return float(np.mean([hits[o.name] for o in group])) if group else float("nan")

    obs = truth.observed
    true_ob = overlay("intersection", shapely.union_all([o.polygon for o in truth.obstacles]), obs)
    share = float(overlay("intersection", nav, true_ob).area / true_ob.area) if true_ob.area > 0 else float("nan")
    iou = _iou(nav, obs, truth.navigable)
    # Ground too steep to drive (a bank) is not drivable either: an obstacle drawn there is right, not a phantom.
    rest = overlay("difference", obs, overlay("union", truth.navigable, true_ob))
    steep = [g for g in getattr(rest, "geoms", [rest]) if g.area > 0.01]
    near_true = shapely.union_all([o.polygon.buffer(MATCH_TOLERANCE_M) for o in truth.obstacles]
                                  + [g.buffer(MATCH_TOLERANCE_M) for g in steep])
    pred_union = shapely.union_all(predicted) if predicted else shapely.Polygon()
    false_area = overlay("difference", pred_union, near_true)
    phantom = overlay("intersection", false_area, truth.people_swept)
    return _TerrainScores(recall(observed), recall([o for o in observed if o.kind == "positive"]),
                          recall([o for o in observed if o.kind == "negative"]), share, iou,
                          float(false_area.area), float(phantom.area), _iou(nav, obs, reachable))


def _read_layer(path: Path, layer: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A layer's geometries in lon/lat, whatever CRS it was written in (`--crs utm`), and its fields."""
    try:
        meta, _, geom, fields = pyogrio.raw.read(str(path), layer=layer)
    except (DataSourceError, DataLayerError) as err:
        raise FormatError(f"{path}: cannot read layer {layer!r} ({err}); expected a navgis GeoPackage") from None
    geoms = shapely.from_wkb(geom)
    crs = meta.get("crs")
    if crs and crs.upper() not in ("EPSG:4326", "OGC:CRS84") and len(geoms):
        from pyproj import CRS, Transformer
        from pyproj.exceptions import CRSError

        try:
            to_ll = Transformer.from_crs(CRS.from_user_input(crs), "EPSG:4326", always_xy=True)
        except CRSError as err:
            raise FormatError(f"{path}: layer {layer!r} has a CRS pyproj cannot read ({err})") from None
        geoms = np.array([shapely.transform(g, lambda c: np.column_stack(to_ll.transform(c[:, 0], c[:, 1])))
                          for g in geoms], dtype=object)
    return geoms, dict(zip(meta["fields"], fields))


def _metadata(path: Path) -> dict[str, str]:
    try:
        layers = pyogrio.list_layers(str(path))
    except DataSourceError as err:
        raise FormatError(f"{path}: not a GeoPackage ({err})") from None
    names = {str(n) for n in layers[:, 0]} if len(layers) else set()
    missing = {"trajectory_poses", "obstacles", "navigable"} - names
    if missing:
        raise FormatError(f"{path}: no layer {', '.join(sorted(missing))}; expected a GeoPackage written by navgis "
                          "export (it has layers obstacles, navigable, trajectory_poses...)")
    try:
        return pyogrio.read_info(str(path), layer="obstacles")["dataset_metadata"] or {}
    except DataSourceError as err:
        raise FormatError(f"{path}: not a GeoPackage ({err})") from None


def _se2(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and translation that best map points a onto b (Umeyama/Kabsch, no scale)."""
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((b - cb).T @ (a - ca))
    d = np.sign(np.linalg.det(u @ vt))
    r = u @ np.diag([1.0, d]) @ vt
    return r, cb - r @ ca


def _apply(xy: np.ndarray, rt: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    return xy @ rt[0].T + rt[1]


def se2_ate(est: np.ndarray, ref: np.ndarray) -> float:
    """ATE as the TUM benchmark and evo define it: the RMSE of corresponding positions after the
    rotation and translation that best map est onto ref."""
    return float(np.sqrt(np.mean(np.sum((_apply(est, _se2(est, ref)) - ref) ** 2, axis=1))))


def placement_error(trajectory, g: Georeference, truth: SimTruth, frame: Georeference):  # noqa: ANN001, ANN201
    """How placement `g` of an estimated trajectory misplaces the world, as the rigid map (R, t) from
    where things truly are to where the map draws them, both in `frame`'s local frame. Apply it with
    `placement_shift`: two surveys on one campus are aligned where their maps move a point alike."""
    true_xy, _ = truth.trajectory.interpolate(trajectory.stamp_ns)
    drawn = lonlat_to_local(local_to_lonlat(trajectory.xyz_m[:, :2], g), frame)
    real = lonlat_to_local(local_to_lonlat(true_xy[:, :2], truth.georef), frame)
    return _se2(real, drawn)


def placement_shift(xy: np.ndarray, error) -> np.ndarray:  # noqa: ANN001 - placement_error's (R, t)
    """Where a placement draws the true points `xy` (local frame), minus where they are."""
    return _apply(np.asarray(xy, dtype=np.float64), error) - xy


def evaluate(result_gpkg: str | Path, truth: SimTruth) -> Scores:
    path = Path(result_gpkg)
    if not path.exists():
        raise FormatError(f"{path}: result file not found")
    tg = truth.georef
    meta = _metadata(path)
    poses, fields = _read_layer(path, "trajectory_poses")
    tt = truth.trajectory
    t_true = (tt.stamp_ns - tt.stamp_ns[0]) * 1e-9
    align = None
    if len(poses):
        est = lonlat_to_local(shapely.get_coordinates(poses), tg)
        t = fields["time_s"].astype(np.float64)
        ref = np.column_stack([np.interp(t, t_true, tt.xyz_m[:, i]) for i in (0, 1)])
        ate = float(np.sqrt(np.mean(np.sum((est - ref) ** 2, axis=1))))
        align = _se2(est, ref)
        ate_local = se2_ate(est, ref)
    else:
        ate = ate_local = float("nan")
    georef_err = float("nan")
    if "georef_origin" in meta:
        lat0, lon0 = (float(v) for v in meta["georef_origin"].split(","))
        oe, on = (float(v) for v in meta["georef_offset_en_m"].split(","))
        g = Georeference(lat0, lon0, float(meta["georef_gamma_deg"]), oe, on)
        moved = lonlat_to_local(local_to_lonlat(tt.xyz_m[:, :2], g), tg)
        georef_err = float(np.sqrt(np.mean(np.sum((moved - tt.xyz_m[:, :2]) ** 2, axis=1))))

    ob_geoms, _ = _read_layer(path, "obstacles")
    predicted = [geometry_to_local(gm, tg) for gm in ob_geoms]
    nav_geoms, _ = _read_layer(path, "navigable")
    nav = shapely.union_all([geometry_to_local(gm, tg) for gm in nav_geoms]) if len(nav_geoms) else shapely.Polygon()
    reachable = reachable_navigable(truth)
    plain = _terrain_scores(predicted, nav, truth, reachable)
    if align is not None:
        moved_geoms = [shapely.transform(p, lambda xy: _apply(xy, align)) for p in predicted]
        aligned = _terrain_scores(moved_geoms, shapely.transform(nav, lambda xy: _apply(xy, align)), truth, reachable)
    else:
        aligned = plain
    n_observed = sum(1 for o in truth.obstacles if o.inclined_hits >= MIN_HITS_OBSERVED)
    return Scores(ate, ate_local, georef_err, plain.recall, plain.positive, plain.negative, plain.in_navigable,
                  plain.iou, plain.false_area, plain.phantom, aligned.recall, aligned.in_navigable, aligned.iou,
                  aligned.false_area, aligned.phantom, aligned.negative, aligned.reachable_iou, n_observed,
                  len(predicted))
