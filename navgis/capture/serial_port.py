"""A serial port read in chunks into a buffer: what both drivers share.

pyserial's `read_until` reads one byte per system call; at 40 scans of 3.4 kB a second that is
most of a core, so the drivers read whatever is waiting and split the buffer themselves.
"""

from __future__ import annotations

import time

import serial

from ..errors import DeviceError


class SerialPort:
    def __init__(self, port: str, baudrate: int, where: str) -> None:
        self.port, self.where = port, where
        try:
            self._ser = serial.Serial(port, baudrate, timeout=0.05)
        except serial.SerialException as err:
            raise DeviceError(f"{where}: cannot open the port: {_reason(err)}") from None
        self._buf = bytearray()

    @property
    def baudrate(self) -> int:
        return self._ser.baudrate

    @baudrate.setter
    def baudrate(self, value: int) -> None:
        self._ser.baudrate = value

    def write(self, data: bytes) -> None:
        try:
            self._ser.write(data)
        except (serial.SerialException, OSError) as err:
            raise DeviceError(f"{self.where}: write failed, device gone? {_reason(err)}") from None

    def discard(self) -> None:
        self._buf.clear()
        try:
            self._ser.reset_input_buffer()
        except (serial.SerialException, OSError):
            pass

    def fill(self) -> bool:
        """Read what is waiting (or wait up to the port timeout for one byte); False when nothing came."""
        try:
            data = self._ser.read(max(1, self._ser.in_waiting))
        except (serial.SerialException, OSError) as err:
            raise DeviceError(f"{self.where}: read failed, device unplugged? {_reason(err)}") from None
        self._buf += data
        return bool(data)

    def take_until(self, sep: bytes, timeout_s: float) -> bytes | None:
        """Bytes up to and including `sep`, or None when it did not come within `timeout_s`."""
        deadline = time.monotonic() + timeout_s
        start = 0
        while True:
            k = self._buf.find(sep, start)
            if k >= 0:
                out = bytes(self._buf[:k + len(sep)])
                del self._buf[:k + len(sep)]
                return out
            start = max(0, len(self._buf) - len(sep) + 1)
            if time.monotonic() > deadline:
                return None
            self.fill()

    def take_buffered(self) -> bytes:
        out = bytes(self._buf)
        self._buf.clear()
        return out

    def close(self) -> None:
        try:
            self._ser.close()
        except (serial.SerialException, OSError):
            pass


def _reason(err: Exception) -> str:
    text = str(err)
    if "No such file" in text:
        return "no such device (plugged in? see `ls /dev/serial/by-id/`)"
    if "Permission denied" in text:
        return "permission denied (add yourself to the 'dialout' group, then log in again)"
    if "Errno 16" in text or "busy" in text.lower():
        return "the port is busy (another program has it open)"
    return text.split("] ", 1)[-1] if "] " in text else text
