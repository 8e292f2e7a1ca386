"""Typed, immutable values passed between navgis's stages. Times are int64 nanoseconds."""

from .base import values_equal
from .cloud import PointCloud, TerrainClass, TerrainLabels
from .georef import Georeference
from .gps import GpsFixes, NmeaLog
from .laser import URG_04LX, UTM_30LX, LaserScans, LaserSpec
from .layers import MapLayers, Obstacle
from .odometry import PoseOdometry, WheelOdometry
from .rig import LaserMount, Rig, atlas_2000, mount_matrix
from .survey import Survey
from .trajectory import Trajectory

__all__ = [
    "URG_04LX", "UTM_30LX", "Georeference", "GpsFixes", "LaserMount", "LaserScans", "LaserSpec",
    "MapLayers", "NmeaLog", "Obstacle", "PointCloud", "PoseOdometry", "Rig", "Survey", "TerrainClass", "TerrainLabels",
    "Trajectory", "WheelOdometry", "atlas_2000", "mount_matrix", "values_equal",
]
