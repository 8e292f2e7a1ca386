"""A SCIP 2.0 driver for Hokuyo lasers (UTM-30LX, URG-04LX) on pyserial.

Connecting follows urg_c's routine: probe baud rates with `QT`; a sensor that answers as SCIP 1.1
(status "E") is switched with `SCIP2.0`; one stuck in time-adjust mode ("0E") is released with
`TM2`; one still streaming is stopped with `QT` and drained. Then `VV`, `PP`, `II` describe it,
and the scan geometry (steps, angles, range limits, rate) comes from `PP`, never from constants.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass

import numpy as np

from ..errors import DeviceError, FormatError
from ..model.laser import LaserSpec
from . import scip
from .clock import WRAP_MS, ClockSync
from .serial_port import SerialPort

BAUD_RATES = (115200, 19200, 38400, 57600, 250000, 500000, 750000)
PROBE_TIMEOUT_S = 0.3


@dataclass(frozen=True)
class SensorInfo:
    version: dict[str, str]      # VV: VEND, PROD, FIRM, PROT, SERI
    parameters: dict[str, str]   # PP: MODL, DMIN, DMAX, ARES, AMIN, AMAX, AFRT, SCAN
    state: dict[str, str]        # II: MODL, LASR, SCSP, MESM, SBPS, TIME, STAT

    def _int(self, key: str) -> int:
        try:
            return int(re.match(r"\s*(\d+)", self.parameters[key]).group(1))  # type: ignore[union-attr]
        except (KeyError, AttributeError):
            raise DeviceError(f"the sensor's PP reply has no usable {key} ({self.parameters.get(key)!r})") from None

    @property
    def model(self) -> str:
        return self.parameters.get("MODL", "").split("(")[0].strip() or "unknown"

    @property
    def serial(self) -> str:
        return self.version.get("SERI", "")

    @property
    def dmin_mm(self) -> int:
        return self._int("DMIN")

    @property
    def dmax_mm(self) -> int:
        return self._int("DMAX")

    @property
    def amin(self) -> int:
        return self._int("AMIN")

    @property
    def amax(self) -> int:
        return self._int("AMAX")

    @property
    def scan_period_s(self) -> float:
        return 60.0 / self._int("SCAN")

    def spec(self) -> LaserSpec:
        ares, afrt = self._int("ARES"), self._int("AFRT")
        step = 2 * np.pi / ares
        return LaserSpec(model=f"Hokuyo {self.model}", angle_min_rad=float((self.amin - afrt) * step),
                         angle_increment_rad=float(step), beam_count=self.amax - self.amin + 1,
                         range_min_m=self.dmin_mm / 1000.0, range_max_m=self.dmax_mm / 1000.0,
                         scan_period_s=self.scan_period_s, time_increment_s=self.scan_period_s / ares)

    @property
    def step0_to_amin_ns(self) -> int:
        """The timestamp is taken at step 0 of the revolution; the first beam comes AMIN steps later."""
        return int(round(self.amin * self.scan_period_s / self._int("ARES") * 1e9))


@dataclass(frozen=True)
class Scan:
    stamp_ns: int            # host time of the first beam
    ranges_m: np.ndarray
    intensities: np.ndarray | None


@dataclass
class LinkStats:
    scans: int = 0
    dropped: int = 0
    bad_replies: int = 0


class Hokuyo:
    def __init__(self, port: str, name: str = "laser", baudrate: int = 115200, intensity: bool = False) -> None:
        self.port, self.name, self.intensity = port, name, intensity
        self.requested_baud = baudrate
        self.link: SerialPort | None = None
        self.info: SensorInfo | None = None
        self.clock: ClockSync | None = None
        self.stats = LinkStats()
        self._last_sensor_ms: int | None = None
        self._echo = b""

    def _where(self) -> str:
        return f"{self.name} ({self.port})"

    # -- commands -------------------------------------------------------------------------------
    def _command(self, cmd: bytes, timeout_s: float = 1.0) -> scip.Reply | None:
        """Send a command and return its reply, skipping stray measurement replies; None on silence."""
        assert self.link is not None
        self.link.write(cmd + b"\n")
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            raw = self.link.take_until(scip.TERMINATOR, max(0.0, deadline - time.monotonic()))
            if raw is None:
                return None
            raw = raw.lstrip(b"\n")
            if raw.split(b"\n", 1)[0] == cmd:
                return scip.parse_reply(raw)
        return None

    def _require(self, cmd: bytes, ok: tuple[str, ...] = ("00",)) -> scip.Reply:
        r = self._command(cmd)
        if r is None:
            raise DeviceError(f"{self._where()}: no reply to {cmd.decode()}")
        if r.status not in ok:
            raise DeviceError(f"{self._where()}: {cmd.decode()} refused with status {r.status!r}: "
                              f"{scip.STATUS.get(r.status, 'unknown status')}")
        return r

    # -- connecting -----------------------------------------------------------------------------
    def connect(self) -> SensorInfo:
        self.link = SerialPort(self.port, self.requested_baud, self._where())
        try:
            self._probe()
            self.info = SensorInfo(scip.parameters(self._require(b"VV")), scip.parameters(self._require(b"PP")),
                                   scip.parameters(self._require(b"II")))
            self.info.spec()  # fails now, with the key named, if PP is incomplete
            self.clock = self._sync_clock()
        except FormatError as err:
            self.close()
            raise DeviceError(f"{self._where()}: {err}") from None
        except DeviceError:
            self.close()
            raise
        self._last_sensor_ms = None
        return self.info

    def _probe(self) -> None:
        assert self.link is not None
        rates = [self.requested_baud] + [b for b in BAUD_RATES if b != self.requested_baud]
        for baud in rates:
            self.link.baudrate = baud
            self.link.discard()
            try:
                r = self._command(b"QT", PROBE_TIMEOUT_S)
            except FormatError:
                r = None  # noise at a wrong baud rate
            if r is None:
                # Silence or garbage: wrong baud, or a sensor streaming scans; stop and drain, retry once.
                self.link.write(b"QT\n")
                time.sleep(PROBE_TIMEOUT_S)
                self.link.discard()
                try:
                    r = self._command(b"QT", PROBE_TIMEOUT_S)
                except FormatError:
                    r = None
                if r is None:
                    continue
            if r.status == "E":             # SCIP 1.1
                self._require(b"SCIP2.0", ok=("0", "00", "0E"))
            elif r.status == "0E":          # left in time-adjust mode
                self._require(b"TM2", ok=("00", "02", "03"))
            if baud != self.requested_baud:
                ss = self._command(f"SS{self.requested_baud:06d}".encode())
                if ss is not None and ss.status in ("00", "03", "04"):
                    self.link.baudrate = self.requested_baud
                    time.sleep(0.1)
                    self.link.discard()
            return
        raise DeviceError(f"{self._where()}: no SCIP answer at {', '.join(map(str, rates))} baud; "
                          "is it a Hokuyo laser, powered, on this port?")

    def _sync_clock(self, rounds: int = 8) -> ClockSync:
        self._require(b"TM0", ok=("00", "02"))
        samples = []
        try:
            for _ in range(rounds):
                sent = time.time_ns()
                r = self._require(b"TM1")
                recv = time.time_ns()
                if not r.lines:
                    raise DeviceError(f"{self._where()}: TM1 reply without a time")
                samples.append((sent, scip.decode(r.lines[0]), recv))
        finally:
            self._require(b"TM2", ok=("00", "03"))
        return ClockSync.from_round_trips(samples)

    # -- measuring ------------------------------------------------------------------------------
    def start(self) -> None:
        assert self.info is not None
        self._require(b"BM", ok=("00", "02"))
        self._echo = scip.measurement_command("ME" if self.intensity else "MD", self.info.amin, self.info.amax)
        self._require(self._echo)

    def read_scan(self, timeout_s: float = 1.0) -> Scan | None:
        """The next scan; None when none came in time. Corrupt replies are counted and skipped."""
        assert self.link is not None and self.info is not None and self.clock is not None
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            raw = self.link.take_until(scip.TERMINATOR, max(0.0, deadline - time.monotonic()))
            if raw is None:
                return None
            recv = time.time_ns()
            raw = raw.lstrip(b"\n")
            if not raw.startswith(self._echo[:2]):
                self.stats.bad_replies += 1
                continue
            try:
                m = scip.decode_measurement(raw)
            except FormatError:
                self.stats.bad_replies += 1
                continue
            if m.status != "99" or len(m.values) != self.info.amax - self.info.amin + 1:
                self.stats.bad_replies += 1
                continue
            return self._scan(m, recv)
        return None

    def _scan(self, m: scip.Measurement, recv: int) -> Scan:
        assert self.info is not None and self.clock is not None
        period_ms = self.info.scan_period_s * 1000
        dropped = 0
        if self._last_sensor_ms is not None:
            gap = (m.timestamp_ms - self._last_sensor_ms) % WRAP_MS
            dropped = max(0, int(round(gap / period_ms)) - 1)
        self._last_sensor_ms = m.timestamp_ms
        self.stats.scans += 1
        self.stats.dropped += dropped
        ranges = scip.ranges_m(m.values, self.info.dmin_mm, self.info.dmax_mm, self.info.model)
        inten = None if m.intensities is None else m.intensities.astype(np.float32)
        stamp = self.clock.stamp(m.timestamp_ms, recv) + self.info.step0_to_amin_ns
        return Scan(stamp, ranges, inten)

    def stop(self) -> list[Scan]:
        """`QT`, and the scans that were already on their way."""
        if self.link is None:
            return []
        rest: list[Scan] = []
        try:
            self.link.write(b"QT\n")
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline:
                raw = self.link.take_until(scip.TERMINATOR, max(0.0, deadline - time.monotonic()))
                if raw is None:
                    break
                raw = raw.lstrip(b"\n")
                if raw.startswith(b"QT\n"):
                    break
                recv = time.time_ns()
                try:
                    m = scip.decode_measurement(raw)
                except FormatError:
                    self.stats.bad_replies += 1
                    continue
                if m.status == "99" and self.info is not None and len(m.values) == self.info.amax - self.info.amin + 1:
                    rest.append(self._scan(m, recv))
        except DeviceError:
            pass
        return rest

    def close(self) -> None:
        if self.link is not None:
            self.link.close()
            self.link = None

