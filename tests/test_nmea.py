"""NMEA decoding: fixes only where the receiver claims one, bad lines counted not fatal."""

import numpy as np
import pytest

from navgis.formats.nmea import decode
from navgis.model import NmeaLog

GOOD = [
    "$GPGGA,101501.00,4037.98466,N,00839.55304,W,1,11,1.1,12.9,M,50.3,M,,*46",
    "$GPRMC,101501.00,A,4037.98466,N,00839.55304,W,0.97,67.0,120526,,,A*45",
]


def _log(lines):
    return NmeaLog(np.arange(len(lines)) * 1000, tuple(lines))


def test_one_fix_per_epoch_with_quality_figures():
    fixes, stats = decode(_log(GOOD))
    assert len(fixes) == 1 and stats.epochs == 1
    assert fixes.lat_deg[0] == pytest.approx(40 + 37.98466 / 60, abs=1e-9)
    assert fixes.lon_deg[0] == pytest.approx(-(8 + 39.55304 / 60), abs=1e-9)
    assert (fixes.quality[0], fixes.satellites[0]) == (1, 11)
    assert fixes.hdop[0] == pytest.approx(1.1)


def test_bad_checksum_and_garbage_are_counted_and_skipped():
    corrupt = GOOD[0][:-2] + "00"
    fixes, stats = decode(_log([corrupt, "\x00\xffgarbage", "$GPXXX,1,2", GOOD[0], GOOD[1]]))
    assert len(fixes) == 1
    assert stats.bad_checksum == 1 and stats.missing_checksum == 1 and stats.unparsable >= 1


@pytest.mark.parametrize("quality", ["0", "6", "8"])
def test_no_position_where_the_receiver_claims_no_fix(quality):
    import pynmea2

    gga = pynmea2.GGA("GP", "GGA", ("101502.00", "4037.98466", "N", "00839.55304", "W", quality, "05", "2.0",
                                   "12.9", "M", "50.3", "M", "", ""))
    fixes, stats = decode(_log([str(gga)]))
    assert len(fixes) == 0 and stats.epochs_without_fix == 1


def test_rmc_void_gives_no_position():
    void = "$GPRMC,101503.00,V,4037.98466,N,00839.55304,W,0.0,0.0,120526,,,N"
    import pynmea2

    msg = pynmea2.parse(void + "*" + format(pynmea2.NMEASentence.checksum(void[1:]), "02X"))
    fixes, _ = decode(_log([str(msg)]))
    assert len(fixes) == 0


def _cs(body: str) -> str:
    total = 0
    for ch in body:
        total ^= ord(ch)
    return f"${body}*{total:02X}"


def _log(lines):
    import numpy as np

    from navgis.model import NmeaLog

    return NmeaLog(np.arange(len(lines), dtype=np.int64) * 100_000_000, tuple(lines))


def test_one_epoch_whatever_the_time_s_decimals_or_the_talker():
    """saab-r4, sirfstarv, triton400: "130711" and "130711.00" in one epoch; GPGGA and GLGGA of one
    receiver; gpsd counts one fix each."""
    from navgis.formats.nmea import decode

    lines = []
    for k in range(5):
        t = f"1307{10 + k:02d}"
        lines += [_cs(f"GPGGA,{t},4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"),
                  _cs(f"GLGGA,{t}.00,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"),
                  _cs(f"GPRMC,{t}.00,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W")]
    fixes, stats = decode(_log(lines))
    assert len(fixes) == 5 and stats.epochs == 5


def test_quality_one_with_no_satellites_is_not_a_fix():
    """hemi: GGA quality 1 with 0 satellites in use is the last position held, 4 m off."""
    from navgis.formats.nmea import decode

    lines = [_cs("GPGGA,130710,4807.038,N,01131.000,E,1,00,0.9,545.4,M,46.9,M,,"),
             _cs("GPGGA,130711,4807.038,N,01131.000,E,1,07,0.9,545.4,M,46.9,M,,")]
    fixes, _ = decode(_log(lines))
    assert len(fixes) == 1 and fixes.satellites[0] == 7


def test_a_receiver_clock_that_runs_backwards_is_reported(tmp_path):
    from navgis.formats.nmea_log import read_nmea_log

    lines = [_cs(f"GPGGA,{t},4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,") for t in
             ("130710", "130711", "130705", "130706")]
    p = tmp_path / "back.nmea"
    p.write_text("\n".join(lines) + "\n")
    s = read_nmea_log(p)
    assert any("runs backwards 1 time" in w for w in s.provenance["warnings"])
