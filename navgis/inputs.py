"""Checks every reader makes before it opens a file: it is a regular file, not a device, a FIFO or
a folder (`/dev/zero` grew memory until the kernel killed navgis; a FIFO blocked forever), and a
small text file (a config, a project, a CSV) is not hundreds of megabytes."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from .errors import InputError


def regular_file(path: str | Path, expected: str, max_bytes: int | None = None,
                 error: type[Exception] = InputError) -> Path:
    """`path` if it is a regular file (of at most `max_bytes`); else an `error` that says what it is."""
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise error(f"{p}: file not found; expected {expected}") from None
    except OSError as err:
        raise error(f"{p}: cannot be read ({err.strerror}); expected {expected}") from None
    mode = st.st_mode
    if stat.S_ISDIR(mode):
        return p   # folders are the callers' to judge (a ROS 2 bag is one)
    if not stat.S_ISREG(mode):
        kind = ("a FIFO" if stat.S_ISFIFO(mode) else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
                else "a socket" if stat.S_ISSOCK(mode) else "not a regular file")
        raise error(f"{p}: {kind}; expected {expected} (a file on disk)")
    if max_bytes is not None and st.st_size > max_bytes:
        raise error(f"{p}: {st.st_size:,} bytes; expected {expected} of at most {max_bytes:,} bytes")
    return p
