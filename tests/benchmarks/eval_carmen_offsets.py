"""The real CARMEN logs localised from several start offsets: a distribution, not one run.

    python tests/benchmarks/eval_carmen_offsets.py [--logs aces intel csail] [--offsets 0 1 3 ...]
                                                   [--set key=value ...] [--jobs 2]

The front end is chaotic: one changed float, or one scan less at the start, can turn a drive. So
each log is localised as `navgis localise` does (the defaults, loop closures on) with its first K
scans left out, for each K, and the scores (ACES: Kümmerle et al.'s relation error; Intel and MIT
CSAIL: ATE and yaw RMSE against the corrected log) are given per offset and as median and worst.
A change is judged on these, never on the single run `eval_carmen.py` prints.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

OFFSETS = (0, 1, 3, 5, 7, 9, 11, 13, 16, 19, 23, 29)


def score(job: tuple[str, int, list[str]]) -> tuple[str, int, float, float]:
    """(log, offset, metres, degrees): the relation or ATE error and the rotation or yaw RMSE."""
    import eval_carmen as ec

    from navgis import pipeline
    from navgis.config import load_config
    from navgis.formats.carmen import read_carmen

    name, k, sets = job
    log, ref, kind = ec.LOGS[name]
    survey = read_carmen(ec.DATA / log)
    scans = survey.horizontal
    inten = None if scans.intensities is None else scans.intensities[k:]
    sub = replace(survey, horizontal=replace(scans, stamp_ns=scans.stamp_ns[k:], ranges_m=scans.ranges_m[k:],
                                             intensities=inten))
    tr = pipeline.localise(sub, load_config(None, sets), *sub.time_span_ns())
    xyz, rpy = np.zeros((len(scans), 3)), np.zeros((len(scans), 3))
    if len(tr) == len(scans) - k and np.array_equal(tr.stamp_ns, scans.stamp_ns[k:]):
        xyz[k:], rpy[k:] = tr.xyz_m, tr.rpy_rad   # a pose per scan: by index, as scans can share a stamp
    else:
        xyz[k:], rpy[k:] = tr.interpolate(scans.stamp_ns[k:])
    if kind == "relations":
        r = ec.relation_error(scans.stamp_ns[k:], xyz[k:, :2], rpy[k:, 2], np.loadtxt(ec.DATA / ref))
        return name, k, r["trans_m"], r["rot_deg"]
    ref_ranges, ref_poses = ec.flaser_lines(ec.DATA / ref)
    at = ec.match_by_ranges(scans, ref_ranges)
    ok = at >= k
    return (name, k, *ec.against_reference(xyz, rpy, at[ok], ref_poses[ok]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--logs", nargs="+", default=["aces", "intel", "csail"], choices=["aces", "intel", "csail"])
    ap.add_argument("--offsets", type=int, nargs="+", default=list(OFFSETS))
    ap.add_argument("--set", dest="sets", action="append", default=[], help="a config key=value, as the CLI's --set")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    jobs = [(name, k, a.sets) for name in a.logs for k in a.offsets]
    with get_context("spawn").Pool(a.jobs) as pool:
        rows = pool.map(score, jobs, chunksize=1)
    print("| log | median | worst | per offset |\n|---|---|---|---|")
    for name in a.logs:
        r = np.array([(m, d) for n, _, m, d in rows if n == name])
        per = " ".join(f"{m:.3f}/{d:.2f}" for m, d in r)
        print(f"| {name} | {np.median(r[:, 0]):.3f} m, {np.median(r[:, 1]):.2f}° | {r[:, 0].max():.3f} m, "
              f"{r[:, 1].max():.2f}° | {per} |")


if __name__ == "__main__":
    main()
