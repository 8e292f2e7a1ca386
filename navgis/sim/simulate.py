"""The campus survey simulator: drive a scene, ray-cast both lasers, emit GPS as NMEA and odometry.

Seeded and deterministic. Returns the Survey exactly as a real recording would give it, and the
ground truth every accuracy test scores against.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely
from pyproj import Transformer
from shapely.geometry import LineString, MultiPolygon, Polygon

from .. import __version__
from ..formats.nmea import decode
from ..geometry.raster import Grid, as_multipolygon, mask_to_polygon
from ..model import Georeference, LaserMount, LaserScans, NmeaLog, Rig, Survey, Trajectory, WheelOdometry, atlas_2000
from .campus_scene import on_day, on_route
from .gnss import gps_errors, nmea_epoch
from .raycast import RasterWindows, cast_rays
from .scene import AVEIRO_LAT_DEG, AVEIRO_LON_DEG, Scene, changed, driven_past, rerouted, scene_named
from .truth import SimTruth, TruthObstacle
from ..model.rotation import rpy_matrices
from .vehicle import RATE_HZ, TruePath, drive

START = dt.datetime(2026, 5, 12, 10, 15, 0, tzinfo=dt.timezone.utc)
OBSERVED_CELL_M = 0.25
SCAN_CHUNK = 64

Progress = Callable[[str, float], None]


@dataclass(frozen=True)
class SimOptions:
    scene: str = "plaza"
    seed: int = 0
    duration_s: float | None = None  # None: drive the whole path
    laps: int = 1                     # times round the scene's loop (the ramp's is 75 m)
    odometry_scale: float = 1.01
    steering_bias_deg: float = 0.1
    gps_rate_hz: float = 1.0
    gps_latency_s: float = 0.08
    people: bool = True
    dropout_rate: float = 0.001
    # A knock: from this time on the inclined laser sits moved by (dx, dy, dz m, droll, dpitch, dyaw deg),
    # while the survey still records the mount it had at the start.
    knock_at_s: float | None = None
    # Real Hokuyos' ways (the random-scene benchmark turns them on): range noise that grows with range,
    # mixed pixels at depth edges, glass and dark paint with no return, foliage returning from inside.
    sensor_effects: bool = False
    knock: tuple[float, float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    # The same place surveyed again: days after the first survey, the loop started elsewhere or
    # driven backwards, and the scene changed between them (scene.changed's specs).
    days_later: float = 0.0
    start_fraction: float = 0.0
    reverse: bool = False
    changes: tuple[str, ...] = ()
    # A campus scene's drive, round one of its blocks (None: its first).
    route: int | None = None

    @property
    def start(self) -> dt.datetime:
        return START + dt.timedelta(days=self.days_later)

    @property
    def start_ns(self) -> int:
        return int(round(self.start.timestamp() * 1e3)) * 1_000_000


def _no_progress(stage: str, fraction: float) -> None:
    pass


def _interp_path(p: TruePath, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (N,3) and rotation (N,3,3) of base_link at arbitrary times."""
    xyz = np.column_stack([np.interp(t_s, p.t_s, a) for a in (p.x, p.y, p.z)])
    rot = rpy_matrices(np.interp(t_s, p.t_s, p.roll), np.interp(t_s, p.t_s, p.pitch), np.interp(t_s, p.t_s, p.yaw))
    return xyz, rot


def _scan_laser(scene: Scene, rasters: RasterWindows, path: TruePath, mount: LaserMount, stamps_s: np.ndarray,
                rng: np.random.Generator, opts: SimOptions, progress: Progress, label: str, ids_only: bool = False
                ) -> tuple[np.ndarray, list[np.ndarray]]:
    """Ranges (scans x beams, ROS conventions) and, per chunk, the true returns as (x, y, id) rows: what
    the truth needs of them, kept small because a campus survey casts hundreds of millions of rays
    (`ids_only`: what each return hit, and nothing else)."""
    spec = mount.spec
    beam_dir = np.column_stack([np.cos(spec.angles_rad), np.sin(spec.angles_rad), np.zeros(spec.beam_count)])
    beam_dt = np.arange(spec.beam_count) * spec.time_increment_s
    m_rot, m_t = mount.mount[:3, :3], mount.mount[:3, 3]
    people = scene.people if opts.people else ()
    ranges = np.empty((len(stamps_s), spec.beam_count), dtype=np.float32)
    codes = np.array([0] + [EFFECT_CODES.get(p.kind, 0) for p in scene.prisms], dtype=np.int8)
    hits: list[np.ndarray] = []
    for c0 in range(0, len(stamps_s), SCAN_CHUNK):
        t = (stamps_s[c0:c0 + SCAN_CHUNK, None] + beam_dt[None, :]).ravel()
        pos, rot = _interp_path(path, t)
        origins = pos + rot @ m_t
        dirs = np.einsum("nij,jk,nk->ni", rot, m_rot, np.tile(beam_dir, (len(t) // spec.beam_count, 1)))
        near = _people_within(people, t, origins, spec.range_max_m)
        if len(near):
            pxy = np.stack([people[k].position(t) for k in near], axis=1)
            base = scene.ground(pxy[..., 0], pxy[..., 1])
            top = base + np.array([people[k].height_m for k in near])
            radii = np.array([people[k].radius_m for k in near])
        else:
            pxy = base = top = radii = None
        raster = rasters.covering(origins, spec.range_max_m + 0.1)
        r, hit = cast_rays(raster, origins, dirs, spec.range_min_m, spec.range_max_m, pxy, radii, base, top)
        if len(near):   # a person's id is -(its index in the scene + 1), not in the chunk's list
            person = (hit < 0) & (hit != -32768)
            hit[person] = -(near[-hit[person] - 1] + 1)
        hit_pts = origins + dirs * np.where(np.isfinite(r), r, 0.0)[:, None]
        if opts.sensor_effects:
            noisy = _sensor_effects(r, hit, spec, codes, rng)
            seen = np.isfinite(r) & np.isfinite(noisy)   # the truth counts what returned: glass mostly does not
        else:
            seen = np.isfinite(r)
            noisy = r + rng.normal(0.0, spec.range_sigma_m, r.shape)
        hits.append(hit[seen].astype(np.int32) if ids_only else np.column_stack([hit_pts[:, :2], hit])[seen])
        noisy = np.round(noisy, 3)  # the sensor reports whole millimetres
        noisy[~np.isfinite(r) | (noisy > spec.range_max_m)] = np.inf
        noisy[noisy < spec.range_min_m] = -np.inf
        noisy[rng.random(r.shape) < opts.dropout_rate] = np.nan
        ranges[c0:c0 + SCAN_CHUNK] = noisy.reshape(-1, spec.beam_count)
        progress(label, min(1.0, (c0 + SCAN_CHUNK) / len(stamps_s)))
    return ranges, hits


def _people_within(people: tuple, t: np.ndarray, origins: np.ndarray, reach_m: float) -> np.ndarray:
    """Indices of the people a chunk of rays could meet: on a campus most are far away, and every ray
    is tested against every person it is given."""
    if not people:
        return np.zeros(0, dtype=np.int64)
    lo, hi = origins[:, :2].min(axis=0) - reach_m - 1.0, origins[:, :2].max(axis=0) + reach_m + 1.0
    ts = np.linspace(t[0], t[-1], 9)

    def near(p) -> bool:  # noqa: ANN001 - a walker: within reach at one of the nine times, or between two
        at, slack = p.position(ts), 2.0 * p.speed_mps * (ts[1] - ts[0]) + p.radius_m
        return bool(np.any(np.all((at >= lo - slack) & (at <= hi + slack), axis=1)))

    return np.asarray([k for k, p in enumerate(people) if near(p)], dtype=np.int64)


EFFECT_CODES = {"glass": 1, "car": 2, "hedge": 3}


def _sensor_effects(r: np.ndarray, hit: np.ndarray, spec, codes: np.ndarray, rng: np.random.Generator) -> np.ndarray:  # noqa: ANN001
    """Ranges as a real Hokuyo reports them, from the true ones of a chunk of whole scans (flattened).

    Glass returns 10 % of beams, dark car paint 70 %; foliage returns from up to 40 cm inside half
    the time; where neighbouring beams straddle an edge (a jump of over 30 cm) half of them return a
    mixed pixel between the two surfaces; the noise grows with range as the laser's spec says
    (`LaserSpec.range_sigma`: past 4 m for both Hokuyos)."""
    out = np.array(r, dtype=np.float64)
    c = np.where(hit > 0, codes[np.clip(hit, 0, len(codes) - 1)], 0)
    out[(c == 1) & (rng.random(out.shape) < 0.9)] = np.inf
    out[(c == 2) & (rng.random(out.shape) < 0.3)] = np.inf
    porous = (c == 3) & np.isfinite(out) & (rng.random(out.shape) < 0.5)
    out[porous] += rng.uniform(0.0, 0.4, int(porous.sum()))
    rows = out.reshape(-1, spec.beam_count)
    nxt = np.roll(rows, -1, axis=1)
    with np.errstate(invalid="ignore"):   # inf - inf where neither beam returned: not an edge
        edge = np.isfinite(rows) & np.isfinite(nxt) & (np.abs(rows - nxt) > 0.3)
    edge[:, -1] = False
    mix = edge & (rng.random(rows.shape) < 0.5)
    w = rng.uniform(0.0, 1.0, int(mix.sum()))
    rows[mix] = rows[mix] * (1.0 - w) + nxt[mix] * w
    sigma = spec.range_sigma(np.where(np.isfinite(out), out, 0.0))
    return out + rng.normal(0.0, 1.0, out.shape) * sigma


def _intensities(ranges: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    r = np.where(np.isfinite(ranges), ranges, 60.0)
    return np.round(np.clip(6000.0 * np.exp(-r / 12.0) + rng.normal(0, 80, r.shape), 0, 12000)).astype(np.float32)


def simulate(opts: SimOptions = SimOptions(), progress: Progress = _no_progress) -> tuple[Survey, SimTruth]:
    scene = scene_named(opts.scene)
    if opts.route is not None:
        scene = on_route(scene, opts.route)
    scene = driven_past(rerouted(changed(on_day(scene, opts.days_later), opts.changes), opts.start_fraction, opts.reverse))
    rig: Rig = atlas_2000()
    rng = np.random.default_rng(opts.seed)
    path = drive(scene, opts.duration_s, rig.wheelbase_m, rig.track_m, laps=opts.laps)
    duration = float(path.t_s[-1])
    progress("drive", 1.0)
    rasters = RasterWindows(scene)
    progress("scene", 1.0)

    def stamps(period: float, offset: float) -> np.ndarray:
        last = duration - period  # every scan must finish inside the drive
        return np.arange(offset, last, period)

    assert rig.horizontal is not None and rig.inclined is not None
    h_t = stamps(rig.horizontal.spec.scan_period_s, 0.0)
    i_t = stamps(rig.inclined.spec.scan_period_s, 0.013)
    h_r, h_hits = _scan_laser(scene, rasters, path, rig.horizontal, h_t, rng, opts, progress, "horizontal laser",
                              ids_only=True)
    if opts.knock_at_s is None:
        i_r, i_hits = _scan_laser(scene, rasters, path, rig.inclined, i_t, rng, opts, progress, "inclined laser")
    else:
        from .miscalibrate import moved

        after = LaserMount(rig.inclined.sensor, rig.inclined.spec, moved(rig.inclined.mount, opts.knock[:3], opts.knock[3:]))
        k = int(np.searchsorted(i_t, opts.knock_at_s))
        r0, h0 = _scan_laser(scene, rasters, path, rig.inclined, i_t[:k], rng, opts, progress, "inclined laser")
        r1, h1 = _scan_laser(scene, rasters, path, after, i_t[k:], rng, opts, progress, "inclined laser")
        i_r, i_hits = np.concatenate([r0, r1]), h0 + h1
    to_ns = lambda t: opts.start_ns + np.round(np.asarray(t) * 1e9).astype(np.int64)  # noqa: E731
    horizontal = LaserScans("horizontal", rig.horizontal.spec, to_ns(h_t), h_r, _intensities(h_r, rng))
    inclined = LaserScans("inclined", rig.inclined.spec, to_ns(i_t), i_r, None)

    # GPS: the antenna's true position, projected onto the Earth, plus the receiver's errors.
    to_geo = Transformer.from_crs(
        f"+proj=tmerc +lat_0={AVEIRO_LAT_DEG} +lon_0={AVEIRO_LON_DEG} +k=1 +x_0=0 +y_0=0 +ellps=WGS84", "EPSG:4326",
        always_xy=True)
    g_t = np.arange(1.0, duration, 1.0 / opts.gps_rate_hz)
    pos, rot = _interp_path(path, g_t)
    antenna = pos + rot @ rig.gps_antenna_m
    en = scene.scene_to_en(antenna[:, :2])
    err, outlier = gps_errors(g_t, rng)
    lon, lat = to_geo.transform(en[:, 0] + err[:, 0], en[:, 1] + err[:, 1])
    dropout = np.zeros(len(g_t), dtype=bool)
    if len(g_t) > 40:
        d0 = int(rng.integers(15, len(g_t) - 20))
        dropout[d0:d0 + 6] = True
    speed = np.interp(g_t, path.t_s, path.speed_mps)
    course = 90.0 - np.rad2deg(np.interp(g_t, path.t_s, path.yaw) + np.deg2rad(scene.rotation_deg))
    stamps_ns: list[int] = []
    lines: list[str] = []
    for k, t in enumerate(g_t):
        when = opts.start + dt.timedelta(seconds=float(t))
        sats = int(rng.integers(6, 12))
        hdop = float(np.clip(rng.normal(1.2, 0.3), 0.6, 3.0))
        if dropout[k]:
            out = nmea_epoch(when, None, None, 0.0, 0, 3, 99.9, 0.0, 0.0)
        else:
            out = nmea_epoch(when, float(lat[k]), float(lon[k]), 12.0 + antenna[k, 2], 1, sats, hdop, speed[k], course[k])
        recv = t + opts.gps_latency_s + rng.uniform(0.0, 0.02)
        for j, s in enumerate(out):
            stamps_ns.append(int(to_ns(recv + 0.012 * j)))
            lines.append(s)
    nmea = NmeaLog(np.array(stamps_ns, dtype=np.int64), tuple(lines))
    gps, _ = decode(nmea)

    # Wheel odometry at 50 Hz: scale error on speed, bias on the steering angle.
    o_t = np.arange(0.0, duration, 0.02)
    v = np.interp(o_t, path.t_s, path.speed_mps)
    odometry = WheelOdometry(
        to_ns(o_t),
        v * opts.odometry_scale + rng.normal(0, 0.005, len(o_t)) * (v > 0),
        np.interp(o_t, path.t_s, path.steering_rad) + np.deg2rad(opts.steering_bias_deg) + rng.normal(0, np.deg2rad(0.2), len(o_t)),
    )
    provenance = {
        "generator": "navgis simulate",
        "navgis_version": __version__,
        "scene": scene.name,
        "scene_description": scene.description,
        "seed": opts.seed,
        "laps": opts.laps,
        "duration_s": round(duration, 3),
        "start_utc": opts.start.isoformat(),
        **({"route": opts.route} if opts.route is not None else {}),
        **({"changes": "; ".join(opts.changes)} if opts.changes else {}),
    }
    survey = Survey(rig, horizontal, inclined, nmea, gps, odometry, provenance)
    truth = _truth(scene, path, rig, i_hits, h_hits, outlier, dropout, g_t, opts)
    progress("truth", 1.0)
    return survey, truth


def _truth(scene: Scene, path: TruePath, rig: Rig, i_hits: list[np.ndarray], h_hits: list[np.ndarray],
           gps_outlier: np.ndarray, gps_dropout: np.ndarray, gps_t: np.ndarray, opts: SimOptions) -> SimTruth:
    # The local survey frame is base_link's pose at the first instant, flattened to 2D.
    x0, y0, yaw0 = path.x[0], path.y[0], path.yaw[0]
    c, s = np.cos(-yaw0), np.sin(-yaw0)

    def to_local(xy: np.ndarray) -> np.ndarray:
        d = np.asarray(xy) - (x0, y0)
        return np.column_stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]])

    def poly_local(p: Polygon) -> Polygon:
        return shapely.affinity.rotate(shapely.affinity.translate(p, -x0, -y0), -yaw0, origin=(0, 0), use_radians=True)

    step = int(RATE_HZ / 50)
    sel = slice(None, None, step)
    xy = to_local(np.column_stack([path.x[sel], path.y[sel]]))
    traj = Trajectory(
        opts.start_ns + np.round(path.t_s[sel] * 1e9).astype(np.int64),
        np.column_stack([xy, path.z[sel] - path.z[0]]),
        np.column_stack([path.roll[sel], path.pitch[sel], path.yaw[sel] - yaw0]),
        np.ones(len(xy)), "simulator truth",
    )
    offset = scene.scene_to_en(np.array([[x0, y0]]))[0]
    georef = Georeference(AVEIRO_LAT_DEG, AVEIRO_LON_DEG, float(np.rad2deg(yaw0) + scene.rotation_deg),
                          float(offset[0]), float(offset[1]), 1.0, "simulator truth")
    ih = np.concatenate(i_hits) if i_hits else np.zeros((0, 3))
    static = ih[ih[:, 2] >= 0]
    n_ids = len(scene.prisms) + 1
    i_count = np.bincount(static[:, 2].astype(np.int64), minlength=n_ids)
    h_count = sum((np.bincount(np.clip(h, 0, None), minlength=n_ids) for h in h_hits),
                  np.zeros(n_ids, dtype=np.int64))
    obstacles: list[TruthObstacle] = []
    for k, prism in enumerate(scene.prisms):
        obstacles.append(TruthObstacle(prism.name, "positive", poly_local(prism.footprint), prism.height_m,
                                       int(i_count[k + 1]), int(h_count[k + 1])))
    ground = static[static[:, 2] == 0]
    for dep in scene.depressions:
        inside = shapely.contains_xy(dep.footprint, ground[:, 0], ground[:, 1])
        obstacles.append(TruthObstacle(dep.name, "negative", poly_local(dep.footprint), dep.depth_m, int(inside.sum()), 0))
    # What the inclined laser saw of the static world, on the same local grid the metrics use.
    seen = to_local(static[:, :2])
    grid = Grid.covering(seen, OBSERVED_CELL_M)
    observed = mask_to_polygon(grid.count(seen) > 0, grid)
    blocked = shapely.union_all([o.polygon for o in obstacles] + [poly_local(z) for z in scene.steep_zones])
    navigable = observed.difference(blocked)
    people_hits = ih[ih[:, 2] < 0]
    people_tracks = []
    for person in scene.people if opts.people else ():
        t = np.linspace(0.0, path.t_s[-1], 200)
        people_tracks.append(LineString(to_local(person.position(t))).buffer(person.radius_m))
    return SimTruth(
        scene=scene.name, seed=opts.seed, georef=georef, trajectory=traj, obstacles=tuple(obstacles),
        observed=observed, navigable=as_multipolygon(navigable),
        people_swept=as_multipolygon(shapely.union_all(people_tracks)) if people_tracks else MultiPolygon(),
        people_points=int(len(people_hits)),
        gps_outliers=int(gps_outlier.sum()), gps_dropout_s=float(gps_dropout.sum() / opts.gps_rate_hz),
        vehicle_width_m=rig.vehicle_width_m,
    )
