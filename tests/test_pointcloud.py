"""Point clouds users already have: LAZ with its CRS, PCD/PLY, XYZ/CSV; NaNs and empty files."""

import numpy as np
import pytest
from pyproj import CRS

from navgis.errors import FormatError
from navgis.formats.pointcloud import read_cloud


def test_laz_reads_with_its_crs_and_classes(shared_data):
    c = read_cloud(shared_data / "las" / "autzen_trim.laz")
    assert len(c.cloud) == 110_000
    assert int(np.count_nonzero(c.classification == 2)) == 26_107
    crs = CRS.from_wkt(c.crs_wkt)
    assert "NAD83(HARN)" in crs.name or "HARN" in c.crs_wkt
    assert crs.axis_info[0].unit_name.lower().startswith(("foot", "us survey foot"))
    # offset keeps millimetres in float32 (state-plane coordinates are ~1e6)
    assert np.abs(c.cloud.xyz_m).max() < 1e5


@pytest.mark.parametrize("suffix", [".pcd", ".ply"])
def test_open3d_formats_round_trip(tmp_path, suffix):
    import open3d as o3d

    xyz = np.random.default_rng(0).uniform(-5, 5, (500, 3))
    path = tmp_path / f"c{suffix}"
    o3d.io.write_point_cloud(str(path), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz)))
    c = read_cloud(path)
    assert np.allclose(c.cloud.xyz_m + c.offset_m, xyz, atol=1e-5)
    assert np.all(np.isnan(c.cloud.origin_m))  # no sensor origin is known


def test_csv_with_header_and_nan_rows(tmp_path):
    p = tmp_path / "c.csv"
    p.write_text("x,y,z,intensity\n1,2,3,9\nnan,2,3,9\n4,5,6,9\n")
    c = read_cloud(p)
    assert len(c.cloud) == 2
    assert (c.cloud.xyz_m + c.offset_m)[1] == pytest.approx([4, 5, 6])


def test_xyz_and_bad_inputs(tmp_path):
    p = tmp_path / "c.xyz"
    p.write_text("# a comment\n1 2 3\n4 5 6\n")
    assert len(read_cloud(p).cloud) == 2
    empty = tmp_path / "e.ply"
    empty.write_bytes(b"")
    with pytest.raises(FormatError, match="e.ply"):
        read_cloud(empty)
    words = tmp_path / "w.xyz"
    words.write_text("1 2 three\n")
    with pytest.raises(FormatError, match="w.xyz"):
        read_cloud(words)
    odd = tmp_path / "c.e57"
    odd.touch()
    with pytest.raises(FormatError, match="unknown point cloud format"):
        read_cloud(odd)


def test_export_a_laz_cloud_places_it_by_its_crs(shared_data, tmp_path):
    import fiona
    from click.testing import CliRunner

    from navgis.cli.main import cli
    from validators import validate_kml

    out, kml = tmp_path / "autzen.gpkg", tmp_path / "autzen.kml"
    r = CliRunner().invoke(cli, ["export", str(shared_data / "las" / "autzen_trim.laz"), "-o", str(out), "-o", str(kml), "-q"])
    assert r.exit_code == 0, r.output
    with fiona.open(out, layer="coverage") as src:
        w, s, e, n = src.bounds
    # Autzen Stadium, Eugene, Oregon
    assert -123.08 < w < e < -123.06 and 44.04 < s < n < 44.06
    assert validate_kml(kml.read_bytes()) == []


def test_export_a_cloud_without_crs_says_why(tmp_path):
    from click.testing import CliRunner

    from navgis.cli.main import cli

    p = tmp_path / "c.xyz"
    p.write_text("1 2 3\n4 5 6\n7 8 9\n")
    r = CliRunner().invoke(cli, ["export", str(p), "-o", str(tmp_path / "o.gpkg")])
    assert r.exit_code == 1 and "no CRS" in r.output
