"""`navgis localise`: the trajectory as TUM (for evo and the SLAM benchmarks) and CSV."""

from __future__ import annotations

import numpy as np
from click.testing import CliRunner

from navgis.cli.main import cli
from navgis.formats.trajectory_io import read_tum


def test_localise_writes_tum_and_csv_that_read_back_to_the_trajectory(short_survey_file, short_sim, tmp_path):
    _, truth = short_sim
    tum, csv = tmp_path / "t.tum", tmp_path / "t.csv"
    r = CliRunner().invoke(cli, ["localise", str(short_survey_file), "-o", str(tum), "-o", str(csv),
                                 "--set", "localisation.method=scan-matching"])
    assert r.exit_code == 0, r.output
    assert "poses" in r.output and "scan matching" in r.output
    rows = read_tum(tum)
    assert rows.shape[1] == 8 and np.all(np.diff(rows[:, 0]) > 0)
    assert np.allclose(np.linalg.norm(rows[:, 4:8], axis=1), 1.0, atol=1e-6)   # unit quaternions
    # positions against the simulator's truth at the same times (both start at the first pose)
    true_xyz, true_rpy = truth.trajectory.interpolate((rows[:, 0] * 1e9).astype(np.int64))
    assert np.sqrt(np.mean(np.sum((rows[:, 1:3] - true_xyz[:, :2]) ** 2, axis=1))) < 0.1
    yaw = 2 * np.arctan2(rows[:, 6], rows[:, 7])  # planar poses: q = (0, 0, sin(yaw/2), cos(yaw/2))
    assert np.abs((yaw - true_rpy[:, 2] + np.pi) % (2 * np.pi) - np.pi).max() < np.deg2rad(2)
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert csv.read_text().splitlines()[0] == "time_s,x_m,y_m,z_m,roll_deg,pitch_deg,yaw_deg,quality"
    assert np.allclose(table[:, :4], rows[:, :4], atol=1e-6) and ((0 <= table[:, 7]) & (table[:, 7] <= 1)).all()


def test_localise_refuses_other_suffixes_and_overwriting(short_survey_file, tmp_path):
    r = CliRunner().invoke(cli, ["localise", str(short_survey_file), "-o", str(tmp_path / "t.txt")])
    assert r.exit_code == 2 and "expected a .tum or .csv file" in r.output
    (tmp_path / "t.tum").write_text("keep me")
    r = CliRunner().invoke(cli, ["localise", str(short_survey_file), "-o", str(tmp_path / "t.tum")])
    assert r.exit_code == 2 and "add --overwrite" in r.output and (tmp_path / "t.tum").read_text() == "keep me"


def test_localise_map_png_with_world_file_lands_on_the_earth(short_survey_file, short_sim, tmp_path):
    import rasterio
    from pyproj import Transformer

    from navgis.geometry.georef import local_to_lonlat

    _, truth = short_sim
    png = tmp_path / "map.png"
    g = truth.georef  # placed by hand where the simulator put it, so that only the map itself is tested
    r = CliRunner().invoke(cli, ["localise", str(short_survey_file), "-o", str(tmp_path / "t.tum"), "--map", str(png),
                                 "--set", "localisation.method=scan-matching", "--set", "georef.method=manual",
                                 "--set", f"georef.origin_lat_deg={g.origin_lat_deg}",
                                 "--set", f"georef.origin_lon_deg={g.origin_lon_deg}", "--set", f"georef.gamma_deg={g.gamma_deg}",
                                 "--set", f"georef.offset_e_m={g.offset_e_m}", "--set", f"georef.offset_n_m={g.offset_n_m}"])
    assert r.exit_code == 0, r.output
    assert png.with_suffix(".pgw").exists() and png.with_suffix(".prj").exists()
    with rasterio.open(png) as src:
        img = src.read(1)
        assert src.crs is not None and set(np.unique(img)) <= {0, 205, 254}

        to_map = Transformer.from_crs("EPSG:4326", src.crs, always_xy=True)

        def pixel(local_xy):
            lonlat = local_to_lonlat(np.asarray([local_xy]), truth.georef)
            e, n = to_map.transform(lonlat[0, 0], lonlat[0, 1])
            return src.index(e, n)

        row, col = pixel((2.0, 0.0))  # on the drive: free
        assert img[row, col] == 254
        seen = [o for o in truth.obstacles if o.horizontal_hits > 20]
        hits = 0
        for o in seen:  # walls and pillars the horizontal laser saw: occupied within 0.25 m of their outline
            found = False
            for xy in o.polygon.exterior.interpolate(np.linspace(0, 1, 40), normalized=True):
                row, col = pixel(xy.coords[0])
                found |= bool((img[max(row - 5, 0):row + 6, max(col - 5, 0):col + 6] == 0).any())
            hits += found
        assert len(seen) >= 5 and hits / len(seen) > 0.9


def test_localise_map_without_gps_stays_in_the_local_frame(short_survey_file, tmp_path):
    png = tmp_path / "map.png"
    r = CliRunner().invoke(cli, ["localise", str(short_survey_file), "-o", str(tmp_path / "t.tum"), "--map", str(png),
                                 "--set", "localisation.method=scan-matching", "--set", "georef.method=manual"])
    assert r.exit_code == 0, r.output
    assert "local frame" in r.output and not png.with_suffix(".prj").exists()
    a, d, b, e, c, f = (float(v) for v in png.with_suffix(".pgw").read_text().split())
    assert a == 0.05 and e == -0.05 and d == b == 0.0


def test_localise_map_is_cropped_to_what_was_seen_and_loads_in_ros_map_server(short_survey_file, short_sim, tmp_path):
    """map_server reads NAME.yaml: the image, the cell size, the lower-left corner in the map frame
    (the survey's local frame) and the thresholds that make 254 free, 205 unknown and 0 occupied."""
    from PIL import Image
    from ruamel.yaml import YAML

    from navgis.formats.occupancy_io import MARGIN_CELLS

    _, truth = short_sim
    png = tmp_path / "map.png"
    r = CliRunner().invoke(cli, ["localise", str(short_survey_file), "-o", str(tmp_path / "t.tum"), "--map", str(png),
                                 "--set", "georef.method=manual"])
    assert r.exit_code == 0, r.output
    img = np.asarray(Image.open(png))
    seen = np.argwhere(img != 205)
    (top, left), (bottom, right) = seen.min(axis=0), seen.max(axis=0)
    assert top == left == MARGIN_CELLS and bottom == img.shape[0] - 1 - MARGIN_CELLS and right == img.shape[1] - 1 - MARGIN_CELLS
    meta = YAML(typ="safe").load(png.with_suffix(".yaml").read_text())
    assert meta["image"] == "map.png" and meta["mode"] == "trinary" and meta["negate"] == 0
    occ = (255 - img.astype(float)) / 255   # map_server's reading of each pixel
    assert ((occ > meta["occupied_thresh"]) == (img == 0)).all() and ((occ < meta["free_thresh"]) == (img == 254)).all()
    res, (ox, oy, _) = meta["resolution"], meta["origin"]

    def cell(xy):   # as map_server places a point: columns from the left, rows from the bottom
        col, row_up = int((xy[0] - ox) / res), int((xy[1] - oy) / res)
        return img.shape[0] - 1 - row_up, col

    tt = truth.trajectory
    row, col = cell(tt.xyz_m[len(tt) // 2, :2])  # on the drive (the truth starts at the local origin, heading x)
    assert img[row, col] == 254
