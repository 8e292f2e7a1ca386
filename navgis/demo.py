"""The demo: one simulated survey, processed by navgis's defaults and by the thesis's preset, and
scored against the simulator's truth; then the same navgis map pinned by three control points,
to show what the GPS receiver's bias costs on a short drive and how to remove it.

`navgis demo` prints `score_table`; the README's tables are `readme_tables` of the same run, and a
test checks that they agree.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from . import pipeline
from .config import NavgisConfig, load_config
from .evaluate import Scores, evaluate
from .geometry.georef import local_to_lonlat
from .model import Survey
from .sim.truth import SimTruth

Progress = Callable[[str, float], None]


@dataclass(frozen=True, eq=False)
class DemoRun:
    key: str           # "navgis", "control", "thesis"
    heading: str       # the column's heading
    result: pipeline.Result
    scores: Scores
    seconds: float     # processing and export, in this process
    outputs: tuple[Path, ...]


@dataclass(frozen=True, eq=False)
class Demo:
    survey_path: Path
    truth_path: Path
    control_points_path: Path
    picture: Path
    survey: Survey
    truth: SimTruth
    runs: tuple[DemoRun, ...]

    def run(self, key: str) -> DemoRun:
        return next(r for r in self.runs if r.key == key)


def run_demo(out_dir: Path, scene: str = "plaza", duration_s: float | None = None,
             progress: Progress | None = None) -> Demo:
    from .formats.control_points import write_control_points
    from .formats.survey_mcap import read_survey, write_survey
    from .sim.simulate import SimOptions, simulate

    out_dir.mkdir(parents=True, exist_ok=True)
    survey, truth = simulate(SimOptions(scene=scene, duration_s=duration_s), progress or (lambda stage, f: None))
    survey_path = write_survey(survey, out_dir / "demo.mcap")
    truth_path = truth.save(out_dir / "demo.truth.json")
    s = read_survey(survey_path)

    def timed(key: str, heading: str, make: Callable[[], pipeline.Result], stem: str, suffixes: tuple[str, ...]) -> DemoRun:
        t0 = time.perf_counter()
        result = make()
        outputs = pipeline.export(result, s, [out_dir / f"{stem}{x}" for x in suffixes], progress=progress)
        seconds = time.perf_counter() - t0
        gpkg = next(p for p in outputs if p.suffix == ".gpkg")
        return DemoRun(key, heading, result, evaluate(gpkg, truth), seconds, tuple(outputs))

    maps = (".kml", ".kmz", ".gpkg")
    navgis = timed("navgis", "navgis (defaults)", lambda: pipeline.run(s, NavgisConfig(), progress), "demo", maps)
    thesis = timed("thesis", "thesis (`--preset thesis`)",
                   lambda: pipeline.run(s, load_config(preset="thesis"), progress), "demo-thesis", maps)
    points = demo_control_points(navgis.result, truth)
    cp_path = write_control_points(out_dir / "demo-control-points.csv", points)
    pinned_cfg = load_config(None, [_points_override(points)])
    control = timed("control", f"navgis + {len(points)} control points",
                    lambda: pipeline.rerun(s, navgis.result, pinned_cfg, "georeference", progress),
                    "demo-control-points", (".kmz", ".gpkg"))
    picture = _side_by_side(out_dir / "demo.png", s, truth, navgis, thesis)
    return Demo(survey_path, truth_path, cp_path, picture, s, truth, (navgis, control, thesis))


def demo_control_points(result: pipeline.Result, truth: SimTruth, count: int = 3) -> list[dict]:
    """What a user would do with an orthophoto: click `count` obstacles on navgis's map (the centre of
    each drawn footprint, in the survey's frame) and where each stands on the orthophoto (here the
    simulator's truth). The obstacles are chosen spread out, as far apart as the scene allows."""
    drawn = [o.polygon for o in result.layers.obstacles if o.kind == "positive"]
    candidates = []
    for o in truth.obstacles:
        if o.kind != "positive" or o.inclined_hits < 50 or o.polygon.area > 4.0:
            continue  # well seen, and small enough that its centre is a point one can click
        c = o.polygon.centroid
        near = [d for d in drawn if d.distance(c) < 0.5]
        if near:
            mine = min(near, key=lambda d: d.centroid.distance(c)).centroid
            candidates.append((o.name, np.array([c.x, c.y]), np.array([mine.x, mine.y])))
    if len(candidates) < 2:
        return []
    chosen = _spread([t for _, t, _ in candidates], count)
    out = []
    for k in chosen:
        name, true_xy, mine = candidates[k]
        lon, lat = local_to_lonlat(true_xy[None, :], truth.georef)[0]
        out.append({"name": name, "x_m": round(float(mine[0]), 3), "y_m": round(float(mine[1]), 3),
                    "lon_deg": round(float(lon), 9), "lat_deg": round(float(lat), 9)})
    return out


def _spread(xy: list[np.ndarray], count: int) -> list[int]:
    """Greedy farthest-point choice: the two farthest apart, then each next the farthest from those chosen."""
    pts = np.array(xy)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    first = [int(v) for v in np.unravel_index(np.argmax(d), d.shape)]
    while len(first) < min(count, len(pts)):
        first.append(int(np.argmax(d[:, first].min(axis=1))))
    return first


def _points_override(points: list[dict]) -> str:
    import json

    items = ", ".join("{ name = " + json.dumps(p["name"]) + ", " +
                      ", ".join(f"{c} = {float(p[c])!r}" for c in ("x_m", "y_m", "lon_deg", "lat_deg")) + " }"
                      for p in points)
    return f"georef.control_points=[{items}]"


def _side_by_side(path: Path, survey: Survey, truth: SimTruth, *runs: DemoRun) -> Path:
    from .export.preview import MapPanel, write_panels
    from .geometry.georef import geometry_to_lonlat

    outlines = geometry_to_lonlat(shapely.union_all([o.polygon for o in truth.obstacles if o.observed]), truth.georef)
    path_ll = geometry_to_lonlat(shapely.LineString(truth.trajectory.xyz_m[:, :2]), truth.georef)
    panels = []
    for r in runs:
        sc = r.scores
        title = (f"{r.heading}: recall {sc.obstacle_recall:.2f}, navigable IoU {sc.navigable_iou:.2f}, "
                 f"false obstacles {sc.false_obstacle_area_m2:.1f} m²")
        panels.append(MapPanel(r.result.layers, r.result.trajectory, survey.gps, r.result.georef, title))
    return write_panels(path, panels, reference=(outlines, path_ll),
                        suptitle="navgis demo (black: the simulator's truth; the same survey, the same axes)")


# -- the table ------------------------------------------------------------------------------
# (key, label, format, higher is better); every score navgis evaluate gives, and the time.
ROWS = (
    ("obstacle_recall", "observed obstacles found (within 0.25 m)", "{:.2f}", True),
    ("negative_recall", "  of which negative (drops, pits)", "{:.2f}", True),
    ("navigable_iou", "navigable IoU over observed ground", "{:.2f}", True),
    ("false_obstacle_area_m2", "false obstacle area (m²)", "{:.1f}", False),
    ("phantom_people_area_m2", "  of which where people walked (m²)", "{:.2f}", False),
    ("obstacle_in_navigable", "true obstacle area exported as navigable", "{:.3f}", False),
    ("ate_m", "trajectory error, as placed on the Earth (m)", "{:.3f}", False),
    ("ate_local_m", "trajectory error after SE(2) alignment (m)", "{:.3f}", False),
    ("georef_error_m", "georeference error (m)", "{:.3f}", False),
    ("aligned_obstacle_recall", "obstacles found, trajectory-aligned", "{:.2f}", True),
    ("aligned_navigable_iou", "navigable IoU, trajectory-aligned", "{:.2f}", True),
    ("aligned_false_obstacle_area_m2", "false obstacle area, trajectory-aligned (m²)", "{:.1f}", False),
    ("aligned_obstacle_in_navigable", "obstacle area in navigable, trajectory-aligned", "{:.4f}", False),
    ("predicted_obstacles", "exported obstacles (true: observed_obstacles)", "{:d}", None),
)


def _cell(value: float | int | None, fmt: str) -> str:
    if value is None or (isinstance(value, float) and value != value):
        return "n/a"
    return fmt.format(value)


def score_rows(demo: Demo) -> list[list[str]]:
    """Header, then one row per score, then the time: [label, column per run]."""
    runs = demo.runs
    rows = [["", *[r.heading for r in runs]]]
    for key, label, fmt, _ in ROWS:
        vals = [r.scores.as_dict().get(key) for r in runs]
        if key == "predicted_obstacles":
            label = f"exported obstacles ({demo.runs[0].scores.observed_obstacles} true ones observed)"
        rows.append([label, *[_cell(v, fmt) for v in vals]])
    duration = demo.survey.duration_s
    rows.append(["processing + export time (s)", *[f"{r.seconds:.2f}" for r in runs]])
    rows.append(["real-time factor", *[f"{duration / r.seconds:.0f}×" for r in runs]])
    return rows


def score_table(demo: Demo) -> str:
    """The rows as aligned plain text, for the terminal."""
    rows = score_rows(demo)
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))).rstrip()
                     for r in rows)


def markdown_table(demo: Demo, with_time: bool = True) -> str:
    """The rows as a Markdown table, for the README (times vary from run to run: left out there)."""
    rows = score_rows(demo)
    if not with_time:
        rows = rows[:-2]
    head, body = rows[0], rows[1:]
    head = ["score", *head[1:]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines)


def difference_line(demo: Demo) -> str:
    """What the defaults gain over the thesis, in one sentence."""
    n, t = demo.run("navgis").scores, demo.run("thesis").scores
    return (f"navgis finds {n.obstacle_recall:.0%} of the obstacles where the thesis's method finds "
            f"{t.obstacle_recall:.0%}, with {n.false_obstacle_area_m2:.1f} m² of false obstacles against "
            f"{t.false_obstacle_area_m2:.1f} m² and a navigable IoU of {n.navigable_iou:.2f} against "
            f"{t.navigable_iou:.2f}; its trajectory is within {n.ate_local_m * 100:.0f} cm of the truth "
            f"(the thesis's {t.ate_local_m:.1f} m).")


def georeference_note(demo: Demo) -> str:
    """Why the map is still off by the GPS bias, and what the control points did about it."""
    n, c = demo.run("navgis"), demo.run("control")
    sigma = n.result.georef.position_sigma_m
    said = f" (the fit itself reports ±{sigma:.1f} m)" if sigma is not None and sigma == sigma else ""
    return (f"On a {demo.survey.duration_s:.0f} s drive the automatic georeference is only as good as the GPS "
            f"receiver's slowly wandering bias: {n.scores.georef_error_m:.2f} m here{said}, and most of the "
            f"{n.scores.false_obstacle_area_m2:.1f} m² of false obstacles is that shift "
            f"({n.scores.aligned_false_obstacle_area_m2:.1f} m² once it is taken out). "
            f"{len(c.result.config.georef.control_points)} control points "
            f"({demo.control_points_path.name}: an obstacle's centre on navgis's map and where it stands on an "
            f"orthophoto) take it to {c.scores.georef_error_m:.3f} m, with "
            f"{c.scores.false_obstacle_area_m2:.1f} m² of false obstacles: "
            f"navgis export SURVEY --control-points {demo.control_points_path.name}")


def speed_line(demo: Demo) -> str:
    n, t = demo.run("navgis"), demo.run("thesis")
    d = demo.survey.duration_s
    return (f"Timed as the demo runs them, each the first of its kind in a fresh process (imports and numba's "
            f"cached kernels included, exports too): navgis's defaults in {n.seconds:.2f} s "
            f"({d / n.seconds:.0f}× real time), the thesis's preset in {t.seconds:.2f} s ({d / t.seconds:.0f}×), "
            f"for {d:.0f} s of survey; warmed-up and as one command, see *Speed*.")
