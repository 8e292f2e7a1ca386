"""Localisation ATE on every simulated scene, several seeds, with and without odometry.

    python tests/benchmarks/eval_scenes.py [--seeds 0 1] [--scenes plaza ramp open] [--back-end] [--laps ramp=2]

Each cell gives the ATE in the survey's own frame (the first scan's pose is the truth's) and, in
brackets, after the best SE(2) alignment, as the TUM benchmark and evo define ATE. The first
differs where an early slide, before the map holds, shifts the whole survey (open scene: a
constant 5-9 cm along its first straight).

The front end is chaotic on hard scenes (one bad step can turn a drive), so a change is judged
on at least two seeds per scene, never on one run. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def ate(traj, truth) -> float:
    tt = truth.trajectory
    p, _ = traj.interpolate(tt.stamp_ns)
    return float(np.sqrt(np.mean(np.sum((p[:, :2] - tt.xyz_m[:, :2]) ** 2, axis=1))))


def ate_aligned(traj, truth) -> float:
    from navgis.evaluate import se2_ate

    tt = truth.trajectory
    p, _ = traj.interpolate(tt.stamp_ns)
    return se2_ate(p[:, :2], tt.xyz_m[:, :2])


def cell(traj, truth) -> str:
    return f"{100 * ate(traj, truth):.1f} ({100 * ate_aligned(traj, truth):.1f})"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--scenes", nargs="+", default=["plaza", "ramp", "open"])
    ap.add_argument("--back-end", action="store_true", help="also the loop closures and the pose graph")
    ap.add_argument("--laps", nargs="*", default=["ramp=2"], help="SCENE=N: drive N laps (the ramp's loop is 75 m)")
    args = ap.parse_args()
    from navgis.process.dead_reckoning import dead_reckon
    from navgis.process.scanmatch.matcher import GroundInputs, front_end
    from navgis.process.scanmatch.offline import localise_offline
    from navgis.sim.simulate import SimOptions, simulate

    print("| scene | seed | drive (m) | front end, without odometry (cm) | with odometry (cm) |"
          + (" back end, without odometry (cm) | with odometry (cm) |" if args.back_end else ""))
    print("|---|---|---|---|---|" + ("---|---|" if args.back_end else ""))
    laps_of = {k: int(v) for k, v in (a.split("=") for a in args.laps)}
    t0 = time.perf_counter()
    for scene in args.scenes:
        for seed in args.seeds:
            survey, truth = simulate(SimOptions(scene=scene, seed=seed, laps=laps_of.get(scene, 1)))
            h = survey.horizontal
            odo = dead_reckon(survey.odometry, survey.rig.wheelbase_m, 40.0, int(h.stamp_ns[0]), int(h.stamp_ns[-1]))
            g = GroundInputs(survey.inclined, survey.rig.inclined)
            without = cell(front_end(h, survey.rig.horizontal, None, ground=g).trajectory(), truth)
            with_odo = cell(front_end(h, survey.rig.horizontal, odo, ground=g).trajectory(), truth)
            row = f"| {scene} | {seed} | {truth.trajectory.length_m():.0f} | {without} | {with_odo} |"
            if args.back_end:
                for prior in (None, odo):
                    r = localise_offline(h, survey.rig.horizontal, prior, ground=g)
                    row += f" {cell(r.trajectory, truth)}, {r.closures} closures |"
            print(row, flush=True)
    print(f"\n{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
