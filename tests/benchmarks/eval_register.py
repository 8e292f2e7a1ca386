"""Two drives of one place registered onto each other (process/register.py), over seed pairs of
every named scene: how far apart their own GPS put them, and after `navgis register`.

    python tests/benchmarks/eval_register.py [--pairs 6] [--duration 60]

The offset between two surveys is the difference of their mean placement errors against the
simulator's truth (both inherit the earlier survey's GPS bias; only their difference is
registration's). Distributions: median / p90 / worst.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from distributions import spread
from pyproj import Geod

from navgis import pipeline
from navgis.config import NavgisConfig
from navgis.geometry.control_points import fit_control_points
from navgis.geometry.georef import local_to_lonlat
from navgis.process.register import register
from navgis.sim.simulate import SimOptions, simulate

GEOD = Geod(ellps="WGS84")


def placement(r, truth, g) -> np.ndarray:
    est = r.trajectory
    true_xy, _ = truth.trajectory.interpolate(est.stamp_ns)
    a, b = local_to_lonlat(est.xyz_m[:, :2], g), local_to_lonlat(true_xy[:, :2], truth.georef)
    az, _, d = GEOD.inv(b[:, 0], b[:, 1], a[:, 0], a[:, 1])
    return np.array([np.mean(d * np.sin(np.deg2rad(az))), np.mean(d * np.cos(np.deg2rad(az)))])


def pair(scene: str, seed: int, duration: float) -> dict:
    runs = []
    for s in (seed, seed + 100):
        survey, truth = simulate(SimOptions(scene=scene, seed=s, duration_s=duration))
        runs.append((survey, truth, pipeline.run(survey, NavgisConfig())))
    (sa, ta, ra), (sb, tb, rb) = runs
    t = time.perf_counter()
    reg = register((sa, ra.trajectory, ra.georef), (sb, rb.trajectory, rb.georef))
    took = time.perf_counter() - t
    base = placement(ra, ta, ra.georef)
    before = float(np.hypot(*(placement(rb, tb, rb.georef) - base)))
    after = float(np.hypot(*(placement(rb, tb, fit_control_points(list(reg.control_points), rb.georef)) - base)))
    return {"scene": scene, "seed": seed, "before": before, "after": after, "seconds": took, "hit": reg.hit_ratio}


def dist(values) -> str:  # noqa: ANN001
    return spread(values, ".3f")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=6)
    ap.add_argument("--duration", type=float, default=60.0)
    args = ap.parse_args()
    print("| scene | pairs | apart by their GPS (m) | after register (m) | registration (s) |")
    print("|---|---|---|---|---|")
    for scene in ("plaza", "ramp", "open"):
        rows = [pair(scene, k, args.duration) for k in range(args.pairs)]
        print(f"| {scene} | {len(rows)} | {dist([r['before'] for r in rows])} | {dist([r['after'] for r in rows])} | "
              f"{dist([r['seconds'] for r in rows])} |", flush=True)


if __name__ == "__main__":
    main()
