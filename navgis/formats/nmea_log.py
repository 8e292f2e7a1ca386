"""Plain NMEA 0183 logs from a separate GPS receiver: one sentence per line, `#` comments.

A log has no host clock, so each sentence is stamped with the UTC time it carries, on the date
from RMC or ZDA. Before the first date, 1970-01-01 is assumed and a warning says so. The day
rolls over when the time of day falls back by more than 12 hours.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np

from ..errors import FormatError
from ..model import NmeaLog, Rig, Survey
from .nmea import decode
from .textlog import iter_lines

DAY_NS = 86_400 * 1_000_000_000


def _time_of_day_ns(field: str) -> int | None:
    try:
        hh, mm, ss = int(field[0:2]), int(field[2:4]), float(field[4:])
    except (ValueError, IndexError):
        return None
    if not (0 <= hh < 24 and 0 <= mm < 60 and 0 <= ss < 61):
        return None
    return ((hh * 60 + mm) * 60) * 1_000_000_000 + int(round(ss * 1e9))


def _date_ns(sentence: str) -> int | None:
    body = sentence.split("*")[0].split(",")
    try:
        if body[0][3:] == "RMC" and len(body) > 9 and len(body[9]) == 6:
            d, m, y = int(body[9][0:2]), int(body[9][2:4]), int(body[9][4:6])
            y += 2000 if y < 80 else 1900
        elif body[0][3:] == "ZDA" and len(body) > 4:
            d, m, y = int(body[2]), int(body[3]), int(body[4])
        else:
            return None
        return int(dt.datetime(y, m, d, tzinfo=dt.timezone.utc).timestamp()) * 1_000_000_000
    except (ValueError, IndexError):
        return None


TIME_FIELD = {"GGA": 1, "RMC": 1, "GNS": 1, "ZDA": 1, "GLL": 5, "GST": 1, "GBS": 1, "GRS": 1}


def stamp_sentences(lines: list[str]) -> tuple[np.ndarray, list[str]]:
    """A UTC stamp for every sentence: its own time where it has one, else the last one seen.

    Sentences before the first date (RMC or ZDA) take that first date: a receiver prints its
    first GGA before its first RMC.
    """
    warnings: list[str] = []
    dates = [_date_ns(line) for line in lines]
    first_date = next((d for d in dates if d is not None), None)
    if first_date is None:
        warnings.append("no date in the log (no RMC or ZDA): times are on 1970-01-01")
    stamps: list[int | None] = []
    date = first_date or 0
    last_tod = None
    day_offset = 0
    current = None
    backwards = 0
    for line, d in zip(lines, dates):
        body = line.split("*")[0].split(",")
        kind = body[0][3:] if len(body[0]) >= 6 else ""
        if d is not None and d != date:
            date, day_offset = d, 0
        k = TIME_FIELD.get(kind)
        tod = _time_of_day_ns(body[k]) if k is not None and len(body) > k and body[k] else None
        if tod is not None:
            if last_tod is not None and tod < last_tod - DAY_NS // 2:
                day_offset += DAY_NS
            elif last_tod is not None and tod < last_tod:
                backwards += 1   # a receiver clock that steps back (a reset, a leap-second bug)
            last_tod = tod
            current = date + day_offset + tod
        stamps.append(current)
    if backwards:
        warnings.append(f"the receiver's clock runs backwards {backwards} time(s): those fixes are out of time order")
    # Sentences before the first time of day (a receiver without a fix prints empty times) take it.
    first = next((t for t in stamps if t is not None), date)
    return np.array([first if t is None else t for t in stamps], dtype=np.int64), warnings


def read_nmea_log(path: str | Path) -> Survey:
    p = Path(path)
    lines: list[str] = []
    damage: list[str] = []
    for _, line in iter_lines(p, damage):
        s = line.strip().lstrip("\ufeff")
        if s and not s.startswith(("#", "$", "!")):
            # noise or a cut sentence before one (a capture that starts mid-stream): from the last start
            start = max(s.rfind("$"), s.rfind("!"))
            s = s[start:] if start > 0 else s
        if s and not s.startswith("#"):
            lines.append(s)
    if not lines:
        raise FormatError(f"{p}: no NMEA sentences (empty, or only comments)")
    stamps, warnings = stamp_sentences(lines)
    warnings = damage + warnings
    nmea = NmeaLog(stamps, tuple(lines))
    fixes, stats = decode(nmea)
    if stats.sentences == 0:
        raise FormatError(f"{p}: no line starts with '$' or '!'; not an NMEA log")
    provenance = {"format": "nmea", "source": p.name, "warnings": warnings,
                  "nmea": {"sentences": stats.sentences, "bad_checksum": stats.bad_checksum,
                           "missing_checksum": stats.missing_checksum, "unparsable": stats.unparsable,
                           "epochs": stats.epochs, "epochs_without_fix": stats.epochs_without_fix,
                           "ignored_types": stats.ignored_types}}
    return Survey(Rig("GPS log", None, None), None, None, nmea, fixes, None, provenance)
