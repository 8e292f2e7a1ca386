"""A campus: several surveys of one place, driven on different days, as one map (#20).

Each survey runs the ordinary pipeline (in worker processes when it can). They are then put in date
order and each later one is registered onto an earlier one it overlaps (process/register.py: its
laser map found in the other's, a few centimetres where their GPS put them metres apart). Registered
surveys share one placement, so their GPS fixes together place the whole campus: each receiver's
bias is its own, and the mean of what they say cancels much of it. Then the layers are fused, the
newest observation deciding (geometry/fuse.py), and what changed between surveys is listed.

The layers are fused in the frame of the oldest survey (the reference): every other survey's
polygons are carried there through the Earth (its local frame -> lon/lat -> the reference's).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import shapely

from . import pipeline
from .config import NavgisConfig
from .errors import InputError, NavgisError
from .geometry.fuse import Change, Fused, fuse
from .model import Georeference, MapLayers, Obstacle, Survey

Progress = Callable[[str, float], None]
# Colours of the surveys on a map (#rrggbb): distinct and readable on a basemap.
SURVEY_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf")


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
    survey: Survey
    result: pipeline.Result
    own_georef: Georeference      # where its own GPS (or its own control points) put it
    georef: Georeference          # where the campus puts it
    placed_by: str                # in words: "registered onto NAME", "its own GPS", "the reference"
    note: str = ""

    @property
    def start_ns(self) -> int:
        return self.survey.time_span_ns()[0]

    @property
    def start(self) -> str:
        """ISO 8601 UTC to the second, or the recording's own clock when it is not a calendar."""
        when = pipeline._calendar(self.start_ns)
        return when.strftime("%Y-%m-%dT%H:%M:%SZ") if when is not None else f"t={self.start_ns * 1e-9:.0f} s"

    def moved_m(self) -> float:
        """How far the campus moved this survey from where its own placement put it (its path's mean)."""
        xy = self.result.trajectory.xyz_m[:, :2]
        if not len(xy):
            return 0.0
        from .geometry.georef import local_to_projected

        return float(np.mean(np.hypot(*(local_to_projected(xy, self.georef) - local_to_projected(xy, self.own_georef)).T)))


@dataclass(frozen=True, eq=False)
class Campus:
    surveys: tuple[PlacedSurvey, ...]   # oldest first; surveys[0] is the reference
    fused: Fused                        # in the reference's local frame
    gps_shift_m: tuple[float, float]    # what the campus's GPS together moved every registered survey (east, north)
    warnings: tuple[str, ...] = ()

    @property
    def georef(self) -> Georeference:
        return self.surveys[0].georef


def _process(path: Path, config: NavgisConfig) -> tuple[Survey, pipeline.Result]:
    """One survey through the pipeline (a worker process's job: top level, so it pickles)."""
    from .formats.detect import open_survey

    survey = open_survey(path, config)
    return survey, pipeline.run(survey, config)


def process_all(items: Sequence[SurveyInput], jobs: int = 1, progress: Progress | None = None
                ) -> list[tuple[Survey, pipeline.Result]]:
    """Every survey through the pipeline; recordings on disk in `jobs` worker processes (spawned:
    the parent's numba and thread pools do not survive a fork)."""
    out: list[tuple[Survey, pipeline.Result] | None] = [None] * len(items)
    on_disk = [k for k, it in enumerate(items) if it.survey is None]
    done = 0

    def tick() -> None:
        if progress is not None:
            progress("surveys", done / len(items))

    tick()
    if jobs > 1 and len(on_disk) > 1:
        import multiprocessing as mp

        with ProcessPoolExecutor(min(jobs, len(on_disk)), mp_context=mp.get_context("spawn")) as pool:
            futures = {k: pool.submit(_process, items[k].path, items[k].config) for k in on_disk}
            for k, fut in futures.items():
                try:
                    out[k] = fut.result()
                except NavgisError as err:
                    raise type(err)(f"{items[k].path}: {err}") from None
                done += 1
                tick()
    else:
        for k in on_disk:
            try:
                out[k] = _process(items[k].path, items[k].config)
            except NavgisError as err:
                raise type(err)(f"{items[k].path}: {err}") from None
            done += 1
            tick()
    for k, it in enumerate(items):
        if it.survey is not None:
            out[k] = (it.survey, pipeline.run(it.survey, it.config))
            done += 1
            tick()
    return out  # type: ignore[return-value]


def build_campus(items: Sequence[SurveyInput], jobs: int = 1, progress: Progress | None = None,
                 window_m: float = 8.0) -> Campus:
    if not items:
        raise InputError("a campus needs at least one survey")
    runs = process_all(items, jobs, progress)
    order = sorted(range(len(items)), key=lambda k: (runs[k][0].time_span_ns()[0], k))
    warnings: list[str] = []
    placed: list[PlacedSurvey] = []
    for n, k in enumerate(order):
        survey, result = runs[k]
        it = items[k]
        if progress is not None:
            progress("register", n / len(order))
        if not placed:
            placed.append(PlacedSurvey(it.name, survey, result, result.georef, result.georef, "the reference", it.note))
            continue
        georef, by = _register(survey, result, placed, window_m, warnings, it.name)
        placed.append(PlacedSurvey(it.name, survey, result, result.georef, georef, by, it.note))
    placed, shift = _campus_gps(placed)
    if progress is not None:
        progress("fuse", 0.0)
    ref = placed[0].georef
    fused = fuse([_in_frame(p.result, p.georef, ref) for p in placed])
    if progress is not None:
        progress("fuse", 1.0)
    return Campus(tuple(placed), fused, shift, tuple(warnings))


def _register(survey: Survey, result: pipeline.Result, placed: list[PlacedSurvey], window_m: float,
              warnings: list[str], name: str) -> tuple[Georeference, str]:
    """Onto the placed survey it overlaps most by GPS; if none takes it, where its own GPS puts it."""
    from .geometry.control_points import fit_control_points
    from .process.register import register

    tried = []
    for other in sorted(placed, key=lambda p: -_overlap(p, result)):
        if _overlap(other, result) <= 0:
            break
        try:
            reg = register((other.survey, other.result.trajectory, other.georef),
                           (survey, result.trajectory, result.georef), window_m=window_m)
        except InputError as err:
            tried.append(f"{other.name}: {str(err).split(': ', 1)[-1][:120]}")
            continue
        return fit_control_points(list(reg.control_points), result.georef), f"registered onto {other.name}"
    why = "; ".join(tried) if tried else "it overlaps no other survey where their GPS put them"
    warnings.append(f"{name}: placed by its own GPS only ({why})")
    return result.georef, "its own GPS"


def _overlap(p: PlacedSurvey, result: pipeline.Result) -> float:
    """Area (m²) shared by the two surveys' coverage where their placements put them (convex hulls)."""
    from .geometry.georef import geometry_to_lonlat, geometry_to_local

    a = p.result.layers.coverage.convex_hull
    b = geometry_to_local(geometry_to_lonlat(result.layers.coverage.convex_hull, result.georef), p.georef)
    return float(shapely.intersection(a, b).area)


def _campus_gps(placed: list[PlacedSurvey]) -> tuple[list[PlacedSurvey], tuple[float, float]]:
    """The registered surveys (and the reference) moved together by the mean of what each one's GPS
    says of where it is: independent receiver biases average out over many drives."""
    from .geometry.georef import local_to_projected

    joined = [k for k, p in enumerate(placed) if k == 0 or p.placed_by.startswith("registered")]
    if len(joined) < 2 or any(_hand_placed(placed[k]) for k in joined):
        return placed, (0.0, 0.0)
    d, w = [], []
    for k in joined:
        p = placed[k]
        xy = p.result.trajectory.xyz_m[:, :2]
        d.append(np.mean(local_to_projected(xy, p.own_georef) - local_to_projected(xy, p.georef), axis=0))
        w.append(max(1, int(np.count_nonzero(p.survey.gps.quality >= p.result.config.georef.min_fix_quality))))
    shift = np.average(np.asarray(d), axis=0, weights=np.asarray(w, float))
    out = list(placed)
    for k in joined:
        g = placed[k].georef
        out[k] = replace(placed[k], georef=replace(g, offset_e_m=g.offset_e_m + float(shift[0]),
                                                      offset_n_m=g.offset_n_m + float(shift[1]),
                                                      method=f"{g.method}; campus GPS over {len(joined)} surveys"))
    return out, (float(shift[0]), float(shift[1]))


def _hand_placed(p: PlacedSurvey) -> bool:
    """A survey placed by control points or by hand: its placement is the user's, not GPS's to average."""
    g = p.result.config.georef
    return bool(g.control_points) or g.method == "manual"


def _in_frame(result: pipeline.Result, g: Georeference, ref: Georeference) -> MapLayers:
    """A survey's edited layers carried into the reference's local frame."""
    from .geometry.georef import geometry_to_lonlat, geometry_to_local

    layers = pipeline.edited_layers(replace(result, georef=g))
    if g == ref:
        return layers

    def move(geom):  # noqa: ANN001, ANN202 - any shapely geometry
        return geometry_to_local(geometry_to_lonlat(geom, g), ref)

    obstacles = tuple(Obstacle(move(o.polygon), o.kind, o.height_m, o.point_count) for o in layers.obstacles)
    return MapLayers(obstacles, move(layers.navigable), move(layers.coverage), move(layers.unknown), layers.method)


def colour(k: int) -> str:
    return SURVEY_COLOURS[k % len(SURVEY_COLOURS)]


def change_dates(campus: Campus, change: Change) -> tuple[str, str]:
    return campus.surveys[change.before].start, campus.surveys[change.after].start


def path_length_m(p: PlacedSurvey) -> float:
    return p.result.trajectory.length_m() if len(p.result.trajectory) >= 2 else 0.0


def duration_s(p: PlacedSurvey) -> float:
    t0, t1 = p.survey.time_span_ns()
    return max(0.0, (t1 - t0) * 1e-9)

