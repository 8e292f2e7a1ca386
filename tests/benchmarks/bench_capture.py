"""Recorder load: `navgis capture` keeping up with a UTM-30LX (40 Hz), a URG-04LX (10 Hz) and a
10 Hz NMEA GPS, as its share of one core, against a baseline in the same run: a process that
only reads the same three ports and throws the bytes away (what any recorder must at least spend).

    python tests/benchmarks/bench_capture.py [--seconds 20]

The emulators run in this process; the recorder and the baseline in their own, so each one's CPU
time is its own (getrusage of the finished child).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

BASELINE = r"""
import sys, time, serial
ports = [serial.Serial(p, 115200, timeout=0) for p in sys.argv[2:]]
end = time.monotonic() + float(sys.argv[1])
n = 0
while time.monotonic() < end:
    got = 0
    for s in ports:
        got += len(s.read(s.in_waiting or 1))
    n += got
    if not got:
        time.sleep(0.002)
print(n)
"""


def _child_cpu(cmd: list[str]) -> tuple[float, str]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=20.0)
    args = ap.parse_args()
    from navgis.capture.emulators import GpsEmulator, HokuyoEmulator
    from navgis.formats.survey_mcap import read_survey
    from navgis.sim.simulate import SimOptions, simulate

    tmp = Path(tempfile.mkdtemp(prefix="navgis-bench-capture-"))
    survey, _ = simulate(SimOptions(scene="plaza", seed=1, duration_s=20.0))
    devices = [HokuyoEmulator(tmp / "horizontal", survey.horizontal, "UTM-30LX"),
               HokuyoEmulator(tmp / "inclined", survey.inclined, "URG-04LX"),
               GpsEmulator(tmp / "gps", list(survey.nmea.sentences), rate_hz=10.0)]
    for d in devices:
        d.start()
    try:
        # The baseline reads while the lasers stream: start them with a plain MD first.
        out = tmp / "bench.mcap"
        rec_cpu, _ = _child_cpu([sys.executable, "-m", "navgis", "capture", "--horizontal", str(devices[0].path),
                                 "--inclined", str(devices[1].path), "--gps", str(devices[2].path), "-o", str(out),
                                 "--duration", str(args.seconds), "-q"])
        s = read_survey(out)
        summary = s.provenance["capture"]
        for d in devices[:2]:
            d.on_plug()  # reset, then stream without a recorder's handshake
            d._handle(b"BM")
            d._handle(b"MD0000108001000" if d.name == "UTM-30LX" else b"MD0044072501000")
        base_cpu, nbytes = _child_cpu([sys.executable, "-c", BASELINE, str(args.seconds), *(str(d.path) for d in devices)])
    finally:
        for d in devices:
            d.close()
    run_cpu = summary["process_cpu_s"]
    report = {
        "seconds": args.seconds,
        "scans_horizontal": len(s.horizontal), "scans_inclined": len(s.inclined), "nmea_sentences": len(s.nmea),
        "dropped": {k: v["dropped"] for k, v in summary.items() if isinstance(v, dict)},
        "recorder_cpu_while_recording_s": run_cpu,
        "recorder_share_of_one_core": round(run_cpu / summary["duration_s"], 4),
        "recorder_process_cpu_incl_startup_s": round(rec_cpu, 3),
        "baseline_read_and_discard_cpu_s": round(base_cpu, 3),
        "baseline_share_of_one_core": round(base_cpu / args.seconds, 4),
        "recorder_vs_baseline": round(run_cpu / max(base_cpu, 1e-6), 2),
        "baseline_bytes": int(nbytes.strip() or 0),
    }
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
