"""The simulated campus (`campus-SEED`, 680 x 425 m) surveyed block by block on successive days, then one
block again from its other end with a bench moved and a box added, all built into one map as
`navgis export --project` builds it (worker processes, a working folder).

    python tests/benchmarks/eval_campus_scene.py [--seed 0] [--surveys 8] [--cache DIR] [--jobs 2]

Scores, each against the simulator's truth:
- overlap alignment: where two surveys drove the same walkway, how far apart their placements draw
  the same true place (RMS over the shared path, per pair; median / p90 / worst over pairs);
- placement: where the campus draws each survey's true path minus where it was (RMS per survey);
  the same once the whole campus is carried by its one best rigid motion (how far the map bends);
  how far all the surveys' own GPS is off on average (what GPS alone could place a campus that
  does not bend to); and each survey placed by its own GPS;
- obstacle recall: each obstacle as the newest survey that looked at it saw it (5 inclined returns,
  found within 0.25 m: as `navgis evaluate` scores one survey), found in the fused map after the one
  rigid motion that best puts all the drawn paths on the true ones (the map's consistency, not its
  georeference), and in that survey's own map after its own best rigid motion (what fusion starts
  from); then the same counted strictly (one return, within 0.15 m); doubled: drawn more than once
  where that survey's own map draws it once;
- changes: every parked car that came or went between two surveys that both saw its place, and the
  revisit's moved bench and new box, found in `changes` with the surveys before and after;
- build time, real-time factor, peak memory of the process tree.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

sys.path.insert(0, str(Path(__file__).parent))
from bench_campus_scale import PeakMemory  # noqa: E402
from distributions import spread  # noqa: E402

from navgis.campus import SurveyInput, build_campus, in_frame  # noqa: E402
from navgis.config import NavgisConfig  # noqa: E402
from navgis.evaluate import MATCH_TOLERANCE_M, MIN_HITS_OBSERVED  # noqa: E402
from navgis.formats.campus_store import CampusStore  # noqa: E402
from navgis.formats.survey_mcap import write_survey  # noqa: E402
from navgis.geometry.georef import geometry_to_local, geometry_to_lonlat, local_to_lonlat, lonlat_to_local  # noqa: E402
from navgis.sim.scene import scene_named  # noqa: E402
from navgis.sim.simulate import SimOptions, simulate  # noqa: E402
from navgis.sim.truth import SimTruth  # noqa: E402

# A survey saw a place empty when it saw this much of the footprint: a drive along a row of parking bays
# sees the near half of an empty one (0.50-0.51 of it on campus seeds 0 and 1), so 0.5 split those drives
# by noise, while one that saw the ground where the car's near side stands has seen it gone.
SAW_EMPTY_SHARE = 0.3


def plan(seed: int, n: int) -> list[tuple[str, SimOptions]]:
    """Routes 0..n-1 on days 0..n-1, then route 0 again from its other end, backwards, a bench moved and a
    box added beside its path."""
    scene = scene_named(f"campus-{seed}")
    path = shapely.LineString(scene.routes[0])
    benches = sorted((p for p in scene.prisms if p.kind == "bench" and path.distance(p.footprint) < 4.0),
                     key=lambda p: path.project(p.footprint.centroid))
    bench = benches[len(benches) // 2]
    c = bench.footprint.centroid
    # moved 1.5 m along its walkway, and a box where the path is a third of the way round, 3.2 m to its left
    s = path.length / 3
    a, b = np.array(path.interpolate(s).coords[0]), np.array(path.interpolate(s + 1.0).coords[0])
    left = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
    box = a + 3.4 * left
    along = np.array(path.interpolate(path.project(c) + 1.0).coords[0]) - np.array(path.interpolate(path.project(c)).coords[0])
    move = along / np.linalg.norm(along) * 1.5
    changes = (f"move {bench.name} {move[0]:.2f},{move[1]:.2f}", f"add newbox {box[0]:.2f},{box[1]:.2f} 0.8,0.8 0.6")
    out = [(f"r{k}", SimOptions(scene=scene.name, seed=100 + k, route=k, days_later=float(k), sensor_effects=True))
           for k in range(n)]
    out.append(("revisit", SimOptions(scene=scene.name, seed=300, route=0, days_later=float(n + 2), start_fraction=0.5,
                                      reverse=True, changes=changes, sensor_effects=True)))
    return out


def recordings(seed: int, n: int, folder: Path) -> tuple[list[Path], list[SimTruth], list[SimOptions]]:
    paths, truths, opts = [], [], []
    for name, o in plan(seed, n):
        path = folder / f"campus{seed}-{name}.mcap"
        truth_path = path.with_suffix(".truth.json")
        if not path.exists():
            survey, truth = simulate(o)
            write_survey(survey, path)
            truth.save(truth_path)
        paths.append(path)
        truths.append(SimTruth.load(truth_path))
        opts.append(o)
    return paths, truths, opts


def _to(frame, xy, g):  # noqa: ANN001, ANN202 - points in placement g's local frame, in frame's
    return lonlat_to_local(local_to_lonlat(np.asarray(xy), g), frame)


def _drawn_errors(campus, truths):  # noqa: ANN001, ANN202
    """Per survey: true positions (campus frame, every 25th truth pose) and where the campus draws them."""
    g = campus.georef
    out = []
    for p, truth in zip(campus.surveys, truths):
        tt = truth.trajectory
        est, _ = p.run.trajectory.interpolate(tt.stamp_ns[::25])
        true = _to(g, tt.xyz_m[::25, :2], truth.georef)
        out.append((true, _to(g, est[:, :2], p.georef), _to(g, est[:, :2], p.own_georef)))
    return out


def alignment(drawn) -> list[float]:  # noqa: ANN001
    """Per pair of surveys sharing at least 30 m of path: RMS of the difference of their drawing errors
    at the places both drove (each place's nearest pose of each survey, within 1.5 m)."""
    from scipy.spatial import cKDTree

    out = []
    for a in range(len(drawn)):
        for b in range(a + 1, len(drawn)):
            ta, da, _ = drawn[a]
            tb, db, _ = drawn[b]
            dist, j = cKDTree(tb).query(ta)
            near = dist < 1.5
            if near.sum() * np.median(np.hypot(*np.diff(ta, axis=0).T)) < 30.0:
                continue
            diff = (da[near] - ta[near]) - (db[j[near]] - tb[j[near]])
            out.append(float(np.sqrt(np.mean(np.sum(diff ** 2, axis=1)))))
    return out


def _poly(truth: SimTruth, name: str):  # noqa: ANN202
    return next((o for o in truth.obstacles if o.name == name), None)


def _rigid(drawn, own: bool = False):  # noqa: ANN001, ANN202 - (R, t) onto the truth, see aligned
    from navgis.evaluate import _se2

    return _se2(np.concatenate([o if own else d for _, d, o in drawn]), np.concatenate([tr for tr, _, _ in drawn]))


def shape_errors(drawn) -> list[float]:  # noqa: ANN001
    """Per survey, the RMS of its drawing error once the whole campus is carried by its one best rigid
    motion: how far the map bends, whatever its georeference."""
    r, t = _rigid(drawn)
    return [float(np.sqrt(np.mean(np.sum((d @ r.T + t - tr) ** 2, axis=1)))) for tr, d, _ in drawn]


def gps_bound(drawn) -> float:  # noqa: ANN001
    """How far off every survey's own GPS is on average over all their poses: where a campus with no
    error of its own would be placed by averaging all the GPS (the receiver's bias, 1.5 m with a 90 s
    correlation time, averages out only as the square root of the driving time)."""
    return float(np.hypot(*np.concatenate([o - tr for tr, _, o in drawn]).mean(axis=0)))


def aligned(campus, drawn, own: bool = False):  # noqa: ANN001, ANN202
    """A function carrying campus-frame geometry by the one rigid motion that best puts every survey's
    drawn path (by its own georeference: `own`) on its true one: what is left is the map's own
    inconsistency, not its georeference."""
    r, t = _rigid(drawn, own)
    matrix = [r[0, 0], r[0, 1], r[1, 0], r[1, 1], t[0], t[1]]
    return lambda geom: shapely.affinity.affine_transform(geom, matrix)


def _in_campus(campus, truth: SimTruth, poly):  # noqa: ANN001, ANN202 - a truth footprint in the campus frame
    return geometry_to_local(geometry_to_lonlat(poly, truth.georef), campus.georef)


@dataclass(frozen=True)
class Recall:
    fused: float      # found in the fused map
    own: float        # found in that survey's own map, in its own frame against its own truth
    doubled: float    # drawn more than once by the fusion where the survey's own map draws it once
    scored: int


def obstacles(campus, truths, move, drawn, min_hits: int = MIN_HITS_OBSERVED, within_m: float = MATCH_TOLERANCE_M
              ) -> Recall:  # noqa: ANN001
    """Recall of each positive obstacle as the newest survey that saw it (at least `min_hits` inclined
    returns, as `navgis evaluate` counts one survey's) saw it, unless a later survey saw its place
    empty: in the fused map carried by `move` (aligned), and in that survey's own map and frame."""
    fused = [move(o.polygon) for o in campus.fused.layers.obstacles]
    tree = shapely.STRtree(fused)
    latest: dict[str, int] = {}
    for k, truth in enumerate(truths):
        for o in truth.obstacles:
            if o.inclined_hits >= min_hits and o.kind == "positive":
                latest[o.name] = k
    seen = hit = own_hit = doubled = 0
    for k, (p, truth) in enumerate(zip(campus.surveys, truths)):
        mine = [name for name, last in latest.items() if last == k]
        if not mine:
            continue
        own = [move(o.polygon) for o in in_frame(p.run.layers, p.georef, campus.georef).obstacles]
        own_tree = shapely.STRtree(own)
        mv = aligned(campus, drawn[k:k + 1], own=True)   # that survey alone, by its own best rigid motion
        alone = shapely.STRtree([mv(o.polygon) for o in in_frame(p.run.layers, p.own_georef, campus.georef).obstacles])
        for name in mine:
            if any(_poly(later, name) is None and _gone(later, truth, name) for later in truths[k + 1:]):
                continue
            poly = _in_campus(campus, truth, _poly(truth, name).polygon).buffer(within_m)
            n = len(tree.query(poly, predicate="intersects"))
            seen += 1
            hit += n > 0
            own_hit += len(alone.query(poly, predicate="intersects")) > 0
            doubled += n > 1 and len(own_tree.query(poly, predicate="intersects")) <= 1
    return Recall(hit / max(seen, 1), own_hit / max(seen, 1), doubled / max(seen, 1), seen)


def _gone(later: SimTruth, truth: SimTruth, name: str) -> bool:
    """Whether a later survey, whose scene no longer has `name`, saw most of the ground where it stood."""
    poly = geometry_to_local(geometry_to_lonlat(_poly(truth, name).polygon, truth.georef), later.georef)
    return later.observed.intersection(poly).area > 0.5 * poly.area


def true_changes(truths, opts, comes_and_goes) -> list[tuple[str, str, int, int, object]]:  # noqa: ANN001
    """(name, appeared|disappeared, survey before, survey after, footprint as lon/lat) of every change
    two surveys both saw."""
    footprint: dict[str, object] = {}
    for truth in truths:
        for o in truth.obstacles:
            footprint.setdefault(o.name, geometry_to_lonlat(o.polygon, truth.georef))
    names = [n for n in comes_and_goes] + ["newbox"] + [" ".join(c.split()[1:-1]) for c in opts[-1].changes
                                                          if c.startswith("move")]
    out = []
    for name in names:
        state: list[tuple[int, bool, object]] = []   # (survey, stands there, where)
        for k, truth in enumerate(truths):
            o = _poly(truth, name)
            if o is not None and o.observed:
                state.append((k, True, geometry_to_lonlat(o.polygon, truth.georef)))
            elif name in footprint:
                where = footprint[name] if not state else state[-1][2]
                local = geometry_to_local(where, truth.georef)
                if truth.observed.intersection(local).area > SAW_EMPTY_SHARE * local.area:
                    state.append((k, False, where))
        for (k0, s0, w0), (k1, s1, w1) in zip(state, state[1:]):
            if s0 and not s1:
                out.append((name, "disappeared", k0, k1, w0))
            elif s1 and not s0:
                out.append((name, "appeared", k0, k1, w1))
            elif s0 and s1 and not w0.buffer(-1e-7).intersects(w1):
                out += [(name, "disappeared", k0, k1, w0), (name, "appeared", k0, k1, w1)]
    return out


def changes(campus, truths, opts, comes_and_goes, move) -> tuple[int, int, int]:  # noqa: ANN001
    """(found with the right surveys, true, false reported), the fused changes carried by `move`."""
    truth = [(n, kind, b, a, geometry_to_local(poly, campus.georef))
             for n, kind, b, a, poly in true_changes(truths, opts, comes_and_goes)]
    got = [(c.change, c.before, c.after, move(c.polygon)) for c in campus.fused.changes]
    found = sum(any(kind == ck and b == cb and a == ca and poly.intersects(cp) for ck, cb, ca, cp in got)
                for _, kind, b, a, poly in truth)
    false = sum(not any(ck == kind and cp.intersects(poly.buffer(0.15)) for _, kind, _, _, poly in truth)
                for ck, _, _, cp in got)
    return found, len(truth), false


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--surveys", type=int, default=8)
    ap.add_argument("--cache", type=Path, default=None, help="Keep the simulated recordings here.")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("-o", "--output", type=Path, action="append", default=[],
                    help="Also export the campus (.gpkg, .kmz, .kml, .png), as navgis export would.")
    ap.add_argument("--dump", type=Path, default=None, help="Pickle the campus and its truths here, to look into.")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.cache or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        t = time.perf_counter()
        paths, truths, opts = recordings(args.seed, args.surveys, folder)
        print(f"simulated {len(paths)} surveys in {time.perf_counter() - t:.0f} s", flush=True)
        items = [SurveyInput(p.stem, NavgisConfig(), path=p) for p in paths]
        with PeakMemory() as mem:
            t = time.perf_counter()
            campus = build_campus(items, jobs=args.jobs, store=CampusStore(Path(tmp) / "store"))
            took = time.perf_counter() - t
        driving = sum((p.run.end_ns - p.run.start_ns) * 1e-9 for p in campus.surveys)
        drawn = _drawn_errors(campus, truths)
        rms = lambda d: float(np.sqrt(np.mean(np.sum(d ** 2, axis=1))))  # noqa: E731
        camp = [rms(d - tr) for tr, d, _ in drawn]
        own = [rms(o - tr) for tr, _, o in drawn]
        shape = shape_errors(drawn)
        pairs = alignment(drawn)
        move = aligned(campus, drawn)
        rec = obstacles(campus, truths, move, drawn)
        strict = obstacles(campus, truths, move, drawn, min_hits=1, within_m=0.15)
        found, expected, false = changes(campus, truths, opts, scene_named(f"campus-{args.seed}").comes_and_goes, move)
        for p in campus.surveys:
            print(f"  {p.name}: {p.placed_by}{' (bent)' if p.bent else ''}")
        if args.dump:
            import pickle

            args.dump.write_bytes(pickle.dumps((campus, truths, opts)))
        if args.output:
            from navgis.campus_export import export_campus

            export_campus(campus, NavgisConfig(), args.output)
        print(f"| campus-{args.seed} | {len(paths)} | {driving / 60:.0f} min | {spread(pairs, '.3f')} ({len(pairs)} pairs) | "
              f"{spread(camp, '.2f')} | {spread(shape, '.2f')} | {gps_bound(drawn):.2f} | {spread(own, '.2f')} | {rec.fused:.3f} ({rec.scored}; own maps {rec.own:.3f}) | "
              f"{strict.fused:.3f} ({strict.scored}; own maps {strict.own:.3f}) | {rec.doubled:.3f} | "
              f"{found}/{expected} | {false} | {took:.0f} s | {driving / took:.0f}× | {mem.peak_kib / 1024:,.0f} MiB |")


if __name__ == "__main__":
    main()
