"""Fetches a web basemap off the UI thread: a thread (the work is waiting on sockets, which releases
the GIL) posting to a queue that the window drains with a timer, as worker.py does for the pipeline."""

from __future__ import annotations

import queue
import threading

from ..config import BasemapConfig


class BasemapFetch:
    def __init__(self, cfg: BasemapConfig, extent_lonlat: tuple[float, float, float, float], cache=None) -> None:  # noqa: ANN001
        self.cfg, self.extent, self.cache = cfg, extent_lonlat, cache
        self.messages: queue.Queue = queue.Queue()
        self.thread = threading.Thread(target=self._run, name="navgis-basemap", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def _run(self) -> None:
        from ..errors import NavgisError
        from ..geometry.map_services import service_basemap

        post = self.messages.put
        try:
            bm = service_basemap(self.cfg, self.extent, self.cache,
                                 progress=lambda done, total: post(("progress", done, total)))
        except NavgisError as err:
            post(("failed", str(err)))
        except Exception as err:  # a bug must not take the window down: say it  # noqa: BLE001
            post(("failed", f"basemap {self.cfg.name or self.cfg.source}: internal error: {type(err).__name__}: {err}"))
        else:
            post(("done", bm))
