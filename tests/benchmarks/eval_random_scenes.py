"""Terrain scores over random campus patches (and the three named scenes): distributions, not a best run.

    python tests/benchmarks/eval_random_scenes.py [--scenes 30] [--named-seeds 1,2,3] [--readme] [--json out.json]
                                                  [--diagnose]

Each random patch (`random-SEED`, navgis/sim/generator.py) is simulated with the real Hokuyos' ways
on (mixed pixels, glass, dark paint, foliage, range-dependent noise) and scored twice with
navgis's defaults: the terrain stages alone on the true trajectory and georeference, and end to
end (localisation and GPS included; every score after the trajectory's SE(2) alignment, as the
issue asks for the obstacle area: as placed, the GPS receiver's bias would count real obstacles
moved into where people walked as people's phantoms). The named scenes run at the seed after the
patches' and at `--named-seeds` too: a seed moves their people and the car's path, and open at
seed 1 drew 37 % of its true obstacle area navigable where its own seed drew none. Prints a markdown table of each score's median, 90th percentile and worst,
draws them (resources/random-scenes.png), and with --readme writes both into the README.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from distributions import readme_block  # noqa: E402

# score, better when (higher / lower), the goal at the 90th percentile
GOALS = {"obstacle recall": ("higher", 0.95), "obstacle area in navigable": ("lower", 0.01),
         "phantom m² per 1000 m²": ("lower", 1.0), "negative recall": ("higher", 0.95),
         "navigable IoU": ("higher", 0.93), "people phantom m² per person": ("lower", 0.2)}
# Not the issue's: its IoU's truth holds ground the car cannot get to (behind a kerb it cannot climb,
# a screen it cannot pass), which navgis does not export as navigable. Reported beside it.
EXTRA = {"navigable IoU, reachable ground": ("higher", 0.93)}


def scores_of(sc, truth, people: int) -> dict[str, float]:
    observed = max(truth.observed.area, 1e-9)
    people = max(people, 1)
    return {"obstacle recall": sc.aligned_obstacle_recall, "obstacle area in navigable": sc.aligned_obstacle_in_navigable,
            "phantom m² per 1000 m²": 1000.0 * sc.aligned_false_obstacle_area_m2 / observed,
            "negative recall": sc.aligned_negative_recall, "navigable IoU": sc.aligned_navigable_iou,
            "people phantom m² per person": sc.aligned_phantom_people_area_m2 / people,
            "navigable IoU, reachable ground": sc.aligned_reachable_iou}


def breakdown(gpkg: Path, truth) -> dict:
    """What makes a survey's scores (terrain alone is where to look): each true obstacle drawn
    navigable (m² of it, largest first) and each phantom piece (m², where, the nearest true obstacle
    and how far), as the scores count them."""
    import shapely

    from navgis.evaluate import MATCH_TOLERANCE_M, _read_layer
    from navgis.geometry.georef import geometry_to_local
    from navgis.geometry.raster import overlay

    def layer(name: str):
        geoms, _ = _read_layer(gpkg, name)
        return shapely.union_all([geometry_to_local(g, truth.georef) for g in geoms]) if len(geoms) else shapely.Polygon()

    nav, pred, obs = layer("navigable"), layer("obstacles"), truth.observed
    inside = [(round(a, 3), o.name) for o in truth.obstacles
              if (a := overlay("intersection", overlay("intersection", o.polygon, obs), nav).area) >= 0.01]
    true_ob = overlay("intersection", shapely.union_all([o.polygon for o in truth.obstacles]), obs)
    rest = overlay("difference", obs, overlay("union", truth.navigable, true_ob))
    steep = [g.buffer(MATCH_TOLERANCE_M) for g in getattr(rest, "geoms", [rest]) if g.area > 0.01]
    false = overlay("difference", pred, shapely.union_all([o.polygon.buffer(MATCH_TOLERANCE_M)
                                                           for o in truth.obstacles] + steep))
    pieces = []
    for g in getattr(false, "geoms", [false]):
        if g.area >= 0.05:
            c = g.centroid
            d, name = min((o.polygon.distance(c), o.name) for o in truth.obstacles)
            pieces.append((round(g.area, 2), round(c.x, 1), round(c.y, 1), name, round(d, 2)))
    return {"obstacles drawn navigable": sorted(inside, reverse=True)[:8], "phantom pieces": sorted(pieces, reverse=True)[:8]}


def one(scene: str, seed: int, tmp: Path, diagnose: bool = False) -> dict:
    from navgis import pipeline
    from navgis.config import NavgisConfig
    from navgis.evaluate import evaluate
    from navgis.sim.scene import scene_named
    from navgis.sim.simulate import SimOptions, simulate

    random = scene.startswith("random-")
    people = len(scene_named(scene).people)
    survey, truth = simulate(SimOptions(scene=scene, seed=seed, sensor_effects=random))
    cfg = NavgisConfig()
    out = {"scene": scene, "seed": seed, "description": survey.provenance.get("scene_description", ""), "people": people}
    cloud, labels, layers = pipeline.map_terrain(survey, truth.trajectory, cfg)
    alone = pipeline.Result(truth.trajectory, cloud, labels, layers, truth.georef, cfg, "truth")
    pipeline.export(alone, survey, [tmp / f"{scene}-alone.gpkg"])
    out["terrain alone"] = scores_of(evaluate(tmp / f"{scene}-alone.gpkg", truth), truth, people)
    if diagnose:
        out["terrain alone, what makes it"] = breakdown(tmp / f"{scene}-alone.gpkg", truth)
        print(f"{scene} (seed {seed}), terrain alone: {out['terrain alone, what makes it']}", file=sys.stderr, flush=True)
    result = pipeline.run(survey, cfg)
    pipeline.export(result, survey, [tmp / f"{scene}-e2e.gpkg"])
    out["end to end"] = scores_of(evaluate(tmp / f"{scene}-e2e.gpkg", truth), truth, people)
    return out


def _dist(values: list[float], better: str) -> tuple[float, float, float]:
    a = np.asarray([v for v in values if v is not None and np.isfinite(v)], dtype=np.float64)
    if not len(a):
        return (np.nan, np.nan, np.nan)
    if better == "higher":  # the 90th percentile of a score that should be high is its 10th from the top
        return float(np.median(a)), float(np.percentile(a, 10)), float(a.min())
    return float(np.median(a)), float(np.percentile(a, 90)), float(a.max())


def table(runs: list[dict]) -> str:
    n_random = sum(r["scene"].startswith("random-") for r in runs)
    named = len(runs) - n_random
    lines = [f"Over {n_random} random patches and the three named scenes"
             + (f" at {named // 3} seeds each" if named > 3 else "") + f" ({len(runs)} surveys): median / 90th percentile "
             "(the 10th for scores that should be high) / worst.", "",
             "| score | goal (90th pct) | terrain alone | end to end | met end to end |", "|---|---|---|---|---|"]
    for name, (better, goal) in (GOALS | EXTRA).items():
        if name not in runs[0]["end to end"]:   # a run saved before the score existed
            continue
        cells = []
        for mode in ("terrain alone", "end to end"):
            med, p90, worst = _dist([r[mode][name] for r in runs], better)
            cells.append(f"{med:.3g} / {p90:.3g} / {worst:.3g}")
        _, p90, _ = _dist([r["end to end"][name] for r in runs], better)
        met = (p90 >= goal) if better == "higher" else (p90 <= goal)
        lines.append(f"| {name} | {'≥' if better == 'higher' else '≤'} {goal} | {cells[0]} | {cells[1]} | {'yes' if met else 'no'} |")
    return "\n".join(lines)


def plot(runs: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(GOALS), figsize=(17, 3.6))
    for ax, (name, (better, goal)) in zip(axes, GOALS.items()):
        data = [[r[m][name] for r in runs if r[m][name] is not None and np.isfinite(r[m][name])]
                for m in ("terrain alone", "end to end")]
        ax.boxplot(data, whis=(10, 90) if better == "higher" else (10, 90), showfliers=True)
        ax.set_xticks([1, 2], ["terrain", "end to end"])
        ax.axhline(goal, color="#c44e52", lw=1, ls="--")
        ax.set_title(name, fontsize=9)
    fig.suptitle(f"navgis defaults over {len(runs)} surveys (random patches with sensor effects, and the named scenes); "
                 "red: the goal at the 90th percentile", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=30, help="How many random patches (random-0 ...).")
    ap.add_argument("--named-seeds", default="1,2,3",
                    help="More seeds of the named scenes (comma-separated; empty: only the seed after the patches').")
    ap.add_argument("--readme", action="store_true", help="Write the table and the plot into the README.")
    ap.add_argument("--json", type=Path, default=None, help="Also write every survey's scores here.")
    ap.add_argument("--from-json", type=Path, default=None, help="Tabulate (and draw) a run saved with --json.")
    ap.add_argument("--diagnose", action="store_true",
                    help="Also list, terrain alone, each survey's true obstacles drawn navigable and its phantom pieces.")
    a = ap.parse_args()
    named = ["plaza", "ramp", "open"]
    surveys = [(f"random-{k}", k) for k in range(a.scenes)] + [(n, a.scenes + k) for k, n in enumerate(named)]
    surveys += [(n, int(seed)) for seed in a.named_seeds.split(",") if seed.strip() for n in named]
    runs = json.loads(a.from_json.read_text()) if a.from_json else []
    with tempfile.TemporaryDirectory() as tmp:
        for scene, seed in surveys if not a.from_json else []:
            runs.append(one(scene, seed, Path(tmp), a.diagnose))
            e = runs[-1]["end to end"]
            print(f"{scene} (seed {seed}): recall {e['obstacle recall']:.2f}, phantom {e['phantom m² per 1000 m²']:.2f}/1000 m², "
                  f"IoU {e['navigable IoU']:.3f}", file=sys.stderr, flush=True)
    if a.json:
        a.json.write_text(json.dumps(runs, indent=1, default=float))
    text = table(runs)
    print(text)
    if a.readme:
        plot(runs, REPO / "resources" / "random-scenes.png")
        readme_block(REPO / "README.md", "random-scenes",
                     f"{text}\n\n![terrain scores over random patches](resources/random-scenes.png)")


if __name__ == "__main__":
    main()
