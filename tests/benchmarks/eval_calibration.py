"""Self-calibration over many seeds and the three scenes: is every parameter the report calls
observable within its tolerance, and do the terrain scores after calibration equal those with the
true rig?

    python tests/benchmarks/eval_calibration.py [--seeds 0 1 2 ...] [--scenes plaza ramp open] [--duration 90]

Each run simulates a survey with the true rig, records a rig wrong by a random error within the
issue's bounds (3 deg pitch, 2 deg roll, 3 deg yaw, 5 cm, 50 ms, 0.3 m lever arm, 3 deg horizontal
yaw), calibrates, and processes the survey three times: with the true rig, the recorded (wrong) one
and the calibrated one. Prints markdown tables: per parameter how often it was observable and the
distribution (median, 90th percentile, worst) of its error when it was; the terrain scores; and the
calibration's time against the localisation's (the issue's bound: 10x).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from distributions import spread

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def one(scene: str, seed: int, duration: float, tmp: Path) -> dict:
    from navgis import pipeline
    from navgis.config import NavgisConfig
    from navgis.evaluate import evaluate
    from navgis.process.calibrate.run import calibrate
    from navgis.rig_settings import config_mount, with_rig_config
    from navgis.sim.miscalibrate import RigError, miscalibrated
    from navgis.sim.simulate import SimOptions, simulate
    from test_calibrate import ground_error_m, true_values  # the same truth as the tests

    survey, truth = simulate(SimOptions(scene=scene, seed=seed, duration_s=duration))
    err = RigError.random(np.random.default_rng(seed + 100))
    bad = miscalibrated(survey, err)
    cfg = NavgisConfig()
    t0, t1 = bad.time_span_ns()
    tic = time.perf_counter()
    trajectory = pipeline.localise(bad, cfg, t0, t1)
    t_loc = time.perf_counter() - tic
    tic = time.perf_counter()
    cal = calibrate(bad, cfg, trajectory=trajectory)
    t_cal = time.perf_counter() - tic
    truth_v = true_values(survey, err)
    params = {p.name: {"observable": p.observable, "error": p.value - truth_v[p.name], "prior_error": p.prior - truth_v[p.name],
                       "tolerance": p.tolerance} for p in cal.parameters}
    scores = {}
    for name, s, c in (("true rig", survey, cfg), ("recorded rig", bad, cfg),
                       ("calibrated", with_rig_config(bad, cal.config.rig), cal.config)):
        result = pipeline.run(s, c)
        out = tmp / f"{scene}-{seed}-{name.replace(' ', '_')}.gpkg"
        pipeline.export(result, s, [out])
        sc = evaluate(out, truth)
        scores[name] = {"phantom_m2": sc.aligned_false_obstacle_area_m2, "iou": sc.aligned_navigable_iou,
                        "recall": sc.aligned_obstacle_recall, "in_navigable": sc.aligned_obstacle_in_navigable}
    true_mount = survey.rig.inclined.mount
    ground = {"before": ground_error_m(true_mount, bad.rig.inclined.mount, survey.inclined),
              "after": ground_error_m(true_mount, config_mount(cal.config.rig, "inclined"), survey.inclined)}
    return {"scene": scene, "seed": seed, "params": params, "scores": scores, "ground_p90_m": ground,
            "t_localise_s": t_loc, "t_calibrate_s": t_cal}


def dist(values) -> str:  # noqa: ANN001
    return spread(values, ".3g", absolute=True)


def tables(runs: list[dict]) -> str:
    names = list(runs[0]["params"])
    out = ["| parameter | tolerance | observable in | error when observable (median / p90 / worst) | failures | "
           "recorded error (median) |", "|---|---|---|---|---|---|"]
    for n in names:
        rows = [r["params"][n] for r in runs]
        seen = [x for x in rows if x["observable"]]
        fails = sum(abs(x["error"]) > x["tolerance"] for x in seen)
        out.append(f"| {n} | {rows[0]['tolerance']} | {len(seen)}/{len(rows)} | {dist([x['error'] for x in seen])} | "
                   f"{fails} | {np.median(np.abs([x['prior_error'] for x in rows])):.3g} |")
    out += ["", "| rig | phantom m² (median / p90 / worst) | navigable IoU (median / p10 / worst) | obstacle recall (median) |",
            "|---|---|---|---|"]
    for rig in ("true rig", "recorded rig", "calibrated"):
        ph = [r["scores"][rig]["phantom_m2"] for r in runs]
        iou = np.asarray([r["scores"][rig]["iou"] for r in runs])
        rec = [r["scores"][rig]["recall"] for r in runs]
        out.append(f"| {rig} | {dist(ph)} | {np.median(iou):.3f} / {np.percentile(iou, 10):.3f} / {iou.min():.3f} | "
                   f"{np.nanmedian(rec):.3f} |")
    g0 = [r["ground_p90_m"]["before"] * 100 for r in runs]
    g1 = [r["ground_p90_m"]["after"] * 100 for r in runs]
    ratio = [r["t_calibrate_s"] / r["t_localise_s"] for r in runs]
    out += ["", f"Ground through the mount, 90th percentile of |height| (cm): recorded {dist(g0)}, calibrated {dist(g1)}.",
            f"Calibration time over localisation time: {dist(ratio)} (median / p90 / worst; the bound is 10)."]
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(10)))
    ap.add_argument("--scenes", nargs="+", default=["plaza", "ramp", "open"])
    ap.add_argument("--duration", type=float, default=90.0)
    ap.add_argument("--json", type=Path, default=None, help="Also write every run's numbers here.")
    a = ap.parse_args()
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in a.seeds:
            for scene in a.scenes:
                runs.append(one(scene, seed, a.duration, Path(tmp)))
                r = runs[-1]
                print(f"{scene} {seed}: observable {sum(p['observable'] for p in r['params'].values())}, "
                      f"phantom {r['scores']['recorded rig']['phantom_m2']:.1f} -> {r['scores']['calibrated']['phantom_m2']:.1f} m² "
                      f"(true rig {r['scores']['true rig']['phantom_m2']:.1f})", file=sys.stderr, flush=True)
    if a.json:
        a.json.write_text(json.dumps(runs, indent=1, default=float))
    print(tables(runs))


if __name__ == "__main__":
    main()
