"""Point clouds users already have: PCD and PLY (open3d), LAS/LAZ (laspy, with its CRS), XYZ/CSV.

A cloud read this way skips localisation and accumulation. There is no sensor origin, so
`origin_m` is NaN; the ray-based stages say so rather than guessing.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..columns import column_min
from ..errors import FormatError
from ..model import Georeference, PointCloud


@dataclass(frozen=True, eq=False)
class ImportedCloud:
    cloud: PointCloud          # metres, relative to `offset` (so float32 keeps millimetres)
    crs_wkt: str | None        # the file's CRS, when it has one (LAS/LAZ)
    classification: np.ndarray | None  # ASPRS classes (LAS/LAZ), 2 = ground
    offset_m: np.ndarray       # in the CRS's units: file coordinates = cloud * 1/unit_m + offset
    source: str
    unit_m: float = 1.0        # metres per CRS unit (0.3048 for international feet)


def _cloud(xyz: np.ndarray, path: Path, unit_m: float = 1.0) -> tuple[PointCloud, np.ndarray]:
    xyz = np.asarray(xyz, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] < 3:
        raise FormatError(f"{path}: expected x, y, z columns, got shape {xyz.shape}")
    finite = np.all(np.isfinite(xyz[:, :3]), axis=1)
    xyz = xyz[finite, :3]
    if len(xyz) == 0:
        raise FormatError(f"{path}: no finite points")
    # Projected coordinates are ~1e6 m: keep an offset so float32 stores the points to the millimetre.
    offset = np.floor(column_min(xyz))
    n = len(xyz)
    local = (xyz - offset) * unit_m  # the stages' thresholds are in metres
    return PointCloud(local, np.zeros(n, np.int64), np.zeros(n, np.int32), np.full((n, 3), np.nan)), offset


def read_cloud(path: str | Path) -> ImportedCloud:
    p = Path(path)
    if not p.exists():
        raise FormatError(f"{p}: file not found")
    suffix = p.suffix.lower()
    crs = None
    classes = None
    unit_m = 1.0
    if suffix in (".las", ".laz"):
        import laspy

        try:
            las = laspy.read(p)
        except (laspy.errors.LaspyException, OSError, ValueError) as err:
            raise FormatError(f"{p}: not a readable LAS/LAZ file: {err}") from None
        xyz = np.column_stack([las.x, las.y, las.z])
        parsed = las.header.parse_crs()
        crs = parsed.to_wkt() if parsed is not None else None
        if parsed is not None and parsed.axis_info:
            unit_m = float(parsed.axis_info[0].unit_conversion_factor)
        classes = np.asarray(las.classification, dtype=np.uint8)
    elif suffix in (".pcd", ".ply"):
        import open3d as o3d

        pc = o3d.io.read_point_cloud(str(p))
        xyz = np.asarray(pc.points)
        if len(xyz) == 0:
            raise FormatError(f"{p}: no points (not a {suffix[1:].upper()} file, or an empty one)")
    elif suffix in (".xyz", ".csv", ".txt"):
        delimiter = "," if suffix == ".csv" else None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # "no data": reported below as a FormatError
                xyz = np.loadtxt(p, delimiter=delimiter, comments="#", usecols=(0, 1, 2), ndmin=2,
                                 skiprows=1 if _has_header(p) else 0)
        except ValueError as err:
            raise FormatError(f"{p}: expected numeric x y z columns: {err}") from None
    else:
        raise FormatError(f"{p}: unknown point cloud format {suffix!r}; expected .pcd, .ply, .las, .laz, .xyz or .csv")
    finite = np.all(np.isfinite(np.asarray(xyz, dtype=np.float64)), axis=1) if len(xyz) else np.zeros(0, bool)
    cloud, offset = _cloud(xyz, p, unit_m)
    if classes is not None:
        classes = classes[finite]
    return ImportedCloud(cloud, crs, classes, offset, p.name, unit_m)


def cloud_georeference(c: ImportedCloud) -> Georeference | None:
    """Where a cloud with a CRS sits on the Earth; None without one (local outputs only)."""
    if c.crs_wkt is None:
        return None
    from pyproj import CRS, Transformer

    centre = c.offset_m[:2] + np.median(c.cloud.xyz_m[:, :2], axis=0) / c.unit_m
    lon, lat = Transformer.from_crs(CRS.from_wkt(c.crs_wkt), "EPSG:4326", always_xy=True).transform(*centre)
    return Georeference(float(lat), float(lon), 0.0, float(c.offset_m[0]), float(c.offset_m[1]), 1.0 / c.unit_m,
                        "the point cloud's own CRS", crs=c.crs_wkt)


def _has_header(path: Path) -> bool:
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            s = line.strip()
            if s and not s.startswith("#"):
                return any(c.isalpha() for c in s.replace("e", "").replace("E", ""))
    return False
