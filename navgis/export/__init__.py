"""Exports: KML/KMZ for Google Earth and Maps, GeoPackage for QGIS, a PNG preview."""
