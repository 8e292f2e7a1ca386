"""Nothing lost: what an export writes never replaces an input or a good file with a bad one, and a
damaged survey gives back what it still holds."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from navgis.cli.main import cli


def test_save_project_never_overwrites_the_survey_or_an_existing_file(short_survey_file, tmp_path):
    survey = tmp_path / "s3.mcap"
    survey.write_bytes(short_survey_file.read_bytes())
    before = survey.read_bytes()
    r = CliRunner().invoke(cli, ["export", str(survey), "-o", str(tmp_path / "p.gpkg"), "--save-project", str(survey)])
    assert r.exit_code == 2 and "is the input" in r.output
    assert survey.read_bytes() == before and not (tmp_path / "p.gpkg").exists()   # refused before any work
    existing = tmp_path / "old.toml"
    existing.write_text("# mine\n")
    r = CliRunner().invoke(cli, ["export", str(survey), "-o", str(tmp_path / "p.kml"), "--save-project", str(existing)])
    assert r.exit_code == 2 and "exists; add --overwrite" in r.output and existing.read_text() == "# mine\n"
    assert not (tmp_path / "p.kml").exists()
    r = CliRunner().invoke(cli, ["export", str(survey), "-o", str(tmp_path / "p.kml"), "--save-project",
                                 str(tmp_path / "p.kml")])
    assert r.exit_code == 2 and "given twice" in r.output
    r = CliRunner().invoke(cli, ["export", str(survey), "-o", str(tmp_path / "nowhere" / "p.kml")])
    assert r.exit_code == 2 and "does not exist" in r.output
    r = CliRunner().invoke(cli, ["export", str(survey), "-o", str(tmp_path / "p.kml"), "--save-project",
                                 str(existing), "--overwrite", "-q"])
    assert r.exit_code == 0, r.output
    assert "schema_version" in existing.read_text()


def test_what_a_geotiff_writes_beside_it_is_checked_before_any_work(short_survey_file, tmp_path):
    """m.tif comes with m-height.tif, m.qml and m.tif.aux.xml: none is replaced without --overwrite."""
    mine = tmp_path / "m-height.tif"
    mine.write_bytes(b"someone else's raster")
    r = CliRunner().invoke(cli, ["export", str(short_survey_file), "-o", str(tmp_path / "m.tif")])
    assert r.exit_code == 2 and "m-height.tif exists; add --overwrite" in r.output
    assert mine.read_bytes() == b"someone else's raster" and not (tmp_path / "m.tif").exists()


def test_localise_refuses_to_write_over_its_survey(short_survey_file, tmp_path):
    survey = tmp_path / "s.csv"
    survey.write_bytes(b"not really")
    r = CliRunner().invoke(cli, ["localise", str(survey), "-o", str(survey)])
    assert r.exit_code == 2 and "is the input" in r.output and survey.read_bytes() == b"not really"


FULL_DISK = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)          # a write past the limit fails with EFBIG, as on a full disk
resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
from navgis.cli.main import main
sys.argv = ["navgis"] + sys.argv[1:]
main()
"""


@pytest.mark.parametrize("suffix", [".tif", ".gpkg", ".kmz", ".laz"])
def test_a_full_disk_keeps_the_previous_good_output_and_says_which_file(short_survey_file, tmp_path, suffix):
    out = tmp_path / f"z{suffix}"
    r = CliRunner().invoke(cli, ["export", str(short_survey_file), "-o", str(out), "-q", "--preset", "thesis"])
    assert r.exit_code == 0, r.output
    good = out.read_bytes()
    limit = max(4096, len(good) // 3)
    script = tmp_path / "full.py"
    script.write_text(FULL_DISK.format(limit=limit))
    p = subprocess.run([sys.executable, str(script), "export", str(short_survey_file), "-o", str(out), "--overwrite",
                        "-q", "--preset", "thesis", "--set", "export.raster_cell_m=0.05"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 1, p.stderr
    assert str(out) in p.stderr and "Traceback" not in p.stderr and "wrote" not in p.stdout
    assert out.read_bytes() == good
    assert [f.name for f in tmp_path.iterdir() if ".part" in f.name] == []


def _chunk_spans(path: Path):
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    spans = []
    with open(path, "rb") as f:
        for rec in StreamReader(f, emit_chunks=True).records:
            if isinstance(rec, Chunk):
                spans.append((f.tell() - len(rec.data), f.tell(), rec.message_start_time, rec.message_end_time))
    return spans


def test_a_damaged_chunk_loses_only_its_own_messages(short_sim, tmp_path):
    from navgis.formats.survey_mcap import SurveyWriter, read_survey
    from navgis.formats import ros_messages as rm
    from navgis.formats import ros_types as rt
    from navgis.health import health_report

    survey, _ = short_sim
    path = tmp_path / "chunks.mcap"
    with open(path, "wb") as f:   # small chunks, as live capture's half-second flushes make them
        w = SurveyWriter(f, survey.rig, survey.provenance, chunk_size=64 << 10)
        for topic, typename, msg, stamp in rm.survey_messages(survey):
            w.write(topic, typename, msg, stamp)
        w.close()
    whole = read_survey(path)
    spans = _chunk_spans(path)
    assert len(spans) > 10
    data = bytearray(path.read_bytes())
    start, end, t0, t1 = spans[len(spans) // 2]
    data[start + 100:start + 400] = bytes(300)            # a zeroed block inside one chunk's compressed data
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    got = read_survey(damaged)
    lost = len(whole.horizontal) - len(got.horizontal)
    assert 0 < lost < 0.2 * len(whole.horizontal)
    kept = ~((whole.horizontal.stamp_ns >= t0) & (whole.horizontal.stamp_ns <= t1))
    assert np.array_equal(got.horizontal.stamp_ns, whole.horizontal.stamp_ns[kept])
    assert len(got.inclined) > 0.8 * len(whole.inclined) and len(got.gps) > 0.8 * len(whole.gps)
    warning = got.provenance["read_warning"]
    assert "damaged chunk" in warning and str(t0) in warning
    assert any("damaged chunk" in w for w in health_report(got)["warnings"])
    r = CliRunner().invoke(cli, ["info", str(damaged)])
    assert r.exit_code == 0 and "damaged chunk" in r.output


def test_a_survey_cut_in_its_framing_keeps_what_came_before(short_survey_file, tmp_path):
    from navgis.formats.survey_mcap import read_survey

    data = bytearray(short_survey_file.read_bytes())
    cut = len(data) // 2
    data[cut:cut + 16] = b"\xff" * 16     # garbage where a record header may be: framing may be lost
    bad = tmp_path / "framing.mcap"
    bad.write_bytes(bytes(data))
    got = read_survey(bad)                # never an internal error: what could be read, and why not the rest
    assert len(got.horizontal) > 0 and got.provenance.get("read_warning")


@pytest.mark.parametrize("prefix", [b"A,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n",
                                    bytes(range(256)) * 2, b"\xb5b\x01\x07\x5c\x00" + bytes(90),
                                    np.random.default_rng(3).integers(0, 256, 4096, dtype=np.uint8).tobytes()])
def test_an_nmea_capture_that_starts_mid_sentence_or_after_noise_is_read(shared_data, tmp_path, prefix):
    """A serial capture begins wherever the port was opened: the fixes are those of the clean log."""
    from navgis.formats.detect import open_survey

    clean = shared_data / "nmea" / "bu353-glonass.log"
    ref = open_survey(clean)
    dirty = tmp_path / "capture.log"
    dirty.write_bytes(prefix + clean.read_bytes())
    got = open_survey(dirty)
    assert len(got.gps) == len(ref.gps) > 0
    assert np.allclose(got.gps.lat_deg, ref.gps.lat_deg) and np.allclose(got.gps.lon_deg, ref.gps.lon_deg)


@pytest.mark.parametrize("sets, says", [
    (["vehicle.width_m=true"], "expected a number, not true/false"),
    (["accumulation.min_range_m=6"], "must be below max_range_m"),
    (["vehicle.width_m=1" + "0" * 5000], "digits"),
    (['export.name="a\nb"'], "line break"),
    (["georef.gamma_deg=nan"], "finite"),
])
def test_bad_configuration_is_refused_in_one_line(short_survey_file, tmp_path, sets, says):
    args = ["export", str(short_survey_file), "-o", str(tmp_path / "x.kml")]
    for s in sets:
        args += ["--set", s]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 1 and says in r.output and "internal error" not in r.output
    assert not (tmp_path / "x.kml").exists()


def test_a_bom_in_a_toml_file_is_read(tmp_path):
    from navgis.config import load_config

    p = tmp_path / "bom.toml"
    p.write_bytes("\ufeff[vehicle]\nwidth_m = 0.7\n".encode("utf-8"))
    assert load_config(p).vehicle.width_m == 0.7


@pytest.mark.parametrize("what", ["fifo", "device", "nested", "self"])
def test_devices_fifos_and_projects_that_name_themselves_are_refused(short_survey_file, tmp_path, what):
    args = None
    if what == "fifo":
        fifo = tmp_path / "s.mcap"
        os.mkfifo(fifo)
        args = ["info", str(fifo)]
    elif what == "device":
        args = ["export", "/dev/zero", "-o", str(tmp_path / "x.kml")]
    else:
        project = tmp_path / "p.toml"
        target = "p.toml" if what == "self" else "deep.toml"
        project.write_text(f'schema_version = 1\nsurvey = "{target}"\n[config]\n')
        (tmp_path / "deep.toml").write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
        args = ["export", "--project", str(project), "-o", str(tmp_path / "x.kml")]
    p = subprocess.run([sys.executable, "-m", "navgis", *args], capture_output=True, text=True, timeout=60)
    assert p.returncode == 1, p.stderr
    assert "internal error" not in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) <= 3


def _export_cmd(survey, outs):
    args = [sys.executable, "-m", "navgis", "export", str(survey), "--overwrite", "-q", "--preset", "thesis"]
    for o in outs:
        args += ["-o", str(o)]
    return args


def _kill_at_random_moments(survey, tmp_path, how: str, moments: int, seed: int) -> None:
    """Kill at random moments of an export: the previous outputs are intact each time, and the next
    run leaves no temporary file behind."""
    import signal
    import time

    outs = [tmp_path / n for n in ("m.gpkg", "m.kmz", "m.tif", "m.laz")]
    assert subprocess.run(_export_cmd(survey, outs), capture_output=True, timeout=300).returncode == 0
    good = {o: o.read_bytes() for o in outs}
    t_full = time.perf_counter()
    subprocess.run(_export_cmd(survey, outs), capture_output=True, timeout=300)
    t_full = time.perf_counter() - t_full
    rng = np.random.default_rng(seed)
    for moment in rng.uniform(0.2, 1.0, moments) * t_full:
        p = subprocess.Popen(_export_cmd(survey, outs), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        time.sleep(moment)
        p.send_signal(getattr(signal, how))
        _, err = p.communicate(timeout=120)
        for o in outs:   # each output is the previous one or a complete new one (the same bytes here)
            assert o.read_bytes() == good[o], (how, moment, o)
        if how != "SIGKILL":
            assert b"Traceback" not in err
            assert [f.name for f in tmp_path.iterdir() if ".part" in f.name] == []
    assert subprocess.run(_export_cmd(survey, outs), capture_output=True, timeout=300).returncode == 0
    assert [f.name for f in tmp_path.iterdir() if ".part" in f.name] == []


@pytest.mark.parametrize("how, moments", [("SIGKILL", 3), ("SIGTERM", 2), ("SIGHUP", 1)])
def test_a_killed_export_keeps_the_previous_outputs_and_leaves_nothing_after_the_next_run(short_survey_file, tmp_path,
                                                                                        how, moments):
    _kill_at_random_moments(short_survey_file, tmp_path, how, moments, seed=len(how))


@pytest.mark.slow
def test_kill_9_at_50_random_moments_of_an_export(short_survey_file, tmp_path):
    _kill_at_random_moments(short_survey_file, tmp_path, "SIGKILL", 50, seed=50)


def test_simulate_and_localise_map_never_overwrite_their_side_files(short_survey_file, tmp_path):
    truth = tmp_path / "s.truth.json"
    truth.write_text("mine")
    r = CliRunner().invoke(cli, ["simulate", "-o", str(tmp_path / "s.mcap"), "--duration", "2"])
    assert r.exit_code == 2 and "exists" in r.output and truth.read_text() == "mine"
    assert not (tmp_path / "s.mcap").exists()
    pgw = tmp_path / "m.pgw"
    pgw.write_text("mine")
    r = CliRunner().invoke(cli, ["localise", str(short_survey_file), "-o", str(tmp_path / "t.tum"),
                                 "--map", str(tmp_path / "m.png"), "--preset", "thesis"])
    assert r.exit_code == 2 and "m.pgw exists" in r.output and pgw.read_text() == "mine"
    assert not (tmp_path / "t.tum").exists()


def test_evaluate_reads_any_crs_and_refuses_third_party_geopackages(short_survey_file, tmp_path):
    import pyogrio
    import shapely

    from navgis.evaluate import evaluate
    from navgis.errors import FormatError
    from navgis.sim.truth import SimTruth

    truth = SimTruth.load(short_survey_file.with_name("short.truth.json"))
    scores = {}
    for crs in ("EPSG:4326", "utm"):
        out = tmp_path / f"e-{crs.replace(':', '')}.gpkg"
        r = CliRunner().invoke(cli, ["export", str(short_survey_file), "-o", str(out), "--crs", crs, "-q"])
        assert r.exit_code == 0, r.output
        scores[crs] = evaluate(out, truth).as_dict()
    assert scores["utm"] == pytest.approx(scores["EPSG:4326"], abs=2e-3)
    other = tmp_path / "other.gpkg"
    pyogrio.raw.write(str(other), np.array([shapely.to_wkb(shapely.Point(0, 0))], dtype=object), [np.array([1])],
                      ["a"], layer="roads", driver="GPKG", geometry_type="Point", crs="EPSG:4326")
    with pytest.raises(FormatError, match="expected a GeoPackage written by navgis"):
        evaluate(other, truth)
    r = CliRunner().invoke(cli, ["evaluate", str(other), "--truth", str(short_survey_file.with_name("short.truth.json"))])
    assert r.exit_code == 1 and "internal error" not in r.output


def test_a_cell_size_that_would_not_fit_in_memory_is_refused():
    from navgis.config import load_config
    from navgis.errors import ConfigError, InputError
    from navgis.geometry.raster import Grid

    with pytest.raises(ConfigError, match="cluster_cell_m"):
        load_config(None, ["polygons.cluster_cell_m=1e-4"])
    with pytest.raises(InputError, match="too large to hold"):
        Grid.covering(np.array([[0.0, 0.0], [600.0, 400.0]]), 1e-3)


def test_what_a_killed_writer_left_beside_its_temporary_file_goes_too(tmp_path):
    """kill -9 in the middle of a GeoPackage leaves SQLite's journal beside the temporary file: the next
    write of that output removes both (the process is gone), and keeps a live writer's."""
    from navgis.export.atomic import atomic_path

    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead = int(gone.stdout)
    left = [tmp_path / f".m.{dead}.abc123.part.gpkg", tmp_path / f".m.{dead}.abc123.part.gpkg-journal",
            tmp_path / f".m.{dead}.abc123.part.gpkg-wal"]
    live = tmp_path / f".m.{os.getppid()}.xyz.part.gpkg-journal"
    for p in left + [live]:
        p.write_bytes(b"x")
    with atomic_path(tmp_path / "m.gpkg") as tmp:
        tmp.write_bytes(b"new")
    assert (tmp_path / "m.gpkg").read_bytes() == b"new"
    assert not any(p.exists() for p in left) and live.exists()


def test_a_stop_as_the_command_finishes_ends_it_without_a_traceback(tmp_path):
    """A SIGTERM in the last moments of an export, while the exit handlers ran, unwound inside one:
    "Exception ignored in atexit callback" and a traceback (seen once in the killed-export test).
    Once every output is in place a stop ends the process at once, with the signal's exit code."""
    import signal
    import time

    ready = tmp_path / "exiting"
    code = ("import atexit, sys, time\n"
            "from pathlib import Path\n"
            "def slow():\n"
            f"    Path({str(ready)!r}).write_text('now')\n"
            "    time.sleep(20)\n"
            "atexit.register(slow)\n"
            "sys.argv = ['navgis', '--version']\n"
            "from navgis.cli.main import main\n"
            "main()\n")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    t0 = time.monotonic()
    while not ready.exists() and time.monotonic() - t0 < 60:
        time.sleep(0.05)
    assert ready.exists(), "the exit handlers never ran"
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 128 + signal.SIGTERM, err
    assert b"Traceback" not in err and b"Exception ignored" not in err
    assert b"stopped by SIGTERM" in err and b"navgis" in out   # what it had printed is kept
