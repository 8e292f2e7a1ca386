"""Three drives of one place on different days fused into one map (navgis/campus.py), over seeds of
every named scene: the second drive starts from the loop's other end and goes the other way, with
the scene changed before it (an object moved or removed, a box added); the third, a week on,
starts a quarter of the way round and sees the scene as the second left it.

    python tests/benchmarks/eval_campus.py [--seeds 4] [--duration 70]

Per campus: inter-survey alignment (worst later drive against the reference: RMS over the first
drive's path of how differently the two placements draw the same true point, m), absolute placement
of the campus and of each drive by its own GPS (RMS of the same, m), changes found of the true ones and
false ones, obstacles doubled by fusion (beyond the newest drive's own map), obstacle recall of the
newest scene, build time and its real-time factor. Distributions: median / p90 / worst.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
from distributions import spread

from navgis.campus import SurveyInput, build_campus, in_frame
from navgis.config import NavgisConfig
from navgis.evaluate import placement_error, placement_shift
from navgis.geometry.georef import geometry_to_local, geometry_to_lonlat, local_to_lonlat, lonlat_to_local
from navgis.sim.simulate import SimOptions, simulate

SCENE_CHANGES = {
    "plaza": (("move bench1 0,-2.5", "add newbox 20,-2 0.8,0.8 0.6"), {"moved": "bench1", "added": "newbox"}),
    "ramp": (("move bench 4,0", "add newbox 20,0.25 0.8,0.8 0.6"), {"moved": "bench", "added": "newbox"}),
    "open": (("remove sculpture", "add newbox 24,0 0.8,0.8 0.6"), {"removed": "sculpture", "added": "newbox"}),
}


def campus_case(scene: str, seed: int, duration: float) -> dict:
    changes, names = SCENE_CHANGES[scene]
    drives = [SimOptions(scene=scene, seed=seed, duration_s=duration),
              SimOptions(scene=scene, seed=seed + 100, duration_s=duration, days_later=3, start_fraction=0.5,
                         reverse=True, changes=changes),
              SimOptions(scene=scene, seed=seed + 200, duration_s=duration, days_later=7, start_fraction=0.25,
                         changes=changes)]
    sims = [simulate(o) for o in drives]
    t = time.perf_counter()
    campus = build_campus([SurveyInput(f"d{k}", NavgisConfig(), survey=s) for k, (s, _) in enumerate(sims)])
    took = time.perf_counter() - t
    truths = [tr for _, tr in sims]
    g = campus.georef
    # every error as where a placement draws the true points of the first drive's path, minus where they are
    at = lonlat_to_local(local_to_lonlat(truths[0].trajectory.xyz_m[::50, :2], truths[0].georef), g)
    shift = [placement_shift(at, placement_error(p.run.trajectory, p.georef, truths[k], g))
             for k, p in enumerate(campus.surveys)]
    rms = lambda d: float(np.sqrt(np.mean(np.sum(d ** 2, axis=1))))  # noqa: E731
    align = max(rms(shift[k] - shift[0]) for k in range(1, len(shift)))
    own = [rms(placement_shift(at, placement_error(p.run.trajectory, p.own_georef, truths[k], g)))
           for k, p in enumerate(campus.surveys)]
    campus_abs = rms(shift[0])

    def here(poly, truth):  # a truth footprint in the first drive's local frame (the truth of `ref`)
        return geometry_to_local(geometry_to_lonlat(poly, truth.georef), truths[0].georef)

    def footprint(truth, name):
        return here(next(o.polygon for o in truth.obstacles if o.name == name), truth)

    expected = []   # (change, polygon): between the first drive and the second
    if "moved" in names:
        expected += [("disappeared", footprint(truths[0], names["moved"])), ("appeared", footprint(truths[1], names["moved"]))]
    if "removed" in names:
        expected.append(("disappeared", footprint(truths[0], names["removed"])))
    expected.append(("appeared", footprint(truths[1], names["added"])))
    ref = campus.surveys[0].georef   # the first drive's estimated local frame is its truth's, to its drift

    def back(geom):  # a fused geometry (campus frame) in that frame
        return geometry_to_local(geometry_to_lonlat(geom, g), ref)

    got = [replace(c, polygon=back(c.polygon)) for c in campus.fused.changes]
    # found with the right dates: last seen as it was by the first drive, seen changed by a later one (the
    # second, or the third when the second did not look there)
    found = sum(any(c.change == kind and c.polygon.intersects(poly) and c.before == 0 and c.after >= 1 for c in got)
                for kind, poly in expected)
    false = sum(not any(c.change == kind and c.polygon.intersects(poly) for kind, poly in expected) for c in got)
    fused = [back(o.polygon) for o in campus.fused.layers.obstacles]
    newest = in_frame(campus.surveys[-1].run.layers, campus.surveys[-1].georef, ref).obstacles
    seen = doubled = own_doubled = hit = 0
    for o in truths[-1].obstacles:
        if not o.observed or o.kind != "positive":
            continue
        poly = here(o.polygon, truths[-1]).buffer(0.15)
        n = sum(p.intersects(poly) for p in fused)
        seen += 1
        hit += n > 0
        doubled += n > 1
        own_doubled += sum(ob.polygon.intersects(poly) for ob in newest) > 1
    length = sum(float(s.time_span_ns()[1] - s.time_span_ns()[0]) * 1e-9 for s, _ in sims)
    return {"align": align, "campus_abs": campus_abs, "own_abs": float(np.median(own)),
            "found": found, "expected": len(expected), "false": false, "doubled": max(0, doubled - own_doubled) / max(seen, 1),
            "recall": hit / max(seen, 1), "seconds": took, "rtf": length / took}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--duration", type=float, default=70.0)
    args = ap.parse_args()
    print("| scene | campuses | alignment (m) | campus placement (m) | each drive's own GPS (m) | changes found | "
          "false changes | doubled by fusion | obstacle recall | build (s) | real time × |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for scene in SCENE_CHANGES:
        rows = [campus_case(scene, k, args.duration) for k in range(args.seeds)]
        found, expected = sum(r["found"] for r in rows), sum(r["expected"] for r in rows)
        print(f"| {scene} | {len(rows)} | {spread([r['align'] for r in rows], '.3f')} | "
              f"{spread([r['campus_abs'] for r in rows], '.2f')} | {spread([r['own_abs'] for r in rows], '.2f')} | "
              f"{found}/{expected} | {sum(r['false'] for r in rows)} | {spread([r['doubled'] for r in rows], '.3f')} | "
              f"{spread([r['recall'] for r in rows], '.3f', higher_better=True)} | {spread([r['seconds'] for r in rows], '.1f')} | "
              f"{spread([r['rtf'] for r in rows], '.0f', higher_better=True)} |", flush=True)


if __name__ == "__main__":
    main()
