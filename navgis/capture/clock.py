"""Sensor clock to host clock: the Hokuyo's 24-bit millisecond timer, unwrapped, offset and drift.

The sensor stamps each scan with its own clock (1 ms resolution, wrapping every 4.66 h) and its
crystal drifts against the host's by tens of ppm (minutes of recording put the streams milliseconds
apart). The offset comes from `TM1` round trips (the sample with the shortest round trip is the
least delayed, as in NTP); the drift from the lower envelope of (host receive time − sensor time)
over the recording: the transfer delay varies, its minimum does not, so a line fitted through
per-second minima tracks the clock rate. urg_node2 does the same with its `synchronize_time`.
"""

from __future__ import annotations

from collections import deque

import numpy as np

WRAP_MS = 1 << 24


class ClockSync:
    def __init__(self, offset_ns: int, window_ns: int = 1_000_000_000, history: int = 120) -> None:
        self.offset_ns = int(offset_ns)
        self._window_ns = window_ns
        self._last_raw: int | None = None
        self._unwrapped_ms = 0
        self._window: tuple[int, int] | None = None      # (sensor ns of window start, min residual)
        self._minima: deque[tuple[int, int]] = deque(maxlen=history)
        self._latency_ns: int | None = None
        self._fit: tuple[float, float] | None = None     # residual = a + b * sensor_ns

    @classmethod
    def from_round_trips(cls, samples: list[tuple[int, int, int]]) -> "ClockSync":
        """`samples` of (host ns sent, sensor ms, host ns received) from TM1 round trips."""
        sent, sensor_ms, recv = min(samples, key=lambda s: s[2] - s[0])
        sync = cls(0)
        sync.offset_ns = (sent + recv) // 2 - sync._unwrap(sensor_ms) * 1_000_000
        return sync

    def _unwrap(self, raw_ms: int) -> int:
        if self._last_raw is None:
            self._unwrapped_ms = raw_ms
        else:
            self._unwrapped_ms += (raw_ms - self._last_raw) % WRAP_MS
        self._last_raw = raw_ms
        return self._unwrapped_ms

    @property
    def drift_ppm(self) -> float:
        """How much faster the sensor's clock runs than the host's (parts per million)."""
        return 0.0 if self._fit is None else -self._fit[1] * 1e6

    def stamp(self, sensor_ms: int, recv_ns: int) -> int:
        """Host time (ns) of a sensor timestamp, given when its message arrived."""
        t_ns = self._unwrap(sensor_ms) * 1_000_000
        residual = recv_ns - (self.offset_ns + t_ns)
        self._track(t_ns, residual)
        if self._fit is None or self._latency_ns is None:
            return self.offset_ns + t_ns
        a, b = self._fit
        return int(self.offset_ns + t_ns + a + b * t_ns - self._latency_ns)

    def _track(self, t_ns: int, residual: int) -> None:
        if self._window is None:
            self._window = (t_ns, residual)
            return
        start, low = self._window
        if t_ns - start < self._window_ns:
            self._window = (start, min(low, residual))
            return
        self._minima.append((start, low))
        self._window = (t_ns, residual)
        if self._latency_ns is None:
            self._latency_ns = low  # the transfer delay right after calibration, when the offset was exact
        if len(self._minima) >= 3:
            t, r = np.array(self._minima, dtype=np.float64).T
            b, a = np.polyfit(t - t[0], r, 1)
            self._fit = (float(a - b * t[0]), float(b))
