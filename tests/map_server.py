"""A web map server on 127.0.0.1 for the tests: XYZ tiles, WMTS (capabilities, REST and KVP GetTile)
and WMS GetMap, each image made on request so that its pixels say where they are.

- an XYZ/WMTS tile's pixel (i, j) of tile (z, x, y) is (i, j, (x + 7 y + 31 z) % 256): which tile
  and which pixel of it a mosaic shows can be read back;
- a WMS pixel is (floor(E) % 256, floor(N) % 256, 200) for its centre's Web Mercator metres.

`mode` makes it fail: "error" answers HTTP 500, "hang" accepts and never answers, "xml" answers
every image request with a WMS exception report.
"""

from __future__ import annotations

import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from io import BytesIO
from urllib.parse import parse_qs, urlparse

import numpy as np
from PIL import Image

HALF = 20037508.342789244


def tile_png(z: int, x: int, y: int) -> bytes:
    i, j = np.meshgrid(np.arange(256), np.arange(256))
    img = np.stack([i, j, np.full_like(i, (x + 7 * y + 31 * z) % 256), np.full_like(i, 255)], axis=-1)
    return _png(img.astype(np.uint8))


def _png(rgba: np.ndarray) -> bytes:
    buf = BytesIO()
    Image.fromarray(rgba, "RGBA").save(buf, "PNG")
    return buf.getvalue()


def wms_png(bbox: tuple[float, float, float, float], width: int, height: int) -> bytes:
    x0, y0, x1, y1 = bbox
    e = x0 + (np.arange(width) + 0.5) * (x1 - x0) / width
    n = y1 - (np.arange(height) + 0.5) * (y1 - y0) / height
    ge, gn = np.meshgrid(e, n)
    img = np.stack([np.floor(ge) % 256, np.floor(gn) % 256, np.full_like(ge, 200), np.full_like(ge, 255)], axis=-1)
    return _png(img.astype(np.uint8))


def capabilities(base: str, rest: bool = True) -> bytes:
    """A WMTS 1.0.0 capabilities document: one layer in GoogleMapsCompatible, zooms 0-20."""
    matrices = "".join(
        f"<TileMatrix><ows:Identifier>{z}</ows:Identifier><ScaleDenominator>{559082264.0287178 / 2 ** z!r}"
        f"</ScaleDenominator><TopLeftCorner>{-HALF!r} {HALF!r}</TopLeftCorner><TileWidth>256</TileWidth>"
        f"<TileHeight>256</TileHeight><MatrixWidth>{2 ** z}</MatrixWidth><MatrixHeight>{2 ** z}</MatrixHeight>"
        f"</TileMatrix>" for z in range(21))
    resource = (f'<ResourceURL format="image/png" resourceType="tile" '
                f'template="{base}/wmts/{{TileMatrixSet}}/{{TileMatrix}}/{{TileRow}}/{{TileCol}}.png"/>') if rest else ""
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<Capabilities xmlns="http://www.opengis.net/wmts/1.0" xmlns:ows="http://www.opengis.net/ows/1.1"
 xmlns:xlink="http://www.w3.org/1999/xlink" version="1.0.0">
<ows:ServiceIdentification><ows:Title>test</ows:Title><ows:ServiceType>OGC WMTS</ows:ServiceType>
<ows:ServiceTypeVersion>1.0.0</ows:ServiceTypeVersion></ows:ServiceIdentification>
<ows:OperationsMetadata><ows:Operation name="GetTile"><ows:DCP><ows:HTTP>
<ows:Get xlink:href="{base}/wmts/kvp?"><ows:Constraint name="GetEncoding"><ows:AllowedValues><ows:Value>KVP</ows:Value>
</ows:AllowedValues></ows:Constraint></ows:Get></ows:HTTP></ows:DCP></ows:Operation></ows:OperationsMetadata>
<Contents><Layer><ows:Title>ortho</ows:Title><ows:Identifier>ortho</ows:Identifier>
<Style isDefault="true"><ows:Identifier>default</ows:Identifier></Style><Format>image/png</Format>
<TileMatrixSetLink><TileMatrixSet>GoogleMapsCompatible</TileMatrixSet></TileMatrixSetLink>{resource}</Layer>
<TileMatrixSet><ows:Identifier>GoogleMapsCompatible</ows:Identifier>
<ows:SupportedCRS>urn:ogc:def:crs:EPSG::3857</ows:SupportedCRS>{matrices}</TileMatrixSet></Contents>
</Capabilities>""".encode()


class MapServer:
    def __init__(self) -> None:
        self.mode = "ok"
        self.delay_s = 0.0   # before each answer: a slow service
        self.requests: list[str] = []
        self._stop = threading.Event()
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:  # quiet
                pass

            def do_GET(self) -> None:  # noqa: N802 - http.server's name
                server.requests.append(self.path)
                if server.delay_s:
                    time.sleep(server.delay_s)
                if server.mode == "hang":
                    server._stop.wait(30)
                    return
                if server.mode == "error":
                    self._send(500, b"boom", "text/plain")
                    return
                body, ctype = server.answer(self.path)
                if body is None:
                    self._send(404, b"no such tile", "text/plain")
                elif server.mode == "xml" and ctype == "image/png":
                    self._send(200, b"<ServiceExceptionReport><ServiceException>Layer not defined"
                                    b"</ServiceException></ServiceExceptionReport>", "application/vnd.ogc.se_xml")
                else:
                    self._send(200, body, ctype)

            def _send(self, code: int, body: bytes, ctype: str) -> None:
                self.send_response(code)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.base = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    def answer(self, path: str) -> tuple[bytes | None, str]:
        u = urlparse(path)
        parts = u.path.strip("/").split("/")
        q = {k.upper(): v[0] for k, v in parse_qs(u.query, keep_blank_values=True).items()}
        if parts[0] in ("xyz", "tms"):
            z, x, y = int(parts[1]), int(parts[2]), int(parts[3].split(".")[0])
            y = 2 ** z - 1 - y if parts[0] == "tms" else y
            return (tile_png(z, x, y) if 0 <= x < 2 ** z and 0 <= y < 2 ** z else None), "image/png"
        if parts[0] == "wmts" and parts[1] in ("caps", "caps-kvp"):
            return capabilities(self.base, rest=parts[1] == "caps"), "application/xml"
        if parts[0] == "wmts" and parts[1] == "kvp":
            return tile_png(int(q["TILEMATRIX"]), int(q["TILECOL"]), int(q["TILEROW"])), "image/png"
        if parts[0] == "wmts":
            z, row, col = int(parts[2]), int(parts[3]), int(parts[4].split(".")[0])
            return tile_png(z, col, row), "image/png"
        if parts[0] == "wms":
            bbox = tuple(float(v) for v in q["BBOX"].split(","))
            return wms_png(bbox, int(q["WIDTH"]), int(q["HEIGHT"])), "image/png"
        return None, "text/plain"

    def stop(self) -> None:
        self._stop.set()
        self.httpd.shutdown()
        self.httpd.server_close()
        time.sleep(0.05)
