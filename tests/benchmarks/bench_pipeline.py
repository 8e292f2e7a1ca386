"""End-to-end and per-stage speed of the pipeline on the demo survey, as ratios.

    python tests/benchmarks/bench_pipeline.py [--runs 5] [--scene plaza]

Reports the real-time factor (survey duration / processing wall time, start-up excluded),
each stage's share, and the KML writer against simplekml on the same features (alternating
A, B, A, B in this process so that machine drift cancels). Medians after one warm-up.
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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--scene", default="plaza")
    ap.add_argument("--config", type=Path, default=None,
                    help="a TOML config, e.g. examples/better.toml (default: the baseline's defaults)")
    args = ap.parse_args()

    from navgis import pipeline
    from navgis.config import load_config
    from navgis.export.kml import write_kml
    from navgis.formats.survey_mcap import read_survey, write_survey
    from navgis.sim.simulate import SimOptions, simulate

    tmp = Path(tempfile.mkdtemp(prefix="navgis-bench-"))
    sim_s, (survey, _) = _timed(lambda: simulate(SimOptions(scene=args.scene)))
    path = write_survey(survey, tmp / "s.mcap")
    duration = survey.duration_s
    print(f"survey: {args.scene}: {survey.summary()} (simulated in {sim_s:.1f} s)")
    cfg = load_config(args.config)
    print(f"config: {args.config or 'defaults (the baseline)'}")
    outputs = [tmp / "o.kmz", tmp / "o.gpkg"]

    stage_times: dict[str, list[float]] = {}
    totals = []
    for run in range(args.runs + 1):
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
    total = statistics.median(totals)
    print(f"end to end (read survey -> KMZ + GPKG): median {total:.3f} s over {args.runs} runs "
          f"= {duration / total:.1f}x real time")
    for name, ts in stage_times.items():
        m = statistics.median(ts)
        print(f"  {name:<14} {m * 1000:8.1f} ms  {100 * m / total:5.1f} %")

    # The whole command, start-up and imports included, as a user runs it.
    import subprocess
    import sys

    walls = []
    for _ in range(3):
        t = time.perf_counter()
        extra = ["--config", str(args.config)] if args.config else []
        subprocess.run([sys.executable, "-m", "navgis", "export", str(path), "-o", str(tmp / "c.kmz"),
                        "-o", str(tmp / "c.gpkg"), "--overwrite", "-q", *extra], check=True, capture_output=True)
        walls.append(time.perf_counter() - t)
    wall = statistics.median(walls)
    print(f"`navgis export` whole process: median {wall:.2f} s = {duration / wall:.1f}x real time (start-up included)")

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
