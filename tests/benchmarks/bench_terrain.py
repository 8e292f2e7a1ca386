"""Terrain stage against open3d on the same clouds, in the same run.

    python tests/benchmarks/bench_terrain.py [--runs 3]

- Ground segmentation: navgis's grid (progressive grey opening) against open3d's
  `segment_plane` (the thesis's single RANSAC plane) on the simulated plaza cloud (462k points)
  and on autzen_trim.laz (real airborne LiDAR, ASPRS class 2 = ground): time and, on autzen,
  ground precision / recall / F1.
- Obstacle clustering: navgis's 8-connected grid components against open3d's `cluster_dbscan`
  on the same obstacle points: time, and agreement (adjusted Rand index) between the two.
- The whole terrain stage (labels, transient removal, missing ground, unreachable levels), points
  per second on one core; and the unreachable levels' pass against the labels alone.
Medians of `--runs`, after a warm-up (numba compiles once).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core for open3d too, as for navgis

SHARED = Path(__file__).resolve().parents[3] / "shared" / "data"


def _median_time(fn, runs: int) -> tuple[float, object]:
    fn()
    times, out = [], None
    for _ in range(runs):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def _prf(pred, truth) -> dict[str, float]:
    tp = float((pred & truth).sum())
    p, r = tp / max(pred.sum(), 1), tp / max(truth.sum(), 1)
    return {"precision": round(p, 3), "recall": round(r, 3), "f1": round(2 * p * r / max(p + r, 1e-12), 3)}


def _ari(a, b) -> float:
    """Adjusted Rand index of two labelings (written out: scikit-learn is not a dependency)."""
    import numpy as np
    from scipy.special import comb

    _, ai = np.unique(a, return_inverse=True)
    _, bi = np.unique(b, return_inverse=True)
    table = np.zeros((ai.max() + 1, bi.max() + 1), dtype=np.int64)
    np.add.at(table, (ai, bi), 1)
    s = comb(table, 2).sum()
    sa, sb = comb(table.sum(1), 2).sum(), comb(table.sum(0), 2).sum()
    expected = sa * sb / comb(len(a), 2)
    return float((s - expected) / (0.5 * (sa + sb) - expected))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    import numpy as np
    import open3d as o3d

    from navgis import pipeline
    from navgis.config import load_config
    from navgis.formats.pointcloud import read_cloud
    from navgis.geometry.polygons import cluster_points
    from navgis.model import TerrainClass
    from navgis.process.accumulate import accumulate
    from navgis.process.terrain_grid import label_grid
    from navgis.sim.simulate import SimOptions, simulate

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    report: dict[str, object] = {}
    survey, truth = simulate(SimOptions(scene="plaza", seed=0))
    cfg = load_config(None, ["terrain.method=grid"])
    cloud = accumulate(survey.inclined, survey.rig.inclined, truth.trajectory, 0.1, 5.6)
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(cloud.xyz_m.astype(np.float64))
    t_grid, labels = _median_time(lambda: label_grid(cloud, 0.15, 15.0), args.runs)
    t_o3d, _ = _median_time(lambda: pc.segment_plane(0.05, 3, 1000), args.runs)
    report["ground_sim_plaza"] = {"points": len(cloud), "navgis_grid_s": round(t_grid, 4), "open3d_segment_plane_s": round(t_o3d, 4),
                                  "speedup": round(t_o3d / t_grid, 1)}
    from navgis.process.missing_ground import add_missing_ground
    from navgis.process.reachable_levels import unreachable_levels

    def whole_stage():
        lab = pipeline.without_transients(cloud, label_grid(cloud, 0.15, 15.0), survey, truth.trajectory, cfg)
        c, lab = add_missing_ground(cloud, lab, survey.inclined, survey.rig.inclined, truth.trajectory, 15.0, 0.15)
        return unreachable_levels(c, lab, truth.trajectory, 0.15)

    t_all, _ = _median_time(whole_stage, args.runs)
    t_reach, _ = _median_time(lambda: unreachable_levels(cloud, labels, truth.trajectory, 0.15), args.runs)
    report["terrain_stage_points_per_s"] = {"labels_only": round(len(cloud) / t_grid),
                                            "labels_transients_missing_ground_levels": round(len(cloud) / t_all)}
    report["unreachable_levels"] = {"s": round(t_reach, 4), "of_labels": round(t_reach / t_grid, 2)}
    obstacle = cloud.xyz_m[labels.labels == TerrainClass.OBSTACLE].astype(np.float64)
    t_ours, (ours, n_ours) = _median_time(lambda: cluster_points(obstacle[:, :2], cfg.polygons.cluster_cell_m), args.runs)
    po = o3d.geometry.PointCloud()
    po.points = o3d.utility.Vector3dVector(np.column_stack([obstacle[:, :2], np.zeros(len(obstacle))]))
    eps = cfg.polygons.cluster_cell_m * 1.5
    t_db, db = _median_time(lambda: np.asarray(po.cluster_dbscan(eps=eps, min_points=1)), args.runs)
    report["clustering_sim_plaza"] = {"points": len(obstacle), "navgis_grid_components_s": round(t_ours, 5),
                                      "open3d_cluster_dbscan_s": round(t_db, 4), "speedup": round(t_db / t_ours, 1),
                                      "clusters": {"navgis": int(n_ours), "dbscan": int(db.max() + 1)},
                                      "adjusted_rand_index": round(_ari(ours, db), 4)}
    laz = SHARED / "las" / "autzen_trim.laz"
    if laz.exists():
        c = read_cloud(laz)
        gt = c.classification == 2
        t_g, lab = _median_time(lambda: label_grid(c.cloud, 0.3, 90.0, 1.0, (2.0, 4.0, 8.0, 16.0, 32.0)), args.runs)
        pa = o3d.geometry.PointCloud()
        pa.points = o3d.utility.Vector3dVector(c.cloud.xyz_m.astype(np.float64))
        row = {"points": len(c.cloud), "navgis_grid": {**_prf(lab.labels == TerrainClass.GROUND, gt), "s": round(t_g, 4)}}
        for d in (0.15, 1.0):
            t_p, (_, inl) = _median_time(lambda d=d: pa.segment_plane(d, 3, 1000), args.runs)
            pred = np.zeros(len(c.cloud), bool)
            pred[inl] = True
            row[f"open3d_plane_{d}m"] = {**_prf(pred, gt), "s": round(t_p, 4)}
        report["ground_autzen"] = row
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
