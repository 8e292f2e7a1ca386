"""A campus's working folder beside its project: each survey's run (trajectory, layers, placement by its
own GPS), where the campus placed each survey, and each fused tile, so that adding a survey processes
only that survey and rewrites only the tiles it touches.

Plain files: a run is an .npz of arrays and a .json of the rest (geometries as WKB, hex), a tile a
.json with sorted keys and coordinates rounded to a millimetre, so that the same inputs give the same
bytes. Every file is written to a temporary name and renamed.
"""

from __future__ import annotations

import io
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import MultiPolygon

from ..errors import FormatError
from ..export.atomic import atomic_path, atomic_write_text
from ..model import Georeference, GpsFixes, MapLayers, Obstacle, Trajectory
from ..model.keyframes import KeyframeScans

STORE_FORMAT = "navgis-campus-store/4"   # 3: runs keep their keyframe scans; 4: and their GPS fixes


GPS_FIELDS = ("stamp_ns", "lat_deg", "lon_deg", "alt_m", "quality", "hdop", "satellites")


@dataclass(frozen=True, eq=False)
class StoredRun:
    """What a campus keeps of one survey's pipeline run (not its cloud): enough to place and fuse it."""

    survey_hash: str
    trajectory: Trajectory
    layers: MapLayers             # in its local frame (its own hand edits are applied where the campus places it)
    own_georef: Georeference      # where its own GPS (or its own control points) put it
    config: dict[str, Any]        # the configuration it ran with (JSON)
    start_ns: int
    end_ns: int
    usable_fixes: int
    warnings: tuple[str, ...] = ()
    keyframes: KeyframeScans | None = None   # its horizontal-laser keyframes, to register it by (None: no laser)
    # its fixes and the antenna's place on the car: enough to place it again when only its georeference
    # settings change (a survey aligned by hand in the app is not processed again)
    gps: GpsFixes = field(default_factory=GpsFixes.empty)
    antenna_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _wkb(geom: shapely.Geometry) -> str:
    return shapely.to_wkb(geom, hex=True)


def _geom(text: str) -> shapely.Geometry:
    return shapely.from_wkb(text)


def layers_doc(layers: MapLayers) -> dict[str, Any]:
    return {"obstacles": [{"wkb": _wkb(o.polygon), "kind": o.kind, "height_m": o.height_m, "points": o.point_count}
                          for o in layers.obstacles],
            "navigable": _wkb(layers.navigable), "coverage": _wkb(layers.coverage), "unknown": _wkb(layers.unknown),
            "method": layers.method}


def layers_from(doc: dict[str, Any]) -> MapLayers:
    obstacles = tuple(Obstacle(_geom(o["wkb"]), o["kind"], float(o["height_m"]), int(o["points"])) for o in doc["obstacles"])
    multi = {k: _geom(doc[k]) for k in ("navigable", "coverage", "unknown")}
    return MapLayers(obstacles, *(m if isinstance(m, MultiPolygon) else MultiPolygon([m]) if not m.is_empty else MultiPolygon()
                                  for m in (multi["navigable"], multi["coverage"], multi["unknown"])), doc["method"])


class CampusStore:
    def __init__(self, root: Path) -> None:
        self.root = Path(root)

    @classmethod
    def beside(cls, project: Path) -> "CampusStore":
        """A project's working folder: NAME.navgis-campus beside NAME.toml."""
        project = Path(project)
        return cls(project.with_name(project.stem + ".navgis-campus"))

    def _dir(self, name: str) -> Path:
        d = self.root / name
        d.mkdir(parents=True, exist_ok=True)
        return d

    # runs
    def load_run(self, key: str) -> StoredRun | None:
        meta, arrays = self.root / "runs" / f"{key}.json", self.root / "runs" / f"{key}.npz"
        if not (meta.exists() and arrays.exists()):
            return None
        try:
            doc = json.loads(meta.read_text(encoding="utf-8"))
            with np.load(arrays) as z:
                tr = Trajectory(z["stamp_ns"], z["xyz_m"], z["rpy_rad"], z["quality"], doc["source"])
                keys = None if "kf_points_xy" not in z else KeyframeScans(
                    z["kf_points_xy"], z["kf_offsets"], z["kf_stamp_ns"], z["kf_poses"], z["kf_walls"],
                    tuple(doc["keyframes"]["sensor_xy"]), doc["keyframes"]["source"])
                gps = GpsFixes(*(z[f"gps_{f}"] for f in GPS_FIELDS)) if "gps_stamp_ns" in z else GpsFixes.empty()
        except (OSError, ValueError, KeyError) as err:
            raise FormatError(f"{meta}: a damaged campus cache entry ({err}); delete {self.root} to rebuild it") from None
        if doc.get("format") != STORE_FORMAT:
            return None     # written by another navgis: processed again
        return StoredRun(doc["survey_hash"], tr, layers_from(doc["layers"]), Georeference(**doc["own_georef"]),
                         doc["config"], int(doc["start_ns"]), int(doc["end_ns"]), int(doc["usable_fixes"]),
                         tuple(doc["warnings"]), keys, gps, tuple(doc.get("antenna_m", (0.0, 0.0, 0.0))))

    def save_run(self, key: str, run: StoredRun) -> None:
        d = self._dir("runs")
        buf = io.BytesIO()
        t = run.trajectory
        k = run.keyframes
        keys = {} if k is None else {"kf_points_xy": k.points_xy, "kf_offsets": k.offsets, "kf_stamp_ns": k.stamp_ns,
                                     "kf_poses": k.poses, "kf_walls": k.walls}
        fixes = {f"gps_{f}": getattr(run.gps, f) for f in GPS_FIELDS}
        np.savez(buf, stamp_ns=t.stamp_ns, xyz_m=t.xyz_m, rpy_rad=t.rpy_rad, quality=t.quality, **keys, **fixes)
        with atomic_path(d / f"{key}.npz", overwrite=True) as tmp:
            tmp.write_bytes(buf.getvalue())
        doc = {"format": STORE_FORMAT, "survey_hash": run.survey_hash, "source": t.source, "layers": layers_doc(run.layers),
               "own_georef": asdict(run.own_georef), "config": run.config, "start_ns": run.start_ns, "end_ns": run.end_ns,
               "usable_fixes": run.usable_fixes, "warnings": list(run.warnings), "antenna_m": list(run.antenna_m),
               "keyframes": None if k is None else {"sensor_xy": list(k.sensor_xy), "source": k.source}}
        atomic_write_text(d / f"{key}.json", json.dumps(doc, sort_keys=True), overwrite=True)

    # placements
    def load_state(self) -> dict[str, Any] | None:
        p = self.root / "campus.json"
        if not p.exists():
            return None
        try:
            doc = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError) as err:
            raise FormatError(f"{p}: damaged ({err}); delete it, or run with --rebuild") from None
        return doc if doc.get("format") == STORE_FORMAT else None

    def save_state(self, state: dict[str, Any]) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.root / "campus.json", json.dumps({**state, "format": STORE_FORMAT}, sort_keys=True, indent=1),
                          overwrite=True)

    # tiles
    def tile_path(self, name: str) -> Path:
        return self.root / "tiles" / f"{name}.json"

    def load_tile(self, name: str) -> dict[str, Any] | None:
        p = self.tile_path(name)
        if not p.exists():
            return None
        try:
            return json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None     # rebuilt

    def save_tile(self, name: str, doc: dict[str, Any]) -> None:
        self._dir("tiles")
        atomic_write_text(self.tile_path(name), json.dumps(doc, sort_keys=True), overwrite=True)

    def drop_tiles_except(self, names: set[str]) -> None:
        d = self.root / "tiles"
        if d.is_dir():
            for p in d.glob("*.json"):
                if p.stem not in names:
                    p.unlink()
