"""Campus scenes for the simulator, modelled on the originating thesis's three test zones.

A scene lives in its own "scene frame" (metres, z up). Static geometry is a terrain function
plus vertical prisms (pillars, walls, benches, curbs); people are moving cylinders. The scene
frame is placed on the Earth by a rotation and a shift into local east/north at a real
Universidade de Aveiro campus position.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Literal

import numpy as np
import shapely
from shapely.geometry import Point, Polygon, box

# Campus Universitário de Santiago, Aveiro (near the Department of Electronics).
AVEIRO_LAT_DEG = 40.63314
AVEIRO_LON_DEG = -8.65937


@dataclass(frozen=True)
class Prism:
    """A vertical extrusion of `footprint` up to `height_m` above the ground beneath it."""

    name: str
    footprint: Polygon
    height_m: float
    kind: Literal["pillar", "palm", "bench", "wall", "curb", "box", "post", "car", "hedge", "fence", "glass"] = "box"


@dataclass(frozen=True)
class Depression:
    """Ground that drops away (stairs down, pits): a negative obstacle, in the terrain function."""

    name: str
    footprint: Polygon
    depth_m: float


@dataclass(frozen=True)
class Person:
    """Walks back and forth between two points at `speed_mps`, starting at `phase` (0..1) of a leg;
    or, `once`, stands at `a` until `start_s`, walks to `b` and stays there."""

    a: tuple[float, float]
    b: tuple[float, float]
    speed_mps: float = 1.2
    phase: float = 0.0
    radius_m: float = 0.25
    height_m: float = 1.75
    start_s: float = 0.0
    once: bool = False

    def position(self, t_s: np.ndarray) -> np.ndarray:
        a, b = np.asarray(self.a), np.asarray(self.b)
        leg = float(np.linalg.norm(b - a))
        if self.once:
            f = np.clip((np.asarray(t_s) - self.start_s) * self.speed_mps / leg, 0.0, 1.0)
        else:
            s = (np.asarray(t_s) * self.speed_mps / leg + self.phase) % 2.0
            f = np.where(s <= 1.0, s, 2.0 - s)
        return a + (b - a) * f[..., None]


@dataclass(frozen=True)
class Scene:
    name: str
    description: str
    extent: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax of the scene frame
    terrain: Callable[[np.ndarray, np.ndarray], np.ndarray]
    prisms: tuple[Prism, ...]
    depressions: tuple[Depression, ...]
    people: tuple[Person, ...]
    path: np.ndarray  # waypoints (N, 2) the car drives through, in order
    rotation_deg: float  # scene x axis, counter-clockwise from east
    shift_en_m: tuple[float, float] = (0.0, 0.0)
    steep_zones: tuple[Polygon, ...] = field(default_factory=tuple)
    # A campus (sim/campus_scene.py) has many drives, one per survey (`path` is the first), and
    # things that come and go from day to day (parked cars, by name).
    routes: tuple[np.ndarray, ...] = ()
    comes_and_goes: tuple[str, ...] = ()
    close_past_m: float = 0.0   # drive on this far past the loop's start (driven_past)

    def ground(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Terrain height without prisms, including depressions."""
        return self.terrain(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))

    def scene_to_en(self, xy: np.ndarray) -> np.ndarray:
        c, s = np.cos(np.deg2rad(self.rotation_deg)), np.sin(np.deg2rad(self.rotation_deg))
        xy = np.asarray(xy, dtype=np.float64)
        return np.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], axis=-1) + self.shift_en_m


def _flat(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    # Paving is not a mathematical plane: a few millimetres of long-wave unevenness.
    return 0.004 * np.sin(0.7 * x) * np.cos(0.5 * y)


def _rect(cx: float, cy: float, w: float, d: float, angle_deg: float = 0.0) -> Polygon:
    r = box(cx - w / 2, cy - d / 2, cx + w / 2, cy + d / 2)
    return shapely.affinity.rotate(r, angle_deg, origin=(cx, cy)) if angle_deg else r


def _circle(cx: float, cy: float, r: float) -> Polygon:
    return Point(cx, cy).buffer(r, quad_segs=16)


def _loop(x0: float, x1: float, y0: float, y1: float, r: float, step: float = 0.25) -> np.ndarray:
    """A rounded-rectangle drive: out along y0, back along y1, turning with radius r."""
    pts = []
    for x in np.arange(x0, x1, step):
        pts.append((x, y0))
    cy = (y0 + y1) / 2
    rr = (y1 - y0) / 2
    for a in np.linspace(-np.pi / 2, np.pi / 2, int(np.pi * rr / step)):
        pts.append((x1 + rr * np.cos(a), cy + rr * np.sin(a)))
    for x in np.arange(x1, x0, -step):
        pts.append((x, y1))
    for a in np.linspace(np.pi / 2, 1.5 * np.pi, int(np.pi * rr / step)):
        pts.append((x0 + rr * np.cos(a), cy + rr * np.sin(a)))
    del r
    return np.asarray(pts)


def plaza() -> Scene:
    """Zone 1: paving with round and rectangular pillars, palm trunks, benches and a building wall."""
    prisms: list[Prism] = []
    # Building along the north edge, with buttresses every 6 m so the wall has features along it.
    prisms.append(Prism("building", box(-6, 11, 52, 16), 6.0, "wall"))
    for i, x in enumerate(np.arange(-3, 50, 6.0)):
        prisms.append(Prism(f"buttress{i}", box(x, 10.6, x + 0.6, 11.0), 6.0, "wall"))
    for i, x in enumerate(np.arange(2, 48, 5.0)):
        prisms.append(Prism(f"pillar{i}", _circle(x, 6.5, 0.22), 3.5, "pillar"))
    for i, x in enumerate(np.arange(4, 46, 7.0)):
        prisms.append(Prism(f"square_pillar{i}", _rect(x, -6.0, 0.45, 0.45), 3.0, "pillar"))
    for i, (x, y) in enumerate([(7.5, 3.2), (16.0, -3.4), (24.5, 3.0), (33.0, -3.1), (41.0, 3.4)]):
        prisms.append(Prism(f"palm{i}", _circle(x, y, 0.19), 5.0, "palm"))
    for i, (x, y, a) in enumerate([(11.5, -1.8, 0.0), (28.0, 1.9, 0.0), (37.0, -5.0, 90.0), (20.0, 9.2, 0.0)]):
        prisms.append(Prism(f"bench{i}", _rect(x, y, 1.8, 0.5, a), 0.45, "bench"))
    prisms.append(Prism("planter", _rect(46.0, -9.0, 2.0, 1.0), 0.6, "box"))
    people = (
        Person((10.0, -8.0), (10.0, 9.0), 1.2, 0.1),
        Person((30.0, 9.0), (30.0, -8.0), 1.1, 0.55),
        Person((5.0, 4.5), (44.0, 4.5), 1.3, 0.3),
    )
    path = _loop(0.0, 42.0, -1.0, 4.5, 2.75)
    return Scene(
        name="plaza", description="paving with round and rectangular pillars, palm trunks, benches and a building wall",
        extent=(-8.0, -14.0, 54.0, 18.0), terrain=_flat, prisms=tuple(prisms), depressions=(), people=people,
        path=path, rotation_deg=23.0, shift_en_m=(12.0, -8.0),
    )


def _ramp_terrain(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    # An 8 % ramp from x = 8 to x = 20 rising 0.96 m, level beyond; the whole walkway slopes with it.
    along = np.clip(x - 8.0, 0.0, 12.0) * 0.08
    # A grass bank beside the path: rising at 20 % (11.3 degrees) from y = 3.5 to y = 9.5.
    bank = np.clip(y - 3.5, 0.0, 6.0) * 0.20
    grass = np.where(y > 3.5, 0.015 * np.sin(3.1 * x) * np.sin(2.3 * y) + 0.01 * np.sin(7.7 * x + 1.3 * y), 0.0)
    return along + bank + grass + _flat(x, y)


def ramp() -> Scene:
    """Zone 2: an inclined ramp along the path and a grass bank beside it."""
    g = _ramp_terrain
    prisms: list[Prism] = []

    prisms.append(Prism("building", box(-6, -12, 40, -7), 8.0, "wall"))
    for i, x in enumerate(np.arange(-2, 38, 5.0)):
        prisms.append(Prism(f"column{i}", box(x, -7.0, x + 0.5, -6.6), 8.0, "wall"))
    for i, x in enumerate(np.arange(1, 34, 6.0)):
        prisms.append(Prism(f"bollard{i}", _circle(x, -3.0, 0.1), 0.9, "post"))
    for i, x in enumerate([4.0, 15.0, 27.0]):
        prisms.append(Prism(f"lamp{i}", _circle(x, 3.0, 0.12), 4.0, "post"))
    for i, (x, y) in enumerate([(6.0, 7.0), (18.0, 6.5), (30.0, 7.5)]):
        prisms.append(Prism(f"tree{i}", _circle(x, y, 0.25), 6.0, "palm"))
    prisms.append(Prism("bin", _rect(22.0, -2.2, 0.6, 0.6), 0.9, "box"))
    prisms.append(Prism("bench", _rect(11.0, -4.8, 1.8, 0.5), 0.45, "bench"))
    people = (Person((12.0, -5.0), (12.0, 8.0), 1.0, 0.2), Person((2.0, 1.0), (34.0, 1.0), 1.3, 0.7))
    path = _loop(0.0, 32.0, -1.5, 2.0, 1.75)
    return Scene(
        name="ramp", description="an 8 % ramp along the path and a 20 % grass bank beside it",
        extent=(-8.0, -14.0, 42.0, 14.0), terrain=g, prisms=tuple(prisms), depressions=(), people=people,
        path=path, rotation_deg=-61.0, shift_en_m=(-20.0, 35.0),
    )


_STAIR = box(26.0, -9.0, 29.0, -4.0)     # five steps down, 0.6 m deep each along +x
_SUNKEN = box(29.0, -9.0, 36.0, -4.0)    # the lower court they lead to
_PIT = box(14.0, 3.2, 15.2, 4.4)          # a service pit by the path


def _open_terrain(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    z = _flat(x, y)
    in_y = (y >= -9.0) & (y <= -4.0)
    steps = np.floor((x - 26.0) / 0.6) + 1.0
    z = np.where(in_y & (x >= 26.0) & (x < 29.0), -0.17 * steps, z)
    z = np.where(in_y & (x >= 29.0) & (x <= 36.0), -0.85, z)
    z = np.where((x >= 14.0) & (x <= 15.2) & (y >= 3.2) & (y <= 4.4), -0.6, z)
    return z


def open_space() -> Scene:
    """Zone 3: big obstacles in an open space with few features, a staircase going down, a curb."""
    prisms = [
        Prism("kiosk", _rect(20.0, 9.0, 3.0, 3.0), 3.0, "box"),
        Prism("planter", _rect(40.0, 5.0, 4.0, 2.0), 0.6, "box"),
        Prism("sculpture", _circle(8.0, -7.0, 1.0), 2.5, "box"),
        Prism("curb", box(-4.0, 5.5, 12.0, 7.0), 0.18, "curb"),
        Prism("railing_post0", _circle(25.8, -9.2, 0.05), 1.0, "post"),
        Prism("railing_post1", _circle(25.8, -3.8, 0.05), 1.0, "post"),
        Prism("far_building", box(-6.0, 24.0, 60.0, 30.0), 10.0, "wall"),
    ]
    depressions = (
        Depression("stairs_down", _STAIR, 0.85),
        Depression("sunken_court", _SUNKEN, 0.85),
        Depression("service_pit", _PIT, 0.6),
    )
    people = (
        Person((16.0, -6.0), (16.0, 6.0), 1.2, 0.0),
        Person((44.0, -5.0), (30.0, 4.0), 1.0, 0.4),
        Person((2.0, -3.0), (48.0, -3.0), 1.4, 0.6),
    )
    path = _loop(0.0, 46.0, -2.0, 2.0, 2.0)
    return Scene(
        name="open", description="big obstacles in an open space with few features, stairs going down, a curb",
        extent=(-8.0, -14.0, 62.0, 32.0), terrain=_open_terrain, prisms=tuple(prisms), depressions=depressions,
        people=people, path=path, rotation_deg=112.0, shift_en_m=(40.0, 60.0),
    )


SCENES: dict[str, Callable[[], Scene]] = {"plaza": plaza, "ramp": ramp, "open": open_space}


def scene_named(name: str) -> Scene:
    """A hand-made scene by name, `random-SEED`: a random campus patch (sim/generator.py), or
    `campus-SEED`: a whole campus (sim/campus_scene.py)."""
    if name in SCENES:
        return SCENES[name]()
    if name.startswith("random-") and name[7:].isdigit():
        from .generator import random_scene

        return random_scene(int(name[7:]))
    if name.startswith("campus-") and name[7:].isdigit():
        from .campus_scene import campus_scene

        return _cached_campus(int(name[7:]), campus_scene)
    raise ValueError(f"unknown scene {name!r}; expected one of {', '.join(SCENES)}, random-SEED (e.g. random-7) "
                     "or campus-SEED (e.g. campus-0)")


_CAMPUSES: dict[int, Scene] = {}


def _cached_campus(seed: int, make: Callable[[int], Scene]) -> Scene:
    """A campus takes seconds to lay out and every survey of it needs it: made once per process."""
    if seed not in _CAMPUSES:
        _CAMPUSES.clear()
        _CAMPUSES[seed] = make(seed)
    return _CAMPUSES[seed]


def rerouted(scene: Scene, start_fraction: float = 0.0, reverse: bool = False) -> Scene:
    """The scene's loop started `start_fraction` of the way round (0..1), driven backwards if `reverse`:
    the same place surveyed again from its other end (the paths are closed loops)."""
    from dataclasses import replace

    path = scene.path
    if start_fraction % 1.0:
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        k = int(np.searchsorted(s, (start_fraction % 1.0) * s[-1]))
        path = np.concatenate([path[k:], path[1:k + 1]])
    if reverse:
        path = path[::-1]
    return replace(scene, path=np.ascontiguousarray(path))


def driven_past(scene: Scene) -> Scene:
    """The loop driven on `close_past_m` past where it began (after `rerouted`, which needs it closed)."""
    from dataclasses import replace

    if scene.close_past_m <= 0.0:
        return scene
    path = scene.path
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    return replace(scene, path=np.concatenate([path, path[1:int(np.searchsorted(s, scene.close_past_m))]]))


def changed(scene: Scene, changes: tuple[str, ...]) -> Scene:
    """The scene after works between two surveys, each change one of
    `move NAME DX,DY` (metres, scene frame), `remove NAME`, `add NAME X,Y W,D H` (a box W x D, H high)."""
    from dataclasses import replace

    prisms = {p.name: p for p in scene.prisms}
    for spec in changes:
        words = spec.split()
        name = ""
        try:   # a name may have spaces (a campus's "bench 164"): it is what lies between the verb and the numbers
            if words[0] == "move" and len(words) >= 3:
                name = " ".join(words[1:-1])
                dx, dy = (float(v) for v in words[-1].split(","))
                p = prisms[name]
                prisms[p.name] = replace(p, footprint=shapely.affinity.translate(p.footprint, dx, dy))
            elif words[0] == "remove" and len(words) >= 2:
                name = " ".join(words[1:])
                del prisms[name]
            elif words[0] == "add" and len(words) >= 5 and " ".join(words[1:-3]) not in prisms:
                name = " ".join(words[1:-3])
                x, y = (float(v) for v in words[-3].split(","))
                w, d = (float(v) for v in words[-2].split(","))
                prisms[name] = Prism(name, _rect(x, y, w, d), float(words[-1]), "box")
            else:
                raise ValueError
        except KeyError:
            raise ValueError(f"scene change {spec!r}: {scene.name} has no {name!r} "
                             f"(it has {', '.join(sorted(prisms)[:8])}, ...)") from None
        except (ValueError, IndexError):
            raise ValueError(f"scene change {spec!r}: expected 'move NAME DX,DY', 'remove NAME' or "
                             "'add NAME X,Y W,D H' (metres; a new name)") from None
    return replace(scene, prisms=tuple(prisms.values()))
