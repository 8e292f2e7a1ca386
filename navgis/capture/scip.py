"""SCIP 2.0, the Hokuyo serial protocol: character encodings, line checksums, replies.

Written by hand: no maintained Python package speaks SCIP, and urg_c/urg_node2 are C/C++. The
driver (hokuyo.py) and the emulator (emulators.py) both build on this module, so what one sends
the other parses with the same rules.

- Values are sent 6 bits per character, each offset by 0x30: 2 characters for up to 4095
  (the `MS`/`GS` commands), 3 for up to 262,143 (`MD`/`GD`/`ME`), 4 for the 24-bit timestamp.
- Every line after the echo ends with a sum check: (sum of the line's bytes & 0x3F) + 0x30.
  Parameter lines (`VV`/`PP`/`II`) are `NAME:value;` + sum over `NAME:value`; urg_c also
  accepts a sum taken over the `;`, which some firmware sends, and so does `verify_line`.
- A reply is: the command echoed, a status line, payload lines, an empty line.
- A measurement's data come in lines of at most 64 characters, each with its own sum check. A
  value may be split across two lines.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FormatError

LINE_DATA_MAX = 64
TERMINATOR = b"\n\n"

# Status codes of command replies (SCIP 2.0 specification; 0E is the reply of a sensor left in
# time-adjust mode, as urg_c handles it).
STATUS = {
    "00": "command accepted",
    "99": "measurement data follow",
    "01": "starting step has a non-numeric value",
    "02": "end step has a non-numeric value (BM: the laser is already on)",
    "03": "cluster count has a non-numeric value",
    "04": "end step is out of range",
    "05": "end step is smaller than the starting step",
    "06": "scan interval has a non-numeric value",
    "07": "number of scans has a non-numeric value",
    "0E": "the sensor is in time-adjust mode (TM0) and refuses other commands",
    "0L": "hardware trouble (laser, motor or malfunction)",
    "0M": "the sensor is in an abnormal state",
}

# Range values below DMIN are error codes, not distances (SCIP 2.0 spec, tables 3 and 4). Mapped
# onto ROS REP 117: +inf no return within range, -inf too close, NaN any other error.
_UTM_CODES = {1: np.inf, 2: -np.inf, 4: -np.inf}   # 1 no object in range; 2, 4 too near
_URG_CODES = {0: np.inf, 1: np.inf, 2: np.inf}     # 0 possibly at 22 m; 1, 2 reflection too weak
NO_RETURN_CODE = {"UTM": 1, "URG": 0}              # what the emulator sends for each model family
TOO_NEAR_CODE = {"UTM": 4, "URG": 19}
ERROR_CODE = {"UTM": 3, "URG": 7}


def checksum(data: bytes) -> int:
    return (sum(data) & 0x3F) + 0x30


def encode(value: int, chars: int) -> bytes:
    if not 0 <= value < 1 << (6 * chars):
        raise ValueError(f"{value} does not fit in {chars} SCIP characters")
    return bytes(((value >> (6 * (chars - 1 - k))) & 0x3F) + 0x30 for k in range(chars))


def decode(data: bytes) -> int:
    value = 0
    for c in data:
        if not 0x30 <= c <= 0x6F:
            raise ValueError(f"byte {c:#04x} is not a SCIP-encoded character")
        value = (value << 6) | (c - 0x30)
    return value


def decode_values(payload: bytes, chars: int) -> np.ndarray:
    """All values of a measurement payload at once (the hot path of live capture)."""
    a = np.frombuffer(payload, dtype=np.uint8)
    if len(a) % chars:
        raise FormatError(f"SCIP: {len(a)} data characters is not a multiple of {chars}")
    if len(a) and (a.min() < 0x30 or a.max() > 0x6F):
        raise FormatError("SCIP: the data hold a byte that is not a SCIP-encoded character")
    d = (a.astype(np.int64) - 0x30).reshape(-1, chars)
    out = np.zeros(len(d), dtype=np.int64)
    for k in range(chars):
        out = (out << 6) | d[:, k]
    return out


def encode_values(values: np.ndarray, chars: int) -> bytes:
    v = np.asarray(values, dtype=np.int64)
    if len(v) and (v.min() < 0 or v.max() >= 1 << (6 * chars)):
        raise ValueError(f"a value does not fit in {chars} SCIP characters")
    shifts = 6 * np.arange(chars - 1, -1, -1)
    return (((v[:, None] >> shifts) & 0x3F) + 0x30).astype(np.uint8).tobytes()


def line_with_sum(data: bytes) -> bytes:
    return data + bytes([checksum(data)]) + b"\n"


def verify_line(line: bytes, where: str = "") -> bytes:
    """The line's data without its sum check; FormatError when the sum is wrong."""
    line = line.rstrip(b"\n")
    if len(line) < 2:
        raise FormatError(f"SCIP{where}: line {line!r} is too short to carry a sum check")
    data, got = line[:-1], line[-1]
    if checksum(data) != got and not (data.endswith(b";") and checksum(data[:-1]) == got):
        raise FormatError(f"SCIP{where}: sum check of {line!r} is {chr(got)!r}, expected {chr(checksum(data))!r}")
    return data


def reply(echo: bytes, status: str, lines: list[bytes] = ()) -> bytes:  # type: ignore[assignment]
    """A complete reply: echo, status with its sum, payload lines (already with sums), blank line."""
    return echo + b"\n" + line_with_sum(status.encode()) + b"".join(lines) + b"\n"


def parameter_line(name: str, value: str) -> bytes:
    text = f"{name}:{value}".encode()
    return text + b";" + bytes([checksum(text)]) + b"\n"


@dataclass(frozen=True)
class Reply:
    echo: bytes
    status: str
    lines: tuple[bytes, ...]  # payload lines, sum checks verified and removed


def parse_reply(raw: bytes) -> Reply:
    """Split a reply (up to and including its blank line) and verify every sum check."""
    lines = raw.rstrip(b"\n").split(b"\n")
    if len(lines) < 2:
        raise FormatError(f"SCIP: reply {raw[:40]!r} has no status line")
    echo, status_line = lines[0], lines[1]
    if len(status_line) == 1:  # SCIP 1.1 status: one character, no sum check
        return Reply(echo, status_line.decode("ascii", "replace"), tuple(lines[2:]))
    status = verify_line(status_line, f" status of {echo.decode('ascii', 'replace')!r}").decode("ascii", "replace")
    return Reply(echo, status, tuple(verify_line(x, f" line {k + 3} of the {echo[:2].decode('ascii', 'replace')} reply")
                                     for k, x in enumerate(lines[2:])))


def parameters(r: Reply) -> dict[str, str]:
    """`VV`/`PP`/`II` payload as a dict: 'NAME:value;' lines."""
    out = {}
    for line in r.lines:
        text = line.decode("ascii", "replace")
        name, sep, value = (text[:-1] if text.endswith(";") else text).partition(":")
        if sep:
            out[name] = value
    return out


@dataclass(frozen=True)
class Measurement:
    status: str
    timestamp_ms: int
    values: np.ndarray            # ranges (mm or error codes), one per step
    intensities: np.ndarray | None = None


def measurement_command(kind: str, first: int, last: int, cluster: int = 1, skip: int = 0, scans: int = 0) -> bytes:
    """`MD`/`MS`/`ME` request: steps first..last, `scans` = 0 for continuous measurement."""
    return f"{kind}{first:04d}{last:04d}{cluster:02d}{skip:01d}{scans:02d}".encode()


def chars_of(echo: bytes) -> tuple[int, bool]:
    """Characters per value and whether intensities follow, from the command echo."""
    kind = echo[1:2]
    if kind == b"S":
        return 2, False
    if kind == b"E":
        return 3, True
    return 3, False


def encode_measurement(echo: bytes, values, timestamp_ms: int, chars: int = 3, status: str = "99",  # noqa: ANN001
                       intensities=None) -> bytes:  # noqa: ANN001
    """A reply as the sensor sends it: echo, status, timestamp, data lines, blank line."""
    v = np.asarray(values, dtype=np.int64)
    if intensities is not None:
        v = np.stack([v, np.asarray(intensities, dtype=np.int64)], axis=1).ravel()
    payload = encode_values(v, chars)
    out = [line_with_sum(encode(timestamp_ms % (1 << 24), 4))]
    out += [line_with_sum(payload[k:k + LINE_DATA_MAX]) for k in range(0, len(payload), LINE_DATA_MAX)]
    return reply(echo, status, out)


def decode_measurement(raw: bytes, chars: int | None = None) -> Measurement:
    """Parse one measurement reply (echo line first, blank line last), checking every sum."""
    r = parse_reply(raw)
    if r.status not in ("99", "00"):
        raise FormatError(f"SCIP: sensor status {r.status!r}: {STATUS.get(r.status, 'unknown status')}")
    if r.status == "00" and not r.lines:
        return Measurement(r.status, 0, np.zeros(0, dtype=np.int64))
    if not r.lines:
        raise FormatError("SCIP: measurement reply without a timestamp line")
    guess_chars, with_intensity = chars_of(r.echo)
    values = decode_values(b"".join(r.lines[1:]), chars or guess_chars)
    timestamp = int(decode(r.lines[0]))
    if with_intensity:
        if len(values) % 2:
            raise FormatError("SCIP: an ME reply with an odd number of values (range, intensity pairs expected)")
        return Measurement(r.status, timestamp, values[0::2], values[1::2])
    return Measurement(r.status, timestamp, values)


def family(model: str) -> str:
    return "UTM" if "UTM" in model.upper() or "UXM" in model.upper() else "URG"


def ranges_m(values: np.ndarray, dmin_mm: int, dmax_mm: int, model: str) -> np.ndarray:
    """Raw SCIP values to metres with REP 117 markers for error codes and out-of-range values."""
    v = np.asarray(values)
    out = v.astype(np.float32) / 1000.0
    codes = _UTM_CODES if family(model) == "UTM" else _URG_CODES
    low = v < dmin_mm
    if low.any():
        out[low] = np.nan
        for code, marker in codes.items():
            out[v == code] = marker
    out[v > dmax_mm] = np.inf
    return out


def values_of_ranges(r: np.ndarray, model: str) -> np.ndarray:
    """Metres (REP 117 markers) to the values a sensor sends: whole mm, error codes below DMIN."""
    fam = family(model)
    r = np.asarray(r, dtype=np.float64)
    out = np.zeros(len(r), dtype=np.int64)
    fin = np.isfinite(r)
    out[fin] = np.round(r[fin] * 1000.0).astype(np.int64)
    out[np.isposinf(r)] = NO_RETURN_CODE[fam]
    out[np.isneginf(r)] = TOO_NEAR_CODE[fam]
    out[np.isnan(r)] = ERROR_CODE[fam]
    return out
