"""Scan-to-map localisation: coarse-to-fine Gauss-Newton with a motion prior, on growing grids.

Each scan starts from the previous pose moved by the motion prior (wheel odometry when the
survey has it, else constant velocity; hector uses the previous pose alone). It is matched
against 0.2, 0.1 and 0.05 m grids in turn, and the map is updated after enough motion.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from ...columns import column_max, column_min
from ...errors import InputError
from ...model import LaserMount, LaserScans, Trajectory
from .grid import GridLevel, logit
from .with_car import WithCar
from .ground import ReliefMap
from .map_points import BeamLookup, fill_surfaces, kept_joins, to_world
from .pose_graph import compose, relative
from .backend import DEFAULT as DEFAULT_BACKEND
from .backend import kernels

Progress = Callable[[str, float], None]


_NONE = np.zeros(0, dtype=np.int64)


@dataclass(frozen=True)
class MatcherSettings:
    resolutions_m: tuple[float, ...] = (0.2, 0.1, 0.05)
    backend: str = DEFAULT_BACKEND    # "numba" or "numpy" (the fallback, same answers)
    iterations: tuple[int, ...] = (8, 6, 6)  # hector: 4, 4, 6; more coarse steps recover 100 % from 0.2 m / 5 deg
    min_range_m: float = 0.3
    max_range_m: float = 29.0
    update_distance_m: float = 0.4    # hector's default; 0.2 m was worse in the open (ATE 11 vs 8 cm) and half as fast
    update_angle_rad: float = 0.06
    p_hit: float = 0.9   # hector's update_factor_occupied
    p_miss: float = 0.4  # hector's update_factor_free
    max_angle_step_rad: float = 0.2
    max_correction_m: float = 0.5     # a match further than this from the prior is rejected
    max_step_correction_m: float = 0.02     # per scan, away from the motion prior's prediction (0: no gate)
    max_step_correction_rad: float = 0.01
    correction_per_s_m: float = 0.5         # the gate widens with the time since the previous scan
    correction_per_s_rad: float = 0.3
    # ... and with the prior's turn in that step: an odometry off by a share of its turn (late, or
    # slipping in a turn) is off by more in a bigger one. Off for the rig's own 40 Hz wheels (set for
    # another robot's pose odometry by pipeline.matcher_settings, where the numbers are).
    correction_per_rad: float = 0.0
    correction_per_rad_m: float = 0.0
    max_accel_mps2: float = 3.0
    max_yaw_accel_rps2: float = 4.0
    max_speed_mps: float = 4.0        # constant-velocity prior: faster than this is a failed match, not motion
    max_yaw_rate_rps: float = 2.0
    prior_weight: float = 0.0         # pull towards the motion prior, per point (0: initial guess only)
    # A ray's free space ends this many of its range's sigmas (LaserSpec.range_sigma) before its
    # return: a beam that overshoots by its noise carves the near face of the wall it met, and far
    # ahead, where every beam meets a facade at a grazing angle, the wall is eroded on the car's
    # side. On the campus's straight walkways that turned the front end 0.7 degrees per 100 m. The
    # UTM-30LX's three sigmas pass the finest 5 cm cell only beyond 6.7 m, and a constant 1 cm's
    # (CARMEN's, a bag's) never do, so near rays and those logs are carved as before (0: to the return).
    # Four campus blocks, front end alone, mean |heading error| 0.87 -> 0.39 degrees; 30 random
    # patches and the named scenes, aligned ATE 7.1 / 16.4 / 25.3 -> 4.6 / 13.1 / 22.4 cm.
    uncarved_sigmas: float = 3.0
    # The laser's (sigma at short range, its growth per metre), from its LaserSpec: front_end and
    # localise_offline take it from the scans when unset, so the loop closures' submaps are carved
    # as the front end's map is.
    range_noise: tuple[float, float] = (0.0, 0.0)
    ground_cell_m: float = 0.2
    ground_relief_m: float = 0.3      # a place the inclined laser saw with less relief cannot stop a level beam
    # cells of the 3x3 around a return that the inclined laser must have seen (its own always): its
    # sweeps leave holes in 0.2 m cells, and all nine missed 13 % of the ramp's ground hits; seven
    # miss 9 % and still flag no return on a post or a wall (ramp scene without people). Ramp ATE
    # over four seeds: 18 cm with nine, 8 with seven, 10 with six (open scene: 9.0, 8.2, 9.3).
    ground_min_seen: int = 7
    voxel_m: float = 0.1              # one point per cell for matching, so near objects (people) do not outvote far ones
    # Beam k of a sweep leaves k * time_increment after the stamp: each return is carried back to
    # where base_link was at the stamp, moving as the motion prior says (no-op where the format
    # gives no time increment, as CARMEN). At 1 m/s the UTM-30LX's sweep spans 1.9 cm, and turning
    # at 0.6 rad/s 0.65 degrees: the open scene's turns had 0.6 degree yaw errors without it.
    deskew: bool = True
    # Where the scan constrains a direction less than this (Hessian units, the whole scan's; the
    # angle's 25 times, i.e. 5 m of lever arm), the motion prior holds it. A good match's smallest
    # eigenvalue is 500-5000, so this changes little there; at the open scene's turns, where a scan
    # has 30 returns and one direction 1-4, Gauss-Newton slid 2 m along it. Scaled by the number of
    # points instead (0.25 each), it failed the open scene once (50 m) and the Intel log (1.6 m).
    prior_floor: float = 100.0
    # No map update from a scan matched more poorly than this (quality, see FrontEnd). Off: at 0.3
    # it kept a slide out of the open scene's map (30 cm in its last turn), but the Intel log's
    # 180-beam scans have lower quality throughout, and starved of updates it failed (0.11 -> 7 m).
    min_update_quality: float = 0.0
    # See map_points.py. Filling only where few returns ended on the ground: on a slope the car's
    # pitch stretches what is ahead by 1/cos(pitch), and sharp filled walls locked that in (ramp,
    # four seeds: 5.8 cm filled everywhere, 4.3 without the scans with over 30 ground returns).
    fill_chord_m: float = 0.6
    fill_step_m: float = 0.05
    fill_max_ground_beams: int = 30
    # The filled cells' own rays, over their last metres only: between two beams more than a cell
    # apart (beyond 11 m at 0.25 degrees) no return's ray carves the free space in front of a wall,
    # and without it the wall's face is a comb of free and unknown cells. Whole rays, there and
    # back, cost a fifth of the front end's speed.
    surface_ray_m: float = 6.0
    # Wheel odometry's errors are systematic (the simulator's: +1 % on speed, 0.1 degree on the
    # steering), and where a scan leaves one direction unconstrained the prior holds it (see
    # prior_floor), so they leak into the trajectory. Its scale and yaw-rate bias are learned from
    # the steps the laser fixed well (quality >= 0.5) over the last calibrate_m of travel, and the
    # prior is corrected with them. Four seeds (open: six) with odometry, cm as placed (aligned):
    # open 4.9 (3.2) -> 4.0 (2.2), worst 5.4 -> 4.5; plaza 2.1 -> 2.1; ramp 4.2 -> 3.8. Intel (raw
    # odometry): 0.299 -> 0.276 m without loop closures, 0.109 -> 0.122 with them (0.105 with a
    # 15 m window, 0.129 with 60: chaotic at that level).
    calibrate_prior: bool = True
    calibrate_m: float = 30.0
    # Speed-and-steering odometry turns by its distance times its curvature: a wheel that reads
    # long reads the turn long by as much, and a steering bias turns it by a constant amount per
    # metre, not per second. With this, the turn is scaled with the distance and the bias learned
    # per metre. Learned per second on the straights, the bias was wrong in the slow turns at a
    # loop's end and the turn's own scale error not learned at all: random-16 turned 2.7 degrees too
    # far in a U-turn where its scans were blind (0.51 -> 0.06 m). 60 random patches (their own seeds
    # and seed 0), aligned ATE median / p90 / worst 6.7 / 17.0 / 56.8 -> 6.6 / 14.7 / 27.4 cm (15
    # better, 13 worse by a centimetre); the 42 surveys' terrain end to end, recall p10 0.868 ->
    # 0.924. Off: on the simulated campus two of the nine drives bent 0.37 -> 0.83 and 0.40 -> 0.95 m,
    # overlap p90 0.093 -> 1.26 m, recall 0.975 -> 0.907, changes found 8 -> 6 of 8 (not understood
    # yet; one drive alone, r6, 0.46 -> 0.62 m aligned). Another robot's pose odometry errs
    # otherwise too: MIT CSAIL 0.117 -> 0.459 m, Intel 0.091 -> 0.109 m.
    turn_bias_per_m: bool = False
    # Tried and taken out: the odometry's random-walk variance, learned from the steps the laser
    # fixed well, as a Gauss-Newton prior in every match. Infinite Corridor 3.7 -> 0.64 m, but ACES
    # (whose wheels slip now and then) 0.054 -> 0.38 m; with a 3-sigma two-hypothesis test, ACES
    # 0.31 and the corridor 4.9 m. What is missing is a per-step test that tells a slip from a
    # blind scan. Good odometry is kept good at the end instead (offline.keep_better_odometry).
    # Turns: odometry's yaw is worst there (MIT CSAIL's wheels, at 5 Hz, are off by 5-15 degrees
    # in a second of turning), and Gauss-Newton from a guess that far off settles in the wrong
    # minimum with a good-looking Hessian. Where the prior turns by more than turn_search_min_rad,
    # a correlative search on the coarse grid over +-(turn_search_base_rad + turn_search_per_rad *
    # |turn|) starts a second Gauss-Newton, and whichever lands more points on walls wins.
    turn_search: bool = True
    # Returns that move with the car (a ramp's ground line far ahead, a person walking alongside) left
    # out of matching and of the map, by the odometry's motion and this scan's free space (with_car.py).
    # Off: over 16 random patches with the leash on it takes the pipeline's ATE p90 from 37 to 28 cm
    # (random-5 48 -> 21, random-1 21 -> 8), but the open scene's seed 1 from 4.4 to 5.0 cm, at the 5 cm
    # every scene must hold. (Its first version, which kept a return only where the older scan had one
    # where a standing point would be, cost a third of the front end's time and 1.6 cm on that seed.)
    with_car: bool = False
    # Odometry as information along the track: over the last leash_s, the matched steps' progress
    # along the odometry's may differ from the wheels' own distance by leash_m + leash_per_m * it, no
    # more (_AlongTrack). A wheel's distance is good to a per cent or two whatever its heading does;
    # a match is not where a ground line creeping towards the car or a person ahead holds it. First
    # 16 random patches (sensor effects on), pipeline ATE median / p90 / worst 30.0 / 95.7 / 423 cm ->
    # 13.2 / 44.2 / 83.8; 14 held out 22.1 / 287 / 704 -> 19.6 / 136 / 174; the named scenes 4.4 / 5.6
    # / 6.6 -> 3.9 / 4.4 / 4.5. A sliding window: drift is held to about leash_per_m, not stopped. 5 s
    # and 3 % held less (random-8's front end 92 cm against 58). The pipeline holds only the rig's
    # own speed-and-steering odometry (pipeline.matcher_settings), and offline runs a survey held on
    # most of its scans again free (a wrong wheel scale).
    leash: bool = True
    leash_s: float = 10.0
    leash_m: float = 0.05
    leash_per_m: float = 0.02
    # The same for the heading (_Heading): over the last leash_s, the matched turn stays within
    # heading_leash_rad + heading_leash_per_rad * |turn| of the (calibrated) odometry's. A ramp's
    # ground line, which the level laser meets as the car tips down onto it, turned random patch 27
    # 15 degrees in a second while the wheels went straight. Random patches, aligned ATE median / p90
    # / worst: the 30 seeds it was chosen on 7.2 / 17.8 / 96.3 -> 7.2 / 16.2 / 26.1 cm; 30 held out
    # (seed 0) 9.7 / 20.7 / 42.8 -> 9.3 / 16.8 / 25.3; the named scenes unchanged. 1.4 degrees + 5 %
    # held random-16 to a wrong heading (11 -> 123 cm), 3.4 degrees + 15 % held less. Off here: the
    # pipeline holds only the rig's own speed-and-steering odometry (pipeline.matcher_settings).
    heading_leash: bool = False
    heading_leash_rad: float = 0.035
    heading_leash_per_rad: float = 0.1
    turn_search_min_rad: float = 0.03
    turn_search_base_rad: float = 0.05
    turn_search_per_rad: float = 0.5
    turn_search_max_rad: float = 0.35
    turn_search_xy_m: float = 0.2
    # A pose odometry that repeats a value (late messages) is measured from the scan where that value
    # first came (_from_anchor). MIT CSAIL, over six start offsets: ATE median 0.391 -> 0.316 m, worst
    # 3.56 -> 1.90; the worst single step 0.78 -> 0.29 m.
    stale_anchor: bool = True
    confirm_updates: bool = True
    confirm_margin_m: float = 0.15
    confirm_margin_per_m: float = 0.02


def _from_anchor(anchor: np.ndarray, a: tuple[float, float, float], b: tuple[float, float, float],
                 prev: tuple[float, float, float]) -> tuple[float, float, float]:
    """The prior's step from pose `a` to `b`, started from the scan where the prior's value `a`
    first came (`anchor`, our pose there) rather than from the previous scan, in the frame of the
    previous pose `prev`.

    A pose odometry attached to each scan repeats itself when its messages are late (MIT CSAIL's
    froze for a second of driving, then jumped 0.8 m and 50 degrees). Meanwhile the scans, matched
    from a standing prior, moved on by themselves; the jump, added on top of where they got to,
    counted that driving twice (0.75 m off on one step). Measured from where the value first came,
    it counts it once; for a robot that stood still the two are the same."""
    guess = compose(anchor, relative(np.asarray(a), np.asarray(b)))
    dlx, dly, dth = relative(np.asarray(prev), guess).tolist()
    return dlx, dly, dth


def beam_directions(scans: LaserScans, mount: LaserMount) -> np.ndarray:
    """Each beam's unit vector in base_link (computed once per survey, not per scan)."""
    a = scans.spec.angles_rad
    return np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)]) @ mount.mount[:3, :3].T


def scan_xy(scans: LaserScans, mount: LaserMount, i: int, s: MatcherSettings = MatcherSettings()) -> np.ndarray:
    """Valid returns of scan i in base_link (x, y), within the matcher's range limits."""
    from . import kernels_numpy  # one scan at a time: the plain version costs no compilation

    pts, _, _ = kernels_numpy.matcher_points(scans.ranges_m[i], beam_directions(scans, mount), mount.mount[:3, 3],
                                          float(s.min_range_m), float(s.max_range_m), None, None, 0.0, 0.0, 1.0,
                                          0.0, 0.0, 0.0, 0.0, 9, False, 0.0, 0.0, 0.0, 0.0)
    return pts


def _confirm(pending: tuple[np.ndarray, np.ndarray, tuple[float, float, float], int], pose: tuple[float, float, float],
             ranges: np.ndarray, lookup: BeamLookup, mapper: Mapper, key_points: list[np.ndarray],
             key_joins: list[np.ndarray], s: MatcherSettings) -> int:
    """Put the waiting keyframe (its returns, traced, and its surface cells) into the map without
    what the scan at `pose` saw through, and leave the same out of its key points (the loop
    closures' submaps). Returns how many points it left out."""
    rays, surface, at, k = pending
    pts = np.concatenate([rays, surface])
    keep = ~lookup.seen_through(to_world(pts, at), pose, ranges, s.confirm_margin_m, s.confirm_margin_per_m)
    mapper.update(np.ascontiguousarray(pts[keep]), np.array(at), int(keep[:len(rays)].sum()))
    keep_rays = keep[:len(rays)]   # the key points are these returns, stored as float32
    if not keep_rays.all():
        key_joins[k] = kept_joins(key_joins[k], keep_rays)
        key_points[k] = key_points[k][keep_rays]
    return int(len(pts) - keep.sum())


def _calibration(cal: list[float]) -> tuple[float, float]:
    """Odometry scale (within +-10 %) and turn bias (per second, or per metre with
    MatcherSettings.turn_bias_per_m) from front_end's running sums; none until a metre and five
    seconds (metres) of well-fixed steps are in."""
    scale = max(0.9, min(1.1, cal[0] / cal[1])) if cal[1] > 1.0 else 1.0
    return scale, (cal[2] / cal[3] if cal[3] > 5.0 else 0.0)


def voxel_filter(pts: np.ndarray, cell_m: float) -> np.ndarray:
    """One point per cell (the first): uniform density in space, as Cartographer's voxel filter.

    A person 2 m away covers 40 beams and a wall 25 m away the same 40 beams over 10 times the
    length; without this the person, which moves, outvotes the wall.
    """
    if cell_m <= 0 or len(pts) == 0:
        return pts
    from . import kernels_numpy

    return np.ascontiguousarray(pts[kernels_numpy.voxel_first(pts, cell_m, None, 0, 0)])


class _Window:
    """A running excess over the last `window_s`, held within `base + per * amount` (the amount the
    odometry moved or turned in that window): the clamp both leashes share."""

    def __init__(self, window_s: float, base: float, per: float) -> None:
        self.window_ns, self.base, self.per = window_s * 1e9, base, per
        self.steps: deque[tuple[int, float, float]] = deque()   # stamp, excess, amount
        self.excess = self.amount = 0.0
        self.held = 0

    def clamp(self, t_ns: int, excess: float, amount: float, holdable: bool = True) -> float:
        """The correction to add to this step's excess so that the window's stays within budget."""
        while self.steps and self.steps[0][0] < t_ns - self.window_ns:
            _, e, a = self.steps.popleft()
            self.excess -= e
            self.amount -= a
        budget = self.base + self.per * (self.amount + amount)
        total = self.excess + excess
        fix = 0.0
        if abs(total) > budget and holdable:
            fix = math.copysign(budget, total) - total
            excess += fix
            self.held += 1
        self.steps.append((t_ns, excess, amount))
        self.excess += excess
        self.amount += amount
        return fix


class _AlongTrack(_Window):
    """How far the matched steps went along the odometry's, against how far the odometry went,
    over the last `window_s`: a wheel's distance is good to a few per cent whatever the heading
    (which drifts), so a match that runs ahead of it or lags (a ramp's ground line that moves, a
    row of posts one spacing off) is held within `m + per_m * distance` of it."""

    def __init__(self, window_s: float, m: float, per_m: float) -> None:
        super().__init__(window_s, m, per_m)

    def hold(self, t_ns: int, step: tuple[float, float], matched: tuple[float, float]) -> float:
        """The along-track correction (m, to add along the odometry's step) for a matched step;
        both steps in the previous pose's frame."""
        length = math.hypot(step[0], step[1])
        excess = 0.0
        if length > 1e-6:
            excess = (matched[0] * step[0] + matched[1] * step[1]) / length - length
        # standing still, there is no track to hold it along
        return self.clamp(t_ns, excess, length, holdable=length > 1e-6)


class _Heading(_Window):
    """How far the matched heading turned against the (calibrated) odometry's turn over the last
    `window_s`: held within `rad + per_rad * |turned|`. Steering odometry's heading drifts by a
    degree or two in 10 s, but it does not turn 15 degrees in one second when the car went straight."""

    def __init__(self, window_s: float, rad: float, per_rad: float) -> None:
        super().__init__(window_s, rad, per_rad)

    def hold(self, t_ns: int, odometry_dth: float, matched_dth: float) -> float:
        return self.clamp(t_ns, matched_dth - odometry_dth, abs(odometry_dth))


class Mapper:
    """The growing multi-resolution map, and matching a scan against it."""

    def __init__(self, settings: MatcherSettings, sensor_xy: np.ndarray, centre: tuple[float, float] = (0.0, 0.0),
                 half_m: float = 40.0, grow: bool = True) -> None:
        self.s = settings
        s0, per_m = settings.range_noise
        # a constant noise whose sigmas stay inside the finest cell leaves every ray whole: no per-ray work
        reaches = per_m > 0 or settings.uncarved_sigmas * s0 >= min(settings.resolutions_m)
        self.noise = settings.range_noise if settings.uncarved_sigmas > 0 and reaches else None
        cx, cy = centre
        self.levels = [GridLevel(r, cx - half_m, cy - half_m, cx + half_m, cy + half_m) for r in settings.resolutions_m]
        self.grow = grow
        self.k = kernels(settings.backend)
        self.sensor = np.asarray(sensor_xy, dtype=np.float64)
        self.l_occ, self.l_free = logit(settings.p_hit), logit(settings.p_miss)
        self.updates = 0
        self._lam_floor = np.diag([1.0, 1.0, 25.0]) * settings.prior_floor   # built per scan it cost 4 % of the front end

    def match(self, pts: np.ndarray, guess: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Coarse to fine Gauss-Newton from `guess`; returns pose, the finest Hessian and residual."""
        s = self.s
        x, y, th = guess
        H = np.zeros((3, 3))
        sq = 0.0
        # The motion prior as a Gaussian factor: Lambda (xi_prior - xi) joins the normal equations.
        lam = self._lam_floor if s.prior_weight == 0 else (
            np.diag([1.0, 1.0, 4.0]) * s.prior_weight * len(pts) + self._lam_floor)
        for level, n_iter in zip(self.levels, s.iterations):
            x, y, th, H, sq = self.k.gauss_newton_level(level.prob, level.ox, level.oy, level.res, pts, x, y, th, n_iter, lam,
                                                 guess[0], guess[1], guess[2], s.max_angle_step_rad)
        return np.array([x, y, th]), H, sq

    def recover(self, pts: np.ndarray, guess: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """When Gauss-Newton runs off: a correlative search around the guess, then Gauss-Newton from its best."""
        level = self.levels[1] if len(self.levels) > 1 else self.levels[0]
        x, y, th, _ = self.k.correlative_search(level.prob, level.ox, level.oy, level.res, pts, guess[0], guess[1], guess[2],
                                         0.4, level.res / 2, math.radians(4.0), math.radians(0.5))
        pose, H, _ = self.match(pts, np.array([x, y, th]))
        return pose, H

    def fit(self, pts: np.ndarray, pose: np.ndarray) -> float:
        """Mean occupancy at the points placed at `pose`, on the finest grid (a one-pose search)."""
        level = self.levels[-1]
        return float(self.k.correlative_search(level.prob, level.ox, level.oy, level.res, pts, pose[0], pose[1], pose[2],
                                               0.0, 1.0, 0.0, 1.0)[3])

    def turn_search(self, pts: np.ndarray, guess: np.ndarray, pose: np.ndarray, H: np.ndarray, turn: float
                    ) -> tuple[np.ndarray, np.ndarray]:
        """`pose`, or a second Gauss-Newton from a correlative search around `guess` (see
        MatcherSettings.turn_search) where that lands more of the scan on the map."""
        s = self.s
        half = min(s.turn_search_max_rad, s.turn_search_base_rad + s.turn_search_per_rad * abs(turn))
        level = self.levels[0]
        x, y, th, _ = self.k.correlative_search(level.prob, level.ox, level.oy, level.res, pts, guess[0], guess[1],
                                                guess[2], s.turn_search_xy_m, level.res / 2, half, math.radians(1.0))
        if abs(th - pose[2]) < math.radians(1.0) and math.hypot(x - pose[0], y - pose[1]) < level.res:
            return pose, H
        other, H2, _ = self.match(pts, np.array([x, y, th]))
        if not np.all(np.isfinite(other)) or self.fit(pts, other) <= self.fit(pts, pose):
            return pose, H
        return other, H2

    def update(self, pts: np.ndarray, pose: np.ndarray, n_rays: int | None = None) -> None:
        """Whole rays to the first `n_rays` points (all by default); to the rest, surface cells
        filled in between returns, only over their last `surface_ray_m` (see kernels.update_map)."""
        if len(pts) == 0:
            return
        n_rays = len(pts) if n_rays is None else n_rays
        w = to_world(pts, pose)
        self.updates += 1
        if self.grow:
            (x0, y0), (x1, y1) = column_min(w), column_max(w)
        sigmas = self._uncarved_m(pts)
        for level in self.levels:
            if self.grow:
                level.ensure(x0, y0, x1, y1)
            # Every level gets the surface: leaving it to the finest (the UTM-30LX's beams are 11 cm
            # apart at 25 m, within a 0.1 m cell) made the Intel log's 1-degree scans dotted on the
            # coarse levels, and its ATE went from 0.12 to 3.8 m.
            self.k.update_map(level.logodds, level.prob, level.stamp, self.updates, level.ox, level.oy, level.res, pts,
                       pose[0], pose[1], pose[2], self.sensor[0], self.sensor[1], self.l_free, self.l_occ, 50.0,
                       n_rays, int(math.ceil(self.s.surface_ray_m / level.res)),
                       _NONE if sigmas is None else np.floor(sigmas / level.res).astype(np.int64))

    def _uncarved_m(self, pts: np.ndarray) -> np.ndarray | None:
        """How far before its return each ray stops carving (see MatcherSettings.uncarved_sigmas)."""
        if self.noise is None:
            return None
        s0, per_m = self.noise
        r = np.hypot(pts[:, 0] - self.sensor[0], pts[:, 1] - self.sensor[1])
        return self.s.uncarved_sigmas * np.maximum(s0, per_m * r)


@dataclass(frozen=True)
class GroundInputs:
    """What the ground filter needs: the inclined laser and its mount."""

    scans: LaserScans
    mount: LaserMount


class _Inclined:
    """Feeds the inclined laser's sweeps into the relief map once their poses are known."""

    def __init__(self, g: GroundInputs, s: MatcherSettings) -> None:
        self.g = g
        spec = g.scans.spec
        self.beam = beam_directions(g.scans, g.mount)
        self.origin = g.mount.mount[:3, 3]
        self.offsets = spec.beam_offsets_ns
        self.lo, self.hi = max(spec.range_min_m, 0.1), spec.range_max_m
        self.ends = (g.scans.stamp_ns + self.offsets[-1]).tolist()  # ints: compared every scan
        self.next = 0
        self.relief = ReliefMap(s.ground_cell_m, s.backend)

    def feed(self, upto_ns: int, t: np.ndarray, poses: np.ndarray) -> None:
        """Insert every sweep that ended before `upto_ns`, each beam at its own time's (planar) pose.

        `t`, `poses`: the horizontal scans matched so far; only the few around the sweep are
        interpolated, so feeding stays constant-time as the survey grows."""
        while self.next < len(self.ends) and self.ends[self.next] <= upto_ns:
            self.next += 1
            self._place(self.next - 1, t, poses)

    def _place(self, k: int, t: np.ndarray, poses: np.ndarray) -> None:
        sc = self.g.scans
        r = sc.ranges_m[k].astype(np.float64)
        ok = np.isfinite(r) & (r >= self.lo) & (r <= self.hi)
        if not ok.any() or sc.stamp_ns[k] < t[0]:
            return
        a = max(int(np.searchsorted(t, sc.stamp_ns[k], side="right")) - 1, 0)
        b = min(int(np.searchsorted(t, sc.stamp_ns[k] + self.offsets[-1])) + 1, len(t))
        tk = (t[a:b] - t[a]).astype(np.float64)
        bt = (sc.stamp_ns[k] + self.offsets[ok] - t[a]).astype(np.float64)
        yaw = poses[a:b, 2]
        if len(yaw) > 1 and np.abs(np.diff(yaw)).max() >= math.pi:  # else unwrap returns it as it is, at 10x the cost
            yaw = np.unwrap(yaw)
        x, y, yaw = np.interp(bt, tk, poses[a:b, 0]), np.interp(bt, tk, poses[a:b, 1]), np.interp(bt, tk, yaw)
        rk = r[ok]
        beam = self.beam[ok]
        c, sn = np.cos(yaw), np.sin(yaw)
        lx = beam[:, 0] * rk
        lx += self.origin[0]
        ly = beam[:, 1] * rk
        ly += self.origin[1]
        xyz = np.empty((len(rk), 3))
        xyz[:, 0] = x + c * lx - sn * ly
        xyz[:, 1] = y + sn * lx + c * ly
        xyz[:, 2] = beam[:, 2] * rk + self.origin[2]
        self.relief.insert_finite(xyz)   # finite: the ranges were checked, and the poses are the matcher's


def relief_along(ground: GroundInputs, trajectory: Trajectory, settings: MatcherSettings = MatcherSettings()) -> ReliefMap:
    """The inclined laser's relief over the whole survey, placed along a trajectory."""
    feed = _Inclined(ground, settings)
    t = np.asarray(trajectory.stamp_ns)
    feed.feed(np.iinfo(np.int64).max, t, np.column_stack([trajectory.xyz_m[:, :2], trajectory.yaw_rad]))
    return feed.relief


@dataclass(frozen=True, eq=False)
class FrontEnd:
    """What the incremental matcher found: a pose per scan, and the scans it put into the map."""

    stamp_ns: np.ndarray
    poses: np.ndarray            # (n, 3) x, y, theta
    quality: np.ndarray          # (n,) in [0, 1]; 0 where the laser gave no information
    flagged: np.ndarray          # (n,) poses carried by the motion prior alone
    key_index: np.ndarray        # (m,) scans that updated the map
    key_points: list[np.ndarray]  # their points in base_link (voxel-filtered, float32)
    ground_beams: np.ndarray     # (n,) horizontal returns left out as ground
    key_joins: list[np.ndarray] = field(default_factory=list)  # key point k and k+1 from neighbouring beams
    transient_points: int = 0    # map points left out because a later scan saw through them
    prior_scale: float = 1.0     # what the odometry's length was multiplied by at the end (calibrate_prior)
    prior_turn_bias: float = 0.0  # and what was added to its turn: rad/s, or rad/m with turn_bias_per_m
    held_scans: np.ndarray | None = None   # (n,) scans whose progress was held to the odometry's (leash)
    ground_rise_m: float = 0.0   # how far the ground the inclined laser saw on the way rises (ReliefMap.rise_m)

    @property
    def held(self) -> int:
        """How many scans the leash held."""
        return 0 if self.held_scans is None else int(self.held_scans.sum())

    def joins_of(self, keys: np.ndarray) -> list[np.ndarray] | None:
        """key_joins of these keyframes, for a submap (None where the front end kept none)."""
        return [self.key_joins[k] for k in keys] if self.key_joins else None

    def trajectory(self, source: str = "scan matching") -> Trajectory:
        return Trajectory.planar(self.stamp_ns, self.poses[:, 0], self.poses[:, 1], self.poses[:, 2], self.quality, source)


def localise(scans: LaserScans | None, mount: LaserMount | None, prior: Trajectory | None = None,
             settings: MatcherSettings = MatcherSettings(), progress: Progress | None = None,
             ground: GroundInputs | None = None) -> Trajectory:
    """The front end alone, as a trajectory (see front_end)."""
    fe = front_end(scans, mount, prior, settings, progress, ground)
    return fe.trajectory("scan matching" + (" + ground" if ground is not None else ""))


def with_range_noise(settings: MatcherSettings, scans: LaserScans) -> MatcherSettings:
    """`settings` with the laser's range noise (MatcherSettings.range_noise) from its spec, if unset."""
    if settings.range_noise != (0.0, 0.0):
        return settings
    return replace(settings, range_noise=(float(scans.spec.range_sigma_m), float(scans.spec.range_sigma_per_m)))


def front_end(scans: LaserScans | None, mount: LaserMount | None, prior: Trajectory | None = None,
              settings: MatcherSettings = MatcherSettings(), progress: Progress | None = None,
              ground: GroundInputs | None = None, relief: ReliefMap | None = None,
              start: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> FrontEnd:
    """base_link pose at every scan of the horizontal laser, in the local frame of the first scan.

    `prior` (e.g. dead reckoning) supplies the motion between scans; without it the last motion
    is repeated (constant velocity). With `ground` (the inclined laser), horizontal beams that
    end on ground the inclined laser saw flat are not matched (see ground.py). `relief`: what the
    inclined laser saw over the whole survey, placed by an earlier pass, used as it is (adding the
    sweeps again at this pass's poses, centimetres from the last's, only blurred it and cost 4 %
    of the time; the ramp's ATE over four seeds was the same). `start`: the first scan's pose in
    the frame of `relief` (by default the frame is the first scan's). The poses are planar.
    """
    if scans is None or mount is None or len(scans) == 0:
        raise InputError("scan matching needs the horizontal laser, and this survey has none")
    s = with_range_noise(settings, scans)
    mapper = Mapper(s, mount.mount[:2, 3])
    n = len(scans)
    poses = np.zeros((n, 3))
    quality = np.zeros(n, dtype=np.float32)
    flagged = np.zeros(n, dtype=bool)
    ground_beams = np.zeros(n, dtype=np.int32)
    held_scans = np.zeros(n, dtype=bool)
    prior_xyz = prior_rpy = None
    if prior is not None and len(prior) >= 2:
        prior_xyz, prior_rpy = prior.interpolate(scans.stamp_ns)
    stamps = scans.stamp_ns
    if np.any(np.diff(stamps) < 0):
        k = int(np.flatnonzero(np.diff(stamps) < 0)[0]) + 1
        raise InputError(f"horizontal laser: time goes backwards at scan {k}")
    use_ground = ground is not None and ground.scans is not None and len(ground.scans) > 0
    # with a whole survey's relief given, it is used as it is; else the sweeps are fed as they come
    inclined = _Inclined(ground, s) if use_ground and relief is None else None
    key_index: list[int] = []
    key_points: list[np.ndarray] = []
    key_joins: list[np.ndarray] = []   # key point k and k+1 came from beams with none left out between
    directions = beam_directions(scans, mount)
    k = mapper.k
    reach = s.max_range_m + float(np.abs(mount.mount[:2, 3]).max()) + 1.0
    vox_half = int(np.ceil(reach / s.voxel_m)) if s.voxel_m > 0 else 0
    vox_stamp = np.full((2 * vox_half, 2 * vox_half), -1, dtype=np.int64) if s.voxel_m > 0 else None

    def voxels(pts: np.ndarray, i: int) -> np.ndarray:
        if vox_stamp is None or len(pts) == 0:
            return np.arange(len(pts))
        return k.voxel_first(pts, s.voxel_m, vox_stamp, vox_half, i)

    # The per-scan bookkeeping below is in Python floats: on 3-vectors each numpy call costs more
    # than its arithmetic, and at 40 Hz they added up to a third of the front end's time.
    offset = np.ascontiguousarray(mount.mount[:3, 3])
    ok_lo, ok_hi = float(s.min_range_m), float(s.max_range_m)
    no_relief = np.zeros((1, 1))
    ranges = scans.ranges_m
    prior_dxy = prior_th = None
    if prior_xyz is not None:
        prior_dxy, prior_th = prior_xyz[:, :2].tolist(), prior_rpy[:, 2].tolist()
    vx = vy = vth = 0.0
    last_update = None
    px = py = pth = 0.0
    dt = 0.0
    stamp_list = stamps.tolist()
    beam_dt = float(scans.spec.time_increment_s) if s.deskew else 0.0
    lookup = BeamLookup(directions, mount.mount[:2, 3])
    pending: tuple[np.ndarray, np.ndarray, tuple[float, float, float], int] | None = None  # a keyframe to confirm
    transients = 0
    with_car = WithCar(directions, mount.mount[:2, 3], ok_lo, ok_hi, backend=s.backend) \
        if s.with_car and prior_dxy is not None else None
    cal = [0.0, 0.0, 0.0, 0.0]   # matched along odometry, odometry length, turn difference, time or length
    along = _AlongTrack(s.leash_s, s.leash_m, s.leash_per_m) if s.leash and prior_dxy is not None else None
    heading = _Heading(s.leash_s, s.heading_leash_rad, s.heading_leash_per_rad) \
        if s.heading_leash and prior_dxy is not None else None
    raw = (0.0, 0.0, 0.0)
    fresh = 0   # the first scan to carry the prior's current value (see _from_anchor)
    for i in range(n):
        if i == 0:
            gx, gy, gth = (float(v) for v in start)
        else:
            dt = (stamp_list[i] - stamp_list[i - 1]) * 1e-9
            if prior_dxy is not None:
                # the prior's motion, expressed in the previous pose's frame, applied to our estimate
                (x0, y0), (x1, y1) = prior_dxy[i - 1], prior_dxy[i]
                a0 = prior_th[i - 1]
                ca, sa = math.cos(a0), math.sin(a0)
                dlx, dly = ca * (x1 - x0) + sa * (y1 - y0), -sa * (x1 - x0) + ca * (y1 - y0)
                dth = prior_th[i] - a0
                if (x1, y1, prior_th[i]) != (x0, y0, a0):   # a new value (a repeated one: the run goes on)
                    if s.stale_anchor and fresh < i - 1:
                        dlx, dly, dth = _from_anchor(poses[fresh], (*prior_dxy[fresh], prior_th[fresh]),
                                                     (x1, y1, prior_th[i]), (px, py, pth))
                    fresh = i
                raw = (dlx, dly, dth)
                if s.calibrate_prior:
                    scale, turn_bias = _calibration(cal)
                    dth = dth * scale + turn_bias * math.hypot(dlx, dly) if s.turn_bias_per_m else dth + turn_bias * dt
                    dlx, dly = dlx * scale, dly * scale
            else:
                dlx, dly, dth = vx * dt, vy * dt, vth * dt
            c, sn = math.cos(pth), math.sin(pth)
            gx, gy, gth = px + c * dlx - sn * dly, py + sn * dlx + c * dly, pth + dth
        guess = np.array([gx, gy, gth])
        if i > 0 and dt > 0 and beam_dt > 0:  # base_link's velocity during the sweep, in its own frame
            svx, svy, svth = dlx / dt, dly / dt, dth / dt
        else:
            svx = svy = svth = 0.0
        if use_ground:
            if inclined is not None and i > 0:
                inclined.feed(int(stamps[i]), stamps[:i], poses[:i])
            rm = relief if inclined is None else inclined.relief
            pts, beam, ground_beams[i] = k.matcher_points(ranges[i], directions, offset, ok_lo, ok_hi, rm.zmin, rm.zmax, rm.ox,
                                                    rm.oy, rm.res, gx, gy, gth, s.ground_relief_m, s.ground_min_seen, True,
                                                    svx, svy, svth, beam_dt)
        else:
            pts, beam, _ = k.matcher_points(ranges[i], directions, offset, ok_lo, ok_hi, no_relief, no_relief, 0.0, 0.0, 1.0,
                                      gx, gy, gth, 0.0, 9, False, svx, svy, svth, beam_dt)
        if with_car is not None:
            keep = with_car.filter(stamp_list[i] * 1e-9, (prior_dxy[i][0], prior_dxy[i][1], prior_th[i]), pts, ranges[i])
            if not keep.all():
                pts, beam = np.ascontiguousarray(pts[keep]), beam[keep]
        vox = None
        if i == 0:
            x, y, th = gx, gy, gth
        elif len(pts) < 20:  # nothing to match: keep the prior and say so
            x, y, th = gx, gy, gth
            flagged[i] = True
        else:
            vox_i = voxels(pts, i)
            vox = np.ascontiguousarray(pts[vox_i])
            pose, H, _ = mapper.match(vox, guess)
            turn = (dth + math.pi) % (2 * math.pi) - math.pi if i > 0 else 0.0
            if s.turn_search and abs(turn) > s.turn_search_min_rad and mapper.updates > 0:
                pose, H = mapper.turn_search(vox, guess, pose, H, turn)
            x, y, th = pose.tolist()
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)) \
                    or math.hypot(x - gx, y - gy) > s.max_correction_m:
                pose, H = mapper.recover(vox, guess)
                x, y, th = pose.tolist()
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)) \
                    or math.hypot(x - gx, y - gy) > s.max_correction_m:
                x, y, th = gx, gy, gth  # diverged: keep the prior, flag the pose
                flagged[i] = True
                H = np.zeros((3, 3))
            elif s.max_step_correction_m > 0:
                # A car cannot leave its predicted path by more than this in one scan period; a match
                # that says so has slid to a wrong minimum (one such step turned the ramp scene 19 degrees).
                dt_s = max(dt, 0.0)
                gate_xy = s.max_step_correction_m + s.correction_per_s_m * dt_s
                gate_th = s.max_step_correction_rad + s.correction_per_s_rad * dt_s + s.correction_per_rad * abs(dth)
                gate_xy += s.correction_per_rad_m * abs(dth)
                ddx, ddy = x - gx, y - gy
                dist = math.hypot(ddx, ddy)
                if dist > gate_xy:
                    ddx, ddy = ddx * (gate_xy / dist), ddy * (gate_xy / dist)
                x, y, th = gx + ddx, gy + ddy, gth + max(-gate_th, min(gate_th, th - gth))
            if along is not None:
                c0, s0 = math.cos(pth), math.sin(pth)
                # against the wheels' own distance, not the calibrated one: the calibration learns
                # from the matched steps, and so would follow a match held back (see _AlongTrack)
                ref_step = raw[:2]
                fix = along.hold(stamp_list[i], ref_step, (c0 * (x - px) + s0 * (y - py), -s0 * (x - px) + c0 * (y - py)))
                if fix != 0.0:
                    held_scans[i] = True
                    norm = math.hypot(ref_step[0], ref_step[1])
                    x += fix * (c0 * ref_step[0] - s0 * ref_step[1]) / norm
                    y += fix * (s0 * ref_step[0] + c0 * ref_step[1]) / norm
            if heading is not None:
                turn_fix = heading.hold(stamp_list[i], dth, th - pth)
                if turn_fix != 0.0:
                    held_scans[i] = True
                    th += turn_fix
            # the smaller eigenvalue of the position block, in closed form (eigvalsh costs 40 us a scan)
            h = H.ravel().tolist()
            a_, b_, c_ = h[0], h[1], h[4]
            ev0 = 0.5 * (a_ + c_) - math.sqrt(0.25 * (a_ - c_) ** 2 + b_ * b_) if all(map(math.isfinite, h)) else 0.0
            quality[i] = ev0 / (ev0 + 200.0) if ev0 > 0 else 0.0
        if i > 0 and not flagged[i]:
            c0, s0 = math.cos(pth), math.sin(pth)   # the matched step, in the previous pose's frame
            mdx, mdy, mdth = c0 * (x - px) + s0 * (y - py), -s0 * (x - px) + c0 * (y - py), th - pth
            if dt > 0:
                mx, my, mth = mdx / dt, mdy / dt, mdth / dt
                # A car's speed changes by at most its acceleration times dt: a bigger jump is a bad
                # match (one, in the open scene, sent the constant-velocity guess away at metres per second).
                lim, lim_th = s.max_accel_mps2 * dt, s.max_yaw_accel_rps2 * dt
                vx += max(-lim, min(lim, mx - vx))
                vy += max(-lim, min(lim, my - vy))
                vth += max(-lim_th, min(lim_th, mth - vth))
                speed = math.hypot(vx, vy)
                if speed > s.max_speed_mps:
                    vx, vy = vx * (s.max_speed_mps / speed), vy * (s.max_speed_mps / speed)
                vth = max(-s.max_yaw_rate_rps, min(s.max_yaw_rate_rps, vth))
            if s.calibrate_prior and prior_dxy is not None and quality[i] >= 0.5:
                # the odometry's scale and turn bias, from steps the laser fixed well, over the
                # last calibrate_m of travel (an exponential window)
                step_m = math.hypot(raw[0], raw[1])
                decay = math.exp(-step_m / s.calibrate_m)
                cal[0] = cal[0] * decay + (mdx * raw[0] + mdy * raw[1]) / max(step_m, 1e-9)
                cal[1] = cal[1] * decay + step_m
                if s.turn_bias_per_m:
                    cal[2] = cal[2] * decay + (mdth - raw[2] * _calibration(cal)[0])
                    cal[3] = cal[3] * decay + step_m
                else:
                    cal[2] = cal[2] * decay + (mdth - raw[2])
                    cal[3] = cal[3] * decay + dt
        poses[i] = (x, y, th)
        px, py, pth = x, y, th
        moved = last_update is None or (math.hypot(x - last_update[0], y - last_update[1]) > s.update_distance_m
                                        or abs(th - last_update[2]) > s.update_angle_rad)
        trusted = i == 0 or (not flagged[i] and quality[i] >= s.min_update_quality)
        if moved and len(pts) >= 20 and trusted:
            if vox is None:
                vox_i = voxels(pts, i)
                vox = np.ascontiguousarray(pts[vox_i])
            last_update = (x, y, th)
            # The filtered points also carve free space: near the car the full scan's rays overlap anyway.
            if s.fill_chord_m > 0 and ground_beams[i] <= s.fill_max_ground_beams:
                # The returns and the surface between them, one point per finest cell (near the car
                # the full scan puts ten returns in each).
                surface = voxel_filter(fill_surfaces(pts, s.fill_chord_m, s.fill_step_m, np.diff(beam) == 1),
                                       s.fill_step_m)
            else:
                surface = vox[:0]
            key_index.append(i)
            key_points.append(vox.astype(np.float32))
            key_joins.append(np.diff(beam[vox_i]) == np.diff(vox_i))
            if s.confirm_updates and len(key_index) > 1:
                if pending is not None:
                    transients += _confirm(pending, (x, y, th), ranges[i], lookup, mapper, key_points, key_joins, s)
                pending = (vox, surface, (x, y, th), len(key_index) - 1)
            else:  # the first scan is the map: nothing later can confirm it before it is needed
                mapper.update(np.ascontiguousarray(np.concatenate([vox, surface])), poses[i], len(vox))
        if progress is not None and i % 200 == 0:
            progress("localise", i / n)
    quality[0] = quality[1] if n > 1 else 1.0
    quality[flagged] = 0.0  # poses carried by the prior alone: no information from the laser
    rise = inclined.relief.rise_m() if inclined is not None else 0.0
    return FrontEnd(stamps, poses, quality, flagged, np.asarray(key_index, dtype=np.int64), key_points, ground_beams,
                    key_joins, transients, *_calibration(cal), held_scans, rise)
