"""End-to-end and per-stage speed of the pipeline on the demo survey, as ratios.

    python tests/benchmarks/bench_pipeline.py [--runs 5] [--scene plaza] [--preset navgis --preset thesis]

For each preset (by default navgis's defaults and the thesis's, in one run): the real-time factor
(survey duration / processing wall time, start-up excluded), each stage's share, and the whole
`navgis export` command as a user runs it; then their ratio, and the KML writer against simplekml
on the same features (alternating A, B, A, B in this process so that machine drift cancels).
Medians after one warm-up.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path


def _timed(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def simplekml_write(layer_set, path: Path) -> None:
    """The plain use of simplekml for the same features (the comparison baseline)."""
    import simplekml
    import shapely

    kml = simplekml.Kml()
    for layer, feats in layer_set.layers.items():
        if layer == "trajectory_poses":
            continue
        folder = kml.newfolder(name=layer)
        for f in feats:
            for part in shapely.get_parts(f.geometry):
                if part.geom_type == "Polygon":
                    pm = folder.newpolygon(name=f.name, outerboundaryis=list(part.exterior.coords),
                                           innerboundaryis=[list(r.coords) for r in part.interiors])
                    pm.style.polystyle.color = "b30000ff"
                elif part.geom_type == "LineString":
                    pm = folder.newlinestring(name=f.name, coords=list(part.coords))
                else:
                    pm = folder.newpoint(name=f.name, coords=list(part.coords))
                for k, v in f.properties.items():
                    pm.extendeddata.newdata(k, str(v))
    kml.save(str(path))


def in_process(path: Path, cfg, runs: int, outputs: list[Path]):  # noqa: ANN001, ANN201
    """Median seconds of read + pipeline + export, each stage's median, and the last result."""
    from navgis import pipeline
    from navgis.formats.survey_mcap import read_survey

    stage_times: dict[str, list[float]] = {}
    totals = []
    for run in range(runs + 1):
        t0 = time.perf_counter()
        starts: list[tuple[str, float]] = [("read", t0)]  # each stage's start time
        s = read_survey(path)
        r = pipeline.run(s, cfg, lambda stage, f: starts.append((stage, time.perf_counter())) if f == 0.0 else None)
        starts.append(("export", time.perf_counter()))
        pipeline.export(r, s, outputs)
        t_end = time.perf_counter()
        if run == 0:
            continue  # warm-up: numba and import costs
        totals.append(t_end - t0)
        this_run: dict[str, float] = {}  # a stage may report its start more than once (localisation's passes)
        for (name, t), (_, t_next) in zip(starts, starts[1:] + [("end", t_end)]):
            this_run[name] = this_run.get(name, 0.0) + t_next - t
        for name, dt in this_run.items():
            stage_times.setdefault(name, []).append(dt)
    return statistics.median(totals), {k: statistics.median(v) for k, v in stage_times.items()}, r, s


def as_command(path: Path, preset: str, tmp: Path, runs: int = 3) -> float:
    """Median wall time of the whole `navgis export` process, start-up and imports included."""
    import subprocess
    import sys

    walls = []
    for _ in range(runs):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "navgis", "export", str(path), "-o", str(tmp / "c.kmz"),
                        "-o", str(tmp / "c.gpkg"), "--overwrite", "-q", "--preset", preset], check=True,
                       capture_output=True)
        walls.append(time.perf_counter() - t)
    return statistics.median(walls)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--scene", default="plaza")
    ap.add_argument("--preset", dest="presets", action="append", default=None,
                    help="a preset to time (repeatable; default: navgis and thesis)")
    args = ap.parse_args()
    presets = args.presets or ["navgis", "thesis"]

    from navgis import pipeline
    from navgis.config import load_config
    from navgis.export.kml import write_kml
    from navgis.formats.survey_mcap import write_survey
    from navgis.sim.simulate import SimOptions, simulate

    tmp = Path(tempfile.mkdtemp(prefix="navgis-bench-"))
    sim_s, (survey, _) = _timed(lambda: simulate(SimOptions(scene=args.scene)))
    path = write_survey(survey, tmp / "s.mcap")
    duration = survey.duration_s
    print(f"survey: {args.scene}: {survey.summary()} (simulated in {sim_s:.1f} s)")
    outputs = [tmp / "o.kmz", tmp / "o.gpkg"]
    summary = {}
    for preset in presets:
        total, stages, r, s = in_process(path, load_config(preset=preset), args.runs, outputs)
        print(f"preset {preset}: end to end (read survey -> KMZ + GPKG): median {total:.3f} s over {args.runs} runs "
              f"= {duration / total:.1f}x real time")
        for name, m in stages.items():
            print(f"  {name:<14} {m * 1000:8.1f} ms  {100 * m / total:5.1f} %")
        wall = as_command(path, preset, tmp)
        print(f"preset {preset}: `navgis export` whole process: median {wall:.2f} s = {duration / wall:.1f}x real time "
              "(start-up included)")
        summary[preset] = (total, wall)
    if len(summary) > 1:
        first = presets[0]
        for preset in presets[1:]:
            print(f"{first} / {preset}: {summary[first][0] / summary[preset][0]:.2f}x the time in process, "
                  f"{summary[first][1] / summary[preset][1]:.2f}x as a command")

    # KML writer vs simplekml, same features, alternating.
    ls = pipeline.layer_set(r, s)
    ours, theirs = [], []
    for _ in range(args.runs):
        ours.append(_timed(lambda: write_kml(ls, tmp / "a.kml", "bench"))[0])
        theirs.append(_timed(lambda: simplekml_write(ls, tmp / "b.kml"))[0])
    a, b = statistics.median(ours), statistics.median(theirs)
    size_a, size_b = (tmp / "a.kml").stat().st_size, (tmp / "b.kml").stat().st_size
    print(f"KML: navgis {a * 1000:.1f} ms, simplekml {b * 1000:.1f} ms -> {b / a:.1f}x faster; "
          f"size {size_a / 1e3:.0f} kB vs {size_b / 1e3:.0f} kB ({size_a / size_b:.2f}x)")


if __name__ == "__main__":
    main()
