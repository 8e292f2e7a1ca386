"""One survey of a campus aligned by hand (#20): what a drag of it means as its own placement, written
to the campus project and taken out again, and a campus built from it without processing it again."""

from dataclasses import replace

import numpy as np
import pytest

from navgis import pipeline
from navgis.campus import SurveyInput, build_campus
from navgis.campus_align import dragged_placement, placement_table, set_hand_placement
from navgis.config import NavgisConfig, merged
from navgis.errors import InputError
from navgis.formats.campus_store import CampusStore
from navgis.geometry.georef import local_to_lonlat, local_to_projected, lonlat_to_local
from navgis.model import Georeference, GpsFixes
from navgis.project import ProjectSurvey, load_campus_project, save_campus_project
from navgis.sim.simulate import SimOptions, simulate


def _loop(n: int = 400) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n)
    return np.column_stack([100 * np.cos(t) + 20, 50 * np.sin(t) - 10])


def _metres(a: np.ndarray, b: np.ndarray, on: Georeference) -> np.ndarray:
    """Distances (m) between two arrays of lon/lat, on `on`'s plane."""
    return np.hypot(*(lonlat_to_local(a, on) - lonlat_to_local(b, on)).T)


def test_a_drag_of_one_survey_becomes_its_own_rigid_placement_that_a_manual_config_reproduces():
    xy = _loop()
    placed = Georeference(40.6300, -8.6600, 30.0, 5.0, -3.0, method="auto")
    frame = Georeference(40.6345, -8.6550, 0.0, 120.0, -80.0)          # the campus plane, 600 m away
    dragged = replace(frame, gamma_deg=2.0, offset_e_m=frame.offset_e_m + 4.0, offset_n_m=frame.offset_n_m - 7.0)
    g = dragged_placement(xy, placed, frame, dragged)
    want = local_to_lonlat(lonlat_to_local(local_to_lonlat(xy, placed), frame), dragged)
    assert _metres(local_to_lonlat(xy, g), want, frame).max() < 1e-3
    # it moved: a 2 degree turn and 8 m
    assert _metres(local_to_lonlat(xy, g), local_to_lonlat(xy, placed), frame).min() > 3.0
    # written as a config, the pipeline's manual placement is that georeference
    cfg = NavgisConfig.model_validate(merged(NavgisConfig().model_dump(mode="json"), {"georef": placement_table(g)}))
    again = pipeline.georeference_from(np.zeros(0), GpsFixes.empty(), np.zeros(3), cfg)
    assert np.allclose(local_to_projected(xy, again), local_to_projected(xy, g), atol=1e-9)
    with pytest.raises(InputError, match="shorter than a metre"):
        dragged_placement(np.zeros((5, 2)), placed, frame, dragged)


def test_a_hand_placement_is_written_and_cleared_keeping_the_surveys_other_settings(tmp_path):
    for name in ("a", "b"):
        (tmp_path / f"{name}.mcap").write_bytes(b"")
    own_b = {"georef": {"min_fix_quality": 2, "control_points": [{"name": "p", "x_m": 1.0, "y_m": 2.0,
                                                                  "lon_deg": -8.66, "lat_deg": 40.63}]},
             "terrain": {"time_slice_s": 3.0}}
    cfg = NavgisConfig()
    project = save_campus_project(tmp_path / "campus.toml", {"vehicle": {"height_m": 1.1}},
                                  [ProjectSurvey(tmp_path / "a.mcap", "a", cfg),
                                   ProjectSurvey(tmp_path / "b.mcap", "b", cfg, "the evening drive", own_b)])
    g = Georeference(40.63, -8.66, 12.5, 3.25, -4.5)
    set_hand_placement(project, "b", g)
    a, b = load_campus_project(project).surveys
    assert a.config == load_campus_project(project).config          # untouched: the campus's settings
    assert b.config.georef.method == "manual" and b.config.georef.gamma_deg == 12.5
    assert (b.config.georef.origin_lat_deg, b.config.georef.offset_n_m) == (40.63, -4.5)
    assert b.config.georef.min_fix_quality == 2 and not b.config.georef.control_points  # the drag replaced them
    assert b.config.terrain.time_slice_s == 3.0 and b.config.vehicle.height_m == 1.1 and b.note == "the evening drive"
    set_hand_placement(project, "b", None)
    b = load_campus_project(project).surveys[1]
    assert b.overrides == {"georef": {"min_fix_quality": 2}, "terrain": {"time_slice_s": 3.0}}
    assert b.config.georef.method == NavgisConfig().georef.method
    with pytest.raises(InputError, match="no survey named 'c'"):
        set_hand_placement(project, "c", g)


def _mean_lonlat(campus, name):
    p = next(p for p in campus.surveys if p.name == name)
    return local_to_lonlat(p.run.trajectory.xyz_m[:, :2], p.georef)


def test_a_survey_placed_by_hand_is_not_processed_again_and_the_campus_follows_it(tmp_path):
    sa, _ = simulate(SimOptions(scene="plaza", seed=3, duration_s=40))
    sb, _ = simulate(SimOptions(scene="plaza", seed=4, duration_s=40, days_later=3))
    store = CampusStore(tmp_path / "store")

    def build(first_config):  # noqa: ANN001, ANN202
        return build_campus([SurveyInput("mon", first_config, survey=sa), SurveyInput("thu", NavgisConfig(), survey=sb)],
                            store=store)

    before = build(NavgisConfig())
    assert before.processed == ("mon", "thu")
    mon = before.surveys[0]
    assert mon.placed_by == "the reference" and before.surveys[1].placed_by.startswith("registered onto mon")
    hand = replace(mon.georef, offset_e_m=mon.georef.offset_e_m + 5.0)    # 5 m east of where its GPS put it
    cfg = NavgisConfig.model_validate(merged(NavgisConfig().model_dump(mode="json"), {"georef": placement_table(hand)}))
    after = build(cfg)
    assert after.processed == ()                 # only its placement changed
    assert after.surveys[0].placed_by == "by hand (the reference)"
    ref = before.surveys[0].georef

    def moved(name):  # noqa: ANN001, ANN202 - (east, north) the survey's path moved, on the reference's plane
        en = [local_to_projected(lonlat_to_local(_mean_lonlat(c, name), ref), ref) for c in (after, before)]
        return np.mean(en[0] - en[1], axis=0)

    east = [moved(n)[0] for n in ("mon", "thu")]
    assert np.abs([moved(n)[1] for n in ("mon", "thu")]).max() < 0.05
    assert east[0] == pytest.approx(5.0, abs=0.01)       # where the hand put it
    assert east[1] == pytest.approx(5.0, abs=0.05)       # the later drive registered onto it, so with it
    # placed by GPS again: where it was, to the millimetre
    again = build(NavgisConfig())
    assert again.processed == () and again.surveys[0].placed_by == "the reference"
    assert _metres(_mean_lonlat(again, "mon"), _mean_lonlat(before, "mon"), ref).max() < 1e-3


def test_a_runs_key_leaves_out_where_it_is_placed_but_not_what_reads_its_fixes(tmp_path):
    from navgis.campus import run_key

    rec = tmp_path / "a.mcap"
    rec.write_bytes(b"x")
    plain = NavgisConfig()

    def key(georef):  # noqa: ANN001, ANN202
        cfg = plain.model_copy(update={"georef": plain.georef.model_copy(update=georef)})
        return run_key(SurveyInput("a", cfg, path=rec))

    hand = placement_table(Georeference(40.63, -8.66, 12.0, 1.0, 2.0))
    assert key({}) == key(hand) == key({"gamma_deg": 3.0, "offset_e_m": 1.5, "control_fit": "similarity"})
    assert key({}) != key({"min_fix_quality": 4}) and key({}) != key({"gps_latency_s": 0.3})
