"""Control points from a CSV file: name,x_m,y_m,lon_deg,lat_deg (a header row is required), and for a
campus a survey column: the survey whose local frame x_m, y_m are in."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from ..errors import InputError

COLUMNS = ("name", "x_m", "y_m", "lon_deg", "lat_deg")


def read_control_points(path: str | Path) -> str:
    """The points as a TOML array of inline tables, for the georef.control_points config key."""
    from ..inputs import regular_file

    p = regular_file(path, f"a control point CSV ({','.join(COLUMNS)})", 10_000_000)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError(f"{p}: control point file not found") from None
    except UnicodeDecodeError:
        raise InputError(f"{p}: not a text file; expected CSV with columns {','.join(COLUMNS)}") from None
    rows = list(csv.DictReader(text.splitlines()))
    if not rows or set(COLUMNS[1:]) - set(rows[0]):
        raise InputError(f"{p}: expected a header row with columns {','.join(COLUMNS)} (name is optional)")
    items = []
    for k, row in enumerate(rows, start=2):
        try:
            values = {c: float(row[c]) for c in COLUMNS[1:]}
        except (TypeError, ValueError):
            raise InputError(f"{p}, line {k}: {row}: x_m, y_m, lon_deg, lat_deg must be numbers") from None
        bad = [c for c, v in values.items() if not math.isfinite(v)]
        if bad:
            raise InputError(f"{p}, line {k}: {', '.join(bad)} = {', '.join(row[c] for c in bad)}: expected finite numbers")
        if not (-180 <= values["lon_deg"] <= 180 and -90 <= values["lat_deg"] <= 90):
            raise InputError(f"{p}, line {k}: lon_deg, lat_deg = {row['lon_deg']}, {row['lat_deg']}: expected degrees "
                             "(longitude -180..180, latitude -90..90)")
        name = json.dumps(row.get("name") or f"point {k - 1}")
        survey = f", survey = {json.dumps(row['survey'])}" if row.get("survey") else ""
        items.append("{ name = " + name + survey + ", " + ", ".join(f"{c} = {v!r}" for c, v in values.items()) + " }")
    return "[" + ", ".join(items) + "]"


def write_control_points(path: str | Path, points: list[dict], overwrite: bool = True) -> Path:
    """Points (dicts with the CSV's columns) as the CSV `read_control_points` reads, written atomically."""
    from ..export.atomic import atomic_write_text

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for pt in points:
        w.writerow({c: (pt[c] if c == "name" else repr(float(pt[c]))) for c in COLUMNS})
    return atomic_write_text(Path(path), buf.getvalue(), overwrite)
