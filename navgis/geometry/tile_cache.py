"""The on-disk cache of what web map services sent: tiles, WMS images and WMTS capabilities, keyed by
their URL, shared by every project, size-limited (the least recently used go first).

A place once seen opens offline: a stale entry is used when the service cannot be reached. By hand
rather than requests-cache or similar: the cache must survive the app being killed mid-write (each
entry is renamed into place), and pruning by last use needs only the file times.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import time
from dataclasses import dataclass
from pathlib import Path

DEFAULT_MAX_BYTES = 500 * 2**20
DEFAULT_MAX_AGE_S = 30 * 86400.0   # then asked again; kept and used while the service is unreachable


def default_cache_dir() -> Path:
    """NAVGIS_CACHE_DIR, or the platform's user cache folder (the tests use their own)."""
    folder = os.environ.get("NAVGIS_CACHE_DIR")
    if folder:
        return Path(folder) / "tiles"
    from platformdirs import user_cache_dir

    return Path(user_cache_dir("navgis", appauthor=False)) / "tiles"


@dataclass(frozen=True)
class Cached:
    data: bytes
    fresh: bool   # younger than the cache's max age


class TileCache:
    def __init__(self, root: Path | None = None, max_bytes: int = DEFAULT_MAX_BYTES,
                 max_age_s: float = DEFAULT_MAX_AGE_S) -> None:
        self.root = Path(root) if root is not None else default_cache_dir()
        self.max_bytes = int(max_bytes)
        self.max_age_s = float(max_age_s)
        self._size: int | None = None

    def _path(self, url: str) -> Path:
        h = hashlib.sha256(url.encode("utf-8")).hexdigest()
        return self.root / h[:2] / h[2:]

    def get(self, url: str) -> Cached | None:
        p = self._path(url)
        try:
            data = p.read_bytes()
            stored = p.stat().st_mtime
            os.utime(p, (time.time(), stored))  # atime = last use (pruning), mtime = when it was fetched
        except OSError:
            return None
        return Cached(data, time.time() - stored <= self.max_age_s)

    def put(self, url: str, data: bytes) -> None:
        """Best effort: a cache that cannot be written (read-only, full disk) only costs a refetch."""
        p = self._path(url)
        tmp = p.with_name(f".{p.name}.{os.getpid()}.part")
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            old = p.stat().st_size if p.exists() else 0
            tmp.write_bytes(data)
            os.replace(tmp, p)
        except OSError:
            with contextlib.suppress(OSError):
                tmp.unlink()
            return
        self._size = self.size() + len(data) - old
        if self._size > self.max_bytes:
            self.prune()

    def size(self) -> int:
        if self._size is None:
            self._size = sum(f.stat().st_size for f in self._entries())
        return self._size

    def _entries(self) -> list[Path]:
        if not self.root.is_dir():
            return []
        return [f for d in self.root.iterdir() if d.is_dir() for f in d.iterdir() if not f.name.startswith(".")]

    def prune(self, target_bytes: int | None = None) -> int:
        """Remove the least recently used entries until the cache holds at most `target_bytes`
        (90 % of the limit: a little room, so that every new tile does not prune again). Returns the
        bytes removed."""
        target = int(self.max_bytes * 0.9) if target_bytes is None else target_bytes
        entries = []
        for f in self._entries():
            try:
                st = f.stat()
            except OSError:
                continue
            entries.append((st.st_atime, st.st_size, f))
        total = sum(e[1] for e in entries)
        removed = 0
        for _, size, f in sorted(entries):
            if total - removed <= target:
                break
            try:
                f.unlink()
                removed += size
            except OSError:
                pass
        self._size = total - removed
        return removed
