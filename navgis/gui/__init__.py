"""The PySide6 desktop app: a thin adapter over navgis.pipeline (see the desktop-app issue)."""
