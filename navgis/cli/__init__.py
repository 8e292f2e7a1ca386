"""The `navgis` command line: thin click adapters over the core's functions."""
