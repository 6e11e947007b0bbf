"""The command line of SPEC §13: options, exit codes, one-line errors, atomic output."""
import os
import signal
import subprocess
import sys

import fiona
import numpy as np
import pytest

from terrain_skeleton.core.cli.skeleton import main

from paths import ROOT, shared_file

DEMO = os.path.join(ROOT, "data", "baranja_contours_10m.gpkg")
BIN = os.path.dirname(sys.executable)


def run_cli(args, capsys):
    code = main(args)
    err = capsys.readouterr().err
    return code, err


def test_demo_run_writes_all_layers(tmp_path, capsys):
    out = tmp_path / "demo.gpkg"
    code, err = run_cli([DEMO, "-o", str(out), "--elevation-field", "elev"], capsys)
    assert code == 0, err
    # spheres are optional (--spheres); the structure lines come by default
    assert sorted(fiona.listlayers(out)) == ["arcs", "crust", "nodes", "pruned", "ridges", "skeleton", "valleys"]
    assert "SVO = 24" in err
    assert "structure lines:" in err
    with fiona.open(out, layer="valleys") as src:
        assert len(src) > 10 and list(src.schema["properties"]) == [
            "line_id", "to_line", "order", "area", "z_top", "z_bottom", "length_3d", "levels"]
    with fiona.open(out, layer="skeleton") as src:
        assert src.crs.to_epsg() == 32634 and len(src) > 100
    # no temporary file left beside the output
    assert os.listdir(tmp_path) == ["demo.gpkg"]


def test_no_structure_lines_and_min_area(tmp_path, capsys):
    out = tmp_path / "none.gpkg"
    code, err = run_cli([DEMO, "-o", str(out), "--elevation-field", "elev", "--no-structure-lines"], capsys)
    assert code == 0, err
    assert sorted(fiona.listlayers(out)) == ["arcs", "crust", "nodes", "pruned", "skeleton"]
    assert "structure lines:" not in err
    # a larger --min-area: lines begin later, fewer and shorter (each begins at that area)
    lengths = []
    for area in ("20000", "200000"):
        out = tmp_path / f"a{area}.gpkg"
        code, err = run_cli([DEMO, "-o", str(out), "--elevation-field", "elev", "--min-area", area], capsys)
        assert code == 0, err
        assert f"contributing area of {float(area):g} m²" in err       # the demo's CRS: UTM, in metres
        with fiona.open(out, layer="valleys") as src:
            feats = list(src)
        lengths.append(sum(f.properties["length_3d"] for f in feats))
        assert min(f.properties["area"] for f in feats) >= float(area)
    assert lengths[1] < lengths[0]
    code, err = run_cli([DEMO, "-o", str(tmp_path / "bad.gpkg"), "--min-area", "-5"], capsys)
    assert code == 2 and "min-area" in err


def test_threshold_and_scales_change_pruning(tmp_path, capsys):
    counts = []
    for extra in (["--target-scale", "20000"], ["--target-scale", "200000"], ["--threshold", "0"]):
        out = tmp_path / f"o{len(counts)}.gpkg"
        # (the structure lines, made from the kept skeleton afterwards, play no part here)
        assert run_cli([DEMO, "-o", str(out), "--elevation-field", "elev", "--quiet", "--no-structure-lines"] + extra,
                       capsys)[0] == 0
        with fiona.open(out, layer="pruned") as src:
            # unbounded branches (empty disc beyond the data domain, SPEC §15) are pruned whatever
            # the scale; the scale prunes the bounded ones
            counts.append(sum(f.properties["bounded"] == 1 for f in src))
    assert counts[0] < counts[1] and counts[2] == 0


@pytest.mark.parametrize("args,needle", [
    (["/nonexistent/c.gpkg"], "no such file"),
    ([DEMO, "--elevation-field", "height"], "no field 'height'"),
    ([DEMO, "--elevation-field", "elev", "--layer", "nope"], "no layer 'nope'"),
    ([DEMO, "--elevation-field", "elev", "--target-scale", "5000"], "target scale"),
    ([DEMO, "--elevation-field", "elev", "--svo-mm", "-1"], "positive"),
])
def test_bad_input_is_one_line_exit_2(args, needle, tmp_path, capsys):
    out = tmp_path / "out.gpkg"
    code, err = run_cli(args + ["-o", str(out)], capsys)
    lines = [line for line in err.strip().splitlines() if "error" in line]
    assert code == 2
    assert len(lines) == 1 and lines[0].startswith("terrain-skeleton: error:") and needle in lines[0]
    assert "Traceback" not in err
    assert not out.exists()


def test_failed_run_leaves_earlier_output_untouched(tmp_path, capsys):
    out = tmp_path / "out.gpkg"
    out.write_bytes(b"earlier result")
    code, _ = run_cli([DEMO, "-o", str(out), "--elevation-field", "missing"], capsys)
    assert code == 2 and out.read_bytes() == b"earlier result"
    code, _ = run_cli([DEMO, "-o", str(out), "--elevation-field", "elev", "--quiet"], capsys)
    assert code == 0 and out.read_bytes() != b"earlier result"


def test_output_folder_must_exist(tmp_path, capsys):
    code, err = run_cli([DEMO, "-o", str(tmp_path / "no" / "out.gpkg"), "--elevation-field", "elev"], capsys)
    assert code == 2 and "does not exist" in err


def test_xyz_is_points_mode(tmp_path, capsys):
    xyz = shared_file("contours", "olinda_5m_points.xyz")
    code, err = run_cli([xyz, "-o", str(tmp_path / "p.gpkg"), "--mode", "lines"], capsys)
    assert code == 2 and "points" in err
    code, err = run_cli([xyz, "-o", str(tmp_path / "p.gpkg"), "--quiet"], capsys)
    assert code == 0
    with fiona.open(tmp_path / "p.gpkg", layer="crust") as src:
        assert len(src) > 100


def test_console_script_and_module_entry_points(tmp_path):
    script = os.path.join(BIN, "terrain-skeleton")
    assert os.path.exists(script)
    for cmd in ([script], [sys.executable, "-m", "terrain_skeleton.core"]):
        p = subprocess.run(cmd + ["--help"], capture_output=True, text=True)
        assert p.returncode == 0 and "--target-scale" in p.stdout and "--threshold" in p.stdout
        p = subprocess.run(cmd + ["/nonexistent.gpkg", "-o", str(tmp_path / "x.gpkg")], capture_output=True, text=True)
        assert p.returncode == 2 and p.stderr.strip().startswith("terrain-skeleton: error:")
        assert len(p.stderr.strip().splitlines()) == 1


def test_console_scripts_import_pyogrio_without_pandas(tmp_path):
    """A console script's process imports pyogrio without geopandas and pandas (about 110 MB)
    and can still import them afterwards, and pyogrio's raw reader and arrow writer work."""
    pytest.importorskip("pandas")
    code = ("import sys; from terrain_skeleton.core.cli.args import lean_pyogrio; lean_pyogrio(); "
            "import pyogrio, pyogrio.raw; "
            "print('pyogrio' in sys.modules, 'pandas' in sys.modules, 'geopandas' in sys.modules); "
            "import pandas; print(pandas.__name__)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["True", "False", "False", "pandas"]
    # the console script, so started, still reads and writes (pyogrio's raw reader, arrow writer)
    out = tmp_path / "s.gpkg"
    p = subprocess.run([os.path.join(BIN, "terrain-skeleton"), DEMO, "--elevation-field", "elev",
                        "-o", str(out), "--quiet"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    with fiona.open(out, layer="skeleton") as src:
        assert len(src) > 100


@pytest.mark.slow
def test_ctrl_c_exits_130_without_output(tmp_path):
    src = shared_file("contours", "jacksboro_utm17_20m.gpkg")
    out = tmp_path / "big.gpkg"
    out.write_bytes(b"earlier")
    p = subprocess.Popen([os.path.join(BIN, "terrain-skeleton"), src, "-o", str(out), "--elevation-field", "ELEV"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in p.stderr:          # the run has started (not still importing under load)
        if " levels from " in line or "SVO" in line:
            break
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    assert out.read_bytes() == b"earlier"
    assert sorted(os.listdir(tmp_path)) == ["big.gpkg"]


def _write_polygons(path, rings, crs="EPSG:32634", geometry="Polygon"):
    import pyogrio.raw
    import shapely
    geoms = [shapely.Polygon(r) for r in rings] if geometry == "Polygon" else [shapely.LineString(r) for r in rings]
    pyogrio.raw.write(str(path), np.array(shapely.to_wkb(geoms), dtype=object), [], [], driver="GPKG",
                      geometry_type=geometry, crs=crs)


def _demo_extent():
    with fiona.open(DEMO) as src:
        return src.bounds


def test_domain_polygon_bounds_the_kept_skeleton(tmp_path, capsys):
    """--domain (SPEC §15): with the western half of the demo as the domain, every kept vertex
    lies inside it, at least as far from its border as from the nearest contour of its level
    (its empty disc, whose radius is at least that, lies inside, up to the slack of
    domain.DOMAIN_SLACK); more edges are unbounded
    than with the default domain (the convex hull)."""
    import pyogrio.raw
    import shapely
    x0, y0, x1, y1 = _demo_extent()
    xm = 0.5 * (x0 + x1)
    ring = [(x0 - 10, y0 - 10), (xm, y0 - 10), (xm, y1 + 10), (x0 - 10, y1 + 10)]
    dom = tmp_path / "west.gpkg"
    _write_polygons(dom, [ring])
    outs = {}
    for name, extra in (("hull", []), ("west", ["--domain", str(dom)])):
        out = tmp_path / f"{name}.gpkg"
        code, err = run_cli([DEMO, "-o", str(out), "--elevation-field", "elev", "--quiet"] + extra, capsys)
        assert code == 0, err
        outs[name] = out
    poly = shapely.Polygon(ring)
    meta, _, wkb, values = pyogrio.raw.read(str(outs["west"]), layer="skeleton", columns=["bounded", "elevation"])
    bounded, elev = (values[list(meta["fields"]).index(f)] for f in ("bounded", "elevation"))
    kept = shapely.from_wkb(wkb)
    xyz, idx = shapely.get_coordinates(kept, include_z=True, return_index=True)
    assert len(xyz) > 100 and (bounded == 1).all()
    assert shapely.contains_xy(poly, xyz[:, 0], xyz[:, 1]).all()
    _, _, cwkb, (celev,) = pyogrio.raw.read(str(outs["west"]), layer="crust", columns=["elevation"])
    crust = shapely.from_wkb(cwkb)
    border = poly.exterior
    for z in np.unique(elev):
        pts = shapely.points(xyz[elev[idx] == z, :2])
        lines = shapely.union_all(crust[celev == z])
        clearance = shapely.distance(pts, lines)
        # SPEC §15 up to the stated slack: a disc through samples on the border bulges beyond
        # it by under 5 % of its radius plus half the medial sampling length (SVO / 8 = 3 m)
        assert (shapely.distance(pts, border) >= 0.95 * clearance - 3.0 - 1e-6).all()
    unbounded = {}
    for name, out in outs.items():
        _, _, _, (b,) = pyogrio.raw.read(str(out), layer="pruned", columns=["bounded"], read_geometry=False)
        unbounded[name] = int((b == 0).sum())
    assert unbounded["west"] > unbounded["hull"] > 0


@pytest.mark.parametrize("kind", ["missing", "lines", "other crs", "not a vector file"])
def test_domain_file_errors_and_reprojection(tmp_path, capsys, kind):
    x0, y0, x1, y1 = _demo_extent()
    ring = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    dom = tmp_path / "dom.gpkg"
    if kind == "lines":
        _write_polygons(dom, [ring], geometry="LineString")
    elif kind == "not a vector file":
        dom.write_bytes(b"not a geopackage\n" * 64)
    elif kind == "other crs":
        from pyproj import Transformer
        tr = Transformer.from_crs("EPSG:32634", "EPSG:4326", always_xy=True)
        _write_polygons(dom, [list(zip(*tr.transform(*np.array(ring).T)))], crs="EPSG:4326")
    out = tmp_path / "o.gpkg"
    code, err = run_cli([DEMO, "-o", str(out), "--elevation-field", "elev", "--domain", str(dom)], capsys)
    if kind == "other crs":
        assert code == 0, err
        assert "domain" in err and "reprojected" in err
    else:
        lines = [line for line in err.strip().splitlines() if line and ": read " not in line
                 and "elevation field" not in line and "CRS" not in line]
        assert code == 2 and len(lines) == 1 and "dom.gpkg" in lines[0] and "Traceback" not in err
        expected = {"missing": "no such file", "lines": "no polygon", "not a vector file": "cannot read"}
        assert expected[kind] in lines[0] and lines[0].count("dom.gpkg") == 1 and "flags=" not in lines[0]
        assert not out.exists()


def test_domain_beside_the_data_is_refused(tmp_path, capsys):
    """A domain that holds none of the contours (100 km away) would prune everything: one line."""
    x0, y0, x1, y1 = _demo_extent()
    dom = tmp_path / "far.gpkg"
    _write_polygons(dom, [[(x0 + 1e5, y0), (x1 + 1e5, y0), (x1 + 1e5, y1), (x0 + 1e5, y1)]])
    out = tmp_path / "o.gpkg"
    code, err = run_cli([DEMO, "-o", str(out), "--elevation-field", "elev", "--quiet", "--domain", str(dom)], capsys)
    assert code == 2 and "domain holds none of the contours" in err and "Traceback" not in err
    assert not out.exists()
