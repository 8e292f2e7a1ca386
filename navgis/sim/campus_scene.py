"""A whole simulated campus (`--scene campus-SEED`, at least 600 m x 400 m) and the drives that survey it.

A grid of 5 m walkways (five north-south, three east-west, jittered by the seed) cuts the campus
into eight blocks. A block holds buildings set back from the walkways (facades with columns and
glass), a parking lot whose cars come and go from day to day, or a park of trees and lawn with
no building near. Along the walkways: street furniture of every kind the random patches have,
a road with a kerb the car cannot climb and cars parked beyond it, raised crossings it can,
service pits, a sunken court with stairs down, ramps where the campus climbs a terrace, and
people walking along, across, in groups, standing then leaving.

Each survey (`--route K`) drives once round one block, the blocks in an order where every drive
shares a walkway with one before it, so the drives overlap as a campus's do. Which parked cars
stand on a given day is drawn from the scene's seed and the day (`on_day`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import shapely
from shapely.geometry import Polygon, box

from .generator import _kinds
from .scene import Depression, Person, Prism, Scene, _circle, _flat

WALK_HALF_M = 2.5        # walkways are 5 m wide
CLEAR_M = 2.6            # nothing stands nearer a walkway's centre line than this
VERGE_M = 6.5            # street furniture stands between CLEAR_M and this (what the inclined laser reaches)
JUNCTION_CLEAR_M = 9.0   # nor within this of a junction, where another walkway crosses
CORNER_R_M = 3.0         # the drives turn at junctions on this radius
PARK_CHANCE = 0.6        # a parking slot is taken on a given day with this chance


@dataclass(frozen=True)
class CampusTerrain:
    """Paving on a gentle hill, terraces reached by ramps, lawns, raised crossings and pits: picklable."""

    hill_m: float
    ramps_x: tuple[tuple[float, float, float], ...]   # x0, x1, rise: the ground east of x1 is higher by rise
    ramps_y: tuple[tuple[float, float, float], ...]
    walks_x: tuple[float, ...]
    walks_y: tuple[float, ...]
    raised: tuple[tuple[float, float, float, float, float], ...] = ()   # x0, y0, x1, y1, height
    sunk: tuple[tuple[float, float, float, float, float, float], ...] = ()  # x0, y0, x1, y1, depth, step (0: a pit)

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        z = _flat(x, y) + self.hill_m * np.sin(x / 130.0 + 0.4) * np.cos(y / 110.0 - 0.3)
        for x0, x1, rise in self.ramps_x:
            z = z + np.clip((x - x0) / (x1 - x0), 0.0, 1.0) * rise
        for y0, y1, rise in self.ramps_y:
            z = z + np.clip((y - y0) / (y1 - y0), 0.0, 1.0) * rise
        paved = np.zeros(np.shape(x), dtype=bool)
        for w in self.walks_x:
            paved |= np.abs(x - w) <= WALK_HALF_M
        for w in self.walks_y:
            paved |= np.abs(y - w) <= WALK_HALF_M
        z = z + np.where(paved, 0.0, 0.012 * np.sin(3.1 * x) * np.sin(2.3 * y) + 0.008 * np.sin(7.7 * x + 1.3 * y))
        if np.size(x) == 0:
            return z
        bx0, by0, bx1, by1 = np.min(x), np.min(y), np.max(x), np.max(y)
        for x0, y0, x1, y1, h in self.raised:
            if x1 >= bx0 and x0 <= bx1 and y1 >= by0 and y0 <= by1:
                z = z + np.where((x >= x0) & (x <= x1) & (y >= y0) & (y <= y1), h, 0.0)
        for x0, y0, x1, y1, depth, step in self.sunk:
            if x1 >= bx0 and x0 <= bx1 and y1 >= by0 and y0 <= by1:
                inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
                # stairs down along +x: a step of `step` m each 0.3 m, to the full depth
                d = depth if step <= 0 else np.minimum(depth, (np.floor((x - x0) / 0.3) + 1.0) * step)
                z = z - np.where(inside, d, 0.0)
        return z


    def on_grid(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """The same heights at every (ys[i], xs[j]), (len(ys), len(xs)), from 1-D factors: every term is
        separable, so a 110 m window at 2 cm costs a few passes over its cells instead of tens."""
        x, y = np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64)
        z = 0.004 * np.outer(np.cos(0.5 * y), np.sin(0.7 * x))
        z += self.hill_m * np.outer(np.cos(y / 110.0 - 0.3), np.sin(x / 130.0 + 0.4))
        zx, zy = np.zeros_like(x), np.zeros_like(y)
        for x0, x1, rise in self.ramps_x:
            zx += np.clip((x - x0) / (x1 - x0), 0.0, 1.0) * rise
        for y0, y1, rise in self.ramps_y:
            zy += np.clip((y - y0) / (y1 - y0), 0.0, 1.0) * rise
        z += zy[:, None] + zx[None, :]
        px = np.any(np.abs(x[None, :] - np.asarray(self.walks_x)[:, None]) <= WALK_HALF_M, axis=0)
        py = np.any(np.abs(y[None, :] - np.asarray(self.walks_y)[:, None]) <= WALK_HALF_M, axis=0)
        grass = (0.012 * np.outer(np.sin(2.3 * y), np.sin(3.1 * x))
                 + 0.008 * (np.outer(np.cos(1.3 * y), np.sin(7.7 * x)) + np.outer(np.sin(1.3 * y), np.cos(7.7 * x))))
        z += np.where(px[None, :] | py[:, None], 0.0, grass)
        for x0, y0, x1, y1, h in self.raised:
            j0, j1, i0, i1 = np.searchsorted(x, x0), np.searchsorted(x, x1, "right"), np.searchsorted(y, y0), np.searchsorted(y, y1, "right")
            z[i0:i1, j0:j1] += h
        for x0, y0, x1, y1, depth, step in self.sunk:
            j0, j1, i0, i1 = np.searchsorted(x, x0), np.searchsorted(x, x1, "right"), np.searchsorted(y, y0), np.searchsorted(y, y1, "right")
            d = np.full(j1 - j0, depth) if step <= 0 else np.minimum(depth, (np.floor((x[j0:j1] - x0) / 0.3) + 1.0) * step)
            z[i0:i1, j0:j1] -= d[None, :]
        return z


@dataclass(frozen=True)
class _Layout:
    xs: tuple[float, ...]
    ys: tuple[float, ...]

    def blocks(self) -> list[tuple[int, int]]:
        return [(i, j) for j in range(len(self.ys) - 1) for i in range(len(self.xs) - 1)]

    def segments(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Each walkway between two junctions: its ends (2,) and (2,)."""
        out = []
        for y in self.ys:
            out += [(np.array([a, y]), np.array([b, y])) for a, b in zip(self.xs[:-1], self.xs[1:])]
        for x in self.xs:
            out += [(np.array([x, a]), np.array([x, b])) for a, b in zip(self.ys[:-1], self.ys[1:])]
        return out


def _rounded_loop(x0: float, y0: float, x1: float, y1: float, r: float, step: float = 0.25) -> np.ndarray:
    """Counter-clockwise round the rectangle from its south-west corner, turning on radius r."""
    pts: list[tuple[float, float]] = []
    corners = [((x1 - r, y0 + r), -np.pi / 2), ((x1 - r, y1 - r), 0.0), ((x0 + r, y1 - r), np.pi / 2),
               ((x0 + r, y0 + r), np.pi)]
    starts = [(x0 + r, y0), (x1, y0 + r), (x1 - r, y1), (x0, y1 - r)]
    for (s, ((cx, cy), a0)) in zip(starts, corners):
        e = (cx + r * np.cos(a0), cy + r * np.sin(a0))
        n = max(int(np.hypot(e[0] - s[0], e[1] - s[1]) / step), 1)
        pts += [(s[0] + (e[0] - s[0]) * k / n, s[1] + (e[1] - s[1]) * k / n) for k in range(n)]
        m = max(int(np.pi / 2 * r / step), 2)
        pts += [(cx + r * np.cos(a), cy + r * np.sin(a)) for a in np.linspace(a0, a0 + np.pi / 2, m, endpoint=False)]
    pts.append(pts[0])
    return np.asarray(pts)


CLOSE_PAST_M = 30.0   # a surveyor drives on past where the loop began, so that its end overlaps its start


def route_order(n_blocks_x: int, n_blocks_y: int) -> list[tuple[int, int]]:
    """The blocks in a snake: every block after the first shares a walkway with the one before it."""
    out = []
    for j in range(n_blocks_y):
        row = [(i, j) for i in range(n_blocks_x)]
        out += row if j % 2 == 0 else row[::-1]
    return out


def _furniture(rng: np.random.Generator, layout: _Layout, taken: list[Polygon]) -> list[Prism]:
    """Street furniture along both sides of every walkway, clear of the drives and of junctions."""
    prisms: list[Prism] = []
    tree = shapely.STRtree(taken)
    for a, b in layout.segments():
        along = (b - a) / np.linalg.norm(b - a)
        normal = np.array([-along[1], along[0]])
        length = float(np.linalg.norm(b - a))
        angle = float(np.rad2deg(np.arctan2(along[1], along[0])))
        for side in (-1.0, 1.0):
            placed: list[Polygon] = []
            s = JUNCTION_CLEAR_M + rng.exponential(4.0)
            while s < length - JUNCTION_CLEAR_M:
                d = rng.uniform(CLEAR_M + 0.4, VERGE_M - 0.5)
                c = a + along * s + normal * side * d
                items = _kinds(rng, float(c[0]), float(c[1]), angle + float(rng.choice([0.0, 90.0])) + rng.normal(0, 3))
                union = shapely.union_all([fp for _, fp, _, _ in items])
                centre = shapely.LineString([a, b])
                if (centre.distance(union) >= CLEAR_M and union.buffer(0.3).disjoint(shapely.union_all(placed[-4:]))
                        and len(tree.query(union.buffer(0.3), predicate="intersects")) == 0):
                    for name, fp, h, kind in items:
                        prisms.append(Prism(f"{name} {len(prisms)}", fp, float(h), kind))
                    placed.append(union)
                s += max(float(np.sqrt(union.area)), 1.0) + rng.exponential(5.0)
    return prisms


def _building(rng: np.random.Generator, name: str, fp: Polygon) -> list[Prism]:
    """A building with columns along its faces and, on some, a glass front."""
    out = [Prism(name, fp, float(rng.uniform(8.0, 20.0)), "wall")]
    x0, y0, x1, y1 = fp.bounds
    spacing = rng.uniform(4.0, 8.0)
    for k, x in enumerate(np.arange(x0 + 1.0, x1 - 1.0, spacing)):
        for y, dy in ((y0, -0.4), (y1, 0.4)):
            out.append(Prism(f"{name} column {k}{'s' if dy < 0 else 'n'}", box(x, min(y, y + dy), x + 0.5, max(y, y + dy)),
                             out[0].height_m, "wall"))
    for k, y in enumerate(np.arange(y0 + 1.0, y1 - 1.0, spacing)):
        for x, dx in ((x0, -0.4), (x1, 0.4)):
            out.append(Prism(f"{name} column {k}{'w' if dx < 0 else 'e'}", box(min(x, x + dx), y, max(x, x + dx), y + 0.5),
                             out[0].height_m, "wall"))
    return out


def campus_scene(seed: int) -> Scene:
    rng = np.random.default_rng(10_000 + seed)
    u = rng.uniform
    xs = tuple(float(v) for v in [0.0, *(150.0 * k + u(-12, 12) for k in (1, 2, 3)), 600.0])
    ys = tuple(float(v) for v in [0.0, 170.0 + u(-12, 12), 340.0 + u(0, 30)])
    layout = _Layout(xs, ys)
    walks = shapely.union_all([shapely.LineString([a, b]) for a, b in layout.segments()])
    paved = walks.buffer(WALK_HALF_M, cap_style="flat")
    prisms: list[Prism] = []
    sunk, raised, depressions = [], [], []
    blocks = layout.blocks()
    kinds = ["buildings"] * len(blocks)
    lot_block, park_block = (int(v) for v in rng.choice(len(blocks), 2, replace=False))
    kinds[lot_block], kinds[park_block] = "parking", "park"
    taken: list[Polygon] = [paved.buffer(CLEAR_M - WALK_HALF_M)]
    parked: list[str] = []
    for b, (i, j) in enumerate(blocks):
        bx0, bx1, by0, by1 = xs[i], xs[i + 1], ys[j], ys[j + 1]
        if kinds[b] == "park":
            trees: list[tuple[float, float, float]] = []
            for k in range(int((bx1 - bx0) * (by1 - by0) / 250.0)):
                cx, cy, r = u(bx0 + 9, bx1 - 9), u(by0 + 9, by1 - 9), u(0.15, 0.4)
                if all(np.hypot(cx - x, cy - y) > r + q + 1.0 for x, y, q in trees):
                    trees.append((cx, cy, r))
                    prisms.append(Prism(f"park tree {b}.{k}", _circle(cx, cy, r), u(5.0, 10.0), "palm"))
            continue
        sx0, sx1, sy0, sy1 = (u(10.0, 22.0) for _ in range(4))
        inner = box(bx0 + sx0, by0 + sy0, bx1 - sx1, by1 - sy1)
        if kinds[b] == "parking":   # a lot along the block's south walkway, its first row 3 m from the centre
            lx0 = bx0 + u(15.0, 30.0)
            n_slots = int(min(18, (bx1 - bx0 - 40.0) // 2.6))
            for k in range(n_slots):
                for row, y in enumerate((by0 + 3.3, by0 + 3.3 + 11.0)):
                    name = f"parked car {b}.{row}.{k}"
                    prisms.append(Prism(name, box(lx0 + 2.6 * k + 0.4, y, lx0 + 2.6 * k + 2.2, y + 4.4),
                                        float(u(1.4, 1.6)), "car"))
                    parked.append(name)
            lot = box(lx0 - 1.0, by0 + CLEAR_M, lx0 + 2.6 * n_slots + 1.0, by0 + 20.0)
            taken.append(lot)
            inner = box(bx0 + sx0, by0 + 24.0, bx1 - sx1, by1 - sy1)
        if inner.is_empty or inner.area < 400.0:
            continue
        x0, y0, x1, y1 = inner.bounds
        if rng.random() < 0.5 and x1 - x0 > 70.0:   # two buildings with a courtyard between
            mid, gap = u(x0 + 30.0, x1 - 30.0), u(8.0, 16.0)
            parts = [box(x0, y0, mid - gap / 2, y1), box(mid + gap / 2, y0, x1, y1)]
        else:
            parts = [inner]
        for k, fp in enumerate(parts):
            prisms += _building(rng, f"building {b}.{k}", fp)
            taken.append(fp.buffer(0.6))
        if rng.random() < 0.5:   # a glass front on the face towards the south walkway
            gx = u(x0 + 2.0, max(x0 + 3.0, x1 - 12.0))
            prisms.append(Prism(f"glass front {b}", box(gx, y0 - 1.6, gx + u(4.0, 10.0), y0 - 1.58), float(u(2.0, 3.0)),
                                "glass"))
            taken.append(box(gx - 0.5, y0 - 2.0, gx + 10.5, y0))
    # A road along the northern east-west walkway: a kerb the car cannot climb, cars parked beyond it.
    ry = ys[-1]
    for k, (a, b) in enumerate(zip(xs[:-1], xs[1:])):
        x0, x1 = a + JUNCTION_CLEAR_M, b - JUNCTION_CLEAR_M
        prisms.append(Prism(f"road kerb {k}", box(x0, ry + 2.65, x1, ry + 2.85), float(u(0.18, 0.24)), "curb"))
        taken.append(box(x0, ry + 2.6, x1, ry + 12.0))
        for m, x in enumerate(np.arange(x0 + 5.0, x1 - 5.0, u(6.0, 7.0))):
            if rng.random() < 0.7:
                name = f"street car {k}.{m}"
                prisms.append(Prism(name, box(x, ry + 3.6, x + 4.4, ry + 5.4), float(u(1.4, 1.6)), "car"))
                parked.append(name)
    # Raised crossings the car climbs (5-10 cm) where walkways meet, pits and a sunken court by the verges.
    for x in xs[1:-1]:
        for y in ys:
            if rng.random() < 0.35:
                raised.append((x - 4.0, y - 4.0, x + 4.0, y + 4.0, float(u(0.05, 0.10))))
    segs = layout.segments()
    for k in range(int(rng.integers(4, 7))):
        for _ in range(50):
            a, b = segs[int(rng.integers(len(segs)))]
            along = (b - a) / np.linalg.norm(b - a)
            c = a + along * u(JUNCTION_CLEAR_M + 5, np.linalg.norm(b - a) - JUNCTION_CLEAR_M - 5) \
                + np.array([-along[1], along[0]]) * rng.choice([-1, 1]) * u(3.6, 5.2)
            w, d, depth = u(0.8, 1.8), u(0.8, 1.8), u(0.3, 0.8)
            fp = box(c[0] - w / 2, c[1] - d / 2, c[0] + w / 2, c[1] + d / 2)
            if not any(fp.buffer(0.5).intersects(t) for t in taken) and walks.distance(fp) >= CLEAR_M:
                taken.append(fp)
                depressions.append(Depression(f"pit {k}", fp, depth))
                sunk.append((*fp.bounds, depth, 0.0))
                break
    for k in range(2):
        for _ in range(50):   # stairs down (0.3 m treads) to a court, beside a north-south walkway
            x, (y0, y1) = xs[int(rng.integers(len(xs)))], sorted(ys[j] for j in (0, 1)) if k == 0 else (ys[1], ys[2])
            cy, depth = u(y0 + 20.0, y1 - 26.0), u(0.7, 1.0)
            stair = box(x + 3.4, cy, x + 4.9, cy + 6.0)
            court = box(x + 4.9, cy, x + 11.9, cy + 6.0)
            fp = stair.union(court)
            if not any(fp.buffer(0.5).intersects(t) for t in taken):
                taken.append(fp)
                depressions += [Depression(f"stairs down {k}", stair, depth), Depression(f"sunken court {k}", court, depth)]
                sunk += [(*stair.bounds, depth, depth / 5.0), (*court.bounds, depth, 0.0)]
                prisms += [Prism(f"railing post {k}.{m}", _circle(x + 3.3, cy + yy, 0.05), 1.0, "post")
                           for m, yy in enumerate((-0.15, 6.15))]
                break
    prisms += _furniture(rng, layout, taken + [p.footprint.buffer(0.3) for p in prisms])
    # Terraces: the campus climbs 0.6-1.0 m on an 5-8 % ramp across the middle of two east-west stretches.
    ramps_x = []
    for k in (1, 3):
        rise, slope = u(0.6, 1.0), u(0.05, 0.08)
        x0 = u(xs[k] + 25.0, xs[k + 1] - 25.0 - rise / slope)
        ramps_x.append((x0, x0 + rise / slope, rise))
    y0 = u(ys[0] + 30.0, ys[1] - 45.0)
    rise, slope = u(0.5, 0.8), u(0.05, 0.08)
    terrain = CampusTerrain(float(u(0.3, 0.6)), tuple(ramps_x), ((y0, y0 + rise / slope, rise),), xs, ys,
                            tuple(raised), tuple(sunk))
    people = _walkers(rng, layout)
    order = route_order(len(xs) - 1, len(ys) - 1)
    routes = tuple(_rounded_loop(xs[i], ys[j], xs[i + 1], ys[j + 1], CORNER_R_M) for i, j in order)
    extent = (xs[0] - 40.0, ys[0] - 40.0, xs[-1] + 40.0, ys[-1] + 40.0)
    return Scene(
        name=f"campus-{seed}",
        description=(f"campus {seed}: {extent[2] - extent[0]:.0f} x {extent[3] - extent[1]:.0f} m, {len(blocks)} blocks "
                     f"(a parking lot, a park), {len(prisms)} obstacles, {len(depressions)} pits and stairs, "
                     f"{len(people)} people"),
        extent=extent, terrain=terrain, prisms=tuple(prisms), depressions=tuple(depressions), people=people,
        path=routes[0], rotation_deg=float(u(0.0, 360.0)), shift_en_m=(float(u(-200, 200)), float(u(-200, 200))),
        routes=routes, comes_and_goes=tuple(parked), close_past_m=CLOSE_PAST_M,
    )


def _walkers(rng: np.random.Generator, layout: _Layout) -> tuple[Person, ...]:
    """Two to four people on every walkway: along it, across it, in groups, standing then leaving."""
    out: list[Person] = []
    u = rng.uniform
    for a, b in layout.segments():
        along = (b - a) / np.linalg.norm(b - a)
        normal = np.array([-along[1], along[0]])
        length = float(np.linalg.norm(b - a))
        for _ in range(int(rng.integers(2, 5))):
            pattern = rng.choice(["along", "across", "group", "stands then leaves"], p=[0.45, 0.3, 0.1, 0.15])
            speed, height = u(0.7, 1.5), u(1.5, 1.9)
            s0 = u(JUNCTION_CLEAR_M, length - JUNCTION_CLEAR_M)
            side = rng.choice([-1.0, 1.0]) * u(1.6, 2.4)
            if pattern == "along":
                p0, p1 = a + normal * side + along * u(0, length / 2), a + normal * side + along * u(length / 2, length)
                out.append(Person(tuple(p0), tuple(p1), speed, u(0, 2), height_m=height))
            elif pattern == "across":
                c = a + along * s0
                out.append(Person(tuple(c - normal * 7.0), tuple(c + normal * 7.0), speed, u(0, 2), height_m=height))
            elif pattern == "group":
                for m in range(int(rng.integers(2, 4))):
                    c = a + along * (s0 + 0.6 * m)
                    out.append(Person(tuple(c - normal * 6.0), tuple(c + normal * 6.0 + along * u(-1, 1)), speed,
                                      0.1 * m, height_m=height))
            else:
                c = a + along * s0 + normal * side
                out.append(Person(tuple(c), tuple(c + normal * np.sign(side) * 6.0 + along * u(-3, 3)), speed,
                                  start_s=u(30.0, 600.0), once=True, height_m=height))
    return tuple(out)


def on_route(scene: Scene, route: int) -> Scene:
    """The scene driven along its `route`-th drive (a campus's, round one block)."""
    if not scene.routes:
        raise ValueError(f"scene {scene.name} has one drive; --route is for a campus scene (campus-SEED)")
    if not 0 <= route < len(scene.routes):
        raise ValueError(f"scene {scene.name} has routes 0-{len(scene.routes) - 1}, not {route}")
    return replace(scene, path=scene.routes[route])


def on_day(scene: Scene, days_later: float) -> Scene:
    """The scene as it stands on that day: each car that comes and goes is parked with chance
    PARK_CHANCE, drawn from the scene and the day (whole days), so two drives of one day agree."""
    if not scene.comes_and_goes:
        return scene
    day = int(np.floor(days_later))
    seed = int(scene.name.rsplit("-", 1)[-1]) if scene.name.rsplit("-", 1)[-1].isdigit() else 0
    rng = np.random.default_rng([seed, day, 7])
    gone = {n for n in scene.comes_and_goes if rng.random() >= PARK_CHANCE}
    return replace(scene, prisms=tuple(p for p in scene.prisms if p.name not in gone))
