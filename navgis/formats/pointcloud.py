"""Point clouds users already have: PCD and PLY (open3d), LAS/LAZ (laspy, with its CRS), XYZ/CSV.

A cloud read this way skips localisation and accumulation. There is no sensor origin, so
`origin_m` is NaN; the ray-based stages say so rather than guessing.
"""

from __future__ import annotations

import struct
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
        xyz, crs, unit_m, classes = _read_las(p)
    elif suffix in (".pcd", ".ply"):
        import open3d as o3d

        problem = _pcd_ply_header_problem(p, suffix)
        if problem:
            raise FormatError(f"{p}: not a readable {suffix[1:].upper()} file: {problem}")
        try:
            with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
                pc = o3d.io.read_point_cloud(str(p))
        except MemoryError:
            raise FormatError(f"{p}: its header asks for more points than memory holds: damaged?") from None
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


# A LAZ file holds its points in a tenth to a twentieth of their size; a header that claims 200x its file
# is damaged, and believing it makes the decompressor allocate (and abort on) what is not there.
LAZ_MAX_RATIO = 200


_PLY_SIZES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
              "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}


def _pcd_ply_header_problem(p: Path, suffix: str) -> str | None:
    """A point count the file cannot hold, read by hand from the text header before open3d allocates it
    (open3d sizes its arrays by the header and dies of std::bad_alloc on a damaged count)."""
    size = p.stat().st_size
    with open(p, "rb") as f:
        raw = f.read(65536)
    # a header cut short: open3d's PLY reader (rply) dies of a segmentation fault on one
    if suffix == ".ply" and b"end_header" not in raw:
        return "its header has no end_header (cut short?)"
    if suffix == ".pcd" and not any(line.split()[:1] == [b"DATA"] for line in raw.split(b"\n")):
        return "its header has no DATA line (cut short?)"
    head = raw.split(b"\n")
    words = [line.split() for line in head[:-1]]
    points = row = 0
    binary = compressed = False
    if suffix == ".pcd":
        fields = {w[0].upper(): w[1:] for w in words if w and not w[0].startswith(b"#")}
        try:
            points = int(fields.get(b"POINTS", [b"0"])[0])
            row = sum(int(a) * int(b) for a, b in zip(fields.get(b"SIZE", []), fields.get(b"COUNT", [])))
        except ValueError:
            return "its header's POINTS, SIZE or COUNT is not a number"
        data = fields.get(b"DATA", [b"ascii"])[0].lower()
        binary, compressed = data.startswith(b"binary"), data == b"binary_compressed"
    else:
        binary = any(w[:2] == [b"format", b"binary_little_endian"] or w[:2] == [b"format", b"binary_big_endian"]
                     for w in words)
        in_vertex = False
        for w in words:
            if w[:1] == [b"element"] and len(w) >= 3:
                in_vertex = w[1] == b"vertex"
                if in_vertex:
                    try:
                        points = int(w[2])
                    except ValueError:
                        return "its vertex count is not a number"
            elif w[:1] == [b"property"] and in_vertex and len(w) >= 3:
                row += _PLY_SIZES.get(w[1].decode("ascii", "replace"), 1)
    if points < 0:
        return f"a negative point count ({points})"
    # at least 2 bytes a point in text ("0\n"); binary rows exactly; LZF compresses no better than ~1/200
    need = points * max(row, 1) / (200 if compressed else 1) if binary else points * 2
    if need > size:
        return f"its header says {points:,} points, which a {size:,}-byte file cannot hold"
    return None


def _las_header_problem(p: Path) -> str | None:
    """What is wrong with a LAS/LAZ header's counts, read by hand before laspy does: laspy loops over the
    record counts it reads (a damaged count of 2^32 VLRs spins for hours on an empty stream)."""
    size = p.stat().st_size
    with open(p, "rb") as f:
        head = f.read(247)
    if len(head) < 227 or head[:4] != b"LASF":
        return "no LAS header (it starts with neither LASF nor 227 header bytes)"
    (points_at,) = struct.unpack_from("<I", head, 96)
    (n_vlr,) = struct.unpack_from("<I", head, 100)
    if not 227 <= points_at <= size:
        return f"its point data offset {points_at:,} is outside the {size:,}-byte file"
    if n_vlr * 54 > points_at:  # a VLR header is 54 bytes, and they all come before the points
        return f"its header says {n_vlr:,} VLRs, which cannot fit before its points at byte {points_at:,}"
    if head[24:26] >= b"\x01\x04" and len(head) == 247:
        first_evlr, n_evlr = struct.unpack_from("<QI", head, 235)
        if n_evlr and (first_evlr > size or n_evlr * 60 > size - first_evlr):
            return f"its header says {n_evlr:,} extended VLRs from byte {first_evlr:,} of a {size:,}-byte file"
    return None


def _laz_chunk_table_problem(p: Path, points_at: int) -> str | None:
    """What is wrong with a LAZ file's chunk table, read by hand before the decompressor does.

    LASzip puts an int64 offset of its chunk table at the start of the point data (or, as -1, in the file's
    last 8 bytes); there the table starts with a uint32 version and a uint32 chunk count. The Rust
    decompressor allocates that many entries before it reads one, and aborts the whole process (no Python
    exception) when a damaged count asks for gigabytes: so the count is checked against the file first."""
    size = p.stat().st_size
    with open(p, "rb") as f:
        f.seek(points_at)
        raw = f.read(8)
        if len(raw) < 8:
            return "its point data is missing"
        (at,) = struct.unpack("<q", raw)
        if at == -1:
            f.seek(max(size - 8, 0))
            (at,) = struct.unpack("<q", f.read(8).rjust(8, b"\0"))
        if not points_at + 8 <= at <= size - 8:
            return f"its chunk table offset {at:,} is outside the file"
        f.seek(at)
        _, chunks = struct.unpack("<II", f.read(8))
    if chunks > size - points_at:
        return f"its chunk table says {chunks:,} chunks in a {size:,}-byte file"
    return None


_LAYERS = {10: lambda size: 9, 11: lambda size: 1, 12: lambda size: 2, 13: lambda size: 1, 14: lambda size: size}


def _laz_layers_problem(p: Path, h) -> str | None:  # noqa: ANN001 - a laspy header
    """A layer size no chunk can hold, read by hand before lazrs allocates it.

    In LAZ 1.4 (point formats 6-10) each chunk starts with its first point raw, its point count and one
    uint32 byte count per layer (9 for the point, 1 for RGB, 2 for RGB+NIR, one per extra byte); lazrs
    reserves each count before it reads the layer and aborts the process when a damaged one asks for
    gigabytes (3.5 GB for a 22 KB file, found by the fuzz campaign). The items come from the LASzip VLR
    (uint16 type, size, version after its 34-byte head); the chunks from lazrs's own table reader."""
    import lazrs

    vlr = next((v for v in h.vlrs if v.user_id == "laszip encoded"), None)
    if vlr is None:
        return None
    data = vlr.record_data
    if len(data) < 34:
        return "its LASzip record is cut short"
    (n_items,) = struct.unpack_from("<H", data, 32)
    items = [struct.unpack_from("<HHH", data, 34 + 6 * k) for k in range(n_items) if 34 + 6 * k + 6 <= len(data)]
    if not items or any(t not in _LAYERS for t, _, _ in items):
        return None  # LAZ 1.2 items (point formats 0-5): no layers to check
    layers = sum(_LAYERS[t](size) for t, size, _ in items)
    raw_point = sum(size for _, size, _ in items)
    with open(p, "rb") as f:
        f.seek(h.offset_to_point_data)
        try:
            table = lazrs.read_chunk_table(f, lazrs.LazVlr(data))
        except Exception as err:  # noqa: BLE001 - lazrs raises its own errors on a damaged table
            return f"its chunk table is damaged ({str(err)[:80]})"
        at = h.offset_to_point_data + 8
        if not table:  # no table (a writer that died, or damage): lazrs reads on through the rest of the file
            table = [(h.point_count, p.stat().st_size - at)]
        for chunk_points, byte_count in table:
            f.seek(at + raw_point)
            head = f.read(4)
            count = struct.unpack("<I", head)[0] if len(head) == 4 else 0
            if count > max(chunk_points, 1):  # lazrs reserves this many points too
                return f"a chunk at byte {at:,} claims {count:,} points, more than its {chunk_points:,}"
            sizes = np.frombuffer(f.read(4 * layers), dtype="<u4")
            if len(sizes) < layers or int(sizes.sum(dtype=np.uint64)) > byte_count:
                return f"a chunk at byte {at:,} claims layers of {int(sizes.sum(dtype=np.uint64)):,} bytes in {byte_count:,}"
            at += byte_count
    return None


def _read_las(p: Path) -> tuple[np.ndarray, str | None, float, np.ndarray]:
    import laspy
    from pyproj.exceptions import CRSError

    problem = _las_header_problem(p)
    if problem:
        raise FormatError(f"{p}: not a readable LAS/LAZ file: {problem}")
    try:
        # LAZ through the sequential decompressor: the parallel one's thread pool does not survive a fork,
        # and a process that forks after it ran (multiprocessing's default on Linux) hangs in its next read
        with laspy.open(p, laz_backend=laspy.LazBackend.Lazrs) as reader:
            h = reader.header
            need, have = h.point_count * h.point_format.size, p.stat().st_size - h.offset_to_point_data
            if h.are_points_compressed and need > LAZ_MAX_RATIO * max(have, 1):
                raise FormatError(f"{p}: its header says {h.point_count:,} points, more than {have:,} bytes of LAZ can "
                                  "hold: the header is damaged")
            problem = _laz_chunk_table_problem(p, h.offset_to_point_data) if h.are_points_compressed else None
            problem = problem or (_laz_layers_problem(p, h) if h.are_points_compressed else None)
            if problem:
                raise FormatError(f"{p}: a damaged LAZ file: {problem}")
            if not h.are_points_compressed and need > have:
                raise FormatError(f"{p}: its header says {h.point_count:,} points ({need:,} bytes) but the file holds "
                                  f"{max(have, 0):,} bytes of points: cut short or damaged")
            # in pieces, so that no single allocation is sized by a damaged count
            parts = [(np.column_stack([c.x, c.y, c.z]), np.asarray(c.classification, dtype=np.uint8))
                     for c in reader.chunk_iterator(1_000_000)]
            try:
                parsed = h.parse_crs()
            except CRSError as err:
                raise FormatError(f"{p}: its CRS record is damaged ({str(err)[:80]})") from None
    except FormatError:
        raise
    except Exception as err:  # noqa: BLE001 - laspy and its LAZ backend (lazrs) raise assorted errors on damage
        raise FormatError(f"{p}: not a readable LAS/LAZ file: {type(err).__name__}: {str(err)[:160]}") from None
    if not parts:
        raise FormatError(f"{p}: no points")
    xyz = np.concatenate([a for a, _ in parts])
    classes = np.concatenate([c for _, c in parts])
    crs = parsed.to_wkt() if parsed is not None else None
    unit_m = float(parsed.axis_info[0].unit_conversion_factor) if parsed is not None and parsed.axis_info else 1.0
    return xyz, crs, unit_m, classes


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
