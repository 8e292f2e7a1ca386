"""What a click on the map says: the feature's attributes (identify), or the ground's profile along a
drawn line (the Slope tool), with its rise and grades."""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QLabel, QVBoxLayout, QWidget

from ..export.kml import describe


class InspectPanel(QWidget):
    def __init__(self) -> None:
        super().__init__()
        self.text = QLabel("Click a feature on the map to see what it is.")
        self.text.setWordWrap(True)
        self.text.setAlignment(Qt.AlignmentFlag.AlignTop | Qt.AlignmentFlag.AlignLeft)
        self.text.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.profile = pg.PlotWidget(background="w")
        self.profile.setLabel("bottom", "along the line (m)")
        self.profile.setLabel("left", "ground height (m)")
        self.profile.setMinimumHeight(140)
        self.profile.hide()
        lay = QVBoxLayout(self)
        lay.addWidget(self.text)
        lay.addWidget(self.profile, 1)
        self.attributes: dict = {}

    def show_feature(self, layer: str | None, attrs: dict | None) -> None:
        self.profile.hide()
        self.attributes = dict(attrs or {}, layer=layer) if layer else {}
        if layer is None:
            self.text.setText("Nothing here: outside what the survey saw.")
            return
        title = f"obstacle {attrs['index'] + 1}" if "index" in (attrs or {}) else layer  # numbered as the status line does
        rows = "".join(f"<tr><td>{k}</td><td>{_fmt(v)}</td></tr>" for k, v in (attrs or {}).items() if k != "index")
        self.text.setText(f"<b>{title}</b><br>{describe(layer, attrs or {})}<table>{rows}</table>")

    def show_profile(self, profile, summary: str) -> None:  # noqa: ANN001 - a geometry.inspect.SlopeProfile
        self.text.setText(summary)
        self.profile.clear()
        ok = np.isfinite(profile.height_m)
        self.profile.plot(profile.distance_m[ok], profile.height_m[ok], pen=None, symbol="o", symbolSize=3,
                          symbolBrush=(60, 60, 60))
        self.profile.show()


def _fmt(v: object) -> str:
    return f"{v:.3f}" if isinstance(v, float) else str(v)
