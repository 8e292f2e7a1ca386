"""`navgis capture` (record from the sensors) and `navgis emulate` (pretend to be them)."""

from __future__ import annotations

import signal
import sys
import threading
from pathlib import Path

import click

from .common import report_errors


@click.command()
@click.option("--horizontal", metavar="PORT", default=None, help="Serial port of the horizontal Hokuyo (UTM-30LX).")
@click.option("--inclined", metavar="PORT", default=None, help="Serial port of the inclined Hokuyo (URG-04LX).")
@click.option("--gps", metavar="PORT", default=None, help="Serial port of the NMEA 0183 GPS receiver.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), required=True, help="Survey to record (.mcap).")
@click.option("--duration", type=click.FloatRange(min=0.1), default=None, help="Stop after this many seconds (default: Ctrl-C).")
@click.option("--laser-baud", type=int, default=115200, show_default=True, help="Baud rate of RS-232 lasers (USB ignores it).")
@click.option("--gps-baud", type=int, default=9600, show_default=True)
@click.option("--intensity", is_flag=True, help="Record intensities too (ME instead of MD).")
@click.option("--config", type=click.Path(path_type=Path), default=None, help="TOML configuration (the [rig] mounts).")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE")
@click.option("--overwrite", is_flag=True, help="Replace an existing survey file.")
@click.option("-q", "--quiet", is_flag=True, help="No live status.")
@report_errors
def capture(horizontal: str | None, inclined: str | None, gps: str | None, output: Path, duration: float | None,
            laser_baud: int, gps_baud: int, intensity: bool, config: Path | None, overrides: tuple[str, ...],
            overwrite: bool, quiet: bool) -> None:
    """Record a survey from the lasers and the GPS, crash-safe, with live status on stderr."""
    from ..capture.recorder import CaptureOptions, Recorder, rig_from_config
    from ..config import load_config

    cfg = load_config(config, list(overrides))
    rec = Recorder(CaptureOptions(output, horizontal, inclined, gps, laser_baud, gps_baud, duration, overwrite=overwrite,
                                  intensity=intensity, rig=rig_from_config(cfg.rig)))
    rig = rec.connect()
    if not quiet:
        for role, info in rec.infos.items():
            spec = getattr(rig, role).spec
            click.echo(f"{role}: {info.version.get('PROD', info.model)} serial {info.serial}, {spec.beam_count} beams, "
                       f"{1 / spec.scan_period_s:g} Hz, {spec.range_max_m:g} m", err=True)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    tty = sys.stderr.isatty()

    def show(statuses, elapsed: float) -> None:  # noqa: ANN001
        if quiet:
            return
        line = f"{elapsed:6.1f} s | " + " | ".join(s.line() for s in statuses)
        click.echo(("\r" + line.ljust(100)) if tty else line, err=True, nl=not tty)

    summary = rec.run(stop, show)
    if not quiet:
        if tty:
            click.echo("", err=True)
        counts = ", ".join(f"{r} {v['messages']}" for r, v in summary.items() if isinstance(v, dict))
        click.echo(f"recorded {output}: {summary['duration_s']:.1f} s ({counts})")


@click.command()
@click.option("-d", "--dir", "folder", type=click.Path(file_okay=False, path_type=Path), default=Path("navgis-devices"),
              show_default=True, help="Folder for the device links: horizontal, inclined, gps.")
@click.option("--scene", type=click.Choice(("plaza", "ramp", "open")), default="plaza", show_default=True)
@click.option("--duration", type=click.FloatRange(min=5.0), default=30.0, show_default=True,
              help="Seconds of simulated survey to serve (in a loop).")
@click.option("--gps-rate", type=click.FloatRange(min=0.1, max=50), default=1.0, show_default=True, help="GPS epochs per second.")
@report_errors
def emulate(folder: Path, scene: str, duration: float, gps_rate: float) -> None:
    """Serve a simulated survey as a UTM-30LX, a URG-04LX and an NMEA GPS on pseudo-terminals."""
    from ..capture.emulators import GpsEmulator, HokuyoEmulator
    from ..sim.simulate import SimOptions, simulate

    folder.mkdir(parents=True, exist_ok=True)
    survey, _ = simulate(SimOptions(scene=scene, duration_s=duration))
    devices = [HokuyoEmulator(folder / "horizontal", survey.horizontal, "UTM-30LX"),
               HokuyoEmulator(folder / "inclined", survey.inclined, "URG-04LX"),
               GpsEmulator(folder / "gps", list(survey.nmea.sentences), rate_hz=gps_rate)]
    for d in devices:
        d.start()
    click.echo(f"serving {scene}: {', '.join(str(d.path) for d in devices)}  (Ctrl-C to stop)")
    click.echo(f"try: navgis capture --horizontal {devices[0].path} --inclined {devices[1].path} "
               f"--gps {devices[2].path} -o survey.mcap")
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    while not stop.wait(0.5):
        pass
    for d in devices:
        d.close()
