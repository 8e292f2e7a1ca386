"""Ground on levels the vehicle cannot drive onto: relabelled, not drawn navigable."""

import numpy as np

from navgis.model import PointCloud, TerrainClass, TerrainLabels, Trajectory
from navgis.process import reachable_levels

G, O, N = int(TerrainClass.GROUND), int(TerrainClass.OBSTACLE), int(TerrainClass.NEGATIVE)


def _patch(x0, x1, y0, y1, z, rng, spacing=0.05):
    x, y = np.meshgrid(np.arange(x0, x1, spacing), np.arange(y0, y1, spacing))
    return np.column_stack([x.ravel(), y.ravel(), z + rng.normal(0, 0.005, x.size)])


def _cloud(parts, stamps_s=None):
    xyz = np.vstack([p for p, _ in parts]).astype(np.float32)
    labels = np.concatenate([np.full(len(p), lab, np.uint8) for p, lab in parts])
    n = len(xyz)
    t = np.arange(n, dtype=np.int64) if stamps_s is None else (np.asarray(stamps_s) * 1e9).astype(np.int64)
    cloud = PointCloud(xyz, t, np.zeros(n, np.int32), np.zeros((n, 3), np.float32))
    return cloud, TerrainLabels(labels, "grid", np.zeros(n, np.float32))


def _path(xy, stamps_s=None):
    xy = np.asarray(xy, np.float64)
    t = np.arange(len(xy), dtype=np.int64) if stamps_s is None else (np.asarray(stamps_s) * 1e9).astype(np.int64)
    return Trajectory.planar(t, xy[:, 0], xy[:, 1], np.zeros(len(xy)))


def unreachable_levels(cloud, labels, path_xy, max_step_m):
    return reachable_levels.unreachable_levels(cloud, labels, _path(path_xy), max_step_m)


def _scene(rng):
    """A drive along y = 0 over paving (y -3..4); beside it a platform 0.18 m up whose far side was
    never seen, its face's lower half seen in cells of its own and labelled ground (under a step);
    at y < -3 a raised pavement 0.10 m up the car can climb; a court 0.6 m down at x > 10 beyond
    a 0.5 m wall; and, beyond a second wall, ground at the paving's own level."""
    face = np.column_stack([rng.uniform(0, 10, 800), rng.uniform(4.0, 4.2, 800), rng.uniform(0.03, 0.14, 800)])
    wall = np.column_stack([rng.uniform(-5, 0, 300), np.full(300, 6.0), rng.uniform(0.2, 0.5, 300)])
    parts = {
        "paving": (_patch(-5, 10, -3, 4, 0.0, rng), G),
        "platform": (_patch(0, 10, 4.225, 5.7, 0.18, rng), G),
        "face": (face, G),
        "pavement": (_patch(-5, 10, -5, -3, 0.10, rng), G),
        "wall": (wall, O),
        "beyond wall": (_patch(-5, 0, 6.2, 7.5, 0.0, rng), G),
        "court": (_patch(10.4, 13, -3, 4, -0.6, rng), G),
        "court wall": (np.column_stack([np.full(300, 10.2), rng.uniform(-3, 4, 300), rng.uniform(0.2, 0.5, 300)]), O),
    }
    return parts


def test_a_platform_behind_a_kerb_and_a_court_below_are_not_reachable_a_climbable_kerb_is():
    rng = np.random.default_rng(3)
    parts = _scene(rng)
    cloud, labels = _cloud(list(parts.values()))
    path = np.column_stack([np.linspace(-4, 9, 50), np.zeros(50)])
    out = unreachable_levels(cloud, labels, path, max_step_m=0.15)
    k, of = 0, {}
    for name, (p, _) in parts.items():
        of[name] = out.labels[k:k + len(p)], out.height_above_ground_m[k:k + len(p)]
        k += len(p)
    lab, h = of["platform"]
    assert (lab == O).all() and np.allclose(h, 0.18, atol=0.03)     # a rise the car cannot climb
    lab, h = of["court"]
    assert (lab == N).all() and (h < -0.55).all() and (h > -0.75).all()  # a drop, below paving or pavement
    for name in ("paving", "pavement", "beyond wall"):              # climbable, or the same level
        assert (of[name][0] == G).all(), name
    assert (of["wall"][0] == O).all()


def test_a_kerb_s_face_is_not_a_ladder(monkeypatch):
    """The face's cells (returns 0.03-0.14 m up) are a rung between the paving and the platform:
    counted as a level, the flood climbs them and the platform stays ground."""
    parts = _scene(np.random.default_rng(3))
    cloud, labels = _cloud([parts["paving"], parts["face"], parts["platform"]])
    path = np.column_stack([np.linspace(-4, 9, 50), np.zeros(50)])
    top = slice(len(parts["paving"][0]) + len(parts["face"][0]), None)
    assert (unreachable_levels(cloud, labels, path, 0.15).labels[top] == O).all()
    monkeypatch.setattr(reachable_levels, "SPREAD_M", np.inf)
    assert (unreachable_levels(cloud, labels, path, 0.15).labels[top] == G).all()


def test_the_flood_starts_where_the_vehicle_drove():
    """Driven onto the platform (up a ramp off the drawn cloud), the platform is reachable and the
    paving, 0.18 m below and with no way down seen, is the drop."""
    rng = np.random.default_rng(4)
    parts = _scene(rng)
    cloud, labels = _cloud([parts["paving"], parts["platform"]])
    on_top = unreachable_levels(cloud, labels, np.array([[1.0, 4.8], [9.0, 4.8]]), 0.15)
    n = len(parts["paving"][0])
    assert (on_top.labels[:n] == N).all() and (on_top.labels[n:] == G).all()
    both = unreachable_levels(cloud, labels, np.array([[1.0, 4.8], [9.0, 4.8], [9.0, 0.0], [1.0, 0.0]]), 0.15)
    assert (both.labels == G).all()


def test_ground_laid_at_another_level_by_the_trajectory_is_not_a_platform():
    """A few seconds whose poses are 0.2 m high (a planar pose over a ramp's crest) lay the paving
    beside the path above where the rest of the survey saw it: against the whole survey a
    platform, against its own seconds the ground the car was driving on."""
    rng = np.random.default_rng(6)
    paving = _patch(-5, 10, -3, 0, 0.0, rng)
    lifted = _patch(2, 8, 0, 6, 0.2, rng)     # beside the path, seen only around t = 20 s
    cloud, labels = _cloud([(paving, G), (lifted, G)],
                           np.concatenate([np.linspace(0, 10, len(paving)), np.full(len(lifted), 20.0)]))
    t = np.linspace(0, 24, 100)
    path = _path(np.column_stack([np.linspace(-4, 9, 100), np.full(100, -1.0)]), t)
    beyond = np.concatenate([np.zeros(len(paving), bool), np.ones(len(lifted), bool)])
    whole = reachable_levels.unreachable_levels(cloud, labels, path, 0.15, slice_s=0)
    assert (whole.labels[beyond] == O).all()                            # the whole survey alone: a platform
    own = reachable_levels.unreachable_levels(cloud, labels, path, 0.15)
    assert (own.labels == G).all()


def test_nothing_to_flood_changes_nothing():
    rng = np.random.default_rng(5)
    cloud, labels = _cloud([(_patch(0, 2, 0, 2, 0.0, rng), O)])
    assert unreachable_levels(cloud, labels, np.zeros((3, 2)), 0.15) is labels
    cloud, labels = _cloud([(_patch(0, 2, 0, 2, 0.0, rng), G)])
    assert unreachable_levels(cloud, labels, np.full((2, 2), np.nan), 0.15) is labels


def test_the_open_scene_s_curb_at_seed_1_is_not_navigable():
    """open at seed 1: the car never sees behind its 0.18 m curb (16 × 1.5 m), whose top is ground
    at its own level: 14.6 m² of its 24 m² are navigable with terrain.reachable_levels off, terrain
    alone on the true trajectory."""
    from navgis import pipeline
    from navgis.config import load_config
    from navgis.sim.simulate import SimOptions, simulate

    survey, truth = simulate(SimOptions(scene="open", seed=1))
    curb = next(o for o in truth.obstacles if o.name == "curb").polygon
    area = {}
    for on in ("true", "false"):
        _, _, layers = pipeline.map_terrain(survey, truth.trajectory, load_config(None, [f"terrain.reachable_levels={on}"]))
        area[on] = layers.navigable.intersection(curb).area
    assert area["true"] < 0.5 and area["false"] > 10.0


def test_ground_that_rises_through_the_level_it_borders_is_no_platform(monkeypatch):
    """Beyond a strip no beam reached, ground seen tilted through the paving's level (-0.3 to
    +0.3 m: a bank the trajectory laid askew, random-23 end to end) is cut off from the path by
    the jump across the strip. It is no level the car cannot get onto, and stays ground."""
    rng = np.random.default_rng(7)
    x, y = np.meshgrid(np.arange(-5, 10, 0.05), np.arange(4, 6, 0.05))
    tilted = np.column_stack([x.ravel(), y.ravel(), 0.3 * (y.ravel() - 5) + rng.normal(0, 0.005, x.size)])
    cloud, labels = _cloud([(_patch(-5, 10, -3, 3, 0.0, rng), G), (tilted, G)])
    path = np.column_stack([np.linspace(-4, 9, 50), np.zeros(50)])
    assert (unreachable_levels(cloud, labels, path, 0.15).labels == G).all()
    monkeypatch.setattr(reachable_levels, "ONE_SIDE", 0.0)
    assert (unreachable_levels(cloud, labels, path, 0.15).labels != G).any()
