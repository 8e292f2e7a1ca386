"""What a damaged ROS 2 sqlite3 bag still holds: every row of its `messages` table that SQLite can read.

A bag cut short (the recorder killed, a copy interrupted) or with a bad block opens as nothing:
SQLite refuses the whole file ("database disk image is malformed") once its header counts more
pages than the file has, and a reader stops at the first damaged page of a table scan. Here the
file is copied with its header's page count set to the pages that are there, and the rows are read
by id in blocks, halving a block that fails, so a damaged page loses only the rows on it. By hand
because no library salvages a bag: ROS 2's own `ros2 bag reindex` rebuilds only metadata.yaml,
and SQLite's `.recover` is in its command-line shell, which a machine need not have.
"""

from __future__ import annotations

import shutil
import sqlite3
import struct
import tempfile
from collections.abc import Callable, Iterator
from contextlib import closing
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

MAGIC = b"SQLite format 3\x00"
BLOCK = 256        # ids per query: rosbag2 numbers its rows 1, 2, 3, ...
SMALLEST = 8       # a block this small that fails is lost whole (one damaged page holds about this many rows)
GIVE_UP = 64       # blocks without one row after the last good one: the end of the table, or beyond the damage


def db3_of(path: Path) -> Path | None:
    """The sqlite3 file of a ROS 2 bag (the file itself, or the one in its folder), or None."""
    if path.is_dir():
        files = sorted(path.glob("*.db3"))
        return files[0] if files else None
    with open(path, "rb") as f:
        return path if f.read(len(MAGIC)) == MAGIC else None


def _readable_copy(db3: Path, into: Path) -> Path:
    """A copy SQLite opens: whole pages only, and the header's page count says how many there are."""
    copy = into / "salvage.db3"
    shutil.copyfile(db3, copy)
    with open(copy, "r+b") as f:
        header = f.read(100)
        (size,) = struct.unpack_from(">H", header, 16)
        page = 65536 if size == 1 else size
        pages = copy.stat().st_size // page
        f.truncate(pages * page)
        f.seek(28)
        f.write(struct.pack(">I", pages))
    return copy


def _rows(con: sqlite3.Connection, lo: int, hi: int,
          lost: list[tuple[int, int]]) -> list[tuple[int, int, int, bytes]]:
    """The readable rows with lo <= id < hi; the id ranges that could not be read go to `lost`."""
    try:
        return con.execute("SELECT id, topic_id, timestamp, data FROM messages WHERE id >= ? AND id < ? ORDER BY id",
                           (lo, hi)).fetchall()
    except (sqlite3.DatabaseError, UnicodeDecodeError):
        if hi - lo <= SMALLEST:
            lost.append((lo, hi))
            return []
        mid = (lo + hi) // 2
        return _rows(con, lo, mid, lost) + _rows(con, mid, hi, lost)


def _utc(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, timezone.utc).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3]


def _topics(con: sqlite3.Connection) -> dict[int, tuple[str, str]]:
    return {int(i): (str(name), str(kind)) for i, name, kind in con.execute("SELECT id, name, type FROM topics")}


def salvage(path: Path, wanted: Callable[[str], bool], store: Any,
            damage: list[str]) -> Iterator[tuple[str, str, int, Any]]:
    """(topic, ROS 2 type name, time ns, message) of every readable row; what was lost goes to `damage`."""
    db3 = db3_of(path)
    if db3 is None:
        return
    with tempfile.TemporaryDirectory(prefix="navgis-salvage-") as tmp:
        with closing(sqlite3.connect(f"file:{_readable_copy(db3, Path(tmp))}?mode=ro", uri=True)) as con:
            con.text_factory = lambda b: b.decode("utf-8", "replace")  # a damaged name is still a name
            try:
                topics = _topics(con)
            except (sqlite3.DatabaseError, UnicodeDecodeError):  # a damaged schema: column names that are no text
                return  # no topic table: nothing says what the rows are
            lost: list[tuple[int, int]] = []
            read = skipped = 0
            last_good = lo = 0
            first_ns, last_ns = None, None
            while lo - last_good < GIVE_UP * BLOCK:
                for row_id, topic_id, stamp, data in _rows(con, lo, lo + BLOCK, lost):
                    last_good = int(row_id)
                    if not (isinstance(topic_id, int) and isinstance(stamp, int) and isinstance(data, bytes)):
                        skipped += 1  # a damaged record: SQLite stores any type in any column
                        continue
                    read += 1
                    first_ns = int(stamp) if first_ns is None else min(first_ns, int(stamp))
                    last_ns = int(stamp) if last_ns is None else max(last_ns, int(stamp))
                    topic, typename = topics.get(int(topic_id), ("", ""))
                    if not wanted(typename):
                        continue
                    try:
                        msg = store.deserialize_cdr(bytes(data), typename)
                    except Exception:  # noqa: BLE001 - a payload damaged on a readable page: skip it
                        skipped += 1
                        continue
                    yield topic, typename, int(stamp), msg
                lo += BLOCK
    if read:
        inside = sum(min(hi, last_good) - lo for lo, hi in lost if lo < last_good)
        tail = any(hi > last_good for _, hi in lost)
        damage.append(f"{db3.name} is damaged: salvaged {read:,} messages, {_utc(first_ns)} to {_utc(last_ns)} "
                      f"UTC ({(last_ns - first_ns) / 1e9:.1f} s)"
                      f"{f'; at most {inside:,} lost on unreadable pages among them' if inside else ''}"
                      f"{f'; {skipped} undecodable' if skipped else ''}"
                      f"{'; nothing after message ' + format(last_good, ',') + ' could be read (cut short?)' if tail else ''}")
