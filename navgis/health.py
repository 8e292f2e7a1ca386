"""A recording's health, before any processing: what `navgis info` prints.

Plain numbers plus warnings in plain words, so that a bad recording is caught before anyone
spends time processing it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .formats.nmea import decode
from .model import LaserScans, Survey

GAP_FACTOR = 2.5       # a stream's gap: more than this many nominal periods with no record
LASER_GAP_S = 0.5      # ... and at least this long, for lasers
GPS_GAP_S = 2.0
GPS_OUTLIER_MPS = 15.0  # faster than this between consecutive fixes is not a car on a campus


def _gaps(stamps: np.ndarray, min_gap_s: float, t0: int) -> list[dict[str, float]]:
    if len(stamps) < 2:
        return []
    d = np.diff(stamps) * 1e-9
    period = float(np.median(d[d > 0])) if np.any(d > 0) else 0.0
    idx = np.flatnonzero(d > max(min_gap_s, GAP_FACTOR * period))
    return [{"at_s": round(float((stamps[i] - t0) * 1e-9), 3), "length_s": round(float(d[i]), 3)} for i in idx]


def _laser(name: str, scans: LaserScans, t0: int, warnings: list[str]) -> dict[str, Any]:
    r = scans.ranges_m
    n = len(scans)
    finite = r[np.isfinite(r)]
    span = (scans.stamp_ns[-1] - scans.stamp_ns[0]) * 1e-9 if n > 1 else 0.0
    gaps = _gaps(scans.stamp_ns, LASER_GAP_S, t0)
    back = int(np.count_nonzero(np.diff(scans.stamp_ns) < 0)) if n > 1 else 0
    out = {
        "model": scans.spec.model,
        "scans": n,
        "mean_rate_hz": round((n - 1) / span, 3) if span > 0 else None,
        "beams": scans.spec.beam_count,
        "field_of_view_deg": round(float(np.rad2deg(scans.spec.angle_max_rad - scans.spec.angle_min_rad)), 2),
        "range_m": {"min": round(float(finite.min()), 3), "median": round(float(np.median(finite)), 3),
                    "max": round(float(finite.max()), 3)} if len(finite) else None,
        "no_return_share": round(float(np.isposinf(r).mean()), 4) if r.size else None,
        "invalid_share": round(float(np.isnan(r).mean()), 4) if r.size else None,
        "too_close_share": round(float(np.isneginf(r).mean()), 4) if r.size else None,
        "empty_scans": int(np.count_nonzero(~np.any(np.isfinite(r), axis=1))) if r.size else 0,
        "gaps": gaps,
        "time_steps_backwards": back,
    }
    if gaps:
        warnings.append(f"{name} laser: {len(gaps)} gap{'s' * (len(gaps) > 1)} > {LASER_GAP_S} s "
                        f"(longest {max(g['length_s'] for g in gaps):.1f} s at {max(gaps, key=lambda g: g['length_s'])['at_s']:.1f} s)")
    if out["empty_scans"]:
        warnings.append(f"{name} laser: {out['empty_scans']} scans with no valid range at all")
    if out["no_return_share"] is not None and out["no_return_share"] > 0.6:
        warnings.append(f"{name} laser: {100 * out['no_return_share']:.0f} % of beams return nothing (open area, or a blocked window?)")
    if back:
        warnings.append(f"{name} laser: time goes backwards {back} times")
    return out


def health_report(survey: Survey) -> dict[str, Any]:
    warnings: list[str] = []
    t0, _ = survey.time_span_ns()
    report: dict[str, Any] = {"duration_s": round(survey.duration_s, 3), "start_ns": t0, "rig": survey.rig.name,
                              "source": survey.provenance.get("source", survey.provenance.get("generator", "")),
                              "lasers": {}}
    for name, scans in (("horizontal", survey.horizontal), ("inclined", survey.inclined)):
        if scans is not None and len(scans):
            report["lasers"][name] = _laser(name, scans, t0, warnings)
        else:
            report["lasers"][name] = None
            warnings.append(f"{name} laser: none in this recording")
    from .process.calibrate.mount_check import check_mount

    mc = check_mount(survey.inclined, survey.rig.inclined, t0)
    if mc is not None:
        report["inclined_mount"] = {"ground_height_m": round(mc.ground_height_m, 4),
                                    "ground_tilt_deg": round(mc.ground_tilt_deg, 3), "seconds": mc.seconds,
                                    "moved_at_s": mc.moved_at_s, "height_step_m": round(mc.height_step_m, 4),
                                    "tilt_step_deg": round(mc.tilt_step_deg, 3)}
        warnings += mc.warnings()
    g = survey.gps
    gps: dict[str, Any] = {"fixes": len(g)}
    if len(survey.nmea):
        _, stats = decode(survey.nmea)
        gps["nmea"] = {"sentences": stats.sentences, "bad_checksum": stats.bad_checksum, "unparsable": stats.unparsable,
                       "epochs": stats.epochs, "epochs_without_fix": stats.epochs_without_fix}
        if stats.bad_checksum:
            warnings.append(f"GPS: {stats.bad_checksum} NMEA sentences failed their checksum")
    if len(g):
        q, counts = np.unique(g.quality, return_counts=True)
        gps["quality_histogram"] = {str(int(k)): int(v) for k, v in zip(q, counts)}
        hd = g.hdop[np.isfinite(g.hdop)]
        gps["hdop"] = {"median": round(float(np.median(hd)), 2), "max": round(float(hd.max()), 2)} if len(hd) else None
        gps["satellites"] = {"median": float(np.median(g.satellites)), "min": int(g.satellites.min())}
        first = (g.stamp_ns[0] - t0) * 1e-9
        gps["first_fix_s"] = round(float(first), 3)
        gaps = _gaps(g.stamp_ns, GPS_GAP_S, t0)
        gps["gaps"] = gaps
        from pyproj import Geod

        geod = Geod(ellps="WGS84")
        if len(g) > 1:
            _, _, dist = geod.inv(g.lon_deg[:-1], g.lat_deg[:-1], g.lon_deg[1:], g.lat_deg[1:])
            dt = np.diff(g.stamp_ns) * 1e-9
            with np.errstate(divide="ignore", invalid="ignore"):
                speed = np.where(dt > 0, dist / dt, np.inf)
            jumps = np.flatnonzero(speed > GPS_OUTLIER_MPS)
            gps["outliers"] = [{"at_s": round(float((g.stamp_ns[i + 1] - t0) * 1e-9), 3), "jump_m": round(float(dist[i]), 1)}
                               for i in jumps]
            if len(jumps):
                warnings.append(f"GPS: {len(jumps)} jumps faster than {GPS_OUTLIER_MPS:.0f} m/s against the track's own motion")
        if first > 5.0 and survey.duration_s > 0:
            warnings.append(f"GPS: no fix for the first {first:.0f} s")
        if gaps:
            warnings.append(f"GPS: {len(gaps)} gap{'s' * (len(gaps) > 1)} without a fix longer than {GPS_GAP_S:.0f} s "
                            f"(longest {max(x['length_s'] for x in gaps):.0f} s)")
        bad = int(np.count_nonzero(g.quality == 0))
        if bad:
            warnings.append(f"GPS: {bad} fixes of quality 0")
    else:
        warnings.append("GPS: no fix at all; georeferencing will need control points or a manual placement")
    report["gps"] = gps
    odo = {"wheel": len(survey.odometry) if survey.odometry is not None else 0,
           "poses": len(survey.pose_odometry) if survey.pose_odometry is not None else 0}
    report["odometry"] = odo
    if not (odo["wheel"] or odo["poses"]):
        warnings.append("odometry: none (localisation will rely on the lasers alone)")
    # Clocks: where each stream starts and ends against the others.
    starts = {}
    for name, stamps in (("horizontal", survey.horizontal), ("inclined", survey.inclined), ("gps", g),
                         ("odometry", survey.odometry or survey.pose_odometry)):
        if stamps is not None and len(stamps):
            starts[name] = {"start_s": round(float((stamps.stamp_ns[0] - t0) * 1e-9), 3),
                            "end_s": round(float((stamps.stamp_ns[-1] - t0) * 1e-9), 3)}
    report["streams"] = starts
    ends = [v["end_s"] for v in starts.values()]
    if len(ends) > 1 and max(ends) - min(ends) > 10.0:
        late = min(starts, key=lambda k: starts[k]["end_s"])
        warnings.append(f"clocks: {late} stops {max(ends) - starts[late]['end_s']:.0f} s before the other streams")
    for w in survey.provenance.get("warnings", []):
        warnings.append(f"import: {w}")
    if survey.provenance.get("skipped_lines"):
        warnings.append(f"import: {survey.provenance['skipped_lines']} lines skipped, e.g. {survey.provenance['skipped_examples'][0]}")
    if "read_warning" in survey.provenance:
        warnings.append(f"file: {survey.provenance['read_warning']}")
    lost: dict[str, int] = {}
    for e in survey.provenance.get("capture_events", []):
        if e.get("event") == "lost":
            lost[e["stream"]] = e["t_ns"]
        elif e.get("event") == "back" and e["stream"] in lost:
            t_lost = lost.pop(e["stream"])
            warnings.append(f"capture: {e['stream']} lost at {(t_lost - t0) * 1e-9:.1f} s, back after {(e['t_ns'] - t_lost) * 1e-9:.1f} s")
    for stream, t_lost in lost.items():
        warnings.append(f"capture: {stream} lost at {(t_lost - t0) * 1e-9:.1f} s and never came back")
    for stream, c in survey.provenance.get("capture", {}).items():
        if isinstance(c, dict) and (c.get("dropped") or c.get("bad")):
            warnings.append(f"capture: {stream}: {c.get('dropped', 0)} scans dropped, {c.get('bad', 0)} corrupt replies or sentences")
    report["warnings"] = warnings
    return report


def format_report(report: dict[str, Any]) -> str:
    lines = [f"duration      {report['duration_s']:.1f} s   ({report['source'] or report['rig']})"]
    for name, las in report["lasers"].items():
        if las is None:
            lines.append(f"{name:<13} none")
            continue
        rng = las["range_m"] or {}
        lines.append(f"{name:<13} {las['model']}: {las['scans']} scans at {las['mean_rate_hz'] or 0:.1f} Hz, {las['beams']} beams over "
                     f"{las['field_of_view_deg']:.0f} deg; range {rng.get('min', 0):.2f}-{rng.get('max', 0):.1f} m "
                     f"(median {rng.get('median', 0):.2f}); no return {100 * (las['no_return_share'] or 0):.1f} %, "
                     f"invalid {100 * (las['invalid_share'] or 0):.2f} %; {len(las['gaps'])} gaps")
    g = report["gps"]
    if g["fixes"]:
        lines.append(f"gps           {g['fixes']} fixes, first at {g['first_fix_s']:.1f} s; quality {g['quality_histogram']}; "
                     f"HDOP median {g['hdop']['median'] if g['hdop'] else '-'}; {len(g.get('outliers', []))} outliers, "
                     f"{len(g['gaps'])} gaps")
    else:
        lines.append("gps           no fixes")
    m = report.get("inclined_mount")
    if m:
        lines.append(f"mount check   the inclined laser's ground at {m['ground_height_m'] * 100:+.1f} cm, tilted "
                     f"{m['ground_tilt_deg']:+.2f} deg in base_link (0 and 0 for a right mount on level ground)"
                     + (f"; moved at {m['moved_at_s']:.0f} s" if m["moved_at_s"] is not None else ""))
    o = report["odometry"]
    lines.append(f"odometry      {'wheel ' + str(o['wheel']) if o['wheel'] else ''}{' poses ' + str(o['poses']) if o['poses'] else ''}"
                 f"{'none' if not (o['wheel'] or o['poses']) else ''}")
    lines.append("warnings:" if report["warnings"] else "warnings: none")
    lines += [f"  - {w}" for w in report["warnings"]]
    return "\n".join(lines)
