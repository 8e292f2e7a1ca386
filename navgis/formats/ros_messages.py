"""Build ROS 2 messages from navgis values, and a survey as one time-ordered message stream.

Shared by the MCAP survey writer and the ROS bag writers, so every container carries the same
messages.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterator
from typing import Any

import numpy as np

from ..model import LaserMount, Rig, Survey
from ..model.rotation import matrix_rpy, rpy_quaternions
from . import ros_types as rt

TOPIC_SCAN = "/navgis/{sensor}/scan"
TOPIC_NMEA = "/gps/nmea_sentence"
TOPIC_ODOM = "/vehicle/ackermann"
TOPIC_POSE_ODOM = "/odom"
TOPIC_TF_STATIC = "/tf_static"
TOPIC_EVENTS = "/navgis/capture/events"

Message = tuple[str, str, Any, int]  # topic, ROS 2 type name, message, stamp (ns)


def quaternion(m: np.ndarray) -> tuple[float, float, float, float]:
    qx, qy, qz, qw = rpy_quaternions(np.array(matrix_rpy(m)))[0]
    return float(qx), float(qy), float(qz), float(qw)


def tf_static(rig: Rig, stamp_ns: int) -> Any:
    T = rt.typestore().types
    transforms = []
    antenna = np.eye(4)
    antenna[:3, 3] = rig.gps_antenna_m
    frames = [(m.sensor, m.mount) for m in (rig.horizontal, rig.inclined) if m is not None] + [("gps", antenna)]
    for child, m in frames:
        qx, qy, qz, qw = quaternion(m)
        transforms.append(T["geometry_msgs/msg/TransformStamped"](
            header=rt.header(stamp_ns, "base_link"), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=float(m[0, 3]), y=float(m[1, 3]), z=float(m[2, 3])),
                rotation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw))))
    return T[rt.TF_MESSAGE](transforms=transforms)


def laser_scan(mount: LaserMount, stamp_ns: int, ranges: np.ndarray, intensities: np.ndarray | None) -> Any:
    s = mount.spec
    return rt.typestore().types[rt.LASER_SCAN](
        header=rt.header(stamp_ns, mount.sensor), angle_min=s.angle_min_rad, angle_max=s.angle_max_rad,
        angle_increment=s.angle_increment_rad, time_increment=s.time_increment_s, scan_time=s.scan_period_s,
        range_min=s.range_min_m, range_max=s.range_max_m, ranges=np.asarray(ranges, dtype=np.float32),
        intensities=np.asarray(intensities if intensities is not None else [], dtype=np.float32))


def nmea_sentence(stamp_ns: int, sentence: str) -> Any:
    return rt.typestore().types[rt.NMEA_SENTENCE](header=rt.header(stamp_ns, "gps"), sentence=sentence)


def ackermann(stamp_ns: int, speed_mps: float, steering_rad: float) -> Any:
    T = rt.typestore().types
    drive = T["ackermann_msgs/msg/AckermannDrive"](steering_angle=float(steering_rad), steering_angle_velocity=0.0,
                                                    speed=float(speed_mps), acceleration=0.0, jerk=0.0)
    return T[rt.ACKERMANN](header=rt.header(stamp_ns, "base_link"), drive=drive)


def odometry(stamp_ns: int, x: float, y: float, yaw: float, v: float, w: float) -> Any:
    T = rt.typestore().types
    g = "geometry_msgs/msg/"
    return T[rt.ODOMETRY](
        header=rt.header(stamp_ns, "odom"), child_frame_id="base_link",
        pose=T[g + "PoseWithCovariance"](
            pose=T[g + "Pose"](position=T[g + "Point"](x=x, y=y, z=0.0),
                               orientation=T[g + "Quaternion"](x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))),
            covariance=np.zeros(36)),
        twist=T[g + "TwistWithCovariance"](
            twist=T[g + "Twist"](linear=T[g + "Vector3"](x=v, y=0.0, z=0.0), angular=T[g + "Vector3"](x=0.0, y=0.0, z=w)),
            covariance=np.zeros(36)))


def survey_messages(survey: Survey) -> Iterator[Message]:
    """Every record of the survey as a ROS message, merged in time order (tf_static first)."""
    yield TOPIC_TF_STATIC, rt.TF_MESSAGE, tf_static(survey.rig, survey.time_span_ns()[0]), survey.time_span_ns()[0]

    def stream(stamps: np.ndarray, kind: int, payload: Any = None) -> Iterator[tuple[int, int, Any, int]]:
        return ((int(t), kind, payload, i) for i, t in enumerate(stamps))

    streams = []
    for kind, (scans, mount) in enumerate(((survey.horizontal, survey.rig.horizontal), (survey.inclined, survey.rig.inclined))):
        if scans is not None and mount is not None:
            streams.append(stream(scans.stamp_ns, kind, (mount, scans)))
    streams.append(stream(survey.nmea.stamp_ns, 2))
    if survey.odometry is not None:
        streams.append(stream(survey.odometry.stamp_ns, 3))
    if survey.pose_odometry is not None:
        streams.append(stream(survey.pose_odometry.stamp_ns, 4))
    for stamp, kind, payload, i in heapq.merge(*streams, key=lambda e: (e[0], e[1])):
        if kind < 2:
            mount, scans = payload
            yield (TOPIC_SCAN.format(sensor=mount.sensor), rt.LASER_SCAN,
                   laser_scan(mount, stamp, scans.ranges_m[i], None if scans.intensities is None else scans.intensities[i]), stamp)
        elif kind == 2:
            yield TOPIC_NMEA, rt.NMEA_SENTENCE, nmea_sentence(stamp, survey.nmea.sentences[i]), stamp
        elif kind == 3:
            o = survey.odometry
            yield TOPIC_ODOM, rt.ACKERMANN, ackermann(stamp, float(o.speed_mps[i]), float(o.steering_rad[i])), stamp
        else:
            po = survey.pose_odometry
            yield (TOPIC_POSE_ODOM, rt.ODOMETRY, odometry(stamp, float(po.x_m[i]), float(po.y_m[i]), float(po.yaw_rad[i]),
                                                       float(po.speed_mps[i]), float(po.yaw_rate_radps[i])), stamp)
