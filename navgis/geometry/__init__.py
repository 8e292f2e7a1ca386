"""Geometry: obstacle and navigable polygons, rasters, georeferencing."""
