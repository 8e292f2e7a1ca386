"""Live capture through real pseudo-terminals: the SCIP 2.0 and NMEA drivers against the emulators,
the crash-safe recorder (kill -9, unplugged devices, a full disk), and the framing of bad bytes."""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from navgis.capture import scip
from navgis.capture.clock import ClockSync
from navgis.capture.emulators import GpsEmulator, HokuyoEmulator
from navgis.capture.hokuyo import Hokuyo
from navgis.capture.nmea_reader import NmeaFramer, nmea_checksum_ok
from navgis.capture.recorder import CaptureOptions, Recorder
from navgis.errors import DeviceError, OutputError
from navgis.formats.survey_mcap import read_survey
from navgis.model.laser import URG_04LX, UTM_30LX

pytestmark = pytest.mark.timeout(120)


def _matched(recorded_ns: np.ndarray, true_ns: np.ndarray, tol_ns: int) -> np.ndarray:
    """For each true stamp, whether a recorded one lies within tol."""
    if len(recorded_ns) == 0:
        return np.zeros(len(true_ns), bool)
    k = np.clip(np.searchsorted(recorded_ns, true_ns), 1, len(recorded_ns) - 1)
    near = np.minimum(np.abs(recorded_ns[k] - true_ns), np.abs(recorded_ns[k - 1] - true_ns))
    return near <= tol_ns


# -- the SCIP driver -------------------------------------------------------------------------------

@pytest.mark.parametrize("model, spec", [("UTM-30LX", UTM_30LX), ("URG-04LX", URG_04LX)])
def test_the_scan_geometry_comes_from_pp(tmp_path, short_sim, model, spec):
    survey, _ = short_sim
    scans = survey.horizontal if model == "UTM-30LX" else survey.inclined
    with HokuyoEmulator(tmp_path / "laser", scans, model):
        d = Hokuyo(str(tmp_path / "laser"))
        info = d.connect()
        got = info.spec()
        d.start()
        scan = d.read_scan(1.0)
        d.stop()
        d.close()
    assert info.model == model and info.version["PROT"] == "SCIP 2.0" and info.state["STAT"].startswith("Stable")
    assert got.beam_count == spec.beam_count and got.scan_period_s == spec.scan_period_s
    assert got.angle_min_rad == pytest.approx(spec.angle_min_rad, abs=1e-12)
    assert got.angle_increment_rad == pytest.approx(spec.angle_increment_rad, abs=1e-15)
    assert got.range_min_m == pytest.approx(spec.range_min_m, abs=3e-3)
    assert scan is not None and len(scan.ranges_m) == spec.beam_count
    # the scan is one of the simulator's, to the millimetre, with no-returns kept as +inf
    truth = np.asarray(scans.ranges_m, dtype=np.float64)
    both = np.isfinite(truth) & np.isfinite(scan.ranges_m)
    err = np.where(both, np.abs(np.nan_to_num(truth) - np.nan_to_num(scan.ranges_m)), 0).max(axis=1).min()
    assert err <= 0.0006
    assert np.isposinf(scan.ranges_m).any()


def test_intensities_come_with_me(tmp_path, short_sim):
    survey, _ = short_sim
    with HokuyoEmulator(tmp_path / "laser", survey.horizontal, "UTM-30LX") as emu:
        d = Hokuyo(str(tmp_path / "laser"), intensity=True)
        d.connect()
        d.start()
        scan = d.read_scan(1.0)
        d.stop()
        d.close()
    assert b"ME0000108001000" in emu.commands
    assert scan.intensities is not None and len(scan.intensities) == 1081
    hit = np.isfinite(scan.ranges_m)
    assert hit.sum() > 300
    # the emulator's echo fades linearly with range: the pairs arrived matched, beam by beam
    assert np.corrcoef(scan.ranges_m[hit], scan.intensities[hit])[0, 1] < -0.99


@pytest.mark.parametrize("fault", ["boot_scip1", "boot_time_adjust"])
def test_the_driver_recovers_a_sensor_in_scip11_or_stuck_in_time_adjust(tmp_path, short_sim, fault):
    survey, _ = short_sim
    with HokuyoEmulator(tmp_path / "laser", survey.inclined, "URG-04LX", **{fault: True}) as emu:
        d = Hokuyo(str(tmp_path / "laser"))
        d.connect()
        d.start()
        assert d.read_scan(1.0) is not None
        d.stop()
        d.close()
    sent = emu.commands
    assert (b"SCIP2.0" in sent) == (fault == "boot_scip1")
    assert sent[:2] == ([b"QT", b"SCIP2.0"] if fault == "boot_scip1" else [b"QT", b"TM2"])


def test_the_driver_probes_baud_rates_then_switches_with_ss(tmp_path, short_sim):
    survey, _ = short_sim
    with HokuyoEmulator(tmp_path / "laser", survey.inclined, "URG-04LX", baud=19200) as emu:
        d = Hokuyo(str(tmp_path / "laser"), baudrate=115200)
        d.connect()
        assert d.link.baudrate == 115200 and emu.fixed_baud == 115200
        d.close()
    assert b"SS115200" in emu.commands


def test_status_codes_become_errors_that_name_the_port_and_the_meaning(tmp_path, short_sim):
    survey, _ = short_sim
    with HokuyoEmulator(tmp_path / "laser", survey.inclined, "URG-04LX"):
        d = Hokuyo(str(tmp_path / "laser"), name="inclined")
        d.connect()
        with pytest.raises(DeviceError, match=r"inclined \(.*laser\): MD0044080001000 refused .*'04'.*out of range"):
            d._require(scip.measurement_command("MD", 44, 800))
        d.close()
    with pytest.raises(DeviceError, match=r"inclined \(/nonexistent/ttyACM9\): cannot open the port: no such device"):
        Hokuyo("/nonexistent/ttyACM9", name="inclined").connect()


def test_silence_is_a_clear_error(tmp_path):
    with GpsEmulator(tmp_path / "gps", ["$GPGGA,1*00"]):  # a tty that never speaks SCIP
        with pytest.raises(DeviceError, match="no SCIP answer at 115200, 19200"):
            Hokuyo(str(tmp_path / "gps")).connect()


def test_the_clock_sync_unwraps_and_follows_drift():
    rng = np.random.default_rng(1)
    drift = 80e-6                                   # the sensor's clock runs 80 ppm fast
    host0 = 1_700_000_000_000_000_000
    start_ms = (1 << 24) - 30_000                   # wraps 30 s in
    def sensor_ms(host_ns):
        return int(start_ms + (host_ns - host0) * (1 + drift) / 1e6) % (1 << 24)
    samples = [(host0 + k * 3_000_000, sensor_ms(host0 + k * 3_000_000 + 1_000_000), host0 + k * 3_000_000 + 2_000_000)
               for k in range(5)]
    sync = ClockSync.from_round_trips(samples)
    errors = []
    for k in range(120 * 40):                       # 2 minutes of 40 Hz scans
        true = host0 + 20_000_000 + k * 25_000_000
        recv = true + 19_000_000 + int(rng.exponential(2e6))   # sweep, then USB delay with a tail
        errors.append(sync.stamp(sensor_ms(true), recv) - true)
    errors = np.abs(np.array(errors)) / 1e6
    assert errors[-40 * 60:].max() < 1.5             # ms, over the last minute: 80 ppm alone would be 9.6 ms
    assert sync.drift_ppm == pytest.approx(80, abs=8)


# -- the recorder ----------------------------------------------------------------------------------

def test_a_recording_accounts_for_every_scan_and_fix(tmp_path, rig_devices):
    h, i, g = rig_devices(horizontal={"drift_ppm": 150, "clock_start_ms": (1 << 24) - 1500},
                          inclined={"corrupt_every": 6},
                          gps={"rate_hz": 2, "garbage_every": 3, "corrupt_every": 5, "paused": True})
    out = tmp_path / "s.mcap"
    rec = Recorder(CaptureOptions(out, str(h.path), str(i.path), str(g.path), duration_s=4.0))
    rec.connect()
    g.resume()  # the GPS speaks only while the recorder listens, so every sentence sent can be found
    threading.Timer(3.5, g.pause).start()
    summary = rec.run()
    s = read_survey(out)
    assert len(s.horizontal) == len(h.sent.stamps_ns) >= 150
    assert len(s.inclined) + i.sent.corrupted == len(i.sent.stamps_ns) and i.sent.corrupted >= 5
    assert summary["inclined"]["bad"] == i.sent.corrupted
    # stamps: the sensor's wrapping, drifting clock mapped onto host time
    err_ms = np.abs(s.horizontal.stamp_ns - np.array(h.sent.stamps_ns)) / 1e6
    assert err_ms.max() < 3.0
    assert _matched(s.inclined.stamp_ns, np.array(i.sent.stamps_ns), 3_000_000).sum() == len(s.inclined)
    # GPS: every sentence sent is recorded, except the corrupted ones; garbage runs counted
    assert len(s.nmea) + g.sent.corrupted == g.sentences_sent
    assert summary["gps"]["bad_checksum"] == g.sent.corrupted and summary["gps"]["garbage"] == g.sent.garbage
    assert all(nmea_checksum_ok(x) for x in s.nmea.sentences) and len(s.gps) >= 6
    assert s.rig.horizontal.spec.beam_count == 1081 and s.provenance["devices"]["inclined"]["model"] == "URG-04LX"
    assert s.provenance["capture"]["horizontal"]["messages"] == len(s.horizontal)


def test_an_unplugged_device_leaves_a_marked_gap_and_the_rest_keeps_recording(tmp_path, rig_devices):
    h, i, g = rig_devices()
    out = tmp_path / "s.mcap"
    rec = Recorder(CaptureOptions(out, str(h.path), str(i.path), str(g.path), duration_s=6.0))

    def pull_the_cables():
        time.sleep(1.5)
        i.unplug()
        g.unplug()
        time.sleep(1.5)
        i.replug()
        g.replug()

    threading.Thread(target=pull_the_cables, daemon=True).start()
    summary = rec.run()
    s = read_survey(out)
    events = [(e["stream"], e["event"]) for e in s.provenance["capture_events"]]
    assert ("inclined", "lost") in events and ("inclined", "back") in events and ("gps", "back") in events
    assert summary["inclined"]["gaps"] == 1 and summary["horizontal"]["gaps"] == 0
    gaps = np.diff(s.inclined.stamp_ns) / 1e9
    assert gaps.max() > 1.2 and (gaps > 0.15).sum() == 1            # one gap, where the cable was out
    assert np.diff(s.horizontal.stamp_ns).max() / 1e9 < 0.1          # the other laser never paused
    lost = next(e["t_ns"] for e in s.provenance["capture_events"] if e == {**e, "stream": "inclined", "event": "lost"})
    assert (s.inclined.stamp_ns > lost).sum() >= 15                  # it came back and recorded on
    from navgis.health import health_report

    warned = [w for w in health_report(s)["warnings"] if w.startswith("capture: inclined lost at")]
    assert len(warned) == 1 and "back after 1." in warned[0]          # `navgis info` tells the gap


def _capture_cmd(out: Path, h, i, g, *extra: str) -> list[str]:
    return [sys.executable, "-m", "navgis", "capture", "--horizontal", str(h.path), "--inclined", str(i.path),
            "--gps", str(g.path), "-o", str(out), *extra]


def test_kill_9_loses_at_most_the_last_second(tmp_path, rig_devices):
    h, i, g = rig_devices(gps={"rate_hz": 5})
    out = tmp_path / "s.mcap"
    proc = subprocess.Popen(_capture_cmd(out, h, i, g), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 30
    while not (out.exists() and len(h.sent.stamps_ns) > 120) and time.monotonic() < deadline:  # 3 s of scans
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    killed_ns = time.time_ns()
    proc.wait()
    s = read_survey(out)  # no repair step
    for emu, got in ((h, s.horizontal.stamp_ns), (i, s.inclined.stamp_ns)):
        older = np.array([t for t in emu.sent.stamps_ns if t < killed_ns - 1_000_000_000])
        assert len(older) > 15 and _matched(got, older, 3_000_000).all()
    # the GPS spoke before the recorder opened its port; count the epochs sent since its first sentence
    listening = s.nmea.stamp_ns[0] - 50_000_000
    older_fixes = [t for t in g.sent.stamps_ns if listening <= t < killed_ns - 1_000_000_000]
    recorded_older = (s.nmea.stamp_ns < killed_ns - 1_000_000_000).sum()
    assert recorded_older >= 2 * len(older_fixes) > 0  # two sentences per epoch


def test_a_full_disk_stops_the_recording_cleanly(tmp_path, rig_devices):
    h, i, g = rig_devices()
    out = tmp_path / "s.mcap"

    def small_disk():  # a 300 kB file-size limit stands in for a full disk: writes fail with EFBIG
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000))

    proc = subprocess.run(_capture_cmd(out, h, i, g, "--duration", "20", "-q"), capture_output=True, text=True,
                          timeout=60, preexec_fn=small_disk)
    assert proc.returncode == 1
    assert "writing failed" in proc.stderr and "Traceback" not in proc.stderr
    s = read_survey(out)
    assert len(s.horizontal) > 10 and len(s.inclined) > 2  # everything up to the last flush is there


def test_bad_ports_and_an_existing_survey_are_refused_before_recording(tmp_path, rig_devices):
    h, i, g = rig_devices()
    out = tmp_path / "s.mcap"
    proc = subprocess.run([sys.executable, "-m", "navgis", "capture", "--horizontal", "/dev/ttyNOPE0", "-o", str(out)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and "horizontal (/dev/ttyNOPE0): cannot open the port" in proc.stderr
    assert not out.exists()
    out.write_bytes(b"an earlier survey")
    with pytest.raises(OutputError, match="exists; choose another name or pass --overwrite"):
        Recorder(CaptureOptions(out, gps=str(g.path), duration_s=0.5)).run()
    assert out.read_bytes() == b"an earlier survey"


# -- NMEA framing ----------------------------------------------------------------------------------

GGA = "$GPGGA,123519,4037.988,N,00839.562,W,1,08,0.9,12.4,M,51.0,M,,*65"


def test_nmea_checksums_worked_by_hand():
    # XOR of "GPGLL,4916.45,N,12311.12,W,225444,A," is 0x1D (the classic NMEA example)
    assert nmea_checksum_ok("$GPGLL,4916.45,N,12311.12,W,225444,A,*1D") is True
    assert nmea_checksum_ok("$GPGLL,4916.45,N,12311.12,W,225444,A,*1d") is True   # lowercase, as gpsd allows
    assert nmea_checksum_ok("$GPGLL,4916.45,N,12311.12,W,225444,A,*1E") is False
    assert nmea_checksum_ok("$GPGLL,4916.45,N,12311.12,W,225444,A,") is None


def test_nmea_framing_resynchronises_after_garbage_and_split_reads():
    assert nmea_checksum_ok(GGA) is True
    f = NmeaFramer()
    stream = (b"\x00\xff\xfe garbage " + GGA.encode() + b"\r\n" + b"$GPGGA,1235" + b"$GPRMC,cut" + b"\r\n"
              + bytes(range(0x80, 0xa0)) + GGA.encode()[:20])
    out = []
    for k in range(0, len(stream), 7):  # bytes arrive in small pieces
        out += f.feed(stream[k:k + 7])
    out += f.feed(GGA.encode()[20:] + b"\r\n" + GGA.replace("*65", "*64").encode() + b"\r\n")
    # a sentence without a checksum is legal NMEA: kept, and counted
    assert out == [GGA, "$GPRMC,cut", GGA] and f.counts.no_checksum == 1
    # the leading junk, the sentence cut off by another '$', the binary run; one wrong checksum
    assert f.counts.garbage == 3 and f.counts.bad_checksum == 1
    assert f.counts.fix_quality == 1 and f.counts.satellites == 8


def test_emulate_then_capture_from_the_command_line(tmp_path):
    """What a user without hardware does: `navgis emulate` in one terminal, `navgis capture` in another."""
    devices = tmp_path / "devices"
    emu = subprocess.Popen([sys.executable, "-m", "navgis", "emulate", "--dir", str(devices), "--duration", "5",
                            "--gps-rate", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not all((devices / n).exists() for n in ("horizontal", "inclined", "gps")) and time.monotonic() < deadline:
            time.sleep(0.1)
        out = tmp_path / "try.mcap"
        rec = subprocess.run([sys.executable, "-m", "navgis", "capture", "--horizontal", str(devices / "horizontal"),
                              "--inclined", str(devices / "inclined"), "--gps", str(devices / "gps"), "-o", str(out),
                              "--duration", "2"], capture_output=True, text=True, timeout=60)
    finally:
        emu.send_signal(signal.SIGINT)
        emu.wait(timeout=10)
    assert rec.returncode == 0, rec.stderr
    assert "horizontal: SOKUIKI Sensor TOP-URG UTM-30LX serial H0900001, 1081 beams, 40 Hz, 60 m" in rec.stderr
    assert "horizontal ok" in rec.stderr and "fix 1" in rec.stderr  # the live status lines
    s = read_survey(out)
    assert 60 <= len(s.horizontal) <= 90 and 15 <= len(s.inclined) <= 23 and len(s.nmea) >= 4
    assert emu.returncode == 0 and not any((devices / n).exists() for n in ("horizontal", "inclined", "gps"))


def test_the_gps_rate_shown_is_of_fixes_not_of_sentences(short_sim):
    """A 1 Hz receiver sending GGA and RMC each second was shown as "gps 2.0 Hz"."""
    from navgis.capture.recorder import epoch_of

    survey, _ = short_sim
    sentences = list(survey.nmea.sentences)
    epochs = [epoch_of(x) for x in sentences]
    new = [e is not None and e != prev for prev, e in zip([None] + epochs[:-1], epochs)]
    gga = sum(1 for x in sentences if x[3:6] == "GGA")
    assert len(sentences) >= 2 * gga > 0 and sum(new) == gga
    assert epoch_of("$GPGGA,130711.00,4038.0,N,00839.0,W,1,08,1.0,10.0,M,50.0,M,,*4A") == epoch_of(
        "$GPRMC,130711,A,4038.0,N,00839.0,W,0.0,0.0,180626,,,A*6B") == 130711.0
    assert epoch_of("$GPGSV,3,1,11,...*00") is None
