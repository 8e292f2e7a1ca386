"""Device emulators on pseudo-terminals: a SCIP 2.0 Hokuyo and an NMEA GPS, byte for byte.

They let the tests drive the real drivers through real ttys, and let users try `navgis capture`
and the app without hardware (`navgis emulate`). Each device appears at a stable path (a symlink
to its pty, like udev's /dev/serial/by-id links), so it can be unplugged (the pty closes: readers
get the same error as from a USB device that drops off the bus) and plugged in again.

The Hokuyo serves scans from a simulated survey in real time, with the real models' `VV`/`PP`/`II`
answers, its own drifting 24-bit millisecond clock, and optional faults: booting in SCIP 1.1 or
stuck in time-adjust mode, a fixed baud rate (it hears garbage at any other), corrupted lines.
"""

from __future__ import annotations

import os
import random
import select
import termios
import threading
import time
import tty
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..model.laser import LaserScans
from . import scip

_BAUD_CONST = {getattr(termios, f"B{b}"): b for b in (4800, 9600, 19200, 38400, 57600, 115200, 230400)
               if hasattr(termios, f"B{b}")}


class PtyDevice:
    """A pty pair served by a thread, visible at `path`; `unplug()` / `replug()` as a USB device."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._master: int | None = None
        self._slave: int | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    def start(self) -> "PtyDevice":
        self._plug()
        self._thread = threading.Thread(target=self._serve, name=f"emulator {self.path.name}", daemon=True)
        self._thread.start()
        return self

    def _plug(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # the device end is raw; so is pyserial's
        os.set_blocking(master, False)  # like USB: when nobody reads, data are dropped, the device never stalls
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.unlink(missing_ok=True)
        os.symlink(os.ttyname(slave), tmp)
        os.replace(tmp, self.path)
        with self._lock:
            self._master, self._slave = master, slave
        self.on_plug()

    def on_plug(self) -> None:
        """A device powering up (subclasses reset their state)."""

    def unplug(self) -> None:
        with self._lock:
            fds, self._master, self._slave = (self._master, self._slave), None, None
        self.path.unlink(missing_ok=True)
        for fd in fds:
            if fd is not None:
                os.close(fd)

    def replug(self) -> None:
        self._plug()

    @property
    def plugged(self) -> bool:
        return self._master is not None

    def baud(self) -> int | None:
        """The baud rate the host set on its end (ptys share one termios between both ends)."""
        with self._lock:
            if self._master is None:
                return None
            return _BAUD_CONST.get(termios.tcgetattr(self._master)[4])

    def read(self, timeout_s: float) -> bytes:
        with self._lock:
            fd = self._master
        if fd is None:
            time.sleep(timeout_s)
            return b""
        try:
            ready, _, _ = select.select([fd], [], [], max(0.0, timeout_s))
            return os.read(fd, 4096) if ready else b""
        except OSError:  # nobody has the port open (EIO), or unplugged meanwhile
            time.sleep(min(timeout_s, 0.01))
            return b""

    def write(self, data: bytes) -> bool:
        with self._lock:
            fd = self._master
            if fd is None:
                return False
            view = memoryview(data)
            deadline = time.monotonic() + 0.05
            while view:
                try:
                    view = view[os.write(fd, view):]
                except BlockingIOError:
                    if time.monotonic() > deadline:
                        return False  # the host stopped reading: the rest of this message is lost
                    time.sleep(0.001)
                except OSError:
                    return False
            return True

    def _serve(self) -> None:
        raise NotImplementedError

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
        self.unplug()

    def __enter__(self) -> "PtyDevice":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class HokuyoModel:
    vv: tuple[tuple[str, str], ...]
    pp: tuple[tuple[str, str], ...]
    sbps: str


# The real sensors' answers (SCIP 2.0 specification and units in the field); serial numbers made up.
UTM_30LX_MODEL = HokuyoModel(
    vv=(("VEND", "Hokuyo Automatic Co.,Ltd."), ("PROD", "SOKUIKI Sensor TOP-URG UTM-30LX"),
        ("FIRM", "1.1.3(2008-12-03)"), ("PROT", "SCIP 2.0"), ("SERI", "H0900001")),
    pp=(("MODL", "UTM-30LX"), ("DMIN", "23"), ("DMAX", "60000"), ("ARES", "1440"), ("AMIN", "0"),
        ("AMAX", "1080"), ("AFRT", "540"), ("SCAN", "2400")),
    sbps="Just USB")
URG_04LX_MODEL = HokuyoModel(
    vv=(("VEND", "Hokuyo Automatic Co.,Ltd."), ("PROD", "SOKUIKI Sensor URG-04LX"),
        ("FIRM", "3.3.00,06/10/05(Custom-Design)"), ("PROT", "SCIP 2.0"), ("SERI", "H0600002")),
    pp=(("MODL", "URG-04LX(Hokuyo Automatic Co.,Ltd.)"), ("DMIN", "20"), ("DMAX", "5600"), ("ARES", "1024"),
        ("AMIN", "44"), ("AMAX", "725"), ("AFRT", "384"), ("SCAN", "600")),
    sbps="115200[bps]")
MODELS = {"UTM-30LX": UTM_30LX_MODEL, "URG-04LX": URG_04LX_MODEL}


@dataclass
class SentLog:
    """What an emulator sent, for tests to account for every message."""

    stamps_ns: list[int] = field(default_factory=list)   # true host time of each scan's first beam / each epoch
    corrupted: int = 0
    garbage: int = 0


class HokuyoEmulator(PtyDevice):
    def __init__(self, path: str | Path, scans: LaserScans, model: str = "UTM-30LX", drift_ppm: float = 0.0,
                 clock_start_ms: int = 0, boot_scip1: bool = False, boot_time_adjust: bool = False,
                 baud: int | None = None, corrupt_every: int = 0, seed: int = 0) -> None:
        super().__init__(path)
        self.model = MODELS[model]
        self.name = model
        self._pp = dict(self.model.pp)
        self._ranges = scans.ranges_m
        self.drift_ppm, self.clock_start_ms = drift_ppm, clock_start_ms
        self.boot_scip1, self.boot_time_adjust, self.fixed_baud = boot_scip1, boot_time_adjust, baud
        self.corrupt_every = corrupt_every
        self.sent = SentLog()
        self._rng = random.Random(seed)
        self._boot_ns = time.time_ns()
        self.commands: list[bytes] = []

    # -- the sensor's clock -----------------------------------------------------------------------
    def sensor_ms(self, host_ns: int) -> int:
        return int(self.clock_start_ms + (host_ns - self._boot_ns) * (1 + self.drift_ppm * 1e-6) / 1e6) % (1 << 24)

    def on_plug(self) -> None:
        self._mode = "scip1" if self.boot_scip1 else ("tm" if self.boot_time_adjust else "scip2")
        self._laser = False
        self._stream: tuple[bytes, int, int, int, int, int] | None = None  # echo, first, last, cluster, skip, left
        self._next_scan_ns = 0
        self._scan_index = 0
        self._inbuf = b""

    @property
    def period_ns(self) -> int:
        return int(60e9 / int(self._pp["SCAN"]))

    def _serve(self) -> None:
        while not self._stop.is_set():
            wait = 0.05
            if self._stream is not None:
                wait = max(0.0, (self._next_scan_ns - time.time_ns()) / 1e9)
            data = self.read(min(wait, 0.05))
            if data:
                if self.fixed_baud is not None and self.baud() != self.fixed_baud:
                    # Line noise at a wrong baud rate: the sensor hears no command and says nothing useful.
                    self.write(bytes(self._rng.randrange(0x80, 0x100) for _ in range(len(data))))
                    continue
                self._inbuf += data
                while True:
                    k = min((i for i in (self._inbuf.find(b"\n"), self._inbuf.find(b"\r")) if i >= 0), default=-1)
                    if k < 0:
                        break
                    line, self._inbuf = self._inbuf[:k], self._inbuf[k + 1:]
                    if line:
                        self.commands.append(line)
                        self._handle(line)
            if self._stream is not None and time.time_ns() >= self._next_scan_ns:
                self._send_scan()

    def _answer(self, echo: bytes, status: str, lines: list[bytes] = ()) -> None:  # type: ignore[assignment]
        self.write(scip.reply(echo, status, list(lines)))

    def _handle(self, line: bytes) -> None:
        cmd = line.split(b";")[0]
        if self._mode == "scip1":
            if cmd == b"SCIP2.0":
                self._mode = "scip2"
                self.write(b"SCIP2.0\n0\n\n")
            else:
                self.write(line + b"\nE\n\n")  # SCIP 1.1's "unknown command"
            return
        if self._mode == "tm" and cmd not in (b"TM1", b"TM2"):
            self._answer(line, "0E")
            return
        head = cmd[:2]
        if cmd == b"VV":
            self._answer(line, "00", [scip.parameter_line(k, v) for k, v in self.model.vv])
        elif cmd == b"PP":
            self._answer(line, "00", [scip.parameter_line(k, v) for k, v in self.model.pp])
        elif cmd == b"II":
            now = self.sensor_ms(time.time_ns())
            state = [("MODL", self._pp["MODL"]), ("LASR", "ON" if self._laser else "OFF"),
                     ("SCSP", f"Initial({self._pp['SCAN']}[rpm])"), ("MESM", "Measuring by Normal Mode"),
                     ("SBPS", self.model.sbps), ("TIME", scip.encode(now, 4).decode()),
                     ("STAT", "Stable 000 no error.")]
            self._answer(line, "00", [scip.parameter_line(k, v) for k, v in state])
        elif cmd == b"BM":
            self._answer(line, "02" if self._laser else "00")
            self._laser = True
        elif cmd in (b"QT", b"RS"):
            self._stream, self._laser = None, False
            self._answer(line, "00")
        elif cmd == b"TM0":
            self._mode = "tm"
            self._answer(line, "00")
        elif cmd == b"TM1":
            if self._mode != "tm":
                self._answer(line, "01")
            else:
                self._answer(line, "00", [scip.line_with_sum(scip.encode(self.sensor_ms(time.time_ns()), 4))])
        elif cmd == b"TM2":
            self._answer(line, "00" if self._mode == "tm" else "03")
            self._mode = "scip2"
        elif head == b"SS" and len(cmd) == 8 and cmd[2:].isdigit():
            self._answer(line, "00")
            if self.fixed_baud is not None:
                time.sleep(0.02)  # the reply goes out at the old rate
                self.fixed_baud = int(cmd[2:])
        elif head in (b"MD", b"MS", b"ME") and len(cmd) == 15:
            self._start_stream(line, cmd)
        else:
            self._answer(line, "0E")

    def _start_stream(self, line: bytes, cmd: bytes) -> None:
        try:
            first, last, cluster = int(cmd[2:6]), int(cmd[6:10]), int(cmd[10:12])
            skip, count = int(cmd[12:13]), int(cmd[13:15])
        except ValueError:
            self._answer(line, "01")
            return
        amin, amax = int(self._pp["AMIN"]), int(self._pp["AMAX"])
        if not amin <= first <= amax or last > amax:
            self._answer(line, "04")
            return
        if last < first:
            self._answer(line, "05")
            return
        self._answer(line, "00")
        self._laser = True
        self._stream = (line, first, last, max(1, cluster), skip, count)
        # The next revolution starts on the sensor's own beat.
        self._next_scan_ns = time.time_ns() + self.period_ns

    def _send_scan(self) -> None:
        assert self._stream is not None
        line, first, last, cluster, skip, left = self._stream
        amin, ares = int(self._pp["AMIN"]), int(self._pp["ARES"])
        end_of_sweep = self._next_scan_ns
        step0_ns = end_of_sweep - int(self.period_ns * (int(self._pp["AMAX"]) + 1) / ares)
        r = self._ranges[self._scan_index % len(self._ranges)]
        self._scan_index += 1
        kind = line[:2]
        sel = slice(first - amin, last - amin + 1)
        v = scip.values_of_ranges(r, self.name)[sel]
        # the emulator's echo strength: fading with range, nothing for no-returns
        inten = (np.clip(3000 - 80 * np.nan_to_num(r[sel], posinf=0), 0, 4000).astype(np.int64)
                 if kind == b"ME" else None)
        if cluster > 1:  # the sensor reports each group's nearest range (and its strongest echo)
            groups = lambda a, fill: np.concatenate([a, np.full((-len(a)) % cluster, fill)]).reshape(-1, cluster)  # noqa: E731
            v = groups(v, v[-1]).min(axis=1)
            inten = None if inten is None else groups(inten, 0).max(axis=1)
        echo = line if not left else line[:13] + f"{left - 1:02d}".encode() + line[15:]
        stamp_ms = self.sensor_ms(step0_ns)
        out = scip.encode_measurement(echo, v, stamp_ms, chars=2 if kind == b"MS" else 3, intensities=inten)
        if self.corrupt_every and self._scan_index % self.corrupt_every == 0:
            out = _corrupt_a_data_line(out, self._rng)
            self.sent.corrupted += 1
        if self.write(out):
            self.sent.stamps_ns.append(step0_ns + int(self.period_ns * amin / ares))
        self._next_scan_ns += self.period_ns * (1 + skip)
        if left:
            self._stream = None if left == 1 else (line, first, last, cluster, skip, left - 1)


def _corrupt_a_data_line(reply: bytes, rng: random.Random) -> bytes:
    """Change one character inside a data line, keeping it a valid SCIP character: only the sum can tell."""
    b = bytearray(reply)
    starts = [i + 1 for i, c in enumerate(b) if c == 0x0A][2:-2]   # data lines, not echo/status/timestamp
    k = rng.choice(starts) + 3
    b[k] = 0x30 + ((b[k] - 0x30 + 1) % 64)
    return bytes(b)


class GpsEmulator(PtyDevice):
    """An NMEA 0183 receiver: replays sentences epoch by epoch at `rate_hz`, with optional faults."""

    def __init__(self, path: str | Path, sentences: list[str], rate_hz: float = 1.0, garbage_every: int = 0,
                 corrupt_every: int = 0, baud: int | None = None, seed: int = 0, paused: bool = False) -> None:
        super().__init__(path)
        self._sending = threading.Event()
        if not paused:
            self._sending.set()
        self.epochs = _epochs(sentences)
        if not self.epochs:
            raise ValueError("GPS emulator: no NMEA sentences to serve")
        self.rate_hz, self.garbage_every, self.corrupt_every = rate_hz, garbage_every, corrupt_every
        self.fixed_baud = baud
        self.sent = SentLog()
        self.sentences_sent = 0
        self._rng = random.Random(seed)

    def pause(self) -> None:
        """Stop sending (the antenna covered); tests use it to frame a recording exactly."""
        self._sending.clear()

    def resume(self) -> None:
        self._sending.set()

    def _serve(self) -> None:
        k = 0
        next_ns = time.time_ns()
        while not self._stop.is_set():
            if not self._sending.wait(0.05):
                next_ns = time.time_ns()
                continue
            now = time.time_ns()
            if now < next_ns:
                self._stop.wait(min(0.05, (next_ns - now) / 1e9))
                continue
            next_ns += int(1e9 / self.rate_hz)
            if not self.plugged:
                continue
            out = bytearray()
            for s in self.epochs[k % len(self.epochs)]:
                self.sentences_sent += 1
                if self.corrupt_every and self.sentences_sent % self.corrupt_every == 0:
                    s = _corrupt_sentence(s, self._rng)
                    self.sent.corrupted += 1
                out += s.encode("ascii") + b"\r\n"
                if self.garbage_every and self.sentences_sent % self.garbage_every == 0:
                    # Binary noise as from a receiver switching protocols; none of it looks like framing.
                    out += bytes(self._rng.choice([c for c in range(256) if c not in b"$!\r\n"])
                                 for _ in range(self._rng.randint(3, 40)))
                    self.sent.garbage += 1
            k += 1
            if self.fixed_baud is not None and self.baud() != self.fixed_baud:
                out = bytearray(self._rng.randrange(0x80, 0x100) for _ in range(len(out)))
            if self.write(bytes(out)):
                self.sent.stamps_ns.append(time.time_ns())


def _epochs(sentences: list[str]) -> list[list[str]]:
    """Group sentences into receiver epochs: a new one starts at each GGA (or RMC when there is no GGA)."""
    lead = "GGA" if any(s[3:6] == "GGA" for s in sentences) else "RMC"
    out: list[list[str]] = []
    for s in sentences:
        if s[3:6] == lead or not out:
            out.append([])
        out[-1].append(s)
    return out


def _corrupt_sentence(s: str, rng: random.Random) -> str:
    star = s.rfind("*")
    body = list(s)
    k = rng.randrange(7, star)
    body[k] = "7" if body[k] != "7" else "8"
    return "".join(body)
