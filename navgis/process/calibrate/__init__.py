"""Self-calibration: the rig (laser mounts and clocks, odometry, GPS lever arm and latency) estimated
from a survey itself, with which parameters it could observe (`navgis calibrate`, `navgis info`)."""
