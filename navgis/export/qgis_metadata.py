"""Layer metadata QGIS shows in its Metadata tab, in the GeoPackage's gpkg_metadata table.

GDAL writes the dataset's key/value metadata there in its own XML, which QGIS does not read as
layer metadata: its Metadata tab stayed blank. QGIS reads (and writes) one record per layer with
md_standard_uri 'http://mrcc.com/qgis.dtd', its own metadata XML, referenced from
gpkg_metadata_reference with the layer's table name. Written by hand with sqlite3 because no
library writes QGIS's metadata format outside QGIS; the layout follows QgsLayerMetadata's XML.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

QGIS_METADATA_URI = "http://mrcc.com/qgis.dtd"

_TABLES = """
CREATE TABLE IF NOT EXISTS gpkg_extensions (
  table_name TEXT, column_name TEXT, extension_name TEXT NOT NULL, definition TEXT NOT NULL, scope TEXT NOT NULL,
  CONSTRAINT ge_tce UNIQUE (table_name, column_name, extension_name));
CREATE TABLE IF NOT EXISTS gpkg_metadata (
  id INTEGER CONSTRAINT m_pk PRIMARY KEY ASC NOT NULL,
  md_scope TEXT NOT NULL DEFAULT 'dataset',
  md_standard_uri TEXT NOT NULL,
  mime_type TEXT NOT NULL DEFAULT 'text/xml',
  metadata TEXT NOT NULL DEFAULT '');
CREATE TABLE IF NOT EXISTS gpkg_metadata_reference (
  reference_scope TEXT NOT NULL,
  table_name TEXT,
  column_name TEXT,
  row_id_value INTEGER,
  timestamp DATETIME NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ','now')),
  md_file_id INTEGER NOT NULL,
  md_parent_id INTEGER,
  CONSTRAINT crmr_mfi_fk FOREIGN KEY (md_file_id) REFERENCES gpkg_metadata(id),
  CONSTRAINT crmr_mpi_fk FOREIGN KEY (md_parent_id) REFERENCES gpkg_metadata(id));
"""
_EXTENSION = "http://www.geopackage.org/spec120/#extension_metadata"


def layer_metadata_xml(layer: str, title: str, abstract: str, meta: dict[str, str], licence: str) -> str:
    """QGIS's layer metadata: title, abstract, keywords, the survey's dates, its history (how the
    map was made and placed) and the licence."""
    history = [f"Localised by {meta.get('localisation', '?')}; terrain by {meta.get('terrain_method', '?')}.",
               f"Georeferenced by {meta.get('georef_method', '?')}"
               + (f", GPS fit RMSE {meta['georef_rmse_m']} m" if meta.get("georef_rmse_m") else "")
               + (f", position ±{meta['georef_position_sigma_m']} m and rotation ±{meta['georef_gamma_sigma_deg']}°"
                  if meta.get("georef_position_sigma_m") else "") + ".",
               f"Made by navgis {meta.get('navgis_version', '')} from survey {meta.get('survey_hash', '?')}."]
    if meta.get("basemap"):
        history.append(f"Aligned against the basemap {meta['basemap']}"
                       + (f" ({meta['basemap_attribution']})" if meta.get("basemap_attribution") else "") + ".")
    dates = ""
    if meta.get("survey_start_utc"):
        start = meta["survey_start_utc"].replace(" ", "T")
        dates = f'<dates><date type="Created" value={quoteattr(start)}/></dates>'
    rights = f"<licenses><license>{escape(licence)}</license></licenses>" if licence else "<licenses/>"
    return ("<!DOCTYPE qgis PUBLIC 'http://mrcc.com/qgis.dtd' 'SYSTEM'>\n"
            '<qgis version="3.22.0">'
            f"<identifier>{escape(layer)}</identifier><parentidentifier></parentidentifier><language>en</language>"
            f"<type>dataset</type><title>{escape(title)}</title><abstract>{escape(abstract)}</abstract>"
            '<keywords vocabulary="navgis"><keyword>navigability</keyword><keyword>obstacles</keyword>'
            f"<keyword>{escape(layer)}</keyword></keywords>"
            + "".join(f"<history>{escape(h)}</history>" for h in history)
            + f"{dates}<fees></fees>{rights}<encoding></encoding></qgis>")


def add_layer_metadata(path: Path, layers: dict[str, tuple[str, str]], meta: dict[str, str], stamp: str,
                       licence: str = "") -> None:
    """One QGIS metadata record per layer: `layers` maps a table name to (title, abstract)."""
    con = sqlite3.connect(path)
    try:
        con.executescript(_TABLES)
        for table in ("gpkg_metadata", "gpkg_metadata_reference"):
            if not con.execute("SELECT 1 FROM gpkg_extensions WHERE table_name = ? AND extension_name = 'gpkg_metadata'",
                               (table,)).fetchone():
                con.execute("INSERT INTO gpkg_extensions VALUES (?, NULL, 'gpkg_metadata', ?, 'read-write')",
                            (table, _EXTENSION))
        for table, (title, abstract) in layers.items():
            cur = con.execute("INSERT INTO gpkg_metadata (md_scope, md_standard_uri, mime_type, metadata) "
                              "VALUES ('dataset', ?, 'text/xml', ?)",
                              (QGIS_METADATA_URI, layer_metadata_xml(table, title, abstract, meta, licence)))
            con.execute("INSERT INTO gpkg_metadata_reference VALUES ('table', ?, NULL, NULL, ?, ?, NULL)",
                        (table, stamp, cur.lastrowid))
        con.commit()
    finally:
        con.close()
