"""Runs the pipeline off the UI thread and reports progress through Qt signals."""

from __future__ import annotations

import threading
from pathlib import Path

from PySide6.QtCore import QObject, Qt, QThread, Signal

from .. import pipeline
from ..config import NavgisConfig
from ..errors import NavgisError


class PipelineWorker(QObject):
    progress = Signal(str, float)
    finished = Signal(object, object)  # survey, result
    failed = Signal(str)

    def __init__(self, survey_path: Path, config: NavgisConfig) -> None:
        super().__init__()
        self._path = survey_path
        self._config = config
        self._cancel = threading.Event()

    def cancel(self) -> None:
        self._cancel.set()

    def run(self) -> None:
        from ..formats.detect import open_survey

        try:
            self.progress.emit("read", 0.0)
            survey = open_survey(self._path, self._config)
            result = pipeline.run(survey, self._config, self.progress.emit, self._cancel.is_set)
        except pipeline.Cancelled:
            self.failed.emit("Processing cancelled.")
            return
        except NavgisError as err:
            self.failed.emit(str(err))
            return
        except Exception as err:  # a bug must not kill the app: show it
            self.failed.emit(f"internal error: {type(err).__name__}: {err}")
            return
        self.finished.emit(survey, result)


def start(worker: PipelineWorker) -> QThread:
    thread = QThread()
    worker.moveToThread(thread)
    thread.started.connect(worker.run)
    # Direct: quit() is thread-safe, and a queued quit could sit behind the window's own slots.
    worker.finished.connect(thread.quit, Qt.ConnectionType.DirectConnection)
    worker.failed.connect(thread.quit, Qt.ConnectionType.DirectConnection)
    thread.start()
    return thread
