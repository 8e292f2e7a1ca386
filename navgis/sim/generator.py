"""Random campus patches from a seed (`--scene random-SEED`): what the three hand-made scenes do not
vary, so that no threshold is chosen on one place.

A drive loop of random size; around it, at random: obstacle kinds and sizes (posts, bollards,
benches, bins, planters, bike racks, parked cars, tree trunks, hedges, low walls, fences, glass
screens, a building), kerbs the car climbs (4-12 cm) and kerbs it cannot (17-25 cm), a ramp of
0-15 %, a bank beside the path (steeper than the car can drive past 15 degrees), pits; people
walking across, alongside, towards and away from the car, in groups, and standing still before
they leave. Everything that stands keeps clear
of the drive corridor. The heightfield simulator has no overhangs: canopies and covered passages
are not generated (see the note in the issue).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon, box

from .scene import Depression, Person, Prism, Scene, _circle, _flat, _loop, _rect

CORRIDOR_M = 1.3          # clear of the path's centre line on each side (the car is 0.5 m wide)
REACH_M = 6.5             # obstacles further from the path than this are never seen by the inclined laser
MAX_SLOPE_DEG = 15.0      # navgis's default vehicle.max_slope_deg: banks steeper are steep zones in the truth


@dataclass(frozen=True)
class Terrain:
    """Paving, a ramp along x, a bank beyond y = bank_y, and pits: a picklable terrain function."""

    ramp_x: tuple[float, float] = (0.0, 0.0)     # where the ramp starts and ends (level again after)
    ramp_slope: float = 0.0
    bank_y: float = np.inf
    bank_slope: float = 0.0
    pits: tuple[tuple[float, float, float, float, float], ...] = ()   # x0, y0, x1, y1, depth
    step_y: float = -np.inf          # a kerb the car can climb: the ground beyond y < step_y is raised
    step_m: float = 0.0

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        z = _flat(x, y) + np.clip(x - self.ramp_x[0], 0.0, self.ramp_x[1] - self.ramp_x[0]) * self.ramp_slope
        if np.isfinite(self.bank_y):
            z = z + np.clip(y - self.bank_y, 0.0, 6.0) * self.bank_slope
        if self.step_m:
            z = z + np.where(y < self.step_y, self.step_m, 0.0)
        for x0, y0, x1, y1, depth in self.pits:
            z = np.where((x >= x0) & (x <= x1) & (y >= y0) & (y <= y1), z - depth, z)
        return z


def _kinds(rng: np.random.Generator, cx: float, cy: float, angle: float) -> list[tuple[str, Polygon, float, str]]:
    """One random street-furniture item (or a rack of several) at (cx, cy): name, footprint, height, kind."""
    u = rng.uniform
    k = rng.choice(["post", "bollard", "bench", "bin", "planter", "rack", "car", "trunk", "hedge", "low wall",
                    "fence", "glass"], p=[.12, .12, .1, .08, .07, .05, .08, .12, .07, .07, .06, .06])
    if k in ("post", "bollard"):
        return [(k, _circle(cx, cy, u(0.04, 0.08) if k == "post" else u(0.08, 0.14)), u(0.6, 1.3), "post")]
    if k == "bench":
        return [(k, _rect(cx, cy, u(1.2, 2.0), u(0.4, 0.6), angle), u(0.4, 0.5), "bench")]
    if k == "bin":
        return [(k, _circle(cx, cy, u(0.2, 0.35)), u(0.8, 1.1), "box")]
    if k == "planter":
        return [(k, _rect(cx, cy, u(1.0, 3.0), u(0.6, 1.5), angle), u(0.4, 0.8), "box")]
    if k == "rack":  # a bike rack: hoops of 5 cm tube, 0.6 m apart
        n, along = int(rng.integers(3, 7)), u(0.0, np.pi)
        return [(f"rack hoop {i}", _rect(cx + (i - n / 2) * 0.6 * np.cos(along), cy + (i - n / 2) * 0.6 * np.sin(along),
                                         0.05, 0.8, np.rad2deg(along)), 0.8, "post") for i in range(n)]
    if k == "car":
        return [(k, _rect(cx, cy, 4.2, 1.8, angle), u(1.4, 1.6), "car")]
    if k == "trunk":
        return [(k, _circle(cx, cy, u(0.1, 0.35)), u(4.0, 8.0), "palm")]
    if k == "hedge":
        return [(k, _rect(cx, cy, u(2.0, 8.0), u(0.6, 1.2), angle), u(0.8, 1.5), "hedge")]
    if k == "low wall":
        return [(k, _rect(cx, cy, u(3.0, 10.0), u(0.2, 0.3), angle), u(0.3, 0.8), "wall")]
    if k == "fence":
        return [(k, _rect(cx, cy, u(4.0, 10.0), 0.05, angle), u(1.0, 2.0), "fence")]
    return [(k, _rect(cx, cy, u(2.0, 5.0), 0.02, angle), u(1.5, 2.5), "glass")]


def _people(rng: np.random.Generator, x0: float, x1: float, y0: float, y1: float) -> tuple[Person, ...]:
    """2-5 walkers in the patterns a campus has, each near enough to the drive to be seen."""
    out: list[Person] = []
    u = rng.uniform
    for _ in range(int(rng.integers(2, 6))):
        pattern = rng.choice(["across", "alongside", "towards", "away", "group", "stands then leaves"])
        speed, height = u(0.7, 1.5), u(1.5, 1.9)
        side = rng.choice([y0 - u(0.8, 2.0), y1 + u(0.8, 2.0)])
        if pattern == "across":
            x = u(x0, x1)
            out.append(Person((x, y0 - 5.0), (x, y1 + 5.0), speed, u(0, 1), height_m=height))
        elif pattern in ("alongside", "towards", "away"):
            a, b = (x0, x1) if pattern != "towards" else (x1, x0)
            out.append(Person((a, side), (b, side), speed if pattern != "away" else 0.5 * speed, u(0, 1), height_m=height))
        elif pattern == "group":
            x, n = u(x0, x1), int(rng.integers(2, 4))
            for i in range(n):
                out.append(Person((x + 0.6 * i, y0 - 4.0), (x + 0.6 * i + u(-1, 1), y1 + 4.0), speed, 0.1 * i, height_m=height))
        else:
            x = u(x0, x1)
            out.append(Person((x, side), (x + u(-3, 3), side + np.sign(side - y0) * 6.0), speed, start_s=u(10.0, 60.0),
                              once=True, height_m=height))
    return tuple(out)


def random_scene(seed: int) -> Scene:
    rng = np.random.default_rng(seed)
    u = rng.uniform
    length, width = u(22.0, 40.0), u(3.5, 7.0)
    path = _loop(0.0, length, 0.0, width, width / 2)
    line = LineString(np.vstack([path, path[:1]]))
    corridor = line.buffer(CORRIDOR_M)
    reach = line.buffer(REACH_M)
    extent = (-width / 2 - 9.0, -9.0, length + width / 2 + 9.0, width + 9.0)
    ramp = (0.0, 0.0)
    slope = 0.0
    if rng.random() < 0.5:
        a = u(2.0, length - 10.0)
        ramp, slope = (a, a + u(5.0, 10.0)), u(0.02, 0.15)
    bank_y, bank_slope, steep = np.inf, 0.0, ()
    if rng.random() < 0.4:
        bank_y, bank_slope = width + u(2.0, 4.0), u(0.05, 0.35)
        if np.rad2deg(np.arctan(bank_slope)) > MAX_SLOPE_DEG:
            steep = (box(extent[0], bank_y, extent[2], bank_y + 6.0),)
    taken: list[Polygon] = [corridor] + list(steep)
    depressions, pits = [], []
    for i in range(int(rng.integers(0, 3))):
        for _ in range(50):
            cx, cy = u(1.0, length - 1.0), rng.choice([u(-4.5, -2.0), u(width + 2.0, width + 4.5)])
            w, d, depth = u(0.8, 2.0), u(0.8, 2.0), u(0.3, 0.8)
            fp = box(cx - w / 2, cy - d / 2, cx + w / 2, cy + d / 2)
            if not any(fp.buffer(0.5).intersects(t) for t in taken):
                taken.append(fp)
                depressions.append(Depression(f"pit{i}", fp, depth))
                pits.append((cx - w / 2, cy - d / 2, cx + w / 2, cy + d / 2, depth))
                break
    prisms: list[Prism] = []
    step_y, step_m = -np.inf, 0.0
    if rng.random() < 0.3:  # a kerb the car climbs (4-12 cm, below vehicle.max_step_m): a raised pavement
        step_y, step_m = -u(1.6, 2.5), u(0.04, 0.12)
    elif rng.random() < 0.5:  # a kerb it cannot (17-25 cm): an obstacle. Not 12-17 cm, where the threshold decides.
        y = rng.choice([-u(1.6, 2.5), width + u(1.6, 2.5)])
        fp = box(u(0.0, 5.0), y - 0.1, u(length - 5.0, length), y + 0.1)
        if not any(fp.intersects(t) for t in taken[1:]):
            prisms.append(Prism("kerb", fp, u(0.17, 0.25), "curb"))
            taken.append(fp)
    if rng.random() < 0.5:  # a building along one side, beyond what the inclined laser reaches
        y = rng.choice([-8.5, width + 8.0])
        prisms.append(Prism("building", box(extent[0], y, extent[2], y + 0.5), 6.0, "wall"))
    area = reach.difference(corridor).area
    target = int(area * u(0.02, 0.06))   # 2-6 items per 100 m² around the drive
    for _ in range(target * 20):
        if sum(p.name != "kerb" and p.name != "building" for p in prisms) >= target:
            break
        cx, cy = u(extent[0], extent[2]), u(extent[1], extent[3])
        items = _kinds(rng, cx, cy, u(0.0, 180.0))
        fps = [fp for _, fp, _, _ in items]
        union = shapely.union_all(fps)
        if not reach.contains(union) or any(union.buffer(0.3).intersects(t) for t in taken):
            continue
        for name, fp, h, kind in items:
            prisms.append(Prism(f"{name} {len(prisms)}", fp, float(h), kind))
        taken.append(union)
    kinds = sorted({p.kind for p in prisms})
    return Scene(
        name=f"random-{seed}",
        description=(f"random patch {seed}: a {length:.0f} x {width:.1f} m loop, {len(prisms)} obstacles ({', '.join(kinds)}), "
                     f"{len(depressions)} pits, ramp {100 * slope:.0f} %, bank {100 * bank_slope:.0f} %"
                     + (f", a {100 * step_m:.0f} cm kerb to climb" if step_m else "")),
        extent=extent, terrain=Terrain(ramp, slope, bank_y, bank_slope, tuple(pits), step_y, step_m), prisms=tuple(prisms),
        depressions=tuple(depressions), people=_people(rng, 0.0, length, 0.0, width), path=path,
        rotation_deg=float(u(0.0, 360.0)), shift_en_m=(float(u(-50, 50)), float(u(-50, 50))), steep_zones=steep,
    )
