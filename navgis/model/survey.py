"""A survey: everything one drive recorded, plus the rig that recorded it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from .gps import GpsFixes, NmeaLog
from .laser import LaserScans
from .odometry import PoseOdometry, WheelOdometry
from .rig import Rig


@dataclass(frozen=True, eq=False)
class Survey:
    """Recorded streams. `gps` is decoded from `nmea` on reading; `provenance` says where it came from."""

    rig: Rig
    horizontal: LaserScans | None
    inclined: LaserScans | None
    nmea: NmeaLog
    gps: GpsFixes
    odometry: WheelOdometry | None = None
    provenance: dict[str, Any] = field(default_factory=dict)
    pose_odometry: PoseOdometry | None = None

    def time_span_ns(self) -> tuple[int, int]:
        """First and last stamp over every stream; (0, 0) for an empty survey."""
        streams = (self.horizontal, self.inclined, self.odometry, self.pose_odometry)
        stamps = [s.stamp_ns for s in streams if s is not None and len(s)]
        if len(self.nmea):
            stamps.append(self.nmea.stamp_ns)
        if not stamps:
            return 0, 0
        return int(min(s[0] for s in stamps)), int(max(s[-1] for s in stamps))

    @property
    def duration_s(self) -> float:
        t0, t1 = self.time_span_ns()
        return (t1 - t0) * 1e-9

    def summary(self) -> str:
        parts = [f"{self.duration_s:.1f} s"]
        for name, scans in (("horizontal", self.horizontal), ("inclined", self.inclined)):
            if scans is not None:
                parts.append(f"{name} {len(scans)} scans x {scans.spec.beam_count}")
        parts.append(f"{len(self.gps)} GPS fixes")
        if self.odometry is not None:
            parts.append(f"{len(self.odometry)} odometry")
        if self.pose_odometry is not None:
            parts.append(f"{len(self.pose_odometry)} odometry poses")
        return ", ".join(parts)

