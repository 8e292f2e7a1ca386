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
import threading
from pathlib import Path
from typing import Any

from ..config import NavgisConfig

_CTX = mp.get_context("spawn")


def _guarded(post: Any, job: Any) -> Any:
    """job()'s value; a cancel, a navgis error or a bug is posted as its message instead (None)."""
    from ..errors import NavgisError
    from ..pipeline import Cancelled

    try:
        return job()
    except Cancelled:
        post(("cancelled",))
    except NavgisError as err:
        post(("failed", str(err)))
    except Exception as err:  # a bug must not kill the app: show it
        post(("failed", f"internal error: {type(err).__name__}: {err}"))
    return None


def _work(path: Path, config: NavgisConfig, out: Any, cancel: Any, previous: Any = None, from_stage: str = "localise") -> None:
    from .. import pipeline
    from ..formats.detect import open_survey

    post = out.put

    def job() -> tuple[Any, Any]:
        post(("progress", "read", 0.0))
        survey = open_survey(path, config)
        report = lambda s, f: post(("progress", s, f))  # noqa: E731
        if previous is not None and from_stage != "localise":
            return survey, pipeline.rerun(survey, previous, config, from_stage, report, cancel.is_set)
        return survey, pipeline.run(survey, config, report, cancel.is_set)

    got = _guarded(post, job)
    if got is not None:
        survey, result = got
        post_large(out, ("finished", survey, result, prepare_drawing(survey, result)))
        if len(result.cloud):  # then the heights above the start, for the Slope tool: the map is not kept waiting
            from ..pipeline import absolute_cloud

            post_large(out, ("heights", absolute_cloud(result, survey).xyz_m[:, 2].copy()))


def post_large(out: Any, msg: tuple[Any, ...]) -> None:
    """Post a message of tens of MB in pieces, each quick to read back.

    Unpickled whole, a 100 s survey's result (60 MB) keeps the window's reader thread in one C call,
    holding the GIL, for 40-80 ms: the UI thread stood still meanwhile. Pickled with protocol 5, its
    arrays travel as separate buffers (one short copy each) and the final loads only wraps them."""
    import pickle

    buffers: list[pickle.PickleBuffer] = []
    data = pickle.dumps(msg, protocol=5, buffer_callback=buffers.append)
    for b in buffers:
        out.put(("_buffer", bytearray(b.raw())))  # bytearray: the arrays come back writable
    out.put(("_pickled", data))


def prepare_drawing(survey: Any, result: Any) -> dict[str, Any]:
    """What the map draws that takes numpy or pyproj time, made here so that the UI thread only shows it:
    the cloud's picture from above, the GPS fixes in the map's CRS."""
    from ..geometry.georef import from_wgs84
    from .palette import CLASS_COLOURS, ON_TOP
    from .point_image import map_cloud_image

    out: dict[str, Any] = {"projected_crs": result.georef.projected_crs}
    if len(result.cloud):
        out["cloud_image"] = map_cloud_image(result.cloud.xyz_m, result.labels.labels, CLASS_COLOURS, ON_TOP)
    if len(survey.gps):
        out["gps_en"] = from_wgs84(result.georef.projected_crs).transform(survey.gps.lon_deg, survey.gps.lat_deg)
    return out


class _Messages:
    """The queue's reading end, with the `get_nowait`/`empty` the window uses.

    A thread of ours (no Qt in it) takes the messages off the process queue: reading a 100 s
    survey's result (about 60 MB through a pipe) took 0.24 s, which on the UI thread froze it."""

    def __init__(self, q: Any, proc: Any) -> None:
        self._q, self._proc = q, proc
        self._local: queue.Queue = queue.Queue()
        self._done = threading.Event()   # set once the process has ended and all it posted is in _local
        self._reader = threading.Thread(target=self._read, name="navgis-results", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        buffers: list[bytearray] = []

        def take(msg: tuple[Any, ...]) -> None:
            if msg[0] == "_buffer":
                buffers.append(msg[1])
            elif msg[0] == "_pickled":
                import pickle

                self._local.put(pickle.loads(msg[1], buffers=buffers))
                buffers.clear()
            else:
                self._local.put(msg)

        try:
            while True:
                try:
                    take(self._q.get(timeout=0.1))
                except queue.Empty:
                    if self._proc.exitcode is not None:   # ended: take what it posted just before
                        try:
                            take(self._q.get(timeout=0.2))
                        except queue.Empty:
                            return
                except (EOFError, OSError):
                    return
        finally:
            self._done.set()

    def get_nowait(self) -> tuple[Any, ...]:
        return self._local.get_nowait()

    def empty(self) -> bool:
        """True once the process has ended and every message it posted has been handed out."""
        return self._done.is_set() and self._local.empty()


def _reporter(post: Any, cancel: Any) -> Any:
    """A progress callback that posts each stage's fraction and stops the job once cancelled."""
    from ..pipeline import Cancelled

    def report(stage: str, fraction: float) -> None:
        post(("progress", stage, fraction))
        if cancel.is_set():
            raise Cancelled(f"cancelled during {stage}")

    return report


def _calibrate(path: Path, config: NavgisConfig, out: Any, cancel: Any) -> None:
    """`navgis calibrate` in the worker: posts ("calibrated", report text, calibrated config, rows)."""
    from ..formats.detect import open_survey
    from ..process.calibrate.report import format_calibration
    from ..process.calibrate.run import calibrate

    post = out.put
    report = _reporter(post, cancel)

    def job() -> Any:
        report("read", 0.0)
        return calibrate(open_survey(path, config), config, report)

    cal = _guarded(post, job)
    if cal is not None:
        post(("calibrated", format_calibration(cal), cal.config, [p.row() for p in cal.parameters]))


def _campus(project: Path, out: Any, cancel: Any, rebuild: bool = False) -> None:
    """A campus project built as `navgis export --project` builds it (its store included): posts
    ("campus", campus, drawing) with each survey's path in the map's CRS."""
    from ..campus import SurveyInput, build_campus
    from ..formats.campus_store import CampusStore
    from ..project import load_campus_project

    post = out.put
    report = _reporter(post, cancel)

    def job() -> Any:
        import os

        report("read", 0.0)
        proj = load_campus_project(project)
        items = [SurveyInput(s.name, s.config, path=s.path, note=s.note) for s in proj.surveys]
        return build_campus(items, jobs=min(len(items), os.cpu_count() or 1), progress=report,
                            store=CampusStore.beside(project), rebuild=rebuild, tile_m=proj.config.export.tile_m)

    campus = _guarded(post, job)
    if campus is not None:
        post_large(out, ("campus", campus, campus_paths(campus)))


def campus_paths(campus: Any) -> dict[str, Any]:
    """Each survey's path in the campus map's CRS (east, north), made off the UI thread."""
    from ..geometry.georef import from_wgs84, local_to_lonlat

    import numpy as np
    import shapely

    to_map = from_wgs84(campus.georef.projected_crs)
    out: dict[str, Any] = {}
    for p in campus.surveys:
        if len(p.run.trajectory) >= 2:
            ll = local_to_lonlat(p.run.trajectory.xyz_m[::10, :2], p.georef)
            out[p.name] = list(zip(*to_map.transform(ll[:, 0], ll[:, 1])))
    rings = []   # each change's outline, a little outside it so that it reads over the obstacle
    for c in campus.fused.changes:
        ring = np.asarray(shapely.buffer(c.polygon, 0.25).exterior.coords)
        ll = local_to_lonlat(ring, campus.georef)
        rings.append((c.change, list(zip(*to_map.transform(ll[:, 0], ll[:, 1])))))
    return {"paths": out, "changes": rings}


class PipelineRun:
    """One processing run. Messages: ("progress", stage, fraction), ("finished", survey, result, prepare_drawing(...)),
    ("cancelled",), ("failed", text); a calibration run posts ("calibrated", ...) instead of "finished"."""

    def __init__(self, survey_path: Path, config: NavgisConfig | None, previous: Any = None, from_stage: str = "localise",
                 calibrate: bool = False, campus: bool = False, rebuild: bool = False) -> None:
        """`previous` (a Result of the same survey) is reused up to `from_stage` (pipeline.rerun). With
        `campus`, `survey_path` is a campus project, built with its store (posts ("campus", ...))."""
        self._cancel = _CTX.Event()
        q = _CTX.Queue()
        self.from_stage = from_stage if previous is not None else "localise"
        if campus:
            target, args = _campus, (Path(survey_path), q, self._cancel, rebuild)
        elif calibrate:
            target, args = _calibrate, (Path(survey_path), config, q, self._cancel)
        else:
            target, args = _work, (Path(survey_path), config, q, self._cancel, previous, self.from_stage)
        # A campus build runs its surveys and its bent maps in worker processes of its own, which a
        # daemonic process may not have ("daemonic processes are not allowed to have children": every
        # campus with two new recordings, or a drive bent onto another, failed in the app); the window
        # joins it, or ends it, as it closes (closeEvent)
        self._proc = _CTX.Process(target=target, args=args, name="navgis-pipeline", daemon=not campus)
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
