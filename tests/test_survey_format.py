"""navgis's MCAP survey format: exact round trip, self-describing, robust to damage."""

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.typesys import get_types_from_msg, get_typestore, Stores

from navgis.errors import FormatError
from navgis.formats.survey_mcap import read_survey, write_survey
from navgis.model import values_equal


def test_round_trip_is_identical(short_sim, tmp_path):
    survey, _ = short_sim
    path = write_survey(survey, tmp_path / "s.mcap")
    again = read_survey(path)
    assert values_equal(survey, again)
    # and writing what was read gives the same bytes
    assert write_survey(again, tmp_path / "t.mcap").read_bytes() == path.read_bytes()


def test_file_is_self_describing_ros2_mcap(short_survey_file):
    """Any MCAP tool can decode it from the schemas inside the file, as Foxglove does."""
    with open(short_survey_file, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert reader.get_header().profile == "ros2"
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert topics["/navgis/horizontal/scan"] == "sensor_msgs/msg/LaserScan"
        assert topics["/gps/nmea_sentence"] == "nmea_msgs/msg/Sentence"
        assert topics["/tf_static"] == "tf2_msgs/msg/TFMessage"
        # decode a scan with a typestore built only from the schema text stored in the file
        store = get_typestore(Stores.EMPTY)
        for schema in summary.schemas.values():
            parts = schema.data.decode().split("=" * 80 + "\n")
            types = get_types_from_msg(parts[0], schema.name)
            for part in parts[1:]:
                head, _, body = part.partition("\n")
                name = head.removeprefix("MSG: ")
                pkg, _, msg = name.partition("/")
                types |= get_types_from_msg(body, f"{pkg}/msg/{msg.split('/')[-1]}")
            store.register(types)
        for schema, _channel, message in reader.iter_messages(topics=["/navgis/inclined/scan"]):
            scan = store.deserialize_cdr(message.data, schema.name)
            assert len(scan.ranges) == 682 and scan.header.frame_id == "inclined"
            break
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert "navgis.rig" in meta and "navgis.provenance" in meta


def test_static_tf_carries_the_mounts(short_survey_file):
    store = get_typestore(Stores.ROS2_HUMBLE)
    with open(short_survey_file, "rb") as f:
        for _, _, message in make_reader(f).iter_messages(topics=["/tf_static"]):
            tf = store.deserialize_cdr(message.data, "tf2_msgs/msg/TFMessage")
    frames = {t.child_frame_id: t for t in tf.transforms}
    inc = frames["inclined"].transform
    # 30 degrees of pitch: q = (0, sin 15, 0, cos 15)
    assert inc.rotation.y == pytest.approx(np.sin(np.deg2rad(15)))
    assert inc.translation.z == pytest.approx(0.70)
    assert set(frames) == {"horizontal", "inclined", "gps"}


@pytest.mark.parametrize("kind", ["survey", "ros2-mcap", "ros2-sqlite3"])
def test_tf_static_is_offered_transient_local_so_ros2_bag_play_latches_it(short_sim, tmp_path, kind):
    """`ros2 bag play` offers each topic with the QoS the bag recorded; a volatile /tf_static never
    reaches tf2 or rviz2, which subscribe to it transient-local."""
    from rosbags.interfaces import QosDurability, QosReliability
    from rosbags.rosbag2 import Reader

    from navgis.formats.rosbag import write_bag

    survey, _ = short_sim
    if kind == "survey":
        path = write_survey(survey, tmp_path / "s.mcap")
    else:
        path = write_bag(survey, tmp_path / "bag", kind.split("-")[1])
    with Reader(path) as r:   # rosbags, as ros2 bag reads it: the MCAP channel's or metadata.yaml's QoS
        qos = {c.topic: c.ext.offered_qos_profiles for c in r.connections}
    (tf,) = qos["/tf_static"]
    assert tf.durability == QosDurability.TRANSIENT_LOCAL and tf.reliability == QosReliability.RELIABLE and tf.depth == 1
    scan = qos["/navgis/horizontal/scan"]
    assert scan and scan[0].durability == QosDurability.VOLATILE


def test_a_file_cut_short_still_reads_its_complete_part(short_survey_file, tmp_path):
    cut = tmp_path / "cut.mcap"
    data = short_survey_file.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.6)])
    survey = read_survey(cut)
    assert "last complete chunk" in survey.provenance["read_warning"]
    full = read_survey(short_survey_file)
    assert 0 < len(survey.horizontal) < len(full.horizontal)
    n = len(survey.horizontal)
    assert np.array_equal(survey.horizontal.ranges_m, full.horizontal.ranges_m[:n], equal_nan=True)


def test_bad_files_give_clear_errors(tmp_path, short_survey_file):
    with pytest.raises(FormatError, match="not found"):
        read_survey(tmp_path / "missing.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not mcap at all" * 10)
    with pytest.raises(FormatError, match="not an MCAP file"):
        read_survey(junk)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(FormatError, match=str(empty.name)):
        read_survey(empty)
    with pytest.raises(FormatError, match="folder"):
        read_survey(tmp_path)


def test_write_is_atomic(short_sim, tmp_path, monkeypatch):
    survey, _ = short_sim
    target = write_survey(survey, tmp_path / "keep.mcap")
    before = target.read_bytes()
    import navgis.formats.survey_mcap as fmt

    def boom(*a, **k):
        raise RuntimeError("disk fell off")

    monkeypatch.setattr(fmt.SurveyWriter, "write_nmea", boom)
    with pytest.raises(RuntimeError):
        write_survey(survey, target)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["keep.mcap"]


@pytest.mark.parametrize("frame", ["", "a", "ab", "abc", "laser", "horizontal_laser"])
def test_laser_scans_read_with_numpy_as_rosbags_decodes_them(short_sim, frame):
    """The fast path for LaserScan payloads against rosbags, at every alignment of frame_id; what
    it cannot read (big-endian, cut short) it leaves to rosbags."""
    from dataclasses import replace

    from navgis.formats import ros_messages as rm
    from navgis.formats import ros_types as rt
    from navgis.formats.survey_mcap import _laser_scan_le

    mount = replace(short_sim[0].rig.horizontal, sensor=frame)
    ranges = np.array([1.5, np.nan, np.inf, 0.0, 29.9], dtype=np.float32)
    for inten in (None, np.array([1, 2, 3, 4, 5], dtype=np.float32)):
        msg = rm.laser_scan(mount, 1_700_000_000_123_456_789, ranges, inten)
        data = bytes(rt.typestore().serialize_cdr(msg, rt.LASER_SCAN))
        stamp, got_frame, got_r, got_i = _laser_scan_le(data)
        back = rt.typestore().deserialize_cdr(data, rt.LASER_SCAN)
        assert stamp == rt.stamp_of(back) == 1_700_000_000_123_456_789 and got_frame == frame
        assert np.array_equal(got_r, back.ranges, equal_nan=True) and np.array_equal(got_i, back.intensities)
        assert _laser_scan_le(data[:-1]) is None and _laser_scan_le(data + b"\0") is None
        assert _laser_scan_le(bytes(rt.typestore().serialize_cdr(msg, rt.LASER_SCAN, little_endian=False))) is None
