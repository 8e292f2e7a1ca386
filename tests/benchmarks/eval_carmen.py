"""navgis localisation on every real CARMEN log in ../shared/data/carmen/, as `navgis localise` runs it
(the defaults), with and without loop closures.

    python tests/benchmarks/eval_carmen.py [--logs aces intel csail freiburg corridor] [--json out.json]
                                           [--pictures DIR]

- ACES: the relation error of Kümmerle et al. (2009) against aces.relations (mean absolute
  translation and rotation of each relation, with their standard deviation);
- Intel, MIT CSAIL: ATE after an SE(2) alignment against the corrected log's scan poses;
- Freiburg campus, Infinite Corridor: only corrected logs are given (clocks all zero, or negative
  then a stuck 32-bit value): the log is localised as it is and compared with its own poses.

A corrected log's stamps need not match the raw log's, so scans are matched by their ranges.
With --pictures, each log's map drawn from navgis's trajectory beside the one drawn from its
reference (for ACES, which has only relations, navgis's map alone), as DIR/carmen-<log>.png.
"""

from __future__ import annotations

import argparse
import bz2
import gzip
import json
import time
from pathlib import Path

import numpy as np

from navgis.evaluate import se2_ate

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "carmen"
LOGS = {  # name: (input log, reference, kind)
    "aces": ("aces.clf.bz2", "aces.relations", "relations"),
    "intel": ("intel.clf.bz2", "intel-corrected.log.gz", "corrected"),
    "csail": ("mit-csail.clf.bz2", "csail-corrected.log.gz", "corrected"),
    "freiburg": ("freiburg-campus-corrected.log.gz", None, "itself"),
    "corridor": ("infinite-corridor-corrected.log.gz", None, "itself"),
}


def _open(path: Path):
    return (bz2.open if path.suffix == ".bz2" else gzip.open if path.suffix == ".gz" else open)(path, "rt")


def flaser_lines(path: Path) -> tuple[list[np.ndarray], np.ndarray]:
    """Ranges and laser pose (x, y, theta) of every FLASER line, in file order."""
    ranges, poses = [], []
    with _open(path) as f:
        for line in f:
            if line.startswith("FLASER"):
                tok = line.split()
                n = int(tok[1])
                ranges.append(np.array(tok[2:2 + n], dtype=np.float64))
                poses.append([float(v) for v in tok[2 + n:5 + n]])
    return ranges, np.asarray(poses)


def _key(r: np.ndarray, max_range: float) -> bytes:
    r = np.where(np.isfinite(r) & (r < max_range - 1e-6) & (r > 0), r, -1.0)
    return np.round(r, 2).tobytes()


def match_by_ranges(scans, ref_ranges: list[np.ndarray]) -> np.ndarray:
    """For each reference scan, the index of the survey scan with the same ranges (in order; -1: none)."""
    max_range = scans.spec.range_max_m
    where: dict[bytes, list[int]] = {}
    for k, r in enumerate(scans.ranges_m.astype(np.float64)):
        where.setdefault(_key(r, max_range), []).append(k)
    out, last = [], -1
    for r in ref_ranges:
        cands = where.get(_key(r, max_range), [])
        after = [c for c in cands if c > last]
        pick = after[0] if after else (cands[0] if cands else -1)
        out.append(pick)
        if pick >= 0:
            last = pick
    return np.asarray(out)


def relation_error(stamp_ns: np.ndarray, xy: np.ndarray, yaw: np.ndarray, relations: np.ndarray) -> dict:
    """Kümmerle et al.'s metric: each relation (t1, t2, dx, dy, dyaw in the frame at t1) against the
    same relation in the trajectory; mean absolute translation (m) and rotation (deg) errors."""
    t = stamp_ns.astype(np.float64) * 1e-9
    inside = (relations[:, 0] >= t[0]) & (relations[:, 1] <= t[-1])
    rel = relations[inside]
    uy = np.unwrap(yaw)

    def at(ts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.column_stack([np.interp(ts, t, xy[:, 0]), np.interp(ts, t, xy[:, 1])]), np.interp(ts, t, uy)

    p1, y1 = at(rel[:, 0])
    p2, y2 = at(rel[:, 1])
    d = p2 - p1
    c, s = np.cos(y1), np.sin(y1)
    local = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    e_t = np.hypot(*(local - rel[:, 2:4]).T)
    e_r = np.abs((y2 - y1 - rel[:, 7] + np.pi) % (2 * np.pi) - np.pi)
    return {"relations": int(len(rel)), "trans_m": float(e_t.mean()), "trans_std_m": float(e_t.std()),
            "rot_deg": float(np.rad2deg(e_r).mean()), "rot_std_deg": float(np.rad2deg(e_r).std()),
            "trans_p90_m": float(np.percentile(e_t, 90)), "trans_max_m": float(e_t.max())}


def localise(survey, loops: bool):  # noqa: ANN001, ANN201
    from navgis import pipeline
    from navgis.config import load_config

    cfg = load_config(None, [f"localisation.loop_closure={'true' if loops else 'false'}"])
    t0, t1 = survey.time_span_ns()
    said: list[str] = []
    start = time.perf_counter()
    tr = pipeline.localise(survey, cfg, t0, t1, None, said.append)
    return tr, time.perf_counter() - start, said


def picture(name: str, scans, mount, ours: np.ndarray, ref: np.ndarray | None, path: Path) -> None:  # noqa: ANN001
    """The map drawn from navgis's poses (one per scan), beside the reference's (one per matched scan)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from navgis.process.scanmatch.matcher import Mapper, MatcherSettings, scan_xy

    panels = [("navgis (defaults)", ours, np.arange(len(ours)))]
    if ref is not None:
        panels.insert(0, ("reference (corrected log)", ref[1], ref[0]))
    span = float(np.ptp(ours[:, :2], axis=0).max())
    res = 0.05 if span < 120 else 0.1 if span < 400 else 0.2   # a campus at 5 cm is a 1 GB grid
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 6), dpi=80, squeeze=False)
    for ax, (title, poses, idx) in zip(axes[0], panels):
        m = Mapper(MatcherSettings(resolutions_m=(res,)), mount.mount[:2, 3])
        for p, i in zip(poses, idx):
            m.update(scan_xy(scans, mount, int(i)), p)
        g = m.levels[0]
        ax.imshow(1.0 - g.prob, cmap="gray", origin="lower", vmin=0, vmax=1,
                  extent=(g.ox, g.ox + g.prob.shape[1] * g.res, g.oy, g.oy + g.prob.shape[0] * g.res))
        ax.plot(poses[:, 0], poses[:, 1], lw=0.5, color="tab:red")
        ax.set_xlim(poses[:, 0].min() - 5, poses[:, 0].max() + 5)
        ax.set_ylim(poses[:, 1].min() - 5, poses[:, 1].max() + 5)
        ax.set_aspect("equal")
        ax.set_title(f"{name}: {title}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def against_reference(xyz: np.ndarray, rpy: np.ndarray, scan: np.ndarray, ref_poses: np.ndarray) -> tuple[float, float]:
    """ATE (m, after an SE(2) alignment) and yaw RMSE (deg, after the median offset) of our poses at
    scans `scan` against the reference poses there."""
    dyaw = np.unwrap(rpy[scan, 2]) - np.unwrap(ref_poses[:, 2])
    dyaw -= np.median(dyaw)
    yaw = float(np.rad2deg(np.sqrt(np.mean(((dyaw + np.pi) % (2 * np.pi) - np.pi) ** 2))))
    return se2_ate(xyz[scan, :2], ref_poses[:, :2]), yaw


def evaluate_log(name: str, data: Path = DATA, pictures: Path | None = None) -> list[dict]:
    from navgis.formats.carmen import read_carmen

    log, ref, kind = LOGS[name]
    survey = read_carmen(data / log)
    scans = survey.horizontal
    duration = (scans.stamp_ns[-1] - scans.stamp_ns[0]) * 1e-9
    rows = []
    if kind == "relations":
        relations = np.loadtxt(data / ref)
    else:
        ref_ranges, ref_poses = flaser_lines(data / (ref or log))
        at = match_by_ranges(scans, ref_ranges)
        ok = at >= 0
    candidates = [("raw odometry", None)] if survey.pose_odometry is not None else []
    candidates += [("navgis, no loop closure", False), ("navgis (defaults)", True)]
    for label, loops in candidates:
        if loops is None:
            from navgis.process.dead_reckoning import from_pose_odometry

            tr = from_pose_odometry(survey.pose_odometry, 40.0, *survey.time_span_ns())
            seconds, said = 0.0, []
        else:
            tr, seconds, said = localise(survey, loops)
        if len(tr) == len(scans) and np.array_equal(tr.stamp_ns, scans.stamp_ns):
            xyz, rpy = tr.xyz_m, tr.rpy_rad   # a pose per scan: by index, as scans can share a stamp
        else:
            xyz, rpy = tr.interpolate(scans.stamp_ns)
        row = {"log": name, "method": label, "seconds": seconds, "duration_s": duration,
               "warnings": list(survey.provenance.get("warnings", [])) + said}
        if kind == "relations":
            row.update(relation_error(scans.stamp_ns, xyz[:, :2], rpy[:, 2], relations))
        else:
            row["ate_m"], row["yaw_rmse_deg"] = against_reference(xyz, rpy, at[ok], ref_poses[ok])
            row["matched"] = f"{int(ok.sum())} of {len(at)}"
        rows.append(row)
    if pictures is not None:
        ours = np.column_stack([xyz[:, :2], rpy[:, 2]])
        ref_map = None if kind == "relations" else (at[ok], ref_poses[ok])
        picture(name, scans, survey.rig.horizontal, ours, ref_map, pictures / f"carmen-{name}.png")
    return rows


def fmt(row: dict) -> str:
    speed = f"{row['seconds']:.1f} s ({row['duration_s'] / row['seconds']:.0f}x)" if row["seconds"] else "-"
    if "trans_m" in row:
        score = (f"relations {row['trans_m']:.3f} ± {row['trans_std_m']:.3f} m, {row['rot_deg']:.2f} ± "
                 f"{row['rot_std_deg']:.2f}°, p90 {row['trans_p90_m']:.3f} m, worst {row['trans_max_m']:.2f} m")
    else:
        score = f"ATE {row['ate_m']:.3f} m, yaw RMSE {row['yaw_rmse_deg']:.2f}° ({row['matched']} scans matched)"
    return f"{row['log']:<9} {row['method']:<26} {score}; {speed}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--logs", nargs="*", default=list(LOGS), choices=list(LOGS))
    ap.add_argument("--json", type=Path)
    ap.add_argument("--pictures", type=Path)
    args = ap.parse_args()
    if args.pictures:
        args.pictures.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in args.logs:
        for row in evaluate_log(name, pictures=args.pictures):
            print(fmt(row), flush=True)
            rows.append(row)
        for w in rows[-1]["warnings"]:
            print(f"          read: {w}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
