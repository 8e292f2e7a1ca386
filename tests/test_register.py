"""A later survey registered onto an earlier one's map (#20's first step): two drives of one place,
each placed metres apart by its own GPS, drawn in one place to centimetres."""

import numpy as np
import pytest
from click.testing import CliRunner
from pyproj import Geod

from navgis import pipeline
from navgis.cli.main import cli
from navgis.config import NavgisConfig
from navgis.errors import InputError
from navgis.geometry.control_points import fit_control_points
from navgis.geometry.georef import local_to_lonlat
from navgis.process.register import register
from navgis.sim.simulate import SimOptions, simulate

GEOD = Geod(ellps="WGS84")


def _drive(scene, seed):
    survey, truth = simulate(SimOptions(scene=scene, seed=seed, duration_s=40.0))
    r = pipeline.run(survey, NavgisConfig())
    return survey, truth, r


@pytest.fixture(scope="module")
def drives():
    return _drive("plaza", 3), _drive("plaza", 4)


def _offset(r, truth, g):
    """Where `g` draws the survey relative to where the car really was: mean (east, north) in metres."""
    est = r.trajectory
    true_xy, _ = truth.trajectory.interpolate(est.stamp_ns)
    a, b = local_to_lonlat(est.xyz_m[:, :2], g), local_to_lonlat(true_xy[:, :2], truth.georef)
    az, _, d = GEOD.inv(b[:, 0], b[:, 1], a[:, 0], a[:, 1])
    return np.array([np.mean(d * np.sin(np.deg2rad(az))), np.mean(d * np.cos(np.deg2rad(az)))])


def test_the_later_survey_lands_on_the_earlier_within_centimetres(drives):
    (sa, ta, ra), (sb, tb, rb) = drives
    reg = register((sa, ra.trajectory, ra.georef), (sb, rb.trajectory, rb.georef))
    before = np.hypot(*(_offset(rb, tb, rb.georef) - _offset(ra, ta, ra.georef)))
    placed = fit_control_points(list(reg.control_points), rb.georef)
    after = np.hypot(*(_offset(rb, tb, placed) - _offset(ra, ta, ra.georef)))
    assert before > 0.5                # their GPS put them this far apart
    assert after < 0.05                # the bound for surveys on their overlap
    assert reg.hit_ratio > 0.5 and reg.overlap > 0.8
    assert np.hypot(*reg.shift_m) == pytest.approx(before, abs=0.3)


def test_a_survey_registered_onto_itself_does_not_move(drives):
    (sa, _, ra), _ = drives
    reg = register((sa, ra.trajectory, ra.georef), (sa, ra.trajectory, ra.georef))
    assert np.hypot(*reg.shift_m) < 0.02 and abs(reg.turn_deg) < 0.05


def test_surveys_of_different_places_are_refused_with_why(drives):
    (sa, _, ra), _ = drives
    so, _, ro = _drive("open", 3)
    # the best place the window holds is at its edge, or too little of it lands on walls: said either way
    with pytest.raises(InputError, match="(not found on .* map .*overlap|at the edge of the search .* widen --window)"):
        register((sa, ra.trajectory, ra.georef), (so, ro.trajectory, ro.georef))


def test_register_writes_a_config_that_exports_the_later_survey_onto_the_earlier(drives, tmp_path):
    import fiona
    from shapely.geometry import shape

    from navgis.formats.survey_mcap import write_survey

    (sa, _, _), (sb, _, _) = drives
    a, b = write_survey(sa, tmp_path / "a.mcap"), write_survey(sb, tmp_path / "b.mcap")
    run = CliRunner().invoke(cli, ["register", str(a), str(b), "-o", str(tmp_path / "b-on-a.toml")])
    assert run.exit_code == 0, run.output
    assert "b.mcap on a.mcap: moved" in run.output and "wrote" in run.output
    for args in (["export", str(a), "-o", str(tmp_path / "a.gpkg"), "-q"],
                 ["export", str(b), "-o", str(tmp_path / "b.gpkg"), "-q"],
                 ["export", str(b), "--config", str(tmp_path / "b-on-a.toml"), "-o", str(tmp_path / "b2.gpkg"), "-q"]):
        r = CliRunner().invoke(cli, args)
        assert r.exit_code == 0, r.output

    def centres(path):
        with fiona.open(path, layer="obstacles") as f:
            return np.array([shape(ft["geometry"]).centroid.coords[0] for ft in f
                             if shape(ft["geometry"]).area > 1e-10])   # lon/lat

    ca = centres(tmp_path / "a.gpkg")

    def gap_m(path):   # each obstacle of B to A's nearest, metres: the same pillar drawn twice is this far apart
        cb = centres(path)
        d = [np.min(GEOD.inv(np.full(len(ca), p[0]), np.full(len(ca), p[1]), ca[:, 0], ca[:, 1])[2]) for p in cb]
        return float(np.median(d))

    assert gap_m(tmp_path / "b.gpkg") > 0.5          # each by its own GPS: every pillar twice, metres apart
    assert gap_m(tmp_path / "b2.gpkg") < 0.05        # registered: on top of each other


def _bent(trajectory, deg):
    """The trajectory turned by `deg` about its middle pose from the middle on: a drift a rigid placement cannot undo."""
    from dataclasses import replace

    k = len(trajectory) // 2
    c, s = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
    xyz, rpy = trajectory.xyz_m.copy(), trajectory.rpy_rad.copy()
    d = xyz[k:, :2] - xyz[k, :2]
    xyz[k:, 0] = xyz[k, 0] + c * d[:, 0] - s * d[:, 1]
    xyz[k:, 1] = xyz[k, 1] + s * d[:, 0] + c * d[:, 1]
    rpy[k:, 2] += np.deg2rad(deg)
    return replace(trajectory, xyz_m=xyz, rpy_rad=rpy)


def _misplaced_m(reg, ta, tb, ga):
    """How far the registration puts the later survey's keyframes from where they truly are on the earlier map."""
    from navgis.geometry.georef import local_to_projected, lonlat_to_local

    true_xy, _ = tb.trajectory.interpolate(reg.keyframes_ns)
    on_a = lonlat_to_local(local_to_lonlat(true_xy[:, :2], tb.georef), ta.georef)   # A's local frame is its truth's
    return np.hypot(*(reg.keyframes_map[:, :2] - local_to_projected(on_a, ga)).T)


def test_a_drifted_survey_is_bent_onto_the_earlier_map(drives):
    from navgis.process.register import bent_trajectory

    (sa, ta, ra), (sb, tb, rb) = drives
    bent = _bent(rb.trajectory, 3.0)                 # 3 degrees of drift halfway: 1 m at the far end
    reg = register((sa, ra.trajectory, ra.georef), (sb, bent, rb.georef))
    err = _misplaced_m(reg, ta, tb, ra.georef)
    assert reg.bent_m > 0.3 and reg.pieces[0] >= 2
    # (a rigid placement leaves p90 0.82 m; the kink itself, smoothed over a 15 m piece, is the worst: 0.11 m)
    # The median was 2 cm until the matcher left each ray's last sigmas uncarved: these plaza drives'
    # noise is 1 cm at every range, the rig's laser's spec says it grows to 7.5 cm, and the front end
    # pays for the spec where the world is kinder (2.07 cm here; the plaza's ATE as placed 2.0 -> 2.7 cm).
    assert np.percentile(err, 90) < 0.06 and np.median(err) < 0.025 and err.max() < 0.15
    # and the trajectory it gives is where the car was (against the truth, in the fitted placement)
    g = fit_control_points(list(reg.control_points), rb.georef)
    tr = bent_trajectory(reg, bent, g)
    straight = register((sa, ra.trajectory, ra.georef), (sb, rb.trajectory, rb.georef))
    assert np.median(_misplaced_m(straight, ta, tb, ra.georef)) < 0.04 and straight.bent_m < 0.1
    assert len(tr) == len(bent) and "bent onto" in tr.source
    from navgis.geometry.georef import lonlat_to_local

    true_xy, _ = tb.trajectory.interpolate(tr.stamp_ns)
    truth = local_to_lonlat(lonlat_to_local(local_to_lonlat(true_xy[:, :2], tb.georef), ta.georef), ra.georef)
    est = local_to_lonlat(tr.xyz_m[:, :2], g)
    d = GEOD.inv(est[:, 0], est[:, 1], truth[:, 0], truth[:, 1])[2]
    assert np.percentile(d, 90) < 0.06 and np.median(d) < 0.03


def test_kept_keyframes_register_as_the_recordings_do(drives, tmp_path):
    """A campus registers from the keyframes each survey's worker kept (through its store), never
    reading a recording again: the same placement as from the recordings themselves."""
    from navgis.campus import stored_run
    from navgis.formats.campus_store import CampusStore
    from navgis.model.keyframes import KeyframeScans
    from navgis.process.register import keyframe_scans

    (sa, _, ra), (sb, _, rb) = drives
    store = CampusStore(tmp_path / "store")
    store.save_run("b", stored_run(sb, NavgisConfig()))
    kb = store.load_run("b").keyframes
    assert kb is not None and len(kb) > 50 and kb.walls.any() and not kb.walls.all()
    assert kb.points_xy.dtype == np.float32 and kb.source == sb.provenance.get("source", "survey")
    ka = keyframe_scans(sa, ra.trajectory)
    direct = register((sa, ra.trajectory, ra.georef), (sb, rb.trajectory, rb.georef))
    kept = register((ka, ra.trajectory, ra.georef), (kb, rb.trajectory, rb.georef))
    a = np.array([(c.lon_deg, c.lat_deg) for c in direct.control_points])
    b = np.array([(c.lon_deg, c.lat_deg) for c in kept.control_points])
    _, _, d = GEOD.inv(a[:, 0], a[:, 1], b[:, 0], b[:, 1])
    assert d.max() < 0.005             # float32 points: the same placement to millimetres
    moved = kb.along(_bent(rb.trajectory, 2.0))   # a bent trajectory moves the keyframes, not their points
    assert np.array_equal(moved.points_xy, kb.points_xy) and np.abs(moved.poses - kb.poses).max() > 0.1
    with pytest.raises(ValueError, match="offsets"):
        KeyframeScans(kb.points_xy, kb.offsets[:-1], kb.stamp_ns, kb.poses, kb.walls, kb.sensor_xy)


def test_a_survey_is_bent_onto_every_survey_it_overlaps_drawn_into_one_map(drives):
    """On a campus a block shares a walkway with each neighbour. Two placed surveys drawn into one map
    (`also`) are the map of both: the earlier drive cut in two halves registers a drifted later drive
    as the whole earlier drive does. (Its first half alone does as well here: from the plaza's middle
    the 30 m laser sees all of it. The campus benchmark is where it tells.)"""
    from dataclasses import replace

    (sa, ta, ra), (sb, tb, rb) = drives
    tr = ra.trajectory
    mid = len(tr) // 2
    half = lambda sl: replace(tr, stamp_ns=tr.stamp_ns[sl], xyz_m=tr.xyz_m[sl], rpy_rad=tr.rpy_rad[sl],  # noqa: E731
                              quality=tr.quality[sl])
    first, second = half(slice(None, mid)), half(slice(mid, None))
    bent = _bent(rb.trajectory, 3.0)
    whole = register((sa, tr, ra.georef), (sb, bent, rb.georef))
    both = register((sa, first, ra.georef), (sb, bent, rb.georef), also=((sa, second, ra.georef),))
    err = {k: _misplaced_m(r, ta, tb, ra.georef) for k, r in (("whole", whole), ("both", both))}
    assert np.percentile(err["both"], 90) < 0.06 and np.median(err["both"]) < 0.025   # see above
    assert abs(np.median(err["both"]) - np.median(err["whole"])) < 0.005
    assert abs(np.percentile(err["both"], 90) - np.percentile(err["whole"], 90)) < 0.005
    assert both.pieces[0] == whole.pieces[0]


def test_a_piece_landed_one_parked_car_along_is_outvoted_by_its_neighbours():
    """Pieces of a drive, 10 m each along x, each with the correction registration found for it: a
    jump (0.6 m from the fifth piece on) and a heading error (3 degrees from the tenth, turning the
    path about x = 95 m) are the drive's own drift and are kept; the piece matched 2.5 m off, one car
    along a row of parked cars that changed between the two days, is the only one refused."""
    from navgis.process.register_piecewise import _consistent

    found = []
    for j in range(16):
        at = np.array([10.0 * j + 5.0, 0.0])
        centre = at + np.array([0.0, 12.0])                 # its walls are beside the path
        shift = np.array([0.0, 0.6 if j >= 5 else 0.0])
        turn = np.radians(3.0) if j >= 10 else 0.0
        moved = centre + shift
        if turn:
            d = moved - np.array([95.0, 0.6])
            moved = np.array([95.0, 0.6]) + np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]]) @ d
        if j == 7:
            moved = moved + np.array([2.5, 0.0])
        found.append((centre, np.array([*moved, turn]), at))
    kept = _consistent(found)
    assert [j for j, k in enumerate(kept) if not k] == [7]
