"""Offline basemaps: a georeferenced raster (GeoTIFF, or an image with a world file) or web-map tiles
(a folder of XYZ tiles, or an MBTiles file), as one RGBA image with its affine transform and CRS.

rasterio reads the rasters (GDAL picks up .pgw/.jgw/.tfw world files and .prj/.aux.xml beside
them). Tiles are mosaicked by hand (sqlite3 and Pillow): at the zoom level that covers the survey
in at most MAX_TILES tiles, in Web Mercator, whose tile grid is fixed by the XYZ convention.
"""

from __future__ import annotations

import math
import sqlite3
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path

import numpy as np

from ..errors import InputError

MAX_PIXELS = 4096      # a larger raster is read decimated: the view does not need more
MAX_TILES = 64
WEB_MERCATOR_HALF = 20037508.342789244


@dataclass(frozen=True, eq=False)
class Basemap:
    rgba: np.ndarray                                  # (rows, cols, 4) uint8, row 0 at the top
    crs: str                                          # of the transform's output
    transform: tuple[float, float, float, float, float, float]  # x = a c + b r + c0; y = d c + e r + f0 (GDAL order)
    source: str
    attribution: str = ""                             # drawn on the map; a service's terms ask for it
    note: str = ""                                    # what the user should know (tiles missing, served offline)


def load_basemap(path: str | Path, extent_lonlat: tuple[float, float, float, float] | None = None) -> Basemap:
    """`extent_lonlat` (west, south, east, north) chooses the tiles of a tile source; rasters ignore it."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such basemap")
    if p.is_dir() or p.suffix.lower() == ".mbtiles":
        if extent_lonlat is None:
            raise InputError(f"{p}: tiles need the survey's extent; process or open a survey first")
        return _tiles(p, extent_lonlat)
    return _raster(p)


def _raster(p: Path) -> Basemap:
    import rasterio
    from rasterio.enums import Resampling
    from rasterio.errors import RasterioIOError

    try:
        src = rasterio.open(p)
    except RasterioIOError as err:
        raise InputError(f"{p}: not an image GDAL can read ({err})") from None
    with src:
        crs = src.crs.to_wkt() if src.crs is not None else _prj_beside(p)
        if crs is None or src.transform.is_identity:
            raise InputError(f"{p}: the image is not georeferenced; expected a GeoTIFF, or a world file "
                             f"({p.with_suffix('.pgw').name}, .jgw, .tfw or .wld) with a .prj beside the image")
        k = max(1, math.ceil(max(src.width, src.height) / MAX_PIXELS))
        shape = (max(1, src.height // k), max(1, src.width // k))
        bands = src.read(out_shape=(src.count, *shape), resampling=Resampling.average)
        t = src.transform @ src.transform.scale(src.width / shape[1], src.height / shape[0])
    if bands.dtype != np.uint8:
        lo, hi = np.nanpercentile(bands, [2, 98])
        bands = np.clip((bands - lo) / max(hi - lo, 1e-9) * 255, 0, 255).astype(np.uint8)
    if len(bands) >= 3:
        rgb = bands[:3]
    else:
        rgb = np.repeat(bands[:1], 3, axis=0)
    alpha = bands[3] if len(bands) >= 4 else np.full(shape, 255, np.uint8)
    rgba = np.ascontiguousarray(np.concatenate([rgb, alpha[None]], axis=0).transpose(1, 2, 0))
    return Basemap(rgba, crs, (t.a, t.b, t.c, t.d, t.e, t.f), str(p))


def _prj_beside(p: Path) -> str | None:
    """GDAL takes a world-filed image's CRS from its .aux.xml only; QGIS and ArcGIS also write a .prj."""
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    prj = p.with_suffix(".prj")
    if not prj.exists():
        return None
    try:
        return CRS.from_user_input(prj.read_text()).to_wkt()
    except CRSError as err:
        raise InputError(f"{prj}: not a coordinate system ({err})") from None


def _tile_xy(lon: float, lat: float, z: int) -> tuple[float, float]:
    n = 2 ** z
    lat = max(min(lat, 85.0511), -85.0511)
    x = (lon + 180.0) / 360.0 * n
    y = (1.0 - math.asinh(math.tan(math.radians(lat))) / math.pi) / 2.0 * n
    return x, y


class _TileSource:
    def __init__(self, p: Path) -> None:
        self.p = p
        self.db = None
        if p.suffix.lower() == ".mbtiles":
            try:
                self.db = sqlite3.connect(f"file:{p}?mode=ro", uri=True)
                self.zooms = [r[0] for r in self.db.execute("SELECT DISTINCT zoom_level FROM tiles")]
            except sqlite3.DatabaseError as err:
                raise InputError(f"{p}: not an MBTiles file ({err})") from None
        else:
            self.zooms = [int(d.name) for d in p.iterdir() if d.is_dir() and d.name.isdigit()]
        if not self.zooms:
            raise InputError(f"{p}: no tiles (expected {'a tiles table' if self.db else 'folders z/x/y.png'})")

    def get(self, z: int, x: int, y: int) -> bytes | None:
        if self.db is not None:  # MBTiles rows count from the south (TMS)
            row = self.db.execute("SELECT tile_data FROM tiles WHERE zoom_level=? AND tile_column=? AND tile_row=?",
                                  (z, x, 2 ** z - 1 - y)).fetchone()
            return None if row is None else bytes(row[0])
        for ext in (".png", ".jpg", ".jpeg", ".webp"):
            f = self.p / str(z) / str(x) / f"{y}{ext}"
            if f.exists():
                return f.read_bytes()
        return None


def _tiles(p: Path, extent: tuple[float, float, float, float]) -> Basemap:
    src = _TileSource(p)
    z, x0, y0, x1, y1 = xyz_tiles_for(extent, src.zooms)
    mosaic, size, found = mosaic_tiles(lambda tx, ty: src.get(z, tx, ty), range(x0, x1 + 1), range(y0, y1 + 1))
    if mosaic is None:
        raise InputError(f"{p}: no tile covers the survey (zoom {z}, x {x0}-{x1}, y {y0}-{y1})")
    return Basemap(mosaic, "EPSG:3857", web_mercator_transform(z, x0, y0, size), f"{p} (zoom {z}, {found} tiles)")


def xyz_tiles_for(extent: tuple[float, float, float, float], zooms) -> tuple[int, int, int, int, int]:  # noqa: ANN001
    """The deepest zoom of `zooms` at which at most MAX_TILES tiles cover `extent` (west, south, east,
    north): (z, x0, y0, x1, y1), the tiles' range inclusive; the shallowest zoom if none does."""
    west, south, east, north = extent
    ordered = sorted(zooms, reverse=True)
    for z in ordered:
        x0, y0 = _tile_xy(west, north, z)
        x1, y1 = _tile_xy(east, south, z)
        if (int(x1) - int(x0) + 1) * (int(y1) - int(y0) + 1) <= MAX_TILES or z == ordered[-1]:
            n = 2 ** z - 1
            return z, min(int(x0), n), min(int(y0), n), min(int(x1), n), min(int(y1), n)
    raise ValueError("no zoom levels")


def web_mercator_transform(z: int, x0: int, y0: int, size: int) -> tuple[float, float, float, float, float, float]:
    """The affine transform of a mosaic whose top-left tile is (x0, y0) at zoom z (XYZ convention)."""
    metres = 2 * WEB_MERCATOR_HALF / 2 ** z / size
    return (metres, 0.0, -WEB_MERCATOR_HALF + x0 * size * metres, 0.0, -metres, WEB_MERCATOR_HALF - y0 * size * metres)


def mosaic_tiles(get, cols: range, rows: range) -> tuple[np.ndarray | None, int, int]:  # noqa: ANN001
    """Tiles get(col, row) (encoded images, or None where there is none) side by side as one RGBA
    image: (the image or None, the tile size, how many tiles were found). A tile that is not an
    image is left transparent, as a missing one is."""
    from PIL import Image, UnidentifiedImageError

    mosaic, size, found = None, 0, 0
    for j, ty in enumerate(rows):
        for i, tx in enumerate(cols):
            data = get(tx, ty)
            if data is None:
                continue
            try:
                img = Image.open(BytesIO(data)).convert("RGBA")
            except (UnidentifiedImageError, OSError, ValueError):
                continue
            if mosaic is None:
                size = img.size[0]
                mosaic = np.zeros((len(rows) * size, len(cols) * size, 4), np.uint8)
            if img.size != (size, size):
                img = img.resize((size, size))
            mosaic[j * size:(j + 1) * size, i * size:(i + 1) * size] = np.asarray(img)
            found += 1
    return mosaic, size, found


def corners_in(bm: Basemap, crs: str) -> np.ndarray:
    """Where the image's corners (0,0), (cols,0), (0,rows) land in `crs`: (3, 2)."""
    from pyproj import Transformer

    rows, cols = bm.rgba.shape[:2]
    a, b, c, d, e, f = bm.transform
    px = np.array([[0.0, 0.0], [cols, 0.0], [0.0, rows]])
    x = a * px[:, 0] + b * px[:, 1] + c
    y = d * px[:, 0] + e * px[:, 1] + f
    tx, ty = Transformer.from_crs(bm.crs, crs, always_xy=True).transform(x, y)
    return np.column_stack([tx, ty])
