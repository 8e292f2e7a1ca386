"""Offline localisation: the front end, then loop closures and a robust pose graph with odometry and GPS.

hector_mapping stops at the front end: each scan is matched once, in order, and what drift it
makes stays. A survey is processed after the drive, so navgis can go back: every map update is a
keyframe, consecutive keyframes are tied by what the matcher found (trusted less where its
Hessian was weak), by wheel odometry when the survey has it, by loop closures against earlier
visits and by the GPS fixes; the graph is solved once, and every scan pose moves with the
keyframes around it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from ...errors import InputError
from ...model import LaserMount, LaserScans, Trajectory
from .loop_closure import LoopSettings, find_loop_closures, loop_edges, match_in_submap, path_length
from .ground import ReliefMap
from .matcher import FrontEnd, GroundInputs, MatcherSettings, front_end, relief_along, with_range_noise
from .pose_graph import Edge, GpsPriors, antenna_track, compose, initial_frame, optimise, relative, wrap

Progress = Callable[[str, float], None]


@dataclass(frozen=True)
class GpsInput:
    """Fixes already on a tangent plane (east, north), with the receiver's time and the antenna's place."""

    stamp_ns: np.ndarray
    en_m: np.ndarray
    lever_arm_m: np.ndarray
    sigma_m: float = 2.5
    latency_s: float = 0.0


@dataclass(frozen=True)
class OfflineSettings:
    matcher: MatcherSettings = MatcherSettings()
    loops: LoopSettings = LoopSettings()
    loop_closure: bool = True
    use_gps: bool = True
    # Wheel odometry's errors are systematic (scale, steering bias), so step by step it is a weak
    # tie: it already steers the front end as its motion prior, and in the graph it mainly bridges
    # where the laser saw nothing. Tighter (0.1 m/m) made the open scene worse: 13.5 against 8.7 cm.
    odometry_sigma_per_m: float = 1.0
    odometry_sigma_rad_per_m: float = 0.5
    # A keyframe step is a gap (its edge left to the odometry) only where the laser gave nothing for
    # this long. A single failed match (a person crossing) used to make it one: the front end had
    # already found the map again, and the odometry's steering bias then turned the graph (open
    # scene: 4.6 -> 6.0 cm).
    gap_s: float = 0.5
    match_sigma_m: float = 0.005            # front end between keyframes, at full quality (measured: ~4 cm
                                            # over 100 m on the plaza, so about 3 mm per 0.2 m step)
    match_sigma_per_m: float = 0.01
    # Sloping ground: the level laser hits it beyond where the inclined laser has yet looked. Once the
    # whole survey is placed, the inclined laser's relief is known everywhere, and the survey is matched
    # again with it (ramp scene, four seeds: 30 -> 8 cm). Only where many beams ended on the ground: on level
    # ground a second pass changes nothing but which few beams are left out, which on the open scene
    # made single runs both better and worse (7 -> 18 cm once).
    ground_passes: int = 2
    ground_pass_min_beams: float = 30.0     # mean horizontal returns per scan left out as ground
    ground_pass_min_rise_m: float = 0.3     # ... or the ground rising this much: another pass
    # A pass that only places the relief for the next needs no loop closures: its trajectory is
    # drawn into 0.2 m cells. Ramp, four seeds with and without odometry: 3.85 (3.23) cm with them,
    # 3.84 (3.21) without, and 153 s of survey in 7.2 s instead of 8.0-8.8.
    closures_final_pass_only: bool = True
    # The frame is the first scan's pose, but the scans after it are matched against a map of one
    # scan, and the first map updates freeze a centimetre or two of that jitter into everything
    # after. At the end the first scan is matched again, against the keyframes around it as the
    # graph placed them, and the trajectory is shifted so that it starts where that scan lands
    # (plaza 3.5 -> 2.5 cm, ramp 7-11 -> 3-5 cm as placed). The loop-closure gates decide whether
    # the match is trusted; in the open scene they never are, and nothing moves.
    reanchor: bool = True
    reanchor_radius_m: float = 10.0
    # Good odometry is never made worse: at the end the scans are laid out by the scan matching
    # and by the odometry, and where they agree better with each other along the odometry (see
    # consistency.py) by more than this margin, the odometry is the answer. Freiburg campus (its
    # odometry already corrected): 2.4 m -> the odometry (0.819 against 0.795), the Infinite
    # Corridor 3.9 m -> the odometry (0.859 / 0.832); ACES, Intel, CSAIL and the simulated scenes
    # keep the scan matching by 0.02-0.12 (plaza 0.986 / 0.946, open 0.975 / 0.954).
    keep_better_odometry: bool = True
    odometry_margin: float = 0.01
    # Tried and taken out: the scans between keyframes that fit the final map poorly (mean
    # occupancy under their points < 0.6), searched again over +-20 degrees / 0.3 m against the map
    # drawn from the keyframes at the graph's poses. Intel: yaw RMSE 3.72 -> 2.87 degrees, ATE
    # 0.114 -> 0.107 m, but 8 s more; on the plaza it moved 5 of 4,168 scans, changed nothing and
    # cost 3.4 s of a 100 s survey. A cheaper version would pick its scans by the fit the front
    # end saw when it matched them, and search them in small submaps.


@dataclass(frozen=True, eq=False)
class OfflineResult:
    trajectory: Trajectory
    front: FrontEnd
    closures: int
    closure_candidates: int
    report: dict = field(default_factory=dict)
    start_in_map: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the first scan's pose in this pass's map


def _match_edges(fe: FrontEnd, nodes: np.ndarray, st: OfflineSettings) -> list[Edge]:
    edges = []
    p = fe.poses[nodes]
    period = float(np.median(np.diff(fe.stamp_ns))) * 1e-9 if len(fe.stamp_ns) > 1 else 0.0
    for k in range(len(nodes) - 1):
        a, b = nodes[k], nodes[k + 1]
        d = relative(p[k], p[k + 1])
        dist = float(np.hypot(d[0], d[1]))
        fl = fe.flagged[a + 1:b + 1]
        seen = fe.quality[a + 1:b + 1][~fl]   # flagged poses have quality 0 by definition
        q = float(seen.min()) if len(seen) else (1.0 if b == a else 0.0)
        gap = bool(fl.sum() * period > st.gap_s)
        scale = 1.0 / max(q, 0.05)
        sxy = (st.match_sigma_m + st.match_sigma_per_m * dist) * scale
        sth = (0.002 + 0.02 * abs(d[2])) * scale
        if gap:  # the laser saw nothing for a while: this edge is the motion prior's guess
            sxy, sth = max(sxy, 0.5 + 0.2 * dist), max(sth, 0.1)
        edges.append(Edge(k, k + 1, tuple(float(v) for v in d), (sxy, sxy, sth), "match"))
    return edges


def _odometry_edges(prior: Trajectory, stamps: np.ndarray, st: OfflineSettings) -> list[Edge]:
    xyz, rpy = prior.interpolate(stamps)
    p = np.column_stack([xyz[:, :2], rpy[:, 2]])
    inside = (stamps >= prior.stamp_ns[0]) & (stamps <= prior.stamp_ns[-1])
    edges = []
    for k in range(len(stamps) - 1):
        if not (inside[k] and inside[k + 1]):
            continue
        d = relative(p[k], p[k + 1])
        dist = float(np.hypot(d[0], d[1]))
        sxy = 0.02 + st.odometry_sigma_per_m * dist
        sth = 0.01 + st.odometry_sigma_rad_per_m * dist + 0.1 * abs(d[2])
        edges.append(Edge(k, k + 1, tuple(float(v) for v in d), (sxy, sxy, sth), "odometry"))
    return edges


def _gps_priors(gps: GpsInput, stamps: np.ndarray) -> GpsPriors | None:
    t = gps.stamp_ns - int(round(gps.latency_s * 1e9))
    ok = (t >= stamps[0]) & (t < stamps[-1]) & np.all(np.isfinite(gps.en_m), axis=1)
    if ok.sum() < 3:
        return None
    t = t[ok]
    k = np.searchsorted(stamps, t, side="right") - 1
    k = np.clip(k, 0, len(stamps) - 2)
    frac = (t - stamps[k]) / np.maximum(stamps[k + 1] - stamps[k], 1)
    return GpsPriors(k, np.clip(frac, 0.0, 1.0), gps.en_m[ok], gps.sigma_m, np.asarray(gps.lever_arm_m, float)[:2])


def _moved(before: np.ndarray, after: np.ndarray, ls: LoopSettings) -> np.ndarray:
    """Keyframes the graph moved from the front end's pose by more than half the closure search window."""
    return (np.hypot(*(after[:, :2] - before[:, :2]).T) > ls.window_m / 2) \
        | (np.abs(wrap(after[:, 2] - before[:, 2])) > math.radians(ls.window_deg) / 2)


def _wide_closures(fe: FrontEnd, mount: LaserMount, st: OfflineSettings, found: list, node_of_key: np.ndarray,
                   edges: list[Edge], priors: GpsPriors | None, fixes: GpsPriors, result):  # noqa: ANN001, ANN202
    """The closures a wide search finds between visits far apart along the path (LoopSettings.wide),
    with the graph solved with them, or None: none found, or the trajectory with them fits the GPS
    fixes worse than without (`_gps_misfit_m`, by more than LoopSettings allows). The fixes only judge the
    shape here: whether they are priors in the graph is `use_gps`'s to say."""
    # only where the first round closed nothing near: where it did, the drift there is known and small
    # (a survey of ten laps closes on its last lap everywhere, and a wide search costs tens of narrow ones)
    s_path = path_length(fe.poses[fe.key_index])   # as find_loop_closures measures it
    closed = s_path[[b for _, b, _, _ in found]]
    open_keys = np.array([not np.any(np.abs(closed - s) <= st.loops.agree_path_m) for s in s_path], dtype=bool)
    more = find_loop_closures(fe, mount.mount[:2, 3], st.matcher, st.loops, None,
                              {(a, b) for a, b, _, _ in found}, open_keys, wide=True)
    if not more:
        return None
    with_wide = optimise(result.poses, edges + loop_edges(found + more, node_of_key, st.loops), priors)
    before = _gps_misfit_m(result.poses, fixes)
    if _gps_misfit_m(with_wide.poses, fixes) > before + max(st.loops.gps_worse_m, st.loops.gps_worse_share * before):
        return None
    return found + more, with_wide


def _gps_misfit_m(poses: np.ndarray, fixes: GpsPriors) -> float:
    """How far the fixes lie from the antenna's track placed on them rigidly (RMS, each clipped at
    3 sigma, fitted again without those beyond: a receiver's outliers are tens of metres)."""
    keep = np.ones(len(fixes.k), dtype=bool)
    cap = 3.0 * fixes.sigma_m
    a = antenna_track(poses, fixes)
    for _ in range(3):
        sub = replace(fixes, k=fixes.k[keep], frac=fixes.frac[keep], en_m=fixes.en_m[keep])
        gamma, e, n = initial_frame(poses, sub)
        c, s = math.cos(gamma), math.sin(gamma)
        res = np.hypot(c * a[:, 0] - s * a[:, 1] + e - fixes.en_m[:, 0], s * a[:, 0] + c * a[:, 1] + n - fixes.en_m[:, 1])
        if (res < cap).sum() < 3:
            break
        keep = res < cap
    return float(np.sqrt(np.mean(np.minimum(res, cap) ** 2)))


def _spread(fe: FrontEnd, nodes: np.ndarray, optimised: np.ndarray) -> np.ndarray:
    """Every scan moved with the keyframes around it, blended linearly between them."""
    n = len(fe.poses)
    out = np.empty_like(fe.poses)
    idx = np.arange(n)
    k = np.clip(np.searchsorted(nodes, idx, side="right") - 1, 0, len(nodes) - 1)
    k1 = np.minimum(k + 1, len(nodes) - 1)
    from_a = compose(optimised[k], relative(fe.poses[nodes[k]], fe.poses))
    from_b = compose(optimised[k1], relative(fe.poses[nodes[k1]], fe.poses))
    span = np.maximum(nodes[k1] - nodes[k], 1)
    f = np.clip((idx - nodes[k]) / span, 0.0, 1.0)[:, None]
    out[:, :2] = from_a[:, :2] * (1 - f) + from_b[:, :2] * f
    out[:, 2] = from_a[:, 2] + wrap(from_b[:, 2] - from_a[:, 2]) * f[:, 0]
    return out


def _first_scan_in_map(fe: FrontEnd, poses: np.ndarray, sensor_xy: np.ndarray, st: OfflineSettings) -> np.ndarray | None:
    """Where the first scan lies in the final map (see reanchor), or None where the gates refuse."""
    keys = fe.key_index
    if len(keys) < 3 or keys[0] != 0:
        return None
    kp = poses[keys]
    near = np.flatnonzero(np.hypot(kp[:, 0] - poses[0, 0], kp[:, 1] - poses[0, 1]) <= st.reanchor_radius_m)
    near = near[near > 0][::st.loops.submap_stride]   # as the loop closures' submaps
    if len(near) < 3:
        return None
    found = match_in_submap([fe.key_points[k] for k in near], kp[near], fe.key_points[0], poses[0], sensor_xy,
                            st.matcher, replace(st.loops, window_m=0.2, window_deg=2.0),
                            joins=fe.joins_of(near))
    return None if found is None else found[0]


def _in_first_scan_frame(poses: np.ndarray, origin_xy: np.ndarray) -> np.ndarray:
    """The trajectory in the frame whose origin is the first scan's position `origin_xy` and whose
    x axis is its heading as this pass placed it. Only the position comes from re-matching the first
    scan: a rotation estimated from one scan would turn the far end of the survey by more than it
    corrects near the start (0.02 degrees is 2 cm at 50 m)."""
    th0 = float(poses[0, 2])
    c, s = math.cos(th0), math.sin(th0)
    d = poses[:, :2] - origin_xy
    out = np.empty_like(poses)
    out[:, 0], out[:, 1] = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
    out[:, 2] = poses[:, 2] - th0
    return out


def localise_offline(scans: LaserScans | None, mount: LaserMount | None, prior: Trajectory | None = None,
                     gps: GpsInput | None = None, settings: OfflineSettings = OfflineSettings(),
                     ground: GroundInputs | None = None, progress: Progress | None = None) -> OfflineResult:
    if scans is None or mount is None or len(scans) == 0:
        raise InputError("scan matching needs the horizontal laser, and this survey has none")
    st = replace(settings, matcher=with_range_noise(settings.matcher, scans))   # the submaps' carving too
    passes = max(st.ground_passes, 1) if ground is not None else 1
    result = _one_pass(scans, mount, prior, gps, st, ground, None, progress, 0.0, 1.0 / passes, passes == 1)
    for k in range(1, passes):
        if _level(result.front, st):
            break
        relief = relief_along(ground, result.trajectory, st.matcher)
        # The relief lies in the last pass's map frame, where the first scan was found at `start`:
        # this pass starts there, so that its map and the relief agree.
        again = _one_pass(scans, mount, prior, gps, st, ground, relief, progress, k / passes, (k + 1) / passes,
                          k == passes - 1, result.start_in_map)
        if not _no_worse(again, result):
            # The relief was placed along a trajectory wrong enough that it hid walls as ground:
            # the earlier pass is the answer, finished as the last one would have been.
            last = _one_pass(scans, mount, prior, gps, st, ground, None, progress, 1.0, 1.0, True, fe=result.front)
            last.report["passes"] = k + 1
            last.report["pass_kept"] = k
            result = last
            break
        result = again
        result.report["passes"] = k + 1
    if prior is not None and st.keep_better_odometry:
        result = _better_of(result, prior, mount, st)
    if progress is not None:
        progress("localise", 1.0)
    return result


def _better_of(result: OfflineResult, prior: Trajectory, mount: LaserMount, st: OfflineSettings) -> OfflineResult:
    """The scan matching's trajectory, or the odometry's where the scans agree better along it."""
    from .consistency import map_consistency

    fe = result.front
    if len(fe.key_index) < 10 or len(prior) < 2:
        return result
    matched, odometry = map_consistency(fe, _at_keys(fe, result.trajectory)), map_consistency(fe, _at_keys(fe, prior))
    result.report["consistency_scan_matching"] = matched
    result.report["consistency_odometry"] = odometry
    if not odometry > matched + st.odometry_margin:
        return result
    xyz, rpy = prior.interpolate(fe.stamp_ns)
    quality = np.interp(fe.stamp_ns.astype(np.float64), prior.stamp_ns.astype(np.float64), prior.quality)
    traj = Trajectory.planar(fe.stamp_ns, xyz[:, 0], xyz[:, 1], rpy[:, 2], quality,
                             f"odometry (the scans agree better along it than along scan matching: "
                             f"{odometry:.3f} against {matched:.3f})")
    result.report["kept_odometry"] = True
    return replace(result, trajectory=traj)


_PASS_LOSS = 0.02
HELD_SHARE_MAX = 0.5


def _at_keys(fe: FrontEnd, tr: Trajectory) -> np.ndarray:
    """`tr`'s planar poses at the front end's keyframes."""
    xyz, rpy = tr.interpolate(fe.stamp_ns[fe.key_index])
    return np.column_stack([xyz[:, :2], rpy[:, 2]])


def _no_worse(later: OfflineResult, earlier: OfflineResult) -> bool:
    """Whether a later pass's trajectory draws the scans no less consistently than the earlier
    one's, summed over both passes' keyframe points (each pass left out different beams as ground),
    within `_PASS_LOSS`. Random patch 6: the second pass's relief, placed along a first pass 0.8 m
    off, took 125 beams a scan as ground instead of 54 and ended 4.7 m off; both sets of points said
    so (0.922 -> 0.885, 0.903 -> 0.899: -0.041). Over 16 random patches and the named scenes every
    other second pass lost at most 0.016 (random-7, which it still took from 26 to 13 cm: the first
    pass's points include the ground hits, inconsistent along any trajectory), and on the ramp,
    where it fixes 60 cm to 4, both rose."""
    from .consistency import map_consistency

    gain = 0.0
    for fe in (earlier.front, later.front):
        if len(fe.key_index) < 10:
            return True
        gain += map_consistency(fe, _at_keys(fe, later.trajectory)) - map_consistency(fe, _at_keys(fe, earlier.trajectory))
    return bool(gain >= -_PASS_LOSS)


def _level(fe: FrontEnd, st: OfflineSettings) -> bool:
    """Too few level beams ended on the ground for another pass to change anything, and the ground
    hardly rises. A ramp the horizontal laser sees from 5-8 m, before the inclined one reaches it,
    is not flagged on the first pass: on the ramp scene's seed 3 (40 s) 14 beams a scan, under the
    30, and the truth given as odometry ended 0.44 m off; with the second pass, 0.16 m."""
    return bool(fe.ground_beams.mean() < st.ground_pass_min_beams and fe.ground_rise_m < st.ground_pass_min_rise_m)


def _one_pass(scans: LaserScans, mount: LaserMount, prior: Trajectory | None, gps: GpsInput | None,
              st: OfflineSettings, ground: GroundInputs | None, relief: ReliefMap | None,
              progress: Progress | None, f0: float, f1: float, last_pass: bool,
              start: tuple[float, float, float] = (0.0, 0.0, 0.0), fe: FrontEnd | None = None) -> OfflineResult:
    def report_progress(f: float) -> None:
        if progress is not None:
            progress("localise", f0 + (f1 - f0) * f)

    def fe_progress(stage: str, f: float) -> None:
        report_progress(0.8 * f)

    matched_here = fe is None
    if matched_here:
        fe = front_end(scans, mount, prior, st.matcher, fe_progress, ground, relief, start)
    held_share = fe.held / max(len(fe.poses), 1)
    released = matched_here and held_share > HELD_SHARE_MAX
    if released:
        # What holds a match back for a stretch (a ramp's ground line, a person ahead) is local; a
        # wrong odometry scale is everywhere, and then the match is left free. Held shares: 30
        # random patches and the named scenes at most 0.17; the plaza with wheels 3 % and 5 % long
        # 0.87 and 0.95 (held, 5 % long cost 66 cm in 60 s; free, 1 cm).
        fe = front_end(scans, mount, prior, replace(st.matcher, leash=False), None, ground, relief, start)
    nodes = fe.key_index
    if len(nodes) < 2 or nodes[0] != 0:
        nodes = np.unique(np.concatenate([[0], nodes, [len(fe.poses) - 1]]))
    stamps = fe.stamp_ns[nodes]
    edges = _match_edges(fe, nodes, st)
    if prior is not None and len(prior) >= 2:
        edges += _odometry_edges(prior, stamps, st)
    closures, candidates = [], 0
    final = last_pass or _level(fe, st)
    fixes = _gps_priors(gps, stamps) if gps is not None else None
    priors = fixes if st.use_gps else None
    closing = st.loop_closure and len(fe.key_index) >= 3 and (final or not st.closures_final_pass_only)
    if not closing:
        result = optimise(fe.poses[nodes], edges, priors)
        poses = _spread(fe, nodes, result.poses)
    else:
        node_of_key = np.searchsorted(nodes, fe.key_index)
        node_of_key[nodes[np.minimum(node_of_key, len(nodes) - 1)] != fe.key_index] = -1
        found: list = []
        rounds = max(st.loops.rounds, 1)
        for r in range(rounds):
            report_progress(0.85 + 0.07 * r / rounds)
            # the first round searches from the front end's poses, the next from the graph's,
            # where it moved a keyframe by more than half the search window
            only = None if r == 0 else _moved(fe.poses[fe.key_index], poses[fe.key_index], st.loops)
            if only is not None and not only.any():
                break
            more = find_loop_closures(fe, mount.mount[:2, 3], st.matcher, st.loops,
                                      None if r == 0 else poses[fe.key_index], {(a, b) for a, b, _, _ in found}, only)
            if not more and r > 0:
                break
            found += more
            closures = loop_edges(found, node_of_key, st.loops)
            # the closures of a later round agree with the graph's poses, not the front end's:
            # each round is solved from the last one's answer
            start_poses = fe.poses[nodes] if r == 0 else result.poses
            result = optimise(start_poses, edges + closures, priors)
            poses = _spread(fe, nodes, result.poses)
            if r == 0 and fixes is not None and st.loops.wide:
                wide = _wide_closures(fe, mount, st, found, node_of_key, edges, priors, fixes, result)
                if wide is not None:
                    found, result = wide
                    poses = _spread(fe, nodes, result.poses)
        candidates = len(found)
    report_progress(0.92)
    # The first scan's position in this pass's map: where re-matching it finds it, else where the
    # front end started. Only the pass whose trajectory is the answer moves into the first scan's
    # frame; an earlier one places the relief for the next, which starts there (see localise_offline).
    first = None
    if st.reanchor and priors is None:  # with GPS priors the graph has fixed the frame on the Earth
        first = _first_scan_in_map(fe, poses, mount.mount[:2, 3], st)
    origin = poses[0, :2].copy() if first is None else np.asarray(first[:2], dtype=np.float64)
    start_in_map = (float(origin[0]), float(origin[1]), float(poses[0, 2]))
    shifted = first is not None and final
    if final and priors is None:
        poses = _in_first_scan_frame(poses, origin)
    quality = fe.quality.copy()
    # Keyframe steps the graph pulled apart from what the matcher said: less trust in those poses.
    match_cost = result.edge_cost[:len(nodes) - 1]
    bad = np.flatnonzero(match_cost > 3.0)
    for k in bad:
        quality[nodes[k]:nodes[k + 1] + 1] *= 0.5
    if fe.held_scans is not None:   # held to the odometry's distance: the match alone would have gone elsewhere
        quality[fe.held_scans] *= 0.5
    kept_loops = [k for k, e in enumerate(result.edges) if e.kind == "loop"]
    loops_kept = int(np.sum(result.edge_cost[kept_loops] < 3.0)) if kept_loops else 0
    report = {
        "keyframes": int(len(nodes)),
        "loop_closures": len(closures),
        "loop_closures_gated_out": len(closures) - len(kept_loops),
        "loop_closures_consistent": loops_kept,
        "match_steps_disputed": int(len(bad)),
        "gps_fixes": 0 if priors is None else int(len(priors.k)),
        "gps_rms_m": float(np.sqrt(np.mean(result.gps_residual_m ** 2))) if len(result.gps_residual_m) else None,
        "ground_beams_left_out": float(fe.ground_beams.mean()),
        "passes": 1,
        "reanchored": shifted,
        "transient_points": int(fe.transient_points),
        "odometry_held_share": float(held_share),
        "odometry_released": bool(released),
    }
    parts = ["scan matching"] + (["ground"] if ground is not None else []) + (["odometry"] if prior is not None else []) \
        + ([f"{len(closures)} loop closures"] if st.loop_closure else []) + (["GPS"] if priors is not None else [])
    traj = Trajectory.planar(fe.stamp_ns, poses[:, 0], poses[:, 1], poses[:, 2], quality, " + ".join(parts))
    return OfflineResult(traj, fe, len(closures), candidates, report, start_in_map)
