"""The 2D map: layers drawn in the projected CRS (metres east/north), pan and zoom, layer toggles."""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
import shapely
from PySide6.QtGui import QBrush, QColor, QPainterPath, QPen, QTransform
from PySide6.QtWidgets import QCheckBox, QGraphicsPathItem, QHBoxLayout, QVBoxLayout, QWidget

from ..model import Georeference, GpsFixes, MapLayers, Trajectory

STYLE = {  # fill, outline (RGBA); the same colours as the KML and QGIS styles
    "coverage": ((200, 200, 200, 90), (150, 150, 150, 255)),
    "unknown": ((90, 90, 90, 150), (60, 60, 60, 255)),
    "navigable": ((60, 200, 60, 140), (20, 120, 20, 255)),
    "obstacles": ((220, 30, 30, 200), (140, 0, 0, 255)),
    "negative": ((140, 0, 140, 200), (80, 0, 80, 255)),
}


def _path(geoms: list[shapely.Geometry]) -> QPainterPath:
    """The polygons in the survey's local frame; the georeference is the item's transform."""
    path = QPainterPath()
    path.setFillRule(pg.QtCore.Qt.FillRule.OddEvenFill)
    for geom in geoms:
        for poly in shapely.get_parts(geom):
            if poly.is_empty or poly.geom_type != "Polygon":
                continue
            for ring in [poly.exterior, *poly.interiors]:
                xy = np.asarray(ring.coords)[:, :2]
                path.moveTo(*xy[0])
                for x, y in xy[1:]:
                    path.lineTo(x, y)
                path.closeSubpath()
    return path


class MapView(QWidget):
    """A PlotWidget with one item per layer; `items` maps layer names to what is drawn."""

    def __init__(self) -> None:
        super().__init__()
        self.plot = pg.PlotWidget(background="w")
        self.plot.setAspectLocked(True)
        self.plot.showGrid(x=True, y=True, alpha=0.2)
        self.plot.setLabel("bottom", "east (m)")
        self.plot.setLabel("left", "north (m)")
        self.items: dict[str, object] = {}
        self.toggles: dict[str, QCheckBox] = {}
        row = QHBoxLayout()
        for name in ("coverage", "unknown", "navigable", "obstacles", "trajectory", "gps"):
            box = QCheckBox(name)
            box.setChecked(True)
            box.toggled.connect(lambda on, n=name: self.set_visible(n, on))
            self.toggles[name] = box
            row.addWidget(box)
        row.addStretch(1)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(self.plot, 1)
        lay.addLayout(row)

    def set_visible(self, name: str, on: bool) -> None:
        item = self.items.get(name)
        if item is not None:
            item.setVisible(on)

    def show_result(self, layers: MapLayers, trajectory: Trajectory, gps: GpsFixes, g: Georeference) -> None:
        self.plot.clear()
        self.items.clear()
        for name, geoms in (("coverage", [layers.coverage]), ("unknown", [layers.unknown]), ("navigable", [layers.navigable]),
                            ("obstacles", [o.polygon for o in layers.obstacles if o.kind == "positive"]),
                            ("negative", [o.polygon for o in layers.obstacles if o.kind == "negative"])):
            fill, line = STYLE[name]
            item = QGraphicsPathItem(_path(geoms))
            item.setBrush(QBrush(QColor(*fill)))
            pen = QPen(QColor(*line))
            pen.setCosmetic(True)
            item.setPen(pen)
            self.plot.addItem(item)
            self.items[name] = item
        self.items["obstacles"] = _Group([self.items["obstacles"], self.items.pop("negative")])
        self._survey_items = [self.items[n] for n in ("coverage", "unknown", "navigable")] + self.items["obstacles"].members
        if len(trajectory):
            xy = trajectory.xyz_m[:, :2]
            # the track coloured by quality: red where the pose is poorly constrained, blue where good
            q = np.clip(trajectory.quality, 0, 1)
            brushes = [pg.mkBrush(int(255 * (1 - v)), 60, int(255 * v), 220) for v in q[::4]]
            self.items["trajectory"] = pg.ScatterPlotItem(xy[::4, 0], xy[::4, 1], size=3, pen=None, brush=brushes)
            self.plot.addItem(self.items["trajectory"])
            self._survey_items.append(self.items["trajectory"])
        self.set_georef(g)
        if len(gps):
            from pyproj import Transformer

            e, n = Transformer.from_crs("EPSG:4326", g.projected_crs, always_xy=True).transform(gps.lon_deg, gps.lat_deg)
            self.items["gps"] = pg.ScatterPlotItem(e, n, size=6, pen=pg.mkPen(60, 60, 60), brush=pg.mkBrush(240, 190, 0))
            self.plot.addItem(self.items["gps"])
        for name, box in self.toggles.items():
            self.set_visible(name, box.isChecked())
        self.plot.autoRange()


    def set_georef(self, g: Georeference) -> None:
        """Place the survey's layers by `g`: only their transform changes, so a preview is instant."""
        c, s = np.cos(np.deg2rad(g.gamma_deg)) * g.scale, np.sin(np.deg2rad(g.gamma_deg)) * g.scale
        t = QTransform(c, s, -s, c, g.offset_e_m, g.offset_n_m)  # (x, y) -> (c x - s y + e, s x + c y + n)
        for item in getattr(self, "_survey_items", []):
            item.setTransform(t)


class _Group:
    """Several items toggled together (positive and negative obstacles)."""

    def __init__(self, items: list) -> None:
        self.members = items

    def setVisible(self, on: bool) -> None:  # noqa: N802 - Qt's name
        for m in self.members:
            m.setVisible(on)

    def isVisible(self) -> bool:  # noqa: N802
        return all(m.isVisible() for m in self.members)
