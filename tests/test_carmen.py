"""CARMEN logs: the real Intel Research Lab log, every message layout, damaged and odd timestamps."""

import bz2
import gzip

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from navgis.errors import FormatError
from navgis.formats.carmen import read_carmen


def test_intel_log_reads_with_the_right_counts_and_times(shared_data):
    s = read_carmen(shared_data / "carmen" / "intel.clf.bz2")
    h = s.horizontal
    assert h.ranges_m.shape == (13631, 180)
    # the odometry is each FLASER line's own: one record per scan, at the scan's time (the logger's
    # bursts misplace the 26,915 ODOM lines between scans)
    assert len(s.pose_odometry) == 13631
    assert np.array_equal(s.pose_odometry.stamp_ns, h.stamp_ns)
    assert any("the 26915 ODOM lines are not used" in w for w in s.provenance["warnings"])
    # the first FLASER line's IPC timestamp, to the nanosecond
    assert h.stamp_ns[0] == 976052857_337530000
    assert s.duration_s == pytest.approx(2691.3, abs=0.1)
    assert np.all(np.diff(h.stamp_ns) >= 0)
    assert any("631 records out of time order" in w for w in s.provenance["warnings"])
    # 81.83 m is the SICK's "no return": +inf, not a wall at 82 m
    assert np.isposinf(h.ranges_m).mean() == pytest.approx(0.028, abs=0.005)
    assert np.nanmax(h.ranges_m[np.isfinite(h.ranges_m)]) < 81.83
    assert np.rad2deg(h.spec.angle_increment_rad) == pytest.approx(1.0)
    assert s.provenance["skipped_lines"] == 0


def test_corrected_log_with_relative_zero_and_garbage_times(shared_data):
    s = read_carmen(shared_data / "carmen" / "intel-corrected.log.gz")
    assert len(s.horizontal) == 910
    assert s.horizontal.stamp_ns[0] == 32_906_800_000  # relative seconds stay relative
    assert np.all(np.diff(s.pose_odometry.stamp_ns) >= 0)
    # the scans' span: the odometry is the FLASER lines' own (the ODOM lines ran 40 s longer)
    assert s.duration_s == pytest.approx(2650.9, abs=0.1)
    assert s.provenance["ignored_types"] == {"NEFF": 910}


def _ranges(n, value=1.5):
    return " ".join([str(value)] * n)


LINES = {
    "new": f"FLASER 4 {_ranges(4)} 1 2 0.1 1 2 0.1 1000.5 host 0.5",
    "old": f"FLASER 4 {_ranges(4)} 1 2 0.1 1 2 0.1 1000.5",
    "robot": f"ROBOTLASER1 0 -1.5708 3.14159 0.0174533 30 0.01 0 4 {_ranges(4)} 0 0 0 0 1 2 0.1 0 0 0.5 0.5 0 1000.5 host 0.5",
    "raw": f"RAWLASER1 0 -1.5708 3.14159 0.0174533 30 0.01 0 4 {_ranges(4)} 0 1000.5 host 0.5",
}


@pytest.mark.parametrize("layout", sorted(LINES))
def test_each_laser_layout(tmp_path, layout):
    p = tmp_path / "x.log"
    p.write_text("# comment\nPARAM robot_frontlaser_offset 0.2 nohost 0\n" + LINES[layout] + "\n")
    s = read_carmen(p)
    assert s.horizontal.ranges_m.shape == (1, 4)
    assert s.horizontal.stamp_ns[0] == 1_000_500_000_000
    assert s.horizontal.ranges_m[0] == pytest.approx([1.5] * 4)
    if layout in ("robot", "raw"):
        assert s.horizontal.spec.range_max_m == 30.0
        assert s.horizontal.spec.angle_min_rad == pytest.approx(-1.5708)


@pytest.mark.parametrize("opener", [open, gzip.open, bz2.open], ids=["plain", "gz", "bz2"])
def test_compression_is_found_from_the_bytes(tmp_path, opener):
    p = tmp_path / "log.clf"  # the name says nothing
    with opener(p, "wt") as f:
        f.write(LINES["new"] + "\nODOM 0 0 0 0 0 0 1000.6 host 0.6\n")
    s = read_carmen(p)
    assert len(s.horizontal) == 1 and len(s.pose_odometry) == 1


def test_short_lines_are_counted_with_their_line_number(tmp_path):
    p = tmp_path / "x.log"
    p.write_text("\n".join([LINES["new"], "FLASER 180 1 2 3", "ODOM 1 2", "ODOM a b c d e f 1 h 1", LINES["new"]]) + "\n")
    s = read_carmen(p)
    assert len(s.horizontal) == 2
    assert s.provenance["skipped_lines"] == 3
    assert s.provenance["skipped_examples"][0].startswith("line 2:")


def test_a_file_with_nothing_usable_is_an_error_that_names_it(tmp_path):
    p = tmp_path / "empty.clf"
    p.write_text("")
    with pytest.raises(FormatError, match="empty.clf.*not a CARMEN log"):
        read_carmen(p)
    q = tmp_path / "junk.clf"
    q.write_bytes(b"\x00\xff" * 100)
    with pytest.raises(FormatError, match="junk.clf"):
        read_carmen(q)


def test_wrapped_clock_is_made_continuous(tmp_path):
    lines = [f"ODOM {k} 0 0 0 0 0 {t:.3f} host 0" for k, t in enumerate([4000.0, 4000.1, 4000.2, 1.0, 1.1, 1.2])]
    p = tmp_path / "wrap.log"
    p.write_text("\n".join(lines) + "\n")
    s = read_carmen(p)
    t = s.pose_odometry.stamp_ns * 1e-9
    assert np.all(np.diff(t) > 0)
    assert s.pose_odometry.x_m.tolist() == [0, 1, 2, 3, 4, 5]  # file order kept across the wrap
    assert any("jumped back" in w for w in s.provenance["warnings"])


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.one_of(
    st.sampled_from(list(LINES.values()) + ["ODOM 1 2 3 0 0 0 5 h 5", "PARAM a b", "#x"]),
    st.text(max_size=80),
    st.builds(lambda line, cut: line[:cut], st.sampled_from(list(LINES.values())), st.integers(0, 120)),
), max_size=12))
def test_random_and_mutated_lines_never_crash(tmp_path, lines):
    p = tmp_path / "fuzz.log"
    p.write_text("\n".join(lines), encoding="utf-8", errors="replace")
    try:
        s = read_carmen(p)
    except FormatError as err:
        assert "fuzz.log" in str(err)
        return
    assert s.horizontal is None or np.all(np.diff(s.horizontal.stamp_ns) >= 0)


def _intel_head(shared_data, n_lines: int = 4000) -> list[str]:
    with bz2.open(shared_data / "carmen" / "intel.clf.bz2", "rt") as f:
        lines = [next(f) for _ in range(n_lines)]
    return [ln for ln in lines if ln.startswith(("ODOM", "FLASER"))]


def _with_stamps(lines: list[str], stamp) -> str:
    """The lines with both trailing times replaced by stamp(k) for the k-th record."""
    out = []
    for k, ln in enumerate(lines):
        tok = ln.split()
        tok[-3] = tok[-1] = stamp(k)
        out.append(" ".join(tok))
    return "\n".join(out) + "\n"


@pytest.mark.parametrize("clock", ["zero", "constant", "negative", "wrapped-constant"])
def test_a_broken_clock_is_rebuilt_from_file_order_and_gives_the_same_poses(shared_data, tmp_path, clock):
    """Freiburg campus (every stamp 0), the Infinite Corridor (negative, then a 32-bit value printed
    with %g), and a clock stuck at one value: the scans land at the odometry they were logged with."""
    from navgis.process.dead_reckoning import from_pose_odometry

    lines = _intel_head(shared_data)
    good = tmp_path / "good.log"
    good.write_text("".join(ln if ln.endswith("\n") else ln + "\n" for ln in lines))
    stamps = {"zero": lambda k: "0", "constant": lambda k: "1134864629.5",
              "negative": lambda k: f"{-0.04 * k:.6f}",
              "wrapped-constant": lambda k: f"{-0.04 * k:.6f}" if k < 40 else "4.29497e+09"}[clock]
    bad = tmp_path / f"{clock}.log"
    bad.write_text(_with_stamps(lines, stamps))
    ref, got = read_carmen(good), read_carmen(bad)
    assert len(got.horizontal) == len(ref.horizontal) and np.all(np.diff(got.horizontal.stamp_ns) >= 0)
    assert any("times rebuilt from the file's order" in w for w in got.provenance["warnings"])
    pose = {}
    for name, s in (("ref", ref), ("got", got)):
        tr = from_pose_odometry(s.pose_odometry, 40.0, *s.time_span_ns())
        xyz, _ = tr.interpolate(s.horizontal.stamp_ns)
        pose[name] = xyz[:, :2]
    # Intel's odometry comes in pairs 3 ms apart every 0.3-0.6 s, and 66 of these scans are out of
    # file order by up to 0.8 s: a uniform file-order clock places most scans within centimetres of
    # where the true clock does, and none by more than a couple of odometry steps
    err = np.hypot(*(pose["got"] - pose["ref"]).T)
    assert np.median(err) < 0.02 and np.percentile(err, 90) < 0.08 and err.max() < 0.3
    # every scan is kept (in file order, where the good clock sorts 66 of them differently)
    rows = [sorted(np.nan_to_num(s.horizontal.ranges_m, posinf=-1).tobytes()[k:k + 720]
                   for k in range(0, s.horizontal.ranges_m.nbytes, 720)) for s in (got, ref)]
    assert rows[0] == rows[1]


def test_odometry_in_flaser_lines_is_read_when_there_are_no_odom_lines(shared_data, tmp_path):
    """MIT CSAIL has no ODOM lines: the odometry is in each FLASER line's odom_x odom_y odom_theta."""
    s = read_carmen(shared_data / "carmen" / "mit-csail.clf.bz2")
    assert s.pose_odometry is not None and len(s.pose_odometry) == len(s.horizontal) == 1988
    assert any("FLASER lines' odometry fields" in w for w in s.provenance["warnings"])
    assert not any("rebuilt" in w for w in s.provenance["warnings"])
    path = np.hypot(np.diff(s.pose_odometry.x_m), np.diff(s.pose_odometry.y_m)).sum()
    assert 300 < path < 500                         # the 380 m path, not nothing
    from navgis.health import health_report

    assert health_report(s)["odometry"]["poses"] == 1988


def test_a_clock_jump_of_a_day_does_not_make_millions_of_poses(tmp_path):
    from navgis.model import PoseOdometry
    from navgis.process.dead_reckoning import from_pose_odometry

    t = np.concatenate([np.arange(0, 60e9, 25e6), 86400e9 + np.arange(0, 60e9, 25e6)]).astype(np.int64)
    n = len(t)
    odo = PoseOdometry(t, np.linspace(0, 10, n), np.zeros(n), np.zeros(n), np.ones(n), np.zeros(n))
    tr = from_pose_odometry(odo, 40.0)
    assert len(tr) <= n + 2                          # the two minutes, not the day between them
    wrapped = PoseOdometry(np.array([0, 4_294_967_296 * 10**9 // 1000 * 1000], dtype=np.int64), np.zeros(2),
                           np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2))
    assert len(from_pose_odometry(wrapped, 40.0)) == 2


@pytest.mark.parametrize("suffix", [".gz", ".bz2"])
def test_a_compressed_log_cut_short_keeps_what_came_before(shared_data, tmp_path, suffix):
    data = (shared_data / "carmen" / "intel.clf.bz2").read_bytes()
    text = bz2.decompress(data)[:3_000_000]
    packed = gzip.compress(text) if suffix == ".gz" else bz2.compress(text)
    cut = tmp_path / f"cut.clf{suffix}"
    cut.write_bytes(packed[: len(packed) * 2 // 3])
    s = read_carmen(cut)
    assert len(s.horizontal) > 1000
    assert any("compressed data damaged after line" in w for w in s.provenance["warnings"])
    early = tmp_path / f"early.clf{suffix}"
    early.write_bytes(packed[:10] + bytes(200) + packed[210:4000])
    from navgis.formats.detect import open_survey

    with pytest.raises(FormatError, match="damaged"):
        open_survey(early)


def test_a_file_without_newlines_is_refused_without_reading_it_whole(tmp_path):
    import resource

    big = tmp_path / "one-line.log"
    with open(big, "wb") as f:
        for _ in range(64):
            f.write(b"x" * (1 << 20))
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(FormatError, match="longer than"):
        read_carmen(big)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 50_000   # kB: not the 64 MB file
