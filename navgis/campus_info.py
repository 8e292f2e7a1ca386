"""What `navgis info CAMPUS.toml` prints: a campus project's surveys (recording, note, whether its run is
in the working folder, where the last build placed it and how), its control points with their
residuals, and its tiles. Read from the project and its working folder only: nothing is processed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .campus import SurveyInput, run_key
from .formats.campus_store import CampusStore
from .project import load_campus_project


def campus_report(project: Path) -> dict[str, Any]:
    proj = load_campus_project(project)
    store = CampusStore.beside(project)
    state = store.load_state() or {}
    placed = state.get("surveys", {})
    residuals = dict(zip((p["name"] for p in state.get("control_points", [])), state.get("control_residuals_m", [])))
    surveys = []
    for s in proj.surveys:
        key = run_key(SurveyInput(s.name, s.config, path=s.path))
        entry = placed.get(key, {})
        surveys.append({
            "name": s.name, "path": str(s.path), "size_mb": round(s.path.stat().st_size / 1e6, 2), "note": s.note,
            "by_hand": s.config.georef.by_hand(),
            "stored": (store.root / "runs" / f"{key}.json").exists(),
            "placed_by": entry.get("placed_by"), "bent": entry.get("bent"),
        })
    points = [{"name": p.name, "survey": p.survey, "x_m": p.x_m, "y_m": p.y_m, "lon_deg": p.lon_deg, "lat_deg": p.lat_deg,
               "residual_m": residuals.get(p.name)} for p in proj.config.georef.control_points]
    tiles = sum(1 for _ in (store.root / "tiles").glob("*.json"))
    return {"project": str(project), "working_folder": str(store.root), "built": bool(state), "surveys": surveys,
            "control_points": points, "tile_m": state.get("tile_m"), "tiles": tiles,
            "gps_shift_m": state.get("gps_shift_m")}


def format_campus_report(report: dict[str, Any]) -> str:
    lines = [f"campus project {report['project']}: {len(report['surveys'])} surveys"]
    if not report["built"]:
        lines.append(f"not built yet (no {report['working_folder']}): navgis export --project {Path(report['project']).name} -o MAP.gpkg")
    for s in report["surveys"]:
        how = f"placed by {s['placed_by']}" if s["placed_by"] else "not placed yet"
        extra = ", placed by hand" if s["by_hand"] else ""
        lines.append(f"  {s['name']}: {s['path']} ({s['size_mb']:.1f} MB){extra}; "
                     f"{'run stored' if s['stored'] else 'to be processed'}; {how}" + (f" — {s['note']}" if s["note"] else ""))
    for p in report["control_points"]:
        res = f"residual {p['residual_m']:.3f} m" if p["residual_m"] is not None else "not applied yet"
        lines.append(f"  control point {p['name']} on {p['survey']}: {res}")
    if report["built"]:
        shift = report["gps_shift_m"] or (0.0, 0.0)
        lines.append(f"{report['tiles']} tiles of {report['tile_m']:g} m; the GPS of all the surveys moved the first "
                     f"group {shift[0]:+.2f} m east, {shift[1]:+.2f} m north")
    return "\n".join(lines)
