"""Damaged input: byte-level mutations of a real file of every format navgis reads (recordings, point
clouds, configs, projects, control points), each read in a process of its own (tests/fuzzing.py).
Every one must give a result or a navgis error that names the file: no internal error, no hang, no
crash, and a peak memory below 2x the input's size + 200 MB. Seeded, so a failure repeats; the
first inputs of each container are cuts at its chunk boundaries.

Defects this found: a bare MCAP with a damaged string (UnicodeDecodeError), a survey whose rig JSON
was damaged (JSONDecodeError), a CARMEN PARAM or timestamp that is no number or no int64 of
nanoseconds (ValueError, OverflowError). The long campaign (100,000 inputs) is `make bench`."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).parent))
import fuzzing  # noqa: E402

NAMES = ["survey.mcap", "ros1.bag", "bare.mcap", "ros2.db3", "log.clf", "gps.nmea", "cloud-ascii.pcd",
         "cloud-binary.pcd", "cloud.ply", "cloud.las", "cloud.laz", "cloud.xyz", "config.toml", "project.toml",
         "points.csv"]


@pytest.fixture(scope="module")
def seeds_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("fuzz-seeds")
    fuzzing.make_seeds(d)
    return d


def _check(seeds_dir: Path, name: str, n: int, seed: int) -> None:
    if not any(seeds_dir.rglob(name)):
        pytest.skip(f"{name}: its seed comes from the shared data folder, which is absent")
    res = fuzzing.campaign(seeds_dir, name, n, seed)
    assert sum(res["counts"].values()) == n
    assert not res["failures"], "\n".join(res["failures"])


def test_the_seeds_read_whole(seeds_dir):
    """The campaign means something only if the unmutated files are read."""
    read = fuzzing.readers()
    for name in NAMES:
        found = list(seeds_dir.rglob(name))
        if found:
            assert fuzzing.run_one(read[name], found[0], 60.0)[0] == "ok", name


def test_the_isolation_sees_what_it_must():
    """A hang, a crash and a 300 MB allocation are each seen as such."""
    import numpy as np

    def big(_):
        return np.ones(300 * 2**20 // 8).sum()

    def hang(_):
        import time
        time.sleep(30)

    def crash(_):
        import os
        os.kill(os.getpid(), 11)

    p = Path("unused")
    assert fuzzing.run_one(big, p, 30.0)[1] > 290 * 2**20
    assert fuzzing.run_one(hang, p, 0.5)[0] == "hang"
    assert fuzzing.run_one(crash, p, 30.0)[0] == "crash: signal 11"


@pytest.mark.parametrize("name", NAMES)
def test_mutated_inputs_give_a_navgis_error_or_a_result(seeds_dir, name):
    _check(seeds_dir, name, 40, 0)


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_many_more_mutated_inputs(seeds_dir, name):
    for seed in range(1, 6):
        _check(seeds_dir, name, 140, seed)


_SECTIONS = ["localisation", "terrain", "vehicle", "georef", "export", "polygons", "accumulation", "rig", "imports", "x"]
_KEYS = ["method", "width_m", "max_step_m", "height_m", "cell_m", "min_range_m", "max_range_m", "gamma_deg",
         "control_points", "crs", "xyz_m", "scan_matching", "unknown_key"]
_values = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),
                       lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.sampled_from(_KEYS), inner, max_size=3),
                       max_leaves=8)


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(st.sampled_from(_SECTIONS), st.dictionaries(st.sampled_from(_KEYS), _values, max_size=4),
                       max_size=4))
def test_any_config_structure_gives_a_config_or_a_config_error(table):
    """Structure, not bytes: any nesting and any types of value under real and made-up keys."""
    from navgis.config import config_from_dict
    from navgis.errors import ConfigError

    try:
        config_from_dict(json.loads(json.dumps(table, allow_nan=True)), "fuzzed")
    except ConfigError as err:
        assert "fuzzed" in str(err) and len(str(err).splitlines()) <= 4


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(["vehicle.width_m", "terrain.method", "georef.control_points", "export.crs", "a.b.c", "vehicle"]),
       st.text(max_size=60))
def test_any_set_value_gives_a_config_or_a_config_error(key, raw):
    from navgis.config import load_config
    from navgis.errors import ConfigError

    try:
        load_config(None, [f"{key}={raw}"])
    except ConfigError as err:
        assert (key.split(".")[0] in str(err) or "--set" in str(err)) and len(str(err).splitlines()) <= 4


# What the 100,000-input campaign (make bench) found, kept as cases: a PLY header cut short crashed
# open3d (SIGSEGV), a ROS 2 bag whose schema is damaged raised UnicodeDecodeError, control points
# out of range were blamed on --set instead of the CSV's line; a LAZ 1.4 file with an empty chunk table
# and a damaged layer size made lazrs reserve 1.5 GB for 17 KB.
FOUND = [("cloud.ply", 4, 368), ("ros2.db3", 3, 294), ("ros2.db3", 9, 220), ("ros2.db3", 9, 485),
         ("ros2.db3", 11, 386), ("points.csv", 1, 267), ("points.csv", 6, 315), ("points.csv", 11, 95),
         ("cloud.laz", 6, 288)]


@pytest.mark.parametrize("name, seed, k", FOUND)
def test_what_the_long_campaign_found(seeds_dir, name, seed, k):
    seed_path = next(seeds_dir.rglob(name))
    for label, data in fuzzing.inputs(name, seed_path, k + 1, seed):
        pass
    target = seeds_dir.parent / f"found_{name}"
    target.write_bytes(data)
    verdict, grown = fuzzing.run_one(fuzzing.readers()[name], target, 60.0)
    assert verdict in ("ok", "error"), f"{name} {label}: {verdict}"
    assert grown <= 2 * len(data) + fuzzing.MEMORY_SLACK, f"{name} {label}: {grown / 2**20:.0f} MB"


@pytest.mark.parametrize("name", ["cloud.ply", "cloud-ascii.pcd", "cloud-binary.pcd"])
def test_a_cloud_header_cut_anywhere_is_a_navgis_error(seeds_dir, name):
    data = next(seeds_dir.rglob(name)).read_bytes()
    target = seeds_dir.parent / f"cut_{name}"
    read = fuzzing.readers()[name]
    for cut in range(1, 300, 7):
        target.write_bytes(data[:cut])
        assert fuzzing.run_one(read, target, 60.0)[0] == "error", cut


def test_a_laz_layer_size_that_no_chunk_can_hold_is_refused_before_lazrs_allocates_it(seeds_dir):
    """One byte of a LAZ 1.4 chunk's layer sizes made lazrs reserve 3.5 GB for a 22 KB file (one of the
    100,000 campaign's inputs): the sizes are now checked against the chunk table first."""
    name, seed, k = "cloud.laz", 7, 1
    for _, data in fuzzing.inputs(name, next(seeds_dir.rglob(name)), k + 1, seed):
        pass
    target = seeds_dir.parent / "found_layers.laz"
    target.write_bytes(data)
    verdict, grown = fuzzing.run_one(fuzzing.readers()[name], target, 60.0)
    assert verdict == "error" and grown < 200 * 2**20, (verdict, grown)
    from navgis.errors import FormatError
    from navgis.formats.pointcloud import read_cloud

    with pytest.raises(FormatError, match="claims layers of"):
        read_cloud(target)
