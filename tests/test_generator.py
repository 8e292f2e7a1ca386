"""The random campus patches (`random-SEED`) and the simulated Hokuyos' real-world ways."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import LineString

from navgis.model.laser import URG_04LX
from navgis.sim.generator import CORRIDOR_M, REACH_M, random_scene
from navgis.sim.scene import Person, scene_named
from navgis.sim.simulate import SimOptions, _sensor_effects, simulate


def test_a_seed_gives_one_patch_and_seeds_differ():
    a, b, c = random_scene(5), random_scene(5), random_scene(6)
    assert a.description == b.description and len(a.prisms) == len(b.prisms)
    assert all(p.footprint.equals(q.footprint) for p, q in zip(a.prisms, b.prisms))
    assert a.description != c.description


def test_patches_vary_what_the_named_scenes_do_not_and_keep_the_drive_clear():
    kinds, people, ramps, banks, pits, steep, steps = set(), 0, 0, 0, 0, 0, 0
    for seed in range(20):
        s = random_scene(seed)
        line = LineString(np.vstack([s.path, s.path[:1]]))
        corridor, reach = line.buffer(CORRIDOR_M - 0.05), line.buffer(REACH_M + 0.05)
        for p in s.prisms:
            if p.name != "building":
                assert not p.footprint.intersects(corridor), (seed, p.name)
                assert reach.contains(p.footprint), (seed, p.name)
        # no two obstacles overlap (their truth areas would count twice)
        stands = [p.footprint for p in s.prisms]
        assert abs(shapely.union_all(stands).area - sum(f.area for f in stands)) < 1e-6, seed
        kinds |= {p.kind for p in s.prisms}
        people += len(s.people)
        ramps += s.terrain.ramp_slope > 0
        banks += np.isfinite(s.terrain.bank_y)
        pits += len(s.depressions)
        steep += len(s.steep_zones)
        steps += s.terrain.step_m > 0
        assert all(p.height_m >= 0.17 for p in s.prisms if p.kind == "curb")   # a kerb in the truth is one the car cannot climb
        assert s.terrain.ramp_slope <= 0.15
    assert {"post", "bench", "box", "car", "palm", "hedge", "wall", "fence", "glass", "curb"} <= kinds
    assert people >= 40 and ramps >= 5 and banks >= 4 and pits >= 10 and steep >= 1 and steps >= 2


def test_a_person_can_stand_and_then_leave():
    p = Person((0.0, 0.0), (0.0, 6.0), speed_mps=1.0, start_s=20.0, once=True)
    xy = p.position(np.array([0.0, 19.9, 23.0, 26.0, 100.0]))
    np.testing.assert_allclose(xy[:2], [[0, 0], [0, 0]])
    np.testing.assert_allclose(xy[2:], [[0, 3.0], [0, 6.0], [0, 6.0]])


def test_the_sensor_effects_are_those_of_a_real_hokuyo():
    rng = np.random.default_rng(0)
    beams = URG_04LX.beam_count
    n = 400
    # a wall at 2 m on the left half of each scan and one at 4 m on the right: one depth edge per scan
    r = np.where(np.arange(beams) < beams // 2, 2.0, 4.0)[None, :].repeat(n, 0).ravel()
    codes = np.array([0, 0, 1, 2, 3], dtype=np.int8)   # ids 1 plain, 2 glass, 3 car, 4 hedge
    for hit_id, kind in ((1, "plain"), (2, "glass"), (3, "car"), (4, "hedge")):
        out = _sensor_effects(r, np.full(r.shape, hit_id), URG_04LX, codes, rng).reshape(n, beams)
        returned = np.isfinite(out).mean()
        if kind == "glass":
            assert 0.07 < returned < 0.13
        elif kind == "car":
            assert 0.65 < returned < 0.75
        else:
            assert returned == 1.0
        if kind == "hedge":   # from inside the foliage: longer, never shorter than the surface (beyond noise)
            assert np.mean(out[:, :beams // 2 - 1] > 2.1) > 0.3
    plain = _sensor_effects(r, np.ones(r.shape, int), URG_04LX, codes, rng).reshape(n, beams)
    edge = plain[:, beams // 2 - 1]                  # the beam before the jump: half of them mixed
    mixed = (edge > 2.1) & (edge < 3.9)
    assert 0.35 < mixed.mean() < 0.65
    near, far = plain[:, 10:200], plain[:, -200:-10]
    assert np.std(far - 4.0) > 0.9 * np.std(near - 2.0)   # noise grows with range (past 4 m)


def test_a_random_patch_simulates_end_to_end():
    survey, truth = simulate(SimOptions(scene="random-3", seed=3, duration_s=15.0, sensor_effects=True))
    assert survey.provenance["scene"] == "random-3"
    assert len(survey.inclined) > 100 and truth.observed.area > 50
    assert scene_named("random-3").description.startswith("random patch 3")
