"""Rasters and point clouds for users who go on in QGIS, PDAL or CloudCompare.

- GeoTIFF (rasterio): band 1 class (0 never observed, 1 navigable, 2 obstacle, 3 observed but not
  navigable), band 2 mean height of the points in each cell (m), band 3 slope of that height (deg).
- LAZ (laspy), valid for LAS 1.4 R15: every point a single return (1 of 1), its time as adjusted
  standard GPS time (the header says so), the CRS as an OGC 01-009 WKT1 record, and a class:
  ASPRS 2 for ground, 0 for never classified; what navgis finds and ASPRS has no class for is in
  the user range (64 obstacle, 65 negative obstacle (drop-off, pit), 66 transient (people who
  moved)), named in a "navgis classes" VLR. Class 1 and 7 would say "unclassified" and "low noise",
  which LiDAR workflows drop.
Both in the export CRS when it is projected, otherwise in the survey's UTM zone: a raster cell
and a LAS coordinate want metres, not degrees.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import shapely
from pyproj import CRS, Transformer

from ..geometry.georef import local_to_lonlat, resolve_crs
from ..model import Georeference, MapLayers, PointCloud, TerrainClass, TerrainLabels
from ..geometry.georef import geometry_to_lonlat
from .atomic import atomic_path

CLASS_UNKNOWN, CLASS_NAVIGABLE, CLASS_OBSTACLE, CLASS_NOT_NAVIGABLE = 0, 1, 2, 3
ASPRS = {TerrainClass.GROUND: 2, TerrainClass.OBSTACLE: 64, TerrainClass.NEGATIVE: 65, TerrainClass.TRANSIENT: 66,
         TerrainClass.UNKNOWN: 0}
LAS_CLASS_NAMES = {0: "never classified", 2: "ground", 64: "obstacle (navgis)",
                   65: "negative obstacle: drop-off or pit (navgis)", 66: "transient: a person or thing that moved (navgis)"}


def metric_crs(name: str, g: Georeference) -> str:
    crs = resolve_crs(name, g)
    return crs if CRS.from_user_input(crs).is_projected else resolve_crs("utm", g)


def _to(crs: str) -> Transformer:
    return Transformer.from_crs("EPSG:4326", crs, always_xy=True)


def _local_to(xy: np.ndarray, g: Georeference, t: Transformer) -> np.ndarray:
    ll = local_to_lonlat(xy, g)
    return np.column_stack(t.transform(ll[:, 0], ll[:, 1]))


def write_geotiff(path: str | Path, layers: MapLayers, cloud: PointCloud, g: Georeference, crs_name: str,
                  cell_m: float = 0.1, tags: dict[str, str] | None = None, overwrite: bool = True) -> Path:
    import rasterio
    from rasterio.features import rasterize
    from affine import Affine

    crs = metric_crs(crs_name, g)
    t = _to(crs)

    def proj(geom: shapely.Geometry) -> shapely.Geometry:
        ll = geometry_to_lonlat(geom, g)
        return shapely.transform(ll, lambda c: np.column_stack(t.transform(c[:, 0], c[:, 1])))

    coverage = proj(layers.coverage)
    if coverage.is_empty:
        from ..errors import InputError

        raise InputError(f"{path}: nothing was observed, so there is no raster to write")
    x0, y0, x1, y1 = coverage.bounds
    x0, y0 = np.floor(x0 / cell_m) * cell_m - cell_m, np.floor(y0 / cell_m) * cell_m - cell_m
    width, height = int(np.ceil((x1 - x0) / cell_m)) + 2, int(np.ceil((y1 - y0) / cell_m)) + 2
    transform = Affine(cell_m, 0.0, float(x0), 0.0, -cell_m, float(y0 + height * cell_m))
    shapes = [(coverage, CLASS_NOT_NAVIGABLE), (proj(layers.navigable), CLASS_NAVIGABLE)]
    shapes += [(proj(o.polygon), CLASS_OBSTACLE) for o in layers.obstacles]
    classes = rasterize([(s, v) for s, v in shapes if not s.is_empty], out_shape=(height, width), transform=transform,
                        fill=CLASS_UNKNOWN, dtype="uint8")
    z = np.full((height, width), np.nan, dtype=np.float32)
    if len(cloud):
        en = _local_to(cloud.xyz_m[:, :2].astype(np.float64), g, t)
        col = np.floor((en[:, 0] - x0) / cell_m).astype(np.int64)
        row = np.floor((y0 + height * cell_m - en[:, 1]) / cell_m).astype(np.int64)
        ok = (col >= 0) & (col < width) & (row >= 0) & (row < height)
        idx = row[ok] * width + col[ok]
        count = np.bincount(idx, minlength=width * height)
        total = np.bincount(idx, weights=cloud.xyz_m[ok, 2].astype(np.float64), minlength=width * height)
        with np.errstate(invalid="ignore", divide="ignore"):
            z = np.where(count > 0, total / count, np.nan).reshape(height, width).astype(np.float32)
    with np.errstate(invalid="ignore"):
        gy, gx = np.gradient(z.astype(np.float64), cell_m)
        slope = np.rad2deg(np.arctan(np.hypot(gx, gy))).astype(np.float32)
    target = Path(path)
    with atomic_path(target, overwrite) as tmp:
        with rasterio.open(tmp, "w", driver="GTiff", width=width, height=height, count=3, dtype="float32", crs=crs,
                           transform=transform, nodata=np.nan, compress="deflate", tiled=True) as dst:
            dst.write(classes.astype(np.float32), 1)
            dst.write(z, 2)
            dst.write(slope, 3)
            for band, text in ((1, "class: 0 never observed, 1 navigable, 2 obstacle, 3 observed, not navigable"),
                               (2, "mean point height (m)"), (3, "slope of the height (degrees)")):
                dst.set_band_description(band, text)
            dst.update_tags(**(tags or {}))
        _verify_raster(tmp, target, (3, height, width))
    return target


def _verify_raster(tmp: Path, target: Path, shape: tuple[int, int, int]) -> None:
    """Read the raster back before it replaces anything: GDAL does not raise on a failed block
    write (a full disk), it logs and goes on, and the file it leaves cannot be read."""
    import rasterio
    from rasterio.errors import RasterioError

    from ..errors import OutputError

    try:
        with rasterio.open(tmp) as src:
            ok = (src.count, src.height, src.width) == shape and src.read().shape == shape
    except (RasterioError, OSError) as err:
        raise OutputError(f"{target}: the GeoTIFF did not write whole ({err}; is the disk full?); "
                          "the previous file is kept") from None
    if not ok:
        raise OutputError(f"{target}: the GeoTIFF did not write whole (is the disk full?); the previous file is kept")


def write_laz(path: str | Path, cloud: PointCloud, labels: TerrainLabels, g: Georeference, crs_name: str,
              overwrite: bool = True) -> Path:
    import laspy

    crs = metric_crs(crs_name, g)
    en = _local_to(cloud.xyz_m[:, :2].astype(np.float64), g, _to(crs)) if len(cloud) else np.zeros((0, 2))
    from pyproj.enums import WktVersion

    from ..gps_time import unix_to_adjusted_gps

    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.array([np.floor(en[:, 0].min()) if len(en) else 0.0,
                               np.floor(en[:, 1].min()) if len(en) else 0.0, 0.0])
    # laspy's add_crs writes WKT2; LAS 1.4 R15 asks for OGC 01-009 WKT (WKT1), which PDAL, LAStools
    # and older GDAL read
    header.vlrs.append(laspy.vlrs.known.WktCoordinateSystemVlr(CRS.from_user_input(crs).to_wkt(WktVersion.WKT1_GDAL)))
    header.global_encoding.wkt = True
    header.global_encoding.gps_time_type = laspy.header.GpsTimeType.STANDARD
    names = "\n".join(f"{k} {v}" for k, v in sorted(LAS_CLASS_NAMES.items())).encode()
    header.vlrs.append(laspy.VLR("navgis", 1, "navgis classes", names))
    header.generating_software = "navgis"
    las = laspy.LasData(header)
    las.x, las.y, las.z = en[:, 0], en[:, 1], cloud.xyz_m[:, 2].astype(np.float64)
    lut = np.zeros(256, dtype=np.uint8)
    for k, v in ASPRS.items():
        lut[int(k)] = v
    las.classification = lut[labels.labels]
    las.return_number = np.ones(len(en), dtype=np.uint8)     # a 2D laser gives one return per beam
    las.number_of_returns = np.ones(len(en), dtype=np.uint8)
    las.gps_time = unix_to_adjusted_gps(cloud.stamp_ns.astype(np.float64) * 1e-9)
    target = Path(path)
    with atomic_path(target, overwrite) as tmp:
        las.write(str(tmp))
    return target
