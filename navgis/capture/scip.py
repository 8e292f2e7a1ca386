"""SCIP 2.0, the Hokuyo serial protocol: character encodings, line checksums, measurement blocks.

Written by hand: no maintained Python package speaks SCIP, and urg_c/urg_node2 are C/C++. A first
piece of the capture issue; the driver, emulator and recorder build on it.

- Values are sent 6 bits per character, each offset by 0x30: 2 characters for up to 4095
  (the `MS`/`GS` commands), 3 for up to 262,143 (`MD`/`GD`), 4 for the 24-bit timestamp.
- Every line ends with a sum check: (sum of the line's bytes & 0x3F) + 0x30.
- A measurement's data come in lines of at most 64 characters, each with its own sum check. A
  value may be split across two lines.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import FormatError

LINE_DATA_MAX = 64

# Status codes of measurement replies (SCIP 2.0 specification and urg_node's handling).
STATUS = {
    "00": "command accepted",
    "99": "measurement data follow",
    "01": "starting step has a non-numeric value",
    "02": "end step has a non-numeric value",
    "03": "cluster count has a non-numeric value",
    "04": "end step is out of range",
    "05": "end step is smaller than the starting step",
    "06": "scan interval has a non-numeric value",
    "07": "number of scans has a non-numeric value",
    "0L": "hardware trouble (laser, motor or malfunction)",
}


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


def line_with_sum(data: bytes) -> bytes:
    return data + bytes([checksum(data)]) + b"\n"


def verify_line(line: bytes, where: str = "") -> bytes:
    """The line's data without its sum check; FormatError when the sum is wrong."""
    line = line.rstrip(b"\n")
    if len(line) < 2:
        raise FormatError(f"SCIP{where}: line {line!r} is too short to carry a sum check")
    data, got = line[:-1], line[-1]
    if checksum(data) != got:
        raise FormatError(f"SCIP{where}: sum check of {line!r} is {chr(got)!r}, expected {chr(checksum(data))!r}")
    return data


@dataclass(frozen=True)
class Measurement:
    status: str
    timestamp_ms: int
    values: tuple[int, ...]


def encode_measurement(echo: bytes, values: list[int], timestamp_ms: int, chars: int = 3, status: str = "99") -> bytes:
    """A reply as the sensor sends it: echo, status, timestamp, data lines, blank line."""
    payload = b"".join(encode(v, chars) for v in values)
    out = [echo + b"\n", line_with_sum(status.encode()), line_with_sum(encode(timestamp_ms % (1 << 24), 4))]
    for k in range(0, len(payload), LINE_DATA_MAX):
        out.append(line_with_sum(payload[k:k + LINE_DATA_MAX]))
    return b"".join(out) + b"\n"


def decode_measurement(reply: bytes, chars: int = 3) -> Measurement:
    """Parse one reply (echo line first, blank line last), checking every sum."""
    lines = reply.split(b"\n")
    if len(lines) < 3:
        raise FormatError(f"SCIP: reply too short ({len(reply)} bytes)")
    status = verify_line(lines[1], " status").decode("ascii", "replace")
    if status not in ("99", "00"):
        raise FormatError(f"SCIP: sensor status {status!r}: {STATUS.get(status, 'unknown status')}")
    if status == "00":
        return Measurement(status, 0, ())
    timestamp = decode(verify_line(lines[2], " timestamp"))
    payload = b"".join(verify_line(line, f" data line {k + 4} of the reply") for k, line in enumerate(lines[3:]) if line)
    if len(payload) % chars:
        raise FormatError(f"SCIP: {len(payload)} data characters is not a multiple of {chars}")
    values = tuple(decode(payload[k:k + chars]) for k in range(0, len(payload), chars))
    return Measurement(status, timestamp, values)
