"""Real validators for exports: the OGC KML 2.2 schema, GDAL's validate_gpkg.py, geometry rules."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from lxml import etree

from conftest import SHARED_DATA

KML_NS = "{http://www.opengis.net/kml/2.2}"


class _LocalSchemas(etree.Resolver):
    """ogckml22.xsd imports xAL by a web address: serve the local copy (no network here)."""

    def resolve(self, url, pubid, context):
        name = url.rsplit("/", 1)[-1]
        local = SHARED_DATA / "kml-schema" / name
        if local.exists():
            return self.resolve_filename(str(local), context)
        return None


_schema = None


def kml_schema() -> etree.XMLSchema:
    global _schema
    if _schema is None:
        xsd = SHARED_DATA / "kml-schema" / "ogckml22.xsd"
        if not xsd.exists():
            pytest.skip(f"OGC KML schema not found at {xsd}")
        parser = etree.XMLParser()
        parser.resolvers.add(_LocalSchemas())
        _schema = etree.XMLSchema(etree.parse(str(xsd), parser))
    return _schema


def _ring(text: str) -> np.ndarray:
    return np.array([[float(v) for v in c.split(",")[:2]] for c in text.split()])


def validate_kml(data: bytes) -> list[str]:
    """Schema errors plus what the schema cannot check: closed rings, counter-clockwise outer rings."""
    doc = etree.fromstring(data)
    schema = kml_schema()
    problems = [f"schema: line {e.line}: {e.message}" for e in schema.error_log] if not schema.validate(doc) else []
    for ring in doc.iter(f"{KML_NS}LinearRing"):
        xy = _ring(ring.find(f"{KML_NS}coordinates").text)
        if len(xy) < 4 or not np.array_equal(xy[0], xy[-1]):
            problems.append(f"ring not closed or too short: {len(xy)} points")
        outer = ring.getparent().tag == f"{KML_NS}outerBoundaryIs"
        if outer and not shapely.LinearRing(xy).is_ccw:
            problems.append("outer ring is not counter-clockwise")
    for poly in doc.iter(f"{KML_NS}Polygon"):
        outer = _ring(poly.find(f"{KML_NS}outerBoundaryIs/{KML_NS}LinearRing/{KML_NS}coordinates").text)
        holes = [_ring(c.text) for c in poly.findall(f"{KML_NS}innerBoundaryIs/{KML_NS}LinearRing/{KML_NS}coordinates")]
        if not shapely.Polygon(outer, holes).is_valid:
            problems.append(f"invalid polygon: {shapely.is_valid_reason(shapely.Polygon(outer, holes))}")
    return problems


def validate_gpkg(path: Path) -> str:
    """Run GDAL's own validate_gpkg.py (from gdal-utils, which needs no GDAL bindings for vector checks)."""
    out = subprocess.run([sys.executable, "-m", "osgeo_utils.samples.validate_gpkg", str(path)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, f"validate_gpkg.py rejected {path}:\n{out.stdout}\n{out.stderr}"
    return out.stdout + out.stderr


def las14_problems(path: Path) -> list[str]:
    """What a LAS 1.4 R15 reader would object to, read from the file's bytes (not through the
    library that wrote it): the header's version and global encoding, the WKT1 CRS record, and
    each point's return numbers. LAZ is decompressed with laspy only to reach the point records."""
    import struct

    import laspy

    problems = []
    raw = Path(path).read_bytes()
    if raw[:4] != b"LASF":
        return ["not a LAS file"]
    major, minor = raw[24], raw[25]
    if (major, minor) != (1, 4):
        problems.append(f"version {major}.{minor}, not 1.4")
    encoding = struct.unpack_from("<H", raw, 6)[0]
    header_size, first_point, n_vlrs = struct.unpack_from("<HII", raw, 94)
    pdrf = raw[104] & 0x3F
    if pdrf >= 6 and not encoding & 0x1:
        problems.append("point format 6-10 without the adjusted standard GPS time bit (global encoding bit 0)")
    if pdrf >= 6 and not encoding & 0x10:
        problems.append("point format 6-10 without the WKT bit (global encoding bit 4)")
    at, wkt = header_size, None
    for _ in range(n_vlrs):
        user = raw[at + 2:at + 18].rstrip(b"\0").decode("ascii", "replace")
        record, length = struct.unpack_from("<HH", raw, at + 18)
        body = raw[at + 54:at + 54 + length]
        if user == "LASF_Projection" and record == 2112:
            wkt = body.rstrip(b"\0").decode("utf-8", "replace")
        if user == "LASF_Projection" and record in (34735, 34736, 34737) and pdrf >= 6:
            problems.append("GeoTIFF keys in a point format 6-10 file")
        at += 54 + length
    if wkt is None:
        problems.append("no OGC WKT coordinate system record (LASF_Projection 2112)")
    elif not wkt.startswith(("PROJCS[", "GEOGCS[", "COMPD_CS[", "GEOCCS[")):
        problems.append(f"the WKT is not OGC 01-009 WKT1: it starts {wkt[:20]!r}")
    las = laspy.read(path)
    rn, nr = np.asarray(las.return_number), np.asarray(las.number_of_returns)
    if len(rn) and (rn.min() < 1 or nr.min() < 1 or (rn > nr).any()):
        problems.append(f"return numbers outside 1..number of returns ({rn.min()}..{rn.max()} of {nr.min()}..{nr.max()})")
    return problems
