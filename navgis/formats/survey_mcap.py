"""navgis's survey format: one MCAP file of ROS 2 messages (CDR), plus the rig and provenance.

Why this format: MCAP is an open, self-describing container (every schema is inside the file),
Foxglove and `ros2 bag` open it directly, and it is append-only with chunks that are complete on
their own, so a recording cut short still reads up to its last chunk. The streams:

  /navgis/horizontal/scan, /navgis/inclined/scan  sensor_msgs/msg/LaserScan (REP 117 no-returns)
  /gps/nmea_sentence                              nmea_msgs/msg/Sentence (raw, as received)
  /vehicle/ackermann                              ackermann_msgs/msg/AckermannDriveStamped
  /odom                                           nav_msgs/msg/Odometry (integrated odometry poses)
  /tf_static                                      tf2_msgs/msg/TFMessage (sensor mounts)
  /navgis/capture/events                          std_msgs/msg/String (JSON: a device lost, back, ...)

and metadata records `navgis.rig` (the rig as JSON) and `navgis.provenance`, written first.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.exceptions import EndOfFile, InvalidMagic, McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from .. import __version__
from ..errors import FormatError
from ..model import GpsFixes, LaserScans, NmeaLog, PoseOdometry, Rig, Survey, WheelOdometry
from ..model.rig import LaserMount
from . import ros_messages as rm
from . import ros_types as rt
from .nmea import decode
from .ros_qos import offered_qos_yaml

FORMAT_VERSION = "1"


class SurveyWriter:
    """Streams messages into a survey file; also what live capture writes through."""

    def __init__(self, stream: IO[bytes], rig: Rig, provenance: dict[str, Any], chunk_size: int = 1 << 20) -> None:
        self._ts = rt.typestore()
        self._w = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._w.start(profile="ros2", library=f"navgis {__version__}")
        self._w.add_metadata("navgis.format", {"version": FORMAT_VERSION})
        self._w.add_metadata("navgis.rig", {"json": json.dumps(rig.to_dict(), sort_keys=True)})
        self._w.add_metadata("navgis.provenance", {"json": json.dumps(provenance, sort_keys=True)})
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._rig = rig

    def _channel(self, topic: str, typename: str) -> int:
        if topic not in self._channels:
            if typename not in self._schemas:
                text, _ = self._ts.generate_msgdef(typename, ros_version=2)
                self._schemas[typename] = self._w.register_schema(typename, "ros2msg", text.encode())
            # the QoS as rosbag2 keeps it, so that `ros2 bag play` offers /tf_static latched
            self._channels[topic] = self._w.register_channel(topic, "cdr", self._schemas[typename],
                                                             {"offered_qos_profiles": offered_qos_yaml(topic)})
        return self._channels[topic]

    def write(self, topic: str, typename: str, msg: Any, stamp_ns: int) -> None:
        data = bytes(self._ts.serialize_cdr(msg, typename))
        self._w.add_message(self._channel(topic, typename), log_time=stamp_ns, data=data, publish_time=stamp_ns)

    def write_static_tf(self, stamp_ns: int) -> None:
        self.write(rm.TOPIC_TF_STATIC, rt.TF_MESSAGE, rm.tf_static(self._rig, stamp_ns), stamp_ns)

    def write_scan(self, mount: LaserMount, stamp_ns: int, ranges: np.ndarray, intensities: np.ndarray | None) -> None:
        self.write(rm.TOPIC_SCAN.format(sensor=mount.sensor), rt.LASER_SCAN, rm.laser_scan(mount, stamp_ns, ranges, intensities), stamp_ns)

    def write_nmea(self, stamp_ns: int, sentence: str) -> None:
        self.write(rm.TOPIC_NMEA, rt.NMEA_SENTENCE, rm.nmea_sentence(stamp_ns, sentence), stamp_ns)

    def write_odometry(self, stamp_ns: int, speed_mps: float, steering_rad: float) -> None:
        self.write(rm.TOPIC_ODOM, rt.ACKERMANN, rm.ackermann(stamp_ns, speed_mps, steering_rad), stamp_ns)

    def write_event(self, stamp_ns: int, event: dict[str, Any]) -> None:
        """A capture event (a stream lost or back, a disk error), kept as JSON so readers can mark gaps."""
        msg = self._ts.types[rt.STRING](data=json.dumps({"t_ns": stamp_ns, **event}, sort_keys=True))
        self.write(rm.TOPIC_EVENTS, rt.STRING, msg, stamp_ns)

    def write_metadata(self, name: str, value: dict[str, Any]) -> None:
        self._w.add_metadata(name, {"json": json.dumps(value, sort_keys=True)})

    def flush(self) -> None:
        """Close the chunk in progress and hand it to the OS: a crash after this loses nothing before it."""
        self._w.flush()

    def close(self) -> None:
        self._w.finish()


def write_survey(survey: Survey, path: str | Path, overwrite: bool = True) -> Path:
    """Write `survey` to `path` atomically, all streams merged in time order."""
    from ..export.atomic import atomic_path

    target = Path(path)
    with atomic_path(target, overwrite) as tmp, open(tmp, "wb") as f:
        w = SurveyWriter(f, survey.rig, survey.provenance)
        for topic, typename, msg, stamp in rm.survey_messages(survey):
            if typename == rt.NMEA_SENTENCE:
                w.write_nmea(stamp, msg.sentence)  # through the method live capture uses
            else:
                w.write(topic, typename, msg, stamp)
        w.close()
    return target


def _records(path: Path, damage: list[str]) -> Iterator[Any]:
    """Every record in file order, salvaging what a damaged file still holds.

    A file cut short (a crash while recording) ends at its last whole record. A chunk whose data
    is damaged (a bad block: zstd or its CRC fails) is skipped and the chunks after it are read;
    where a record's framing itself is broken, reading stops there and keeps what came before.
    Each loss is said in `damage` (time span and byte offset), for `navgis info` to report."""
    size = path.stat().st_size
    if size == 0:
        raise FormatError(f"{path}: empty file; expected a navgis survey (.mcap)")
    import zstandard

    from mcap.records import Chunk
    from mcap.stream_reader import breakup_chunk

    bad = (McapError, zstandard.ZstdError, ValueError, KeyError, OverflowError, IndexError, struct.error, EndOfFile)
    yielded = 0
    with open(path, "rb") as f:
        # record_size_limit: a damaged length field must not make the reader allocate gigabytes
        reader = StreamReader(f, skip_magic=False, emit_chunks=True, record_size_limit=size)
        try:
            for rec in reader.records:
                if not isinstance(rec, Chunk):
                    yielded += 1
                    yield rec
                    continue
                try:
                    inner = breakup_chunk(rec, validate_crc=True)
                except bad as err:
                    damage.append(f"damaged chunk near byte {f.tell()} ({type(err).__name__}): the messages from "
                                  f"t={rec.message_start_time} to t={rec.message_end_time} ns are lost, "
                                  "the rest is read")
                    continue
                yielded += len(inner)
                yield from inner
        except InvalidMagic:
            if yielded == 0:
                raise FormatError(f"{path}: not an MCAP file (bad magic bytes); expected a navgis survey") from None
            damage.append(f"the closing magic bytes are damaged at byte {f.tell()}: everything before was read")
        except EndOfFile:
            damage.append(f"file ends inside a record at byte {f.tell()} of {size}: read up to the last complete chunk")
        except bad as err:
            if yielded == 0:
                raise FormatError(f"{path}: corrupt MCAP record near byte {f.tell()}: "
                                  f"{err or type(err).__name__}; expected a navgis survey") from None
            damage.append(f"the file's structure is broken near byte {f.tell()} of {size} "
                          f"({type(err).__name__}): read up to there")


def is_navgis_survey(path: Path) -> bool:
    """True when the MCAP file carries navgis's rig metadata (written first, so this reads little)."""
    try:
        for rec in _records(path, []):
            if isinstance(rec, Metadata) and rec.name == "navgis.rig":
                return True
            if isinstance(rec, Message):
                return False
    except FormatError:
        return False
    return False


_SCAN_HEAD = struct.Struct("<4xiiI")   # CDR little-endian encapsulation, stamp sec, nanosec, frame_id length


def _laser_scan_le(data: bytes | memoryview) -> tuple[int, str, np.ndarray, np.ndarray] | None:
    """A little-endian sensor_msgs/LaserScan payload read with numpy: (stamp ns, frame_id, ranges,
    intensities), or None where its layout is not the plain one (then rosbags decodes it).

    By hand because rosbags builds a message object per scan: reading the demo survey (5,209
    scans) took 0.37 s with it and takes 0.31 s with this, of the 5 s `navgis export` may take."""
    if len(data) < 12 or data[1] != 1:   # 0x0001: CDR little-endian
        return None
    sec, nsec, n = _SCAN_HEAD.unpack_from(data, 0)
    at = 16 + n
    if n == 0 or at > len(data) or data[at - 1] != 0:
        return None
    frame = bytes(data[16:at - 1]).decode("utf-8", "replace")
    at = 4 + (at - 4 + 3) // 4 * 4 + 28   # aligned to 4 from the payload's start; seven float32 fields
    if at + 4 > len(data):
        return None
    (nr,) = struct.unpack_from("<I", data, at)
    at += 4
    if at + 4 * nr + 4 > len(data):
        return None
    ranges = np.frombuffer(data, "<f4", nr, at)
    at += 4 * nr
    (ni,) = struct.unpack_from("<I", data, at)
    at += 4
    if at + 4 * ni != len(data):
        return None
    return sec * 1_000_000_000 + nsec, frame, ranges, np.frombuffer(data, "<f4", ni, at)


def read_survey(path: str | Path) -> Survey:
    """Read a navgis survey file (exactly what write_survey or live capture wrote)."""
    p = Path(path)
    if not p.exists():
        raise FormatError(f"{p}: survey file not found")
    if p.is_dir():
        raise FormatError(f"{p}: is a folder; expected a navgis survey file (.mcap)")
    ts = rt.typestore()
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    meta: dict[str, dict[str, str]] = {}
    scans: dict[str, tuple[list[int], list[np.ndarray], list[np.ndarray]]] = {}
    nmea_t: list[int] = []
    nmea_s: list[str] = []
    odo: list[tuple[int, float, float]] = []
    poses: list[tuple[int, float, float, float, float, float]] = []
    events: list[dict[str, Any]] = []
    damage: list[str] = []
    for rec in _records(p, damage):
        if isinstance(rec, Schema):
            schemas[rec.id] = rec.name
        elif isinstance(rec, Channel):
            channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""))
        elif isinstance(rec, Metadata):
            meta[rec.name] = dict(rec.metadata)
        elif isinstance(rec, Message):
            topic, typename = channels.get(rec.channel_id, ("", ""))
            fast = _laser_scan_le(rec.data) if typename == rt.LASER_SCAN else None
            if fast is not None:
                entry = scans.setdefault(fast[1], ([], [], []))
                entry[0].append(fast[0])
                entry[1].append(fast[2])
                entry[2].append(fast[3])
                continue
            try:
                msg = ts.deserialize_cdr(rec.data, typename) if typename in ts.types else None
            except Exception as err:  # rosbags raises assorted errors on a bad payload
                raise FormatError(f"{p}: message on {topic} at t={rec.log_time} ns does not decode as {typename}: {err}") from None
            if typename == rt.LASER_SCAN:
                entry = scans.setdefault(msg.header.frame_id, ([], [], []))
                entry[0].append(rt.stamp_of(msg))
                entry[1].append(msg.ranges)
                entry[2].append(msg.intensities)
            elif typename == rt.NMEA_SENTENCE:
                nmea_t.append(rt.stamp_of(msg))
                nmea_s.append(msg.sentence)
            elif typename == rt.STRING and topic == rm.TOPIC_EVENTS:
                try:
                    events.append(json.loads(msg.data))
                except ValueError:
                    damage.append(f"a capture event at t={rec.log_time} ns is not JSON: left out")
            elif typename == rt.ACKERMANN:
                odo.append((rt.stamp_of(msg), msg.drive.speed, msg.drive.steering_angle))
            elif typename == rt.ODOMETRY:
                q = msg.pose.pose.orientation
                yaw = float(np.arctan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z)))
                poses.append((rt.stamp_of(msg), msg.pose.pose.position.x, msg.pose.pose.position.y, yaw,
                              msg.twist.twist.linear.x, msg.twist.twist.angular.z))
    if "navgis.rig" not in meta:
        raise FormatError(f"{p}: no navgis.rig metadata; not a navgis survey (import other recordings with the importers)")
    try:
        rig = Rig.from_dict(json.loads(meta["navgis.rig"]["json"]))
        provenance = json.loads(meta.get("navgis.provenance", {}).get("json", "{}"))
        if "navgis.capture" in meta:
            provenance = {**provenance, "capture": json.loads(meta["navgis.capture"]["json"])}
    except (ValueError, KeyError, TypeError, AttributeError) as err:   # JSONDecodeError is a ValueError
        raise FormatError(f"{p}: the survey's rig or provenance metadata is damaged ({type(err).__name__}: "
                          f"{str(err)[:120]}); the rig cannot be known, so the survey cannot be placed") from None
    if events:
        provenance = {**provenance, "capture_events": events}
    if damage:
        provenance = {**provenance, "read_warning": "; ".join(damage)}

    def laser(mount: LaserMount | None) -> LaserScans | None:
        if mount is None or mount.sensor not in scans:
            return None
        t, r, i = scans[mount.sensor]
        inten = np.stack(i) if i and len(i[0]) else None
        return LaserScans(mount.sensor, mount.spec, np.array(t, dtype=np.int64), np.stack(r), inten)

    nmea = NmeaLog(np.array(nmea_t, dtype=np.int64), tuple(nmea_s))
    gps = decode(nmea)[0] if len(nmea) else GpsFixes.empty()
    odometry = None
    if odo:
        a = np.array(odo, dtype=np.float64)
        odometry = WheelOdometry(np.array([o[0] for o in odo], dtype=np.int64), a[:, 1], a[:, 2])
    pose_odometry = None
    if poses:
        a = np.array([p_[1:] for p_ in poses], dtype=np.float64)
        pose_odometry = PoseOdometry(np.array([p_[0] for p_ in poses], dtype=np.int64), *a.T)
    return Survey(rig, laser(rig.horizontal), laser(rig.inclined), nmea, gps, odometry, provenance, pose_odometry)
