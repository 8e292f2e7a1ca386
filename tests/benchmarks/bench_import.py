"""Import throughput, as ratios against the libraries' own plain use on the same files.

    python tests/benchmarks/bench_import.py [--runs 5]

ROS bag: navgis's read_bag (roles, mounts, REP 117, arrays) against rosbags' AnyReader
iterating and deserialising every message of the same bag. CARMEN: the Intel log, lines per
second, against a bare `line.split()` pass over the same decompressed text. Medians,
alternating A, B.
"""

from __future__ import annotations

import argparse
import bz2
import statistics
import tempfile
import time
from pathlib import Path

SHARED = Path(__file__).resolve().parents[3] / "shared" / "data"


def _t(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    from rosbags.highlevel import AnyReader

    from navgis.formats import ros_types as rt
    from navgis.formats.carmen import read_carmen
    from navgis.formats.rosbag import read_bag, write_bag
    from navgis.sim.simulate import SimOptions, simulate

    tmp = Path(tempfile.mkdtemp(prefix="navgis-bench-"))
    survey, _ = simulate(SimOptions(scene="plaza"))
    bag = write_bag(survey, tmp / "demo.bag", "ros1")
    print(f"ROS 1 bag of the demo survey: {bag.stat().st_size / 1e6:.1f} MB, {survey.summary()}")

    def raw() -> None:
        with AnyReader([bag], default_typestore=rt.typestore()) as r:
            for conn, _, data in r.messages():
                r.deserialize(data, conn.msgtype)

    ours, base = [], []
    read_bag(bag)
    raw()
    for _ in range(args.runs):
        ours.append(_t(lambda: read_bag(bag)))
        base.append(_t(raw))
    a, b = statistics.median(ours), statistics.median(base)
    print(f"read_bag {a * 1000:.0f} ms vs rosbags raw iteration + deserialise {b * 1000:.0f} ms: "
          f"ratio {a / b:.2f} (navgis / rosbags); {survey.duration_s / a:.0f}x real time")

    intel = SHARED / "carmen" / "intel.clf.bz2"
    if intel.exists():
        text = bz2.decompress(intel.read_bytes()).decode()
        n_lines = text.count("\n")

        def split_only() -> None:
            for line in bz2.open(intel, "rt"):
                line.split()

        ours, base = [], []
        for _ in range(max(1, args.runs // 2)):
            ours.append(_t(lambda: read_carmen(intel)))
            base.append(_t(split_only))
        a, b = statistics.median(ours), statistics.median(base)
        print(f"CARMEN Intel log ({n_lines} lines, 2691 s): read_carmen {a:.2f} s = {n_lines / a / 1e3:.0f}k lines/s, "
              f"bare decompress+split {b:.2f} s: ratio {a / b:.2f}; {2691.3 / a:.0f}x real time")


if __name__ == "__main__":
    main()
