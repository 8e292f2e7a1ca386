"""Map layers: shapely polygons in the local frame, ready to georeference and export."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry


@dataclass(frozen=True)
class Obstacle:
    """One obstacle footprint with what we know of it."""

    polygon: Polygon
    kind: Literal["positive", "negative"]
    height_m: float
    point_count: int

    @property
    def area_m2(self) -> float:
        return float(self.polygon.area)


@dataclass(frozen=True)
class MapLayers:
    """The products of the terrain and polygon stages, all in the local survey frame (metres)."""

    obstacles: tuple[Obstacle, ...]
    navigable: MultiPolygon
    coverage: MultiPolygon
    unknown: MultiPolygon = field(default_factory=MultiPolygon)
    method: str = ""

    def all_geometries(self) -> list[BaseGeometry]:
        return [o.polygon for o in self.obstacles] + [self.navigable, self.coverage, self.unknown]
