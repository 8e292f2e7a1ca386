"""A campus: several surveys of one place, driven on different days, as one map (#20).

Each survey runs the ordinary pipeline (in worker processes when it can); what the campus keeps of
it is its trajectory, its layers and its own placement, not its cloud. The surveys are then put in
date order and each later one is registered onto an earlier one it overlaps (process/register.py: its
laser map found in the other's, a few centimetres where their GPS put them metres apart). Registered
surveys share one placement, so their GPS fixes together place the whole campus: each receiver's
bias is its own, and the mean of what they say cancels much of it. The layers are fused tile by
tile in the campus's UTM zone, the newest observation deciding (geometry/fuse.py), and put back
together without seams (geometry/campus_tiles.py).

With a store (the project's working folder), runs, placements and tiles are kept: adding a survey
processes that survey only, places it onto the others where they already are, and fuses again only
the tiles it touches; every other tile is left as it was, byte for byte.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import shapely

from . import __version__, pipeline
from .campus_control import campus_points, rigid_motion
from .config import ControlPointConfig, NavgisConfig
from .errors import InputError, NavgisError
from .formats.campus_store import CampusStore, StoredRun
from .geometry.campus_tiles import TileInput, assemble, campus_frame, fuse_tile, inputs_hash, survey_tiles
from .geometry.fuse import Change, Fused
from .model import Georeference, MapLayers, Obstacle, Survey, Trajectory
from .model.keyframes import KeyframeScans

Progress = Callable[[str, float], None]
# Colours of the surveys on a map (#rrggbb): distinct and readable on a basemap.
SURVEY_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf")
DEFAULT_TILE_M = NavgisConfig().export.tile_m
BEND_M = 0.05   # a survey the piecewise registration bends by more than this is mapped again along its bent path
# A group of surveys spread this far (RMS of its paths about their centre) is also turned by what all
# their GPS says: its heading came from the first survey's own fixes, and over a campus 0.3 degrees
# is 3 m at its far side. Closer together, the fixes say nothing of the heading that survey's do not.
TURN_MIN_SPREAD_M = 100.0
# What a registration found to tie a survey to the others: where its anchored keyframes landed (NaN where
# their piece did not), on which map (its CRS), drawn from which surveys (their indices)
Tied = tuple[np.ndarray, str, list[int]]


@dataclass(frozen=True)
class SurveyInput:
    """One survey of a campus: a recording (read in a worker) or a survey already in memory."""

    name: str
    config: NavgisConfig
    path: Path | None = None
    survey: Survey | None = None
    note: str = ""


@dataclass(frozen=True, eq=False)
class PlacedSurvey:
    name: str
    key: str                      # its run's identity (recording and configuration)
    run: StoredRun
    georef: Georeference          # where the campus puts it
    placed_by: str                # in words: "registered onto NAME", "its own GPS", "the reference"
    note: str = ""
    group: int = 0                # surveys registered together share a group (each own-GPS one starts one)
    bent: bool = False            # its run is its trajectory bent onto the survey it was registered on, mapped again

    @property
    def own_georef(self) -> Georeference:
        return self.run.own_georef

    @property
    def start_ns(self) -> int:
        return self.run.start_ns

    @property
    def start(self) -> str:
        """ISO 8601 UTC to the second, or the recording's own clock when it is not a calendar."""
        when = pipeline.calendar(self.start_ns)
        return when.strftime("%Y-%m-%dT%H:%M:%SZ") if when is not None else f"t={self.start_ns * 1e-9:.0f} s"

    def moved_m(self) -> float:
        """How far the campus moved this survey from where its own placement put it (its path's mean)."""
        xy = self.run.trajectory.xyz_m[:, :2]
        if not len(xy):
            return 0.0
        from .geometry.georef import local_to_projected

        return float(np.mean(np.hypot(*(local_to_projected(xy, self.georef) - local_to_projected(xy, self.own_georef)).T)))


@dataclass(frozen=True, eq=False)
class Campus:
    surveys: tuple[PlacedSurvey, ...]   # oldest first
    fused: Fused                        # in the campus frame
    georef: Georeference                # the campus frame: its UTM zone, from a kilometre corner
    tiles: tuple[dict, ...]             # the fused tiles, as stored
    gps_shift_m: tuple[float, float]    # what the GPS of the reference's group moved each survey of it (east, north)
    warnings: tuple[str, ...] = ()
    control_points: tuple[ControlPointConfig, ...] = ()    # the campus's, each on its survey
    control_residuals_m: tuple[float, ...] = ()            # how far from where it belongs the map puts each
    processed: tuple[str, ...] = ()     # surveys run through the pipeline this time (the rest came from the store)
    rebuilt: tuple[str, ...] = ()       # tiles fused this time


def run_key(item: SurveyInput) -> str:
    """A run's identity: the recording (path, size, modification time) or the survey's content, and the
    config but where its georeference places it (`placed_by_config` applies that to a stored run; the
    fixes' quality gate and latency stay in: GPS priors and calibration read them)."""
    from .config import PLACEMENT_KEYS

    h = hashlib.sha256(__version__.encode())
    cfg = item.config.model_dump(mode="json")
    cfg["georef"] = {k: v for k, v in cfg["georef"].items() if k not in (*PLACEMENT_KEYS, "control_fit")}
    h.update(json.dumps(cfg, sort_keys=True).encode())
    if item.survey is not None:
        h.update(pipeline.survey_hash(item.survey).encode())
    else:
        st = Path(item.path).stat()
        h.update(f"{Path(item.path).resolve()}|{st.st_size}|{st.st_mtime_ns}".encode())
    return h.hexdigest()[:20]


def stored_run(survey: Survey, config: NavgisConfig) -> StoredRun:
    """One survey through the pipeline, kept as the campus needs it (with the keyframes to register it by)."""
    from .process.register import keyframe_scans

    r = pipeline.run(survey, config)
    t0, t1 = survey.time_span_ns()
    fixes = int(np.count_nonzero(survey.gps.quality >= config.georef.min_fix_quality)) if len(survey.gps) else 0
    try:
        keys = keyframe_scans(survey, r.trajectory)
    except InputError:
        keys = None     # nothing to register by: it is placed by its own GPS (_register says so)
    return StoredRun(r.survey_hash, r.trajectory, r.layers, r.georef, config.model_dump(mode="json"),
                     t0, t1, fixes, r.warnings, keys, survey.gps, tuple(float(v) for v in survey.rig.gps_antenna_m))


def placed_by_config(run: StoredRun, config: NavgisConfig) -> StoredRun:
    """A stored run under `config`'s georeference settings: its own placement fitted again to its stored
    fixes (or set by hand) when they differ from those it ran with; nothing else of it depends on them."""
    want = config.model_dump(mode="json")
    if run.config.get("georef") == want["georef"]:
        return run
    g = pipeline.georeference_from(run.trajectory, run.gps, np.asarray(run.antenna_m), config)
    fixes = int(np.count_nonzero(run.gps.quality >= config.georef.min_fix_quality))
    return replace(run, own_georef=g, config=want, usable_fixes=fixes)


def _process(path: Path, config: NavgisConfig) -> StoredRun:
    """A worker process's job (top level, so it pickles): only the small result comes back."""
    from .formats.detect import open_survey

    return stored_run(open_survey(path, config), config)


def process_all(items: Sequence[SurveyInput], keys: Sequence[str], store: CampusStore | None, jobs: int = 1,
                progress: Progress | None = None) -> tuple[list[StoredRun], list[str]]:
    """Every survey's run: from the store when it has it, else through the pipeline (recordings on disk
    in `jobs` spawned workers: the parent's numba and thread pools do not survive a fork)."""
    out: list[StoredRun | None] = [store.load_run(k) if store is not None else None for k in keys]
    todo = [k for k, r in enumerate(out) if r is None]
    on_disk = [k for k in todo if items[k].survey is None]
    done = len(items) - len(todo)

    def finish(k: int, run: StoredRun) -> None:
        nonlocal done
        out[k] = run
        if store is not None:
            store.save_run(keys[k], run)
        done += 1
        if progress is not None:
            progress("surveys", done / len(items))

    def named(k: int, job: Callable[[], StoredRun]) -> StoredRun:   # a survey's error names its recording
        try:
            return job()
        except NavgisError as err:
            raise type(err)(f"{items[k].path or items[k].name}: {err}") from None

    for k, run in enumerate(out):
        if run is not None:
            out[k] = named(k, lambda k=k, run=run: placed_by_config(run, items[k].config))

    if jobs > 1 and len(on_disk) > 1:
        import multiprocessing as mp

        with ProcessPoolExecutor(min(jobs, len(on_disk)), mp_context=mp.get_context("spawn")) as pool:
            futures = {k: pool.submit(_process, items[k].path, items[k].config) for k in on_disk}
            for k, fut in futures.items():
                finish(k, named(k, fut.result))
    else:
        for k in on_disk:
            finish(k, named(k, lambda k=k: _process(items[k].path, items[k].config)))
    for k in todo:
        if items[k].survey is not None:
            finish(k, named(k, lambda k=k: stored_run(items[k].survey, items[k].config)))
    return out, [items[k].name for k in todo]  # type: ignore[return-value]


def build_campus(items: Sequence[SurveyInput], jobs: int = 1, progress: Progress | None = None, window_m: float = 8.0,
                 store: CampusStore | None = None, rebuild: bool = False, tile_m: float = DEFAULT_TILE_M) -> Campus:
    if not items:
        raise InputError("a campus needs at least one survey")
    names = [it.name for it in items]
    if len(set(names)) != len(names):
        raise InputError(f"two surveys are both named {next(n for n in names if names.count(n) > 1)!r}: give each its own name")
    configs, points = campus_points([it.config for it in items], names)
    items = [replace(it, config=c) for it, c in zip(items, configs)]
    keys = [run_key(it) for it in items]
    runs, processed = process_all(items, keys, store, jobs, progress)
    state = None if (rebuild or store is None) else store.load_state()
    aligned = {keys[k]: runs[k].config["georef"] for k in range(len(items))}
    if state is not None and any(state.get("georef", {}).get(key, g) != g for key, g in aligned.items()):
        state = None    # a survey placed by hand anew, or its GPS settings changed: the campus is placed again
    pinned = [p.model_dump(mode="json") for p in points]
    if state is not None and state.get("control_points", []) != pinned:
        state = None    # the campus's control points changed
    placed, shift, warnings = _place(items, keys, runs, state, window_m, progress, store, jobs, points)
    kept_frame = state is not None and state.get("tile_m") == tile_m
    frame = Georeference(**state["frame"]) if kept_frame else campus_frame(placed[0].georef)
    docs, rebuilt = _fused_tiles(placed, frame, tile_m, store, progress)
    fused = assemble(docs, [p.name for p in placed])
    residuals = _residuals(placed, points)
    if store is not None:
        store.save_state({"frame": asdict(frame), "tile_m": tile_m, "gps_shift_m": list(shift), "georef": aligned,
                          "control_points": pinned, "control_residuals_m": list(residuals),
                          "surveys": {p.key: {"name": p.name, "georef": asdict(p.georef), "placed_by": p.placed_by,
                                              "group": p.group, "bent": p.bent} for p in placed}})
    return Campus(tuple(placed), fused, frame, tuple(docs), shift, tuple(warnings), points, residuals,
                  tuple(processed), tuple(rebuilt))


def _place(items: Sequence[SurveyInput], keys: Sequence[str], runs: Sequence[StoredRun], state: dict | None,
           window_m: float, progress: Progress | None, store: CampusStore | None, jobs: int = 1,
           points: Sequence[ControlPointConfig] = ()) -> tuple[list[PlacedSurvey], tuple[float, float], list[str]]:
    """Oldest first. Surveys the store has placed stay where they are (so the tiles they alone touch stay
    as they were); the others are registered onto the placed surveys they overlap."""
    order = sorted(range(len(items)), key=lambda k: (runs[k].start_ns, k))
    kept = (state or {}).get("surveys", {})
    warnings: list[str] = []
    placed: dict[int, PlacedSurvey] = {}
    for k in order:
        if keys[k] in kept:
            s = kept[keys[k]]
            run = (store.load_run(bent_key(keys[k])) if s.get("bent") and store is not None else None) or runs[k]
            placed[k] = PlacedSurvey(items[k].name, keys[k], run, Georeference(**s["georef"]), s["placed_by"],
                                     items[k].note, int(s["group"]), bool(s.get("bent")) and run is not runs[k])
    fresh = not placed
    tied: dict[int, Tied] = {}
    with _BentMaps(jobs) as remap:
        for n, k in enumerate(order):
            if k in placed:
                continue
            if progress is not None:
                progress("register", n / len(order))
            it, run = items[k], runs[k]
            if not placed:
                by = "by hand (the reference)" if _by_hand(run) else "the reference"
                placed[k] = PlacedSurvey(it.name, keys[k], run, run.own_georef, by, it.note)
                continue
            georef, onto, bent, tie = _register(k, items, runs, placed, window_m, warnings)
            group = onto.group if onto is not None else max(p.group for p in placed.values()) + 1
            by = f"registered onto {onto.name}" if onto is not None else "by hand" if _by_hand(run) else "its own GPS"
            if bent is not None:   # its layers follow (registration reads only its trajectory)
                remap.submit(k, it, bent)
                run = replace(run, trajectory=bent)
            if tie is not None:
                tied[k] = tie
            placed[k] = PlacedSurvey(it.name, keys[k], run, georef, by + (", bent onto it" if bent else ""),
                                     it.note, group, bent is not None)
        for k, layers in remap.results(progress):
            placed[k] = replace(placed[k], run=replace(placed[k].run, layers=layers))
    if fresh:   # all of them together
        placed = _together(placed, runs, tied, order, progress)
    if store is not None:
        for k in order:
            if placed[k].bent and keys[k] not in kept:
                store.save_run(bent_key(keys[k]), placed[k].run)
    out = [placed[k] for k in order]
    if fresh:
        out, shift = _campus_gps(out)
        out = _pinned(out, points)
    else:
        shift = tuple((state or {}).get("gps_shift_m", (0.0, 0.0)))
    return out, (float(shift[0]), float(shift[1])), warnings


def _keyframes_of(name: str, run: StoredRun) -> KeyframeScans:
    """What registration reads of a survey: the keyframes its worker kept with its run. Every run is
    made by stored_run (older stores are processed again), so a run without them had nothing to
    register by, and reading its recording would only find that again."""
    if run.keyframes is None:
        raise InputError(f"{name}: no horizontal-laser keyframes to register by (no horizontal laser, or no returns "
                         "along its trajectory)")
    return run.keyframes


def _bent_layers(item: SurveyInput, trajectory: Trajectory) -> MapLayers:
    """A bent survey's layers, mapped again along its bent path (the only reading of a recording after
    the workers; top level, so it pickles)."""
    from .formats.detect import open_survey

    survey = item.survey if item.survey is not None else open_survey(item.path, item.config)
    return pipeline.map_terrain(survey, trajectory, item.config)[2]


class _BentMaps:
    """Bent surveys mapped again while registration goes on: in one spawned worker when there is a
    core to spare and the survey is a recording (registration runs in this process), else here.
    Which it is changes nothing but the time: registration never reads a placed survey's layers
    but its own run's (see _overlap)."""

    def __init__(self, jobs: int) -> None:
        self.jobs, self.pool, self.pending = jobs, None, []

    def __enter__(self) -> "_BentMaps":
        return self

    def submit(self, k: int, item: SurveyInput, trajectory: Trajectory) -> None:
        if self.jobs > 1 and item.survey is None:
            if self.pool is None:
                import multiprocessing as mp

                self.pool = ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"))
            self.pending.append((k, item, self.pool.submit(_bent_layers, item, trajectory)))
        else:
            self.pending.append((k, item, _bent_layers(item, trajectory)))

    def results(self, progress: Progress | None = None) -> list[tuple[int, MapLayers]]:
        out = []
        for n, (k, item, job) in enumerate(self.pending):
            if progress is not None:
                progress("map the bent surveys", n / len(self.pending))
            try:
                out.append((k, job if isinstance(job, MapLayers) else job.result()))
            except NavgisError as err:
                raise type(err)(f"{item.path}: {err}") from None
        return out

    def __exit__(self, *exc: object) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)


def bent_key(key: str) -> str:
    return f"{key}-bent"


def _register(k: int, items: Sequence[SurveyInput], runs: Sequence[StoredRun], placed: dict[int, PlacedSurvey],
              window_m: float, warnings: list[str]
              ) -> tuple[Georeference, PlacedSurvey | None, Trajectory | None, Tied | None]:
    """Onto the placed survey it overlaps most by GPS; if none takes it, where its own GPS puts it. A
    survey whose own trajectory drifted is bent onto the other's map piece by piece, to be mapped
    again along its bent path (the third value; None when it did not need it). The fourth: where its
    anchored keyframes landed, on which map, drawn from which surveys (None: not registered)."""
    from .geometry.control_points import fit_control_points
    from .process.register import bent_trajectory, register

    run, tried = runs[k], []
    overlaps = {j: _overlap(runs[j], other.georef, run) for j, other in placed.items()}
    ordered = [(j, other) for j, other in sorted(placed.items(), key=lambda kv: -overlaps[kv[0]]) if overlaps[j] > 0]
    keyed = {j: (_keyframes_of(o.name, o.run), o.run.trajectory, o.georef) for j, o in ordered}
    for j, other in ordered:
        # onto the one it overlaps most, with every other it overlaps in the same map: a campus block
        # shares a walkway with each of its neighbours, and bent onto one alone it parts from the rest
        also = tuple(keyed[i] for i, _ in ordered if i != j)
        try:
            reg = register(keyed[j],
                           (_keyframes_of(items[k].name, run), run.trajectory, run.own_georef), window_m=window_m,
                           also=also)
        except InputError as err:
            tried.append(f"{other.name}: {str(err).split(': ', 1)[-1][:120]}")
            continue
        g = fit_control_points(list(reg.control_points), run.own_georef)
        tie = None if reg.keyframes_target is None else (reg.keyframes_target, reg.map_crs,
                                                         [j] + [i for i, _ in ordered if i != j])
        if reg.bent_m <= BEND_M:
            return g, other, None, tie
        return g, other, bent_trajectory(reg, run.trajectory, g), tie
    why = "; ".join(tried) if tried else "it overlaps no other survey where it is placed"
    how = "where it was placed by hand" if _by_hand(run) else "by its own GPS only"
    warnings.append(f"{items[k].name}: placed {how}, so where it overlaps others their obstacles may be "
                    f"drawn twice and no changes are looked for ({why})")
    return run.own_georef, None, None, None


def _together(placed: dict[int, PlacedSurvey], runs: Sequence[StoredRun], tied: dict[int, Tied], order: Sequence[int],
              progress: Progress | None) -> dict[int, PlacedSurvey]:
    """Each group of registered surveys solved as one pose graph (process/campus_graph.py): every survey
    keeps its own shape as well as it can while its ties to the others hold, none is the fixed reference.
    Solved on the first survey's plane (each survey has its own: a tangent plane at its origin). A group
    with a survey placed by hand keeps where they were registered.

    A survey the graph bends has its layers, mapped along its registration's bent path (or its own),
    carried the rest of the way (geometry/bend_layers.py) rather than mapped a second time: what is
    left of the bend is the graph's share-out between neighbours, smooth along the path."""
    from .geometry.bend_layers import bend_layers
    from .geometry.control_points import fit_control_points
    from .process.campus_graph import solve, ties
    from .process.register import control_points_of, keyframes_on_map, trajectory_through

    out = dict(placed)
    for group in sorted({p.group for p in placed.values()}):
        members = [k for k in order if placed[k].group == group]
        crs = placed[members[0]].georef.projected_crs
        if len(members) < 2 or any(_hand_placed(placed[k]) for k in members):
            continue
        if progress is not None:
            progress("campus graph", 0.0)
        at = {k: n for n, k in enumerate(members)}
        keys = {k: _keyframes_of(placed[k].name, runs[k]) for k in members}
        start = [keyframes_on_map(keys[k], placed[k].run.trajectory, placed[k].georef, crs) for k in members]
        # each tie as its registration's map drew it (a relative pose: the same on every survey's plane)
        links = [t for k in members if k in tied
                 for t in ties(at[k], tied[k][0], [(at[m], keyframes_on_map(keys[m], placed[m].run.trajectory,
                                                                            placed[m].georef, tied[k][1]))
                                                   for m in tied[k][2] if m in at])]
        if not links:
            continue
        solved = solve([keys[k].poses for k in members], start, links)
        for k, poses in zip(members, solved):
            own = keys[k].poses
            g = fit_control_points(list(control_points_of(own, poses, crs)), runs[k].own_georef)
            rigid = keyframes_on_map(keys[k], runs[k].trajectory, g, crs)
            bent = float(np.max(np.hypot(*(rigid[:, :2] - poses[:, :2]).T))) > BEND_M
            run = runs[k]
            if bent:   # its layers, mapped along its own or its registration's bent path, carried the rest of the way
                trajectory = trajectory_through(keys[k].stamp_ns, own, poses, crs, run.trajectory, g,
                                                "bent with the campus's other surveys")
                was = placed[k].run
                run = replace(run, trajectory=trajectory, layers=bend_layers(was.layers, was.trajectory, trajectory))
            by = placed[k].placed_by.replace(", bent onto it", "") + (", bent with the others" if bent else "")
            out[k] = replace(placed[k], run=run, georef=g, placed_by=by, bent=bent)
    return out


def _overlap(placed: StoredRun, g: Georeference, run: StoredRun) -> float:
    """Area (m²) shared by the two surveys' coverage where their placements put them (convex hulls;
    `placed` as processed, not as bent, whose layers may still be being mapped: the hull barely moves)."""
    b = carried(run.layers.coverage.convex_hull, run.own_georef, g)
    return float(shapely.intersection(placed.layers.coverage.convex_hull, b).area)


def _campus_gps(placed: list[PlacedSurvey]) -> tuple[list[PlacedSurvey], tuple[float, float]]:
    """Each group of surveys registered together moved as one by the mean of what each one's GPS says of
    where it is: independent receiver biases average out over many drives. A group with a survey the
    user placed (and registration left there) stays where it is; one placed by hand and registered
    onto the others is moved with them, its GPS heard as theirs. Returns the first group's shift."""
    out, first = list(placed), (0.0, 0.0)
    for group in sorted({p.group for p in placed}):
        joined = [k for k, p in enumerate(placed) if p.group == group]
        if len(joined) < 2 or any(_hand_placed(placed[k]) for k in joined):
            continue
        gps = {k: g for k in joined if (g := _gps_placement(placed[k].run)) is not None}
        if not gps:
            continue
        turned = _gps_rigid(placed, joined, gps)
        if turned is not None:
            for k in joined:
                out[k] = turned[k]
            shift = (0.0, 0.0)
        else:
            shift = _gps_mean(placed, gps)
            for k in joined:
                g = placed[k].georef
                out[k] = replace(placed[k], georef=replace(g, offset_e_m=g.offset_e_m + shift[0],
                                                              offset_n_m=g.offset_n_m + shift[1],
                                                              method=f"{g.method}; GPS of {len(joined)} surveys"))
        if group == placed[0].group:
            first = shift if turned is None else _moved_mean(placed, out, joined)
    return out, first


def _gps_mean(placed: list[PlacedSurvey], gps: dict[int, Georeference]) -> tuple[float, float]:
    """The mean, weighted by usable fixes, of how far each survey's own GPS (`gps`) puts it from where it is placed."""
    from .geometry.georef import local_to_projected

    d, w = [], []
    for k in gps:
        p = placed[k]
        xy = p.run.trajectory.xyz_m[:, :2]
        d.append(np.mean(local_to_projected(xy, gps[k]) - local_to_projected(xy, p.georef), axis=0))
        w.append(max(1, p.run.usable_fixes))
    shift = np.average(np.asarray(d), axis=0, weights=np.asarray(w, float))
    return float(shift[0]), float(shift[1])


def _gps_rigid(placed: list[PlacedSurvey], joined: list[int], gps: dict[int, Georeference]
               ) -> dict[int, PlacedSurvey] | None:
    """The group turned and moved as one by the rigid motion that best puts each path where its own
    GPS puts it (`gps`, weighted by usable fixes), or None when the group is too small to turn."""
    from .geometry.align import weighted_similarity
    from .geometry.georef import local_to_lonlat, lonlat_to_local

    plane = Georeference(placed[joined[0]].georef.origin_lat_deg, placed[joined[0]].georef.origin_lon_deg)
    at, to, w = [], [], []
    for k in gps:
        p = placed[k]
        xy = p.run.trajectory.xyz_m[::10, :2]
        if not len(xy):
            continue
        at.append(lonlat_to_local(local_to_lonlat(xy, p.georef), plane))
        to.append(lonlat_to_local(local_to_lonlat(xy, gps[k]), plane))
        w.append(np.full(len(xy), max(1, p.run.usable_fixes) / len(xy)))
    if not at:
        return None
    a, b, weights = np.concatenate(at), np.concatenate(to), np.concatenate(w)
    if np.sqrt(np.average(np.sum((a - np.average(a, axis=0, weights=weights)) ** 2, axis=1), weights=weights)) \
            < TURN_MIN_SPREAD_M:
        return None
    r, t, _ = weighted_similarity(a, b, weights)
    return {k: _moved(placed[k], r, t, plane, f"GPS of {len(joined)} surveys") for k in joined}


def _moved(p: PlacedSurvey, r: np.ndarray, t: np.ndarray, plane: Georeference, why: str) -> PlacedSurvey:
    """A survey moved by the rigid motion (R, t) of `plane`'s local frame: turned by R's angle, and
    shifted so that its path's centre goes where the motion takes it."""
    from .geometry.georef import local_to_lonlat, lonlat_to_local

    g = p.georef
    centre = p.run.trajectory.xyz_m[:, :2].mean(axis=0, keepdims=True)
    now = lonlat_to_local(local_to_lonlat(centre, g), plane)[0]
    want = r @ now + t
    g1 = replace(g, gamma_deg=g.gamma_deg + float(np.degrees(np.arctan2(r[1, 0], r[0, 0]))), method=f"{g.method}; {why}")
    got = lonlat_to_local(local_to_lonlat(centre, g1), plane)[0]
    return replace(p, georef=replace(g1, offset_e_m=g1.offset_e_m + float(want[0] - got[0]),
                                     offset_n_m=g1.offset_n_m + float(want[1] - got[1])))


def _on_map(placed: list[PlacedSurvey], points: Sequence[ControlPointConfig], plane: Georeference
            ) -> tuple[np.ndarray, np.ndarray]:
    """Where the campus draws each control point, and where it belongs, on `plane`'s local frame."""
    from .geometry.georef import local_to_lonlat, lonlat_to_local

    by_name = {p.name: p for p in placed}
    at = [lonlat_to_local(local_to_lonlat(np.array([[c.x_m, c.y_m]]), by_name[c.survey].georef), plane)[0]
          for c in points]
    to = lonlat_to_local(np.array([[c.lon_deg, c.lat_deg] for c in points]), plane)
    return np.asarray(at).reshape(-1, 2), to


def _pinned(placed: list[PlacedSurvey], points: Sequence[ControlPointConfig]) -> list[PlacedSurvey]:
    """Each group with control points moved as one to put them where they belong (campus_control.py)."""
    out = list(placed)
    for group in sorted({p.group for p in placed}):
        joined = [k for k, p in enumerate(placed) if p.group == group]
        mine = [c for c in points if any(placed[k].name == c.survey for k in joined)]
        if not mine:
            continue
        plane = Georeference(placed[joined[0]].georef.origin_lat_deg, placed[joined[0]].georef.origin_lon_deg)
        r, t = rigid_motion(*_on_map(placed, mine, plane))
        for k in joined:
            out[k] = _moved(placed[k], r, t, plane, f"{len(mine)} control point{'s' if len(mine) > 1 else ''}")
    return out


def _residuals(placed: list[PlacedSurvey], points: Sequence[ControlPointConfig]) -> tuple[float, ...]:
    if not points:
        return ()
    at, to = _on_map(placed, points, Georeference(placed[0].georef.origin_lat_deg, placed[0].georef.origin_lon_deg))
    return tuple(float(d) for d in np.hypot(*(at - to).T))


def _moved_mean(before: list[PlacedSurvey], after: list[PlacedSurvey], joined: list[int]) -> tuple[float, float]:
    """How far the group's paths moved on average (east, north), as the campus reports its GPS shift."""
    from .geometry.georef import local_to_projected

    d = [np.mean(local_to_projected(before[k].run.trajectory.xyz_m[:, :2], after[k].georef)
                 - local_to_projected(before[k].run.trajectory.xyz_m[:, :2], before[k].georef), axis=0) for k in joined]
    m = np.mean(np.asarray(d), axis=0)
    return float(m[0]), float(m[1])


def _hand_placed(p: PlacedSurvey) -> bool:
    """A survey the campus left where the user placed it (by hand or by control points): the reference,
    or one registration did not take. Its placement is the user's, not GPS's to average."""
    return p.placed_by.startswith("by hand")


def _gps_placement(run: StoredRun) -> Georeference | None:
    """Where a run's own GPS alone puts it: its own placement, unless that is the user's (then fitted to
    its stored fixes with the hand's keys taken out; None when its fixes cannot place it)."""
    if not _by_hand(run):
        return run.own_georef
    from .config import PLACEMENT_KEYS, GeorefConfig

    config = NavgisConfig.model_validate(run.config)
    plain = {k: getattr(GeorefConfig(), k) for k in PLACEMENT_KEYS}
    config = config.model_copy(update={"georef": config.georef.model_copy(update=plain)})
    try:
        return pipeline.georeference_from(run.trajectory, run.gps, np.asarray(run.antenna_m), config)
    except NavgisError:
        return None


def _by_hand(run: StoredRun) -> bool:
    """A run whose own placement is the user's (by hand or by control points), not its GPS's."""
    from .config import GeorefConfig

    return GeorefConfig.model_validate(run.config.get("georef", {})).by_hand()


def carried(geom: shapely.Geometry, g: Georeference, frame: Georeference) -> shapely.Geometry:
    """A geometry in the local frame of placement `g`, carried into `frame`'s through the Earth."""
    from .geometry.georef import geometry_to_lonlat, geometry_to_local

    return geom if g == frame else geometry_to_local(geometry_to_lonlat(geom, g), frame)


def in_frame(layers: MapLayers, g: Georeference, frame: Georeference) -> MapLayers:
    """A survey's layers carried into another frame through the Earth (its local -> lon/lat -> `frame`)."""
    if g == frame:
        return layers
    obstacles = tuple(Obstacle(carried(o.polygon, g, frame), o.kind, o.height_m, o.point_count) for o in layers.obstacles)
    return MapLayers(obstacles, *(carried(a, g, frame) for a in (layers.navigable, layers.coverage, layers.unknown)),
                     layers.method)


def _edited(p: PlacedSurvey) -> MapLayers:
    """A survey's layers with its own hand edits (lon/lat), placed where the campus puts it."""
    edits = p.run.config.get("edits", {}).get("polygons", [])
    if not edits:
        return p.run.layers
    from .config import HandEditConfig
    from .geometry.edits import apply_edits

    return apply_edits(p.run.layers, [HandEditConfig.model_validate(e) for e in edits], p.georef)


def _fused_tiles(placed: list[PlacedSurvey], frame: Georeference, tile_m: float, store: CampusStore | None,
                 progress: Progress | None) -> tuple[list[dict], list[str]]:
    """Every tile a survey touches: from the store when its inputs are unchanged, else fused again."""
    moved = [in_frame(_edited(p), p.georef, frame) for p in placed]
    touching: dict[str, list[int]] = {}
    for k, layers in enumerate(moved):
        for name in survey_tiles(layers, frame, tile_m):
            touching.setdefault(name, []).append(k)
    docs, rebuilt = [], []
    names = sorted(touching)
    for n, name in enumerate(names):
        inputs = [TileInput(k, placed[k].name, placed[k].start, placed[k].group,
                            f"{placed[k].key}|{placed[k].bent}|{json.dumps(asdict(placed[k].georef), sort_keys=True)}",
                            moved[k])
                  for k in touching[name]]
        doc = store.load_tile(name) if store is not None else None
        if doc is None or doc.get("inputs") != inputs_hash(name, inputs, tile_m):
            doc = fuse_tile(name, inputs, frame, tile_m)
            rebuilt.append(name)
            if store is not None:
                store.save_tile(name, doc)
        docs.append(doc)
        if progress is not None:
            progress("fuse", (n + 1) / len(names))
    if store is not None:
        store.drop_tiles_except(set(names))
    return docs, rebuilt


def colour(k: int) -> str:
    return SURVEY_COLOURS[k % len(SURVEY_COLOURS)]


def change_dates(campus: Campus, change: Change) -> tuple[str, str]:
    return campus.surveys[change.before].start, campus.surveys[change.after].start


def path_length_m(p: PlacedSurvey) -> float:
    return p.run.trajectory.length_m() if len(p.run.trajectory) >= 2 else 0.0


def duration_s(p: PlacedSurvey) -> float:
    return max(0.0, (p.run.end_ns - p.run.start_ns) * 1e-9)
