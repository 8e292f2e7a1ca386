"""GPS: the raw NMEA sentences as recorded, and the fixes decoded from them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import check_lengths, frozen


@dataclass(frozen=True, eq=False)
class NmeaLog:
    """NMEA 0183 sentences with the host time each was received; kept verbatim."""

    stamp_ns: np.ndarray
    sentences: tuple[str, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "stamp_ns", frozen(self.stamp_ns, np.int64, ndim=1, name="stamp_ns"))
        object.__setattr__(self, "sentences", tuple(self.sentences))
        check_lengths("NmeaLog", stamp_ns=self.stamp_ns, sentences=self.sentences)

    def __len__(self) -> int:
        return len(self.sentences)




@dataclass(frozen=True, eq=False)
class GpsFixes:
    """Position fixes in WGS84 with the receiver's own quality figures."""

    stamp_ns: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_m: np.ndarray
    quality: np.ndarray
    hdop: np.ndarray
    satellites: np.ndarray

    def __post_init__(self) -> None:
        for name, dtype in (("stamp_ns", np.int64), ("lat_deg", np.float64), ("lon_deg", np.float64),
                            ("alt_m", np.float64), ("quality", np.int8), ("hdop", np.float32),
                            ("satellites", np.int16)):
            object.__setattr__(self, name, frozen(getattr(self, name), dtype, ndim=1, name=name))
        check_lengths("GpsFixes", stamp_ns=self.stamp_ns, lat_deg=self.lat_deg, lon_deg=self.lon_deg,
                      alt_m=self.alt_m, quality=self.quality, hdop=self.hdop, satellites=self.satellites)

    def __len__(self) -> int:
        return len(self.stamp_ns)

    @classmethod
    def empty(cls) -> "GpsFixes":
        return cls(*(np.zeros(0) for _ in range(7)))

    def select(self, mask: np.ndarray) -> "GpsFixes":
        return GpsFixes(self.stamp_ns[mask], self.lat_deg[mask], self.lon_deg[mask], self.alt_m[mask],
                        self.quality[mask], self.hdop[mask], self.satellites[mask])
