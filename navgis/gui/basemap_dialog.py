"""Add a web map service as the basemap: its kind, URL, layer and attribution."""

from __future__ import annotations

from pydantic import ValidationError
from PySide6.QtWidgets import QComboBox, QDialog, QFormLayout, QLineEdit, QSpinBox

from ..config import BasemapConfig
from .dialogs import lay_out, problem_label

KINDS = {"XYZ tiles": "xyz", "TMS tiles": "tms", "WMTS": "wmts", "WMS": "wms"}
HINTS = {"xyz": "https://tile.example.org/{z}/{x}/{y}.png",
         "tms": "https://tms.example.org/{z}/{x}/{y}.png (rows counted from the south)",
         "wmts": "https://example.org/wmts/1.0.0/WMTSCapabilities.xml",
         "wms": "https://example.org/wms? (GetMap is asked of it)"}


class ServiceDialog(QDialog):
    def __init__(self, parent=None, current: BasemapConfig | None = None) -> None:  # noqa: ANN001
        super().__init__(parent)
        self.setWindowTitle("Add basemap service")
        self.kind = QComboBox()
        self.kind.addItems(list(KINDS))
        self.url = QLineEdit()
        self.layer = QLineEdit()
        self.layer.setPlaceholderText("WMTS: its first layer when empty; WMS: required")
        self.name = QLineEdit()
        self.attribution = QLineEdit()
        self.attribution.setPlaceholderText("e.g. © OpenStreetMap contributors (shown on the map, as terms ask)")
        self.max_zoom = QSpinBox()
        self.max_zoom.setRange(0, 24)
        self.max_zoom.setValue(19)
        self.crs = QLineEdit("EPSG:3857")
        self.problem = problem_label()
        form = QFormLayout()
        for label, w in (("Kind", self.kind), ("URL", self.url), ("Layer", self.layer), ("Name", self.name),
                         ("Attribution", self.attribution), ("Deepest zoom", self.max_zoom), ("WMS CRS", self.crs)):
            form.addRow(label, w)
        lay_out(self, form, self.problem)
        self.kind.currentTextChanged.connect(lambda t: self.url.setPlaceholderText(HINTS[KINDS[t]]))
        self.url.setPlaceholderText(HINTS["xyz"])
        if current is not None and current.kind in KINDS.values():
            self.kind.setCurrentText(next(k for k, v in KINDS.items() if v == current.kind))
            for w, v in ((self.url, current.source), (self.layer, current.layer), (self.name, current.name),
                         (self.attribution, current.attribution), (self.crs, current.crs)):
                w.setText(v)
            self.max_zoom.setValue(current.max_zoom)
        self.value: BasemapConfig | None = None

    def service(self) -> BasemapConfig:
        """What the fields say, checked as the config checks it (raises ValidationError)."""
        return BasemapConfig(kind=KINDS[self.kind.currentText()], source=self.url.text().strip(),
                             layer=self.layer.text().strip(), name=self.name.text().strip(),
                             attribution=self.attribution.text().strip(), max_zoom=self.max_zoom.value(),
                             crs=self.crs.text().strip() or "EPSG:3857")

    def accept(self) -> None:
        try:
            self.value = self.service()
        except ValidationError as err:
            self.problem.setText("; ".join(e["msg"].removeprefix("Value error, ") for e in err.errors()))
            return
        super().accept()
