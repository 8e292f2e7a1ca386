"""Localisation over random campus patches and the named scenes: distributions, not a best run.

    python tests/benchmarks/eval_random_localisation.py [--scenes 30] [--first 0] [--jobs 2]
                                                        [--readme] [--json out.json]

Each random patch (`random-K`, seed 0, the real Hokuyos' ways on) and each named scene (seeds 0
and 1) is localised as `navgis export` does, four ways in the same process: navgis's defaults; the
same without holding the match to the odometry's heading (localisation.odometry_heading_error_deg
= 0); without holding it to the odometry's distance or heading (the behaviour before both); and
the wheel odometry alone. Prints the ATE's median / 90th
percentile / worst, as placed (the first scan's pose is the truth's) and after the best SE(2)
alignment, with the time and real-time factor; --readme writes the table into the README.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from distributions import readme_block, spread  # noqa: E402

VARIANTS = {"defaults": [], "heading not held": ["localisation.odometry_heading_error_deg=0"],
            "odometry not held": ["localisation.odometry_distance_error=0", "localisation.odometry_heading_error_deg=0"]}


def _ate(traj, truth) -> tuple[float, float]:  # noqa: ANN001
    from navgis.evaluate import se2_ate

    tt = truth.trajectory
    p, _ = traj.interpolate(tt.stamp_ns)
    placed = float(np.sqrt(np.mean(np.sum((p[:, :2] - tt.xyz_m[:, :2]) ** 2, axis=1))))
    return placed, se2_ate(p[:, :2], tt.xyz_m[:, :2])


def one(case: tuple[str, int]) -> dict:
    from navgis import pipeline
    from navgis.config import load_config
    from navgis.process.dead_reckoning import dead_reckon
    from navgis.sim.simulate import SimOptions, simulate

    scene, seed = case
    survey, truth = simulate(SimOptions(scene=scene, seed=seed, sensor_effects=scene.startswith("random-")))
    h = survey.horizontal
    t0, t1 = int(h.stamp_ns[0]), int(h.stamp_ns[-1])
    row = {"survey": f"{scene}/{seed}", "duration_s": (t1 - t0) * 1e-9}
    for name, sets in VARIANTS.items():
        start = time.perf_counter()
        traj = pipeline.localise(survey, load_config(None, sets), t0, t1)
        row[name] = {"seconds": time.perf_counter() - start, **dict(zip(("placed", "aligned"), _ate(traj, truth)))}
    odo = dead_reckon(survey.odometry, survey.rig.wheelbase_m, 40.0, t0, t1)
    row["odometry alone"] = dict(zip(("placed", "aligned"), _ate(odo, truth)))
    return row


def table(rows: list[dict]) -> str:
    n_random = sum(r["survey"].startswith("random-") for r in rows)
    lines = [f"Over {n_random} random patches (sensor effects on) and the named scenes' seeds 0 and 1 ({len(rows)} "
             "surveys): ATE median / 90th percentile / worst, in cm.", "",
             "| localisation | ATE as placed | ATE, SE(2)-aligned | real time (median) |", "|---|---|---|---|"]
    for name in [*VARIANTS, "odometry alone"]:
        placed = [100 * r[name]["placed"] for r in rows]
        aligned = [100 * r[name]["aligned"] for r in rows]
        speed = "-" if name not in VARIANTS else \
            f"{np.median([r['duration_s'] / r[name]['seconds'] for r in rows]):.0f}×"
        lines.append(f"| {name} | {spread(placed, '.1f')} | {spread(aligned, '.1f')} | {speed} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=30, help="How many random patches.")
    ap.add_argument("--first", type=int, default=0, help="The first patch's number (random-FIRST ...).")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--readme", action="store_true", help="Write the table into the README.")
    ap.add_argument("--json", type=Path, default=None, help="Also write every survey's numbers here.")
    a = ap.parse_args()
    cases = [(f"random-{k}", 0) for k in range(a.first, a.first + a.scenes)]
    cases += [(scene, seed) for scene in ("plaza", "ramp", "open") for seed in (0, 1)]
    with get_context("spawn").Pool(a.jobs) as pool:
        rows = []
        for row in pool.imap(one, cases):
            rows.append(row)
            print(f"{row['survey']}: " + ", ".join(f"{k} {100 * row[k]['placed']:.1f} cm" for k in [*VARIANTS,
                  "odometry alone"]), file=sys.stderr, flush=True)
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))
    text = table(rows)
    print(text)
    if a.readme:
        readme_block(REPO / "README.md", "random-localisation", text)


if __name__ == "__main__":
    main()
