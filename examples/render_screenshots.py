"""Render the README's screenshots from the real app, offscreen.

    QT_QPA_PLATFORM=offscreen python examples/render_screenshots.py SURVEY.mcap resources/ [WRONG_RIG.mcap] [CAMPUS.toml]

WRONG_RIG.mcap (`navgis simulate --wrong-rig SEED`) adds the Calibration panel's screenshot, a
campus project (`navgis export A B --save-project CAMPUS.toml`) the Campus panel's.

With the simulator's truth beside the survey (SURVEY.truth.json, as `navgis demo` writes it),
a stand-in orthophoto is drawn from the scene (paving, the obstacles' footprints, the drops)
and opened as the basemap, as a user would open the campus's orthophoto.
"""

import sys
import time
from pathlib import Path

import numpy as np

from PySide6.QtWidgets import QApplication

from navgis.gui.app import MainWindow


def fake_orthophoto(truth_path: Path, out: Path, res_m: float = 0.1) -> Path:
    """A GeoTIFF of the scene in the simulator's own placement: what an orthophoto would show."""
    import numpy as np
    import rasterio
    import shapely
    from rasterio.features import rasterize
    from rasterio.transform import from_origin

    from navgis.geometry.georef import local_to_projected
    from navgis.sim.truth import SimTruth

    truth = SimTruth.load(truth_path)
    g = truth.georef

    def projected(geom):
        return shapely.transform(geom, lambda xy: local_to_projected(xy, g))

    area = projected(truth.observed.buffer(8.0))
    x0, y0, x1, y1 = area.bounds
    cols, rows = int((x1 - x0) / res_m), int((y1 - y0) / res_m)
    t = from_origin(x0, y1, res_m, res_m)
    rgb = np.empty((3, rows, cols), np.uint8)
    rgb[:] = np.array([205, 200, 185], np.uint8)[:, None, None]  # paving
    rng = np.random.default_rng(0)
    rgb = np.clip(rgb.astype(int) + rng.integers(-12, 12, (1, rows, cols)), 0, 255).astype(np.uint8)
    for kind, colour in (("positive", (70, 70, 75)), ("negative", (40, 60, 110))):
        shapes = [projected(o.polygon) for o in truth.obstacles if o.kind == kind]
        if shapes:
            mask = rasterize(shapes, out_shape=(rows, cols), transform=t, fill=0, default_value=1).astype(bool)
            for b in range(3):
                rgb[b][mask] = colour[b]
    with rasterio.open(out, "w", driver="GTiff", width=cols, height=rows, count=3, dtype="uint8",
                       crs=g.projected_crs, transform=t, compress="deflate") as dst:
        dst.write(rgb)
    return out


def serve_as_tiles(geotiff: Path) -> str:
    """Serve a GeoTIFF as XYZ tiles on 127.0.0.1 (each cut on request, warped to Web Mercator): a
    campus's own tile service stand-in, so that the screenshot shows a web basemap in the real window."""
    import threading
    from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
    from io import BytesIO

    import numpy as np
    import rasterio
    from PIL import Image
    from rasterio.transform import from_origin
    from rasterio.warp import Resampling, reproject

    half = 20037508.342789244
    with rasterio.open(geotiff) as src:
        image, src_transform, src_crs = src.read(), src.transform, src.crs

    class Tiles(BaseHTTPRequestHandler):
        def log_message(self, *args) -> None:
            pass

        def do_GET(self) -> None:  # noqa: N802
            z, x, y = (int(v) for v in self.path.strip("/").removesuffix(".png").split("/")[-3:])
            size = 2 * half / 2 ** z
            left, top = -half + x * size, half - y * size
            rgb = np.zeros((3, 256, 256), np.uint8)
            reproject(image, rgb, src_transform=src_transform, src_crs=src_crs, dst_crs="EPSG:3857",
                      dst_transform=from_origin(left, top, size / 256, size / 256), resampling=Resampling.bilinear)
            alpha = np.where(rgb.any(axis=0), 255, 0).astype(np.uint8)
            buf = BytesIO()
            Image.fromarray(np.dstack([*rgb, alpha]), "RGBA").save(buf, "PNG")
            self.send_response(200)
            self.send_header("Content-Type", "image/png")
            self.end_headers()
            self.wfile.write(buf.getvalue())

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Tiles)
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    return f"http://127.0.0.1:{httpd.server_address[1]}/tiles/{{z}}/{{x}}/{{y}}.png"


def web_basemap_shot(w, app, ortho: Path, out_dir: str) -> None:  # noqa: ANN001
    """The survey over a web basemap (XYZ tiles from a local service), at 60 % opacity, with its attribution."""
    from navgis.config import BasemapConfig

    w.set_basemap(BasemapConfig(kind="xyz", source=serve_as_tiles(ortho), name="Campus orthophoto",
                                attribution="Stand-in orthophoto © navgis simulator", max_zoom=22, opacity=0.6))
    wait(app, lambda: w._basemap_job is not None, 60)
    shot(w, app, out_dir, "gui-web-basemap.png")


def measure_shot(w, app, out_dir: str) -> None:  # noqa: ANN001
    """The clear width between the largest obstacle and its nearest neighbour; the largest identified."""
    from navgis.geometry.georef import local_to_projected

    obstacles = w.result.layers.obstacles
    a = max(range(len(obstacles)), key=lambda i: obstacles[i].area_m2)
    b = min((i for i in range(len(obstacles)) if i != a), key=lambda i: obstacles[i].polygon.distance(obstacles[a].polygon))
    ends = [local_to_projected(np.array(obstacles[i].polygon.representative_point().coords), w.result.georef)[0]
            for i in (a, b)]
    w.map_clicked(float(ends[0][0]), float(ends[0][1]))           # identify
    w.map_view.width_button.setChecked(True)
    for e, n in ends:
        w.map_clicked(float(e), float(n))
    shot(w, app, out_dir, "gui-measure.png")
    w.map_view.width_button.setChecked(False)


def wait(app, busy, timeout_s: float) -> None:  # noqa: ANN001
    """Let the window work while `busy()`, for at most `timeout_s`."""
    start = time.time()
    while busy() and time.time() - start < timeout_s:
        app.processEvents()
        time.sleep(0.02)


def shot(w, app, out_dir: str, name: str) -> None:  # noqa: ANN001
    for _ in range(20):
        app.processEvents()
    out = Path(out_dir) / name
    w.grab().save(str(out))
    print(f"wrote {out}")


def main(survey: str, out_dir: str) -> None:
    from navgis.config import load_config

    app = QApplication.instance() or QApplication(sys.argv[:1])
    # the methods that beat the baseline, so that the survey lies on the orthophoto where it belongs
    w = MainWindow(load_config())   # the defaults: navgis's own methods
    w.resize(1400, 800)
    w.show()
    if not w.open_survey(Path(survey)):
        sys.exit(w.status.text())
    w.process()
    start = time.time()
    while (w.busy or w.result is None) and time.time() - start < 120:
        app.processEvents()
        time.sleep(0.02)
    if w.result is None:
        sys.exit(w.status.text())
    truth = Path(survey).with_suffix(".truth.json")
    if truth.exists():
        ortho = fake_orthophoto(truth, Path(survey).with_name("orthophoto.tif"))
        if not w.open_basemap(ortho):
            sys.exit(w.status.text())
    for _ in range(20):
        app.processEvents()
    out = Path(out_dir) / "gui-map.png"
    w.grab().save(str(out))
    print(f"wrote {out}")
    if truth.exists():
        web_basemap_shot(w, app, ortho, out_dir)
    measure_shot(w, app, out_dir)
    # a hand edit: an area drawn on the map and marked an obstacle (a fenced-off work site)
    import numpy as np

    from navgis.geometry.georef import local_to_projected

    x0, y0, x1, y1 = w.result.layers.navigable.bounds
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    corners = local_to_projected(np.array([[cx - 3, cy - 1.5], [cx + 2, cy - 2], [cx + 3, cy + 1.5], [cx - 2, cy + 2]]),
                                 w.result.georef)
    edits_dock = w.edits.parentWidget()
    edits_dock.raise_()
    w.edits.kind.setCurrentText("obstacle")
    w.edits.reason.setText("works: fenced off")
    w.edits.date.setText("2026-12-18")
    w.edits.draw_button.setChecked(True)
    for e, n in corners:
        w.map_clicked(float(e), float(n))
    w.edits.finish()
    for _ in range(20):
        app.processEvents()
    out = Path(out_dir) / "gui-edit.png"
    w.grab().save(str(out))
    print(f"wrote {out}")
    w.views.setCurrentWidget(w.view3d)
    w.view3d.set_view(-70.0, 30.0)
    for _ in range(20):
        app.processEvents()
    out = Path(out_dir) / "gui-3d.png"
    w.grab().save(str(out))
    print(f"wrote {out}")


def calibration_shot(survey: str, out_dir: str) -> None:
    """The Calibration panel after Calibrate on a survey whose recorded rig is wrong."""
    app = QApplication.instance() or QApplication(sys.argv[:1])
    w = MainWindow()
    w.resize(1400, 800)
    w.show()
    if not w.open_survey(Path(survey)):
        sys.exit(w.status.text())
    w.calibration.parentWidget().raise_()
    w.calibrate()
    start = time.time()
    while (w._run is not None or w.calibration.proposal is None) and time.time() - start < 180:
        app.processEvents()
        time.sleep(0.02)
    w.calibration.apply()
    w.process()
    wait(app, lambda: w.busy or w.result is None, 120)
    shot(w, app, out_dir, "gui-calibration.png")


def campus_shot(project: str, out_dir: str) -> None:
    """A campus project opened: its surveys in the Campus panel, each one's path in its colour."""
    app = QApplication.instance() or QApplication(sys.argv[:1])
    w = MainWindow()
    w.resize(1400, 800)
    w.show()
    w.campus_panel.parentWidget().raise_()
    if not w.open_project(Path(project)):
        sys.exit(w.status.text())
    wait(app, lambda: w._run is not None or w.campus is None, 300)
    shot(w, app, out_dir, "gui-campus.png")
    # one survey aligned by hand: the last selected, its handles shown, its path dragged 4 m and turned
    name = w.campus.surveys[-1].name
    w.campus_panel.select(name)
    w.campus_panel.align_button.click()
    view = w.map_view
    c = np.array(view.handles["move"].pos())
    view.handles["move"].setPos(float(c[0] + 4.0), float(c[1] - 3.0))
    view._dropped()
    c, r = np.array(view.handles["move"].pos()), np.array(view.handles["rotate"].pos()) - np.array(view.handles["move"].pos())
    a = np.deg2rad(8.0)
    view.handles["rotate"].setPos(*(c + [np.cos(a) * r[0] - np.sin(a) * r[1], np.sin(a) * r[0] + np.cos(a) * r[1]]).tolist())
    view._dropped()
    shot(w, app, out_dir, "gui-campus-align.png")
    w.campus_panel.end_align()


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4, 5):
        sys.exit(__doc__)
    extra = sys.argv[3:]
    for arg in extra:
        if arg.endswith(".toml"):
            campus_shot(arg, sys.argv[2])
    extra = [a for a in extra if not a.endswith(".toml")]
    sys.argv = sys.argv[:3] + extra
    main(sys.argv[1], sys.argv[2])
    if len(sys.argv) == 4:
        calibration_shot(sys.argv[3], sys.argv[2])
