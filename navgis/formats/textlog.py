"""Opening text logs whatever their compression, and counting the lines a reader skips."""

from __future__ import annotations

import bz2
import gzip
import io
import lzma
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from ..errors import FormatError

MAX_LISTED = 20  # skipped lines listed by number; the rest are only counted


def open_text(path: Path, binary: bool = False) -> IO[str]:
    """The file as text (or bytes), decompressed by its magic bytes (.gz, .bz2, .xz) rather than its name."""
    if not path.exists():
        raise FormatError(f"{path}: file not found")
    if path.is_dir():
        raise FormatError(f"{path}: is a folder; expected a log file")
    with open(path, "rb") as f:
        magic = f.read(6)
    if magic.startswith(b"\x1f\x8b\x08"):
        raw: IO[bytes] = gzip.open(path, "rb")
    elif magic[:3] == b"BZh" and magic[3:4].isdigit():
        raw = bz2.open(path, "rb")
    elif magic.startswith(b"\xfd7zXZ"):
        raw = lzma.open(path, "rb")
    else:
        raw = open(path, "rb")
    if binary:
        return raw  # type: ignore[return-value]
    return io.TextIOWrapper(raw, encoding="utf-8", errors="replace", newline=None)


MAX_LINE_CHARS = 1 << 20   # no log line is a megabyte; a file without newlines is not read whole


def iter_lines(path: Path, damage: list[str] | None = None) -> Iterator[tuple[int, str]]:
    """(line number, line) of a text log. Damaged compressed data (a .gz or .bz2 cut short): with
    `damage` given, the lines before it are kept and the loss is said there; else a FormatError
    naming the line. A line longer than MAX_LINE_CHARS is a FormatError (read in bounded pieces,
    so a 300 MB file with no newline costs no more than a megabyte)."""
    line_no = 0
    try:
        with open_text(path) as f:
            while True:
                line = f.readline(MAX_LINE_CHARS + 1)
                if not line:
                    return
                line_no += 1
                if len(line) > MAX_LINE_CHARS:
                    raise FormatError(f"{path}: line {line_no} is longer than {MAX_LINE_CHARS:,} characters; "
                                      "not a text log navgis reads")
                yield line_no, line
    except (OSError, EOFError, zlib.error, lzma.LZMAError) as err:
        if damage is None or line_no == 0:
            raise FormatError(f"{path}: compressed data damaged after line {line_no}: {err}") from None
        damage.append(f"compressed data damaged after line {line_no} ({err}): the {line_no:,} lines before it are read")


@dataclass
class SkipLog:
    """Lines a reader could not use: counted, the first few listed with their line number and reason."""

    source: str
    count: int = 0
    listed: list[str] = field(default_factory=list)
    ignored_types: dict[str, int] = field(default_factory=dict)

    def skip(self, line_no: int, reason: str) -> None:
        self.count += 1
        if len(self.listed) < MAX_LISTED:
            self.listed.append(f"line {line_no}: {reason}")

    def ignore(self, kind: str) -> None:
        self.ignored_types[kind] = self.ignored_types.get(kind, 0) + 1

    def as_dict(self) -> dict[str, object]:
        return {"skipped_lines": self.count, "skipped_examples": list(self.listed), "ignored_types": dict(self.ignored_types)}

    def read_error(self, what: str) -> FormatError:
        detail = f"; {self.count} lines skipped, e.g. {self.listed[0]}" if self.listed else ""
        return FormatError(f"{self.source}: {what}{detail}")
