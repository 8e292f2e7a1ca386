"""ROS bags without ROS: the real Pilz bag, ROS 1 / ROS 2 sqlite3 / MCAP round trips, damage and missing mounts."""

import shutil

import numpy as np
import pytest

from navgis import pipeline
from navgis.config import NavgisConfig, load_config
from navgis.errors import FormatError, InputError
from navgis.formats.detect import open_survey
from navgis.formats.rosbag import read_bag, write_bag
from navgis.model import values_equal


def test_real_bag_reads_with_its_mount_from_tf_static(shared_data):
    s = read_bag(shared_data / "rosbag" / "psenscan_template_success.bag")
    h = s.horizontal
    assert h.spec.beam_count == 500 and s.inclined is None
    assert len(h) + 132 == 794  # 132 partial scans of another beam count are dropped, and said so
    assert any("132 scans" in w for w in s.provenance["warnings"])
    m = s.rig.horizontal.mount
    # laser_1_mount_link -> laser_1 (x 0.051) -> laser_1_scan (y -0.0015, z 0.0383, turned over about x)
    assert m[:3, 3] == pytest.approx([0.051, -0.0015, 0.0383])
    assert m[:3, :3] == pytest.approx(np.diag([1.0, -1.0, -1.0]), abs=1e-9)
    assert np.all(np.diff(h.stamp_ns) >= 0)
    assert h.stamp_ns[0] // 1_000_000_000 == 1603791991


@pytest.fixture(scope="module")
def three_bags(tmp_path_factory, short_sim):
    survey, _ = short_sim
    folder = tmp_path_factory.mktemp("bags")
    return survey, {
        "ros1": write_bag(survey, folder / "s.bag", "ros1"),
        "sqlite3": write_bag(survey, folder / "s_sqlite3", "sqlite3"),
        "mcap": write_bag(survey, folder / "s_mcap", "mcap"),
    }


def test_ros1_ros2_and_mcap_read_back_identical(three_bags):
    original, paths = three_bags
    surveys = {k: open_survey(p) for k, p in paths.items()}
    ref = surveys["ros1"]
    for k in ("sqlite3", "mcap"):
        for f in ("rig", "horizontal", "inclined", "nmea", "gps", "odometry"):
            assert values_equal(getattr(ref, f), getattr(surveys[k], f)), (k, f)
    # and the recorded streams are the simulator's, value for value
    assert values_equal(ref.horizontal.ranges_m, original.horizontal.ranges_m)
    assert values_equal(ref.nmea, original.nmea)
    assert np.abs(ref.rig.inclined.mount - original.rig.inclined.mount).max() < 1e-12
    assert ref.provenance["topics"]["inclined"] == "/navgis/inclined/scan"  # found by its 30 degree pitch


def test_the_three_bags_give_identical_exports(three_bags, tmp_path):
    _, paths = three_bags
    kml = {}
    for k, p in paths.items():
        s = open_survey(p)
        out = tmp_path / f"{k}.kml"
        pipeline.export(pipeline.run(s, NavgisConfig()), s, [out])
        kml[k] = out.read_bytes()
    assert kml["ros1"] == kml["sqlite3"] == kml["mcap"]


def test_bare_ros2_mcap_file(three_bags):
    _, paths = three_bags
    bare = next(paths["mcap"].glob("*.mcap"))
    s = open_survey(bare)
    assert s.inclined is not None and len(s.horizontal) == len(open_survey(paths["mcap"]).horizontal)


def test_explicit_topics_and_a_missing_one(three_bags):
    _, paths = three_bags
    swapped = read_bag(paths["ros1"], load_config(None, ['imports.horizontal_topic="/navgis/inclined/scan"',
                                                        'imports.inclined_topic="/navgis/horizontal/scan"']))
    assert swapped.horizontal.spec.beam_count == 682
    with pytest.raises(InputError, match="/nope"):
        read_bag(paths["ros1"], load_config(None, ['imports.inclined_topic="/nope"']))


def test_no_tf_takes_the_mount_from_config_or_says_how_to_give_it(tmp_path, short_sim):
    survey, _ = short_sim
    from navgis.formats import ros_messages

    bag = tmp_path / "notf.bag"
    original = ros_messages.survey_messages

    def without_tf(s):
        return (m for m in original(s) if m[0] != "/tf_static")

    ros_messages.survey_messages = without_tf
    try:
        write_bag(survey, bag, "ros1")
    finally:
        ros_messages.survey_messages = original
    with pytest.raises(InputError, match=r"no mount for the horizontal laser.*\[rig\] horizontal"):
        read_bag(bag)
    cfg = load_config(None, ["rig.horizontal={xyz_m=[0.55,0,0.45]}", "imports.horizontal_topic=\"/navgis/horizontal/scan\"",
                             "imports.inclined_topic=\"/navgis/inclined/scan\"",
                             "rig.inclined={xyz_m=[0.45,0,0.7], rpy_deg=[0,30,0]}"])
    s = read_bag(bag, cfg)
    assert np.abs(s.rig.inclined.mount - survey.rig.inclined.mount).max() < 1e-12
    assert any("from the config" in w for w in s.provenance["warnings"])


def test_damaged_and_wrong_bags_give_clear_errors(three_bags, tmp_path, short_survey_file):
    _, paths = three_bags
    cut = tmp_path / "cut.bag"
    data = paths["ros1"].read_bytes()
    cut.write_bytes(data[:200])            # cut inside its first chunk: nothing whole to give back
    with pytest.raises(FormatError, match="cut.bag"):
        read_bag(cut)
    empty = tmp_path / "empty.bag"
    empty.write_bytes(b"")
    with pytest.raises(FormatError, match="empty"):
        open_survey(empty)
    # a bag with no laser topic
    only_gps = tmp_path / "gps_only"
    from rosbags.rosbag2 import Writer

    from navgis.formats import ros_types as rt

    with Writer(only_gps, version=9) as w:
        conn = w.add_connection("/gps/nmea_sentence", rt.NMEA_SENTENCE, typestore=rt.typestore())
        msg = rt.typestore().types[rt.NMEA_SENTENCE](header=rt.header(1, "gps"), sentence="$GPGGA,,,,,,0,,,,M,,M,,*66")
        w.write(conn, 1, rt.typestore().serialize_cdr(msg, rt.NMEA_SENTENCE))
    with pytest.raises(FormatError, match="no sensor_msgs/LaserScan topic; found /gps/nmea_sentence"):
        open_survey(only_gps)
    shutil.rmtree(only_gps)


def test_navsatfix_and_odometry_topics(tmp_path, short_sim):
    """A bag as other robots record it: NavSatFix for GPS, nav_msgs/Odometry, both lasers with tf."""
    from rosbags.rosbag2 import Writer

    from navgis.formats import ros_messages as rm
    from navgis.formats import ros_types as rt

    survey, _ = short_sim
    store = rt.typestore()
    T = store.types
    bag = tmp_path / "robot"
    with Writer(bag, version=9) as w:
        conns = {}

        def put(topic, typename, msg, stamp):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typename, typestore=store)
            w.write(conns[topic], stamp, store.serialize_cdr(msg, typename))

        t0 = survey.time_span_ns()[0]
        put("/tf_static", rt.TF_MESSAGE, rm.tf_static(survey.rig, t0), t0)
        for i in range(20):
            for sensor, scans, mount in (("front", survey.horizontal, survey.rig.horizontal),
                                         ("tilted", survey.inclined, survey.rig.inclined)):
                put(f"/{sensor}/scan", rt.LASER_SCAN, rm.laser_scan(mount, int(scans.stamp_ns[i]), scans.ranges_m[i], None),
                    int(scans.stamp_ns[i]))
            stamp = t0 + i * 100_000_000
            status = T["sensor_msgs/msg/NavSatStatus"](status=-1 if i < 5 else (1 if i % 2 else 0), service=1)
            fix = T[rt.NAV_SAT_FIX](header=rt.header(stamp, "gps"), status=status, latitude=40.63 + i * 1e-5,
                                    longitude=-8.65, altitude=10.0, position_covariance=np.eye(3).ravel() * 4.0,
                                    position_covariance_type=2)
            put("/fix", rt.NAV_SAT_FIX, fix, stamp)
            put("/wheel/odom", rt.ODOMETRY, rm.odometry(stamp, 0.1 * i, 0.0, 0.01 * i, 1.0, 0.1), stamp)
    s = open_survey(bag)
    assert s.provenance["topics"] == {"horizontal": "/front/scan", "inclined": "/tilted/scan", "gps": "/fix",
                                      "odometry": "/wheel/odom"}
    assert len(s.gps) == 15  # the five NO_FIX messages give no position
    assert set(s.gps.quality.tolist()) == {1, 2}  # STATUS_FIX -> GPS, SBAS_FIX -> DGPS
    assert np.isnan(s.gps.hdop).all()  # NavSatFix has no HDOP; a covariance is not one
    assert s.pose_odometry.x_m[-1] == pytest.approx(1.9) and s.pose_odometry.yaw_rad[-1] == pytest.approx(0.19)
    assert s.odometry is None


@pytest.mark.parametrize("cut", [1, 3000, "half"])
def test_a_ros1_bag_cut_short_gives_back_its_whole_chunks(three_bags, tmp_path, cut):
    """rosbags opens a bag by its index at the end: cut by one byte, it gave nothing back."""
    from navgis.health import health_report

    surveys, paths = three_bags
    data = paths["ros1"].read_bytes()
    short = tmp_path / "short.bag"
    short.write_bytes(data[: len(data) // 2] if cut == "half" else data[:-cut])
    whole, got = read_bag(paths["ros1"]), read_bag(short)
    k = len(got.horizontal)
    assert 0 < k <= len(whole.horizontal) and (cut == "half" or k == len(whole.horizontal))
    assert np.array_equal(got.horizontal.stamp_ns, whole.horizontal.stamp_ns[:k])
    assert np.array_equal(np.nan_to_num(got.horizontal.ranges_m), np.nan_to_num(whole.horizontal.ranges_m[:k]))
    assert any("index is missing" in w and "rosbag reindex" in w for w in health_report(got)["warnings"])


def _ros2_copy(paths, tmp_path, name):
    bag = tmp_path / name
    shutil.copytree(paths["sqlite3"], bag)
    return bag, next(bag.glob("*.db3"))


@pytest.mark.parametrize("damage", ["cut 1 page", "cut half", "zeroed pages"])
def test_a_damaged_ros2_sqlite_bag_gives_back_its_readable_rows(three_bags, tmp_path, damage):
    """SQLite refused these whole ("database disk image is malformed"): now every readable row is read,
    in order, identical to the intact bag's, and `navgis info` says what was salvaged."""
    from navgis.health import health_report

    _, paths = three_bags
    bag, db3 = _ros2_copy(paths, tmp_path, "damaged")
    data = bytearray(db3.read_bytes())
    n = len(data)
    if damage == "cut 1 page":
        data = data[:-4096]
    elif damage == "cut half":
        data = data[: n // 2]
    else:
        data[n // 2: n // 2 + 3 * 4096] = bytes(3 * 4096)
    db3.write_bytes(bytes(data))
    with pytest.raises(Exception, match="malformed"):  # what rosbags (SQLite) says of it
        from rosbags.highlevel import AnyReader

        with AnyReader([bag]) as r:
            list(r.messages())
    whole, got = read_bag(paths["sqlite3"]), read_bag(bag)
    k = len(got.horizontal)
    lost = {"cut 1 page": 3, "cut half": len(whole.horizontal) // 2 + 10, "zeroed pages": 10}[damage]
    assert len(whole.horizontal) - lost <= k < len(whole.horizontal)
    kept = np.isin(whole.horizontal.stamp_ns, got.horizontal.stamp_ns)
    assert kept.sum() == k  # every scan read back is one of the bag's, whole
    assert np.array_equal(np.nan_to_num(got.horizontal.ranges_m), np.nan_to_num(whole.horizontal.ranges_m[kept]))
    said = [w for w in health_report(got)["warnings"] if "is damaged: salvaged" in w]
    assert len(said) == 1 and "UTC" in said[0]
    assert ("cut short" in said[0]) == (damage != "zeroed pages")


def test_a_ros2_bag_folder_without_metadata_is_read_from_its_db3(three_bags, tmp_path):
    """A recorder killed before it closed writes no metadata.yaml: the .db3 holds everything."""
    _, paths = three_bags
    bag, _ = _ros2_copy(paths, tmp_path, "unclosed")
    (bag / "metadata.yaml").unlink()
    got, whole = open_survey(bag), read_bag(paths["sqlite3"])
    assert values_equal(got.horizontal, whole.horizontal) and values_equal(got.gps, whole.gps)
    assert any("no metadata.yaml" in w and "ros2 bag reindex" in w for w in got.provenance["warnings"])
    empty = tmp_path / "empty-folder"
    empty.mkdir()
    with pytest.raises(FormatError, match="without metadata.yaml or a .db3"):
        open_survey(empty)
