"""The Calibration panel: run `navgis calibrate` on the open survey, read its report, apply it (undoable).

The panel only shows and collects; the window runs the calibration in its worker process and puts
what is applied into the config's [rig] and georef.gps_latency_s, which every stage and every
export then uses, exactly as `navgis export --config rig.toml` does.
"""

from __future__ import annotations

from typing import Any

from PySide6.QtCore import Signal
from PySide6.QtGui import QUndoStack
from PySide6.QtWidgets import QHBoxLayout, QLabel, QPushButton, QTableWidget, QTableWidgetItem, QVBoxLayout, QWidget

from .undo import Swap


class CalibrationPanel(QWidget):
    requested = Signal()          # Calibrate pressed
    changed = Signal(object)      # the rig to use: (rig dict, GPS latency) for the config

    def __init__(self) -> None:
        super().__init__()
        self.stack = QUndoStack(self)
        self.current: tuple[dict, float | None] | None = None   # what the config holds now
        self.proposal: tuple[dict, float | None] | None = None  # the last calibration's
        self.rows: list[dict] = []
        self.run_button = QPushButton("Calibrate")
        self.run_button.setToolTip("Estimate the rig from this survey (navgis calibrate)")
        self.apply_button = QPushButton("Apply")
        self.apply_button.setToolTip("Use the calibrated rig for every stage and export; Process to see it")
        self.undo_button = QPushButton("Undo")
        self.redo_button = QPushButton("Redo")
        self.run_button.clicked.connect(self.requested.emit)
        self.apply_button.clicked.connect(self.apply)
        self.undo_button.clicked.connect(self.stack.undo)
        self.redo_button.clicked.connect(self.stack.redo)
        self.stack.canUndoChanged.connect(self.undo_button.setEnabled)
        self.stack.canRedoChanged.connect(self.redo_button.setEnabled)
        self.summary = QLabel("Calibrate estimates the laser mounts, clocks, odometry and GPS lever arm "
                              "from the survey itself.")
        self.summary.setWordWrap(True)
        self.table = QTableWidget(0, 4)   # one row a parameter; the whole report is its tooltip
        self.table.setHorizontalHeaderLabels(["parameter", "recorded", "calibrated ± 1σ", "verdict"])
        self.table.verticalHeader().setVisible(False)
        self.table.horizontalHeader().setStretchLastSection(True)
        self.report_text = ""
        row = QHBoxLayout()
        for b in (self.run_button, self.apply_button, self.undo_button, self.redo_button):
            row.addWidget(b)
        lay = QVBoxLayout(self)
        lay.addLayout(row)
        lay.addWidget(self.summary)
        lay.addWidget(self.table, 1)
        for b in (self.apply_button, self.undo_button, self.redo_button):
            b.setEnabled(False)

    def set_current(self, rig: dict, latency: float | None) -> None:
        """The config's rig (a new survey or project): no proposal, no undo history."""
        self.current = (rig, latency)
        self.proposal = None
        self.rows = []
        self.stack.clear()
        self.report_text = ""
        self.table.setRowCount(0)
        self.apply_button.setEnabled(False)

    def show_result(self, text: str, rig: dict, latency: float | None, rows: list[dict[str, Any]]) -> None:
        self.report_text = text
        self.table.setToolTip(text)
        self.table.setRowCount(len(rows))
        for k, r in enumerate(rows):
            verdict = ("observable" if r["observable"] else "kept (not seen)" if r["value"] == r["prior"]
                       else "weakly observable")
            cells = (r["name"], _value(r["prior"], r["unit"]), f"{_value(r['value'], r['unit'])} ± {_value(r['sigma'], r['unit'])}",
                     verdict)
            for col, cell in enumerate(cells):
                item = QTableWidgetItem(cell)
                item.setToolTip(r.get("note") or verdict)
                self.table.setItem(k, col, item)
        self.table.resizeColumnsToContents()
        self.proposal = (rig, latency)
        self.rows = rows
        seen = sum(r["observable"] for r in rows)
        self.summary.setText(f"{seen} of {len(rows)} parameters observable in this survey; "
                             "Apply uses the calibrated rig (what the survey could not see keeps its recorded value).")
        self.apply_button.setEnabled(True)

    def apply(self) -> None:
        if self.proposal is None or self.current is None:
            return
        self.stack.push(Swap(self._apply, self.current, self.proposal, "apply calibration"))

    def _apply(self, value: tuple[dict, float | None]) -> None:
        self.current = value
        self.changed.emit(value)


def _value(v: float, unit: str) -> str:
    return {"m": f"{v * 100:.2f} cm" if abs(v) < 1 else f"{v:.4f} m", "s": f"{v * 1000:.1f} ms",
            "deg": f"{v:.3f}°"}.get(unit, f"{v:.4f}")
