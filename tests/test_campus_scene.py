"""The simulated campus (`campus-SEED`): its size, its drives and how they overlap, what stands clear of
them, the cars that come and go, and a drive of it simulated without a campus-sized raster."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from click.testing import CliRunner
from shapely.geometry import LineString

from navgis.cli.main import cli
from navgis.sim.campus_scene import PARK_CHANCE, campus_scene, on_day, on_route
from navgis.sim.generator import CORRIDOR_M
from navgis.sim.scene import scene_named


@pytest.fixture(scope="module")
def campus():
    return campus_scene(0)


def test_a_campus_is_campus_sized_and_a_seed_gives_one_campus(campus):
    x0, y0, x1, y1 = campus.extent
    assert x1 - x0 >= 600 and y1 - y0 >= 400
    again, other = campus_scene(0), campus_scene(1)
    assert again.description == campus.description
    assert all(p.footprint.equals(q.footprint) for p, q in zip(again.prisms, campus.prisms))
    assert other.description != campus.description
    kinds = {p.kind for p in campus.prisms}
    assert {"wall", "car", "curb", "post", "palm", "bench", "glass"} <= kinds, kinds
    names = " ".join(d.name for d in campus.depressions)
    assert "stairs down" in names and "pit" in names
    assert len(campus.people) >= 40
    # along a walkway the ground climbs terraces on ramps no steeper than 8 %, and steps only at the
    # raised crossings the car climbs (5-10 cm)
    xs = np.arange(x0 + 50, x1 - 50, 0.5)
    for y in (campus.terrain.walks_y[0], campus.terrain.walks_y[1]):
        dz = np.abs(np.diff(campus.ground(xs, np.full_like(xs, y))))
        assert dz.sum() > 0.8
        steps = dz > 0.08 * 0.5 + 0.005
        assert steps.sum() <= 8 and np.all(dz[steps] <= 0.105)
    assert all(rise / (x1 - x0) <= 0.08 + 1e-9 for x0, x1, rise in campus.terrain.ramps_x)


def test_the_drives_overlap_one_another_and_nothing_stands_in_them(campus):
    lines = [LineString(r) for r in campus.routes]
    assert len(lines) == 8
    assert all(550 < ln.length < 800 for ln in lines)          # about 10 minutes each at 1 m/s
    for k in range(1, len(lines)):
        shared = max(lines[k].intersection(lines[j].buffer(1.0)).length for j in range(k))
        assert shared > 100.0, k                                # each shares a walkway with one before it
    corridor = shapely.union_all([ln.buffer(CORRIDOR_M - 0.05) for ln in lines])
    tree = shapely.STRtree([p.footprint for p in campus.prisms])
    assert len(tree.query(corridor, predicate="intersects")) == 0
    stands = [p.footprint for p in campus.prisms]
    assert abs(shapely.union_all(stands).area - sum(f.area for f in stands)) < 1e-6 * sum(f.area for f in stands)
    assert on_route(campus, 3).path is campus.routes[3]
    with pytest.raises(ValueError, match="routes 0-7"):
        on_route(campus, 8)


def test_parked_cars_come_and_go_from_day_to_day(campus):
    day0, day0_again, day3 = on_day(campus, 0.2), on_day(campus, 0.9), on_day(campus, 3.0)
    names = lambda s: {p.name for p in s.prisms if p.name in campus.comes_and_goes}  # noqa: E731
    assert names(day0) == names(day0_again)                     # one day, one car park
    assert names(day0) != names(day3)
    share = len(names(day3)) / len(campus.comes_and_goes)
    assert abs(share - PARK_CHANCE) < 0.15
    assert len(day3.prisms) - len(names(day3)) == len(campus.prisms) - len(campus.comes_and_goes)


def test_the_campus_ground_on_a_grid_is_the_ground_at_its_points(campus):
    t = campus.terrain
    for x0, y0 in [d.footprint.bounds[:2] for d in campus.depressions[:2]] + [t.raised[0][:2], (t.ramps_x[0][0], 5.0)]:
        xs, ys = x0 - 2 + (np.arange(300) + 0.5) * 0.02, y0 - 2 + (np.arange(250) + 0.5) * 0.02
        yy, xx = np.meshgrid(ys, xs, indexing="ij")
        np.testing.assert_allclose(t.on_grid(xs, ys), t(xx, yy), atol=1e-9)


def test_a_campus_drive_is_simulated_in_windows_not_a_campus_raster(monkeypatch):
    import navgis.sim.raycast as raycast
    from navgis.sim.simulate import SimOptions, simulate

    built = []
    real = raycast.rasterise
    monkeypatch.setattr(raycast, "rasterise", lambda *a, **k: built.append(a[2]) or real(*a, **k))
    survey, truth = simulate(SimOptions(scene="campus-0", seed=2, route=5, duration_s=12.0))
    assert built and None not in built
    assert all(w[2] - w[0] < 150 and w[3] - w[1] < 150 for w in built)
    assert survey.provenance["route"] == 5
    assert sum(o.observed for o in truth.obstacles) >= 1
    assert np.isfinite(survey.horizontal.ranges_m).mean() > 0.3   # walls and furniture within 30 m
    # the drive starts at its block's corner of the campus, and the truth is in its own local frame
    start = scene_named("campus-0").routes[5][0]
    assert np.hypot(*truth.trajectory.xyz_m[0, :2]) < 1e-6 and np.all(np.isfinite(start))


def test_the_command_line_names_a_route_a_campus_does_not_have(tmp_path):
    out = CliRunner().invoke(cli, ["simulate", "-o", str(tmp_path / "a.mcap"), "--scene", "campus-0", "--route", "9"])
    assert out.exit_code == 2 and "routes 0-7" in out.output
    out = CliRunner().invoke(cli, ["simulate", "-o", str(tmp_path / "a.mcap"), "--scene", "plaza", "--route", "1"])
    assert out.exit_code == 2 and "campus scene" in out.output


def test_a_campus_change_names_things_whose_names_have_spaces(campus):
    from navgis.sim.scene import changed

    bench = next(p for p in campus.prisms if p.kind == "bench")
    assert " " in bench.name
    after = changed(campus, (f"move {bench.name} 1.5,0", "add new box 1,2 0.8,0.8 0.6", f"remove {campus.comes_and_goes[0]}"))
    moved = next(p for p in after.prisms if p.name == bench.name)
    assert moved.footprint.centroid.x == pytest.approx(bench.footprint.centroid.x + 1.5)
    assert any(p.name == "new box" for p in after.prisms)
    assert not any(p.name == campus.comes_and_goes[0] for p in after.prisms)
    with pytest.raises(ValueError, match="has no 'bench 99999'"):
        changed(campus, ("move bench 99999 1,0",))
