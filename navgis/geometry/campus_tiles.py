"""A campus map in square tiles of its UTM zone: fused tile by tile (memory bounded by a tile, not the
campus), each tile a document that depends only on the surveys that touch it, then put back together
without seams (an obstacle cut by a tile edge is one obstacle again).

The frame is the UTM zone at the campus's first survey, shifted to a kilometre corner so local
coordinates stay small; tiles are named by their south-west corner in UTM metres, so a tile is the
same square whatever surveys are added later.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass

import shapely
from shapely.geometry import Polygon, box
from shapely.strtree import STRtree

from ..model import Georeference, MapLayers, Obstacle
from .fuse import Change, Fused, fuse, observed_area
from .raster import as_multipolygon

MARGIN_M = 3.0          # each tile is fused with this much of its neighbours, then cut to its square
FUSION_VERSION = 3      # part of every tile's inputs: a change to the fusion rules rebuilds every tile
ROUND_M = 0.001


@dataclass(frozen=True)
class TileInput:
    index: int            # the survey's place in the campus (oldest first)
    name: str
    start: str
    group: int
    key: str              # what identifies its run and placement (a change rebuilds the tiles it touches)
    layers: MapLayers     # in the campus frame


def campus_frame(g: Georeference) -> Georeference:
    """UTM at `g`'s origin, with local (0, 0) at the kilometre corner south-west of it."""
    from .georef import from_wgs84, resolve_crs

    crs = resolve_crs("utm", g)
    e, n = from_wgs84(crs).transform(g.origin_lon_deg, g.origin_lat_deg)
    return Georeference(g.origin_lat_deg, g.origin_lon_deg, 0.0, math.floor(e / 1000) * 1000.0,
                        math.floor(n / 1000) * 1000.0, 1.0, "campus frame", crs=crs)


def tile_bounds(name: str, frame: Georeference, tile_m: float) -> tuple[float, float, float, float]:
    e, n = (float(v) for v in name.split("_"))
    x0, y0 = e - frame.offset_e_m, n - frame.offset_n_m
    return x0, y0, x0 + tile_m, y0 + tile_m


def tiles_touched(area: shapely.Geometry, frame: Georeference, tile_m: float) -> list[str]:
    """The tiles whose square (with the fusion margin) meets `area` (campus frame)."""
    if area.is_empty:
        return []
    xmin, ymin, xmax, ymax = area.bounds
    shapely.prepare(area)
    out = []
    for i in range(math.floor((xmin - MARGIN_M) / tile_m), math.floor((xmax + MARGIN_M) / tile_m) + 1):
        for j in range(math.floor((ymin - MARGIN_M) / tile_m), math.floor((ymax + MARGIN_M) / tile_m) + 1):
            if area.intersects(box(i * tile_m - MARGIN_M, j * tile_m - MARGIN_M, (i + 1) * tile_m + MARGIN_M,
                                   (j + 1) * tile_m + MARGIN_M)):
                out.append(f"{int(round(frame.offset_e_m + i * tile_m))}_{int(round(frame.offset_n_m + j * tile_m))}")
    return out


def inputs_hash(name: str, inputs: Sequence[TileInput], tile_m: float) -> str:
    h = hashlib.sha256(json.dumps([FUSION_VERSION, name, tile_m, [(t.key, t.group, t.name, t.start) for t in inputs]])
                       .encode())
    return h.hexdigest()[:20]


def _clip(geom: shapely.Geometry, b: tuple[float, float, float, float]) -> shapely.Geometry:
    try:
        return shapely.clip_by_rect(geom, *b)   # fast, but GEOS's rectangle clipper can build a ring of 3
    except shapely.errors.GEOSException:        # points from a sliver and fail; the general overlay does not
        return shapely.intersection(shapely.make_valid(geom), box(*b))


def _rounded(geom: shapely.Geometry) -> shapely.Geometry:
    return shapely.set_precision(geom, ROUND_M)


def fuse_tile(name: str, inputs: Sequence[TileInput], frame: Georeference, tile_m: float) -> dict:
    """One tile's fused layers and changes, as a document of plain values (WKB hex, sorted keys)."""
    b = tile_bounds(name, frame, tile_m)
    wide = (b[0] - MARGIN_M, b[1] - MARGIN_M, b[2] + MARGIN_M, b[3] + MARGIN_M)
    around = box(*wide)
    clipped = []
    for t in inputs:
        L = t.layers
        obs = tuple(o for o in L.obstacles if o.polygon.intersects(around))
        clipped.append(MapLayers(obs, as_multipolygon(_clip(L.navigable, wide)), as_multipolygon(_clip(L.coverage, wide)),
                                 as_multipolygon(_clip(L.unknown, wide)), L.method))
    fused = fuse(clipped, [t.group for t in inputs])
    obstacles = []
    for o, k in zip(fused.layers.obstacles, fused.last_seen):
        for part in as_multipolygon(_rounded(_clip(o.polygon, b))).geoms:
            if part.area > 1e-6:
                obstacles.append({"wkb": shapely.to_wkb(part, hex=True), "kind": o.kind, "height_m": round(float(o.height_m), 3)
                                  if not math.isnan(o.height_m) else None, "points": int(o.point_count),
                                  "survey": inputs[k].name, "start": inputs[k].start})
    changes = []
    for c in fused.changes:
        cx, cy = c.polygon.centroid.x, c.polygon.centroid.y
        if b[0] <= cx < b[2] and b[1] <= cy < b[3]:     # each change in the one tile its centre is in
            changes.append({"wkb": shapely.to_wkb(_rounded(c.polygon), hex=True), "change": c.change, "kind": c.kind,
                            "before": inputs[c.before].name, "after": inputs[c.after].name})
    area = {k: shapely.to_wkb(_rounded(as_multipolygon(_clip(getattr(fused.layers, k), b))), hex=True)
            for k in ("navigable", "coverage", "unknown")}
    return {"tile": name, "inputs": inputs_hash(name, inputs, tile_m), "surveys": [t.name for t in inputs],
            "obstacles": obstacles, "changes": changes,
            "method": fused.layers.method, **area}


def assemble(docs: Sequence[dict], names: Sequence[str]) -> Fused:
    """The tiles as one map: areas unioned, obstacles cut by a tile edge joined again (the newest date of
    their pieces is theirs). `names`: the campus's surveys, oldest first (indices of last_seen and changes)."""
    index = {n: k for k, n in enumerate(names)}
    pieces: list[tuple[Polygon, dict, int]] = []
    for t, doc in enumerate(docs):
        for o in doc["obstacles"]:
            pieces.append((shapely.from_wkb(o["wkb"]), o, t))
    groups = _joined([p for p, _, _ in pieces], [t for _, _, t in pieces])
    obstacles, seen = [], []
    for members in groups:
        polys = [pieces[m][0] for m in members]
        whole = polys[0] if len(polys) == 1 else shapely.union_all(polys)
        main = max(members, key=lambda m: pieces[m][0].area)
        attrs = pieces[main][1]
        newest = max((index.get(pieces[m][1]["survey"], 0) for m in members))
        height = max((pieces[m][1]["height_m"] for m in members if pieces[m][1]["height_m"] is not None), default=None)
        for part in as_multipolygon(whole).geoms:
            obstacles.append(Obstacle(part, attrs["kind"], math.nan if height is None else float(height),
                                      sum(int(pieces[m][1]["points"]) for m in members)))
            seen.append(newest)
    area = {k: as_multipolygon(shapely.union_all([shapely.from_wkb(d[k]) for d in docs])) for k in ("navigable", "coverage", "unknown")}
    changes = tuple(Change(shapely.from_wkb(c["wkb"]), c["change"], c["kind"], index[c["before"]], index[c["after"]])
                    for d in docs for c in d["changes"] if c["before"] in index and c["after"] in index)
    methods = sorted({d["method"] for d in docs if d["method"]})
    layers = MapLayers(tuple(obstacles), area["navigable"], area["coverage"], area["unknown"], " + ".join(methods))
    return Fused(layers, tuple(seen), changes)


def _joined(polys: list[Polygon], tiles: list[int]) -> list[list[int]]:
    """Groups of pieces that touch across a tile edge (pieces of one tile are separate obstacles)."""
    parent = list(range(len(polys)))

    def root(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    if polys:
        tree = STRtree(polys)
        a, b = tree.query(polys, predicate="dwithin", distance=2 * ROUND_M)
        for i, j in zip(a.tolist(), b.tolist()):
            if i < j and tiles[i] != tiles[j]:
                parent[root(i)] = root(j)
    out: dict[int, list[int]] = {}
    for k in range(len(polys)):
        out.setdefault(root(k), []).append(k)
    return sorted(out.values(), key=lambda m: m[0])


def survey_tiles(layers: MapLayers, frame: Georeference, tile_m: float) -> list[str]:
    return tiles_touched(observed_area(layers), frame, tile_m)

