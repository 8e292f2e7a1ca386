"""Write outputs atomically: to a temporary file beside the target, then rename over it.

An interrupted or failed export leaves the previous file intact and no half-written file.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from ..errors import OutputError


@contextlib.contextmanager
def atomic_path(target: Path, overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; on success rename it to `target`."""
    target = Path(target)
    if target.exists() and not overwrite:
        raise OutputError(f"{target}: exists and won't be overwritten without --overwrite")
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise OutputError(f"{target}: folder {folder} does not exist")
    _remove_stale_parts(folder, target)
    try:
        # keep the real suffix last: GDAL checks a GeoPackage's extension; the pid says whose it is
        fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.{os.getpid()}.", suffix=f".part{target.suffix}", dir=folder)
    except OSError as err:
        raise OutputError(f"{target}: cannot write in {folder}: {err.strerror}") from None
    os.close(fd)
    tmp_path = Path(tmp)
    tmp_path.unlink()  # writers such as GDAL refuse to open an existing empty file
    try:
        try:
            yield tmp_path
            _check_written(tmp_path, target)
            os.replace(tmp_path, target)
        except OSError as err:  # a writer's own error (a full disk: ENOSPC, EFBIG) names the temporary file
            kept = "; the previous file is kept" if target.exists() else ""
            raise OutputError(f"{target}: write failed: {err.strerror or err}{kept}") from None
    except BaseException:
        for side in SIDECARS:
            with contextlib.suppress(OSError):
                Path(f"{tmp_path}{side}").unlink()
        raise


SIDECARS = ("", "-journal", "-wal", "-shm", ".aux.xml")


def _remove_stale_parts(folder: Path, target: Path) -> None:
    """Temporary files a killed run left for this target (kill -9 runs no clean-up): those whose
    process is gone are removed, so that they never pile up beside the user's files."""
    prefix, suffix = f".{target.stem}.", f".part{target.suffix}"
    try:
        # with their writers' sidecars: SQLite's -journal/-wal/-shm beside a GeoPackage, GDAL's .aux.xml
        names = [n for n in os.listdir(folder) if n.startswith(prefix) and suffix in n
                 and n.split(suffix, 1)[1] in SIDECARS]
    except OSError:
        return
    for name in names:
        pid_text = name[len(prefix):].split(".", 1)[0]
        if not pid_text.isdigit() or _alive(int(pid_text)):
            continue
        with contextlib.suppress(OSError):
            (folder / name).unlink()


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _check_written(tmp: Path, target: Path) -> None:
    """Before the rename: the file is there, not empty, and on the disk. A writer that does not
    report its write errors (GDAL on a full disk) left an empty or missing file, and fsync reports
    a write the kernel could not place (ENOSPC, EIO); either would have replaced a good file."""
    try:
        size = tmp.stat().st_size
    except FileNotFoundError:
        raise OutputError(f"{target}: the writer left no file (is the disk full?); the previous file is kept") from None
    if size == 0:
        raise OutputError(f"{target}: the writer wrote nothing (is the disk full?); the previous file is kept")
    try:
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError as err:
        raise OutputError(f"{target}: could not be written to disk ({err.strerror}); the previous file is kept") from None


def atomic_write_bytes(target: Path, data: bytes, overwrite: bool = True) -> Path:
    with atomic_path(target, overwrite) as tmp:
        try:
            tmp.write_bytes(data)
        except OSError as err:
            raise OutputError(f"{target}: write failed: {err.strerror}") from None
    return Path(target)


def atomic_write_text(target: Path, text: str, overwrite: bool = True) -> Path:
    return atomic_write_bytes(target, text.encode("utf-8"), overwrite)
