"""Bad and awkward input through the command line: each case of docs/input-rules.md."""
import json
import math
import os
import shutil

import fiona
import numpy as np
import pytest

from terrain_skeleton.core import InputError
from terrain_skeleton.core.cli.skeleton import main
from terrain_skeleton.core.contours import PartCollector

from paths import ROOT
from shapes import circle, skeleton

DEMO = os.path.join(ROOT, "data", "baranja_contours_10m.gpkg")


def geojson(path, features, crs="EPSG:32633"):
    doc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "id": k, "properties": props, "geometry": geom}
        for k, (geom, props) in enumerate(features)]}
    if crs:
        doc["crs"] = {"type": "name", "properties": {"name": f"urn:ogc:def:crs:{crs.replace(':', '::')}"}}
    with open(path, "w") as fh:
        json.dump(doc, fh)
    return str(path)


def ring(r=100.0, n=60, cx=0.0, cy=0.0, z=None, phase=0.0):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False) + phase
    pts = [[cx + r * math.cos(a) * (1 + 0.2 * math.sin(3 * a)), cy + r * math.sin(a)] for a in t]
    if z is not None:
        pts = [p + [z] for p in pts]
    return pts + [pts[0]]


def line(coords):
    return {"type": "LineString", "coordinates": coords}


def cli(args, capsys):
    code = main(args)
    err = capsys.readouterr().err
    return code, err


def one_error(err):
    lines = [line for line in err.strip().splitlines() if line.startswith("terrain-skeleton: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def kept_count(path):
    with fiona.open(path, layer="skeleton") as src:
        return len(src)


# --- files ----------------------------------------------------------------------------------

def test_not_a_vector_file(tmp_path, capsys):
    bad = tmp_path / "garbage.gpkg"
    bad.write_bytes(b"this is not a geopackage\n" * 100)
    code, err = cli([str(bad), "-o", str(tmp_path / "o.gpkg")], capsys)
    line = one_error(err)
    assert code == 2 and "garbage.gpkg" in line
    # the file is named once, without GDAL's open flags
    assert line.count("garbage.gpkg") == 1 and "flags=" not in line


def test_truncated_file(tmp_path, capsys):
    data = open(DEMO, "rb").read()
    cut = tmp_path / "cut.gpkg"
    cut.write_bytes(data[: len(data) // 3])
    code, err = cli([str(cut), "-o", str(tmp_path / "o.gpkg"), "--elevation-field", "elev"], capsys)
    assert code == 2 and "cut.gpkg" in one_error(err)
    assert not (tmp_path / "o.gpkg").exists()


def test_folder_without_vector_data(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    code, err = cli([str(tmp_path / "empty"), "-o", str(tmp_path / "o.gpkg")], capsys)
    assert code == 2 and "folder" in one_error(err)


def test_empty_layer(tmp_path, capsys):
    path = tmp_path / "empty.gpkg"
    with fiona.open(path, "w", driver="GPKG", layer="contours", crs="EPSG:32633",
                    schema={"geometry": "LineString", "properties": {"elev": "float"}}):
        pass
    code, err = cli([str(path), "-o", str(tmp_path / "o.gpkg"), "--elevation-field", "elev"], capsys)
    assert code == 2 and "no usable contour lines (0 features read)" in one_error(err)


def test_several_layers_need_layer_option(tmp_path, capsys):
    path = tmp_path / "two.gpkg"
    schema = {"geometry": "LineString", "properties": {"elev": "float"}}
    for name, z in (("a", 10.0), ("b", 20.0)):
        with fiona.open(path, "w", driver="GPKG", layer=name, crs="EPSG:32633", schema=schema) as dst:
            dst.write({"geometry": line(ring()), "properties": {"elev": z}})
    code, err = cli([str(path), "-o", str(tmp_path / "o.gpkg"), "--elevation-field", "elev"], capsys)
    msg = one_error(err)
    assert code == 2 and "--layer" in msg and "a" in msg and "b" in msg
    code, err = cli([str(path), "-o", str(tmp_path / "o.gpkg"), "--elevation-field", "elev", "--layer", "b"], capsys)
    assert code == 0
    with fiona.open(tmp_path / "o.gpkg", layer="crust") as src:
        assert {f.properties["elevation"] for f in src} == {20.0}


def test_output_replaced_only_when_complete(tmp_path, capsys):
    out = tmp_path / "o.gpkg"
    assert cli([DEMO, "-o", str(out), "--elevation-field", "elev", "--quiet"], capsys)[0] == 0
    first = kept_count(out)
    args = [DEMO, "-o", str(out), "--elevation-field", "elev", "--quiet", "--target-scale", "200000"]
    assert cli(args, capsys)[0] == 0
    assert kept_count(out) < first
    assert sorted(os.listdir(tmp_path)) == ["o.gpkg"]


def test_output_must_not_be_the_input(tmp_path, capsys):
    src = tmp_path / "in.gpkg"
    shutil.copy(DEMO, src)
    code, err = cli([str(src), "-o", str(src), "--elevation-field", "elev"], capsys)
    assert code == 2 and "overwrite the input" in one_error(err)


# --- elevation ------------------------------------------------------------------------------

def test_text_field(tmp_path, capsys):
    good = geojson(tmp_path / "t.geojson", [(line(ring(100)), {"h": "10.5"}), (line(ring(50)), {"h": " 20 "})])
    assert cli([good, "-o", str(tmp_path / "o.gpkg"), "--elevation-field", "h", "--quiet"], capsys)[0] == 0
    bad = geojson(tmp_path / "b.geojson", [(line(ring(100)), {"h": "10.5"}), (line(ring(50)), {"h": "high"})])
    code, err = cli([bad, "-o", str(tmp_path / "o2.gpkg"), "--elevation-field", "h"], capsys)
    msg = one_error(err)
    assert code == 2 and "'h'" in msg and "feature 1" in msg and "'high'" in msg


def test_null_elevations_are_skipped_and_counted(tmp_path, capsys):
    src = geojson(tmp_path / "n.geojson", [(line(ring(100)), {"h": 10}), (line(ring(50)), {"h": None}),
                                           (line(ring(30)), {"h": None})])
    code, err = cli([src, "-o", str(tmp_path / "o.gpkg"), "--elevation-field", "h"], capsys)
    assert code == 0 and "skipped 2 features with a NULL 'h'" in err


def test_non_finite_elevations_are_skipped():
    c = PartCollector("mem", "lines", "h")
    c.add(0, [(np.array(ring(100)), False)], 10.0)
    c.add(1, [(np.array(ring(50)), False)], float("nan"))
    c.add(2, [(np.array(ring(30)), False)], float("inf"))
    out = c.finish()
    assert out.n_parts == 1 and c.skipped["features with a non-finite 'h'"] == 2


def test_all_elevations_null_is_refused(tmp_path, capsys):
    src = geojson(tmp_path / "n.geojson", [(line(ring(100)), {"h": None})])
    code, err = cli([src, "-o", str(tmp_path / "o.gpkg"), "--elevation-field", "h"], capsys)
    assert code == 2 and "no usable contour lines" in one_error(err)


def test_z_varying_along_a_line_names_the_feature(tmp_path, capsys):
    pts = ring(100, z=10.0)
    pts[5][2] = 12.0
    src = geojson(tmp_path / "z.geojson", [(line(ring(50, z=10.0)), {}), (line(pts), {})])
    code, err = cli([src, "-o", str(tmp_path / "o.gpkg")], capsys)
    msg = one_error(err)
    assert code == 2 and "feature 1" in msg and "Z varies" in msg


def test_elevation_from_z(tmp_path, capsys):
    src = geojson(tmp_path / "z.geojson", [(line(ring(100, z=10.0)), {}), (line(ring(50, z=20.0)), {})])
    out = tmp_path / "o.gpkg"
    assert cli([src, "-o", str(out), "--quiet"], capsys)[0] == 0
    with fiona.open(out, layer="arcs") as a:
        assert {(f.properties["z_upper"], f.properties["z_lower"]) for f in a} == {(20.0, 10.0)}


def test_one_level_only_gives_a_skeleton_and_no_arcs(tmp_path, capsys):
    src = geojson(tmp_path / "one.geojson", [(line(ring(100)), {"h": 5}), (line(ring(50)), {"h": 5})])
    out = tmp_path / "o.gpkg"
    assert cli([src, "-o", str(out), "--elevation-field", "h", "--quiet", "--spheres"], capsys)[0] == 0
    assert kept_count(out) > 0
    with fiona.open(out, layer="arcs") as a, fiona.open(out, layer="spheres") as s:
        assert len(a) == 0 and len(s) == 0


# --- geometry -------------------------------------------------------------------------------

def test_non_finite_coordinates_name_the_feature(tmp_path, capsys):
    path = tmp_path / "nan.gpkg"
    pts = ring(100)
    pts[3] = [float("nan"), 5.0]
    with fiona.open(path, "w", driver="GPKG", layer="c", crs="EPSG:32633",
                    schema={"geometry": "LineString", "properties": {"elev": "float"}}) as dst:
        dst.write({"geometry": line(ring(50)), "properties": {"elev": 1.0}})
        dst.write({"geometry": line(pts), "properties": {"elev": 2.0}})
    code, err = cli([str(path), "-o", str(tmp_path / "o.gpkg"), "--elevation-field", "elev"], capsys)
    assert code == 2 and "feature 2 has non-finite coordinates" in one_error(err)


def test_empty_single_vertex_zero_length_and_points_are_skipped(tmp_path, capsys):
    feats = [(line(ring(100)), {"h": 1}),
             (None, {"h": 1}),
             (line([[5.0, 5.0]]), {"h": 1}),
             (line([[5.0, 5.0], [5.0, 5.0]]), {"h": 1}),
             ({"type": "Point", "coordinates": [1.0, 2.0]}, {"h": 1}),
             (line(ring(40)), {"h": 2})]
    src = geojson(tmp_path / "m.geojson", feats)
    code, err = cli([src, "-o", str(tmp_path / "o.gpkg"), "--elevation-field", "h"], capsys)
    assert code == 0, err
    assert "skipped 1 features with no geometry" in err
    assert "skipped 1 point features in a line layer" in err
    assert "skipped 2 zero-length lines" in err or (
        "skipped 1 points in a line layer" in err and "skipped 1 zero-length lines" in err)


def test_duplicate_features_and_vertices_change_nothing(tmp_path, capsys):
    base = [(line(ring(100)), {"h": 1}), (line(ring(60, phase=0.03)), {"h": 2})]
    pts = ring(100)
    doubled = pts[:10] + [pts[9], pts[9]] + pts[10:]
    dup = [(line(doubled), {"h": 1}), (line(ring(100)), {"h": 1}), (line(ring(60, phase=0.03)), {"h": 2})]
    a, b = tmp_path / "a.gpkg", tmp_path / "b.gpkg"
    for name, feats, out in (("a", base, a), ("b", dup, b)):
        assert cli([geojson(tmp_path / f"{name}.geojson", feats), "-o", str(out), "--elevation-field", "h", "--quiet"],
                   capsys)[0] == 0
    for layer in ("skeleton", "pruned", "arcs"):
        with fiona.open(a, layer=layer) as fa, fiona.open(b, layer=layer) as fb:
            la = sorted(round(f.properties.get("length", 0) or f.properties.get("length_2d", 0), 6) for f in fa)
            lb = sorted(round(f.properties.get("length", 0) or f.properties.get("length_2d", 0), 6) for f in fb)
            assert la == lb, layer


def _no_crossings(res, parts_xy):
    import shapely
    contours = [shapely.LineString(p) for p in parts_xy]
    tree = shapely.STRtree(contours)
    n = 0
    for lay in res.layers:
        for br in (lay.kept, lay.pruned):
            for k in range(len(br)):
                g = shapely.LineString(br.coords[br.offsets[k]:br.offsets[k + 1]] + res.origin)
                n += len(tree.query(g, predicate="intersects"))
    return n


@pytest.mark.parametrize("case", ["figure8", "crossing", "touching", "spike"])
def test_awkward_lines_of_one_level(case):
    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    if case == "figure8":                     # a self-intersecting ring
        parts = [(np.column_stack([100 * np.sin(t), 60 * np.sin(2 * t)]), True, 0.0)]
    elif case == "crossing":                   # two lines of one level crossing
        parts = [(np.column_stack([np.linspace(-100, 100, 40), np.zeros(40)]), False, 0.0),
                 (np.column_stack([np.linspace(-50, 50, 37) * 0.3, np.linspace(-100, 100, 37)]), False, 0.0)]
    elif case == "touching":                   # a saddle: a vertex of one ring on the other's segment
        a = np.array([[0, 0], [100, 0], [100, 100], [0, 100]], float)
        b = np.array([[100, 50], [150, 0], [200, 50], [150, 100]], float)
        parts = [(a, True, 0.0), (b, True, 0.0)]
    else:                                      # a ring with a needle-thin spike
        r = np.where(np.abs(t - np.pi) < 0.02, 300.0, 100.0)
        parts = [(np.column_stack([r * np.cos(t), r * np.sin(t)]), True, 0.0)]
    res = skeleton(parts, threshold=0.0)
    lay = res.layers[0]
    assert lay.report.rounds < 64
    if case == "touching":
        assert lay.report.touch_insertions >= 1
    assert len(lay.kept) + len(lay.pruned) > 0
    closed_parts = [np.vstack([p[0], p[0][:1]]) if p[1] else p[0] for p in parts]
    if case != "figure8" and case != "crossing":
        assert _no_crossings(res, closed_parts) == 0
    else:
        # crossing lines are split where they meet; the skeleton crosses no contour segment
        import shapely
        contours = shapely.union_all([shapely.LineString(p) for p in closed_parts])
        assert _no_crossings(res, [np.asarray(g.coords) for g in getattr(contours, "geoms", [contours])]) == 0


@pytest.mark.parametrize("gap", [0.0, 2e-5])
def test_a_ring_pinched_at_one_point_keeps_its_geometry(gap):
    """An hourglass ring that touches itself at the origin, once exactly and once with its two
    passes 2e-5 apart (closer than any piece can be split, further than the merge tolerance),
    sparsely digitized so that medial sampling (SPEC §14) refines every side. The refined
    contour is the same curve: no skeleton edge crosses it. The pinched sample belongs twice to
    the ring; new samples once took the potential of its other pass and made the ring jump."""
    ring = np.array([[0, 0], [100, 100], [200, 0], [100, -100], [0, -gap],
                     [-100, -100], [-200, 0], [-100, 100]], float)
    res = skeleton([(ring, True, 0.0)], threshold=0.0)
    lay = res.layers[0]
    assert lay.report.medial_samples > 0
    assert len(lay.kept) > 0
    assert _no_crossings(res, [np.vstack([ring, ring[:1]])]) == 0


def test_polygons_with_holes_and_multilines(tmp_path, capsys):
    outer = ring(100)
    hole = ring(40)[::-1]
    feats = [({"type": "Polygon", "coordinates": [outer, hole]}, {"h": 10}),
             ({"type": "MultiLineString", "coordinates": [ring(20, cx=300), ring(10, cx=300)]}, {"h": 10})]
    out = tmp_path / "o.gpkg"
    assert cli([geojson(tmp_path / "p.geojson", feats), "-o", str(out), "--elevation-field", "h", "--quiet"],
               capsys)[0] == 0
    with fiona.open(out, layer="crust") as src:
        crust = list(src)
    assert len(crust) == 4 and all(f.properties["closed"] for f in crust)
    assert sorted(f.properties["contour_id"] for f in crust) == [0, 0, 1, 1]
    with fiona.open(out, layer="skeleton") as src:
        assert "background" in {f.properties["class"] for f in src}


def test_contour_rings_as_polygons_of_several_levels_are_read(tmp_path, capsys):
    """Closed contours given as polygons (one per ring, nested, at 10, 20, 30 m) share no vertex
    between levels: read as contours (only bands, whose outlines share, are refused)."""
    feats = [({"type": "Polygon", "coordinates": [ring(r)]}, {"h": h}) for r, h in ((300, 10), (200, 20), (100, 30))]
    out = tmp_path / "o.gpkg"
    code, err = cli([geojson(tmp_path / "p.geojson", feats), "-o", str(out), "--elevation-field", "h"], capsys)
    assert code == 0, err
    with fiona.open(out, layer="crust") as src:
        assert sorted(f.properties["elevation"] for f in src) == [10, 20, 30]


def test_shift_by_ten_million_gives_the_same_result():
    rng = np.random.default_rng(4)
    parts = []
    for z, r in ((0.0, 300.0), (10.0, 200.0), (20.0, 90.0)):
        xy = circle(150, r, (0, 0), rng, noise=0.03)
        parts.append((np.round(xy * 64) / 64, True, z))   # on a 1/64 grid: exact under the shift
    a = skeleton(parts)
    shifted = [(p[0] + [1e7, 1e7], p[1], p[2]) for p in parts]
    b = skeleton(shifted)
    assert np.array_equal(b.origin - a.origin, [1e7, 1e7])
    for la, lb in zip(a.layers, b.layers):
        for x, y in ((la.kept, lb.kept), (la.pruned, lb.pruned)):
            assert np.array_equal(x.coords, y.coords) and np.array_equal(x.residual_min, y.residual_min)
    assert len(a.spheres.radius) > 0
    assert np.array_equal(a.arcs.upper, b.arcs.upper) and np.array_equal(a.spheres.radius, b.spheres.radius)


@pytest.mark.parametrize("scale,centre", [(1e-3, (0.0, 0.0)), (1e-3, (512.0, 256.0)), (5e4, (0.0, 0.0))])
def test_tiny_and_huge_rings(scale, centre):
    rng = np.random.default_rng(9)
    xy = np.asarray(centre) + scale * np.column_stack(
        [np.cos(t := np.sort(rng.uniform(0, 2 * np.pi, 200))) * 2, np.sin(t)])
    res = skeleton([(xy, True, 0.0)], threshold=0.0)
    kept = res.layers[0].kept
    local = kept.coords + res.origin - centre
    c = (4 - 1) / 2 * scale                  # ellipse a = 2s, b = s: axis ends at ±1.5 s
    assert np.abs(local[:, 1]).max() < 0.02 * scale and np.abs(local[:, 0]).max() <= c * 1.001


# --- points mode ----------------------------------------------------------------------------

def test_malformed_xyz_line_number(tmp_path, capsys):
    p = tmp_path / "bad.xyz"
    p.write_text("# x y z\n0 0 1\n1 0 1\n\n1 1 abc\n")
    code, err = cli([str(p), "-o", str(tmp_path / "o.gpkg")], capsys)
    assert code == 2 and "line 5" in one_error(err)
    p.write_text("0 0 1\n1 0\n")
    code, err = cli([str(p), "-o", str(tmp_path / "o.gpkg")], capsys)
    assert code == 2 and "line 2" in one_error(err)


def test_small_and_collinear_levels_warn(tmp_path, capsys):
    rows = [f"{100 * math.cos(a):.3f} {100 * math.sin(a):.3f} 10" for a in np.linspace(0, 6.2, 50)]
    rows += ["0 0 20", "1 1 20"]                              # two points: too few
    rows += [f"{x} {2 * x} 30" for x in range(10)]            # collinear
    p = tmp_path / "pts.xyz"
    p.write_text("\n".join(rows) + "\n")
    code, err = cli([str(p), "-o", str(tmp_path / "o.gpkg")], capsys)
    assert code == 0, err
    assert "level 20 has no skeleton: fewer than three distinct samples" in err
    assert "level 30 has no skeleton: the samples are collinear" in err
    with fiona.open(tmp_path / "o.gpkg", layer="crust") as src:
        assert {f.properties["elevation"] for f in src} == {10.0}


def test_input_error_is_a_value_error():
    assert issubclass(InputError, ValueError)


def test_feet_crs_converts_the_smallest_visible_object(tmp_path, capsys):
    """The same contours in metres (UTM) and in US survey feet give the same pruning."""
    ft = 1200.0 / 3937.0                                     # metres per US survey foot
    rings = [ring(100, 90), ring(60, 70, phase=0.02), ring(25, 50, cx=150)]
    def feats(scale):
        return [(line([[x * scale, y * scale] for x, y in r]), {"h": 10.0 * k}) for k, r in enumerate(rings)]
    m_out, f_out = tmp_path / "m.gpkg", tmp_path / "f.gpkg"
    assert cli([geojson(tmp_path / "m.geojson", feats(1.0), crs="EPSG:32618"), "-o", str(m_out),
                "--elevation-field", "h", "--target-scale", "20000", "--quiet"], capsys)[0] == 0
    code, err = cli([geojson(tmp_path / "f.geojson", feats(1.0 / ft), crs="EPSG:2263"), "-o", str(f_out),
                     "--elevation-field", "h", "--target-scale", "20000"], capsys)
    assert code == 0 and "US survey foot" in err
    for layer in ("skeleton", "pruned"):
        with fiona.open(m_out, layer=layer) as a, fiona.open(f_out, layer=layer) as b:
            assert len(a) == len(b) > 0, layer
            assert np.allclose(sorted(f.properties["length"] for f in a),
                               sorted(f.properties["length"] * ft for f in b), rtol=1e-6)


def test_levels_equal_up_to_float_rounding_are_one_level():
    from terrain_skeleton.core.levels import group_levels
    z = np.array([400.5, np.float32(400.5) + 1e-6, 400.50000001, 420.5, 10.0])
    levels, of = group_levels(z)
    assert levels.tolist() == [10.0, 400.5, 420.5] and of.tolist() == [1, 1, 1, 2, 0]


@pytest.mark.parametrize("closed_whole", [True, False])
def test_contour_split_into_pieces_is_joined(closed_whole):
    """A contour cut into several features (map tiles), pieces in any order and direction,
    gives the skeleton of the whole line."""
    rng = np.random.default_rng(2)
    t = np.linspace(0, 2 * np.pi, 150, endpoint=not closed_whole)
    if not closed_whole:
        t = t[:120]
    xy = np.column_stack([200 * np.cos(t) * (1 + 0.25 * np.sin(3 * t)), 120 * np.sin(t)])
    other = np.column_stack([40 * np.cos(t[:100]) + 20, 30 * np.sin(t[:100])])
    whole = skeleton([(xy, closed_whole, 0.0, 1), (other, False, 0.0, 2)])
    if closed_whole:
        xy = np.vstack([xy, xy[:1]])             # the pieces cover the closing segment too
    cuts = [0, 37, 80, 111, len(xy) - 1]
    pieces = [xy[a:b + 1] for a, b in zip(cuts[:-1], cuts[1:])]
    pieces = [p[::-1] if rng.random() < 0.5 else p for p in pieces]
    order = [2, 0, 3, 1]
    split = skeleton([(pieces[i], False, 0.0, 10 + i) for i in order] + [(other, False, 0.0, 2)])
    lw, ls = whole.layers[0], split.layers[0]
    assert ls.report.joined_pieces == 3
    assert np.array_equal(np.sort(ls.crust_closed), np.sort(lw.crust_closed))
    for a, b in ((lw.kept, ls.kept), (lw.pruned, ls.pruned)):
        assert len(a) == len(b)
        assert np.allclose(np.sort(a.length), np.sort(b.length))
        assert np.array_equal(np.sort(a.cls), np.sort(b.cls))


def test_projected_coordinates_in_a_crs_less_geojson(tmp_path, capsys):
    """GeoJSON without a "crs" member reads as WGS 84; metres in it are taken as metres."""
    feats = [(line([[x + 500000.0, y + 4.2e6] for x, y in ring(100)]), {"h": 1}),
             (line([[x + 500000.0, y + 4.2e6] for x, y in ring(50)]), {"h": 2})]
    out = tmp_path / "o.gpkg"
    code, err = cli([geojson(tmp_path / "m.geojson", feats, crs=None), "-o", str(out), "--elevation-field", "h"],
                    capsys)
    assert code == 0 and "not degrees" in err
    with fiona.open(out, layer="skeleton") as src:
        assert len(src) > 0
        x = next(iter(src)).geometry.coordinates[0][0]
        assert 499000 < x < 501000


def test_unreadable_file(tmp_path, capsys, monkeypatch):
    # as root every file is readable, so the permission check is made to answer no
    src = tmp_path / "locked.gpkg"
    shutil.copy(DEMO, src)
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if str(p) == str(src) else real(p, mode))
    code, err = cli([str(src), "-o", str(tmp_path / "o.gpkg"), "--elevation-field", "elev"], capsys)
    assert code == 2 and "permission denied" in one_error(err)


def test_output_path_is_a_folder(tmp_path, capsys):
    target = tmp_path / "taken.gpkg"
    target.mkdir()
    code, err = cli([DEMO, "-o", str(target), "--elevation-field", "elev", "--quiet"], capsys)
    assert code == 2 and "no output written" in one_error(err)
    assert target.is_dir() and sorted(os.listdir(tmp_path)) == ["taken.gpkg"]


def test_unexpected_failure_is_one_line(tmp_path, capsys, monkeypatch):
    import terrain_skeleton.core.skeleton.run as engine

    def broken(*a, **k):
        raise RuntimeError("boom\nsecond line")
    monkeypatch.setattr(engine, "run_skeleton", broken)
    code, err = cli([DEMO, "-o", str(tmp_path / "o.gpkg"), "--elevation-field", "elev"], capsys)
    assert code == 1 and "internal error (RuntimeError: boom)" in one_error(err)
    assert not (tmp_path / "o.gpkg").exists()
