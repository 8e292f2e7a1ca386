"""The point cloud in 3D, coloured navigable / obstacle, with the trajectory: an orbiting view.

Drawn by projecting the points with the view's rotation onto a pyqtgraph plot rather than with
OpenGL (pyqtgraph.opengl, open3d's viewer): the app runs on machines and in CI sessions with no
GPU or GL context (Qt's offscreen platform has none). 120k points projected with numpy and
splatted into one image (point_image.py) redraw in tens of milliseconds. Drag with the left button
to orbit, wheel to zoom.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtGui import QTransform
from PySide6.QtWidgets import QVBoxLayout, QWidget

from ..model import PointCloud, TerrainLabels, Trajectory
from .palette import CLASS_COLOURS as COLOURS
from .point_image import PointImage, colour_table, splat

MAX_POINTS = 120_000  # an orbit step in ~30 ms on this machine; the map carries the detail
def view_matrix(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Rows: screen right, screen up, towards the viewer, for a camera at this azimuth and elevation."""
    a, e = np.deg2rad(azimuth_deg), np.deg2rad(elevation_deg)
    towards = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    right = np.array([-np.sin(a), np.cos(a), 0.0])
    up = np.cross(towards, right)
    return np.vstack([right, up, towards])


class View3D(QWidget):
    def __init__(self) -> None:
        super().__init__()
        self.plot = pg.PlotWidget(background="k")
        self.plot.setAspectLocked(True)
        self.plot.hideAxis("bottom")
        self.plot.hideAxis("left")
        self.plot.setMouseEnabled(x=False, y=False)
        self.plot.setMenuEnabled(False)
        self.plot.scene().contextMenu = []
        self.azimuth, self.elevation = -60.0, 35.0
        self.points = pg.ImageItem(axisOrder="row-major")
        self.image: PointImage | None = None
        self.track = pg.PlotDataItem(pen=pg.mkPen(80, 160, 255, width=2))
        self.plot.addItem(self.points)
        self.plot.addItem(self.track)
        self._xyz = np.zeros((0, 3))
        self._track = np.zeros((0, 3))
        self._colours = np.zeros((0, 4), np.uint8)
        self._drag = None
        self.plot.viewport().installEventFilter(self)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(self.plot)

    def set_cloud(self, cloud: PointCloud, labels: TerrainLabels, trajectory: Trajectory) -> None:
        n = len(cloud)
        keep = np.arange(n) if n <= MAX_POINTS else np.linspace(0, n - 1, MAX_POINTS).astype(np.int64)
        xyz = cloud.xyz_m[keep].astype(np.float64)
        # the median of one point in 50 is as good a centre, at a tenth of nanmedian's 50 ms
        sample = xyz[::50][np.all(np.isfinite(xyz[::50]), axis=1)]
        centre = np.median(sample, axis=0) if len(sample) else np.zeros(3)
        self._xyz = xyz - centre
        self._track = trajectory.xyz_m - centre if len(trajectory) else np.zeros((0, 3))
        self._colours = colour_table(COLOURS, labels.labels[keep])
        self.redraw()
        self.plot.autoRange()

    def clear(self) -> None:
        self._xyz, self._track = np.zeros((0, 3)), np.zeros((0, 3))
        self.image = None
        self.points.clear()
        self.track.setData([], [])

    def set_view(self, azimuth_deg: float, elevation_deg: float) -> None:
        self.azimuth = float(azimuth_deg) % 360.0
        self.elevation = float(np.clip(elevation_deg, -89.0, 89.0))
        self.redraw()

    def projected(self, xyz: np.ndarray) -> np.ndarray:
        return xyz @ view_matrix(self.azimuth, self.elevation)[:2].T

    def redraw(self) -> None:
        if len(self._xyz):
            sx = self.projected(self._xyz)
            m = view_matrix(self.azimuth, self.elevation)
            order = np.argsort(self._xyz @ m[2])  # far first, so that near points are drawn over them
            self.image = im = splat(sx, self._colours, order)
            self.points.setImage(im.rgba, autoLevels=False, levels=(0, 255))
            self.points.setTransform(QTransform(im.cell, 0, 0, im.cell, im.x0, im.y0))
        if len(self._track):
            st = self.projected(self._track)
            self.track.setData(st[:, 0], st[:, 1])

    def eventFilter(self, obj, event) -> bool:  # noqa: N802 - Qt's name
        t = event.type()
        if t == event.Type.MouseButtonPress and event.button() == Qt.MouseButton.LeftButton:
            self._drag = (event.position(), self.azimuth, self.elevation)
            return True
        if t == event.Type.MouseMove and self._drag is not None:
            start, az, el = self._drag
            d = event.position() - start
            self.set_view(az - 0.4 * d.x(), el + 0.4 * d.y())
            return True
        if t == event.Type.MouseButtonRelease and self._drag is not None:
            self._drag = None
            return True
        if t == event.Type.Wheel:
            f = 0.85 if event.angleDelta().y() > 0 else 1 / 0.85
            self.plot.getViewBox().scaleBy(x=f, y=f)   # pyqtgraph's s= wants a pair, not a float
            return True
        return super().eventFilter(obj, event)
