"""Runs the pipeline off the UI thread; the window polls its messages with a timer.

A plain Python thread and a queue, not Qt signals from a worker QThread: emitting a signal takes
a Qt mutex (shared in a pool by unrelated objects) and then the GIL, while the UI thread may
hold the GIL and wait on that mutex when it deletes an old widget. That deadlock happened in
the test suite. Here the worker never touches Qt.
"""

from __future__ import annotations

import queue
import threading
from pathlib import Path
from typing import Any

from .. import pipeline
from ..config import NavgisConfig
from ..errors import NavgisError


class PipelineRun:
    """One processing run. Messages: ("progress", stage, fraction), ("finished", survey, result), ("failed", text)."""

    def __init__(self, survey_path: Path, config: NavgisConfig) -> None:
        self._path = survey_path
        self._config = config
        self._cancel = threading.Event()
        self.messages: queue.Queue[tuple[Any, ...]] = queue.Queue()
        self._thread = threading.Thread(target=self._run, name="navgis-pipeline", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def cancel(self) -> None:
        self._cancel.set()

    def alive(self) -> bool:
        return self._thread.is_alive()

    def join(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)

    def _run(self) -> None:
        from ..formats.detect import open_survey

        post = self.messages.put
        try:
            post(("progress", "read", 0.0))
            survey = open_survey(self._path, self._config)
            result = pipeline.run(survey, self._config, lambda s, f: post(("progress", s, f)), self._cancel.is_set)
        except pipeline.Cancelled:
            post(("failed", "Processing cancelled."))
            return
        except NavgisError as err:
            post(("failed", str(err)))
            return
        except Exception as err:  # a bug must not kill the app: show it
            post(("failed", f"internal error: {type(err).__name__}: {err}"))
            return
        post(("finished", survey, result))
