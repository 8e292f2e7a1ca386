"""One survey registered onto another where they overlap: the later survey's horizontal-laser map
found in the earlier one's, so both are drawn in one place to centimetres instead of each where its
own GPS put it (a consumer receiver's bias: a metre or two apart).

GPS gives the start (each survey placed by its own georeference); the later survey's keyframe
points, all of them as one rigid "scan", are searched for in an occupancy grid of the earlier
one's (a correlative search over +-window, coarse grid first, then Gauss-Newton on the fine
grids: the scan matcher's own kernels). The match is kept only if most of the points land on the
earlier map's walls and it constrains all three directions. The result is a set of control points
for the later survey (its keyframe positions, and where they belong on the earlier map), which
`navgis export --config` applies like any others.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..config import ControlPointConfig
from ..errors import InputError
from ..model import Georeference, Survey, Trajectory
from ..model.keyframes import KeyframeScans
from .scanmatch.matcher import Mapper, MatcherSettings, scan_xy, voxel_filter

KEY_SPACING_M = 0.5
SEARCH_VOXEL_M = 0.2      # the points searched on the coarse grids; the fine fit uses MATCH_VOXEL_M
MATCH_VOXEL_M = 0.05
MIN_HIT = 0.4             # of the points in the earlier map's extent, the share on its walls
MIN_OVERLAP = 0.2         # of the points, the share inside the earlier map's extent
CONTROL_POINTS = 24
# The horizontal laser's whole reach (UTM-30LX): in an open square the far facades are all there is
# to match against (the open scene's building is 22-28 m from the path; at 20 m it was not used).
REGISTER_RANGE_M = 30.0


@dataclass(frozen=True, eq=False)
class Registration:
    shift_m: tuple[float, float]       # what moved the later survey, on the earlier one's map (east, north)
    turn_deg: float
    hit_ratio: float
    overlap: float
    points: int
    control_points: tuple[ControlPointConfig, ...]   # the later survey's local points, and where they belong
    keyframes_ns: np.ndarray | None = None   # the later survey's keyframes: when,
    keyframes_local: np.ndarray | None = None   # where its own trajectory has them (x, y, yaw),
    keyframes_map: np.ndarray | None = None     # and where they belong on the earlier map, piece by piece
    map_crs: str = ""
    pieces: tuple[int, int] = (0, 0)            # pieces anchored on the earlier map, of all
    bent_m: float = 0.0                         # the most a keyframe moved from the rigid placement
    keyframes_target: np.ndarray | None = None  # where each anchored keyframe's piece landed (NaN: did not)


def keyframe_scans(survey: Survey, trajectory: Trajectory) -> KeyframeScans:
    """The survey's scans every KEY_SPACING_M of path along `trajectory`, with the returns its own map
    has as walls: all that registering it needs, made once where it is processed."""
    ms = MatcherSettings(max_range_m=REGISTER_RANGE_M)
    source = survey.provenance.get("source", "survey")
    scans, mount = survey.horizontal, survey.rig.horizontal
    if scans is None or mount is None or len(trajectory) < 2:
        raise InputError(f"{source}: no horizontal laser to register by")
    xyz, rpy = trajectory.interpolate(scans.stamp_ns)
    inside = (scans.stamp_ns >= trajectory.stamp_ns[0]) & (scans.stamp_ns <= trajectory.stamp_ns[-1])
    pts, poses, stamps, last = [], [], [], None
    for i in np.nonzero(inside)[0]:
        p = np.array([xyz[i, 0], xyz[i, 1], rpy[i, 2]])
        if last is not None and math.hypot(p[0] - last[0], p[1] - last[1]) < KEY_SPACING_M:
            continue
        q = scan_xy(scans, mount, int(i), ms)
        if len(q):
            pts.append(q)
            poses.append(p)
            stamps.append(int(scans.stamp_ns[i]))
            last = p
    if not pts:
        raise InputError(f"{source}: no horizontal-laser returns along its trajectory to register by")
    sensor = (float(mount.mount[0, 3]), float(mount.mount[1, 3]))
    poses_a = np.asarray(poses)
    # the walls test in the survey's own frame (it is the same wherever the survey is placed), on the
    # finest grid alone, which is all it reads (the coarser two were 43 % of the tracing)
    own = _map_of(sensor, pts, poses_a, None, replace(ms, resolutions_m=ms.resolutions_m[-1:]), 0.0)
    walls = _on_walls(own, _world(pts, poses_a))
    return KeyframeScans(np.concatenate(pts), np.r_[0, np.cumsum([len(q) for q in pts])], np.asarray(stamps, np.int64),
                         poses_a, walls, sensor, source)


def _keys(source: Survey | KeyframeScans, trajectory: Trajectory) -> KeyframeScans:
    """A survey's keyframes along `trajectory`: those it was processed with, or made from the recording."""
    if isinstance(source, KeyframeScans):
        return source.along(trajectory)
    return keyframe_scans(source, trajectory)


def keyframes_on_map(keys: KeyframeScans, trajectory: Trajectory, g: Georeference, crs: str) -> np.ndarray:
    """A survey's keyframes where `trajectory` and placement `g` put them on a map in `crs` (x, y, heading),
    as registration draws them."""
    poses = keys.along(trajectory).poses
    return np.column_stack([_to_map(poses[:, :2], g, crs), poses[:, 2] + math.radians(g.gamma_deg)])


def _world(pts: list[np.ndarray], poses: np.ndarray) -> np.ndarray:
    out = []
    for q, (x, y, th) in zip(pts, poses):
        c, s = math.cos(th), math.sin(th)
        out.append(np.column_stack([x + c * q[:, 0] - s * q[:, 1], y + s * q[:, 0] + c * q[:, 1]]))
    return np.concatenate(out) if out else np.zeros((0, 2))


def _to_map(xy_local: np.ndarray, g: Georeference, map_crs: str) -> np.ndarray:
    """Local points of a survey placed by `g`, in the map's projected CRS (through lon/lat)."""
    from ..geometry.georef import from_wgs84, local_to_lonlat

    ll = local_to_lonlat(xy_local, g)
    return np.column_stack(from_wgs84(map_crs).transform(ll[:, 0], ll[:, 1]))


def register(ref: tuple[Survey | KeyframeScans, Trajectory, Georeference],
             other: tuple[Survey | KeyframeScans, Trajectory, Georeference],
             window_m: float = 8.0, window_deg: float = 10.0,
             also: tuple[tuple[Survey | KeyframeScans, Trajectory, Georeference], ...] = ()) -> Registration:
    """Where `other` lies on `ref`'s map; each is (the survey or its keyframes, its trajectory, its georeference).
    `also`: more surveys already placed, whose keyframes near `other` are drawn into the same map, so
    that a survey overlapping several is bent onto all of them, not onto one and away from the rest."""
    ms = MatcherSettings(max_range_m=REGISTER_RANGE_M)
    (sa, ta, ga), (sb, tb, gb) = ref, other
    crs = ga.projected_crs
    ka, kb = _keys(sa, ta), _keys(sb, tb)
    pts_a, poses_a = ka.scans(), ka.poses
    pts_b, poses_b, stamps_b = kb.scans(), kb.poses, kb.stamp_ns
    # the earlier survey's map, in its projected CRS (poses: position and heading on the map)
    if also:
        near = _to_map(poses_b[:, :2], gb, crs)
        parts = [(pts_a, poses_a, ga)] + [_near(_keys(s, t), g, crs, near, REGISTER_RANGE_M + window_m) + (g,)
                                          for s, t, g in also]
        grid = _map_of_parts(ka.sensor_xy, parts, crs, ms, window_m)
    else:
        grid = _map_of(ka.sensor_xy, pts_a, poses_a, ga, ms, window_m)
    # the later survey's points on the same map, as one rigid scan about their centroid: only those its
    # own map confirms, as walls are. A laser tilted with the car on a ramp meets the ground a few
    # metres ahead, at places later beams pass over, and where a drive the other way never looks.
    walls = kb.walls
    pb = _to_map(_world(pts_b, poses_b), gb, crs)[walls]
    pivot = pb.mean(axis=0)
    rel = pb - pivot
    coarse, fine = voxel_filter(rel, SEARCH_VOXEL_M), voxel_filter(rel, MATCH_VOXEL_M)
    k = grid.k
    x, y, th = float(pivot[0]), float(pivot[1]), 0.0
    l0, l1 = grid.levels[0], grid.levels[1]
    x, y, th = k.correlative_search(l0.prob, l0.ox, l0.oy, l0.res, coarse, x, y, th, window_m, l0.res,
                                    math.radians(window_deg), math.radians(0.5))[:3]
    # the best the window holds at its edge: the answer may lie beyond, and this is not it
    edge = max(abs(x - pivot[0]), abs(y - pivot[1])) > window_m - l0.res or abs(th) > math.radians(window_deg - 0.5)
    x, y, th = k.correlative_search(l1.prob, l1.ox, l1.oy, l1.res, coarse, x, y, th, l0.res, l1.res / 2,
                                    math.radians(0.5), math.radians(0.1))[:3]
    pose, H, _ = grid.match(fine, np.array([x, y, th]))
    hit, overlap = _landed(grid, fine, pose)
    source = kb.source or "the later survey"
    if edge:
        raise InputError(f"{source}: its best place on {ka.source or 'the earlier survey'}'s map is at the edge of the search "
                         f"(±{window_m:g} m, ±{window_deg:g}°): their GPS put them further apart than that; widen --window")
    if overlap < MIN_OVERLAP or hit < MIN_HIT or not np.all(np.isfinite(H)) or np.linalg.eigvalsh(H)[0] <= 0:
        raise InputError(f"{source}: not found on {ka.source or 'the earlier survey'}'s map "
                         f"(overlap {overlap:.0%}, {hit:.0%} of it on walls; expected {MIN_OVERLAP:.0%} and "
                         f"{MIN_HIT:.0%}): do they cover the same place, within {window_m:g} m of where their GPS puts them?")
    # the keyframes on the map as the rigid placement puts them, then bent piece by piece (register_piecewise)
    from .register_piecewise import refine

    c, s = math.cos(pose[2]), math.sin(pose[2])
    at = _to_map(poses_b[:, :2], gb, crs) - pivot
    rigid = np.column_stack([pose[0] + c * at[:, 0] - s * at[:, 1], pose[1] + s * at[:, 0] + c * at[:, 1],
                             poses_b[:, 2] + math.radians(gb.gamma_deg) + pose[2]])
    split = np.cumsum([len(q) for q in pts_b])[:-1]
    scans = [q[m] for q, m in zip(pts_b, np.split(walls, split))]
    bent = refine(grid, scans, rigid, lambda rel, p: _landed(grid, rel, p))
    # control points: the later survey's keyframe positions, and where they belong on the earlier map
    cps = control_points_of(poses_b, bent.poses, crs)
    return Registration((float(pose[0] - pivot[0]), float(pose[1] - pivot[1])), math.degrees(pose[2]), hit, overlap,
                        len(fine), cps, stamps_b, poses_b, bent.poses, crs, (bent.anchored, bent.pieces), bent.moved_m,
                        bent.targets)


def bent_trajectory(reg: Registration, trajectory: Trajectory, g: Georeference) -> Trajectory:
    """The later survey's trajectory as the piecewise registration puts it, in its local frame under
    placement `g` (its control points' fit): each pose moved as its neighbouring keyframes were."""
    assert reg.keyframes_map is not None and reg.keyframes_local is not None and reg.keyframes_ns is not None
    return trajectory_through(reg.keyframes_ns, reg.keyframes_local, reg.keyframes_map, reg.map_crs, trajectory, g,
                              "bent onto another survey's map")


def control_points_of(local: np.ndarray, mapped: np.ndarray, crs: str) -> tuple[ControlPointConfig, ...]:
    """CONTROL_POINTS of a survey's keyframes spread along it: where its own trajectory has them (`local`)
    and where they belong on a map in `crs` (`mapped`)."""
    from ..geometry.georef import to_wgs84

    pick = np.linspace(0, len(local) - 1, min(CONTROL_POINTS, len(local))).astype(int)
    lon, lat = to_wgs84(crs).transform(mapped[pick, 0], mapped[pick, 1])
    return tuple(ControlPointConfig(name=f"registered {k + 1}", x_m=float(local[i, 0]), y_m=float(local[i, 1]),
                                    lon_deg=float(lo_), lat_deg=float(la_))
                 for k, (i, lo_, la_) in enumerate(zip(pick, lon, lat)))


def trajectory_through(stamps_ns: np.ndarray, local: np.ndarray, mapped: np.ndarray, crs: str, trajectory: Trajectory,
                       g: Georeference, why: str) -> Trajectory:
    """`trajectory` moved, in its local frame under placement `g`, so that its keyframes (taken at
    `stamps_ns`, where it has them: `local`) go where `mapped` (poses in `crs`) puts them; each pose
    between keyframes moved as its neighbours were."""
    from ..geometry.georef import lonlat_to_local, to_wgs84

    lon, lat = to_wgs84(crs).transform(mapped[:, 0], mapped[:, 1])
    xy = lonlat_to_local(np.column_stack([lon, lat]), g)
    target = np.column_stack([xy, mapped[:, 2] - math.radians(g.gamma_deg)])
    # each keyframe's correction, as the rigid transform from its own pose to its target, then interpolated
    dth = np.unwrap(target[:, 2] - local[:, 2])
    c, s = np.cos(dth), np.sin(dth)
    tx = target[:, 0] - (c * local[:, 0] - s * local[:, 1])
    ty = target[:, 1] - (s * local[:, 0] + c * local[:, 1])
    t = trajectory.stamp_ns.astype(np.float64)
    k = stamps_ns.astype(np.float64)
    a, bx, by = np.interp(t, k, dth), np.interp(t, k, tx), np.interp(t, k, ty)
    x, y = trajectory.xyz_m[:, 0], trajectory.xyz_m[:, 1]
    xyz = trajectory.xyz_m.copy()
    xyz[:, 0] = np.cos(a) * x - np.sin(a) * y + bx
    xyz[:, 1] = np.sin(a) * x + np.cos(a) * y + by
    rpy = trajectory.rpy_rad.copy()
    rpy[:, 2] = rpy[:, 2] + a
    return replace(trajectory, xyz_m=xyz, rpy_rad=rpy, source=f"{trajectory.source}; {why}")


def _map_of(sensor_xy: tuple[float, float], pts: list[np.ndarray], poses: np.ndarray, g: Georeference | None,
            ms: MatcherSettings, margin_m: float) -> Mapper:
    """An occupancy grid of a survey's keyframes in its placement's projected CRS (None: its local frame)."""
    from ..geometry.georef import local_to_projected

    w = local_to_projected(poses[:, :2], g) if g is not None else poses[:, :2]
    heads = poses[:, 2] + (math.radians(g.gamma_deg) if g is not None else 0.0)
    return _grid_of(sensor_xy, [(pts, w, heads)], ms, margin_m)


def _grid_of(sensor_xy: tuple[float, float], placed: list[tuple[list[np.ndarray], np.ndarray, np.ndarray]],
             ms: MatcherSettings, margin_m: float) -> Mapper:
    """One fixed occupancy grid of keyframes already placed on a map: (points, positions, headings) each."""
    w = np.concatenate([xy for _, xy, _ in placed])
    lo, hi = w.min(axis=0) - ms.max_range_m, w.max(axis=0) + ms.max_range_m
    centre = (lo + hi) / 2
    grid = Mapper(ms, np.asarray(sensor_xy), centre=(float(centre[0]), float(centre[1])),
                  half_m=float(max(hi - lo) / 2 + margin_m), grow=False)
    for pts, xy, heads in placed:
        for q, (x, y), th in zip(pts, xy, heads):
            grid.update(q.astype(np.float64), np.array([x, y, th]))
    return grid


def _near(keys: KeyframeScans, g: Georeference, crs: str, near_xy: np.ndarray, reach_m: float
          ) -> tuple[list[np.ndarray], np.ndarray]:
    """A placed survey's keyframes (points, local poses) within reach_m of any of `near_xy` (map CRS)."""
    from scipy.spatial import cKDTree

    d, _ = cKDTree(near_xy).query(_to_map(keys.poses[:, :2], g, crs))
    keep = np.flatnonzero(d <= reach_m)
    pts = keys.scans()
    return [pts[i] for i in keep], keys.poses[keep]


def _map_of_parts(sensor_xy: tuple[float, float], parts: list[tuple[list[np.ndarray], np.ndarray, Georeference]],
                  crs: str, ms: MatcherSettings, margin_m: float) -> Mapper:
    """One occupancy grid, in `crs`, of several placed surveys' keyframes (points, local poses, placement)."""
    placed = [(pts, _to_map(poses[:, :2], g, crs), poses[:, 2] + math.radians(g.gamma_deg))
              for pts, poses, g in parts if len(poses)]
    return _grid_of(sensor_xy, placed, ms, margin_m)


def _occupancy(grid: Mapper, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The finest level's occupancy at each point (NaN outside the grid)."""
    level = grid.levels[-1]
    j = np.floor((x - level.ox) / level.res).astype(int)
    i = np.floor((y - level.oy) / level.res).astype(int)
    inside = (i >= 0) & (j >= 0) & (i < level.prob.shape[0]) & (j < level.prob.shape[1])
    out = np.full(len(x), np.nan)
    out[inside] = level.prob[i[inside], j[inside]]
    return out


def _on_walls(grid: Mapper, xy: np.ndarray) -> np.ndarray:
    """Which points land where the grid's finest level says occupied."""
    return np.nan_to_num(_occupancy(grid, xy[:, 0], xy[:, 1]), nan=0.0) > 0.6


def _landed(grid: Mapper, pts: np.ndarray, pose: np.ndarray) -> tuple[float, float]:
    """(share of the points inside the map that land on its walls, share of the points inside it)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    p = _occupancy(grid, pose[0] + c * pts[:, 0] - s * pts[:, 1], pose[1] + s * pts[:, 0] + c * pts[:, 1])
    inside = np.isfinite(p)
    if not inside.any():
        return 0.0, 0.0
    known = p[inside] != 0.5
    if not known.any():
        return 0.0, 0.0
    return float(np.mean(p[inside][known] > 0.6)), float(np.mean(inside) * np.mean(known))
