"""Basemaps from web map services (XYZ, TMS, WMTS REST and KVP, WMS) against a local server whose
pixels say where they are: the right tiles at the right place, the cache offline, clear failures."""

import math
import time

import numpy as np
import pytest
from pyproj import Transformer

from map_server import MapServer
from navgis.config import BasemapConfig
from navgis.errors import InputError
from navgis.geometry.basemap import MAX_TILES
from navgis.geometry.map_services import service_basemap, with_margin
from navgis.geometry.tile_cache import TileCache

AVEIRO = (-8.6590, 40.6290, -8.6560, 40.6310)  # a 250 m x 220 m survey's extent (west, south, east, north)
TO_MERC = Transformer.from_crs("EPSG:4326", "EPSG:3857", always_xy=True)


@pytest.fixture()
def server():
    s = MapServer()
    yield s
    s.stop()


@pytest.fixture()
def cache(tmp_path):
    return TileCache(tmp_path / "cache")


def _pixel(bm, lon, lat):
    """The basemap's pixel under (lon, lat), through its own transform (always in EPSG:3857 here)."""
    from pyproj import CRS

    assert CRS.from_user_input(bm.crs).to_epsg() == 3857
    x, y = TO_MERC.transform(lon, lat)
    a, b, c, d, e, f = bm.transform
    col, row = (x - c) / a, (y - f) / e
    return bm.rgba[int(row), int(col)], (x, y)


def _points():
    rng = np.random.default_rng(3)
    w, s, e, n = AVEIRO
    return np.column_stack([rng.uniform(w, e, 25), rng.uniform(s, n, 25)])


def _check_tiles(bm, z):
    """Every sampled place shows the tile and the pixel of it that the XYZ grid puts there."""
    for lon, lat in _points():
        px, (x, y) = _pixel(bm, lon, lat)
        n = 2 ** z
        fx = (x + 20037508.342789244) / (2 * 20037508.342789244) * n
        fy = (20037508.342789244 - y) / (2 * 20037508.342789244) * n
        tx, ty = int(fx), int(fy)
        i, j = (fx - tx) * 256, (fy - ty) * 256
        assert px[2] == (tx + 7 * ty + 31 * z) % 256            # the right tile
        assert abs(int(px[0]) - i) <= 1 and abs(int(px[1]) - j) <= 1  # the right pixel of it
        assert px[3] == 255


def _zoom(bm):
    return int(bm.source.rsplit("zoom ", 1)[1].rstrip(")"))


@pytest.mark.parametrize("kind, path", [("xyz", "/xyz/{z}/{x}/{y}.png"), ("tms", "/tms/{z}/{x}/{y}.png")])
def test_xyz_and_tms_tiles_land_where_they_belong(server, cache, kind, path):
    cfg = BasemapConfig(kind=kind, source=server.base + path, name="test", attribution="© test", max_zoom=19)
    bm = service_basemap(cfg, AVEIRO, cache)
    z = _zoom(bm)
    assert 16 <= z <= 19 and len(server.requests) <= MAX_TILES
    _check_tiles(bm, z)
    assert bm.attribution == "© test" and bm.note == ""
    # the picture covers the survey and its margin
    w, s, e, n = with_margin(AVEIRO)
    for lon, lat in ((w, s), (e, n)):
        px, _ = _pixel(bm, lon, lat)
        assert px[3] == 255


def test_the_deepest_zoom_is_capped_by_the_service(server, cache):
    cfg = BasemapConfig(kind="xyz", source=server.base + "/xyz/{z}/{x}/{y}.png", max_zoom=15)
    bm = service_basemap(cfg, AVEIRO, cache)
    assert _zoom(bm) == 15
    _check_tiles(bm, 15)


@pytest.mark.parametrize("caps", ["caps", "caps-kvp"])
def test_wmts_rest_and_kvp_tiles_land_where_they_belong(server, cache, caps):
    cfg = BasemapConfig(kind="wmts", source=f"{server.base}/wmts/{caps}", layer="ortho")
    bm = service_basemap(cfg, AVEIRO, cache)
    z = int(bm.source.rsplit(", ", 1)[1].rstrip(")"))
    assert 16 <= z <= 20
    _check_tiles(bm, z)
    tiles = [r for r in server.requests if "caps" not in r]
    assert tiles and all(("/kvp?" in r) == (caps == "caps-kvp") for r in tiles)


def test_a_wmts_layer_that_is_not_there_is_named(server, cache):
    cfg = BasemapConfig(kind="wmts", source=f"{server.base}/wmts/caps", layer="roads")
    with pytest.raises(InputError, match="no layer 'roads'; the service has ortho"):
        service_basemap(cfg, AVEIRO, cache)


def test_wms_image_lands_where_it_belongs(server, cache):
    cfg = BasemapConfig(kind="wms", source=f"{server.base}/wms?map=campus", layer="ortho", crs="EPSG:3857")
    bm = service_basemap(cfg, AVEIRO, cache)
    assert max(bm.rgba.shape[:2]) <= 2048 and len(server.requests) == 1
    assert "map=campus" in server.requests[0] and "LAYERS=ortho" in server.requests[0]
    res = bm.transform[0]
    assert res <= 0.25
    for lon, lat in _points():
        px, (x, y) = _pixel(bm, lon, lat)
        for got, want in ((px[0], x), (px[1], y)):  # the metre this pixel shows, modulo 256
            d = (int(got) - math.floor(want)) % 256
            assert min(d, 256 - d) <= 1


def test_a_second_run_is_served_from_the_cache_with_the_server_gone(server, cache):
    cfg = BasemapConfig(kind="xyz", source=server.base + "/xyz/{z}/{x}/{y}.png", max_zoom=19)
    first = service_basemap(cfg, AVEIRO, cache)
    asked = len(server.requests)
    server.stop()
    again = service_basemap(cfg, AVEIRO, cache)                  # fresh: the service is not even asked
    np.testing.assert_array_equal(again.rgba, first.rgba)
    assert again.transform == first.transform and len(server.requests) == asked
    stale = TileCache(cache.root, max_age_s=0.0)                  # stale: asked, unreachable, the cache stands in
    offline = service_basemap(cfg, AVEIRO, stale, timeout_s=1.0)
    np.testing.assert_array_equal(offline.rgba, first.rgba)
    assert "from the cache (offline: the service cannot be reached" in offline.note


def test_wms_and_wmts_are_cached_too(server, cache):
    wms = BasemapConfig(kind="wms", source=f"{server.base}/wms", layer="ortho")
    wmts = BasemapConfig(kind="wmts", source=f"{server.base}/wmts/caps")
    a, b = service_basemap(wms, AVEIRO, cache), service_basemap(wmts, AVEIRO, cache)
    server.stop()
    np.testing.assert_array_equal(service_basemap(wms, AVEIRO, cache).rgba, a.rgba)
    np.testing.assert_array_equal(service_basemap(wmts, AVEIRO, cache).rgba, b.rgba)


@pytest.mark.parametrize("mode, said", [("error", "answered HTTP 500"),
                                        ("xml", "document, not an image: <ServiceExceptionReport>"),
                                        ("hang", "did not answer within 0.5 s")])
def test_a_failing_service_is_named_with_what_it_did(server, cache, mode, said):
    server.mode = mode
    t = time.perf_counter()
    for cfg in (BasemapConfig(kind="xyz", source=server.base + "/xyz/{z}/{x}/{y}.png", name="Campus tiles"),
                BasemapConfig(kind="wms", source=f"{server.base}/wms", layer="ortho", name="Campus tiles")):
        with pytest.raises(InputError) as err:
            service_basemap(cfg, AVEIRO, cache, timeout_s=0.5 if mode == "hang" else 5.0)
        msg = str(err.value)
        assert msg.startswith("basemap Campus tiles: ") and said in msg and str(cache.root) in msg
        assert "\n" not in msg and len(msg) < 600
    assert time.perf_counter() - t < 10  # a hanging service is given up on, not waited for tile by tile


def test_the_cache_keeps_its_size_and_drops_the_least_recently_used(tmp_path):
    c = TileCache(tmp_path / "c", max_bytes=10_000)
    for i in range(8):
        c.put(f"http://t/{i}", bytes(2_000))
        time.sleep(0.01)
        assert c.get("http://t/0") is not None  # used every time: never the one dropped
    assert c.size() <= 10_000
    assert c.get("http://t/1") is None and c.get("http://t/7") is not None
    assert TileCache(tmp_path / "c").size() == c.size()  # what is on disk, counted afresh


def test_a_cache_that_cannot_be_written_costs_only_a_refetch(server, tmp_path):
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    cfg = BasemapConfig(kind="xyz", source=server.base + "/xyz/{z}/{x}/{y}.png")
    bm = service_basemap(cfg, AVEIRO, TileCache(blocked / "cache"))
    _check_tiles(bm, _zoom(bm))


def test_the_basemap_is_part_of_the_config_and_checked():
    from navgis.config import load_config
    from navgis.errors import ConfigError

    cfg = load_config(None, ["basemap.kind=wms", "basemap.source=http://x/wms", "basemap.opacity=0.4"])
    assert cfg.basemap.opacity == 0.4
    with pytest.raises(ConfigError, match=r"needs \{z\}, \{x\} and \{y\}"):
        load_config(None, ["basemap.kind=xyz", "basemap.source=http://x/tiles"])
    with pytest.raises(ConfigError, match="opacity"):
        load_config(None, ["basemap.opacity=2"])
