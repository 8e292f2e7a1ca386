"""The rig: where each sensor sits on the vehicle (4x4 mounts in base_link) and the vehicle itself."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .base import frozen
from .laser import LASER_MODELS, URG_04LX, UTM_30LX, LaserSpec
from .rotation import matrix_rpy, rpy_matrices


def mount_matrix(xyz_m: tuple[float, float, float], rpy_rad: tuple[float, float, float]) -> np.ndarray:
    """4x4 pose of a sensor in base_link from translation and roll, pitch, yaw (ROS fixed-axis XYZ)."""
    m = np.eye(4)
    m[:3, :3] = rpy_matrices(*rpy_rad)[0]
    m[:3, 3] = xyz_m
    return m


@dataclass(frozen=True, eq=False)
class LaserMount:
    """A laser on the rig: its name (also its topic suffix), its model and its 4x4 pose in base_link."""

    sensor: str
    spec: LaserSpec
    mount: np.ndarray

    def __post_init__(self) -> None:
        m = frozen(self.mount, np.float64, ndim=2, name=f"{self.sensor} mount")
        if m.shape != (4, 4):
            raise ValueError(f"{self.sensor} mount: expected a 4x4 matrix, got {m.shape}")
        object.__setattr__(self, "mount", m)

    @property
    def pitch_rad(self) -> float:
        return matrix_rpy(self.mount)[1]


@dataclass(frozen=True, eq=False)
class Rig:
    """Sensors and vehicle geometry. base_link is the rear-axle centre on the ground plane."""

    name: str
    horizontal: LaserMount | None
    inclined: LaserMount | None
    gps_antenna_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    wheelbase_m: float = 0.5
    track_m: float = 0.4
    vehicle_width_m: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "gps_antenna_m", frozen(self.gps_antenna_m, np.float64, ndim=1, name="gps_antenna_m"))

    def to_dict(self) -> dict[str, Any]:
        def laser(m: LaserMount | None) -> dict[str, Any] | None:
            if m is None:
                return None
            return {"sensor": m.sensor, "spec": asdict(m.spec), "mount": m.mount.tolist()}

        return {
            "name": self.name,
            "horizontal": laser(self.horizontal),
            "inclined": laser(self.inclined),
            "gps_antenna_m": self.gps_antenna_m.tolist(),
            "wheelbase_m": self.wheelbase_m,
            "track_m": self.track_m,
            "vehicle_width_m": self.vehicle_width_m,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Rig":
        def laser(x: dict[str, Any] | None) -> LaserMount | None:
            if x is None:
                return None
            # a survey written before a field existed takes it from its model's datasheet, if known
            known = LASER_MODELS.get(x["spec"].get("model"))
            spec = LaserSpec(**{**(asdict(known) if known else {}), **x["spec"]})
            return LaserMount(x["sensor"], spec, np.asarray(x["mount"], dtype=np.float64))

        return cls(
            name=d["name"],
            horizontal=laser(d.get("horizontal")),
            inclined=laser(d.get("inclined")),
            gps_antenna_m=np.asarray(d.get("gps_antenna_m", [0, 0, 0]), dtype=np.float64),
            wheelbase_m=float(d.get("wheelbase_m", 0.5)),
            track_m=float(d.get("track_m", 0.4)),
            vehicle_width_m=float(d.get("vehicle_width_m", 0.5)),
        )


def atlas_2000() -> Rig:
    """The lab's Atlas 2000 car: UTM-30LX level at 0.45 m, URG-04LX pitched 30 degrees down at 0.7 m."""
    return Rig(
        name="Atlas 2000",
        horizontal=LaserMount("horizontal", UTM_30LX, mount_matrix((0.55, 0.0, 0.45), (0.0, 0.0, 0.0))),
        inclined=LaserMount("inclined", URG_04LX, mount_matrix((0.45, 0.0, 0.70), (0.0, np.deg2rad(30.0), 0.0))),
        gps_antenna_m=np.array([0.25, 0.0, 0.85]),
        wheelbase_m=0.5,
        track_m=0.4,
        vehicle_width_m=0.5,
    )


__all__ = ["LASER_MODELS", "LaserMount", "Rig", "atlas_2000", "matrix_rpy", "mount_matrix"]
