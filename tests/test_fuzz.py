"""Damaged recordings: byte-level mutations of every recording format navgis reads (a flipped
byte, a cut, bytes inserted or removed, as a bad block or a copy cut short leaves them) give a
navgis error that names the file, or a survey; never a traceback. Seeded, so a failure repeats.
The three defects this first found: a bare MCAP with a damaged string (UnicodeDecodeError), a
survey whose rig JSON was damaged (JSONDecodeError), and a CARMEN PARAM or timestamp that is no
number or no int64 of nanoseconds (ValueError, OverflowError)."""

from __future__ import annotations

import bz2
import random
from pathlib import Path

import pytest

from navgis.errors import NavgisError
from navgis.formats.detect import open_survey


def mutate(data: bytes, rng: random.Random) -> bytes:
    b = bytearray(data)
    for _ in range(rng.choice([1, 2, 5, 20])):
        i = rng.randrange(len(b)) if b else 0
        op = rng.random()
        if op < 0.5 and b:
            b[i] = rng.randrange(256)
        elif op < 0.7:
            del b[i:i + rng.randrange(1, 64)]
        elif op < 0.85:
            b[i:i] = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 16)))
        else:
            del b[i:]
    return bytes(b)


@pytest.fixture(scope="module")
def seeds(tmp_path_factory, shared_data) -> dict[str, bytes]:
    from navgis.formats.rosbag import write_bag
    from navgis.formats.survey_mcap import write_survey
    from navgis.sim.simulate import SimOptions, simulate

    d = tmp_path_factory.mktemp("fuzz-seeds")
    s, _ = simulate(SimOptions(scene="plaza", seed=1, duration_s=2.0))
    out = {"survey.mcap": write_survey(s, d / "s.mcap").read_bytes(),
           "ros1.bag": write_bag(s, d / "b1.bag", "ros1").read_bytes(),
           "bare.mcap": next(write_bag(s, d / "b2", "mcap").glob("*.mcap")).read_bytes()}
    out["log.clf"] = b"".join(bz2.open(shared_data / "carmen" / "intel.clf.bz2").readlines()[:300])
    out["gps.nmea"] = sorted((shared_data).rglob("*.log"))[0].read_bytes()[:20000]
    return out


def _fuzz(seeds: dict[str, bytes], name: str, n: int, seed: int, tmp_path: Path) -> None:
    rng = random.Random(seed)
    target = tmp_path / f"m_{name}"
    for k in range(n):
        target.write_bytes(mutate(seeds[name], rng))
        try:
            open_survey(target)
        except NavgisError as err:
            assert str(target) in str(err) or target.name in str(err), f"mutation {k}: {err}"
        except Exception as err:  # noqa: BLE001 - what the test is for
            raise AssertionError(f"{name}, seed {seed}, mutation {k}: {type(err).__name__}: {err}") from None


@pytest.mark.parametrize("name, n", [("survey.mcap", 150), ("log.clf", 150), ("ros1.bag", 40), ("bare.mcap", 60),
                                     ("gps.nmea", 60)])
def test_mutated_recordings_give_a_navgis_error_or_a_survey(seeds, name, n, tmp_path):
    _fuzz(seeds, name, n, 0, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["survey.mcap", "log.clf", "ros1.bag", "bare.mcap", "gps.nmea"])
def test_many_more_mutated_recordings(seeds, name, tmp_path):
    for seed in range(1, 6):
        _fuzz(seeds, name, 400, seed, tmp_path)
