"""The QoS each topic is offered with, as rosbag2 records it in a bag's metadata.

`ros2 bag play` re-publishes each topic with the QoS the bag says it was recorded with. Without
one it falls back to volatile, and then /tf_static, which tf2 and rviz2 subscribe to as
transient-local (latched), never reaches them: no transforms, no sensor frames. So /tf_static is
offered as tf2's static broadcaster offers it (reliable, transient-local, keep last 1) and every
other topic with rclcpp's default (reliable, volatile, keep last 10).
"""

from __future__ import annotations

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from .ros_messages import TOPIC_TF_STATIC

_INFINITE = QosTime(2147483647, 4294967295)   # rmw's "infinite" duration, as rosbag2 writes it


def _qos(depth: int, durability: QosDurability) -> Qos:
    return Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE, durability, _INFINITE, _INFINITE,
               QosLiveliness.AUTOMATIC, _INFINITE, False)


def offered_qos(topic: str) -> list[Qos]:
    if topic == TOPIC_TF_STATIC:
        return [_qos(1, QosDurability.TRANSIENT_LOCAL)]
    return [_qos(10, QosDurability.VOLATILE)]


def offered_qos_yaml(topic: str) -> str:
    """The profiles as rosbag2's MCAP storage keeps them: YAML in the channel's metadata."""
    from rosbags.rosbag2.metadata import dump_qos_v8

    return dump_qos_v8(offered_qos(topic))
