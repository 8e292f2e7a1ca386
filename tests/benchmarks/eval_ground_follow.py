"""How well the car's height and pitch are followed from the ground (process/ground_follow.py), and
what that does to the slope a user reads, over seeds of the named scenes and random patches.

    python tests/benchmarks/eval_ground_follow.py [--seeds 6] [--random 21]

For each survey (60 s): the RMS and worst error of z and pitch against the simulator's truth, and
the rise the Slope tool reads along the first 30 m of the drive, through the planar trajectory and
the followed one, against the truth's. Distributions (median / p90 / worst), not a best run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from distributions import spread

from navgis import pipeline
from navgis.config import NavgisConfig
from navgis.geometry.inspect import slope_profile
from navgis.process.ground_follow import ground_following
from navgis.sim.simulate import SimOptions, simulate


def one(scene: str, seed: int) -> dict:
    survey, truth = simulate(SimOptions(scene=scene, seed=seed, duration_s=60.0))
    r = pipeline.run(survey, NavgisConfig())
    t0 = time.perf_counter()
    posed = ground_following(r.trajectory, r.cloud, r.labels, survey.rig.wheelbase_m)
    took = time.perf_counter() - t0
    tz = np.interp(posed.stamp_ns, truth.trajectory.stamp_ns, truth.trajectory.xyz_m[:, 2])
    tp = np.interp(posed.stamp_ns, truth.trajectory.stamp_ns, truth.trajectory.rpy_rad[:, 1])
    ez, ep = posed.xyz_m[:, 2] - tz, np.rad2deg(posed.rpy_rad[:, 1] - tp)
    xy = r.trajectory.xyz_m[:, :2]
    d = np.r_[0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    leg = (d >= 1) & (d <= 30)
    line = xy[leg][::10]
    true_rise = float(tz[leg][-1] - tz[leg][0])
    planar = slope_profile(r.cloud, r.labels, line).rise_m
    followed = slope_profile(pipeline.absolute_cloud(r, survey), r.labels, line).rise_m
    return {"scene": scene, "seed": seed, "z_rms": float(np.sqrt(np.mean(ez ** 2))), "z_max": float(np.abs(ez).max()),
            "pitch_rms": float(np.sqrt(np.mean(ep ** 2))), "pitch_max": float(np.abs(ep).max()),
            "climb": float(np.ptp(tz)), "rise_err_planar": abs(planar - true_rise),
            "rise_err_followed": abs(followed - true_rise), "seconds": took, "survey_s": 60.0}


def dist(values) -> str:  # noqa: ANN001
    return spread(values, ".3f")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--random", type=int, default=21)
    args = ap.parse_args()
    runs = [one(s, k) for s in ("plaza", "open", "ramp") for k in range(args.seeds)]
    runs += [one(f"random-{k}", 0) for k in range(args.random)]
    print("| surveys | z RMS (m) | z worst (m) | pitch RMS (deg) | pitch worst (deg) | rise error, planar (m) | rise error, followed (m) |")
    print("|---|---|---|---|---|---|---|")
    groups = {"plaza/open": [r for r in runs if r["scene"] in ("plaza", "open")],
              "ramp": [r for r in runs if r["scene"] == "ramp"], "random patches": [r for r in runs if r["scene"].startswith("random")]}
    for name, rs in groups.items():
        if rs:
            print(f"| {name} ({len(rs)}) | {dist([r['z_rms'] for r in rs])} | {dist([r['z_max'] for r in rs])} | "
                  f"{dist([r['pitch_rms'] for r in rs])} | {dist([r['pitch_max'] for r in rs])} | "
                  f"{dist([r['rise_err_planar'] for r in rs])} | {dist([r['rise_err_followed'] for r in rs])} |")
    print(f"ground following: {dist([r['seconds'] for r in runs])} s per 60 s survey (median / p90 / worst)")


if __name__ == "__main__":
    main()
