"""The app's own settings (not a survey's config): the web basemaps' cache size, the CRS a new
survey exports in, and the units measurements are shown in. Kept in the user's settings file
(NAVGIS_SETTINGS_DIR moves it; the tests use their own)."""

from __future__ import annotations

from dataclasses import dataclass

from PySide6.QtCore import QSettings
from PySide6.QtWidgets import QComboBox, QDialog, QFormLayout, QLabel, QLineEdit, QPushButton, QSpinBox

from .dialogs import lay_out, problem_label

FEET = 0.3048


@dataclass(frozen=True)
class AppSettings:
    cache_mb: int = 500
    default_crs: str = "EPSG:4326"
    units: str = "metric"          # or "imperial": lengths in feet, areas in square feet

    @classmethod
    def read(cls, q: QSettings) -> "AppSettings":
        d = cls()
        try:
            mb = int(q.value("basemap/cache_mb", d.cache_mb))
        except (TypeError, ValueError):
            mb = d.cache_mb
        units = str(q.value("display/units", d.units))
        return cls(max(10, mb), str(q.value("export/default_crs", d.default_crs)) or d.default_crs,
                   units if units in ("metric", "imperial") else d.units)

    def write(self, q: QSettings) -> None:
        q.setValue("basemap/cache_mb", self.cache_mb)
        q.setValue("export/default_crs", self.default_crs)
        q.setValue("display/units", self.units)

    def length(self, metres: float) -> str:
        return f"{metres / FEET:.3f} ft" if self.units == "imperial" else f"{metres:.3f} m"

    def area(self, m2: float) -> str:
        return f"{m2 / FEET ** 2:.3f} ft²" if self.units == "imperial" else f"{m2:.3f} m²"


class SettingsDialog(QDialog):
    def __init__(self, current: AppSettings, cache_bytes: int, clear_cache, parent=None) -> None:  # noqa: ANN001
        super().__init__(parent)
        self.setWindowTitle("Settings")
        self.cache = QSpinBox()
        self.cache.setRange(10, 100_000)
        self.cache.setSuffix(" MB")
        self.cache.setValue(current.cache_mb)
        self.cache.setToolTip("The web basemaps' tile cache, shared by every project; the least recently used go first")
        self.used = QLabel(f"{cache_bytes / 2**20:.1f} MB in use")
        clear = QPushButton("Empty the cache")
        clear.clicked.connect(lambda: self.used.setText(f"{clear() / 2**20:.1f} MB in use"))
        self.crs = QLineEdit(current.default_crs)
        self.crs.setToolTip("export.crs for a survey opened without a project: EPSG:4326, 'utm' or any CRS pyproj knows")
        self.units = QComboBox()
        self.units.addItems(["metric", "imperial"])
        self.units.setCurrentText(current.units)
        self.problem = problem_label()
        form = QFormLayout()
        form.addRow("Basemap cache", self.cache)
        form.addRow("", self.used)
        form.addRow("", clear)
        form.addRow("Default export CRS", self.crs)
        form.addRow("Units of measures", self.units)
        lay_out(self, form, self.problem)
        self.value: AppSettings | None = None

    def accept(self) -> None:
        from ..config import ExportConfig

        crs = self.crs.text().strip()
        if crs.lower() != "utm":
            from pyproj import CRS
            from pyproj.exceptions import CRSError

            try:
                CRS.from_user_input(crs)
            except CRSError:
                self.problem.setText(f"{crs!r} is not a CRS pyproj knows (e.g. EPSG:4326, utm, EPSG:3763)")
                return
        ExportConfig(crs=crs)
        self.value = AppSettings(self.cache.value(), crs, self.units.currentText())
        super().accept()
