"""Basemaps from web map services: XYZ/TMS tile URL templates, WMTS (read from its capabilities) and
WMS (one GetMap image), through the shared on-disk cache (tile_cache.py), as a `Basemap`.

What is asked is what covers the survey: the deepest zoom (or WMTS tile matrix) at which at most
MAX_TILES tiles do, a WMS image of at most MAX_WMS_PIXELS a side on a snapped grid (so the same place
asks the same URL again and is found in the cache). A service that fails, hangs or answers with an
error document is named with what it said; what the cache holds is used meanwhile, so a place once
seen opens offline. requests does the HTTP (with a User-Agent, as OpenStreetMap's tile policy
asks), OWSLib reads WMTS capabilities.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from io import BytesIO
from urllib.parse import urlencode

import numpy as np

from ..config import BasemapConfig
from ..errors import InputError
from .basemap import (MAX_TILES, Basemap, mosaic_tiles, web_mercator_transform,
                      xyz_tiles_for)
from .tile_cache import TileCache

TIMEOUT_S = 10.0
WORKERS = 2              # OpenStreetMap's policy: a handful of connections at most
MAX_WMS_PIXELS = 2048
MARGIN_M = 30.0          # around the survey: enough to align by
WMTS_PIXEL_M = 0.00028   # the OGC "standardized rendering pixel size" behind a scale denominator
METRES_PER_DEGREE = 2 * math.pi * 6378137.0 / 360.0   # WMTS's for CRSs in degrees

PRESETS: dict[str, BasemapConfig] = {
    "OpenStreetMap": BasemapConfig(kind="xyz", name="OpenStreetMap", source="https://tile.openstreetmap.org/{z}/{x}/{y}.png",
                                   attribution="© OpenStreetMap contributors", max_zoom=19),
}


def with_margin(extent_lonlat: tuple[float, float, float, float], margin_m: float = MARGIN_M) -> tuple[float, float, float, float]:
    west, south, east, north = extent_lonlat
    dlat = margin_m / 111_320.0
    dlon = margin_m / (111_320.0 * max(math.cos(math.radians((south + north) / 2)), 0.01))
    return west - dlon, max(south - dlat, -85.0), east + dlon, min(north + dlat, 85.0)


def service_basemap(cfg: BasemapConfig, extent_lonlat: tuple[float, float, float, float], cache: TileCache | None = None,
                    timeout_s: float = TIMEOUT_S, progress: Callable[[int, int], None] | None = None) -> Basemap:
    """The service's picture of `extent_lonlat` (west, south, east, north, WGS84), margin included."""
    fetch = _Fetcher(cfg, cache or TileCache(), timeout_s)
    extent = with_margin(extent_lonlat)
    if cfg.kind in ("xyz", "tms"):
        bm = _xyz(cfg, extent, fetch, progress)
    elif cfg.kind == "wmts":
        bm = _wmts(cfg, extent, fetch, progress)
    elif cfg.kind == "wms":
        bm = _wms(cfg, extent, fetch)
    else:
        raise InputError(f"basemap.kind {cfg.kind!r} is not a web service; expected xyz, tms, wmts or wms")
    return bm


def _label(cfg: BasemapConfig) -> str:
    return cfg.name or cfg.source


class _Fetcher:
    """GETs through the cache. A fresh entry is not asked again; once the service has failed (down,
    hanging, an error status) nothing more is asked of it and stale entries stand in."""

    def __init__(self, cfg: BasemapConfig, cache: TileCache, timeout_s: float) -> None:
        import requests

        from .. import __version__

        self.cfg, self.cache, self.timeout_s = cfg, cache, timeout_s
        self.session = requests.Session()
        self.session.headers["User-Agent"] = f"navgis/{__version__} (campus navigability maps)"
        self.failure: str | None = None
        self.stale = 0
        self._lock = threading.Lock()

    def get(self, url: str, image: bool = True) -> bytes | None:
        import requests

        hit = self.cache.get(url)
        if hit is not None and hit.fresh:
            return hit.data
        if self.failure is None:
            try:
                r = self.session.get(url, timeout=(self.timeout_s, self.timeout_s))
            except requests.Timeout:
                self._failed(f"did not answer within {self.timeout_s:g} s")
            except requests.RequestException as err:
                self._failed(f"cannot be reached ({type(err).__name__}: {str(err)[:160]})")
            else:
                if r.status_code == 404 and image:
                    return None  # no tile there (beyond the service's coverage)
                problem = _bad_answer(r, image)
                if problem is None:
                    self.cache.put(url, r.content)
                    return r.content
                self._failed(problem)
        if hit is not None:
            with self._lock:
                self.stale += 1
            return hit.data
        return None

    def _failed(self, why: str) -> None:
        with self._lock:
            if self.failure is None:
                self.failure = why

    def error(self, what: str) -> InputError:
        why = self.failure or "sent nothing usable"
        return InputError(f"basemap {_label(self.cfg)}: {what}: the service {why}, and the cache "
                          f"({self.cache.root}) holds nothing for this place; the map stays as it was")

    def note(self, found: int, total: int) -> str:
        parts = []
        if found < total:
            parts.append(f"{total - found} of {total} tiles missing")
        if self.stale:
            parts.append(f"{self.stale} from the cache (offline: the service {self.failure})" if self.failure
                         else f"{self.stale} from the cache")
        return "; ".join(parts)


def _bad_answer(r, image: bool) -> str | None:  # noqa: ANN001 - a requests.Response
    if r.status_code >= 400:
        return f"answered HTTP {r.status_code} {r.reason or ''}".rstrip()
    ctype = r.headers.get("Content-Type", "").lower()
    if image and ("xml" in ctype or "text" in ctype or "json" in ctype):  # a WMS/WMTS exception report
        text = r.content[:300].decode("utf-8", "replace").replace("\n", " ")
        return f"answered with a {ctype.split(';')[0]} document, not an image: {text}"
    if not r.content:
        return "answered with nothing"
    return None


def _fetch_all(fetch: _Fetcher, urls: dict, progress: Callable[[int, int], None] | None) -> dict:  # noqa: ANN001
    done = [0]

    def one(item):  # noqa: ANN001, ANN202
        key, url = item
        data = fetch.get(url)
        done[0] += 1
        if progress is not None:
            progress(done[0], len(urls))
        return key, data

    with ThreadPoolExecutor(WORKERS) as pool:
        return dict(pool.map(one, urls.items()))


def _xyz(cfg: BasemapConfig, extent, fetch: _Fetcher, progress) -> Basemap:  # noqa: ANN001
    z, x0, y0, x1, y1 = xyz_tiles_for(extent, range(cfg.max_zoom + 1))
    urls = {(x, y): _tile_url(cfg, z, x, y) for y in range(y0, y1 + 1) for x in range(x0, x1 + 1)}
    tiles = _fetch_all(fetch, urls, progress)
    mosaic, size, found = mosaic_tiles(lambda x, y: tiles[(x, y)], range(x0, x1 + 1), range(y0, y1 + 1))
    if mosaic is None:
        raise fetch.error(f"no tile of zoom {z} (x {x0}-{x1}, y {y0}-{y1})")
    return Basemap(mosaic, "EPSG:3857", web_mercator_transform(z, x0, y0, size), f"{_label(cfg)} (zoom {z})",
                   cfg.attribution, fetch.note(found, len(urls)))


def _tile_url(cfg: BasemapConfig, z: int, x: int, y: int) -> str:
    tms_y = 2 ** z - 1 - y  # TMS counts rows from the south
    url = cfg.source.replace("{z}", str(z)).replace("{x}", str(x)).replace("{-y}", str(tms_y))
    url = url.replace("{y}", str(tms_y if cfg.kind == "tms" else y))
    return url.replace("{s}", "abc"[(x + y) % 3])


def _wmts(cfg: BasemapConfig, extent, fetch: _Fetcher, progress) -> Basemap:  # noqa: ANN001
    caps = fetch.get(cfg.source, image=False)
    if caps is None:
        raise fetch.error("its capabilities could not be read")
    service = _read_capabilities(cfg, caps)
    layer = cfg.layer or next(iter(service.contents))
    if layer not in service.contents:
        raise InputError(f"basemap {_label(cfg)}: no layer {layer!r}; the service has {', '.join(list(service.contents)[:10])}")
    matrix_set, crs = _matrix_set(cfg, service, layer)
    grid = _wmts_tiles_for(matrix_set, crs, extent)
    matrix, c0, r0, c1, r1, left, top, res = grid
    template = _wmts_template(cfg, service, layer, matrix_set.identifier)
    urls = {(c, r): template(matrix.identifier, r, c) for r in range(r0, r1 + 1) for c in range(c0, c1 + 1)}
    tiles = _fetch_all(fetch, urls, progress)
    mosaic, size, found = mosaic_tiles(lambda c, r: tiles[(c, r)], range(c0, c1 + 1), range(r0, r1 + 1))
    if mosaic is None:
        raise fetch.error(f"no tile of matrix {matrix.identifier}")
    px = res * matrix.tilewidth / size  # a tile's pixel in the CRS's units (tiles come at the stated size)
    transform = (px, 0.0, left + c0 * matrix.tilewidth * res, 0.0, -px, top - r0 * matrix.tileheight * res)
    return Basemap(mosaic, crs.to_wkt(), transform, f"{_label(cfg)} ({layer}, {matrix.identifier})",
                   cfg.attribution, fetch.note(found, len(urls)))


def _read_capabilities(cfg: BasemapConfig, caps: bytes):  # noqa: ANN202 - an owslib WebMapTileService
    from owslib.wmts import WebMapTileService

    try:
        return WebMapTileService(cfg.source, xml=caps)
    except Exception as err:  # OWSLib raises whatever its XML parsing met  # noqa: BLE001
        raise InputError(f"basemap {_label(cfg)}: {cfg.source} is not a WMTS capabilities document "
                         f"({type(err).__name__}: {str(err)[:200]})") from None


def _matrix_set(cfg: BasemapConfig, service, layer: str):  # noqa: ANN001, ANN202
    """The layer's tile matrix set in Web Mercator if it has one (what tiles are usually cut in),
    otherwise its first whose CRS pyproj knows."""
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    found = []
    for ident in service.contents[layer].tilematrixsetlinks:
        ms = service.tilematrixsets.get(ident)
        if ms is None:
            continue
        try:
            crs = CRS.from_user_input(ms.crs)
        except CRSError:
            continue
        found.append((crs.to_epsg() != 3857, ms, crs))
    if not found:
        raise InputError(f"basemap {_label(cfg)}: layer {layer!r} has no tile matrix set in a CRS navgis knows")
    _, ms, crs = min(found, key=lambda f: f[0])
    return ms, crs


def _axes_swapped(crs) -> bool:  # noqa: ANN001 - a pyproj CRS
    """Whether the CRS's first axis is northing/latitude (EPSG:4326 as WMTS and WMS 1.3.0 write it)."""
    return bool(crs.axis_info) and crs.axis_info[0].direction.lower() in ("north", "south")


def _extent_in(crs, extent) -> tuple[float, float, float, float]:  # noqa: ANN001
    from pyproj import Transformer

    west, south, east, north = extent
    t = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    lon = np.linspace(west, east, 9)
    lat = np.linspace(south, north, 9)
    gx, gy = np.meshgrid(lon, lat)
    x, y = t.transform(gx.ravel(), gy.ravel())
    return float(np.min(x)), float(np.min(y)), float(np.max(x)), float(np.max(y))


def _wmts_tiles_for(ms, crs, extent):  # noqa: ANN001, ANN202
    xmin, ymin, xmax, ymax = _extent_in(crs, extent)
    unit = crs.axis_info[0].unit_name.lower() if crs.axis_info else "metre"
    per_unit = METRES_PER_DEGREE if "degree" in unit else (crs.axis_info[0].unit_conversion_factor if crs.axis_info else 1.0)
    best = None
    for m in sorted(ms.tilematrix.values(), key=lambda m: m.scaledenominator):  # finest first
        res = m.scaledenominator * WMTS_PIXEL_M / per_unit
        left, top = m.topleftcorner[::-1] if _axes_swapped(crs) else m.topleftcorner
        w, h = m.tilewidth * res, m.tileheight * res
        c0, c1 = max(0, math.floor((xmin - left) / w)), min(m.matrixwidth - 1, math.floor((xmax - left) / w))
        r0, r1 = max(0, math.floor((top - ymax) / h)), min(m.matrixheight - 1, math.floor((top - ymin) / h))
        best = (m, c0, r0, c1, r1, left, top, res)
        if c1 >= c0 and r1 >= r0 and (c1 - c0 + 1) * (r1 - r0 + 1) <= MAX_TILES:
            return best
    if best is None or best[3] < best[1] or best[4] < best[2]:
        raise InputError(f"the WMTS tile matrix set {ms.identifier} does not cover the survey")
    return best


def _wmts_template(cfg: BasemapConfig, service, layer: str, matrix_set: str):  # noqa: ANN001, ANN202
    """A tile's URL: the layer's REST ResourceURL template (the first: the same tile is always asked
    the same way, so the cache finds it), else a KVP GetTile request."""
    contents = service.contents[layer]
    style = next(iter(contents.styles), "default") if contents.styles else "default"
    fmt = cfg.image_format if cfg.image_format in (contents.formats or []) else (contents.formats or [cfg.image_format])[0]
    rest = [r["template"] for r in getattr(contents, "resourceURLs", []) or [] if r.get("resourceType") == "tile"]
    if rest:
        t = rest[0]
        return lambda m, r, c: (t.replace("{TileMatrixSet}", matrix_set).replace("{TileMatrix}", m)
                                .replace("{TileRow}", str(r)).replace("{TileCol}", str(c)).replace("{Style}", style))
    base = _kvp_base(service, cfg.source)
    return lambda m, r, c: base + urlencode({"SERVICE": "WMTS", "REQUEST": "GetTile", "VERSION": "1.0.0", "LAYER": layer,
                                             "STYLE": style, "FORMAT": fmt, "TILEMATRIXSET": matrix_set,
                                             "TILEMATRIX": m, "TILEROW": r, "TILECOL": c})


def _kvp_base(service, source: str) -> str:  # noqa: ANN001
    url = source.split("?", 1)[0]
    try:
        for method in service.getOperationByName("GetTile").methods:
            if method.get("type", "Get").lower() == "get" and method.get("url"):
                url = method["url"]
                break
    except (KeyError, AttributeError):
        pass
    return url + ("&" if "?" in url and not url.endswith(("?", "&")) else "" if url.endswith(("?", "&")) else "?")


def _wms(cfg: BasemapConfig, extent, fetch: _Fetcher) -> Basemap:  # noqa: ANN001
    from PIL import Image, UnidentifiedImageError
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    try:
        crs = CRS.from_user_input(cfg.crs)
    except CRSError as err:
        raise InputError(f"basemap.crs {cfg.crs!r}: not a CRS ({err})") from None
    if not cfg.layer:
        raise InputError(f"basemap {_label(cfg)}: a WMS needs basemap.layer (the LAYERS it is asked for)")
    x0, y0, x1, y1 = _extent_in(crs, extent)
    # a power-of-two resolution on a grid of 256 pixels: the same survey asks the same image again
    res = 2.0 ** math.ceil(math.log2(max(x1 - x0, y1 - y0) / MAX_WMS_PIXELS))
    step = 256 * res
    x0, y0 = math.floor(x0 / step) * step, math.floor(y0 / step) * step
    x1, y1 = math.ceil(x1 / step) * step, math.ceil(y1 / step) * step
    bbox = (y0, x0, y1, x1) if _axes_swapped(crs) else (x0, y0, x1, y1)
    params = {"SERVICE": "WMS", "VERSION": "1.3.0", "REQUEST": "GetMap", "LAYERS": cfg.layer, "STYLES": "",
              "CRS": cfg.crs, "BBOX": ",".join(f"{v:.6f}" for v in bbox), "WIDTH": round((x1 - x0) / res),
              "HEIGHT": round((y1 - y0) / res), "FORMAT": cfg.image_format, "TRANSPARENT": "TRUE"}
    url = cfg.source + ("&" if "?" in cfg.source else "?") + urlencode(params)
    data = fetch.get(url)
    if data is None:
        raise fetch.error("its map image could not be had")
    try:
        img = np.asarray(Image.open(BytesIO(data)).convert("RGBA"))
    except (UnidentifiedImageError, OSError, ValueError):
        raise InputError(f"basemap {_label(cfg)}: its GetMap answer is not an image navgis can read") from None
    rows, cols = img.shape[:2]
    transform = ((x1 - x0) / cols, 0.0, x0, 0.0, -(y1 - y0) / rows, y1)
    return Basemap(np.ascontiguousarray(img), crs.to_wkt(), transform, f"{_label(cfg)} ({cfg.layer})",
                   cfg.attribution, fetch.note(1, 1))


__all__ = ["MAX_TILES", "PRESETS", "service_basemap", "with_margin"]
