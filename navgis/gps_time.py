"""UTC (Unix seconds) to GPS time, as LAS files and receivers count it.

GPS time started at 1980-01-06 00:00:00 UTC and does not stop for leap seconds, so it runs ahead
of UTC by the leap seconds inserted since. The table is short and changes only when the IERS
announces a new leap second (none since 2017, and none is planned): a dependency for it (astropy)
would be larger than all of navgis's own time code.
"""

from __future__ import annotations

import numpy as np

GPS_EPOCH_UNIX_S = 315_964_800          # 1980-01-06T00:00:00Z
ADJUSTED_OFFSET_S = 1_000_000_000       # LAS "adjusted standard GPS time" = GPS seconds - 1e9
# Unix time of each leap second's start (UTC), after which GPS - UTC grows by one more second.
_LEAPS_UNIX_S = np.array([
    362_793_600,    # 1981-07-01
    394_329_600,    # 1982-07-01
    425_865_600,    # 1983-07-01
    489_024_000,    # 1985-07-01
    567_993_600,    # 1988-01-01
    631_152_000,    # 1990-01-01
    662_688_000,    # 1991-01-01
    709_948_800,    # 1992-07-01
    741_484_800,    # 1993-07-01
    773_020_800,    # 1994-07-01
    820_454_400,    # 1996-01-01
    867_715_200,    # 1997-07-01
    915_148_800,    # 1999-01-01
    1_136_073_600,  # 2006-01-01
    1_230_768_000,  # 2009-01-01
    1_341_100_800,  # 2012-07-01
    1_435_708_800,  # 2015-07-01
    1_483_228_800,  # 2017-01-01
], dtype=np.float64)


def leap_seconds(unix_s: np.ndarray) -> np.ndarray:
    """GPS - UTC in seconds at each Unix time (18 since 2017)."""
    return np.searchsorted(_LEAPS_UNIX_S, np.asarray(unix_s, dtype=np.float64), side="right").astype(np.float64)


def unix_to_gps(unix_s: np.ndarray) -> np.ndarray:
    """Seconds since the GPS epoch, leap seconds included."""
    u = np.asarray(unix_s, dtype=np.float64)
    return u - GPS_EPOCH_UNIX_S + leap_seconds(u)


def unix_to_adjusted_gps(unix_s: np.ndarray) -> np.ndarray:
    """LAS 1.4's adjusted standard GPS time (GPS seconds - 1e9), what point formats 6-10 hold."""
    return unix_to_gps(unix_s) - ADJUSTED_OFFSET_S
