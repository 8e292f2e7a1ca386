"""Survey files: navgis's own MCAP format, and (see the import issue) other recordings."""
