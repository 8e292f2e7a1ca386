"""Shared fixtures: short simulated surveys (session-scoped, they take seconds) and the shared data folder."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
# The app's settings (Open recent) go to a folder of the test session's own, for this process and
# every one it starts (the screenshot script, the CLI in subprocesses): never the user's.
import tempfile  # noqa: E402

os.environ["NAVGIS_SETTINGS_DIR"] = tempfile.mkdtemp(prefix="navgis-test-settings-")
os.environ["NAVGIS_CACHE_DIR"] = tempfile.mkdtemp(prefix="navgis-test-cache-")  # web basemaps' tiles: not the user's

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared data folder {SHARED_DATA} is absent")
    return SHARED_DATA


@pytest.fixture(scope="session")
def short_sim():
    """A 20 s plaza survey with its truth."""
    from navgis.sim.simulate import SimOptions, simulate

    return simulate(SimOptions(scene="plaza", seed=3, duration_s=20.0))


@pytest.fixture(scope="session")
def short_survey_file(tmp_path_factory, short_sim) -> Path:
    from navgis.formats.survey_mcap import write_survey

    folder = tmp_path_factory.mktemp("survey")
    survey, truth = short_sim
    path = write_survey(survey, folder / "short.mcap")
    truth.save(folder / "short.truth.json")
    return path


@pytest.fixture(scope="session")
def short_result(short_sim):
    from navgis import pipeline
    from navgis.config import NavgisConfig

    survey, _ = short_sim
    return pipeline.run(survey, NavgisConfig())


@pytest.fixture(autouse=True)
def _qt_settings_in_tmp(tmp_path_factory, monkeypatch):
    """Each test's settings (Open recent) in a folder of its own, never the user's home."""
    monkeypatch.setenv("NAVGIS_SETTINGS_DIR", str(tmp_path_factory.mktemp("qsettings")))
    yield


@pytest.fixture
def rig_devices(tmp_path, short_sim):
    """Emulated UTM-30LX, URG-04LX and GPS serving the short simulated survey; closed afterwards."""
    from navgis.capture.emulators import GpsEmulator, HokuyoEmulator

    survey, _ = short_sim
    made = []

    def make(**kw):
        h = HokuyoEmulator(tmp_path / "horizontal", survey.horizontal, "UTM-30LX", **kw.get("horizontal", {}))
        i = HokuyoEmulator(tmp_path / "inclined", survey.inclined, "URG-04LX", **kw.get("inclined", {}))
        g = GpsEmulator(tmp_path / "gps", list(survey.nmea.sentences), **kw.get("gps", {}))
        for d in (h, i, g):
            d.start()
            made.append(d)
        return h, i, g

    yield make
    for d in made:
        d.close()
