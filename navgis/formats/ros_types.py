"""ROS 2 message types navgis records, from rosbags' typestore (no ROS install needed).

nmea_msgs and ackermann_msgs are standard ROS packages that rosbags does not ship: their
definitions are registered here from the upstream .msg text.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

EXTRA_MSGS = {
    "nmea_msgs/msg/Sentence": "std_msgs/Header header\nstring sentence\n",
    "ackermann_msgs/msg/AckermannDrive": (
        "float32 steering_angle\nfloat32 steering_angle_velocity\nfloat32 speed\nfloat32 acceleration\nfloat32 jerk\n"
    ),
    "ackermann_msgs/msg/AckermannDriveStamped": "std_msgs/Header header\nackermann_msgs/AckermannDrive drive\n",
}

LASER_SCAN = "sensor_msgs/msg/LaserScan"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
NMEA_SENTENCE = "nmea_msgs/msg/Sentence"
ACKERMANN = "ackermann_msgs/msg/AckermannDriveStamped"
NAV_SAT_FIX = "sensor_msgs/msg/NavSatFix"
ODOMETRY = "nav_msgs/msg/Odometry"
STRING = "std_msgs/msg/String"


@lru_cache(maxsize=1)
def typestore() -> Any:
    store = get_typestore(Stores.ROS2_HUMBLE)
    for name, text in EXTRA_MSGS.items():
        store.register(get_types_from_msg(text, name))
    return store


def header(stamp_ns: int, frame_id: str) -> Any:
    ts = typestore()
    Time = ts.types["builtin_interfaces/msg/Time"]
    Header = ts.types["std_msgs/msg/Header"]
    return Header(stamp=Time(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)), frame_id=frame_id)


def stamp_of(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
