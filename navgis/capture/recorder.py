"""The recorder: every device streams into one survey file, crash-safe, with live status.

One thread per device reads and decodes; the calling thread alone writes, so the file has one
writer and the devices never wait on the disk. The MCAP chunk in progress is closed and handed to
the OS every `flush_interval_s` (0.5 s): after `kill -9` (or a power cut, once the OS has written
its cache) the file reads, with no repair step, up to its last whole chunk. A device that drops off
the bus leaves a `lost`/`back` event pair (a marked gap) and is reconnected while the others keep
recording; a disk that fills up stops the recording cleanly with everything before it readable.
"""

from __future__ import annotations

import os
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import __version__
from ..errors import DeviceError, NavgisError, OutputError
from ..formats.survey_mcap import SurveyWriter
from ..config import RigConfig
from ..rig_settings import config_mount
from ..model.rig import LaserMount, Rig, atlas_2000
from .hokuyo import Hokuyo, SensorInfo
from .nmea_reader import NmeaReader

LASER_ROLES = ("horizontal", "inclined")


@dataclass(frozen=True)
class CaptureOptions:
    output: Path
    horizontal: str | None = None
    inclined: str | None = None
    gps: str | None = None
    laser_baud: int = 115200
    gps_baud: int = 9600
    duration_s: float | None = None
    flush_interval_s: float = 0.5
    reconnect_interval_s: float = 0.5
    overwrite: bool = False
    intensity: bool = False
    rig: Rig = field(default_factory=atlas_2000)  # mounts and vehicle; the laser specs come from the sensors


@dataclass
class StreamStatus:
    role: str
    port: str
    connected: bool = False
    messages: int = 0
    dropped: int = 0
    bad: int = 0
    gaps: int = 0
    rate_hz: float = 0.0
    detail: str = ""
    last_error: str = ""
    _recent: deque = field(default_factory=lambda: deque(maxlen=400), repr=False)

    def count(self, t: float, new_epoch: bool = True) -> None:
        """One message; `new_epoch` False for a message of an instant already counted (a rate is of instants)."""
        self.messages += 1
        if new_epoch:
            self._recent.append(t)

    def update_rate(self, now: float, window_s: float = 2.0) -> None:
        recent = [t for t in self._recent if now - t <= window_s]
        self.rate_hz = len(recent) / window_s

    def line(self) -> str:
        state = "ok" if self.connected else "LOST"
        extra = f", {self.dropped} dropped" if self.dropped else ""
        extra += f", {self.bad} bad" if self.bad else ""
        extra += f", {self.gaps} gaps" if self.gaps else ""
        return f"{self.role} {state} {self.rate_hz:4.1f} Hz{extra}{(' ' + self.detail) if self.detail else ''}"


class _Stream(threading.Thread):
    """A device's reading loop: items go on the queue; losing the device is an event, not an end."""

    def __init__(self, role: str, status: StreamStatus, out: queue.Queue, stop: threading.Event, retry_s: float) -> None:
        super().__init__(name=f"capture {role}", daemon=True)
        self.role, self.status, self.out, self.stop, self.retry_s = role, status, out, stop, retry_s

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                self.loop()
            except DeviceError as err:
                self.status.connected = False
                self.status.gaps += 1
                self.status.last_error = str(err)
                self.out.put(("event", self.role, {"stream": self.role, "event": "lost", "error": str(err)}))
                self.disconnect()
                self.reconnect()
        self.finish()

    def reconnect(self) -> None:
        while not self.stop.wait(self.retry_s):
            try:
                self.connect()
            except DeviceError as err:
                self.status.last_error = str(err)
                continue
            self.status.connected = True
            self.out.put(("event", self.role, {"stream": self.role, "event": "back"}))
            return

    def loop(self) -> None: ...
    def connect(self) -> None: ...
    def disconnect(self) -> None: ...
    def finish(self) -> None: ...


class _LaserStream(_Stream):
    def __init__(self, driver: Hokuyo, *args: Any) -> None:
        super().__init__(*args)
        self.driver = driver
        self.spec = driver.info.spec() if driver.info else None

    def connect(self) -> None:
        info = self.driver.connect()
        if info.spec() != self.spec:
            self.driver.close()
            raise DeviceError(f"{self.role} ({self.driver.port}): a different sensor came back "
                              f"({info.model} {info.serial}); not mixing its scans into this survey")
        self.driver.start()

    def loop(self) -> None:
        while not self.stop.is_set():
            scan = self.driver.read_scan(0.5)
            self.status.bad = self.driver.stats.bad_replies
            if scan is not None:
                self.status.dropped = self.driver.stats.dropped
                self.out.put(("scan", self.role, scan))
                self.status.count(time.monotonic())

    def disconnect(self) -> None:
        self.driver.close()

    def finish(self) -> None:
        for scan in self.driver.stop():
            self.out.put(("scan", self.role, scan))
            self.status.count(time.monotonic())
        self.status.bad = self.driver.stats.bad_replies
        self.driver.close()


def epoch_of(sentence: str) -> float | None:
    """The UTC time of day a timed NMEA sentence is for (GGA, RMC, GNS, ZDA, GLL), as seconds; else None.
    A receiver sends several sentences per fix: its rate is the rate of new times, not of sentences."""
    fields = sentence.split("*")[0].split(",")
    kind = fields[0][-3:]
    at = {"GGA": 1, "RMC": 1, "GNS": 1, "ZDA": 1, "GLL": 5}.get(kind)
    if at is None or len(fields) <= at:
        return None
    try:
        return float(fields[at])  # "130711" and "130711.00" are one instant
    except ValueError:
        return None


class _GpsStream(_Stream):
    def __init__(self, reader: NmeaReader, *args: Any) -> None:
        super().__init__(*args)
        self.reader = reader
        self._epoch: float | None = None

    def connect(self) -> None:
        self.reader.connect()

    def loop(self) -> None:
        while not self.stop.is_set():
            for recv, sentence in self.reader.read():
                self.out.put(("nmea", self.role, (recv, sentence)))
                epoch = epoch_of(sentence)
                new = epoch is not None and epoch != self._epoch  # the rate shown is of fixes
                self._epoch = epoch if epoch is not None else self._epoch
                self.status.count(time.monotonic(), new)
            c = self.reader.framer.counts
            self.status.bad = c.bad_checksum + c.garbage
            self.status.detail = "" if c.fix_quality is None else f"fix {c.fix_quality}, {c.satellites} sats"

    def disconnect(self) -> None:
        self.reader.close()

    def finish(self) -> None:
        self.reader.close()


def rig_from_config(cfg: RigConfig) -> Rig:
    """The Atlas 2000, with any mount, antenna or wheelbase the config's [rig] gives."""
    base = atlas_2000()
    mounts = {r: getattr(base, r) for r in LASER_ROLES}
    for r in LASER_ROLES:
        m = config_mount(cfg, r)
        if m is not None:
            mounts[r] = LaserMount(r, mounts[r].spec, m)
    antenna = cfg.gps_antenna_m if any(cfg.gps_antenna_m) else base.gps_antenna_m
    return Rig(base.name, mounts["horizontal"], mounts["inclined"], antenna, cfg.wheelbase_m, base.track_m,
               base.vehicle_width_m)


class Recorder:
    """Connect every device, then `run()`: record until stopped, the duration is up, or the disk fails."""

    def __init__(self, options: CaptureOptions) -> None:
        self.options = options
        ports = {r: getattr(options, r) for r in (*LASER_ROLES, "gps")}
        if not any(ports.values()):
            raise DeviceError("capture: no device given; name at least one of --horizontal, --inclined, --gps")
        self.status = {r: StreamStatus(r, p) for r, p in ports.items() if p}
        self._lasers: dict[str, Hokuyo] = {}
        self._gps: NmeaReader | None = None
        self.infos: dict[str, SensorInfo] = {}
        self.rig: Rig | None = None
        self.started_ns = 0

    def connect(self) -> Rig:
        """Open every device; a missing one is an error now, before anything is recorded."""
        o = self.options
        try:
            for role in LASER_ROLES:
                port = getattr(o, role)
                if port:
                    driver = Hokuyo(port, role, o.laser_baud, o.intensity)
                    self.infos[role] = driver.connect()
                    self._lasers[role] = driver
                    self.status[role].connected = True
            if o.gps:
                self._gps = NmeaReader(o.gps, o.gps_baud)
                self._gps.connect()
                self.status["gps"].connected = True
        except NavgisError:
            self.close()
            raise
        t = o.rig

        def mount(role: str) -> LaserMount | None:
            if role not in self.infos:
                return None
            template = getattr(t, role) or getattr(atlas_2000(), role)
            return LaserMount(role, self.infos[role].spec(), template.mount)

        self.rig = Rig(t.name, mount("horizontal"), mount("inclined"), t.gps_antenna_m, t.wheelbase_m, t.track_m,
                       t.vehicle_width_m)
        return self.rig

    def close(self) -> None:
        for d in self._lasers.values():
            d.close()
        if self._gps is not None:
            self._gps.close()

    def _open_output(self) -> Any:
        out = self.options.output
        if out.suffix != ".mcap":
            raise OutputError(f"{out}: a survey is recorded as .mcap")
        try:
            return open(out, "wb" if self.options.overwrite else "xb")
        except FileExistsError:
            raise OutputError(f"{out}: exists; choose another name or pass --overwrite") from None
        except OSError as err:
            raise OutputError(f"{out}: cannot create: {err.strerror}") from None

    def run(self, stop: threading.Event | None = None, on_status: Callable[[list[StreamStatus], float], None] | None = None,
            status_every_s: float = 1.0) -> dict[str, Any]:
        """Record; returns the capture summary (also stored in the file)."""
        if self.rig is None:
            self.connect()
        assert self.rig is not None
        stop = stop or threading.Event()
        o = self.options
        f = self._open_output()
        provenance = {"source": "navgis capture", "navgis_version": __version__,
                      "devices": {r: {"port": self.status[r].port, **({"model": i.model, "serial": i.serial,
                                                                            "firmware": i.version.get("FIRM", "")}
                                                                         if (i := self.infos.get(r)) else {})}
                                  for r in self.status}}
        self.started_ns = time.time_ns()
        writer = SurveyWriter(f, self.rig, provenance)
        writer.write_static_tf(self.started_ns)
        writer.flush()
        q: queue.Queue = queue.Queue()
        halt = threading.Event()
        threads: list[_Stream] = [
            _LaserStream(self._lasers[r], r, self.status[r], q, halt, o.reconnect_interval_s) for r in self._lasers]
        if self._gps is not None:
            threads.append(_GpsStream(self._gps, "gps", self.status["gps"], q, halt, o.reconnect_interval_s))
        for d in self._lasers.values():
            d.start()
        for th in threads:
            th.start()
        mounts = {m.sensor: m for m in (self.rig.horizontal, self.rig.inclined) if m is not None}
        disk_error: str | None = None
        t0 = time.monotonic()
        cpu0 = time.process_time()
        last_flush = last_status = t0

        def write(item: tuple[str, str, Any]) -> None:
            kind, role, payload = item
            if kind == "scan":
                writer.write_scan(mounts[role], payload.stamp_ns, payload.ranges_m, payload.intensities)
            elif kind == "nmea":
                writer.write_nmea(*payload)
            else:
                writer.write_event(time.time_ns(), payload)

        try:
            while not halt.is_set():
                now = time.monotonic()
                if stop.is_set() or (o.duration_s is not None and now - t0 >= o.duration_s):
                    halt.set()
                    break
                try:
                    write(q.get(timeout=0.05))
                except queue.Empty:
                    pass
                if now - last_flush >= o.flush_interval_s:
                    writer.flush()
                    last_flush = now
                if on_status and now - last_status >= status_every_s:
                    for s in self.status.values():
                        s.update_rate(now)
                    on_status(list(self.status.values()), now - t0)
                    last_status = now
            for th in threads:
                th.join(timeout=3)
            while not q.empty():
                write(q.get_nowait())
            summary = self.summary(time.monotonic() - t0)
            summary["process_cpu_s"] = round(time.process_time() - cpu0, 3)  # the whole process: the app's too
            writer.write_metadata("navgis.capture", summary)
            writer.close()
            f.flush()
            os.fsync(f.fileno())
        except OSError as err:
            halt.set()
            disk_error = f"{o.output}: writing failed ({err.strerror or err}); recording stopped, " \
                         f"the survey is readable up to the last flush ({o.flush_interval_s:g} s before)"
            for th in threads:
                th.join(timeout=3)
        finally:
            try:
                f.close()
            except OSError:
                pass
            self.close()
        if disk_error:
            raise OutputError(disk_error)
        return summary

    def summary(self, duration_s: float) -> dict[str, Any]:
        out: dict[str, Any] = {"duration_s": round(duration_s, 3)}
        for r, s in self.status.items():
            out[r] = {"messages": s.messages, "dropped": s.dropped, "bad": s.bad, "gaps": s.gaps}
        if self._gps is not None:
            c = self._gps.framer.counts
            out["gps"].update(bad_checksum=c.bad_checksum, garbage=c.garbage, no_checksum=c.no_checksum)
        for r, d in self._lasers.items():
            if d.clock is not None:
                out[r]["clock_drift_ppm"] = round(d.clock.drift_ppm, 2)
        return out
