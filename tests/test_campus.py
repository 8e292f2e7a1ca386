"""Several surveys of one place as one map (#20): registered together, fused with the newest deciding,
and what changed listed with its dates. The issue's case: a place surveyed twice, the same loop
started from its other end and driven the other way three days later, a bench moved and a box
added between them."""

import json
import zipfile

import fiona
import numpy as np
import pytest
import shapely
from click.testing import CliRunner
from shapely.geometry import MultiPolygon, box

from navgis.campus import SurveyInput, build_campus
from navgis.cli.main import cli
from navgis.config import NavgisConfig
from navgis.geometry.fuse import fuse
from navgis.evaluate import placement_error, placement_shift
from navgis.geometry.georef import geometry_to_local, geometry_to_lonlat, local_to_lonlat, lonlat_to_local
from navgis.model import MapLayers, Obstacle
from navgis.sim.simulate import SimOptions, simulate
from validators import validate_gpkg, validate_kml

CHANGES = ("move bench1 0,-2.5", "add newbox 20,-2 0.8,0.8 0.6")
LATER = dict(days_later=3, start_fraction=0.5, reverse=True, changes=CHANGES)


@pytest.fixture(scope="module")
def twice():
    sa, ta = simulate(SimOptions(scene="plaza", seed=3, duration_s=70))
    sb, tb = simulate(SimOptions(scene="plaza", seed=4, duration_s=70, **LATER))
    # listed newest first: the campus orders them by their recordings' dates
    campus = build_campus([SurveyInput("later", NavgisConfig(), survey=sb), SurveyInput("earlier", NavgisConfig(), survey=sa)])
    return campus, ta, tb


def _in_earlier(poly, truth, ta):
    """A truth footprint of either drive in the earlier drive's local frame: the campus's (the reference's)."""
    return geometry_to_local(geometry_to_lonlat(poly, truth.georef), ta.georef)


def _ref(campus, geom):
    """A fused geometry (campus frame) in the earlier drive's local frame, where its truth is."""
    return geometry_to_local(geometry_to_lonlat(geom, campus.georef), campus.surveys[0].georef)


def _fused(campus):
    return [_ref(campus, o.polygon) for o in campus.fused.layers.obstacles]


def _hits(campus, poly):
    return [p for p in _fused(campus) if p.intersects(poly.buffer(0.15))]


def _drawings(campus, poly) -> int:
    """How many times the fused map draws what lies at `poly`: its pieces no more than one clustering
    cell apart (0.2 m, one empty cell between them) are one drawing in pieces, not two."""
    hits = shapely.union_all([p.buffer(0.105, quad_segs=1) for p in _hits(campus, poly)])
    return len(getattr(hits, "geoms", [hits])) if not hits.is_empty else 0


def test_the_later_drive_lands_on_the_earlier_and_both_are_dated(twice):
    campus, ta, tb = twice
    early, late = campus.surveys
    assert (early.name, late.name) == ("earlier", "later")
    assert early.start == "2026-05-12T10:15:00Z" and late.start == "2026-05-15T10:15:00Z"
    assert late.placed_by == "registered onto earlier"
    # the two placements must draw every true point of the earlier path alike, to 5 cm
    g = campus.georef
    at = lonlat_to_local(local_to_lonlat(ta.trajectory.xyz_m[::50, :2], ta.georef), g)
    a = placement_shift(at, placement_error(early.run.trajectory, early.georef, ta, g))
    b = placement_shift(at, placement_error(late.run.trajectory, late.georef, tb, g))
    assert np.sqrt(np.mean(np.sum((b - a) ** 2, axis=1))) < 0.05
    assert late.moved_m() > 0.5      # their own GPS had them this far apart


def test_the_moved_bench_only_where_it_stands_now_and_the_box_added(twice):
    campus, ta, tb = twice
    old = _in_earlier(next(o.polygon for o in ta.obstacles if o.name == "bench1"), ta, ta)
    new = _in_earlier(next(o.polygon for o in tb.obstacles if o.name == "bench1"), tb, ta)
    added = _in_earlier(next(o.polygon for o in tb.obstacles if o.name == "newbox"), tb, ta)
    assert not old.intersects(new)
    # (the later drive's own map draws the bench with a 4 dm2 piece of its edge one cell off)
    assert _drawings(campus, new) == 1 and _drawings(campus, added) == 1
    assert not any(p.intersects(old.difference(new.buffer(0.3))) for p in _fused(campus))
    later = [k for k, p in enumerate(_fused(campus)) if p.intersects(new)]
    assert [campus.fused.last_seen[k] for k in later] == [1]


def test_each_obstacle_drawn_once(twice):
    """The fused map doubles no obstacle that the later drive's own map does not."""
    campus, ta, tb = twice
    later = campus.surveys[1].run.layers
    from navgis.campus import in_frame

    own = in_frame(later, campus.surveys[1].georef, campus.surveys[0].georef).obstacles
    doubled, own_doubled, seen = 0, 0, 0
    for o in tb.obstacles:
        if not o.observed:
            continue
        poly = _in_earlier(o.polygon, tb, ta).buffer(0.15)
        seen += 1
        doubled += len(_hits(campus, poly)) > 1
        own_doubled += sum(ob.polygon.intersects(poly) for ob in own) > 1
    assert seen >= 15 and len(later.obstacles) >= 15
    assert doubled <= own_doubled


def test_every_change_found_with_its_dates(twice):
    campus, ta, tb = twice
    old = _in_earlier(next(o.polygon for o in ta.obstacles if o.name == "bench1"), ta, ta)
    new = _in_earlier(next(o.polygon for o in tb.obstacles if o.name == "bench1"), tb, ta)
    added = _in_earlier(next(o.polygon for o in tb.obstacles if o.name == "newbox"), tb, ta)
    found = {(c.change, c.before, c.after) for c in campus.fused.changes}
    assert len(campus.fused.changes) == 3, [(c.change, round(c.polygon.area, 2)) for c in campus.fused.changes]
    appeared = [_ref(campus, c.polygon) for c in campus.fused.changes if c.change == "appeared"]
    gone = [_ref(campus, c.polygon) for c in campus.fused.changes if c.change == "disappeared"]
    assert sorted(p.intersects(new) for p in appeared) == [False, True]
    assert sorted(p.intersects(added) for p in appeared) == [False, True]
    assert len(gone) == 1 and gone[0].intersection(old).area > 0.5 * old.area
    assert found == {("appeared", 0, 1), ("disappeared", 0, 1)}


def _layers(obstacles, covered):
    cov = MultiPolygon([covered])
    return MapLayers(tuple(Obstacle(p, "positive", 0.5, 500) for p in obstacles), cov, cov)


def test_fuse_rules_on_constructed_layers():
    """The newer survey decides where it looked; older obstacles survive where it did not."""
    pillar, bench, far = box(0, 0, 0.4, 0.4), box(3, 0, 4.8, 0.5), box(20, 0, 21, 1)
    older = _layers([pillar, bench, far], box(-5, -5, 25, 5))
    # the newer drive saw the pillar 2 cm off (and only its front half), the bench gone, a box new; not the far end
    newer = _layers([box(0.02, 0.0, 0.42, 0.2), box(6, 0, 6.6, 0.6)], box(-5, -5, 10, 0.2).union(box(-5, -5, 10, 5).difference(box(-1, 0.2, 1, 1))))
    f = fuse([older, newer])
    polys = [o.polygon for o in f.layers.obstacles]
    assert sum(p.intersects(pillar) for p in polys) == 1          # its back half merged into the newer front
    assert not any(p.intersects(bench) for p in polys)            # seen through: gone
    assert any(p.equals(far) for p in polys)                      # nobody looked again: kept, with its survey
    assert f.last_seen[[k for k, p in enumerate(polys) if p.equals(far)][0]] == 0
    assert sorted((c.change, round(c.polygon.area, 2)) for c in f.changes) == [("appeared", 0.36), ("disappeared", 0.9)]
    assert not f.layers.navigable.intersects(box(6.1, 0.1, 6.5, 0.5))


def test_a_car_parked_on_one_day_only_came_and_went_and_a_person_who_stood_is_no_change():
    """Three drives saw the same ground; only the middle one found a car's side (2.4 m long) and a
    person (0.5 m across) on it. The car appeared and went; the person is a passer-by."""
    ground = box(-6, -6, 12, 6)
    car, person = box(0, 0, 2.4, 0.3), box(6, 0, 6.5, 0.5)
    f = fuse([_layers([], ground), _layers([car, person], ground), _layers([], ground)])
    assert sorted((c.change, c.before, c.after) for c in f.changes if c.polygon.equals(car)) == [
        ("appeared", 0, 1), ("disappeared", 1, 2)]
    assert not [c for c in f.changes if c.polygon.intersects(person)]
    assert not f.layers.obstacles                     # the newest drive saw both places empty


def test_a_car_seen_front_and_back_on_two_days_is_one_obstacle():
    """A parked car (4.5 × 1.8 m): the older drive saw its back, the newer its front, and neither the
    ground under it. 1.2 m apart, the two pieces are one object, drawn as one polygon over the body
    no one saw into; two posts 1.2 m apart with the ground between them seen stay two."""
    car = box(0, 0, 4.5, 1.8)
    back, front = box(0, 0, 1.5, 1.8), box(2.7, 0, 4.5, 1.8)
    around = box(-6, -6, 12, 6)
    older = _layers([back, box(8, 0, 8.2, 0.2)], around.difference(box(1.5, 0, 4.5, 1.8)))
    newer = _layers([front, box(9.4, 0, 9.6, 0.2)],    # not the older post's place, but the ground beside it
                    box(1, -6, 12, 6).difference(box(0, 0, 2.7, 1.8)).difference(box(7.5, -0.5, 8.5, 0.7)))
    polys = [o.polygon for o in fuse([older, newer]).layers.obstacles]
    on_car = [p for p in polys if p.intersects(car)]
    assert len(on_car) == 1 and on_car[0].area > 0.95 * car.area
    assert sum(p.intersects(box(7.9, -0.1, 9.7, 0.3)) for p in polys) == 2


def test_the_cli_builds_a_campus_and_adds_a_survey(tmp_path):
    run = CliRunner()
    for name, args in (("a", ["--seed", "3"]), ("b", ["--seed", "4", "--days-later", "3", "--start-at", "0.5",
                                                     "--reverse"] + [x for c in CHANGES for x in ("--change", c)]),
                       ("c", ["--seed", "5", "--days-later", "9"])):
        r = run.invoke(cli, ["simulate", "-o", str(tmp_path / f"{name}.mcap"), "--scene", "plaza", "--duration", "45",
                             "-q"] + args)
        assert r.exit_code == 0, r.output
    project, gpkg, kmz = tmp_path / "campus.toml", tmp_path / "campus.gpkg", tmp_path / "campus.kmz"
    r = run.invoke(cli, ["export", str(tmp_path / "a.mcap"), str(tmp_path / "b.mcap"), "-o", str(gpkg), "-o", str(kmz),
                         "--save-project", str(project), "--jobs", "2"])
    assert r.exit_code == 0, r.output
    assert "b: 2026-05-15T10:15:00Z, processed, placed by registered onto a" in r.output
    assert validate_gpkg(gpkg) == ""
    assert validate_kml(zipfile.ZipFile(kmz).read("doc.kml")) == []
    assert {"changes", "surveys", "obstacles"} <= set(fiona.listlayers(gpkg))
    with fiona.open(gpkg, layer="changes") as layer:
        rows = [dict(f["properties"]) for f in layer]
    assert rows and all(r["before"] == "2026-05-12T10:15:00Z" and r["after"] == "2026-05-15T10:15:00Z" for r in rows)
    with fiona.open(gpkg, layer="obstacles") as layer:
        assert {f["properties"]["survey"] for f in layer} <= {"a", "b"}
    # one command adds a survey to the project and rebuilds
    r = run.invoke(cli, ["export", "--project", str(project), "--add", str(tmp_path / "c.mcap"), "--note", "a new week",
                         "-o", str(gpkg), "--overwrite"])
    assert r.exit_code == 0, r.output
    assert 'note = "a new week"' in project.read_text()
    assert "a: 2026-05-12T10:15:00Z, from the store" in r.output and "c: 2026-05-21T10:15:00Z, processed" in r.output
    with fiona.open(gpkg, layer="surveys") as layer:
        assert [f["properties"]["name"] for f in layer] == ["a", "b", "c"]
    r = run.invoke(cli, ["export", "--project", str(project), "--add", str(tmp_path / "c.mcap"), "-o", str(gpkg), "--overwrite"])
    assert r.exit_code != 0 and "listed twice" in r.output
    r = run.invoke(cli, ["export", "--project", str(project), "-o", str(tmp_path / "campus.tif")])
    assert r.exit_code == 1 and "campus.tif" in r.output and ".gpkg" in r.output and "Traceback" not in r.output


def test_a_bad_scene_change_is_named(tmp_path):
    r = CliRunner().invoke(cli, ["simulate", "-o", str(tmp_path / "x.mcap"), "--change", "move nosuch 1,0"])
    assert r.exit_code == 2 and "nosuch" in r.output and "bench0" in r.output
    assert not (tmp_path / "x.mcap").exists()
    r = CliRunner().invoke(cli, ["simulate", "-o", str(tmp_path / "x.mcap"), "--change", "shift bench0"])
    assert r.exit_code == 2 and "move NAME DX,DY" in r.output


def test_shapely_unchanged_by_fusion_of_one_survey():
    one = _layers([box(0, 0, 1, 1)], box(-2, -2, 2, 2))
    f = fuse([one])
    assert [o.polygon.equals(box(0, 0, 1, 1)) for o in f.layers.obstacles] == [True]
    assert f.changes == () and shapely.equals(f.layers.coverage, one.coverage)


def test_campus_project_errors_name_the_entry(tmp_path):
    from navgis.errors import ConfigError, InputError
    from navgis.project import load_campus_project, load_project

    p = tmp_path / "campus.toml"
    p.write_text('schema_version = 2\n[[surveys]]\npath = "gone.mcap"\n')
    with pytest.raises(InputError, match=r"\[\[surveys\]\] 1: .*gone.mcap is not there"):
        load_campus_project(p)
    (tmp_path / "a.mcap").write_bytes(b"")
    p.write_text('schema_version = 2\n[[surveys]]\npath = "a.mcap"\ndate = "monday"\n')
    with pytest.raises(ConfigError, match=r"surveys\]\] 1: unknown key\(s\) date"):
        load_campus_project(p)
    p.write_text('schema_version = 2\n[[surveys]]\npath = "a.mcap"\n[surveys.config.vehicle]\nwidht_m = 1\n')
    with pytest.raises(ConfigError, match="widht_m"):
        load_campus_project(p)
    p.write_text('schema_version = 2\n')
    with pytest.raises(ConfigError, match="lists no surveys"):
        load_campus_project(p)
    with pytest.raises(ConfigError, match="campus project"):
        load_project(p)


def test_a_survey_keeps_its_own_config_over_the_campus(tmp_path):
    from navgis.project import ProjectSurvey, load_campus_project, save_campus_project

    (tmp_path / "a.mcap").write_bytes(b"")
    (tmp_path / "b.mcap").write_bytes(b"")
    p = save_campus_project(tmp_path / "campus.toml", {"vehicle": {"width_m": 0.6}},
                            [ProjectSurvey(tmp_path / "a.mcap", "monday", NavgisConfig(), "first drive"),
                             ProjectSurvey(tmp_path / "b.mcap", "thursday", NavgisConfig(), "",
                                           {"georef": {"offset_e_m": 1.5}})])
    proj = load_campus_project(p)
    assert [s.name for s in proj.surveys] == ["monday", "thursday"] and proj.surveys[0].note == "first drive"
    assert proj.surveys[1].config.georef.offset_e_m == 1.5 and proj.surveys[0].config.georef.offset_e_m == 0.0
    assert all(s.config.vehicle.width_m == 0.6 for s in proj.surveys)
    assert '"a.mcap"' in p.read_text()          # relative, so the folder can move


def test_the_campus_picture(twice, tmp_path):
    from PIL import Image

    from navgis.campus_export import export_campus

    campus, _, _ = twice
    out = export_campus(campus, NavgisConfig(), [tmp_path / "campus.png"])[0]
    img = np.asarray(Image.open(out).convert("RGB")).astype(int)
    gold = (np.abs(img - [255, 176, 0]).sum(axis=2) < 60).sum()      # the appeared outlines
    cyan = (np.abs(img - [0, 188, 212]).sum(axis=2) < 60).sum()      # the disappeared one
    assert gold > 50 and cyan > 20


def test_adding_a_survey_rebuilds_only_the_tiles_it_touches(tmp_path):
    """Two places 70 m apart in 50 m tiles; a new drive of one of them leaves the other's tiles as they
    were, in the store and inside the KMZ, byte for byte, and is the only survey processed."""
    run = CliRunner()
    for name, args in (("plaza", ["--scene", "plaza", "--seed", "1"]), ("open", ["--scene", "open", "--seed", "2"]),
                       ("again", ["--scene", "plaza", "--seed", "5", "--days-later", "2"])):
        r = run.invoke(cli, ["simulate", "-o", str(tmp_path / f"{name}.mcap"), "--duration", "40", "-q"] + args)
        assert r.exit_code == 0, r.output
    project, kmz = tmp_path / "campus.toml", tmp_path / "campus.kmz"
    r = run.invoke(cli, ["export", "--project", str(project), "--add", str(tmp_path / "plaza.mcap"), "--add",
                         str(tmp_path / "open.mcap"), "--set", "export.tile_m=50", "-o", str(kmz), "-q"])
    assert r.exit_code == 0, r.output
    tiles = tmp_path / "campus.navgis-campus" / "tiles"
    before = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in tiles.glob("*.json")}
    entries = {n: zipfile.ZipFile(kmz).read(n) for n in zipfile.ZipFile(kmz).namelist()}
    r = run.invoke(cli, ["export", "--project", str(project), "--add", str(tmp_path / "again.mcap"),
                         "-o", str(kmz), "--overwrite"])
    assert r.exit_code == 0, r.output
    assert "again: 2026-05-14T10:15:00Z, processed, placed by registered onto plaza" in r.output
    assert "plaza: 2026-05-12T10:15:00Z, from the store" in r.output and "open: 2026-05-12T10:15:00Z, from the store" in r.output
    after = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in tiles.glob("*.json")}
    kept = [n for n in before if after.get(n) == before[n]]
    changed = [n for n in after if after[n] != before.get(n)]
    assert kept and changed and len(kept) + len(changed) == len(after)
    for n in kept:      # the new drive is not among their surveys, and the KMZ's copy of each is the same bytes
        assert "again" not in json.loads(after[n][0])["surveys"]
        key = f"tiles/{n.removesuffix('.json')}.kml"
        assert zipfile.ZipFile(kmz).read(key) == entries[key]
    for n in changed:   # and it is among the surveys of every tile fused again
        assert "again" in json.loads(after[n][0])["surveys"]
    assert any("open" in json.loads(after[n][0])["surveys"] for n in kept)
    assert validate_kml(zipfile.ZipFile(kmz).read("doc.kml")) == []


def _placed_group(spread_m: float, turn_deg: float):
    """Three surveys on a line of blocks `spread_m` apart, placed together 0.5 m off and turned by
    `turn_deg` about the first one (its own GPS's heading), each one's own GPS 0.3 m off a different way."""
    from dataclasses import replace as _replace

    from shapely.geometry import MultiPolygon

    from navgis.campus import PlacedSurvey
    from navgis.formats.campus_store import StoredRun
    from navgis.model import Georeference, MapLayers, Trajectory

    truth = Georeference(40.63, -8.66, 30.0, 0.0, 0.0)
    bias = [(0.3, 0.0), (-0.15, 0.26), (-0.15, -0.26)]
    out = []
    for k in range(3):
        t = np.linspace(0.0, 100.0, 201)
        x = k * spread_m + 20.0 * np.cos(t / 16.0)
        y = 20.0 * np.sin(t / 16.0)
        trajectory = Trajectory.planar((t * 1e9).astype(np.int64), x, y, t / 16.0 + np.pi / 2)
        own = _replace(truth, offset_e_m=bias[k][0], offset_n_m=bias[k][1], method="auto")
        # the campus's placement: the truth turned about the first survey's origin and shifted
        placed = _replace(truth, gamma_deg=truth.gamma_deg + turn_deg, offset_e_m=0.5, offset_n_m=0.0)
        run = StoredRun("h", trajectory, MapLayers((), MultiPolygon(), MultiPolygon()), own, {}, 0, 100, 100)
        out.append(PlacedSurvey(f"s{k}", f"k{k}", run, placed, "registered", group=0))
    return truth, out


@pytest.mark.parametrize("spread_m", [300.0, 30.0])
def test_a_campus_spread_wide_is_turned_by_all_its_gps_and_a_small_one_only_shifted(spread_m):
    from navgis.campus import TURN_MIN_SPREAD_M, _campus_gps
    from navgis.geometry.georef import local_to_lonlat, lonlat_to_local

    truth, placed = _placed_group(spread_m, 0.5)
    moved, _ = _campus_gps(placed)

    def err(group):   # the worst distance of any survey's path from where it truly is (m)
        worst = 0.0
        for p in group:
            xy = p.run.trajectory.xyz_m[:, :2]
            drawn = lonlat_to_local(local_to_lonlat(xy, p.georef), truth)
            worst = max(worst, float(np.max(np.hypot(*(drawn - xy).T))))
        return worst

    assert err(placed) > (2.5 if spread_m > TURN_MIN_SPREAD_M else 0.5)
    if spread_m > TURN_MIN_SPREAD_M:   # 0.5 degrees is 5 m across 600 m: taken out, the biases averaged
        assert err(moved) < 0.35
        assert all(abs(p.georef.gamma_deg - truth.gamma_deg) < 0.05 for p in moved)
    else:                              # too small to tell a heading: shifted by the mean, not turned
        assert all(p.georef.gamma_deg == q.georef.gamma_deg for p, q in zip(moved, placed))
        assert err(moved) < err(placed)


def test_a_bent_drive_mapped_in_a_worker_as_here(tmp_path, monkeypatch):
    """A drive bent onto the earlier is mapped again along its bent path: in a spawned worker when there
    are two jobs, in this process with one. The same layers either way (solved together, the earlier
    bends too once any bend counts)."""
    import navgis.campus as campus_module
    from navgis.formats.survey_mcap import write_survey

    for name, opts in (("a", SimOptions(scene="plaza", seed=3, duration_s=40)),
                       ("b", SimOptions(scene="plaza", seed=4, duration_s=40, **LATER))):
        write_survey(simulate(opts)[0], tmp_path / f"{name}.mcap")
    items = [SurveyInput(n, NavgisConfig(), path=tmp_path / f"{n}.mcap") for n in ("a", "b")]
    own = build_campus(items, jobs=1).surveys[1]
    monkeypatch.setattr(campus_module, "BEND_M", 0.0)   # bend whatever the registration moves
    here, there = build_campus(items, jobs=1), build_campus(items, jobs=2)
    assert not own.bent and [p.bent for p in here.surveys] == [p.bent for p in there.surveys] == [True, True]
    a, b = here.surveys[1].run, there.surveys[1].run
    assert not np.array_equal(a.trajectory.xyz_m, own.run.trajectory.xyz_m)
    assert not a.layers.navigable.equals(own.run.layers.navigable)   # mapped again along the bent path
    assert np.array_equal(a.trajectory.xyz_m, b.trajectory.xyz_m)
    assert a.layers.navigable.equals(b.layers.navigable) and len(a.layers.obstacles) == len(b.layers.obstacles) > 5
    assert all(p.polygon.equals(q.polygon) for p, q in zip(a.layers.obstacles, b.layers.obstacles))
