"""Open any recording navgis reads, by what the file is (its bytes), not only by its name."""

from __future__ import annotations

from pathlib import Path

from ..config import NavgisConfig
from ..errors import FormatError
from ..model import Survey
from .textlog import open_text

SURVEY_SUFFIXES = ".mcap .bag .db3 .clf .log .gz .bz2 .nmea .txt"
CLOUD_SUFFIXES = (".pcd", ".ply", ".las", ".laz", ".xyz", ".csv")


def _first_token(path: Path) -> str:
    import lzma
    import zlib

    try:
        with open_text(path) as f:
            for _ in range(200):
                line = f.readline(4096)
                if not line:
                    break
                tokens = line.split()
                if tokens and not tokens[0].startswith("#"):
                    return tokens[0]
    except (OSError, EOFError, zlib.error, lzma.LZMAError) as err:
        with open(path, "rb") as raw:
            magic = raw.read(3)
        if magic.startswith((b"\x1f\x8b", b"BZh")):
            raise FormatError(f"{path}: compressed, but damaged at its start ({err}); nothing in it can be read") from None
        return ""
    except ValueError:
        return ""
    return ""


_NMEA = None


def _looks_like_nmea(path: Path, head_bytes: int = 65536) -> bool:
    """Two or more sentences with a good checksum in the first 64 KiB, wherever they start: a serial
    capture begins mid-sentence, after a binary preamble or noise (gpsd's ublox-8, tcp-torture...)."""
    import re

    global _NMEA
    if _NMEA is None:
        _NMEA = re.compile(rb"[$!]([A-Z]{2}[A-Z0-9]{2,4},[\x20-\x7e]*?)\*([0-9A-Fa-f]{2})")
    try:
        with open_text(path, binary=True) as f:
            head = f.read(head_bytes)
    except (OSError, EOFError, ValueError):
        return False
    good = 0
    for m in _NMEA.finditer(head):
        total = 0
        for b in m.group(1):
            total ^= b
        good += total == int(m.group(2), 16)
        if good >= 2:
            return True
    return False


def open_survey(path: str | Path, config: NavgisConfig | None = None) -> Survey:
    """A Survey from a navgis .mcap, a ROS 1/2 bag (file or folder), a bare ROS 2 .mcap, a CARMEN or NMEA log,
    with the config's [rig] corrections (a calibration) applied, so that every stage sees the same rig."""
    survey = _read_survey(path, config)
    if config is None:
        return survey
    from ..rig_settings import with_rig_config

    return with_rig_config(survey, config.rig)


def _read_survey(path: str | Path, config: NavgisConfig | None) -> Survey:
    from ..inputs import regular_file

    p = regular_file(path, "a survey (.mcap, .bag, a ROS 2 bag folder, a CARMEN or NMEA log)")
    if p.is_dir():
        if (p / "metadata.yaml").exists() or any(p.glob("*.db3")):
            from .rosbag import read_bag

            return read_bag(p, config)
        raise FormatError(f"{p}: a folder without metadata.yaml or a .db3 file; expected a ROS 2 bag folder or a survey file")
    if p.suffix.lower() in CLOUD_SUFFIXES:
        raise FormatError(f"{p}: a point cloud, not a survey; it has no trajectory or GPS to process")
    with open(p, "rb") as f:
        head = f.read(16)
    if not head:
        raise FormatError(f"{p}: empty file; expected a survey ({SURVEY_SUFFIXES})")
    if head.startswith(b"\x89MCAP"):
        from .survey_mcap import is_navgis_survey, read_survey

        if is_navgis_survey(p):
            return read_survey(p)
        from .rosbag import read_bag

        return read_bag(p, config)
    if head.startswith(b"#ROSBAG"):
        from .rosbag import read_bag

        return read_bag(p, config)
    if head.startswith(b"SQLite format 3"):
        from .rosbag import read_bag

        return read_bag(p.parent if (p.parent / "metadata.yaml").exists() else p, config)
    token = _first_token(p)
    from .carmen import LASER_KINDS

    if token in LASER_KINDS or token in ("ODOM", "PARAM", "SYNC", "TRUEPOS"):
        from .carmen import read_carmen

        return read_carmen(p)
    if token.startswith(("$", "!")) or _looks_like_nmea(p):
        from .nmea_log import read_nmea_log

        return read_nmea_log(p)
    raise FormatError(f"{p}: not a format navgis reads (a navgis or ROS 2 .mcap, a ROS 1 .bag, a ROS 2 bag folder, "
                      "a CARMEN log or an NMEA log)")
