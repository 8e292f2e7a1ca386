"""Runs the pipeline in its own process; the window polls its messages with a timer.

A process, not a thread: some stages run C code that keeps the GIL for tens of milliseconds at
a time (open3d's segment_plane holds it for ~90 ms), and in a thread each of those froze the
window. In a process nothing the pipeline does can block the UI. It is started with `spawn`
(a fork of a process running Qt is not safe), and the result comes back pickled (a 100 s
survey's cloud and layers: ~20 MB, ~20 ms). The worker never touches Qt. An earlier version
used Qt signals from a QThread and deadlocked (Qt's pooled mutex against the GIL); a queue and
a timer avoid that.
"""

from __future__ import annotations

import multiprocessing as mp
import queue
from pathlib import Path
from typing import Any

from ..config import NavgisConfig

_CTX = mp.get_context("spawn")


def _work(path: Path, config: NavgisConfig, out: Any, cancel: Any, previous: Any = None, from_stage: str = "localise") -> None:
    from .. import pipeline
    from ..errors import NavgisError
    from ..formats.detect import open_survey

    post = out.put
    try:
        post(("progress", "read", 0.0))
        survey = open_survey(path, config)
        report = lambda s, f: post(("progress", s, f))  # noqa: E731
        if previous is not None and from_stage != "localise":
            result = pipeline.rerun(survey, previous, config, from_stage, report, cancel.is_set)
        else:
            result = pipeline.run(survey, config, report, cancel.is_set)
    except pipeline.Cancelled:
        post(("cancelled",))
        return
    except NavgisError as err:
        post(("failed", str(err)))
        return
    except Exception as err:  # a bug must not kill the app: show it
        post(("failed", f"internal error: {type(err).__name__}: {err}"))
        return
    post(("finished", survey, result))


class _Messages:
    """The queue's reading end, with the `get_nowait`/`empty` the window uses."""

    def __init__(self, q: Any, proc: Any) -> None:
        self._q, self._proc = q, proc
        self._held: list[tuple[Any, ...]] = []

    def get_nowait(self) -> tuple[Any, ...]:
        if self._held:
            return self._held.pop(0)
        return self._q.get_nowait()

    def empty(self) -> bool:
        if self._held:
            return False
        try:
            self._held.append(self._q.get(timeout=0.05 if not self._proc.is_alive() else 0.0))
        except queue.Empty:
            return True
        return False


class PipelineRun:
    """One processing run. Messages: ("progress", stage, fraction), ("finished", survey, result), ("failed", text)."""

    def __init__(self, survey_path: Path, config: NavgisConfig, previous: Any = None, from_stage: str = "localise") -> None:
        """`previous` (a Result of the same survey) is reused up to `from_stage` (pipeline.rerun)."""
        self._cancel = _CTX.Event()
        q = _CTX.Queue()
        self.from_stage = from_stage if previous is not None else "localise"
        self._proc = _CTX.Process(target=_work, args=(Path(survey_path), config, q, self._cancel, previous, self.from_stage),
                                  name="navgis-pipeline", daemon=True)
        self.messages = _Messages(q, self._proc)

    def start(self) -> None:
        self._proc.start()

    def cancel(self) -> None:
        self._cancel.set()

    def alive(self) -> bool:
        return self._proc.is_alive()

    def join(self, timeout: float | None = None) -> None:
        self._proc.join(timeout)
        if self._proc.is_alive():
            self._proc.terminate()
