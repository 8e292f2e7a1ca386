"""Scan matching speed, as a multiple of real time, compile excluded.

    python tests/benchmarks/bench_localise.py [--runs 3]

One core (the kernels are sequential), against dead reckoning on the same survey as the
trivial baseline, with the ATE of each against the simulator's truth; then the ramp, the slow
case, which is matched twice.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def timed(fn, runs: int):
    """(median seconds over `runs` calls, the last call's result)."""
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    from navgis.process.dead_reckoning import dead_reckon
    from navgis.model import LaserScans
    from navgis.process.scanmatch.matcher import GroundInputs, MatcherSettings, front_end, localise
    from navgis.process.scanmatch.offline import localise_offline
    from navgis.sim.simulate import SimOptions, simulate

    survey, truth = simulate(SimOptions(scene="plaza"))
    tt = truth.trajectory
    localise(survey.horizontal, survey.rig.horizontal)  # compile
    m, traj = timed(lambda: localise(survey.horizontal, survey.rig.horizontal), args.runs)
    dr = dead_reckon(survey.odometry, survey.rig.wheelbase_m)

    def ate(tr, truth_traj=tt) -> float:
        p, _ = tr.interpolate(truth_traj.stamp_ns)
        return float(np.sqrt(np.mean(np.sum((p[:, :2] - truth_traj.xyz_m[:, :2]) ** 2, axis=1))))

    g = GroundInputs(survey.inclined, survey.rig.inclined)
    mf, full = timed(lambda: localise_offline(survey.horizontal, survey.rig.horizontal, ground=g), args.runs)
    n = len(survey.horizontal)
    print(f"scan matching, plaza {survey.duration_s:.0f} s, {n} scans x 1081 beams: {m:.2f} s = "
          f"{survey.duration_s / m:.0f}x real time ({1000 * m / n:.2f} ms/scan); ATE {100 * ate(traj):.1f} cm "
          f"against dead reckoning's {100 * ate(dr):.0f} cm")
    # The numpy fallback on the first 30 s (it is the slow path), against numba on the same scans.
    part = LaserScans(survey.horizontal.sensor, survey.horizontal.spec, survey.horizontal.stamp_ns[:1200],
                      survey.horizontal.ranges_m[:1200])
    dur_part = (part.stamp_ns[-1] - part.stamp_ns[0]) * 1e-9
    per_backend = {}
    for backend in ("numba", "numpy"):
        # the median of three: one run of a few seconds swings by 5 % on this machine
        sec, fe = timed(lambda: front_end(part, survey.rig.horizontal, settings=MatcherSettings(backend=backend),
                                          ground=g), 3)
        per_backend[backend] = (sec, fe.poses)
    diff = float(np.abs(per_backend["numba"][1] - per_backend["numpy"][1])[:, :2].max())
    print(f"front end with the ground filter, first {dur_part:.0f} s: numba {dur_part / per_backend['numba'][0]:.0f}x, "
          f"numpy fallback {dur_part / per_backend['numpy'][0]:.1f}x real time "
          f"({per_backend['numpy'][0] / per_backend['numba'][0]:.1f}x slower), poses agree to {diff:.1e} m")
    print(f"whole localisation (ground filter, loop closures, pose graph): {mf:.2f} s = "
          f"{survey.duration_s / mf:.0f}x real time, {full.closures} closures, ATE {100 * ate(full.trajectory):.1f} cm")
    # The ramp is matched twice (the second time with the whole survey's relief): the slow case.
    ramp, ramp_truth = simulate(SimOptions(scene="ramp", laps=2))
    rg = GroundInputs(ramp.inclined, ramp.rig.inclined)
    mr, r = timed(lambda: localise_offline(ramp.horizontal, ramp.rig.horizontal, ground=rg), args.runs)
    print(f"whole localisation on the ramp, two laps ({ramp.duration_s:.0f} s, {r.report['passes']} passes): {mr:.2f} s = "
          f"{ramp.duration_s / mr:.0f}x real time, {r.closures} closures, ATE {100 * ate(r.trajectory, ramp_truth.trajectory):.1f} cm")
    wide_search(survey, truth, args.runs)


def wide_search(survey, truth, runs: int) -> None:  # noqa: ANN001
    """A campus registration's window (±8 m, ±10° at 0.5°, whole 0.2 m cells): the plaza's second half
    sought on its first half's map, by branch and bound and by the brute force, in this process."""
    from navgis.process.scanmatch import kernels
    from navgis.process.scanmatch.matcher import Mapper, MatcherSettings, scan_xy, voxel_filter

    h, mount = survey.horizontal, survey.rig.horizontal
    xyz, rpy = truth.trajectory.interpolate(h.stamp_ns)
    ms = MatcherSettings()
    grid = Mapper(ms, mount.mount[:2, 3], centre=(0.0, 0.0), half_m=60.0, grow=False)
    half = len(h) // 2
    for i in range(0, half, 20):
        grid.update(scan_xy(h, mount, i, ms).astype(np.float64), np.array([xyz[i, 0], xyz[i, 1], rpy[i, 2]]))
    world = []
    for i in range(half, len(h), 40):
        q, c, s = scan_xy(h, mount, i, ms), np.cos(rpy[i, 2]), np.sin(rpy[i, 2])
        world.append(np.column_stack([xyz[i, 0] + c * q[:, 0] - s * q[:, 1], xyz[i, 1] + s * q[:, 0] + c * q[:, 1]]))
    pts = np.concatenate(world)
    centre = pts.mean(axis=0)
    rel = voxel_filter(pts - centre, 0.1)
    lv = grid.levels[0]
    args = (lv.prob, lv.ox, lv.oy, lv.res, rel, float(centre[0]) + 1.3, float(centre[1]) - 2.1, 0.05, 8.0, lv.res,
            np.radians(10.0), np.radians(0.5))
    kernels.correlative_search(*args)   # compile
    kernels.brute_force_search(*args)
    fast, a = timed(lambda: kernels.correlative_search(*args), runs)
    slow, b = timed(lambda: kernels.brute_force_search(*args), runs)
    print(f"wide correlative search ({len(rel)} points, +-8 m, +-10 deg on {lv.res:g} m cells): branch and bound "
          f"{1000 * fast:.0f} ms, brute force {1000 * slow:.0f} ms ({slow / fast:.0f}x); same pose: {a == b}, "
          f"{100 * np.hypot(a[0] - centre[0], a[1] - centre[1]):.0f} cm from the truth")


if __name__ == "__main__":
    main()
