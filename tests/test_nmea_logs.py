"""Real receivers' NMEA logs, checked against gpsd's own decoding of them (the `.chk` files)."""

import datetime as dt
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from navgis.errors import FormatError
from navgis.formats.nmea_log import read_nmea_log

KNOWN = ["GPSmap-76S", "ais-nmea-type6-fid55", "bu353-glonass", "et-332", "firefly-II", "skytraq-dgps",
         "telit-he910", "ublox-zed-f9p-nmea"]
# every gpsd capture shared with its .chk: one added to ../shared/data/nmea is checked without a change here
NMEA_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "nmea"
LOGS = sorted(set(KNOWN) | {c.name.removesuffix(".log.chk") for c in NMEA_DIR.glob("*.log.chk") if c.with_suffix("").exists()})
# gpsd TPV status: 5 dead reckoning, 7 time only, 8 simulated: not a position the receiver vouches for
NOT_A_FIX = {5, 7, 8}
ROLLOVER_NS = 1024 * 7 * 86_400 * 1_000_000_000


def _gpsd_fixes(chk):
    out = []
    for line in chk.read_text().splitlines():
        if '"class":"TPV"' in line:
            t = json.loads(line)
            if t.get("mode", 0) >= 2 and "lat" in t and t.get("status", 1) not in NOT_A_FIX:
                out.append(t)
    return out


@pytest.mark.parametrize("name", LOGS)
def test_positions_match_gpsd(shared_data, name):
    log = shared_data / "nmea" / f"{name}.log"
    survey = read_nmea_log(log)
    ours = set(zip(np.round(survey.gps.lat_deg, 7), np.round(survey.gps.lon_deg, 7)))
    gpsd = {(round(t["lat"], 7), round(t["lon"], 7)) for t in _gpsd_fixes(log.with_suffix(".log.chk"))}
    assert ours == gpsd  # the same positions to 1e-7 degree, none where gpsd reports no fix


@pytest.mark.parametrize("name", LOGS)
def test_times_match_gpsd_up_to_its_week_rollover_correction(shared_data, name):
    """gpsd's regression output moves pre-rollover receiver dates on by 1024 GPS weeks; we keep the receiver's."""
    log = shared_data / "nmea" / f"{name}.log"
    survey = read_nmea_log(log)
    by_pos: dict = {}
    for t, la, lo in zip(survey.gps.stamp_ns, np.round(survey.gps.lat_deg, 7), np.round(survey.gps.lon_deg, 7)):
        by_pos.setdefault((la, lo), []).append(int(t))
    checked = 0
    for t in _gpsd_fixes(log.with_suffix(".log.chk")):
        if "time" not in t:
            continue
        when = dt.datetime.fromisoformat(t["time"].replace("Z", "+00:00"))
        ns = int(when.replace(microsecond=0).timestamp()) * 1_000_000_000 + when.microsecond * 1000
        candidates = by_pos[(round(t["lat"], 7), round(t["lon"], 7))]
        assert any((ns - c) % ROLLOVER_NS < 1_000_000 or (c - ns) % ROLLOVER_NS < 1_000_000 for c in candidates), t["time"]
        checked += 1
    if name not in ("GPSmap-76S", "ais-nmea-type6-fid55"):
        assert checked > 0


def test_rejections_are_counted_like_gpsd(shared_data):
    firefly = read_nmea_log(shared_data / "nmea" / "firefly-II.log").provenance["nmea"]
    assert firefly["bad_checksum"] == 23  # every GGA fails its checksum, as gpsd found
    et = read_nmea_log(shared_data / "nmea" / "et-332.log").provenance["nmea"]
    assert et["unparsable"] == 35  # 34 garbage lines and one GSA mangled by terminal escapes
    ais = read_nmea_log(shared_data / "nmea" / "ais-nmea-type6-fid55.log")
    assert len(ais.gps) == 0
    telit = read_nmea_log(shared_data / "nmea" / "telit-he910.log")
    assert len(telit.gps) == 187 and telit.provenance["nmea"]["epochs_without_fix"] == 37
    skytraq = read_nmea_log(shared_data / "nmea" / "skytraq-dgps.log")
    assert len(skytraq.gps) == 96 and set(skytraq.gps.quality.tolist()) == {2}  # DGPS


def test_multi_constellation_talkers(shared_data):
    s = read_nmea_log(shared_data / "nmea" / "ublox-zed-f9p-nmea.log")
    talkers = {line[1:3] for line in s.nmea.sentences if line.startswith("$")}
    assert {"GP", "GL", "GA", "GB"} <= talkers or "GN" in talkers
    assert len(s.gps) > 0


def test_not_nmea_is_an_error(tmp_path):
    p = tmp_path / "x.nmea"
    p.write_text("# only a comment\n")
    with pytest.raises(FormatError, match="x.nmea"):
        read_nmea_log(p)


SENTENCES = [
    "$GPGGA,101501.00,4037.98466,N,00839.55304,W,1,11,1.1,12.9,M,50.3,M,,*46",
    "$GPRMC,101501.00,A,4037.98466,N,00839.55304,W,0.97,67.0,120526,,,A*45",
    "$GNGNS,101502.00,4037.98466,N,00839.55304,W,AA,12,0.9,12.9,50.3,,*47",
    "$GPGLL,4037.98466,N,00839.55304,W,101503.00,A,A*7C",
]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.one_of(
    st.sampled_from(SENTENCES),
    st.text(max_size=90),
    st.binary(max_size=60).map(lambda b: b.decode("latin-1")),
    st.builds(lambda s, i, c: s[:i] + c + s[i + 1:], st.sampled_from(SENTENCES), st.integers(0, 80),
              st.sampled_from(list(",*$.-0123456789ANSEW\x00"))),
), min_size=1, max_size=15))
def test_random_and_mutated_sentences_never_crash(tmp_path, lines):
    p = tmp_path / "fuzz.nmea"
    p.write_text("\n".join(line.replace("\n", " ").replace("\r", " ") for line in lines), encoding="utf-8", errors="replace")
    try:
        s = read_nmea_log(p)
    except FormatError as err:
        assert "fuzz.nmea" in str(err)
        return
    assert np.all(np.abs(s.gps.lat_deg) <= 90) and np.all(np.abs(s.gps.lon_deg) <= 180)
    assert s.provenance["nmea"]["sentences"] >= 1
