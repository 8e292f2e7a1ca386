"""Localisation on the Intel Research Lab log (CARMEN, raw odometry) against its corrected trajectory.

    python tests/benchmarks/eval_intel.py [--scans N] [--pictures DIR]

ATE after a least-squares SE(2) alignment, for odometry alone, the front end, and the pose graph
with loop closures; with --pictures, the map drawn from each trajectory and from the reference.
"""

from __future__ import annotations

import argparse
import gzip
import time
from pathlib import Path

import numpy as np

from navgis.evaluate import se2_ate

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "carmen"


def read_reference(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """FLASER poses of the corrected log: (timestamps s, (n, 3) x y theta)."""
    t, p = [], []
    with gzip.open(path, "rt") as f:
        for line in f:
            if line.startswith("FLASER"):
                tok = line.split()
                n = int(tok[1])
                x, y, th = (float(v) for v in tok[2 + n:5 + n])
                t.append(float(tok[-1]))
                p.append((x, y, th))
    return np.asarray(t), np.asarray(p)


def read_scan_log_times(path: Path) -> np.ndarray:
    """The logger timestamp (the last field) of every FLASER line of the raw log, in file order."""
    import bz2

    with bz2.open(path, "rt") as f:
        return np.asarray([float(line.rsplit(None, 1)[-1]) for line in f if line.startswith("FLASER")])


def draw(scans, mount, poses: np.ndarray, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from navgis.process.scanmatch.matcher import Mapper, MatcherSettings, scan_xy

    m = Mapper(MatcherSettings(resolutions_m=(0.05,)), mount.mount[:2, 3])
    for i in range(0, len(poses)):
        m.update(scan_xy(scans, mount, i), poses[i])
    g = m.levels[0]
    fig, ax = plt.subplots(figsize=(7, 7), dpi=110)
    ax.imshow(1.0 - g.prob, cmap="gray", origin="lower", vmin=0, vmax=1,
              extent=(g.ox, g.ox + g.prob.shape[1] * g.res, g.oy, g.oy + g.prob.shape[0] * g.res))
    ax.plot(poses[:, 0], poses[:, 1], lw=0.5, color="tab:red")
    ax.set_title(title, fontsize=9)
    ax.set_xlim(poses[:, 0].min() - 5, poses[:, 0].max() + 5)
    ax.set_ylim(poses[:, 1].min() - 5, poses[:, 1].max() + 5)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def evaluate(data: Path = DATA, n_scans: int = 0) -> tuple[list[tuple[str, np.ndarray, float, str]], np.ndarray, np.ndarray,
                                                              object, object, float]:
    """Raw odometry, then localisation without and with loop closures, on the Intel log.

    Returns (rows of (name, (n, 3) poses, seconds, note), the scan index of each reference pose,
    the reference poses, the scans, their mount, the log's duration in s)."""
    from navgis.formats.carmen import read_carmen
    from navgis.process.dead_reckoning import from_pose_odometry
    from navgis.process.scanmatch.matcher import MatcherSettings
    from navgis.process.scanmatch.offline import OfflineSettings, localise_offline

    survey = read_carmen(data / "intel.clf.bz2")
    scans, mount = survey.horizontal, survey.rig.horizontal
    if n_scans:
        from navgis.model import LaserScans

        scans = LaserScans(scans.sensor, scans.spec, scans.stamp_ns[:n_scans], scans.ranges_m[:n_scans])
    odo = from_pose_odometry(survey.pose_odometry, 40.0, int(scans.stamp_ns[0]), int(scans.stamp_ns[-1]))
    ref_t, ref_p = read_reference(data / "intel-corrected.log.gz")
    # The corrected log keeps 910 of the 13,631 scans; both carry the logger's timestamp.
    log_t = read_scan_log_times(data / "intel.clf.bz2")[:len(scans)]
    keep = ref_t <= log_t[-1]
    ref_t, ref_p = ref_t[keep], ref_p[keep]
    at = np.clip(np.searchsorted(log_t, ref_t), 0, len(log_t) - 1)
    prev = np.maximum(at - 1, 0)
    at = np.where(np.abs(log_t[prev] - ref_t) < np.abs(log_t[at] - ref_t), prev, at)
    duration = (scans.stamp_ns[-1] - scans.stamp_ns[0]) * 1e-9
    # leash off: the pipeline does not hold another robot's pose odometry (pipeline.matcher_settings)
    ms = MatcherSettings(max_range_m=40.0, update_distance_m=0.2, max_correction_m=0.5, leash=False)
    rows = []
    xyz, rpy = odo.interpolate(scans.stamp_ns)
    rows.append(("raw odometry", np.column_stack([xyz[:, :2], rpy[:, 2]]), 0.0, ""))
    for name, loops in (("scan matching + odometry, no loop closure", False), ("... + loop closures (pose graph)", True)):
        t = time.perf_counter()
        r = localise_offline(scans, mount, odo, None, OfflineSettings(matcher=ms, loop_closure=loops))
        el = time.perf_counter() - t
        p = np.column_stack([r.trajectory.xyz_m[:, :2], r.trajectory.yaw_rad])
        rows.append((name, p, el, f"{r.report['loop_closures']} closures"))
    return rows, at, ref_p, scans, mount, duration


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scans", type=int, default=0, help="only the first N scans (0: all)")
    ap.add_argument("--pictures", type=Path)
    args = ap.parse_args()
    rows, at, ref, scans, mount, duration = evaluate(DATA, args.scans)
    print(f"Intel Research Lab, {len(scans)} scans, {duration:.0f} s; ATE after SE(2) alignment to intel-corrected.log")
    for name, p, el, extra in rows:
        speed = f", {el:.1f} s = {duration / el:.0f}x real time" if el else ""
        print(f"  {name}: ATE {se2_ate(p[at, :2], ref[:, :2]):.3f} m over {len(at)} reference poses{speed} {extra}")
    if args.pictures:
        args.pictures.mkdir(parents=True, exist_ok=True)
        from navgis.model import LaserScans

        ref_scans = LaserScans(scans.sensor, scans.spec, scans.stamp_ns[at], scans.ranges_m[at])
        draw(ref_scans, mount, ref, args.pictures / "intel-reference.png", "intel-corrected.log (reference)")
        draw(scans, mount, rows[-1][1], args.pictures / "intel-navgis.png", "navgis: scan matching + loop closures")
        draw(scans, mount, rows[1][1], args.pictures / "intel-navgis-no-loops.png", "navgis: no loop closure")


if __name__ == "__main__":
    main()
