"""Export writers against the libraries' plain use on the same 10,000 polygons.

    python tests/benchmarks/bench_export.py [--runs 5] [--polygons 10000]

GeoPackage: navgis's writer (pyogrio, styles, metadata) against fiona's `writerecords` with the
same schema. KML: navgis's writer against simplekml's plain use. Alternating A, B; medians.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import shapely


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--polygons", type=int, default=10_000)
    args = ap.parse_args()
    import fiona
    from shapely.geometry import mapping

    from bench_pipeline import simplekml_write
    from navgis.export.features import Feature, LayerSet
    from navgis.export.gpkg import write_gpkg
    from navgis.export.kml import write_kml
    from navgis.model import Georeference

    rng = np.random.default_rng(0)
    n = args.polygons
    centres = np.column_stack([rng.uniform(-8.66, -8.65, n), rng.uniform(40.63, 40.64, n)])
    angles = np.linspace(0, 2 * np.pi, 25)[:-1]
    feats = []
    for k, (x, y) in enumerate(centres):
        r = rng.uniform(2e-6, 8e-6)
        ring = np.round(np.column_stack([x + r * np.cos(angles), y + r * np.sin(angles)]), 7)
        poly = shapely.orient_polygons(shapely.Polygon(ring))
        feats.append(Feature(shapely.MultiPolygon([poly]), {"kind": "positive", "height_m": 0.5, "area_m2": 1.0,
                                                            "point_count": k}, f"obstacle {k}"))
    ls = LayerSet({"obstacles": tuple(feats)}, Georeference(40.63, -8.65), {"bench": "1"})
    tmp = Path(tempfile.mkdtemp(prefix="navgis-bench-"))
    schema = {"geometry": "MultiPolygon", "properties": {"kind": "str", "height_m": "float", "area_m2": "float",
                                                          "point_count": "int"}}

    def fiona_plain() -> None:
        p = tmp / "fiona.gpkg"
        if p.exists():
            p.unlink()
        with fiona.open(p, "w", driver="GPKG", schema=schema, crs="EPSG:4326", layer="obstacles") as dst:
            dst.writerecords({"geometry": mapping(f.geometry), "properties": f.properties} for f in feats)

    def timed(fn) -> float:
        t = time.perf_counter()
        fn()
        return time.perf_counter() - t

    ours, base = [], []
    for _ in range(args.runs):
        ours.append(timed(lambda: write_gpkg(ls, tmp / "navgis.gpkg")))
        base.append(timed(fiona_plain))
    a, b = statistics.median(ours), statistics.median(base)
    print(f"GeoPackage, {n} polygons: navgis {a * 1000:.0f} ms = {n / a / 1e3:.0f}k features/s "
          f"(all six layers, styles, metadata); fiona writerecords {b * 1000:.0f} ms = {n / b / 1e3:.0f}k/s; {b / a:.1f}x")
    ours, base = [], []
    parts: list[Path] = []
    for _ in range(args.runs):
        t = time.perf_counter()
        parts = write_kml(ls, tmp / "navgis.kml", "bench")
        ours.append(time.perf_counter() - t)
        base.append(timed(lambda: simplekml_write(ls, tmp / "simplekml.kml")))
    a, b = statistics.median(ours), statistics.median(base)
    sa, sb = sum(p.stat().st_size for p in parts), (tmp / "simplekml.kml").stat().st_size
    print(f"KML, {n} polygons: navgis {a * 1000:.0f} ms in {len(parts)} files within Google's limits "
          f"(largest {max(p.stat().st_size for p in parts) / 1e6:.1f} MB), simplekml {b * 1000:.0f} ms in one file: "
          f"{b / a:.1f}x faster; {sa / 1e6:.1f} MB vs {sb / 1e6:.1f} MB ({sa / sb:.2f}x the size)")


if __name__ == "__main__":
    main()
