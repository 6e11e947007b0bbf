"""terrain-generalize (SPEC §13): output layer, fields, CRS, one-line errors, atomic output."""
import os
import subprocess
import sys

import fiona
import pytest
import shapely

from terrain_skeleton.core.cli.generalize import main

from paths import ROOT, shared_file

DEMO = os.path.join(ROOT, "data", "baranja_contours_10m.gpkg")
BIN = os.path.dirname(sys.executable)


def run_cli(args, capsys):
    code = main(args)
    return code, capsys.readouterr().err


def read(path):
    with fiona.open(path, layer="contours") as src:
        feats = list(src)
        return src.crs, dict(src.schema["properties"]), src.schema["geometry"], feats


def vertices(feats):
    return sum(len(shapely.get_coordinates(shapely.geometry.shape(f.geometry))) for f in feats)


def test_demo_generalized_with_fields_and_crs(tmp_path, capsys):
    out = tmp_path / "g.gpkg"
    code, err = run_cli([DEMO, "-o", str(out), "--target-scale", "100000"], capsys)
    assert code == 0, err
    assert "SVO = 54 m" in err and "circle radius 54 m" in err and "topology safety:" in err
    crs, fields, gtype, feats = read(out)
    with fiona.open(DEMO) as src:
        src_feats = list(src)
        assert crs.to_epsg() == src.crs.to_epsg() == 32634
        assert set(fields) == set(src.schema["properties"])
    assert gtype == "LineString"
    assert len(feats) == len(src_feats)
    # same attributes on the same feature, far fewer vertices
    by_id = {f.properties["ID"]: f.properties["elev"] for f in src_feats}
    assert all(by_id[f.properties["ID"]] == f.properties["elev"] for f in feats)
    assert vertices(feats) < 0.5 * vertices(src_feats)
    assert os.listdir(tmp_path) == ["g.gpkg"]


def test_integer_fields_with_nulls_stay_integer(tmp_path, capsys):
    """An Integer64 field holding NULLs (and features without geometry, skipped) is written
    back as an integer field with the same values and NULLs, not as Real."""
    import numpy as np
    import pyogrio
    gdf = pyogrio.read_dataframe(DEMO)
    n = len(gdf)
    counts = np.arange(n, dtype="int64") * 7
    gdf["count"] = counts
    gdf["count"] = gdf["count"].astype("Int64")
    gdf.loc[::3, "count"] = None                          # NULL on every third feature
    gdf.loc[1, "geometry"] = None                         # a feature without geometry
    src = tmp_path / "c.gpkg"
    pyogrio.write_dataframe(gdf, src)
    assert pyogrio.read_info(src)["dtypes"].tolist()[-1] == "int64"
    out = tmp_path / "g.gpkg"
    code, err = run_cli([str(src), "-o", str(out), "--elevation-field", "elev", "--quiet"], capsys)
    assert code == 0, err
    info = pyogrio.read_info(out)
    dtypes = dict(zip(info["fields"], info["dtypes"]))
    assert dtypes["count"] == "int64" and dtypes["ID"] == pyogrio.read_info(DEMO)["dtypes"][0] == "int32"
    back = pyogrio.read_dataframe(out)
    assert gdf["ID"].is_unique
    want = dict(zip(gdf["ID"], counts))
    for fid, value in zip(back["ID"], back["count"]):
        assert (value is None or value != value) if want[fid] % 21 == 0 else value == want[fid]
    assert len(back) == n - 1


def test_no_topology_and_raster_and_svo(tmp_path, capsys):
    out = tmp_path / "g.gpkg"
    code, err = run_cli([DEMO, "-o", str(out), "--no-topology", "--method", "raster", "--svo", "30"], capsys)
    assert code == 0, err
    # the SVO given is said in the CRS's unit, as the skeleton's threshold is
    assert "topology safety off" in err and "SVO 30 m (given)" in err and "ground units" not in err


def test_the_svo_is_said_in_the_crs_unit(tmp_path, capsys):
    """In a CRS in US survey feet the SVO is said in US ft: given, or from the scales
    (54 m = 54 * 3937 / 1200 = 177.165 US ft)."""
    import numpy as np
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    src = str(tmp_path / "feet.gpkg")
    schema = {"geometry": "LineString", "properties": {"elev": "float"}}
    with fiona.open(src, "w", driver="GPKG", schema=schema, crs="EPSG:2236") as dst:
        for r, z in ((3000.0, 100.0), (2000.0, 110.0), (1000.0, 120.0)):
            ring = np.column_stack([656166.0 + r * np.cos(t), 2.5e6 + 0.6 * r * np.sin(t)])
            coords = [tuple(p) for p in np.vstack([ring, ring[:1]])]
            dst.write({"geometry": {"type": "LineString", "coordinates": coords}, "properties": {"elev": z}})
    code, err = run_cli([src, "-o", str(tmp_path / "a.gpkg"), "--svo", "30"], capsys)
    assert code == 0 and "SVO 30 US ft (given)" in err and "circle radius 30 US ft" in err, err
    code, err = run_cli([src, "-o", str(tmp_path / "b.gpkg"), "--target-scale", "100000"], capsys)
    assert code == 0 and "SVO = 54 m" in err and "circle radius 177.165 US ft" in err, err


def test_elevation_from_z_gives_3d_lines(tmp_path, capsys):
    src = shared_file("contours", "olinda_5m_3d.gpkg")
    out = tmp_path / "g.gpkg"
    code, err = run_cli([src, "-o", str(out), "--quiet"], capsys)
    assert code == 0, err
    assert err == ""
    _, _, gtype, feats = read(out)
    assert gtype == "3D LineString"
    z = [c[2] for f in feats[:20] for c in f.geometry.coordinates]
    assert all(abs(v - round(v - 0.5) - 0.5) < 1e-6 for v in z)      # the levels x.5


@pytest.mark.parametrize("args,needle", [
    (["/nonexistent/c.gpkg"], "no such file"),
    ([DEMO, "--elevation-field", "height"], "no field 'height'"),
    ([DEMO, "--target-scale", "5000"], "target scale"),
    ([DEMO, "--svo", "-3"], "--svo"),
    ([DEMO, "--method", "bends"], "--method"),
])
def test_bad_input_one_line_exit_2(tmp_path, capsys, args, needle):
    out = tmp_path / "g.gpkg"
    code, err = run_cli(args + ["-o", str(out)], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert lines[-1].startswith("terrain-generalize: error:") and needle in lines[-1]
    assert "Traceback" not in err
    assert not out.exists()


def test_refuses_points_and_non_gpkg_and_same_file(tmp_path, capsys):
    xyz = tmp_path / "p.xyz"
    xyz.write_text("0 0 1\n1 0 1\n0 1 1\n")
    assert run_cli([str(xyz), "-o", str(tmp_path / "g.gpkg")], capsys)[0] == 2
    assert run_cli([DEMO, "-o", str(tmp_path / "g.shp")], capsys)[0] == 2
    assert run_cli([DEMO, "-o", DEMO], capsys)[0] == 2


def test_failed_run_leaves_earlier_output(tmp_path, capsys):
    out = tmp_path / "g.gpkg"
    out.write_bytes(b"earlier")
    assert run_cli(["/nonexistent.gpkg", "-o", str(out)], capsys)[0] == 2
    assert out.read_bytes() == b"earlier"


def test_console_script():
    exe = os.path.join(BIN, "terrain-generalize")
    res = subprocess.run([exe, "--help"], capture_output=True, text=True)
    assert res.returncode == 0 and "--no-topology" in res.stdout
