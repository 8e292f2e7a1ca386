"""NMEA 0183 from a serial port: framing that resynchronises after garbage, checksums, host stamps.

Framing by hand (pynmea2 parses one sentence, it does not frame a byte stream): a sentence starts
at `$` or `!` and ends at CR/LF; bytes outside sentences, non-ASCII bytes inside one, and fragments
cut off by a new `$` count as garbage and are dropped. The checksum (XOR between `$` and `*`, as
gpsd checks it, either case) is verified here; pynmea2 then parses what passed, so the live status
can show fix quality and satellites.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import pynmea2

from ..errors import DeviceError
from .serial_port import SerialPort

MAX_SENTENCE = 120  # NMEA says 82; proprietary sentences run longer, gpsd allows more too


@dataclass
class NmeaCounts:
    sentences: int = 0
    bad_checksum: int = 0
    no_checksum: int = 0
    garbage: int = 0          # runs of bytes that are not sentences
    unparsable: int = 0
    fix_quality: int | None = None
    satellites: int | None = None


def nmea_checksum_ok(sentence: str) -> bool | None:
    """True/False for a sentence with a checksum, None for one without."""
    star = sentence.rfind("*")
    if star < 0 or len(sentence) - star != 3:
        return None
    x = 0
    for c in sentence[1:star]:
        x ^= ord(c)
    try:
        return x == int(sentence[star + 1:], 16)
    except ValueError:
        return False


class NmeaFramer:
    """Bytes in, whole checked sentences out; keeps counts."""

    def __init__(self) -> None:
        self.counts = NmeaCounts()
        self._buf = bytearray()
        self._in_garbage = False

    def feed(self, data: bytes) -> list[str]:
        self._buf += data
        out: list[str] = []
        while self._buf:
            start = _first_of(self._buf, b"$!")
            if start != 0:
                self._garbage(self._buf[:start] if start > 0 else self._buf)
                if start < 0:
                    self._buf.clear()
                    break
                del self._buf[:start]
            end = _first_of(self._buf, b"\r\n")
            restart = _first_of(self._buf, b"$!", 1)
            if 0 <= restart < (end if end >= 0 else len(self._buf) + 1):
                self._garbage(self._buf[:restart])  # a sentence cut off by the next one
                del self._buf[:restart]
                continue
            if end < 0:
                if len(self._buf) > MAX_SENTENCE:
                    self._garbage(self._buf)
                    self._buf.clear()
                break
            raw = bytes(self._buf[:end])
            del self._buf[:end]
            self._in_garbage = False
            if len(raw) > MAX_SENTENCE or any(c < 0x20 or c > 0x7E for c in raw):
                self._garbage(raw)
                continue
            s = raw.decode("ascii")
            ok = nmea_checksum_ok(s)
            if ok is False:
                self.counts.bad_checksum += 1
                continue
            if ok is None:
                self.counts.no_checksum += 1
            self.counts.sentences += 1
            self._status(s)
            out.append(s)
        return out

    def _garbage(self, data: bytes | bytearray) -> None:
        junk = bytes(data).strip(b"\r\n")
        if junk and not self._in_garbage:
            self.counts.garbage += 1
        self._in_garbage = bool(junk) or self._in_garbage

    def _status(self, s: str) -> None:
        if s[3:6] != "GGA":
            return
        try:
            msg = pynmea2.parse(s)
            self.counts.fix_quality = int(msg.gps_qual or 0)
            self.counts.satellites = int(msg.num_sats or 0)
        except (pynmea2.ParseError, ValueError, TypeError, AttributeError):
            self.counts.unparsable += 1


def _first_of(buf: bytearray, chars: bytes, start: int = 0) -> int:
    hits = [k for k in (buf.find(c, start) for c in (chars[:1], chars[1:2])) if k >= 0]
    return min(hits) if hits else -1


class NmeaReader:
    """Sentences with host receive times from a GPS on a serial port."""

    def __init__(self, port: str, baudrate: int = 9600, name: str = "gps") -> None:
        self.port, self.baudrate, self.name = port, baudrate, name
        self.framer = NmeaFramer()
        self.link: SerialPort | None = None

    def connect(self) -> None:
        self.link = SerialPort(self.port, self.baudrate, f"{self.name} ({self.port})")

    def read(self) -> list[tuple[int, str]]:
        """Sentences that arrived since the last call (waits up to the port timeout for bytes)."""
        if self.link is None:
            raise DeviceError(f"{self.name} ({self.port}): not connected")
        self.link.fill()
        recv = time.time_ns()
        return [(recv, s) for s in self.framer.feed(self.link.take_buffered())]

    def close(self) -> None:
        if self.link is not None:
            self.link.close()
            self.link = None
