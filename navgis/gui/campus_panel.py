"""The app's campus: a campus project's surveys listed (date, length, how each was placed, its colour
on the map, shown or hidden), a survey added, one aligned by hand, the campus rebuilt, and the fused map
drawn and exported exactly as `navgis export --project` builds and writes it (the same store, the same
functions)."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QBrush, QColor
from PySide6.QtWidgets import (QFileDialog, QHBoxLayout, QLabel, QPushButton, QTableWidget, QTableWidgetItem,
                               QVBoxLayout, QWidget)

COLUMNS = ("", "survey", "started (UTC)", "length (m)", "placed by")


def _rgb(colour: str) -> tuple[int, int, int]:
    return int(colour[1:3], 16), int(colour[3:5], 16), int(colour[5:7], 16)


class CampusPanel(QWidget):
    visibility_changed = Signal(str, bool)      # a survey's name, shown
    add_requested = Signal(Path)
    rebuild_requested = Signal()
    align_toggled = Signal(str, bool)           # a survey's name; on: its drag starts, off: it ends (and applies)
    unalign_requested = Signal(str)             # a survey's name: placed as the campus places it again

    def __init__(self) -> None:
        super().__init__()
        self.aligning = ""      # the survey being aligned by hand, while the drag is on
        self.title = QLabel("Open a campus project (File > Open project) to list its surveys.")
        self.title.setWordWrap(True)
        self.table = QTableWidget(0, len(COLUMNS))
        self.table.setHorizontalHeaderLabels(COLUMNS)
        self.table.verticalHeader().hide()
        self.table.itemChanged.connect(self._on_item)
        self.add_button = QPushButton("Add survey…")
        self.rebuild_button = QPushButton("Rebuild")
        self.add_button.clicked.connect(self._add_dialog)
        self.rebuild_button.clicked.connect(self.rebuild_requested.emit)
        # one survey aligned by hand: dragged on the map against the others or the basemap, then rebuilt
        self.align_button = QPushButton("Align by hand")
        self.align_button.setCheckable(True)
        self.align_button.setToolTip("drag the selected survey (the cross moves it, the circle turns it); "
                                     "press again to place it there and rebuild")
        self.unalign_button = QPushButton("Clear hand placement")
        self.unalign_button.setToolTip("place the selected survey by registration and GPS again, and rebuild")
        self.align_button.toggled.connect(self._on_align)
        self.unalign_button.clicked.connect(lambda: self.unalign_requested.emit(self.selected()))
        self.point_button = QPushButton("Add control point")
        self.point_button.setCheckable(True)
        self.point_button.setToolTip("click a place on the selected survey, then where it truly is (an orthophoto's): "
                                     "the campus is moved to put it there, and rebuilt")
        self.table.itemSelectionChanged.connect(self._on_selection)
        row = QHBoxLayout()
        row.addWidget(self.add_button)
        row.addWidget(self.rebuild_button)
        hand = QHBoxLayout()
        hand.addWidget(self.align_button)
        hand.addWidget(self.unalign_button)
        hand.addWidget(self.point_button)
        lay = QVBoxLayout(self)
        lay.addWidget(self.title)
        lay.addWidget(self.table, 1)
        lay.addLayout(hand)
        lay.addLayout(row)
        self._on_selection()
        self.setEnabled(False)

    def set_campus(self, campus, project: Path) -> None:  # noqa: ANN001 - a navgis.campus.Campus
        from ..campus import colour, path_length_m

        self.table.blockSignals(True)
        self.table.setRowCount(len(campus.surveys))
        for k, p in enumerate(campus.surveys):
            show = QTableWidgetItem()
            show.setFlags(Qt.ItemFlag.ItemIsUserCheckable | Qt.ItemFlag.ItemIsEnabled)
            show.setCheckState(Qt.CheckState.Checked)
            show.setBackground(QBrush(QColor(*_rgb(colour(k)))))
            show.setData(Qt.ItemDataRole.UserRole, p.name)
            show.setToolTip("show or hide this survey's path and the obstacles it saw last")
            self.table.setItem(k, 0, show)
            for c, text in enumerate((p.name, p.start.replace("T", " ").rstrip("Z"), f"{path_length_m(p):,.0f}",
                                      p.placed_by), start=1):
                item = QTableWidgetItem(text)
                item.setFlags(Qt.ItemFlag.ItemIsEnabled | Qt.ItemFlag.ItemIsSelectable)
                if c == 1 and p.note:
                    item.setToolTip(p.note)
                self.table.setItem(k, c, item)
        self.table.resizeColumnsToContents()
        self.table.blockSignals(False)
        changes = len(campus.fused.changes)
        self.title.setText(f"{project.name}: {len(campus.surveys)} surveys, {len(campus.fused.layers.obstacles)} "
                           f"obstacles, {changes} change{'s' if changes != 1 else ''}, {len(campus.tiles)} tiles")
        self.setEnabled(True)

    def shown(self) -> dict[str, bool]:
        out = {}
        for k in range(self.table.rowCount()):
            item = self.table.item(k, 0)
            out[item.data(Qt.ItemDataRole.UserRole)] = item.checkState() == Qt.CheckState.Checked
        return out

    def _row(self, name: str) -> int | None:
        """The row of survey `name` (None: not listed)."""
        return next((k for k in range(self.table.rowCount())
                     if self.table.item(k, 0).data(Qt.ItemDataRole.UserRole) == name), None)

    def set_shown(self, name: str, on: bool) -> None:
        k = self._row(name)
        if k is not None:
            self.table.item(k, 0).setCheckState(Qt.CheckState.Checked if on else Qt.CheckState.Unchecked)

    def selected(self) -> str:
        """The selected survey's name ("" when none is)."""
        rows = {i.row() for i in self.table.selectedItems()}
        item = self.table.item(min(rows), 0) if rows else None
        return item.data(Qt.ItemDataRole.UserRole) if item is not None else ""

    def select(self, name: str) -> None:
        k = self._row(name)
        if k is not None:
            self.table.selectRow(k)

    def _on_selection(self) -> None:
        some = bool(self.selected())
        self.align_button.setEnabled(some or self.align_button.isChecked())
        self.unalign_button.setEnabled(some and not self.align_button.isChecked())
        self.point_button.setEnabled(some or self.point_button.isChecked())

    def _on_align(self, on: bool) -> None:
        name = self.aligning if not on else self.selected()
        self.aligning = name if on else ""
        self.table.setEnabled(not on)      # the survey being dragged stays the selected one
        self.unalign_button.setEnabled(not on and bool(self.selected()))
        if name:
            self.align_toggled.emit(name, on)

    def end_align(self) -> None:
        """Leave the drag without applying it (the campus is being built again, or another one opened)."""
        self.align_button.blockSignals(True)
        self.align_button.setChecked(False)
        self.align_button.blockSignals(False)
        self.aligning = ""
        self.table.setEnabled(True)
        self.point_button.setChecked(False)
        self._on_selection()

    def _on_item(self, item: QTableWidgetItem) -> None:
        if item.column() == 0:
            self.visibility_changed.emit(item.data(Qt.ItemDataRole.UserRole), item.checkState() == Qt.CheckState.Checked)

    def _add_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Add a survey to the campus", "",
                                              "Surveys (*.mcap *.bag *.db3 *.clf *.log *.gz *.bz2);;All files (*)")
        if path:
            self.add_requested.emit(Path(path))

