"""Default QGIS styles for each GeoPackage layer, in the `layer_styles` table QGIS reads.

QGIS applies the style marked useAsDefault when it opens a layer, so the map opens styled
with no project file. The table layout is QGIS's own, and it is registered in gpkg_contents as
an attributes table so that the file stays valid for validate_gpkg.py.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

# Colours as QGIS writes them: r,g,b,a. They match the KML styles.
FILL = {
    "coverage": ("200,200,200,90", "150,150,150,255"),
    "navigable": ("60,200,60,140", "20,120,20,255"),
    "unknown": ("90,90,90,150", "60,60,60,255"),
    "obstacles_positive": ("220,30,30,200", "140,0,0,255"),
    "obstacles_negative": ("140,0,140,200", "80,0,80,255"),
    "appeared": ("255,215,0,110", "255,215,0,255"),
    "disappeared": ("0,255,255,50", "0,200,200,255"),
}


def _fill_symbol(name: str, fill: str, outline: str) -> str:
    return (f'<symbol type="fill" name="{name}" alpha="1" clip_to_extent="1" force_rhr="0">'
            '<layer class="SimpleFill" enabled="1" locked="0" pass="0"><Option type="Map">'
            f'<Option name="color" type="QString" value="{fill}"/>'
            f'<Option name="outline_color" type="QString" value="{outline}"/>'
            '<Option name="outline_width" type="QString" value="0.3"/>'
            '<Option name="outline_width_unit" type="QString" value="MM"/>'
            '<Option name="style" type="QString" value="solid"/></Option></layer></symbol>')


def _line_symbol(colour: str, width: float) -> str:
    return ('<symbol type="line" name="0" alpha="1" clip_to_extent="1" force_rhr="0">'
            '<layer class="SimpleLine" enabled="1" locked="0" pass="0"><Option type="Map">'
            f'<Option name="line_color" type="QString" value="{colour}"/>'
            f'<Option name="line_width" type="QString" value="{width}"/>'
            '<Option name="line_width_unit" type="QString" value="MM"/></Option></layer></symbol>')


def _marker_symbol(colour: str, size: float) -> str:
    return ('<symbol type="marker" name="0" alpha="1" clip_to_extent="1" force_rhr="0">'
            '<layer class="SimpleMarker" enabled="1" locked="0" pass="0"><Option type="Map">'
            f'<Option name="color" type="QString" value="{colour}"/>'
            '<Option name="name" type="QString" value="circle"/>'
            f'<Option name="size" type="QString" value="{size}"/>'
            '<Option name="outline_color" type="QString" value="60,60,60,255"/></Option></layer></symbol>')


def _qml(renderer: str) -> str:
    return ("<!DOCTYPE qgis PUBLIC 'http://mrcc.com/qgis.dtd' 'SYSTEM'>"
            f'<qgis version="3.28.0" styleCategories="Symbology">{renderer}</qgis>')


def _single(symbol: str) -> str:
    return _qml(f'<renderer-v2 type="singleSymbol" symbollevels="0" enableorderby="0" forceraster="0"><symbols>{symbol}</symbols></renderer-v2>')


def _categorised(attr: str, categories: list[tuple[str, str, str]]) -> str:
    """A fill per value of `attr`: (value, legend label, FILL key) each."""
    cats = "".join(f'<category value="{v}" symbol="{k}" label="{label}" render="true"/>'
                   for k, (v, label, _) in enumerate(categories))
    syms = "".join(_fill_symbol(str(k), *FILL[key]) for k, (_, _, key) in enumerate(categories))
    return _qml(f'<renderer-v2 type="categorizedSymbol" attr="{attr}" symbollevels="0" enableorderby="0" forceraster="0">'
                f'<categories>{cats}</categories><symbols>{syms}</symbols></renderer-v2>')


def layer_qml(layer: str) -> str | None:
    if layer in ("coverage", "navigable", "unknown"):
        return _single(_fill_symbol("0", *FILL[layer]))
    if layer == "obstacles":
        return _categorised("kind", [("positive", "positive (poles, walls, benches)", "obstacles_positive"),
                                     ("negative", "negative (drop-offs, pits, stairs down)", "obstacles_negative")])
    if layer == "trajectory":
        return _single(_line_symbol("30,80,255,255", 0.8))
    if layer == "trajectory_poses":
        return _single(_marker_symbol("30,80,255,180", 1.2))
    if layer == "gps_fixes":
        return _single(_marker_symbol("240,190,0,255", 1.8))
    if layer == "control_points":
        return _single(_marker_symbol("255,0,255,255", 2.6))
    if layer == "edits":
        return _single(_line_symbol("255,165,0,255", 0.9))
    if layer == "changes":
        return _categorised("change", [("appeared", "appeared", "appeared"), ("disappeared", "disappeared", "disappeared")])
    if layer == "surveys":
        return _single(_line_symbol("30,80,255,255", 0.8))
    return None


def add_layer_styles(gpkg: Path, layers: list[str], stamp: str = "2000-01-01T00:00:00.000Z") -> None:
    """Insert one default style per layer; `stamp` is fixed so the same inputs give the same file."""
    con = sqlite3.connect(gpkg)
    try:
        con.execute("""CREATE TABLE IF NOT EXISTS layer_styles (
            id INTEGER PRIMARY KEY AUTOINCREMENT, f_table_catalog TEXT(256), f_table_schema TEXT(256),
            f_table_name TEXT(256), f_geometry_column TEXT(256), styleName TEXT(30), styleQML TEXT, styleSLD TEXT,
            useAsDefault BOOLEAN, description TEXT, owner TEXT(30), ui TEXT(30), update_time DATETIME)""")
        con.execute("INSERT OR REPLACE INTO gpkg_contents (table_name, data_type, identifier, description, last_change) "
                    "VALUES ('layer_styles', 'attributes', 'layer_styles', 'QGIS default styles', ?)", (stamp,))
        for layer in layers:
            qml = layer_qml(layer)
            if qml is None:
                continue
            geom = con.execute("SELECT column_name FROM gpkg_geometry_columns WHERE table_name = ?", (layer,)).fetchone()
            con.execute("INSERT INTO layer_styles (f_table_catalog, f_table_schema, f_table_name, f_geometry_column, styleName, "
                        "styleQML, styleSLD, useAsDefault, description, owner, ui, update_time) "
                        "VALUES ('', '', ?, ?, ?, ?, '', 1, 'navgis default', '', '', ?)",
                        (layer, geom[0] if geom else "geom", f"navgis {layer}", qml, stamp))
        con.commit()
    finally:
        con.close()
