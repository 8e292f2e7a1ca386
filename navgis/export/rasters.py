"""Rasters and point clouds for users who go on in QGIS, PDAL or CloudCompare.

- GeoTIFF (rasterio), as GIS readers expect a classified raster: NAME.tif is one UInt8 band of
  classes (0 never observed, 1 navigable, 2 obstacle, 3 observed but not navigable, 4 drop-off or
  pit) with a colour table (never observed is nodata, so transparent), so QGIS opens it as classes and not as a
  false-colour RGB; NAME.qml beside it is the QGIS style with the class names (QGIS loads it with
  the raster), and NAME.tif.aux.xml gives GDAL the category names. The heights are floats, so
  they go in their own NAME-height.tif: band 1 the mean height of the points in each cell (m),
  band 2 its slope (degrees), NaN where nothing was seen. Both get overviews when large.
- LAZ (laspy), valid for LAS 1.4 R15: every point a single return (1 of 1), its time as adjusted
  standard GPS time (the header says so), the CRS as an OGC 01-009 WKT1 record, and a class:
  ASPRS 2 for ground, 0 for never classified; what navgis finds and ASPRS has no class for is in
  the user range (64 obstacle, 65 negative obstacle (drop-off, pit), 66 transient (people who
  moved), 67 overhead (above the vehicle's height)), named in a "navgis classes" VLR. Class 1 and 7 would say "unclassified" and "low noise",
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

CLASS_UNKNOWN, CLASS_NAVIGABLE, CLASS_OBSTACLE, CLASS_NOT_NAVIGABLE, CLASS_NEGATIVE = 0, 1, 2, 3, 4
# value: (name, r, g, b, alpha); the colours of the GeoPackage's and KML's layers
RASTER_CLASSES = {
    CLASS_UNKNOWN: ("never observed", 0, 0, 0, 0),
    CLASS_NAVIGABLE: ("navigable", 60, 200, 60, 255),
    CLASS_OBSTACLE: ("obstacle", 220, 30, 30, 255),
    CLASS_NOT_NAVIGABLE: ("observed, not navigable", 160, 160, 160, 255),
    CLASS_NEGATIVE: ("drop-off or pit", 140, 0, 140, 255),
}
OVERVIEW_FROM_PX = 1024   # rasters bigger than this on a side get overviews (2, 4, 8, ...)
ASPRS = {TerrainClass.GROUND: 2, TerrainClass.OBSTACLE: 64, TerrainClass.NEGATIVE: 65, TerrainClass.TRANSIENT: 66,
         TerrainClass.OVERHEAD: 67, TerrainClass.UNKNOWN: 0}
LAS_CLASS_NAMES = {0: "never classified", 2: "ground", 64: "obstacle (navgis)",
                   65: "negative obstacle: drop-off or pit (navgis)", 66: "transient: a person or thing that moved (navgis)",
                   67: "overhead: above the vehicle, which passes under it (navgis)"}


def metric_crs(name: str, g: Georeference) -> str:
    crs = resolve_crs(name, g)
    return crs if CRS.from_user_input(crs).is_projected else resolve_crs("utm", g)


def _to(crs: str) -> Transformer:
    return Transformer.from_crs("EPSG:4326", crs, always_xy=True)


def _local_to(xy: np.ndarray, g: Georeference, t: Transformer) -> np.ndarray:
    ll = local_to_lonlat(xy, g)
    return np.column_stack(t.transform(ll[:, 0], ll[:, 1]))


def write_geotiff(path: str | Path, layers: MapLayers, cloud: PointCloud, g: Georeference, crs_name: str,
                  cell_m: float = 0.1, tags: dict[str, str] | None = None, overwrite: bool = True) -> list[Path]:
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
    shapes += [(proj(o.polygon), CLASS_NEGATIVE if o.kind == "negative" else CLASS_OBSTACLE) for o in layers.obstacles]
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
    height_tif, qml, aux = geotiff_side_files(target)
    profile = dict(driver="GTiff", width=width, height=height, crs=crs, transform=transform, compress="deflate",
                   tiled=True)
    with atomic_path(target, overwrite) as tmp:
        # TIFF colour tables hold no alpha, so "never observed" is also the band's nodata: GDAL
        # readers then draw it transparent, as QGIS does with the .qml
        with rasterio.open(tmp, "w", count=1, dtype="uint8", nodata=CLASS_UNKNOWN, **profile) as dst:
            dst.write(classes, 1)
            dst.write_colormap(1, {k: v[1:] for k, v in RASTER_CLASSES.items()})
            dst.set_band_description(1, "class: " + ", ".join(f"{k} {v[0]}" for k, v in RASTER_CLASSES.items()))
            dst.update_tags(**(tags or {}))
            _overviews(dst, width, height, "nearest")
        _verify_raster(tmp, target, (1, height, width))
    with atomic_path(height_tif, overwrite) as tmp:
        with rasterio.open(tmp, "w", count=2, dtype="float32", nodata=np.nan, **profile) as dst:
            dst.write(z, 1)
            dst.write(slope, 2)
            dst.set_band_description(1, "mean point height (m)")
            dst.set_band_description(2, "slope of the height (degrees)")
            dst.update_tags(**(tags or {}))
            _overviews(dst, width, height, "average")
        _verify_raster(tmp, height_tif, (2, height, width))
    with atomic_path(qml, overwrite) as tmp:
        tmp.write_text(_class_style())
    with atomic_path(aux, overwrite) as tmp:
        tmp.write_text(_category_names())
    return [target, height_tif, qml, aux]


def geotiff_side_files(tif: Path) -> list[Path]:
    """What write_geotiff writes beside NAME.tif (checked, like it, before any work)."""
    return [tif.with_name(tif.stem + "-height.tif"), tif.with_suffix(".qml"), Path(str(tif) + ".aux.xml")]


def _overviews(dst, width: int, height: int, how: str) -> None:  # noqa: ANN001
    from rasterio.enums import Resampling

    factors = [f for f in (2, 4, 8, 16, 32) if max(width, height) / f >= 256]
    if max(width, height) > OVERVIEW_FROM_PX and factors:
        dst.build_overviews(factors, Resampling[how])


def _class_style() -> str:
    """A QGIS paletted style with each class's name: QGIS applies NAME.qml when it opens NAME.tif."""
    entries = "".join(f'<paletteEntry value="{k}" color="#{r:02x}{g:02x}{b:02x}" alpha="{a}" label="{name}"/>'
                      for k, (name, r, g, b, a) in RASTER_CLASSES.items())
    return ("<!DOCTYPE qgis PUBLIC 'http://mrcc.com/qgis.dtd' 'SYSTEM'>\n"
            '<qgis version="3.22.0" styleCategories="Symbology">\n<pipe>\n'
            '<rasterrenderer type="paletted" band="1" opacity="1" alphaBand="-1" nodataColor="">'
            f"<rasterTransparency/><colorPalette>{entries}</colorPalette></rasterrenderer>\n"
            '<brightnesscontrast brightness="0" contrast="0" gamma="1"/>\n'
            '<rasterresampler maxOversampling="2"/>\n</pipe>\n<blendMode>0</blendMode>\n</qgis>\n')


def _category_names() -> str:
    """GDAL's side file (PAM) with the class band's category names, one per value from 0."""
    names = "".join(f"<Category>{RASTER_CLASSES[k][0]}</Category>" for k in range(max(RASTER_CLASSES) + 1))
    listed = "; ".join(f"{k} {v[0]}" for k, v in RASTER_CLASSES.items())
    return (f'<PAMDataset>\n  <PAMRasterBand band="1">\n    <CategoryNames>{names}</CategoryNames>\n'
            f'    <Metadata><MDI key="navgis_classes">{listed}</MDI></Metadata>\n  </PAMRasterBand>\n</PAMDataset>\n')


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
