"""Simulator ground truth, saved as one JSON file beside the survey (geometries as WKT)."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

from ..errors import FormatError
from ..model import Georeference, Trajectory

TRUTH_FORMAT = "navgis-sim-truth/1"


@dataclass(frozen=True)
class TruthObstacle:
    name: str
    kind: Literal["positive", "negative"]
    polygon: Polygon  # footprint in the local survey frame
    height_m: float   # height, or depth for negative obstacles
    inclined_hits: int  # how many inclined-laser returns landed on it (0 = never observed)
    horizontal_hits: int

    @property
    def observed(self) -> bool:
        return self.inclined_hits > 0


@dataclass(frozen=True, eq=False)
class SimTruth:
    scene: str
    seed: int
    georef: Georeference
    trajectory: Trajectory
    obstacles: tuple[TruthObstacle, ...]
    observed: MultiPolygon      # ground and obstacles the inclined laser hit
    navigable: MultiPolygon     # observed minus obstacle footprints and negative obstacles
    people_swept: MultiPolygon  # where people walked
    people_points: int          # inclined-laser returns that landed on people
    gps_outliers: int
    gps_dropout_s: float
    vehicle_width_m: float

    def save(self, path: str | Path) -> Path:
        from ..export.atomic import atomic_write_text

        tr = self.trajectory
        doc = {
            "format": TRUTH_FORMAT,
            "scene": self.scene,
            "seed": self.seed,
            "georef": asdict(self.georef),
            "trajectory": {"stamp_ns": tr.stamp_ns.tolist(), "xyz_m": np.round(tr.xyz_m, 5).tolist(),
                           "rpy_rad": np.round(tr.rpy_rad, 6).tolist()},
            "obstacles": [{**{k: v for k, v in asdict(o).items() if k != "polygon"}, "wkt": o.polygon.wkt} for o in self.obstacles],
            "observed_wkt": self.observed.wkt,
            "navigable_wkt": self.navigable.wkt,
            "people_swept_wkt": self.people_swept.wkt,
            "people_points": self.people_points,
            "gps_outliers": self.gps_outliers,
            "gps_dropout_s": self.gps_dropout_s,
            "vehicle_width_m": self.vehicle_width_m,
        }
        return atomic_write_text(Path(path), json.dumps(doc))

    @classmethod
    def load(cls, path: str | Path) -> "SimTruth":
        p = Path(path)
        try:
            doc = json.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise FormatError(f"{p}: truth file not found") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise FormatError(f"{p}: not a navgis truth file (JSON error: {err})") from None
        if not isinstance(doc, dict) or doc.get("format") != TRUTH_FORMAT:
            raise FormatError(f"{p}: not a navgis truth file (expected format {TRUTH_FORMAT!r})")
        t = doc["trajectory"]
        traj = Trajectory(np.array(t["stamp_ns"], dtype=np.int64), np.array(t["xyz_m"]), np.array(t["rpy_rad"]),
                          np.ones(len(t["stamp_ns"])), "simulator truth")
        obstacles = tuple(TruthObstacle(o["name"], o["kind"], shapely.from_wkt(o["wkt"]), o["height_m"],
                                        o["inclined_hits"], o["horizontal_hits"]) for o in doc["obstacles"])
        return cls(doc["scene"], doc["seed"], Georeference(**doc["georef"]), traj, obstacles,
                   shapely.from_wkt(doc["observed_wkt"]), shapely.from_wkt(doc["navigable_wkt"]),
                   shapely.from_wkt(doc["people_swept_wkt"]), doc["people_points"], doc["gps_outliers"],
                   doc["gps_dropout_s"], doc["vehicle_width_m"])
