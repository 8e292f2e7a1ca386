"""A campus built from recordings on disk at three sizes (15, 30 and 60 minutes of driving in all, 5-minute
surveys of the three named places on different days), as `navgis export --project` builds it: wall
time, real-time factor, peak memory of the whole process tree (the parent and its workers), and the
slope of time against driving; then one more 10-minute survey added to the largest, against its full build.

    python tests/benchmarks/bench_campus_scale.py [--sizes 15,30,60] [--survey-min 5]

Peak memory is sampled from /proc every 0.1 s (the parent and every worker it started, summed).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from navgis.campus import SurveyInput, build_campus
from navgis.config import NavgisConfig
from navgis.formats.campus_store import CampusStore
from navgis.formats.survey_mcap import write_survey
from navgis.sim.simulate import SimOptions, simulate

SCENES = ("plaza", "ramp", "open")
LAP_S = {"plaza": 95.0, "ramp": 75.0, "open": 105.0}


def _rss_kib(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))
    except (OSError, StopIteration):
        return 0


def _children(pid: int) -> list[int]:
    out = []
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{task}/children") as f:
                out += [int(c) for c in f.read().split()]
    except OSError:
        pass
    return out


class PeakMemory:
    """The largest summed RSS of this process and all its descendants while running."""

    def __init__(self) -> None:
        self.peak_kib, self._stop = 0, threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            todo, total = [os.getpid()], 0
            while todo:
                pid = todo.pop()
                total += _rss_kib(pid)
                todo += _children(pid)
            self.peak_kib = max(self.peak_kib, total)
            time.sleep(0.1)

    def __enter__(self) -> "PeakMemory":
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


TRUTHS: dict[str, object] = {}   # each recording's simulator truth, by its name


def recordings(folder: Path, minutes: float, survey_min: float, first_seed: int) -> list[Path]:
    out = []
    for k in range(max(1, round(minutes / survey_min))):
        scene = SCENES[k % len(SCENES)]
        opts = SimOptions(scene=scene, seed=first_seed + k, duration_s=survey_min * 60,
                          laps=int(np.ceil(survey_min * 60 / LAP_S[scene])) + 1, days_later=k // len(SCENES))
        survey, truth = simulate(opts)
        path = folder / f"s{first_seed + k:03d}-{scene}.mcap"
        TRUTHS[path.stem] = truth
        write_survey(survey, path)
        out.append(path)
    return out


def placement_m(campus) -> tuple[float, float]:  # noqa: ANN001 - a Campus
    """(the campus's own placement error, the median of each survey's by its own GPS): RMS over each
    survey's true path of where its placement draws it minus where it was, in metres."""
    from navgis.evaluate import placement_error, placement_shift
    from navgis.geometry.georef import local_to_lonlat, lonlat_to_local

    g, camp, own = campus.georef, [], []
    for p in campus.surveys:
        truth = TRUTHS[p.name]
        at = lonlat_to_local(local_to_lonlat(truth.trajectory.xyz_m[::50, :2], truth.georef), g)
        for geo, out in ((p.georef, camp), (p.own_georef, own)):
            d = placement_shift(at, placement_error(p.run.trajectory, geo, truth, g))
            out.append(float(np.sqrt(np.mean(np.sum(d ** 2, axis=1)))))
    return float(np.median(camp)), float(np.median(own))


def build(paths: list[Path], store: CampusStore, jobs: int):  # noqa: ANN201 - (campus, seconds, peak MiB)
    items = [SurveyInput(p.stem, NavgisConfig(), path=p) for p in paths]
    with PeakMemory() as mem:
        t = time.perf_counter()
        campus = build_campus(items, jobs=jobs, store=store)
        took = time.perf_counter() - t
    return campus, took, mem.peak_kib / 1024


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="15,30,60")
    ap.add_argument("--survey-min", type=float, default=5.0)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    print("| driving | surveys | build | real time | peak memory (tree) | tiles | placement, campus (median) | "
          "placement, each by its own GPS (median) |")
    print("|---|---|---|---|---|---|---|---|")
    sizes = [float(v) for v in args.sizes.split(",")]
    rows, built = [], []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for n, minutes in enumerate(sizes):
            paths = recordings(folder, minutes, args.survey_min, 100 * n)
            built.append(paths)
            campus, took, peak = build(paths, CampusStore(folder / f"store{n}"), args.jobs)
            driving = sum((p.run.end_ns - p.run.start_ns) * 1e-9 for p in campus.surveys)
            rows.append((minutes, len(paths), driving, took, peak, len(campus.tiles)))
            camp, own = placement_m(campus)
            print(f"| {minutes:.0f} min | {len(paths)} | {took:.1f} s | {driving / took:.0f}× | {peak:,.0f} MiB | "
                  f"{len(campus.tiles)} | {camp:.2f} m | {own:.2f} m |", flush=True)
        drive_min = np.array([r[2] for r in rows]) / 60
        slope, intercept = np.polyfit(drive_min, [r[3] for r in rows], 1)
        print(f"time = {slope:.2f} s per minute of driving + {intercept:.1f} s "
              f"(linear fit over {len(rows)} sizes; {60 / slope:.0f}× real time at the margin)")
        # one 10-minute survey added to the largest campus: processed alone, the other tiles kept
        extra = recordings(folder, 2 * args.survey_min, 2 * args.survey_min, 900)
        last = len(sizes) - 1
        campus, took, peak = build(built[last] + extra, CampusStore(folder / f"store{last}"), args.jobs)
        print(f"adding one {2 * args.survey_min:.0f}-minute survey to the {sizes[-1]:.0f}-minute campus: {took:.1f} s "
              f"({', '.join(campus.processed)} processed; {len(campus.rebuilt)} of {len(campus.tiles)} tiles fused), "
              f"peak {peak:,.0f} MiB; its full build took {rows[-1][3]:.1f} s")


if __name__ == "__main__":
    main()
