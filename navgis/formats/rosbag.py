"""ROS 1 bags, ROS 2 bags (sqlite3 or MCAP storage) and bare ROS 2 .mcap files, without ROS.

Topic roles are found automatically and can be set in `[imports]`: of two LaserScan topics the
one pitched by more than a few degrees (from tf) is the inclined laser. GPS comes from NavSatFix
or nmea_msgs/Sentence, odometry from nav_msgs/Odometry or ackermann_msgs. Mounts come from
/tf_static (and /tf), or else from `[rig]` in the config. With neither, the error names the
laser and says how to give its mount.
"""

from __future__ import annotations

import struct

from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config import ImportConfig, NavgisConfig
from ..errors import FormatError, InputError
from ..model import GpsFixes, LaserScans, LaserSpec, NmeaLog, PoseOdometry, Rig, Survey, WheelOdometry
from ..model.rig import LaserMount
from ..model.rotation import matrix_rpy
from . import ros_types as rt
from .nmea import decode
from ..rig_settings import config_mount

BASE_FRAMES = ("base_link", "base_footprint")


@dataclass
class _Collected:
    scans: dict[str, list[tuple[int, Any]]] = field(default_factory=lambda: defaultdict(list))
    frames: dict[str, str] = field(default_factory=dict)
    navsat: dict[str, list[tuple[int, Any]]] = field(default_factory=lambda: defaultdict(list))
    nmea: dict[str, list[tuple[int, str]]] = field(default_factory=lambda: defaultdict(list))
    odom: dict[str, list[tuple[int, Any]]] = field(default_factory=lambda: defaultdict(list))
    ackermann: dict[str, list[tuple[int, Any]]] = field(default_factory=lambda: defaultdict(list))
    tf: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)


def _matrix(t: Any) -> np.ndarray:
    q, v = t.rotation, t.translation
    x, y, z, w = q.x, q.y, q.z, q.w
    n = np.sqrt(x * x + y * y + z * z + w * w) or 1.0
    x, y, z, w = x / n, y / n, z / n, w / n
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = (v.x, v.y, v.z)
    return m


def _messages(path: Path, damage: list[str] | None = None) -> Iterator[tuple[str, str, int, Any]]:
    """(topic, ROS 2 type name, log time ns, message) for every message the typestore can decode;
    a damaged bag (a ROS 1 bag whose index is gone, a ROS 2 sqlite3 bag cut short or with bad pages)
    gives what can still be read, said in `damage`."""
    from rosbags.highlevel import AnyReader

    if path.is_file() and path.suffix.lower() == ".mcap":
        yield from _bare_mcap(path)
        return
    if path.is_dir() and not (path / "metadata.yaml").exists():
        # a ROS 2 recorder killed before it closed leaves its .db3 without metadata.yaml
        db3 = sorted(path.glob("*.db3"))
        if not db3:
            raise FormatError(f"{path}: a folder without metadata.yaml or a .db3 file; expected a ROS 2 bag folder")
        if damage is not None:
            damage.append(f"the bag folder has no metadata.yaml (a recording that was not closed?): read {db3[0].name} "
                          "directly; `ros2 bag reindex` writes the file")
        path = db3[0]
    try:
        reader = AnyReader([path], default_typestore=rt.typestore())
        reader.open()
    except Exception as err:  # rosbags raises its own hierarchy for every kind of damage
        found = list(_salvaged(path, damage, set()))
        if found:
            yield from found
            return
        raise FormatError(f"{path}: cannot open as a ROS bag: {err}") from None
    seen: set[tuple[str, int]] = set()
    try:
        wanted = [c for c in reader.connections if _role_type(c.msgtype)]
        try:
            for conn, stamp, raw in reader.messages(connections=wanted):
                seen.add((conn.topic, int(stamp)))
                yield conn.topic, conn.msgtype, int(stamp), reader.deserialize(raw, conn.msgtype)
        except Exception as err:
            rest = list(_salvaged(path, damage, seen))
            if not rest and not seen:
                raise FormatError(f"{path}: the bag is damaged after some messages ({type(err).__name__}: {err})") from None
            yield from rest
    finally:
        reader.close()


def _salvaged(path: Path, damage: list[str] | None, seen: set[tuple[str, int]]) -> Iterator[tuple[str, str, int, Any]]:
    """What a damaged bag still holds, leaving out the messages already read (`seen`)."""
    from . import ros1_salvage, ros2_salvage

    if damage is None:
        return
    db3 = ros2_salvage.db3_of(path)
    if db3 is not None:
        found = ros2_salvage.salvage(path, _role_type, rt.typestore(), damage)
    elif path.is_file():
        with open(path, "rb") as f:
            if f.read(len(ros1_salvage.MAGIC)) != ros1_salvage.MAGIC:
                return
        found = ros1_salvage.salvage(path, _role_type, damage)
    else:
        return
    for item in found:
        if (item[0], item[2]) not in seen:
            yield item


def _role_type(msgtype: str) -> bool:
    return msgtype in (rt.LASER_SCAN, rt.NAV_SAT_FIX, rt.NMEA_SENTENCE, rt.ODOMETRY, rt.ACKERMANN, rt.TF_MESSAGE)


def _bare_mcap(path: Path) -> Iterator[tuple[str, str, int, Any]]:
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    store = rt.typestore()
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    with open(path, "rb") as f:
        try:
            # record_size_limit: a damaged length field must not make the reader allocate gigabytes
            for rec in StreamReader(f, record_size_limit=max(path.stat().st_size, 1)).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""))
                elif isinstance(rec, Message):
                    topic, typename = channels.get(rec.channel_id, ("", ""))
                    if _role_type(typename):
                        try:
                            msg = store.deserialize_cdr(rec.data, typename)
                        except Exception as err:  # rosbags raises assorted errors on a bad payload
                            raise FormatError(f"{path}: message on {topic} at t={rec.log_time} ns does not decode "
                                              f"as {typename}: {str(err)[:120]}") from None
                        yield topic, typename, rec.log_time, msg
        except (McapError, ValueError, KeyError, EOFError, OverflowError, IndexError, struct.error) as err:  # damage
            raise FormatError(f"{path}: not a readable MCAP file ({type(err).__name__}: {str(err)[:160]})") from None


def _collect(path: Path, damage: list[str] | None = None) -> _Collected:
    c = _Collected()
    for topic, typename, _, msg in _messages(path, damage):
        c.types[topic] = typename
        if typename == rt.LASER_SCAN:
            c.scans[topic].append((rt.stamp_of(msg), msg))
            c.frames.setdefault(topic, msg.header.frame_id.lstrip("/"))
        elif typename == rt.NAV_SAT_FIX:
            c.navsat[topic].append((rt.stamp_of(msg), msg))
        elif typename == rt.NMEA_SENTENCE:
            c.nmea[topic].append((rt.stamp_of(msg), msg.sentence))
        elif typename == rt.ODOMETRY:
            c.odom[topic].append((rt.stamp_of(msg), msg))
        elif typename == rt.ACKERMANN:
            c.ackermann[topic].append((rt.stamp_of(msg), msg))
        elif typename == rt.TF_MESSAGE:
            for t in msg.transforms:
                key = (t.header.frame_id.lstrip("/"), t.child_frame_id.lstrip("/"))
                c.tf.setdefault(key, _matrix(t.transform))  # static: the first is as good as any
    return c


def _chain(tf: dict[tuple[str, str], np.ndarray], frame: str) -> tuple[str, np.ndarray] | None:
    """Pose of `frame` in the nearest base frame (or the tf tree's root), composing parents."""
    parent_of = {child: (parent, m) for (parent, child), m in tf.items()}
    if frame not in parent_of and not any(frame == p for p, _ in tf):
        return None
    m = np.eye(4)
    node = frame
    seen = set()
    while node in parent_of and node not in BASE_FRAMES and node not in seen:
        seen.add(node)
        parent, step = parent_of[node]
        m = step @ m
        node = parent
    return node, m


def _spec(topic: str, msg: Any) -> LaserSpec:
    n = len(msg.ranges)
    return LaserSpec(model=f"LaserScan {topic}", angle_min_rad=float(msg.angle_min), angle_increment_rad=float(msg.angle_increment),
                     beam_count=n, range_min_m=float(msg.range_min), range_max_m=float(msg.range_max),
                     scan_period_s=float(msg.scan_time), time_increment_s=float(msg.time_increment), range_sigma_m=0.01)


def _scans(sensor: str, topic: str, items: list[tuple[int, Any]], warnings: list[str]) -> LaserScans:
    counts: dict[int, int] = defaultdict(int)
    for _, m in items:
        counts[len(m.ranges)] += 1
    beams = max(counts, key=counts.get)
    kept = [(t, m) for t, m in items if len(m.ranges) == beams]
    if len(kept) < len(items):
        warnings.append(f"{topic}: {len(items) - len(kept)} scans with another beam count dropped")
    kept.sort(key=lambda e: e[0])
    spec = _spec(topic, kept[0][1])
    ranges = np.stack([np.asarray(m.ranges, dtype=np.float32) for _, m in kept])
    # REP 117: beyond range_max is no return (+inf), below range_min too close (-inf); NaN stays NaN.
    finite = np.isfinite(ranges)
    ranges[finite & (ranges > spec.range_max_m)] = np.inf
    ranges[finite & (ranges < spec.range_min_m)] = -np.inf
    intens = None
    if all(len(m.intensities) == beams for _, m in kept):
        intens = np.stack([np.asarray(m.intensities, dtype=np.float32) for _, m in kept])
    return LaserScans(sensor, spec, np.array([t for t, _ in kept], dtype=np.int64), ranges, intens)


def _pick(options: dict[str, Any], wanted: str | None, what: str, path: Path) -> str | None:
    if wanted is not None:
        if wanted not in options:
            raise InputError(f"{path}: no {what} topic {wanted!r}; the bag has {', '.join(sorted(options)) or 'none'}")
        return wanted
    return sorted(options)[0] if options else None


def read_bag(path: str | Path, config: NavgisConfig | None = None) -> Survey:
    p = Path(path)
    if not p.exists():
        raise FormatError(f"{p}: file not found")
    cfg = config or NavgisConfig()
    imp: ImportConfig = cfg.imports
    damage: list[str] = []
    c = _collect(p, damage)
    warnings: list[str] = list(damage)
    if not c.scans:
        found = ", ".join(f"{t} ({ty})" for t, ty in sorted(c.types.items())) or "no messages navgis reads"
        raise FormatError(f"{p}: no sensor_msgs/LaserScan topic; found {found}")
    for explicit in (imp.horizontal_topic, imp.inclined_topic):
        if explicit is not None and explicit not in c.scans:
            raise InputError(f"{p}: no LaserScan topic {explicit!r}; the bag has {', '.join(sorted(c.scans))}")
    # Mounts: tf first, then the config's rig; pitch decides which laser is which.
    mounts: dict[str, np.ndarray | None] = {}
    for topic, frame in c.frames.items():
        chain = _chain(c.tf, frame)
        mounts[topic] = None if chain is None else chain[1]
    pitch = {t: abs(np.rad2deg(matrix_rpy(m)[1])) if m is not None else 0.0 for t, m in mounts.items()}
    topics = sorted(c.scans)
    horizontal_topic, inclined_topic = imp.horizontal_topic, imp.inclined_topic
    if horizontal_topic is None and inclined_topic is None:
        inclined = [t for t in topics if pitch[t] > imp.inclined_min_pitch_deg]
        level = [t for t in topics if t not in inclined]
        horizontal_topic = level[0] if level else None
        inclined_topic = inclined[0] if inclined else None
        if len(topics) > 2 or len(level) > 1 or len(inclined) > 1:
            warnings.append(f"several LaserScan topics ({', '.join(topics)}): using {horizontal_topic} and {inclined_topic}")
    rig_cfg = cfg.rig
    laser_mounts: dict[str, LaserMount] = {}
    surveys: dict[str, LaserScans] = {}
    for sensor, topic in (("horizontal", horizontal_topic), ("inclined", inclined_topic)):
        if topic is None:
            continue
        scans = _scans(sensor, topic, c.scans[topic], warnings)
        m = mounts.get(topic)
        if m is None:
            m = config_mount(rig_cfg, sensor)
            if m is None:
                raise InputError(f"{p}: no mount for the {sensor} laser ({topic}, frame {c.frames[topic]!r}): the bag has "
                                 f"no tf for it. Give it in the config, e.g. [rig] {sensor} = "
                                 "{ xyz_m = [0.5, 0.0, 0.45], rpy_deg = [0.0, 0.0, 0.0] }")
            warnings.append(f"{sensor} laser: mount taken from the config (no tf for frame {c.frames[topic]!r})")
        laser_mounts[sensor] = LaserMount(sensor, scans.spec, m)
        surveys[sensor] = scans
    # GPS
    nmea_topic = _pick(c.nmea, imp.gps_topic if imp.gps_topic in c.nmea else None, "NMEA", p)
    navsat_topic = _pick(c.navsat, imp.gps_topic if imp.gps_topic in c.navsat else None, "NavSatFix", p)
    if imp.gps_topic is not None and imp.gps_topic not in c.nmea and imp.gps_topic not in c.navsat:
        raise InputError(f"{p}: no GPS topic {imp.gps_topic!r}; the bag has {', '.join(sorted({**c.nmea, **c.navsat})) or 'none'}")
    nmea = NmeaLog(np.zeros(0, np.int64), ())
    gps = GpsFixes.empty()
    if nmea_topic is not None:
        items = sorted(c.nmea[nmea_topic], key=lambda e: e[0])
        nmea = NmeaLog(np.array([t for t, _ in items], dtype=np.int64), tuple(s for _, s in items))
        gps = decode(nmea)[0]
    elif navsat_topic is not None:
        gps = _navsat(sorted(c.navsat[navsat_topic], key=lambda e: e[0]))
    odometry = None
    if c.ackermann:
        items = sorted(next(iter(sorted(c.ackermann.items())))[1], key=lambda e: e[0])
        odometry = WheelOdometry(np.array([t for t, _ in items], dtype=np.int64),
                                 np.array([m.drive.speed for _, m in items]), np.array([m.drive.steering_angle for _, m in items]))
    pose_odometry = None
    odom_topic = _pick(c.odom, imp.odometry_topic, "odometry", p) if c.odom or imp.odometry_topic else None
    if odom_topic is not None:
        items = sorted(c.odom[odom_topic], key=lambda e: e[0])
        yaw = [float(np.arctan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z)))
               for q in (m.pose.pose.orientation for _, m in items)]
        pose_odometry = PoseOdometry(np.array([t for t, _ in items], dtype=np.int64),
                                     np.array([m.pose.pose.position.x for _, m in items]),
                                     np.array([m.pose.pose.position.y for _, m in items]), np.array(yaw),
                                     np.array([m.twist.twist.linear.x for _, m in items]),
                                     np.array([m.twist.twist.angular.z for _, m in items]))
    antenna = c.tf.get(("base_link", "gps"))
    rig = Rig(name="ROS bag", horizontal=laser_mounts.get("horizontal"), inclined=laser_mounts.get("inclined"),
              gps_antenna_m=antenna[:3, 3] if antenna is not None else np.asarray(rig_cfg.gps_antenna_m, dtype=np.float64),
              wheelbase_m=rig_cfg.wheelbase_m)
    provenance = {"format": "ros bag", "source": p.name, "warnings": warnings,
                  "topics": {"horizontal": horizontal_topic, "inclined": inclined_topic, "gps": nmea_topic or navsat_topic,
                             "odometry": odom_topic}}
    return Survey(rig, surveys.get("horizontal"), surveys.get("inclined"), nmea, gps, odometry, provenance, pose_odometry)


def _navsat(items: list[tuple[int, Any]]) -> GpsFixes:
    # NavSatStatus: -1 no fix, 0 fix, 1 SBAS, 2 GBAS; mapped onto GGA quality (0, 1, 2, 4).
    quality_map = {-1: 0, 0: 1, 1: 2, 2: 4}
    # NavSatFix carries no HDOP (its covariance is in m^2, not a dilution): hdop stays NaN.
    rows = [(t, m.latitude, m.longitude, m.altitude, quality_map.get(int(m.status.status), 0), np.nan)
            for t, m in items if int(m.status.status) >= 0 and np.isfinite(m.latitude) and np.isfinite(m.longitude)]
    if not rows:
        return GpsFixes.empty()
    a = np.array(rows, dtype=np.float64)
    return GpsFixes(a[:, 0].astype(np.int64), a[:, 1], a[:, 2], a[:, 3], a[:, 4], a[:, 5], np.zeros(len(a)))


def write_bag(survey: Survey, path: str | Path, kind: str) -> Path:
    """Write `survey` as a ROS 1 bag ('ros1'), or a ROS 2 bag with 'sqlite3' or 'mcap' storage."""
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_typestore

    from .ros_messages import survey_messages
    from .ros_qos import offered_qos

    target = Path(path)
    store = rt.typestore()
    if kind == "ros1":
        # ROS 1 messages differ (Header has seq): write ROS 2, then let rosbags convert the types.
        import tempfile

        from rosbags.convert import convert
        from rosbags.typesys import get_types_from_msg

        ros1 = get_typestore(Stores.ROS1_NOETIC)
        ros1.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms\n", rt.TF_MESSAGE))
        for name, text in rt.EXTRA_MSGS.items():
            ros1.register(get_types_from_msg(text, name))
        with tempfile.TemporaryDirectory(prefix="navgis-bag-") as tmp:
            src = write_bag(survey, Path(tmp) / "ros2", "sqlite3")
            convert([src], target, dst_storage="sqlite3", dst_version=8, compress=None, compress_mode="file",
                    default_typestore=store, typestore=ros1, exclude_topics=[], include_topics=[],
                    exclude_msgtypes=[], include_msgtypes=[])
        return target
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[kind]
    with Writer2(target, version=9, storage_plugin=plugin) as w:
        conns = {}
        for topic, typename, msg, stamp in survey_messages(survey):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typename, typestore=store, offered_qos_profiles=offered_qos(topic))
            w.write(conns[topic], stamp, store.serialize_cdr(msg, typename))
    return target


__all__ = ["read_bag", "write_bag"]
