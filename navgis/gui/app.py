"""Main window: open a survey, process it with progress and cancel, look at the map, export."""

from __future__ import annotations

import sys
from dataclasses import replace
from queue import Empty
from pathlib import Path

import numpy as np

from PySide6.QtCore import QSettings, Qt, QTimer
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import (QApplication, QDockWidget, QFileDialog, QHBoxLayout, QLabel, QMainWindow, QMessageBox,
                               QProgressBar, QPushButton, QTabWidget, QVBoxLayout, QWidget)

from .. import pipeline
from ..config import BasemapConfig, NavgisConfig
from ..errors import NavgisError
from .alignment import AlignmentPanel
from .basemap_dialog import ServiceDialog
from .basemap_fetch import BasemapFetch
from .settings_dialog import AppSettings, SettingsDialog
from .capture_panel import CapturePanel
from .calibration_panel import CalibrationPanel
from .campus_panel import CampusPanel
from .edits_panel import EditsPanel
from .inspect_panel import InspectPanel
from .map_view import MapView
from .view3d import View3D
from .parameters import ParametersPanel
from .worker import PipelineRun


RECENT_MAX = 8
# Every format `navgis export` writes, so that the app can write what the CLI does.
EXPORT_FILTER = ("GeoPackage (*.gpkg);;KMZ, Google Earth (*.kmz);;KML (*.kml);;GeoJSON (*.geojson);;"
                 "GeoTIFF terrain raster (*.tif);;LAZ classified cloud (*.laz);;Map picture (*.png)")


def _to_lonlat(crs: str, east: float, north: float) -> tuple[float, float]:
    from ..geometry.georef import to_wgs84

    lon, lat = to_wgs84(crs).transform(east, north)
    return float(lon), float(lat)


def _same_basemap(a: BasemapConfig | None, b: BasemapConfig | None) -> bool:
    """The same picture (the opacity is only how it is drawn)."""
    return a is not None and b is not None and a.model_copy(update={"opacity": 1.0}) == b.model_copy(update={"opacity": 1.0})


def _profile_text(p, units: AppSettings) -> str:  # noqa: ANN001 - a geometry.inspect.SlopeProfile
    if not np.isfinite(p.rise_m):
        return f"slope: along {units.length(p.length_m)} the lasers saw too little ground"
    mean = p.rise_m / p.length_m * 100 if p.length_m else float("nan")
    steep = f", steepest {p.max_grade * 100:+.1f} % over {units.length(p.window_m)}" if np.isfinite(p.max_grade) else ""
    rise = ("+" if p.rise_m >= 0 else "-") + units.length(abs(p.rise_m))
    return (f"slope: along {units.length(p.length_m)} the ground rises {rise} (mean grade {mean:+.1f} %){steep}; "
            f"ground seen on {p.seen_fraction * 100:.0f} % of it")


def _fitting_size(width: int, height: int) -> tuple[int, int]:
    """The preferred size, shrunk to the screen it opens on (a 1366x768 laptop: every tab and the
    status line on screen), leaving room for the window manager's frame and panels."""
    screen = QApplication.primaryScreen()
    if screen is None:
        return width, height
    avail = screen.availableGeometry()
    return min(width, int(avail.width() * 0.95)), min(height, int(avail.height() * 0.9))


class MainWindow(QMainWindow):
    def __init__(self, config: NavgisConfig | None = None) -> None:
        super().__init__()
        self.setWindowTitle("navgis")
        self.resize(*_fitting_size(1100, 800))
        self.app_settings = AppSettings.read(self._settings())
        if config is None:   # a survey opened without a project exports in the user's default CRS
            config = NavgisConfig()
            if self.app_settings.default_crs != config.export.crs:
                config = config.model_copy(update={"export": config.export.model_copy(
                    update={"crs": self.app_settings.default_crs})})
        self._config = config
        self.survey = None
        self.result = None
        self.survey_path: Path | None = None
        self.stages_seen: list[str] = []  # the stages the last run reported, in order
        self._run: PipelineRun | None = None
        self._poll = QTimer(self)
        self._poll.setInterval(40)
        self._poll.timeout.connect(self._drain)
        self._basemap_job: BasemapFetch | None = None
        self._basemap_drawn: BasemapConfig | None = None   # what is on the map now
        self._basemap_poll = QTimer(self)
        self._basemap_poll.setInterval(40)
        self._basemap_poll.timeout.connect(self._drain_basemap)

        self.map_view = MapView()
        self.status = QLabel("Open a survey (File > Open) to begin.")
        self.progress = QProgressBar()
        self.progress.setRange(0, 100)
        self.process_button = QPushButton("Process")
        self.cancel_button = QPushButton("Cancel")
        self.export_button = QPushButton("Export…")
        self.process_button.clicked.connect(self.process)
        self.cancel_button.clicked.connect(self.cancel)
        self.export_button.clicked.connect(self._export_dialog)
        for b in (self.process_button, self.cancel_button, self.export_button):
            b.setEnabled(False)
        row = QHBoxLayout()
        for w in (self.process_button, self.cancel_button, self.progress, self.export_button):
            row.addWidget(w)
        self.view3d = View3D()
        self.views = QTabWidget()
        self.views.addTab(self.map_view, "Map")
        self.views.addTab(self.view3d, "3D")
        self._3d_drawn = False
        self.views.currentChanged.connect(lambda _: self._draw_3d_if_shown())
        box = QVBoxLayout()
        box.addWidget(self.views, 1)
        box.addLayout(row)
        box.addWidget(self.status)
        central = QWidget()
        central.setLayout(box)
        self.setCentralWidget(central)
        self.parameters = ParametersPanel(self.config)
        self.parameters.changed.connect(self._on_parameters)
        dock = QDockWidget("Parameters", self)
        dock.setWidget(self.parameters)
        self.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, dock)
        self.alignment = AlignmentPanel()
        self.alignment.changed.connect(self._on_alignment)
        self.alignment.auto_requested.connect(self.auto_align)
        self.map_view.handles_dragged.connect(self._on_handles)  # a drag is one undoable edit
        align_dock = QDockWidget("Alignment", self)
        align_dock.setWidget(self.alignment)
        self.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, align_dock)
        self.edits = EditsPanel()
        self.edits.changed.connect(self._on_edits)
        self.edits.drawing_changed.connect(self._on_drawing)
        self.edits.set_edits([e.model_dump() for e in self.config.edits.polygons])
        edits_dock = QDockWidget("Edits", self)
        edits_dock.setWidget(self.edits)
        self.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, edits_dock)
        self.capture = CapturePanel()
        self.capture.recorded.connect(lambda path: self.open_survey(path))
        self.capture.failed.connect(self.show_error)
        capture_dock = QDockWidget("Capture", self)
        capture_dock.setWidget(self.capture)
        self.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, capture_dock)
        self.calibration = CalibrationPanel()
        self.calibration.requested.connect(self.calibrate)
        self.calibration.changed.connect(self._on_calibration)
        self._set_calibration_current()
        calibration_dock = QDockWidget("Calibration", self)
        calibration_dock.setWidget(self.calibration)
        self.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, calibration_dock)
        self.inspect = InspectPanel()
        inspect_dock = QDockWidget("Inspect", self)
        inspect_dock.setWidget(self.inspect)
        self.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, inspect_dock)
        self.campus_panel = CampusPanel()
        self.campus_panel.visibility_changed.connect(lambda name, on: self.map_view.set_visible(f"survey:{name}", on))
        self.campus_panel.add_requested.connect(self.add_campus_survey)
        self.campus_panel.rebuild_requested.connect(lambda: self.build_campus(rebuild=True))
        self.campus_panel.align_toggled.connect(self.align_campus_survey)
        self.campus_panel.unalign_requested.connect(lambda name: self.place_campus_survey(name, None))
        self._campus_drag = None     # while a campus survey is aligned by hand: where the drag put the campus
        self.campus_panel.point_button.toggled.connect(lambda _: self._drop_pick())
        campus_dock = QDockWidget("Campus", self)
        campus_dock.setWidget(self.campus_panel)
        self.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, campus_dock)
        self.campus = None           # a campus project's fused map (navgis.campus.Campus), when one is open
        self.campus_path: Path | None = None
        self.tabifyDockWidget(align_dock, campus_dock)
        self.tabifyDockWidget(align_dock, edits_dock)
        self.tabifyDockWidget(align_dock, capture_dock)
        self.tabifyDockWidget(align_dock, calibration_dock)
        self.tabifyDockWidget(align_dock, inspect_dock)
        align_dock.raise_()
        self.project_path: Path | None = None
        self._pick = None
        self._absolute_z = None   # the cloud's heights above the start (the worker's "heights" message)
        self.map_view.plot.scene().sigMouseClicked.connect(self._on_scene_click)
        menu = self.menuBar().addMenu("&File")
        for text, slot in (("&Open survey…", self._open_dialog), ("Open &project…", self._open_project_dialog),
                           ("&Save project as…", self._save_project_dialog), ("Open &basemap…", self._basemap_dialog)):
            action = QAction(text, self)
            action.triggered.connect(slot)
            menu.addAction(action)
        self.recent_menu = menu.addMenu("Open &recent")
        basemaps = self.menuBar().addMenu("&Basemap")
        from ..geometry.map_services import PRESETS

        for name, preset in PRESETS.items():
            action = QAction(name, self)
            action.triggered.connect(lambda _=False, p=preset: self.set_basemap(
                p.model_copy(update={"opacity": self.config.basemap.opacity})))
            basemaps.addAction(action)
        for text, slot in (("Add &service…", self._service_dialog), ("Open &file…", self._basemap_dialog),
                           ("&Remove basemap", lambda: self.set_basemap(BasemapConfig()))):
            action = QAction(text, self)
            action.triggered.connect(slot)
            basemaps.addAction(action)
        self.map_view.opacity.valueChanged.connect(self._on_basemap_opacity)
        self._refresh_recent()
        edit = self.menuBar().addMenu("&Edit")  # Ctrl+Z / Ctrl+Shift+Z undo and redo the alignment edits
        self.undo_action = self.alignment.stack.createUndoAction(self, "&Undo alignment")
        self.undo_action.setShortcut(QKeySequence.StandardKey.Undo)
        self.redo_action = self.alignment.stack.createRedoAction(self, "&Redo alignment")
        self.redo_action.setShortcut(QKeySequence.StandardKey.Redo)
        edit.addAction(self.undo_action)
        edit.addAction(self.redo_action)
        edit.addSeparator()
        settings_action = QAction("&Settings…", self)
        settings_action.triggered.connect(self._settings_dialog)
        edit.addAction(settings_action)
        self.map_view.units = self.app_settings

    @property
    def config(self) -> NavgisConfig:
        """The single source of truth: every panel shows it and every edit goes through here."""
        return self._config

    @config.setter
    def config(self, value: NavgisConfig) -> None:
        self._config = value
        if hasattr(self, "parameters") and self.parameters.current() != value:
            self.parameters.set_config(value)   # a control point or an alignment edit: the panel follows

    # -- actions -------------------------------------------------------------------------
    def open_survey(self, path: Path, _keep_georef: bool = False) -> bool:
        """Make `path` the current survey; another survey than the last starts from a clean map and
        the default georeference (a project's own is kept: open_project passes _keep_georef)."""
        path = Path(path)
        if not path.is_file():
            self.show_error(f"{path}: no such survey file")
            return False
        if self.survey_path is not None and path.resolve() != self.survey_path.resolve() and not _keep_georef:
            # another survey: the last one's map, origin, alignment and control points are not its own
            g0 = NavgisConfig().georef
            geo = self.config.georef.model_copy(update={k: getattr(g0, k) for k in (
                "method", "origin_lat_deg", "origin_lon_deg", "gamma_deg", "offset_e_m", "offset_n_m", "control_points")})
            self.config = self.config.model_copy(update={"georef": geo})
            self.map_view.clear()
            self.view3d.clear()
            self.alignment.stack.clear()
            self.alignment.setEnabled(False)
            self._show_control_points()
            if self.config.basemap.kind not in ("none", "file"):
                self._basemap_drawn = None  # a web basemap is fetched again for where this survey is
        self.survey_path = path
        self.survey = self.result = None
        self.campus = self.campus_path = None     # one survey now, not a campus
        self.campus_panel.end_align()
        self._set_calibration_current()
        self.add_recent(path)
        self.status.setText(f"survey: {path}")
        self.process_button.setEnabled(True)
        self.stages_seen: list[str] = []
        self.export_button.setEnabled(False)
        return True

    def open_project(self, path: Path) -> bool:
        """Load a project (survey + config); a bad one leaves the open project as it was."""
        from ..project import is_campus_project, load_project

        try:
            if is_campus_project(path):
                return self.open_campus(Path(path))
            proj = load_project(path)
        except NavgisError as err:
            self.show_error(str(err))
            return False
        self.config = proj.config
        self.project_path = Path(path)
        self.open_survey(proj.survey, _keep_georef=True)
        self.edits.set_edits([e.model_dump() for e in proj.config.edits.polygons])
        self._set_calibration_current()
        self._show_control_points()
        self.add_recent(Path(path))
        self.status.setText(f"project: {path} (survey {proj.survey})")
        self.process()  # a project is a map to look at: it is processed as it opens, and Export follows
        return True

    def open_campus(self, path: Path) -> bool:
        """A campus project: its surveys built (from its store where it can) and fused, in the worker."""
        from ..project import load_campus_project

        try:
            proj = load_campus_project(path)
        except NavgisError as err:
            self.show_error(str(err))
            return False
        self.config = proj.config
        self.project_path = self.campus_path = Path(path)
        self.survey_path, self.survey, self.result, self.campus = None, None, None, None
        self.map_view.clear()
        self.add_recent(Path(path))
        self.status.setText(f"campus project: {path} ({len(proj.surveys)} surveys)")
        self.build_campus()
        return True

    def build_campus(self, rebuild: bool = False) -> None:
        """Build the open campus as `navgis export --project` does; `rebuild` places every survey again."""
        if self.campus_path is None or self._run is not None:
            return
        self.campus_panel.end_align()
        self._run = PipelineRun(self.campus_path, None, campus=True, rebuild=rebuild)
        self.stages_seen = []
        self.process_button.setEnabled(False)
        self.cancel_button.setEnabled(True)
        self._run.start()
        self._poll.start()

    def add_campus_survey(self, survey: Path) -> None:
        """Add a recording to the open campus project and build again: only it is processed."""
        if self.campus_path is None:
            return
        from ..project import add_campus_survey

        try:
            add_campus_survey(self.campus_path, survey)
        except NavgisError as err:
            self.show_error(str(err))
            return
        self.status.setText(f"added {survey.name} to {self.campus_path.name}")
        self.build_campus()

    def _on_handles(self, g) -> None:  # noqa: ANN001 - a Georeference
        if self.campus_panel.aligning:
            # applied when the drag ends; drawn now, so that the next drag starts from here
            self._campus_drag = g
            self.map_view.set_georef(g)
        else:
            self.alignment.propose(g)

    def align_campus_survey(self, name: str, on: bool) -> None:
        """On: the handles drag survey `name`'s path alone over the others and the basemap. Off: where it
        was dragged becomes its hand placement in the project, and the campus is built again (its runs
        from the store: only the placement changes)."""
        if self.campus is None:
            return
        if on:
            from ..geometry.georef import projected_to_local

            en = np.asarray(self._campus_paths["paths"].get(name, []), dtype=np.float64).reshape(-1, 2)
            xy = projected_to_local(en, self.campus.georef) if len(en) else en
            self._campus_drag = None
            if len(xy) < 2 or not self.map_view.drag_only(f"survey:{name}", (*xy.min(axis=0), *xy.max(axis=0))):
                self.show_error(f"{name}: no path drawn to drag")
                self.campus_panel.end_align()
                return
            self.map_view.set_visible(f"survey:{name}", True)
            self.status.setText(f"aligning {name} by hand: drag the cross to move it, the circle to turn it; "
                                "press Align by hand again to place it there")
            return
        dragged, self._campus_drag = self._campus_drag, None
        if dragged is None:      # nothing moved: the map as it was
            self._on_campus(self.campus, self._campus_paths)
            return
        from ..campus_align import dragged_placement

        p = next(p for p in self.campus.surveys if p.name == name)
        try:
            g = dragged_placement(p.run.trajectory.xyz_m[::10, :2], p.georef, self.campus.georef, dragged)
        except NavgisError as err:
            self.show_error(str(err))
            self._on_campus(self.campus, self._campus_paths)
            return
        self.place_campus_survey(name, g)

    def place_campus_survey(self, name: str, g) -> None:  # noqa: ANN001 - a Georeference, or None
        """Survey `name` placed at `g` by hand in the project (None: as the campus places it), then rebuilt."""
        if self.campus_path is None or not name:
            return
        from ..campus_align import set_hand_placement

        try:
            set_hand_placement(self.campus_path, name, g)
        except NavgisError as err:
            self.show_error(str(err))
            return
        self.status.setText(f"{name}: placed by hand (γ {g.gamma_deg:.2f}°)" if g is not None else
                            f"{name}: placed by registration and GPS again")
        self.build_campus()

    def _drop_pick(self) -> None:
        """A control point's first click forgotten (its mode pressed again, or the map rebuilt)."""
        self._pick = None
        self.map_view.show_pick(None)

    def _campus_point_click(self, east: float, north: float) -> None:
        """Campus control-point mode: the first click is a place on the selected survey, the second where
        it belongs; the pair joins the campus's control points and the campus is built again."""
        from ..geometry.georef import lonlat_to_local

        lon, lat = _to_lonlat(self.campus.georef.projected_crs, east, north)
        if self._pick is None:
            name = self.campus_panel.selected()
            p = next((p for p in self.campus.surveys if p.name == name), None)
            if p is None:
                self.status.setText("select the survey the place is on, then click it")
                return
            x, y = lonlat_to_local(np.array([[lon, lat]]), p.georef)[0]
            self._pick = (name, float(x), float(y))
            self.map_view.show_pick((east, north))
            self.status.setText(f"a place on {name} at {x:.2f}, {y:.2f} m: now click where it belongs")
            return
        (name, x, y), self._pick = self._pick, None
        self.map_view.show_pick(None)
        from ..campus_align import add_campus_point

        try:
            point = add_campus_point(self.campus_path, name, x, y, float(lon), float(lat))
        except NavgisError as err:
            self.show_error(str(err))
            return
        self.status.setText(f"control {point} on {name} added; the campus is placed by it")
        self.build_campus()

    def _on_campus(self, campus, paths: dict) -> None:  # noqa: ANN001 - a navgis.campus.Campus; worker.campus_paths
        from ..campus import colour
        from ..model import GpsFixes, Trajectory

        self.campus, self._campus_paths = campus, paths
        self.campus_panel.end_align()
        none = Trajectory(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), "none")
        self.map_view.show_result(campus.fused.layers, none, GpsFixes.empty(), campus.georef)
        for handle in self.map_view.handles.values():   # the campus is placed by its surveys, not dragged as one
            handle.setVisible(False)
        shown = self.campus_panel.shown()
        for k, p in enumerate(campus.surveys):
            rgb = tuple(int(colour(k)[i:i + 2], 16) for i in (1, 3, 5))
            self.map_view.draw_path(f"survey:{p.name}", paths["paths"].get(p.name, []), rgb, symbols=False)
            self.map_view.set_visible(f"survey:{p.name}", shown.get(p.name, True))
        for k, (change, ring) in enumerate(paths["changes"]):   # gold: appeared; cyan: disappeared
            self.map_view.draw_path(f"change:{k}", ring, (255, 176, 0) if change == "appeared" else (0, 188, 212),
                                    symbols=False)
        self.map_view.zoom_to("coverage")
        self.campus_panel.set_campus(campus, self.campus_path)
        for name, on in shown.items():
            self.campus_panel.set_shown(name, on)
        self.progress.setValue(100)
        for w in campus.warnings:
            self.status.setText(f"warning: {w}")
        self.status.setText(f"campus: {len(campus.surveys)} surveys, {len(campus.fused.layers.obstacles)} obstacles, "
                            f"{len(campus.fused.changes)} changes ({len(campus.processed)} surveys processed, "
                            f"{len(campus.rebuilt)} tiles fused)")
        self.export_button.setEnabled(True)

    def save_project(self, path: Path) -> Path | None:
        """What `navgis export --project` reads: the survey and the configuration in force."""
        from ..project import save_project

        if self.survey_path is None:
            self.show_error("nothing to save: open a survey first")
            return None
        try:
            written = save_project(path, self.survey_path, self.config)
        except NavgisError as err:
            self.show_error(str(err))
            return None
        self.project_path = written
        self.status.setText(f"saved {written}")
        return written

    def open_basemap(self, path: Path) -> bool:
        """Draw a georeferenced raster or a tile source under the survey; a bad one changes nothing."""
        cfg = self.config.basemap
        return self.set_basemap(BasemapConfig(kind="file", source=str(Path(path)), opacity=cfg.opacity))

    def set_basemap(self, cfg: BasemapConfig) -> bool:
        """Make `cfg` the basemap. The config records it (a saved project reopens with it) once it is
        drawn; a web service is fetched off the UI thread (False if it cannot start), and one that fails
        leaves the map and the config as they were."""
        if cfg.kind == "none":
            self.map_view.remove_basemap()
            self._basemap_drawn = None
            self._set_config_basemap(cfg)
            self.status.setText("basemap removed")
            return True
        if cfg.kind == "file":
            return self._open_basemap_file(cfg)
        extent = self._basemap_extent()
        if extent is None:
            self._set_config_basemap(cfg)  # fetched when the survey is processed: its extent is known then
            self.status.setText(f"basemap {cfg.name or cfg.source}: drawn when the survey is processed")
            return True
        if self._basemap_job is not None:
            self.status.setText("a basemap is still being fetched")
            return False
        self._basemap_job = BasemapFetch(cfg, extent, self._tile_cache())
        self._basemap_job.start()
        self._basemap_poll.start()
        self.status.setText(f"basemap {cfg.name or cfg.source}: fetching…")
        return True

    def _open_basemap_file(self, cfg: BasemapConfig) -> bool:
        from ..geometry.basemap import load_basemap

        try:
            bm = load_basemap(cfg.source, self._basemap_extent(margin=False))
        except NavgisError as err:
            self.show_error(str(err))
            return False
        self._draw_basemap(bm, cfg)
        return True

    def _draw_basemap(self, bm, cfg: BasemapConfig) -> None:  # noqa: ANN001 - a geometry.basemap.Basemap
        bm = replace(bm, attribution=bm.attribution or cfg.attribution)
        self.map_view.opacity.blockSignals(True)
        self.map_view.opacity.setValue(round(cfg.opacity * 100))
        self.map_view.opacity.blockSignals(False)
        if self.result is not None:
            self.map_view.set_basemap(bm, self.result.georef.projected_crs)
        else:
            self.map_view.basemap = bm  # drawn when the survey is processed, in its CRS
        self._basemap_drawn = cfg
        self._set_config_basemap(cfg)
        self.status.setText(f"basemap: {bm.source}" + (f" ({bm.note})" if bm.note else ""))

    def _set_config_basemap(self, cfg: BasemapConfig) -> None:
        if self.config.basemap != cfg:
            self.config = self.config.model_copy(update={"basemap": cfg})

    def _basemap_extent(self, margin: bool = True) -> tuple[float, float, float, float] | None:
        """The survey's extent (west, south, east, north) in WGS84, once it is processed."""
        if self.result is None:
            return None
        from ..geometry.georef import local_to_lonlat

        x0, y0, x1, y1 = self.result.layers.coverage.bounds
        ll = local_to_lonlat(np.array([[x0, y0], [x1, y0], [x0, y1], [x1, y1]]), self.result.georef)
        return (ll[:, 0].min(), ll[:, 1].min(), ll[:, 0].max(), ll[:, 1].max())

    def _drain_basemap(self) -> None:
        job = self._basemap_job
        if job is None:
            self._basemap_poll.stop()
            return
        while True:
            try:
                msg = job.messages.get_nowait()
            except Empty:
                return
            if msg[0] == "progress":
                self.status.setText(f"basemap {job.cfg.name or job.cfg.source}: {msg[1]} of {msg[2]} tiles")
                continue
            self._basemap_job = None
            self._basemap_poll.stop()
            if msg[0] == "done":
                self._draw_basemap(msg[1], job.cfg)
            else:
                self.show_error(msg[1])
            return

    def _load_configured_basemap(self) -> None:
        """After a result: the config's basemap, if it is not drawn yet (an opened project's, or a
        web one for a survey elsewhere)."""
        cfg = self.config.basemap
        if cfg.kind != "none" and not _same_basemap(self._basemap_drawn, cfg):
            self.set_basemap(cfg)

    def _on_basemap_opacity(self, value: int) -> None:
        cfg = self.config.basemap
        if cfg.kind != "none":
            self._set_config_basemap(cfg.model_copy(update={"opacity": value / 100.0}))
            if self._basemap_drawn is not None:
                self._basemap_drawn = self._basemap_drawn.model_copy(update={"opacity": value / 100.0})

    def _tile_cache(self):  # noqa: ANN202 - a geometry.tile_cache.TileCache
        from ..geometry.tile_cache import TileCache

        return TileCache(max_bytes=self.app_settings.cache_mb * 2**20)

    def apply_settings(self, value: AppSettings) -> None:
        """New app settings: saved, the cache trimmed to its new size, measures shown in the new units,
        and the default CRS taken by the open survey if it still had the old default."""
        old, self.app_settings = self.app_settings, value
        value.write(self._settings())
        self.map_view.units = value
        self._tile_cache().prune(value.cache_mb * 2**20)
        if self.config.export.crs == old.default_crs != value.default_crs:
            self.config = self.config.model_copy(update={"export": self.config.export.model_copy(
                update={"crs": value.default_crs})})
        self.status.setText(f"settings saved: cache {value.cache_mb} MB, export CRS {value.default_crs}, {value.units}")

    def _settings_dialog(self) -> None:
        cache = self._tile_cache()
        dialog = SettingsDialog(self.app_settings, cache.size(), lambda: (cache.prune(0), cache.size())[1], self)
        if dialog.exec() and dialog.value is not None:
            self.apply_settings(dialog.value)

    def _service_dialog(self) -> None:
        dialog = ServiceDialog(self, self.config.basemap)
        if dialog.exec() and dialog.value is not None:
            self.set_basemap(dialog.value.model_copy(update={"opacity": self.config.basemap.opacity}))

    # -- recent files ----------------------------------------------------------------------
    @staticmethod
    def _settings() -> QSettings:
        """The user's settings; NAVGIS_SETTINGS_DIR puts them elsewhere (the tests, and every process
        they start, use their own, so the user's Open recent never lists a test's files)."""
        import os

        folder = os.environ.get("NAVGIS_SETTINGS_DIR")
        if folder:
            return QSettings(str(Path(folder) / "navgis.ini"), QSettings.Format.IniFormat)
        return QSettings(QSettings.Format.IniFormat, QSettings.Scope.UserScope, "navgis", "navgis")

    def recent(self) -> list[str]:
        value = self._settings().value("recent", [])
        return [value] if isinstance(value, str) else list(value or [])

    def add_recent(self, path: Path) -> None:
        p = str(Path(path).resolve())
        items = [p] + [r for r in self.recent() if r != p]
        self._settings().setValue("recent", items[:RECENT_MAX])
        self._refresh_recent()

    def _refresh_recent(self) -> None:
        self.recent_menu.clear()
        for r in self.recent():
            action = QAction(r, self)
            action.triggered.connect(lambda _=False, r=r: self.open_recent(Path(r)))
            self.recent_menu.addAction(action)
        self.recent_menu.setEnabled(bool(self.recent()))

    def open_recent(self, path: Path) -> bool:
        return self.open_project(path) if path.suffix.lower() == ".toml" else self.open_survey(path)

    def auto_align(self) -> None:
        """Fit the current trajectory to the GPS fixes (georef.method = auto), as one undoable edit."""
        if self.result is None or self.survey is None:
            return
        g = self.config.georef
        cfg = self.config.model_copy(update={"georef": g.model_copy(update={
            "method": "auto", "gamma_deg": None, "offset_e_m": 0.0, "offset_n_m": 0.0})})
        try:
            self.alignment.propose(pipeline.georeference(self.result.trajectory, self.survey, cfg))
        except NavgisError as err:
            self.show_error(str(err))

    def _on_alignment(self, g) -> None:  # noqa: ANN001 - a Georeference
        """An edit in the alignment tool becomes the config (manual: this origin, gamma, offset),
        and the georeference is recomputed from it exactly as `navgis export` will."""
        if self.result is None or self.survey is None:
            return
        from dataclasses import replace

        geo = self.config.georef.model_copy(update={
            "method": "manual", "origin_lat_deg": g.origin_lat_deg, "origin_lon_deg": g.origin_lon_deg,
            "gamma_deg": g.gamma_deg, "offset_e_m": g.offset_e_m, "offset_n_m": g.offset_n_m})
        self.config = self.config.model_copy(update={"georef": geo})
        georef = pipeline.georeference(self.result.trajectory, self.survey, self.config)
        self.result = replace(self.result, georef=georef, config=self.config)
        self._place(georef)
        self._show_control_points()
        self.status.setText(f"aligned: γ {georef.gamma_deg:.3f}°, offset {georef.offset_e_m:.2f}, {georef.offset_n_m:.2f} m")

    def map_clicked(self, east: float, north: float) -> None:
        """In control-point mode: the first click picks a place in the survey, the second where it
        belongs on the map (east/north in the map's frame). The pair joins georef.control_points
        and the map is placed by them, as `navgis export` will place it."""
        if self.map_view.measure_button.isChecked() and self.map_view.georef is not None:
            points = getattr(self.map_view, "measured", []) + [_to_lonlat(self.map_view.georef.projected_crs, east, north)]
            self.status.setText(self.map_view.show_measure(points))
            return
        if self.result is not None and self.map_view.width_button.isChecked():
            self._clear_width_click(east, north)
            return
        if self.result is not None and self.map_view.slope_button.isChecked():
            self._slope_click(east, north)
            return
        if self.edits.move_button.isChecked() and self.map_view.georef is not None:
            self._move_edit_click(east, north)
            return
        if self.edits.draw_button.isChecked() and self.map_view.georef is not None:
            lon, lat = _to_lonlat(self.map_view.georef.projected_crs, east, north)
            self.edits.add_vertex(lon, lat)
            self.map_view.show_draft(self.edits.vertices)
            self.status.setText(f"{len(self.edits.vertices)} corner(s): click the next, or Finish (3 at least)")
            return
        if self.campus is not None and self.campus_panel.point_button.isChecked():
            self._campus_point_click(east, north)
            return
        if self.result is None:
            return
        if not self.alignment.pick_button.isChecked():
            self.identify(east, north)
            return
        from pyproj import Transformer

        from ..geometry.georef import projected_to_local

        g = self.result.georef
        if self._pick is None:
            self._pick = projected_to_local(np.array([[east, north]]), g)[0]
            self.map_view.show_pick((east, north))
            self.status.setText(f"survey point {self._pick[0]:.2f}, {self._pick[1]:.2f} m: now click where it belongs")
            return
        lon, lat = Transformer.from_crs(g.projected_crs, "EPSG:4326", always_xy=True).transform(east, north)
        self.add_control_point(float(self._pick[0]), float(self._pick[1]), float(lon), float(lat))
        self._pick = None
        self.map_view.show_pick(None)
        self.alignment.pick_button.setChecked(False)  # one pair per press: a next press starts a new one
        n = len(self.config.georef.control_points)
        self.status.setText(f"control point {n} added; press Add control point for another")

    def _move_edit_click(self, east: float, north: float) -> None:
        """Moving hand edits: a click where the area is, then where it goes; the corners move by
        that shift on the map (in its projected metres), and back to lon/lat."""
        if not self.edits.selected():
            self.status.setText("move: select an edit in the Edits panel first")
            return
        start = getattr(self, "_move_from", None)
        if start is None:
            self._move_from = (east, north)
            self.status.setText("move: now click where it should go")
            return
        self._move_from = None
        de, dn = east - start[0], north - start[1]
        from ..geometry.georef import from_wgs84, to_wgs84

        crs = self.map_view.georef.projected_crs

        def shifted(lonlat):  # noqa: ANN001, ANN202
            e, n = from_wgs84(crs).transform(*np.asarray(lonlat, dtype=np.float64).T)
            return np.column_stack(to_wgs84(crs).transform(np.asarray(e) + de, np.asarray(n) + dn))

        self.edits.move_selected(shifted)
        self.edits.move_button.setChecked(False)
        self.status.setText(f"moved {len(self.edits.selected())} edit(s) by {np.hypot(de, dn):.2f} m")

    # -- inspecting: identify, clear width, slope ------------------------------------------
    def _current_result(self):  # noqa: ANN202 - a pipeline.Result
        """The result with the config in force where no stage needs running again (export settings,
        edits, the basemap changed since)."""
        if pipeline.first_affected_stage(self.result.config, self.config) is None:
            return replace(self.result, config=self.config)
        return self.result

    def _local(self, east: float, north: float) -> tuple[float, float]:
        from ..geometry.georef import projected_to_local

        x, y = projected_to_local(np.array([[east, north]]), self.result.georef)[0]
        return float(x), float(y)

    def identify(self, east: float, north: float) -> tuple[str, dict] | None:
        """The feature under a click, as the exports have it (hand edits applied), in the Inspect panel."""
        from ..geometry.inspect import identify

        found = identify(pipeline.edited_layers(self._current_result()), self._local(east, north),
                         self._pick_tolerance_m())
        self.inspect.show_feature(*(found or (None, None)))
        self.inspect.parentWidget().raise_()
        self.status.setText(f"{found[0]} here" if found else "nothing here")
        return found

    def _pick_tolerance_m(self) -> float:
        """A few pixels on screen, in metres at the current zoom (at least the library's 0.3 m)."""
        vb = self.map_view.plot.getViewBox()
        (x0, x1), _ = vb.viewRange()
        return max(0.3, 6 * (x1 - x0) / max(vb.width(), 1.0))

    def _clear_width_click(self, east: float, north: float) -> None:
        from ..geometry.georef import local_to_lonlat, local_to_projected
        from ..geometry.inspect import clear_width
        from ..geometry.measure import geodesic_length_m

        picked = getattr(self.map_view, "picked", []) + [self._local(east, north)]
        if len(picked) < 2:
            self.map_view.picked = picked
            self.status.setText("clear width: now click the second obstacle")
            return
        self.map_view.picked = []
        layers = pipeline.edited_layers(self._current_result())
        gap = clear_width(layers, picked[0], picked[1], max(1.0, self._pick_tolerance_m()))
        if gap is None:
            self.map_view.draw_path("width", [])
            self.status.setText("clear width: click two different obstacles")
            return
        ends = np.array([gap.a_xy, gap.b_xy])
        self.map_view.draw_path("width", [tuple(p) for p in local_to_projected(ends, self.result.georef)], (200, 60, 0))
        width = geodesic_length_m(local_to_lonlat(ends, self.result.georef))
        self.width_m = width
        self.status.setText(f"clear width {self.app_settings.length(width)} between obstacles {gap.first + 1} "
                            f"and {gap.second + 1}")

    def _slope_click(self, east: float, north: float) -> None:
        from ..geometry.georef import local_to_projected
        from ..geometry.inspect import slope_profile
        from ..model import PointCloud

        points = getattr(self.map_view, "slope_points", []) + [self._local(east, north)]
        self.map_view.slope_points = points
        self.map_view.draw_path("slope", [tuple(p) for p in local_to_projected(np.array(points), self.result.georef)],
                                (120, 40, 160))
        if len(points) < 2:
            self.status.setText("slope: click the next point along the line")
            return
        c = self.result.cloud
        if self._absolute_z is not None and len(self._absolute_z) == len(c):
            xyz = np.column_stack([c.xyz_m[:, :2], self._absolute_z])
            c = PointCloud(xyz, c.stamp_ns, c.scan_index, c.origin_m)
        self.profile = slope_profile(c, self.result.labels, np.array(points))
        said = _profile_text(self.profile, self.app_settings)
        self.status.setText(said)
        self.inspect.show_profile(self.profile, said)
        self.inspect.parentWidget().raise_()

    def add_control_point(self, x_m: float, y_m: float, lon_deg: float, lat_deg: float) -> None:
        from dataclasses import replace

        from ..config import ControlPointConfig

        geo = self.config.georef
        points = list(geo.control_points) + [ControlPointConfig(name=f"point {len(geo.control_points) + 1}", x_m=x_m,
                                                                  y_m=y_m, lon_deg=lon_deg, lat_deg=lat_deg)]
        self.config = self.config.model_copy(update={"georef": geo.model_copy(update={"control_points": points})})
        try:
            georef = pipeline.georeference(self.result.trajectory, self.survey, self.config)
        except NavgisError as err:  # one point and nothing else to give a rotation: wait for the next
            self.status.setText(f"control point added; {err}")
            georef = self.result.georef
        self.result = replace(self.result, georef=georef, config=self.config)
        self._place(georef)
        self.alignment.stack.clear()  # the points now place the map; undo would fight them
        self.alignment._show(georef)
        self._show_control_points()

    def _place(self, georef) -> None:  # noqa: ANN001 - a Georeference
        """Move the survey's layers to `georef`; on another tangent plane (a new origin) the map's
        frame itself changes, so everything drawn in it (basemap, GPS fixes) is drawn again."""
        shown = self.map_view.georef
        if shown is not None and shown.projected_crs != georef.projected_crs:
            r = self.result
            self.map_view.show_result(r.layers, r.trajectory, self.survey.gps, georef, r.cloud, r.labels,
                                      self.survey.rig.gps_antenna_m)
        else:
            self.map_view.set_georef(georef)

    def _show_control_points(self) -> None:
        """The residual table from the config and the georeference in force: called on every change
        of either (a point, an alignment edit, a new result, an opened project)."""
        from ..geometry.control_points import control_point_residuals

        points = list(self.config.georef.control_points)
        if self.result is None:
            self.alignment.show_points([(p.x_m, p.y_m, p.lon_deg, p.lat_deg, float("nan")) for p in points])
            return
        res = control_point_residuals(points, self.result.georef)
        self.alignment.show_points([(p.x_m, p.y_m, p.lon_deg, p.lat_deg, r) for p, r in zip(points, res)])
        self.map_view.show_control_points(points)

    def process(self) -> None:
        """Run the pipeline; after a result, only from the first stage the changed parameters feed."""
        if self.campus_path is not None and self.survey_path is None:
            self.build_campus()
            return
        if self.survey_path is None or self._run is not None:
            return
        previous, stage = None, "localise"
        if self.result is not None:
            stage = pipeline.first_affected_stage(self.result.config, self.config)
            if stage is None:
                self.status.setText("nothing to re-run: only export settings changed")
                return
            previous = self.result
        self._run = PipelineRun(self.survey_path, self.config, previous, stage)
        self.stages_seen = []
        if previous is not None:
            self.status.setText(f"re-running from {stage}")
        self.process_button.setEnabled(False)
        self.cancel_button.setEnabled(True)
        self._run.start()
        self._poll.start()

    def calibrate(self) -> None:
        """Run `navgis calibrate` on the open survey in the worker; the report lands in the Calibration panel."""
        if self.survey_path is None or self._run is not None:
            return
        self._run = PipelineRun(self.survey_path, self.config, calibrate=True)
        self.stages_seen = []
        self.status.setText("calibrating…")
        self.process_button.setEnabled(False)
        self.calibration.run_button.setEnabled(False)
        self.cancel_button.setEnabled(True)
        self._run.start()
        self._poll.start()

    def cancel(self) -> None:
        if self._run is not None:
            self._run.cancel()

    def export(self, outputs: list[Path]) -> list[Path]:
        """Write exactly what `navgis export` writes for the same survey and config."""
        if self.campus is not None and self.survey_path is None:   # what `navgis export --project` writes
            from ..campus_export import export_campus
            from ..project import load_campus_project

            return export_campus(self.campus, load_campus_project(self.campus_path).config, outputs)
        if self.result is None or self.survey is None:
            raise NavgisError("nothing to export: process a survey first")
        return pipeline.export(self._current_result(), self.survey, outputs)

    def show_error(self, message: str) -> None:
        self.status.setText(f"error: {message}")
        if QApplication.platformName() not in ("offscreen", "minimal"):
            QMessageBox.warning(self, "navgis", message)

    @property
    def busy(self) -> bool:
        """Processing, or the second half of drawing its result still to come."""
        return self._run is not None or getattr(self.map_view, "pending_points", False)

    # -- slots ---------------------------------------------------------------------------
    def _on_progress(self, stage: str, fraction: float) -> None:
        if not self.stages_seen or self.stages_seen[-1] != stage:
            self.stages_seen.append(stage)
        stages = ("read",) + pipeline.STAGES
        k = stages.index(stage) if stage in stages else 0
        self.progress.setValue(int(100 * (k + fraction) / len(stages)))
        self.status.setText(f"{stage}…")

    def _drain(self) -> None:
        """Handle what the worker posted; when it has finished and everything is handled, stop."""
        run = self._run
        if run is None:
            return
        while True:
            try:
                msg = run.messages.get_nowait()
            except Empty:
                break
            kind, *args = msg
            if kind == "progress":
                self._on_progress(*args)
            elif kind == "finished":
                self._on_finished(*args)
            elif kind == "campus":
                self._on_campus(*args)
            elif kind == "heights":   # the cloud's heights above the start (ground_follow.py), after the map
                if self.result is not None and len(args[0]) == len(self.result.cloud):
                    self._absolute_z = args[0]
            elif kind == "calibrated":
                text, config, rows = args
                self.calibration.show_result(text, config.rig.model_dump(), config.georef.gps_latency_s, rows)
                self.progress.setValue(100)
                self.status.setText("calibration done: see the Calibration panel, Apply to use it")
            elif kind == "cancelled":  # what the user asked for: said on the status line, not as an error
                self.progress.setValue(0)
                self.status.setText("processing cancelled; the previous map is kept" if self.result is not None
                                    else "processing cancelled")
            else:
                self._on_failed(*args)
        if not run.alive() and run.messages.empty():
            self._poll.stop()
            self._run = None
            self.process_button.setEnabled(True)
            self.calibration.run_button.setEnabled(True)
            self.cancel_button.setEnabled(False)

    def _on_finished(self, survey, result, prepared=None) -> None:  # noqa: ANN001
        again = self.result is not None  # a re-run of the survey on screen: its zoom and undo history stay
        view = self.map_view.plot.getViewBox().viewRange() if again else None
        self.survey, self.result = survey, result
        self._absolute_z = None   # the worker's next message brings them
        self.map_view.show_result(result.layers, result.trajectory, survey.gps, result.georef, result.cloud,
                                  result.labels, survey.rig.gps_antenna_m, prepared, defer_points=True)
        if view is not None:
            self.map_view.plot.getViewBox().setRange(xRange=view[0], yRange=view[1], padding=0)
        self._3d_drawn = False
        self._draw_3d_if_shown()
        self.alignment.pivot = self.map_view.pivot_local()   # typed gamma turns about the cross, as the handle does
        self.alignment.set_georef(result.georef, keep_history=again)
        self._show_control_points()
        self._show_edits()
        self._load_configured_basemap()
        self.progress.setValue(100)
        for w in result.warnings:
            self.status.setText(f"warning: {w}")
        self.status.setText(f"processed: {len(result.layers.obstacles)} obstacles, "
                            f"{result.layers.navigable.area:.0f} m² navigable")
        self.export_button.setEnabled(True)

    def _on_edits(self, edits: list[dict]) -> None:
        """The drawn edits become the config (lon/lat): every export applies them, the CLI's too."""
        from ..config import EditsConfig

        self.config = self.config.model_copy(update={"edits": EditsConfig.model_validate({"polygons": edits})})
        self.map_view.show_draft([])
        self._show_edits()
        self.status.setText(f"{len(edits)} hand edit(s); they are applied on export")

    def _on_drawing(self, on: bool) -> None:
        if on:
            self.alignment.pick_button.setChecked(False)   # one click mode at a time
            self.status.setText("click the corners of the area on the map, then Finish")
        else:
            self.map_view.show_draft([])

    def _show_edits(self) -> None:
        self.map_view.show_edits(list(self.config.edits.polygons))

    def _draw_3d_if_shown(self) -> None:
        """The 3D view is drawn when its tab is first shown, not with every result: it is the
        second most costly draw, and most results are looked at on the map."""
        if self.result is not None and not self._3d_drawn and self.views.currentWidget() is self.view3d:
            self._3d_drawn = True
            self.view3d.set_cloud(self.result.cloud, self.result.labels, self.result.trajectory)

    def _on_failed(self, message: str) -> None:
        self.progress.setValue(0)
        self.show_error(message)

    def _on_scene_click(self, event) -> None:  # noqa: ANN001 - a pyqtgraph mouse event
        p = self.map_view.plot.plotItem.vb.mapSceneToView(event.scenePos())
        self.map_clicked(p.x(), p.y())

    def _set_calibration_current(self) -> None:
        self.calibration.set_current(self.config.rig.model_dump(), self.config.georef.gps_latency_s)

    def _on_calibration(self, value) -> None:  # noqa: ANN001 - (rig dict, latency), from the panel's undo stack
        """An applied (or undone) calibration becomes the config's [rig]: every stage and export uses it."""
        from ..config import RigConfig

        rig, latency = value
        geo = self.config.georef.model_copy(update={"gps_latency_s": latency})
        self.config = self.config.model_copy(update={"rig": RigConfig.model_validate(rig), "georef": geo})
        self.parameters.set_config(self.config)
        self.status.setText("calibrated rig in use: Process to see it" if rig.get("mounts_from") == "config"
                            else "recorded rig in use again: Process to see it")

    def _on_parameters(self, config: NavgisConfig) -> None:
        self.config = config
        if not _same_basemap(self._basemap_drawn, config.basemap) and (config.basemap.kind != "none"
                                                                      or self._basemap_drawn is not None):
            self.set_basemap(config.basemap)
        elif round(config.basemap.opacity * 100) != self.map_view.opacity.value():
            self.map_view.opacity.setValue(round(config.basemap.opacity * 100))
        if self.result is not None:
            self.status.setText("parameters changed: Process again to see them")

    def _open_project_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open project", "", "navgis projects (*.toml);;All files (*)")
        if path:
            self.open_project(Path(path))

    def _save_project_dialog(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Save project", "", "navgis projects (*.toml)")
        if path:
            self.save_project(Path(path))

    def _open_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(
            self, "Open survey", "", "Surveys (*.mcap *.bag *.db3 *.clf *.log *.gz *.bz2 *.nmea);;All files (*)")
        if path:
            self.open_survey(Path(path))

    def _basemap_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(
            self, "Open basemap", "", "Georeferenced images (*.tif *.tiff *.png *.jpg *.jpeg);;MBTiles (*.mbtiles);;"
                                      "All files (*)")
        if path:
            self.open_basemap(Path(path))

    def _export_dialog(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Export", "", EXPORT_FILTER)
        if path:
            try:
                self.export([Path(path)])
                self.status.setText(f"wrote {path}")
            except NavgisError as err:
                self.show_error(str(err))

    def closeEvent(self, event) -> None:  # noqa: N802 - Qt's name
        self.capture.stop()
        self.cancel()
        if self._run is not None:
            self._run.join(timeout=30)
        super().closeEvent(event)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    app = QApplication.instance() or QApplication(sys.argv[:1])
    win = MainWindow()
    if args:
        win.open_survey(Path(args[0]))
    win.show()
    return app.exec()
