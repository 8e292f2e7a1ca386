"""The alignment tool, numeric part: rotate (gamma) and move (east/north) the survey over the map,
with a live preview, undo/redo, and an "auto-align to GPS" button. Every edit is a georeference;
the window turns it into the config (`georef.method = manual` with that origin, gamma and
offset), so a saved project reproduces it exactly in `navgis export --project`."""

from __future__ import annotations

from dataclasses import replace

from PySide6.QtCore import Signal
from PySide6.QtGui import QUndoStack
from PySide6.QtWidgets import (QDoubleSpinBox, QFormLayout, QHBoxLayout, QPushButton, QTableWidget,
                               QTableWidgetItem, QVBoxLayout, QWidget)

from ..model import Georeference
from .undo import Swap


class AlignmentPanel(QWidget):
    changed = Signal(object)        # the new Georeference
    auto_requested = Signal()

    def __init__(self) -> None:
        super().__init__()
        self.georef: Georeference | None = None
        # the point a typed gamma turns the survey about, in the local frame: the map's cross, the
        # pivot the rotate handle turns it about, so typing and dragging do the same thing
        self.pivot: tuple[float, float] = (0.0, 0.0)
        self.stack = QUndoStack(self)
        # enough decimals that reading the boxes back does not round an automatic fit (1e-6 deg, 0.1 mm)
        self.gamma = self._spin(-360.0, 360.0, 0.1, 6, " °")
        self.east = self._spin(-1e5, 1e5, 0.1, 4, " m")
        self.north = self._spin(-1e5, 1e5, 0.1, 4, " m")
        form = QFormLayout()
        form.addRow("γ (rotation)", self.gamma)
        form.addRow("east offset", self.east)
        form.addRow("north offset", self.north)
        self.auto_button = QPushButton("Auto-align to GPS")
        self.undo_button = QPushButton("Undo")
        self.redo_button = QPushButton("Redo")
        self.auto_button.clicked.connect(self.auto_requested)
        self.undo_button.clicked.connect(self.stack.undo)
        self.redo_button.clicked.connect(self.stack.redo)
        self.stack.canUndoChanged.connect(self.undo_button.setEnabled)
        self.stack.canRedoChanged.connect(self.redo_button.setEnabled)
        row = QHBoxLayout()
        for b in (self.auto_button, self.undo_button, self.redo_button):
            row.addWidget(b)
        # Control points: click a place in the survey, then where it belongs on the map.
        self.pick_button = QPushButton("Add control point")
        self.pick_button.setCheckable(True)
        self.points = QTableWidget(0, 4)
        self.points.setHorizontalHeaderLabels(["x (m)", "y (m)", "lon, lat", "residual (m)"])
        self.points.verticalHeader().setVisible(False)
        lay = QVBoxLayout(self)
        lay.addLayout(form)
        lay.addLayout(row)
        lay.addWidget(self.pick_button)
        lay.addWidget(self.points, 1)
        self.setEnabled(False)
        self.undo_button.setEnabled(False)
        self.redo_button.setEnabled(False)

    def show_points(self, rows: list[tuple[float, float, float, float, float]]) -> None:
        """(x, y, lon, lat, residual) per control point."""
        self.points.setRowCount(len(rows))
        for k, (x, y, lon, lat, res) in enumerate(rows):
            shown = f"{res:.3f}" if res == res else "–"  # NaN: not placed yet
            for col, text in enumerate((f"{x:.2f}", f"{y:.2f}", f"{lon:.7f}, {lat:.7f}", shown)):
                self.points.setItem(k, col, QTableWidgetItem(text))

    def _spin(self, lo: float, hi: float, step: float, decimals: int, suffix: str) -> QDoubleSpinBox:
        w = QDoubleSpinBox()
        w.setRange(lo, hi)
        w.setSingleStep(step)
        w.setDecimals(decimals)
        w.setSuffix(suffix)
        w.setKeyboardTracking(False)  # one edit per typed value, not per keystroke
        w.valueChanged.connect(self._edited)
        return w

    def set_georef(self, g: Georeference, keep_history: bool = False) -> None:
        """A new starting point (a fresh result): shown; the undo history goes with a new survey only."""
        if not keep_history:
            self.stack.clear()
        self._show(g)
        self.setEnabled(True)

    def propose(self, g: Georeference) -> None:
        """A georeference from elsewhere (the auto-align button), as one undoable edit."""
        if self.georef is not None:
            self.stack.push(Swap(self._apply, self.georef, g, "align"))

    def _show(self, g: Georeference) -> None:
        self.georef = g
        for w, v in ((self.gamma, g.gamma_deg), (self.east, g.offset_e_m), (self.north, g.offset_n_m)):
            w.blockSignals(True)
            w.setValue(v)
            w.blockSignals(False)

    def _apply(self, g: Georeference) -> None:
        self._show(g)
        self.changed.emit(g)

    def _edited(self, *_: float) -> None:
        if self.georef is None:
            return
        g = self.georef
        # a box the user did not touch keeps the georeference's full precision (it shows fewer decimals)
        gamma, east, north = (_typed(box, now) for box, now in ((self.gamma, g.gamma_deg), (self.east, g.offset_e_m),
                                                                 (self.north, g.offset_n_m)))
        if gamma != g.gamma_deg:  # a new gamma: the pivot stays where it is on the map
            east, north = _turned_about(g, self.pivot, gamma)
        after = replace(g, gamma_deg=gamma, offset_e_m=east, offset_n_m=north,
                        method="manual: aligned in the app", rmse_m=None, gamma_sigma_deg=None, position_sigma_m=None)
        self.stack.push(Swap(self._apply, self.georef, after, "align"))


def _turned_about(g: Georeference, pivot: tuple[float, float], gamma_deg: float) -> tuple[float, float]:
    """The offsets that keep the local point `pivot` where `g` puts it, with the rotation `gamma_deg`."""
    import numpy as np

    def rotated(deg: float) -> np.ndarray:
        c, s = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
        return g.scale * np.array([c * pivot[0] - s * pivot[1], s * pivot[0] + c * pivot[1]])

    fixed = rotated(g.gamma_deg) + (g.offset_e_m, g.offset_n_m)
    e, n = fixed - rotated(gamma_deg)
    return float(e), float(n)


def _typed(box: QDoubleSpinBox, now: float) -> float:
    """The box's value if it was changed, else `now` unrounded."""
    return now if box.value() == round(now, box.decimals()) else box.value()
