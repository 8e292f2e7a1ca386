"""navgis: campus surveys (2D lasers, GPS, odometry) to georeferenced navigability maps."""

__version__ = "0.1.0"
