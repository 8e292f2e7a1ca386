"""Hand edits in the app: draw an area on the map and say what it is (obstacle, navigable, unknown).

The panel only collects what the user draws and says; the window turns it into the config
(`edits.polygons`, in lon/lat), which the export applies exactly as `navgis export --project` does.
Adding and deleting are undoable.
"""

from __future__ import annotations

from PySide6.QtCore import Signal
from PySide6.QtGui import QUndoStack
from PySide6.QtWidgets import (QComboBox, QFormLayout, QHBoxLayout, QLineEdit, QPushButton, QTableWidget,
                               QTableWidgetItem, QVBoxLayout, QWidget)

from .undo import Swap

KINDS = ("obstacle", "navigable", "unknown")


class EditsPanel(QWidget):
    changed = Signal(list)         # the edits, as dicts for HandEditConfig
    drawing_changed = Signal(bool)  # draw mode on or off

    def __init__(self) -> None:
        super().__init__()
        self.edits: list[dict] = []
        self.vertices: list[tuple[float, float]] = []   # lon, lat of the area being drawn
        self.stack = QUndoStack(self)
        self.kind = QComboBox()
        self.kind.addItems(KINDS)
        self.reason = QLineEdit()
        self.reason.setPlaceholderText("why (e.g. works, new bench)")
        self.date = QLineEdit()
        self.date.setPlaceholderText("YYYY-MM-DD")
        form = QFormLayout()
        form.addRow("mark as", self.kind)
        form.addRow("reason", self.reason)
        form.addRow("date", self.date)
        self.draw_button = QPushButton("Draw area")
        self.draw_button.setCheckable(True)
        self.draw_button.setToolTip("Click the corners on the map, then Finish")
        self.finish_button = QPushButton("Finish")
        self.delete_button = QPushButton("Delete selected")
        self.move_button = QPushButton("Move selected")
        self.move_button.setCheckable(True)
        self.move_button.setToolTip("Select an edit, then click a place on the map and where it should go")
        self.undo_button = QPushButton("Undo")
        self.redo_button = QPushButton("Redo")
        self.draw_button.toggled.connect(self._toggled)
        self.finish_button.clicked.connect(self.finish)
        self.delete_button.clicked.connect(self.delete_selected)
        self.undo_button.clicked.connect(self.stack.undo)
        self.redo_button.clicked.connect(self.stack.redo)
        self.stack.canUndoChanged.connect(self.undo_button.setEnabled)
        self.stack.canRedoChanged.connect(self.redo_button.setEnabled)
        row = QHBoxLayout()
        for b in (self.draw_button, self.finish_button):
            row.addWidget(b)
        row2 = QHBoxLayout()
        for b in (self.delete_button, self.move_button, self.undo_button, self.redo_button):
            row2.addWidget(b)
        self.table = QTableWidget(0, 4)
        self.table.setHorizontalHeaderLabels(["kind", "corners", "reason", "date"])
        self.table.verticalHeader().setVisible(False)
        lay = QVBoxLayout(self)
        lay.addLayout(form)
        lay.addLayout(row)
        lay.addLayout(row2)
        lay.addWidget(self.table, 1)
        self.finish_button.setEnabled(False)
        self.undo_button.setEnabled(False)
        self.redo_button.setEnabled(False)

    def set_edits(self, edits: list[dict]) -> None:
        """The config's edits (an opened project, a new survey): shown, no undo history."""
        self.stack.clear()
        self._show(edits)

    def add_vertex(self, lon: float, lat: float) -> None:
        self.vertices.append((float(lon), float(lat)))
        self.finish_button.setEnabled(len(self.vertices) >= 3)

    def finish(self) -> bool:
        """Close the area being drawn into an edit (three corners at least)."""
        if len(self.vertices) < 3:
            return False
        edit = {"kind": self.kind.currentText(), "lonlat": [list(v) for v in self.vertices],
                "reason": self.reason.text().strip(), "date": self.date.text().strip()}
        self.vertices = []
        self.draw_button.setChecked(False)
        self.stack.push(Swap(self._apply, list(self.edits), self.edits + [edit], "add edit"))
        return True

    def delete_selected(self) -> None:
        rows = sorted({i.row() for i in self.table.selectedIndexes()})
        if rows:
            after = [e for k, e in enumerate(self.edits) if k not in rows]
            self.stack.push(Swap(self._apply, list(self.edits), after, "delete edit"))

    def selected(self) -> list[int]:
        return sorted({i.row() for i in self.table.selectedIndexes()})

    def move_selected(self, to_lonlat) -> bool:  # noqa: ANN001 - a function of the (n, 2) lon/lat corners
        """Move the selected edits' corners through `to_lonlat` as one undoable edit."""
        rows = self.selected()
        if not rows:
            return False
        after = [dict(e, lonlat=[list(map(float, v)) for v in to_lonlat(e["lonlat"])]) if k in rows else e
                 for k, e in enumerate(self.edits)]
        self.stack.push(Swap(self._apply, list(self.edits), after, "move edit"))
        return True

    def _toggled(self, on: bool) -> None:
        if not on:  # left without Finish: the corners drawn so far are dropped
            self.vertices = []
            self.finish_button.setEnabled(False)
        self.drawing_changed.emit(on)

    def _show(self, edits: list[dict]) -> None:
        self.edits = [dict(e) for e in edits]
        self.table.setRowCount(len(self.edits))
        for k, e in enumerate(self.edits):
            for col, text in enumerate((e["kind"], str(len(e["lonlat"])), e.get("reason", ""), e.get("date", ""))):
                self.table.setItem(k, col, QTableWidgetItem(text))

    def _apply(self, edits: list[dict]) -> None:
        self._show(edits)
        self.changed.emit(list(self.edits))
