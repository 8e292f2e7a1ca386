"""The Parameters panel, generated from the config models: one editor per key, the key's
description as its tooltip, its pydantic limits as the editor's bounds. Nothing here names a
key, so a key added to config.py appears here by itself."""

from __future__ import annotations

import types
import typing
from typing import Any, Literal, get_args, get_origin

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (QCheckBox, QComboBox, QDoubleSpinBox, QFormLayout, QGroupBox, QLabel, QLineEdit,
                               QScrollArea, QSpinBox, QVBoxLayout, QWidget)

from ..config import NavgisConfig, config_from_dict, merged, preset_of, preset_table
from ..errors import ConfigError
from ..presets import PRESET_HELP, PRESETS

UNSET = "unset"
CUSTOM = "custom"


def _bounds(field: Any, step: float) -> tuple[float | None, float | None]:
    """pydantic's Field(ge=, gt=, le=, lt=) as inclusive spin-box limits (a strict one moves by `step`)."""
    lo = hi = None
    for m in field.metadata:
        if getattr(m, "ge", None) is not None:
            lo = float(m.ge)
        if getattr(m, "gt", None) is not None:
            lo = float(m.gt) + step
        if getattr(m, "le", None) is not None:
            hi = float(m.le)
        if getattr(m, "lt", None) is not None:
            hi = float(m.lt) - step
    return lo, hi


def _scalar(annotation: Any) -> tuple[Any, bool]:
    """(the scalar type, whether None is allowed), or (None, _) for what the panel does not edit."""
    optional = False
    if get_origin(annotation) in (typing.Union, types.UnionType):
        args = [a for a in get_args(annotation) if a is not type(None)]
        optional = len(args) < len(get_args(annotation))
        annotation = args[0] if len(args) == 1 else None
    if annotation in (bool, int, float, str) or get_origin(annotation) is Literal:
        return annotation, optional
    return None, optional


class ParametersPanel(QScrollArea):
    changed = Signal(object)  # the new NavgisConfig

    def __init__(self, config: NavgisConfig) -> None:
        super().__init__()
        self.setWidgetResizable(True)
        self.editors: dict[str, QWidget] = {}
        self._config = config
        body = QWidget()
        lay = QVBoxLayout(body)
        self.preset = QComboBox()
        self.preset.addItems([*PRESETS, CUSTOM])
        for k, name in enumerate(PRESETS):
            self.preset.setItemData(k, PRESET_HELP[name], Qt.ItemDataRole.ToolTipRole)
        self.preset.setToolTip("A named method set: 'navgis' (the defaults) or 'thesis' (the originating thesis's "
                               "method); 'custom' when the methods are a mix")
        self.preset.currentTextChanged.connect(self._on_preset)
        top = QFormLayout()
        top.addRow("Preset", self.preset)
        lay.addLayout(top)
        for section_name in NavgisConfig.model_fields:
            section = getattr(config, section_name)
            box = QGroupBox(readable(section_name))
            form = QFormLayout(box)
            for key, field in type(section).model_fields.items():
                editor = self._editor(field, getattr(section, key), key)
                if editor is None:
                    continue
                tip = f"{field.description or ''}\n\n[{section_name}] {key}  (--set {section_name}.{key}=…)".strip()
                editor.setToolTip(tip)
                label = QLabel(readable(key))
                label.setToolTip(tip)         # the label says what it is; hovering it says the rest
                self.editors[f"{section_name}.{key}"] = editor
                form.addRow(label, editor)
            lay.addWidget(box)
        lay.addStretch(1)
        self.setWidget(body)
        self._show_preset()

    def _show_preset(self) -> None:
        self.preset.blockSignals(True)
        self.preset.setCurrentText(preset_of(self._config) or CUSTOM)
        self.preset.blockSignals(False)

    def _on_preset(self, name: str) -> None:
        """A preset's keys over the config in force (the other keys are kept), as `--preset` does."""
        if name == CUSTOM:
            self._show_preset()  # custom is what a mix is called, not something to choose
            return
        data = merged(self._config.model_dump(mode="python"), preset_table(name))
        self.set_config(config_from_dict(data, f"preset {name}"))
        self.changed.emit(self._config)

    def _editor(self, field: Any, value: Any, key: str = "") -> QWidget | None:
        kind, optional = _scalar(field.annotation)
        lo, hi = _bounds(field, 1.0 if kind is int else 1e-4)
        if kind is bool:
            w = QCheckBox()
            w.setChecked(bool(value))
            w.toggled.connect(self._emit)
        elif get_origin(kind) is Literal:
            w = QComboBox()
            w.addItems([str(v) for v in get_args(kind)])
            w.setCurrentText(str(value))
            w.currentTextChanged.connect(self._emit)
        elif kind in (int, float):
            w = QSpinBox() if kind is int else QDoubleSpinBox()
            if kind is float:  # a latitude or longitude to 1e-8 deg (1 mm); what is shown is never written back
                w.setDecimals(8 if key.endswith(("lat_deg", "lon_deg")) else 4)
            big = 2_000_000_000 if kind is int else 1e9
            lo_, hi_ = (lo if lo is not None else -big), (hi if hi is not None else big)
            if optional:  # the lowest value stands for "unset", as Qt spin boxes do it
                lo_ -= 1
                w.setSpecialValueText(UNSET)
            w.setRange(int(lo_) if kind is int else lo_, int(hi_) if kind is int else hi_)
            w.setValue((int(lo_) if kind is int else lo_) if value is None else value)
            w.valueChanged.connect(self._emit)
        elif kind is str:
            w = QLineEdit("" if value is None else str(value))
            if optional:
                w.setPlaceholderText(UNSET)   # empty is unset (a project once stored the string "None")
            w.editingFinished.connect(self._emit)
        else:
            return None
        w.setProperty("optional", optional)
        return w

    def values(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, w in self.editors.items():
            if isinstance(w, QCheckBox):
                v: Any = w.isChecked()
            elif isinstance(w, QComboBox):
                v = w.currentText()
            elif isinstance(w, (QSpinBox, QDoubleSpinBox)):
                v = None if w.property("optional") and w.value() == w.minimum() else w.value()
            else:
                v = None if w.property("optional") and not w.text().strip() else w.text()
            out[key] = v
        return out

    def config(self) -> NavgisConfig:
        """The config in force with the values the user changed in the panel. An editor that still
        shows the config's value (a spin box shows it rounded) leaves the value at full precision:
        writing back what a widget shows moved an aligned survey by metres (40.6331 for 40.63307533)."""
        data = self._config.model_dump(mode="python")
        for key, v in self.values().items():
            section, name = key.split(".")
            if v != self._shown(self.editors[key], data[section][name]):
                data[section][name] = v
        return config_from_dict(data, "the Parameters panel")

    @staticmethod
    def _shown(w: QWidget, value: Any) -> Any:
        """What editor `w` shows for `value`, in the form `values()` reads it back."""
        if isinstance(w, QDoubleSpinBox):
            return None if value is None and w.property("optional") else round(float(value), w.decimals())
        if isinstance(w, QSpinBox) and value is None and w.property("optional"):
            return None
        if isinstance(w, QLineEdit) and value is None and w.property("optional"):
            return None
        if isinstance(w, (QComboBox, QLineEdit)):
            return str(value)
        return value

    def current(self) -> NavgisConfig:
        """The config the panel last showed or made."""
        return self._config

    def set_config(self, config: NavgisConfig) -> None:
        self._config = config
        for key, w in self.editors.items():
            section, name = key.split(".")
            v = getattr(getattr(config, section), name)
            w.blockSignals(True)
            if isinstance(w, QCheckBox):
                w.setChecked(bool(v))
            elif isinstance(w, QComboBox):
                w.setCurrentText(str(v))
            elif isinstance(w, (QSpinBox, QDoubleSpinBox)):
                w.setValue(w.minimum() if v is None else v)
            else:
                w.setText("" if v is None else str(v))
            w.blockSignals(False)
        self._show_preset()

    def _emit(self, *_: Any) -> None:
        try:
            self._config = self.config()
        except ConfigError as err:  # a combination the models refuse: say so, keep the last good config
            self.setToolTip(str(err))
            return
        self.setToolTip("")
        self._show_preset()
        self.changed.emit(self._config)



UNITS = (("_m2", "m²"), ("_mps", "m/s"), ("_rps", "rad/s"), ("_deg", "°"), ("_rad", "rad"), ("_hz", "Hz"),
         ("_ms", "ms"), ("_m", "m"), ("_s", "s"))
WORDS = {"gps": "GPS", "crs": "CRS", "ransac": "RANSAC", "utm": "UTM", "kml": "KML", "xyz": "XYZ", "lat": "latitude",
         "lon": "longitude", "e": "east", "n": "north", "id": "ID", "imports": "reading recordings"}


def readable(key: str) -> str:
    """A config key as a label: words, capitalised, with its unit ('map_update_distance_m' ->
    'Map update distance (m)'); the raw key stays in the tooltip, for --set and config files."""
    unit = ""
    for suffix, name in UNITS:
        if key.endswith(suffix) and len(key) > len(suffix):
            key, unit = key[: -len(suffix)], name
            break
    words = [WORDS.get(w, w) for w in key.split("_") if w]
    text = " ".join(words)
    text = text[:1].upper() + text[1:]
    return f"{text} ({unit})" if unit else text
