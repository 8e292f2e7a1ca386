"""The 2D map: layers drawn in the projected CRS (metres east/north), pan and zoom, layer toggles."""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
import shapely
from PySide6.QtCore import QEvent, Qt, Signal
from PySide6.QtGui import QBrush, QColor, QPainterPath, QPen, QTransform
from PySide6.QtWidgets import (QCheckBox, QGraphicsPathItem, QHBoxLayout, QLabel, QMenu, QPushButton, QSlider,
                               QToolButton, QVBoxLayout, QWidget)

from ..model import Georeference, GpsFixes, MapLayers, Trajectory
from .settings_dialog import AppSettings
from .palette import CLASS_COLOURS as MAP_COLOURS
from .palette import ON_TOP as MAP_ON_TOP

STYLE = {  # fill, outline (RGBA); the same colours as the KML and QGIS styles
    "coverage": ((200, 200, 200, 90), (150, 150, 150, 255)),
    "unknown": ((90, 90, 90, 150), (60, 60, 60, 255)),
    "navigable": ((60, 200, 60, 140), (20, 120, 20, 255)),
    "obstacles": ((220, 30, 30, 200), (140, 0, 0, 255)),
    "negative": ((140, 0, 140, 200), (80, 0, 80, 255)),
}


def _legend_html() -> str:
    names = {"navigable": "navigable", "obstacles": "obstacle", "negative": "drop-off / pit",
             "unknown": "never observed", "coverage": "seen"}
    rows = "".join(f'<tr><td style="background: rgb{STYLE[k][0][:3]}">&nbsp;&nbsp;&nbsp;&nbsp;</td><td>{v}</td></tr>'
                   for k, v in names.items())
    return f"<table cellspacing='2'>{rows}</table>"


def _placement(g: Georeference) -> QTransform:
    """Local frame -> map, as `g` places it: (x, y) -> (c x - s y + e, s x + c y + n)."""
    c, s = np.cos(np.deg2rad(g.gamma_deg)) * g.scale, np.sin(np.deg2rad(g.gamma_deg)) * g.scale
    return QTransform(c, s, -s, c, g.offset_e_m, g.offset_n_m)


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

    handles_dragged = Signal(object)  # a Georeference: where the drag handles put the survey

    def __init__(self) -> None:
        super().__init__()
        self.georef: Georeference | None = None
        self.units = AppSettings()    # how measures are written; the window gives the user's
        self.handles: dict[str, pg.TargetItem] = {}
        self.plot = pg.PlotWidget(background="w")
        self.plot.setAspectLocked(True)
        self.plot.showGrid(x=True, y=True, alpha=0.2)
        self.plot.setLabel("bottom", "east (m)")
        self.plot.setLabel("left", "north (m)")
        self.plot.setMenuEnabled(False)          # pyqtgraph's raw menu, with an "Export…" that is not navgis's
        self.plot.scene().contextMenu = []
        # a drag starts after one pixel (Qt's default, ~10 px, swallowed small turns of the handles)
        self.plot.scene().setMoveDistance(1)
        self.items: dict[str, object] = {}
        self.toggles: dict[str, QCheckBox] = {}
        row = QHBoxLayout()
        for name in ("basemap", "cloud", "coverage", "unknown", "navigable", "obstacles", "trajectory", "gps"):
            box = QCheckBox(name)
            box.setChecked(True)
            box.toggled.connect(lambda on, n=name: self.set_visible(n, on))
            self.toggles[name] = box
            row.addWidget(box)
        self.opacity = QSlider(Qt.Orientation.Horizontal)
        self.opacity.setRange(0, 100)
        self.opacity.setValue(100)
        self.opacity.setFixedWidth(80)
        self.opacity.setToolTip("The basemap's opacity (saved in the project)")
        self.opacity.valueChanged.connect(lambda v: self._set_item_opacity(v / 100.0))
        row.addWidget(self.opacity)
        row.addStretch(1)
        self.measure_button = QPushButton("Measure")
        self.measure_button.setCheckable(True)
        self.measure_button.setToolTip("Click points on the map: the geodesic distance along them, and the area "
                                       "they enclose from the third on")
        self.measure_button.toggled.connect(lambda on: self.show_measure([]) if not on else None)
        self.width_button = QPushButton("Clear width")
        self.width_button.setToolTip("Click two obstacles: the narrowest gap between them (what has to pass through)")
        self.slope_button = QPushButton("Slope")
        self.slope_button.setToolTip("Click points along a line: the ground's rise and grade along it, from the "
                                     "laser's ground returns (the Inspect panel draws the profile)")
        self.zoom_button = QToolButton()
        self.zoom_button.setText("Zoom to")
        self.zoom_button.setPopupMode(QToolButton.ToolButtonPopupMode.InstantPopup)
        zoom_menu = QMenu(self.zoom_button)
        for name in ("coverage", "navigable", "obstacles", "trajectory", "gps", "basemap", "edits"):
            zoom_menu.addAction("survey" if name == "coverage" else name, lambda n=name: self.zoom_to(n))
        self.zoom_button.setMenu(zoom_menu)
        row.addWidget(self.zoom_button)
        self.tools = (self.measure_button, self.width_button, self.slope_button)
        for b in self.tools:
            b.setCheckable(True)
            b.toggled.connect(lambda on, b=b: self._tool_toggled(b, on))
            row.addWidget(b)
        self.cursor_label = QLabel("")
        # a fixed width: a label that grows with its text would resize the map under a drag
        self.cursor_label.setFixedWidth(self.cursor_label.fontMetrics().horizontalAdvance("0" * 44))
        row.addWidget(self.cursor_label)
        self.plot.scene().sigMouseMoved.connect(self._cursor_moved)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(self.plot, 1)
        lay.addLayout(row)
        # the basemap's attribution, on the map as its terms ask (OpenStreetMap's: visible, in a corner)
        self.attribution = QLabel("", self.plot)
        self.attribution.setStyleSheet("background: rgba(255, 255, 255, 190); color: #333; padding: 1px 4px;")
        self.attribution.setOpenExternalLinks(False)
        self.attribution.hide()
        self.legend = QLabel(_legend_html(), self.plot)   # what the colours mean, as in the exports
        self.legend.setStyleSheet("background: rgba(255, 255, 255, 200); color: #222; padding: 3px;")
        self.north = QLabel("▲ N", self.plot)
        self.north.setStyleSheet("background: rgba(255, 255, 255, 200); color: #222; padding: 2px 4px; font-weight: bold;")
        self.north.setToolTip("The map's up is grid north of its projected CRS")
        self.scale_bar = pg.ScaleBar(size=10.0, suffix="m", offset=(-70, -40), brush=(30, 30, 30), pen=(30, 30, 30))
        self.scale_bar.text.setColor((20, 20, 20))
        self.scale_bar.setParentItem(self.plot.getPlotItem().getViewBox())
        self.plot.getPlotItem().getViewBox().sigRangeChanged.connect(lambda *_: self._rescale_bar())
        self.plot.installEventFilter(self)

    def eventFilter(self, watched, event) -> bool:  # noqa: ANN001, N802 - Qt's name
        if watched is self.plot and event.type() == QEvent.Type.Resize:
            self._place_attribution()
        return super().eventFilter(watched, event)

    def _place_attribution(self) -> None:
        a = self.attribution
        a.adjustSize()
        a.move(self.plot.width() - a.width() - 4, self.plot.height() - a.height() - 4)
        self.legend.adjustSize()
        self.legend.move(60, 8)
        self.north.adjustSize()
        self.north.move(self.plot.width() - self.north.width() - 10, 8)

    def _rescale_bar(self) -> None:
        """A round length (1, 2 or 5 times a power of ten) near a fifth of the view's width."""
        (x0, x1), _ = self.plot.getPlotItem().getViewBox().viewRange()
        target = max((x1 - x0) / 5.0, 1e-3)
        k = 10.0 ** np.floor(np.log10(target))
        size = max(m * k for m in (1, 2, 5) if m * k <= target)
        if size != self.scale_bar.size:
            self.scale_bar.size = size
            self.scale_bar.text.setText(pg.functions.siFormat(size, suffix="m"))
        self.scale_bar.updateBar()

    def _show_north(self, g: Georeference) -> None:
        """Grid north is up; where the projection's meridians lean (UTM away from its central meridian),
        say by how much true north differs."""
        try:
            from pyproj import Proj

            f = Proj(g.projected_crs).get_factors(g.origin_lon_deg, g.origin_lat_deg)
            conv = float(f.meridian_convergence)
        except Exception:  # a CRS pyproj cannot give factors for: grid north only  # noqa: BLE001
            self.north.setText("▲ N")
            return
        self.north.setText(f"▲ N  (true north {conv:+.2f}°)" if abs(conv) >= 0.01 else "▲ N")
        self.north.setToolTip(f"Up is grid north of {g.projected_crs}; true north is {abs(conv):.2f}° "
                              f"{'east' if conv < 0 else 'west'} of it at the survey (meridian convergence)")
        self._place_attribution()

    def set_attribution(self, text: str) -> None:
        self.attribution.setText(text)
        self.attribution.setVisible(bool(text))
        self._place_attribution()
        self.attribution.raise_()

    def _set_item_opacity(self, value: float) -> None:
        item = self.items.get("basemap")
        if item is not None:
            item.setOpacity(value)

    def remove_basemap(self) -> None:
        self._replace("basemap")
        self.basemap = None
        self.set_attribution("")

    def _replace(self, name: str, item=None) -> None:  # noqa: ANN001 - a pyqtgraph item, or None
        """Remove what is drawn under `name`, and draw `item` there instead (if any)."""
        old = self.items.pop(name, None)
        if old is not None:
            self.plot.removeItem(old)
        if item is not None:
            self.plot.addItem(item)
            self.items[name] = item

    def clear(self) -> None:
        """Nothing drawn (a new survey, before it is processed); the basemap stays for the next result."""
        self._generation = getattr(self, "_generation", 0) + 1
        self.plot.clear()
        self.items.clear()
        self._survey_items, self._base, self.handles = [], {}, {}
        self._residual_lines = None
        self.georef = None

    def show_edits(self, edits: list) -> None:  # noqa: ANN001 - HandEditConfig
        """The hand edits, filled as what they make the place, outlined in orange. They are drawn where
        they are on the ground (lon/lat), so an alignment edit moves the survey under them, not them."""
        for item in self.items.pop("edits", []):
            self.plot.removeItem(item)
        if self.georef is None or not edits:
            return
        from ..geometry.georef import from_wgs84

        to_en = from_wgs84(self.georef.projected_crs)
        fills = {"obstacle": STYLE["obstacles"][0], "navigable": STYLE["navigable"][0], "unknown": STYLE["unknown"][0]}
        drawn = []
        for e in edits:
            e_, n_ = to_en.transform(*np.asarray(e.lonlat, dtype=np.float64).T)
            item = QGraphicsPathItem(_path([shapely.Polygon(np.column_stack([e_, n_]))]))
            r, g, b, _ = fills[e.kind]
            item.setBrush(QBrush(QColor(r, g, b, 230)))
            pen = QPen(QColor(255, 140, 0))
            pen.setCosmetic(True)
            pen.setWidthF(2.0)
            item.setPen(pen)
            item.setZValue(60)
            self.plot.addItem(item)
            drawn.append(item)
        self.items["edits"] = drawn

    def show_draft(self, lonlat: list[tuple[float, float]]) -> None:
        """The corners of the area being drawn, joined, as the user clicks them."""
        self._replace("draft")
        if not lonlat or self.georef is None:
            return
        from ..geometry.georef import from_wgs84

        e, n = from_wgs84(self.georef.projected_crs).transform(*np.asarray(lonlat, dtype=np.float64).T)
        item = pg.PlotDataItem(np.append(e, e[0]), np.append(n, n[0]), pen=pg.mkPen(255, 140, 0, width=2,
                               style=pg.QtCore.Qt.PenStyle.DashLine), symbol="o", symbolSize=6, symbolBrush=(255, 140, 0))
        item.setZValue(95)
        self._replace("draft", item)

    def cursor_text(self, east: float, north: float) -> str:
        """Where the cursor is: lon/lat (WGS84) and east/north in the map's CRS."""
        if self.georef is None:
            return f"E {east:.2f}  N {north:.2f} m"
        from ..geometry.georef import to_wgs84

        lon, lat = to_wgs84(self.georef.projected_crs).transform(east, north)
        return f"{lat:.7f}, {lon:.7f}   E {east:.2f}  N {north:.2f} m"

    def _cursor_moved(self, pos) -> None:  # noqa: ANN001 - a QPointF in scene coordinates
        p = self.plot.plotItem.vb.mapSceneToView(pos)
        self.cursor_label.setText(self.cursor_text(p.x(), p.y()))

    def zoom_to(self, name: str) -> bool:
        """Fit the view to a layer (False if it is not drawn)."""
        item = self.items.get(name)
        if item is None:
            return False
        self.plot.getViewBox().autoRange(items=list(getattr(item, "members", [item])), padding=0.05)
        return True

    def _tool_toggled(self, button: QPushButton, on: bool) -> None:
        """One measuring tool at a time; a tool turned off forgets its clicks."""
        if on:
            for b in self.tools:
                if b is not button:
                    b.setChecked(False)
        elif button is self.width_button:
            self.picked = []
            self.draw_path("width", [])
        elif button is self.slope_button:
            self.slope_points = []
            self.draw_path("slope", [])

    def draw_path(self, name: str, en: list[tuple[float, float]], colour=(20, 20, 20), symbols: bool = True) -> None:  # noqa: ANN001
        """A polyline of map points (east, north) drawn above every layer under `name` (none: removed);
        `symbols` marks each point (a measured line's clicks; a survey's path has none)."""
        self._replace(name)
        if en:
            e, n = np.asarray(en, dtype=np.float64).T
            marks = dict(symbol="o", symbolSize=6, symbolBrush=(255, 255, 255)) if symbols else {}
            item = pg.PlotDataItem(e, n, pen=pg.mkPen(*colour, width=2), **marks)
            item.setZValue(96)
            self._replace(name, item)

    def show_measure(self, lonlat: list[tuple[float, float]]) -> str:
        """Draw the measured path and say its geodesic length (and area, closed, from three points)."""
        from ..geometry.measure import geodesic_area_m2, geodesic_length_m

        self._replace("measure")
        self.measured = list(lonlat)
        if not lonlat or self.georef is None:
            return ""
        from ..geometry.georef import from_wgs84

        e, n = from_wgs84(self.georef.projected_crs).transform(*np.asarray(lonlat, dtype=np.float64).T)
        item = pg.PlotDataItem(np.atleast_1d(e), np.atleast_1d(n), pen=pg.mkPen(20, 20, 20, width=2), symbol="s",
                               symbolSize=6, symbolBrush=(255, 255, 255))
        item.setZValue(96)
        self._replace("measure", item)
        text = f"distance {self.units.length(geodesic_length_m(np.asarray(lonlat)))}"
        if len(lonlat) >= 3:
            text += f", area {self.units.area(geodesic_area_m2(np.asarray(lonlat)))} (closed)"
        return text

    def show_pick(self, en: tuple[float, float] | None) -> None:
        """A marker where the first click of a control-point pair fell (None: no pair pending)."""
        self._replace("pick")
        if en is not None:
            item = pg.ScatterPlotItem([en[0]], [en[1]], size=14, symbol="x", pen=pg.mkPen(0, 90, 200, width=2),
                                      brush=pg.mkBrush(0, 90, 200))
            item.setZValue(90)
            self._replace("pick", item)

    def show_control_points(self, points: list) -> None:  # noqa: ANN001 - ControlPointConfig
        """Each control point twice: where it is in the survey (moves with it) and where it belongs
        (fixed on the map), joined by a line: the residual drawn."""
        for name in ("cp_survey", "cp_target", "cp_lines"):
            old = self.items.pop(name, None)
            if old is not None:
                self.plot.removeItem(old)
                if old in getattr(self, "_survey_items", []):
                    self._survey_items.remove(old)
        if not points or self.georef is None:
            return
        from ..geometry.georef import from_wgs84, local_to_projected

        local = np.array([[p.x_m, p.y_m] for p in points])
        e, n = from_wgs84(self.georef.projected_crs).transform([p.lon_deg for p in points], [p.lat_deg for p in points])
        target = np.column_stack([e, n])
        here = local_to_projected(local, self.georef)
        survey = pg.ScatterPlotItem(local[:, 0], local[:, 1], size=12, symbol="+", pen=pg.mkPen(0, 90, 200, width=2))
        fixed = pg.ScatterPlotItem(target[:, 0], target[:, 1], size=12, symbol="x", pen=pg.mkPen(200, 0, 120, width=2))
        lines = pg.PlotDataItem(np.column_stack([here[:, 0], target[:, 0]]).ravel(),
                                np.column_stack([here[:, 1], target[:, 1]]).ravel(), connect="pairs",
                                pen=pg.mkPen(200, 0, 120, width=1))
        for name, item in (("cp_survey", survey), ("cp_target", fixed), ("cp_lines", lines)):
            item.setZValue(80)
            self.plot.addItem(item)
            self.items[name] = item
        self._survey_items.append(survey)
        self.set_georef(self.georef, preview=True)

    def set_visible(self, name: str, on: bool) -> None:
        item = self.items.get(name)
        if item is not None:
            item.setVisible(on)

    def set_basemap(self, bm, projected_crs: str) -> None:  # noqa: ANN001 - a geometry.basemap.Basemap
        """Draw `bm` under the survey, placed by the affine map of its corners into the view's CRS."""
        from ..geometry.basemap import corners_in

        old = self.items.pop("basemap", None)
        if old is not None:
            self.plot.removeItem(old)
        self.basemap, self.basemap_crs = bm, projected_crs
        rows, cols = bm.rgba.shape[:2]
        p0, p1, p2 = corners_in(bm, projected_crs)
        item = pg.ImageItem(bm.rgba, axisOrder="row-major")
        item.setTransform(QTransform((p1[0] - p0[0]) / cols, (p1[1] - p0[1]) / cols,
                                     (p2[0] - p0[0]) / rows, (p2[1] - p0[1]) / rows, p0[0], p0[1]))
        item.setZValue(-100)
        item.setOpacity(self.opacity.value() / 100.0)
        self.plot.addItem(item)
        self.items["basemap"] = item
        self.set_attribution(getattr(bm, "attribution", ""))
        self.set_visible("basemap", self.toggles["basemap"].isChecked())

    def show_result(self, layers: MapLayers, trajectory: Trajectory, gps: GpsFixes, g: Georeference,
                    cloud=None, labels=None, lever_arm_m: np.ndarray | None = None,  # noqa: ANN001
                    prepared: dict | None = None, defer_points: bool = False) -> None:
        """`prepared` (worker.prepare_drawing, made off the UI thread) holds the cloud's picture and the
        fixes in the map's CRS; without it they are made here."""
        prepared = prepared if prepared and prepared.get("projected_crs") == g.projected_crs else {}
        self.plot.clear()
        self.items.clear()
        self._residual_lines = None
        self._base: dict[object, QTransform] = {}  # an item's own placement in the local frame, before the georeference
        if getattr(self, "basemap", None) is not None:
            self.set_basemap(self.basemap, g.projected_crs)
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
        self._extent = layers.coverage.bounds if not layers.coverage.is_empty else (-1.0, -1.0, 1.0, 1.0)
        self.handles.clear()  # plot.clear() removed them
        self.set_georef(g)
        self.plot.autoRange()
        self._generation = getattr(self, "_generation", 0) + 1
        args = (self._generation, trajectory, gps, cloud, labels, lever_arm_m, prepared)
        if defer_points:
            # the points in the next turn of the event loop: the window paints the polygons in between,
            # and neither half keeps the UI thread 100 ms
            self.pending_points = True
            from PySide6.QtCore import QTimer

            QTimer.singleShot(30, lambda: self._show_points(*args))
        else:
            self._show_points(*args)

    def _show_points(self, generation: int, trajectory: Trajectory, gps: GpsFixes, cloud, labels,  # noqa: ANN001
                     lever_arm_m: np.ndarray | None, prepared: dict) -> None:
        """The cloud's picture, the track and the GPS fixes with their residuals, placed where the
        survey is now (an alignment edit may have come between the two halves)."""
        if generation != self._generation:  # a newer result was drawn meanwhile, with its own points
            return
        self.pending_points = False
        g = self.georef
        cloud_image = prepared.get("cloud_image")
        if cloud is not None and labels is not None and len(cloud):
            # the cloud from above, by class, obstacles drawn over the ground they stand on

            if cloud_image is None:
                from .point_image import map_cloud_image

                cloud_image = map_cloud_image(cloud.xyz_m, labels.labels, MAP_COLOURS, MAP_ON_TOP)
            im = cloud_image
            item = pg.ImageItem(im.rgba, axisOrder="row-major", levels=(0, 255))
            self._base[item] = QTransform(im.cell, 0, 0, im.cell, im.x0, im.y0)
            item.setZValue(-50)
            self.plot.addItem(item)
            self.items["cloud"] = item
            self.cloud_image = im
            self._survey_items.append(item)
        if len(trajectory):
            xy = trajectory.xyz_m[:, :2]
            # the track coloured by quality: red where the pose is poorly constrained, blue where good
            # in ten steps of quality: pyqtgraph renders a symbol per distinct brush (1,000 of them took 0.1 s)
            q = np.round(np.clip(np.nan_to_num(trajectory.quality[::4]), 0, 1) * 10).astype(np.int64)
            table = [pg.mkBrush(int(25.5 * (10 - v)), 60, int(25.5 * v), 220) for v in range(11)]
            brushes = [table[v] for v in q]
            self.items["trajectory"] = pg.ScatterPlotItem(xy[::4, 0], xy[::4, 1], size=3, pen=None, brush=brushes)
            self.plot.addItem(self.items["trajectory"])
            self._survey_items.append(self.items["trajectory"])
        if len(gps):
            from ..geometry.georef import from_wgs84

            e, n = prepared.get("gps_en") or from_wgs84(g.projected_crs).transform(gps.lon_deg, gps.lat_deg)
            fixes = pg.ScatterPlotItem(e, n, size=6, pen=pg.mkPen(60, 60, 60), brush=pg.mkBrush(240, 190, 0))
            self.plot.addItem(fixes)
            members = [fixes]
            if lever_arm_m is not None and len(trajectory) >= 2:
                # each fix's residual: a line to where the trajectory puts the antenna at that time
                inside = (gps.stamp_ns >= trajectory.stamp_ns[0]) & (gps.stamp_ns <= trajectory.stamp_ns[-1])
                if inside.any():
                    from ..geometry.georef import local_to_projected

                    pos, rpy = trajectory.interpolate(gps.stamp_ns[inside])
                    c, s_ = np.cos(rpy[:, 2]), np.sin(rpy[:, 2])
                    ant = pos[:, :2] + np.column_stack([c * lever_arm_m[0] - s_ * lever_arm_m[1],
                                                        s_ * lever_arm_m[0] + c * lever_arm_m[1]])
                    self._residual_ends = (np.column_stack([np.asarray(e)[inside], np.asarray(n)[inside]]), ant)
                    self._residual_lines = pg.PlotDataItem(pen=pg.mkPen(200, 140, 0, width=1), connect="pairs")
                    self.plot.addItem(self._residual_lines)
                    members.append(self._residual_lines)
                    self._draw_residuals(g)
            self.items["gps"] = _Group(members)
        self.set_georef(g)
        for name, box in self.toggles.items():
            self.set_visible(name, box.isChecked())

    def set_georef(self, g: Georeference, preview: bool = False) -> None:
        """Place the survey's layers by `g`: only their transform changes, so a preview is instant."""
        if not preview:
            self._show_north(g)
        t = _placement(g)
        base = getattr(self, "_base", {})
        for item in getattr(self, "_survey_items", []):
            item.setTransform(base[item] * t if item in base else t)  # Qt: a * b applies a, then b
        if not preview:
            self.georef = g
            self._place_handles(g)
        self._draw_residuals(g)

    def _draw_residuals(self, g: Georeference) -> None:
        """Fix -> where the georeferenced trajectory puts the antenna: follows the alignment live."""
        if getattr(self, "_residual_lines", None) is None:
            return
        from ..geometry.georef import local_to_projected

        fix_en, ant_local = self._residual_ends
        pred = local_to_projected(ant_local, g)
        self._residual_lines.setData(np.column_stack([fix_en[:, 0], pred[:, 0]]).ravel(),
                                     np.column_stack([fix_en[:, 1], pred[:, 1]]).ravel())
        self.gps_residuals_m = np.hypot(*(pred - fix_en).T)

    def drag_only(self, name: str, extent: tuple[float, float, float, float]) -> bool:
        """The handles move and turn only what is drawn under `name` (in map coordinates, as the map's
        georeference places it): a campus's survey aligned by hand. `extent`: its bounds in the map's
        local frame, where the handles sit. False when nothing is drawn there."""
        item = self.items.get(name)
        if item is None or self.georef is None:
            return False
        self._base[item] = _placement(self.georef).inverted()[0]   # drawn where it is: its placement undone, the map's applied
        self._survey_items = [item]
        self._extent = extent
        self.set_georef(self.georef)
        for h in self.handles.values():
            h.setVisible(True)
        return True

    # -- drag handles: a cross moves the survey, a circle turns it about the cross -----------------
    def _local_anchor(self) -> tuple[np.ndarray, float]:
        """The cross (the survey's middle) and the circle's distance from it: far (40 % of the survey's
        larger side), so a pixel of drag is a fraction of a degree."""
        x0, y0, x1, y1 = self._extent
        return np.array([(x0 + x1) / 2, (y0 + y1) / 2]), max(3.0, 0.4 * max(x1 - x0, y1 - y0))

    def pivot_local(self) -> tuple[float, float]:
        """What the rotate handle turns the survey about (the cross), in the local frame."""
        if not hasattr(self, "_extent"):
            return (0.0, 0.0)
        c = self._local_anchor()[0]
        return float(c[0]), float(c[1])

    def _place_handles(self, g: Georeference) -> None:
        if not hasattr(self, "_extent"):
            return
        from ..geometry.georef import local_to_projected

        centre, radius = self._local_anchor()
        pts = local_to_projected(np.array([centre, centre + [radius, 0.0]]), g)
        if not self.handles:
            for name, symbol in (("move", "+"), ("rotate", "o")):
                h = pg.TargetItem(pos=(0, 0), size=16, symbol=symbol, movable=True, pen=pg.mkPen(0, 90, 200, width=2),
                                  brush=pg.mkBrush(0, 90, 200, 110))  # filled: a hollow circle is grabbed only on its rim
                h.setZValue(100)
                h.sigPositionChanged.connect(lambda *_: self._dragging())
                h.sigPositionChangeFinished.connect(lambda *_: self._dropped())
                self.handles[name] = h
        for name, xy in zip(("move", "rotate"), pts):
            h = self.handles[name]
            if h.scene() is None:
                self.plot.addItem(h)
            h.blockSignals(True)
            h.setPos(float(xy[0]), float(xy[1]))
            h.blockSignals(False)

    def dragged_georef(self) -> Georeference | None:
        """The georeference the handles' current positions mean (None before a result)."""
        from dataclasses import replace

        from ..geometry.georef import local_to_projected

        if self.georef is None or not self.handles:
            return None
        g = self.georef
        centre, radius = self._local_anchor()
        old_c, old_r = local_to_projected(np.array([centre, centre + [radius, 0.0]]), g)
        new_c = np.array(self.handles["move"].pos())
        new_r = np.array(self.handles["rotate"].pos())
        moved = new_c - old_c
        if np.hypot(*moved) > 1e-9:  # the cross was dragged: the survey moves, the circle with it
            return replace(g, offset_e_m=g.offset_e_m + moved[0], offset_n_m=g.offset_n_m + moved[1],
                           method="manual: aligned in the app", rmse_m=None, gamma_sigma_deg=None, position_sigma_m=None)
        a0 = np.arctan2(*(old_r - old_c)[::-1])
        a1 = np.arctan2(*(new_r - old_c)[::-1])
        d = a1 - a0
        c, s = np.cos(d), np.sin(d)
        t = np.array([g.offset_e_m, g.offset_n_m]) - old_c
        t = np.array([c * t[0] - s * t[1], s * t[0] + c * t[1]]) + old_c
        return replace(g, gamma_deg=g.gamma_deg + np.rad2deg(d), offset_e_m=float(t[0]), offset_n_m=float(t[1]),
                       method="manual: aligned in the app", rmse_m=None, gamma_sigma_deg=None, position_sigma_m=None)

    def _dragging(self) -> None:
        g = self.dragged_georef()
        if g is not None:
            self.set_georef(g, preview=True)

    def _dropped(self) -> None:
        g = self.dragged_georef()
        if g is not None:
            self.handles_dragged.emit(g)


class _Group:
    """Several items toggled together (positive and negative obstacles)."""

    def __init__(self, items: list) -> None:
        self.members = items

    def setVisible(self, on: bool) -> None:  # noqa: N802 - Qt's name
        for m in self.members:
            m.setVisible(on)

    def isVisible(self) -> bool:  # noqa: N802
        return all(m.isVisible() for m in self.members)
