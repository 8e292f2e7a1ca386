"""Decode NMEA 0183 sentences (pynmea2) into GPS fixes, one per receiver epoch.

Checksum failures and unparsable lines are counted and skipped, never fatal. A position is
emitted only where the receiver claims a fix: GGA quality 1-5 (not 0 invalid, 6 estimated,
7 manual, 8 simulation), RMC/GLL status A, GNS mode not N/E/M/S.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pynmea2

from ..model import GpsFixes, NmeaLog

GOOD_GGA_QUALITY = frozenset({1, 2, 3, 4, 5})


@dataclass
class NmeaStats:
    sentences: int = 0
    bad_checksum: int = 0
    missing_checksum: int = 0
    unparsable: int = 0
    ignored_types: dict[str, int] = field(default_factory=dict)
    epochs: int = 0
    epochs_without_fix: int = 0


@dataclass
class _Epoch:
    stamp_ns: int
    time_key: str
    lat: float | None = None
    lon: float | None = None
    alt: float = float("nan")
    quality: int | None = None
    hdop: float = float("nan")
    sats: int = 0
    status_ok: bool | None = None
    kinds: set[str] = field(default_factory=set)


def _float(v: str | None) -> float:
    try:
        return float(v) if v not in (None, "") else float("nan")
    except ValueError:
        return float("nan")


def _time_key(field: str) -> str:
    """One key per instant: "130711" and "130711.00" (two sentences of one epoch) are the same."""
    try:
        return f"{round(float(field) * 100):d}" if field.strip() else ""
    except ValueError:
        return field


def _merge(epochs: list[_Epoch], stamp: int, kind: str, msg: pynmea2.NMEASentence) -> None:
    """Fold one position sentence into its epoch (sentences of one epoch share a UTC time)."""
    key = _time_key(str(getattr(msg, "data", [""])[0] if kind != "GLL" else msg.data[4]))
    # A new epoch starts when the UTC time changes. Receivers without a fix print empty times, so
    # there a sentence type coming round again starts one; with a time, a second GGA of the same
    # instant (GPGGA and GLGGA from one receiver) belongs to it.
    if not epochs or epochs[-1].time_key != key or (key == "" and kind in epochs[-1].kinds):
        epochs.append(_Epoch(stamp, key))
    ep = epochs[-1]
    repeated = kind in ep.kinds   # the same type again within one instant: another talker's copy
    ep.kinds.add(kind)
    try:
        lat, lon = (msg.latitude, msg.longitude) if getattr(msg, "lat", "") and getattr(msg, "lon", "") else (None, None)
    except (ValueError, TypeError):
        lat, lon = None, None
    if kind == "GGA":
        if repeated and ep.quality in GOOD_GGA_QUALITY:
            return  # the epoch's first GGA with a fix stands (GPGGA and GLGGA of one receiver)
        ep.quality = int(msg.gps_qual) if str(msg.gps_qual).isdigit() else 0
        ep.hdop = _float(msg.horizontal_dil)
        sats_field = str(msg.num_sats).strip()
        ep.sats = int(sats_field) if sats_field.isdigit() else 0
        ep.alt = _float(msg.altitude)
        # quality 1 with 0 satellites in use is a receiver holding its last position, not a fix
        no_sats = sats_field.isdigit() and int(sats_field) == 0
        if ep.quality in GOOD_GGA_QUALITY and lat is not None and not no_sats:
            ep.lat, ep.lon = lat, lon
        elif no_sats:
            ep.quality = 0
    elif kind in ("RMC", "GLL"):
        ok = msg.status == "A"
        ep.status_ok = ok if ep.status_ok is None else (ep.status_ok and ok)
        if ok and lat is not None and ep.lat is None and ep.quality is None:
            ep.lat, ep.lon = lat, lon
    elif kind == "GNS":
        mode = str(msg.mode_indicator or "N")
        if any(c in "ADFPR" for c in mode) and lat is not None:
            ep.lat, ep.lon = lat, lon
            ep.hdop = _float(msg.hdop)
            ep.alt = _float(msg.altitude)
            ep.sats = int(msg.num_sats) if str(msg.num_sats).isdigit() else 0
            ep.quality = ep.quality or 1


def decode(log: NmeaLog) -> tuple[GpsFixes, NmeaStats]:
    stats = NmeaStats()
    epochs: list[_Epoch] = []
    for stamp, line in zip(log.stamp_ns.tolist(), log.sentences):
        line = line.strip()
        if not line.startswith(("$", "!")):
            stats.unparsable += 1
            continue
        stats.sentences += 1
        has_checksum = "*" in line[-4:]
        if not has_checksum:
            stats.missing_checksum += 1  # NMEA makes it optional for some talkers: parse, but say so
        try:
            msg = pynmea2.parse(line, check=has_checksum)
        except pynmea2.ChecksumError:
            stats.bad_checksum += 1
            continue
        except (pynmea2.ParseError, ValueError, TypeError, AttributeError):
            stats.unparsable += 1
            continue
        kind = type(msg).__name__
        if kind not in ("GGA", "RMC", "GNS", "GLL"):
            name = line[3:6] if line.startswith("$") and not line.startswith("$P") else line[1:6]
            stats.ignored_types[name] = stats.ignored_types.get(name, 0) + 1
            continue
        try:
            _merge(epochs, stamp, kind, msg)
        except (ValueError, TypeError, AttributeError, IndexError):
            stats.unparsable += 1  # pynmea2 parses lazily: a bad field shows up only when read
    stats.epochs = len(epochs)
    good = [e for e in epochs
            if e.lat is not None and e.status_ok is not False and (e.quality is None or e.quality in GOOD_GGA_QUALITY)]
    stats.epochs_without_fix = stats.epochs - len(good)
    fixes = GpsFixes(
        np.array([e.stamp_ns for e in good], dtype=np.int64),
        np.array([e.lat for e in good]), np.array([e.lon for e in good]), np.array([e.alt for e in good]),
        np.array([e.quality if e.quality is not None else 1 for e in good]),
        np.array([e.hdop for e in good]), np.array([e.sats for e in good]),
    )
    return fixes, stats
