"""Several surveys' layers, already in one frame, fused into one map where the newest observation decides.

Surveys come oldest first. Each one's observed area is its laser coverage with its obstacles. An
older obstacle beside a newer one is the same object: it is drawn from the newer survey, with what
of it no newer survey looked at merged in (the same object seen from another side), so it is drawn
once. An older obstacle whose place a newer survey saw (most of it, and around it) with nothing
there is gone. One further off (up to 1.5 m) is still its other side when the car could not have
driven between the two (a parked car seen front and back on two days: its body hid the ground
under it), and is drawn joined to it over what of the gap nobody drew navigable. Any other older
obstacle is kept whole, with the date of the survey that saw it: a newer survey's glimpse of part
of it does not cut it in pieces.

Changes are found between each survey and the one before it that observed the same place: an
obstacle that nothing stood on before is "appeared", one that the next survey to look saw through is
"disappeared", each with the two surveys' indices (their dates are the caller's). A person-sized
one seen by a single survey between two that saw the ground there is a passer-by, not a
change (a car parked on one day only is both: it appeared, then it went); small, low or thinly
observed obstacles are not reported (see the thresholds).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon
from shapely.strtree import STRtree

from ..model import MapLayers, Obstacle
from .raster import as_multipolygon

SAME_OBJECT_M = 0.15     # an older piece this close to a newer obstacle is part of it (registration is good to ~2 cm)
JOIN_M = 1.5             # an older piece this close is part of it too when the car could not drive between them
DRIVABLE_SHARE = 0.15    # "could not drive between": at most this much of the gap between the two was navigable
SLIVER_M = 0.03          # pieces thinner than twice this are coverage-edge slivers, not objects
MIN_PIECE_M2 = 0.02      # smaller leftovers of an older obstacle are dropped
MIN_CHANGE_M2 = 0.1      # smaller obstacles, or ones from fewer points, are not reported as changes: a person
MIN_CHANGE_POINTS = 100  # the transient filter left behind, a fragment at the edge of what a laser saw
MIN_CHANGE_HEIGHT_M = 0.2   # nor lower ones: a survey's terrain noise on a slope (10 cm "steps" on a grass bank)
PASSER_BY_M = 1.0        # one survey's obstacle no longer than this, between two that saw ground there, is a
                         # person who stood (0.5 m across in the simulator); a car's face is 1.5 m or more
SEEN_SHARE = 0.8         # a survey "observed" an obstacle's place when it saw this much of it and around it
SEEN_MARGIN_M = 0.2


@dataclass(frozen=True)
class Change:
    polygon: Polygon
    change: Literal["appeared", "disappeared"]
    kind: str
    before: int       # the survey that saw the place before (the obstacle, or the ground where one now stands)
    after: int        # the survey that saw it after


@dataclass(frozen=True)
class Fused:
    layers: MapLayers
    last_seen: tuple[int, ...]     # per obstacle of layers.obstacles: the newest survey that observed it
    changes: tuple[Change, ...]


def observed_area(layers: MapLayers) -> MultiPolygon:
    return as_multipolygon(shapely.union_all([layers.coverage] + [o.polygon for o in layers.obstacles]))


def fuse(surveys: Sequence[MapLayers], groups: Sequence[int] | None = None) -> Fused:
    """`surveys` oldest first, all in one frame. `groups`: which surveys were registered together;
    changes are only looked for within a group (between surveys placed apart by their own GPS, every
    obstacle would look moved)."""
    if not surveys:
        raise ValueError("fuse: no surveys")
    observed = [observed_area(s) for s in surveys]
    newer: list[shapely.Geometry] = [Polygon()] * len(surveys)   # what the surveys after each one observed
    acc: shapely.Geometry = Polygon()
    for i in range(len(surveys) - 1, -1, -1):
        newer[i] = acc
        acc = shapely.union(acc, observed[i])
    obstacles, seen = _fused_obstacles(surveys, newer, observed)
    blocked = shapely.union_all([o.polygon for o in obstacles])
    navigable = shapely.union_all([shapely.difference(s.navigable, newer[i]) for i, s in enumerate(surveys)])
    coverage = shapely.union_all([s.coverage for s in surveys])
    unknown = shapely.difference(shapely.union_all([s.unknown for s in surveys]), acc)
    layers = MapLayers(tuple(obstacles), as_multipolygon(shapely.difference(navigable, blocked)),
                       as_multipolygon(coverage), as_multipolygon(unknown),
                       " + ".join(sorted({s.method for s in surveys if s.method})))
    return Fused(layers, tuple(seen), tuple(changes(surveys, observed, groups)))


def _fused_obstacles(surveys: Sequence[MapLayers], newer: list[shapely.Geometry], observed: list[MultiPolygon]
                     ) -> tuple[list[Obstacle], list[int]]:
    """Newest survey's obstacles as they are. Each older one, newest first: beside an obstacle already
    drawn it is the same object (what of it no newer survey looked at is merged into that one); where a
    newer survey saw its place (most of it and around it) and nothing there, it is gone; else it is kept
    whole, with its own survey: a newer survey's glimpse of part of it does not cut it in pieces."""
    out = list(surveys[-1].obstacles)
    seen = [len(surveys) - 1] * len(out)
    drivable = STRtree([p for s in surveys for p in shapely.get_parts(s.navigable)])
    for i in range(len(surveys) - 2, -1, -1):
        tree = STRtree([o.polygon for o in out]) if out else None
        merged: dict[int, list[Polygon]] = {}
        added: list[Obstacle] = []
        for ob in surveys[i].obstacles:
            near = tree.query(ob.polygon, predicate="dwithin", distance=SAME_OBJECT_M) if tree is not None else []
            if len(near):
                piece = _leftover(ob.polygon, newer[i])
                if piece is not None:
                    merged.setdefault(int(min(near)), []).append(piece)
            elif not any(_seen(observed[j], ob.polygon) for j in range(i + 1, len(surveys))):
                joined = _joined(ob.polygon, out, tree, drivable)
                if joined is None:
                    added.append(ob)
                else:
                    merged.setdefault(joined[0], []).append(joined[1])
        for k, pieces in merged.items():
            o = out[k]
            whole = shapely.union_all([o.polygon] + pieces)
            out[k] = Obstacle(max(as_multipolygon(whole).geoms, key=lambda p: p.area) if whole.geom_type != "Polygon"
                              else whole, o.kind, o.height_m, o.point_count)
        out.extend(added)
        seen.extend([i] * len(added))
    return out, seen


def _joined(polygon: Polygon, out: list[Obstacle], tree: STRtree | None, drivable: STRtree
            ) -> tuple[int, shapely.Geometry] | None:
    """The drawn obstacle within JOIN_M that `polygon` is another side of, and `polygon` bridged to
    it: the nearest one the car could not have driven between (a parked car seen front and back on
    two days, its body hiding the ground under it). The bridge is the gap between the two that no
    survey drew navigable, so that one polygon is drawn where the car cannot go anyway."""
    if tree is None:
        return None
    for k in sorted(tree.query(polygon, predicate="dwithin", distance=JOIN_M), key=lambda k: out[k].polygon.distance(polygon)):
        both = shapely.union(out[k].polygon, polygon)
        gap = shapely.difference(shapely.convex_hull(both), both)
        if gap.area == 0:
            continue
        free = shapely.union_all([shapely.intersection(drivable.geometries[c], gap) for c in drivable.query(gap)])
        if free.area > DRIVABLE_SHARE * gap.area:
            continue
        bridged = shapely.union(polygon, shapely.difference(gap, free))
        if shapely.union(bridged, out[k].polygon).geom_type == "Polygon":
            return int(k), bridged
    return None


def _leftover(polygon: Polygon, looked: shapely.Geometry) -> shapely.Geometry | None:
    """What of an older obstacle no newer survey looked at, without coverage-edge slivers (None: nothing)."""
    piece = shapely.difference(polygon, looked)
    if not piece.is_empty:
        piece = shapely.buffer(shapely.buffer(piece, -SLIVER_M, join_style="mitre"), SLIVER_M, join_style="mitre")
        piece = shapely.intersection(piece, polygon)
    return None if piece.is_empty or piece.area < MIN_PIECE_M2 else piece


def _seen(area: shapely.Geometry, polygon: Polygon) -> bool:
    around = shapely.buffer(polygon, SEEN_MARGIN_M)
    return shapely.intersection(area, around).area >= SEEN_SHARE * around.area


def _longest_side(polygon: Polygon) -> float:
    """The longer side of its smallest enclosing rectangle at any angle."""
    xy = shapely.get_coordinates(shapely.oriented_envelope(polygon))
    return float(np.max(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) >= 2 else 0.0


def changes(surveys: Sequence[MapLayers], observed: list[MultiPolygon], groups: Sequence[int] | None = None
            ) -> list[Change]:
    """Between consecutive observations of each place: what appeared and what disappeared."""
    group = list(groups) if groups is not None else [0] * len(surveys)
    for area in observed:
        shapely.prepare(area)
    trees = [STRtree([o.polygon for o in s.obstacles]) for s in surveys]
    out: list[Change] = []

    def stands(j: int, polygon: Polygon) -> bool:
        return len(trees[j].query(polygon, predicate="dwithin", distance=SAME_OBJECT_M)) > 0

    for j, s in enumerate(surveys):
        for ob in s.obstacles:
            if ob.area_m2 < MIN_CHANGE_M2 or ob.point_count < MIN_CHANGE_POINTS or not abs(ob.height_m) >= MIN_CHANGE_HEIGHT_M:
                continue
            before = next((i for i in range(j - 1, -1, -1) if group[i] == group[j] and _seen(observed[i], ob.polygon)),
                          None)
            after = next((k for k in range(j + 1, len(surveys)) if group[k] == group[j] and _seen(observed[k], ob.polygon)),
                         None)
            came = before is not None and not stands(before, ob.polygon)
            went = after is not None and not stands(after, ob.polygon)
            if came and went and _longest_side(ob.polygon) <= PASSER_BY_M:
                continue   # seen by this survey alone, between two that saw the ground there: a passer-by
            if came:
                out.append(Change(ob.polygon, "appeared", ob.kind, before, j))
            if went:
                out.append(Change(ob.polygon, "disappeared", ob.kind, j, after))
    return out
