"""Colours of the terrain classes, shared by the map, the 3D view and the worker that prepares their images
(Qt-free, so the worker process need not import Qt)."""

from __future__ import annotations

from ..model import TerrainClass

CLASS_COLOURS: dict[int, tuple[int, int, int, int]] = {  # RGBA per class, as the exports
    int(TerrainClass.UNKNOWN): (150, 150, 150, 160),
    int(TerrainClass.GROUND): (60, 180, 60, 200),
    int(TerrainClass.OBSTACLE): (220, 30, 30, 230),
    int(TerrainClass.NEGATIVE): (140, 0, 140, 230),
    int(TerrainClass.TRANSIENT): (240, 190, 0, 200),
    int(TerrainClass.OVERHEAD): (90, 160, 230, 160),
}

# drawn over the ground they stand on, in the map's picture of the cloud
ON_TOP: tuple[int, ...] = (int(TerrainClass.OBSTACLE), int(TerrainClass.NEGATIVE))
