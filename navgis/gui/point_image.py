"""Point clouds drawn as one image: each point coloured into the pixel it falls in.

pyqtgraph's ScatterPlotItem builds a Python record per point: 200k points took 0.4-0.5 s of the
UI thread per setData (2.7 s with a brush per point), every time a result was drawn and at every
step of an orbit. Splatting the points into an RGBA array with numpy takes a few milliseconds, and
an ImageItem draws it at once; at the view's scale a 2-pixel dot and one pixel of a 1,200-pixel
image are the same thing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_SIDE_PX = 1600


@dataclass(frozen=True)
class PointImage:
    rgba: np.ndarray      # rows x cols x 4, uint8; row 0 at y0
    x0: float
    y0: float
    cell: float           # metres (or view units) per pixel


def splat(xy: np.ndarray, colours: np.ndarray, order: np.ndarray | None = None, cell: float | None = None,
          max_side_px: int = MAX_SIDE_PX) -> PointImage:
    """`colours` (n x 4 uint8) painted at `xy`; where points share a pixel the last in `order` wins
    (far to near in 3D, ground before obstacles from above)."""
    if len(xy) == 0:
        return PointImage(np.zeros((1, 1, 4), np.uint8), 0.0, 0.0, 1.0)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    span = float(max(hi[0] - lo[0], hi[1] - lo[1], 1e-6))
    cell = max(cell or 0.0, span / max_side_px)
    cols, rows = (np.floor((hi - lo) / cell).astype(np.int64) + 1)
    ij = np.floor((xy - lo) / cell).astype(np.int64)
    img = np.zeros((rows, cols, 4), np.uint8)
    if order is not None:
        ij, colours = ij[order], colours[order]
    # numpy's fancy assignment writes in index order, so a later point overwrites an earlier one
    img[ij[:, 1], ij[:, 0]] = colours
    return PointImage(img, float(lo[0]), float(lo[1]), cell)


def colour_table(colours: dict[int, tuple[int, int, int, int]], classes: np.ndarray) -> np.ndarray:
    table = np.zeros((max(colours) + 1, 4), np.uint8)
    for k, v in colours.items():
        table[k] = v
    c = np.clip(classes.astype(np.int64), 0, len(table) - 1)
    return table[c]


def map_cloud_image(xyz: np.ndarray, classes: np.ndarray, colours: dict[int, tuple[int, int, int, int]],
                    on_top: tuple[int, ...], cell_m: float = 0.05) -> PointImage:
    """The cloud from above, by class, the classes `on_top` (obstacles) drawn over the ground they stand on.
    Plain numpy: the pipeline's worker process makes it, so the UI thread only shows it."""
    order = np.argsort(np.isin(classes, on_top), kind="stable")
    return splat(xyz[:, :2].astype(np.float64), colour_table(colours, classes), order, cell=cell_m)
