"""Structure lines on real contours (SPEC §18): no line crosses a contour, every line's Z runs
one way, no two lines cross (a valley and a ridge, or two of one network), and a valley network
that is one on the ground is one."""
import numpy as np
import pytest

from terrain_skeleton.core.geometry import crosses_segments
from terrain_skeleton.core.structure.crossings import proper_crossings


def read_lines(path, layer):
    import pyogrio.raw
    import shapely
    meta, _, wkb, values = pyogrio.raw.read(path, layer=layer)
    fields = dict(zip(meta["fields"], values))
    return [shapely.get_coordinates(g, include_z=True) for g in shapely.from_wkb(wkb)], fields


def segments(lines):
    return (np.concatenate([f[:-1] for f in lines]), np.concatenate([f[1:] for f in lines]))


#: dense contours where lines drawn over the same ground meet (contour vertices both pass,
#: tributaries stepping across their receiver): the Baranja DEM in UTM 34N at 10 m, contoured
#: every 2 m, a 1.5 km x 1.6 km window (EPSG:32634)
BARANJA_2M_WINDOW = (319500.0, 5074000.0, 321000.0, 5075600.0)


@pytest.fixture(scope="module")
def baranja_2m(tmp_path_factory):
    """The command line's output on a window of the Baranja DEM warped to UTM 34N at 10 m
    (bilinear) and contoured every 2 m (offset 0.5) by GDAL, as a user would with gdalwarp
    and gdal_contour."""
    from paths import shared_file
    dem = shared_file("dem", "baranja_dem.tif")
    gdal = pytest.importorskip("osgeo.gdal", reason="the DEM is contoured by GDAL's Python bindings")
    from osgeo import ogr, osr

    from terrain_skeleton.core.cli.skeleton import main
    gdal.UseExceptions()
    grid = gdal.Warp("", dem, format="MEM", dstSRS="EPSG:32634", xRes=10, yRes=10, resampleAlg="bilinear",
                     outputBounds=BARANJA_2M_WINDOW)
    folder = tmp_path_factory.mktemp("baranja_2m")
    src, out = str(folder / "contours.gpkg"), str(folder / "out.gpkg")
    vec = ogr.GetDriverByName("GPKG").CreateDataSource(src)
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(32634)
    lay = vec.CreateLayer("contours", srs, ogr.wkbLineString)
    lay.CreateField(ogr.FieldDefn("id", ogr.OFTInteger))
    lay.CreateField(ogr.FieldDefn("ELEV", ogr.OFTReal))
    band = grid.GetRasterBand(1)
    nodata = band.GetNoDataValue()
    gdal.ContourGenerate(band, 2.0, 0.5, [], int(nodata is not None), nodata or 0.0, lay, 0, 1)
    del lay, vec
    assert main([src, "-o", out, "--quiet", "--elevation-field", "ELEV"]) == 0
    return out


@pytest.fixture(scope="module", params=[("contours", "olinda_5m_3d.gpkg", None),
                                        ("contours", "baranja_utm34_5m.shp", "elev"), "baranja-2m"],
                ids=["olinda", "baranja", "baranja-2m"])
def run(request, skeleton_run):
    """The command line's output (the run test_real_data reads too; the 2 m Baranja window
    made here)."""
    if request.param == "baranja-2m":
        return request.getfixturevalue("baranja_2m")
    *parts, field = request.param
    return skeleton_run(parts, ["--elevation-field", field] if field else [])


def test_no_structure_line_crosses_a_contour(run):
    crust, _ = read_lines(run, "crust")
    ca, cb = segments(crust)
    cz = np.concatenate([np.full(len(c) - 1, c[0, 2]) for c in crust])
    for layer in ("valleys", "ridges"):
        lines, _ = read_lines(run, layer)
        assert len(lines) > 20
        a, b = segments(lines)
        lo, hi = np.minimum(a[:, 2], b[:, 2]), np.maximum(a[:, 2], b[:, 2])
        # a step meets a contour only at a height between its ends' (where it crosses that
        # level); with Z monotone along each line, it crosses each level at most once
        for z in np.unique(cz):
            off = np.flatnonzero((hi < z - 1e-6) | (lo > z + 1e-6))
            on = cz == z
            assert not crosses_segments(a[off, :2], b[off, :2], ca[on, :2], cb[on, :2]).any(), (layer, z)
        falling = layer == "valleys"
        for f in lines:
            dz = np.diff(f[:, 2])
            assert (dz <= 1e-9).all() if falling else (dz >= -1e-9).all()


def test_no_valley_crosses_a_ridge(run):
    va, vb = segments(read_lines(run, "valleys")[0])
    ra, rb = segments(read_lines(run, "ridges")[0])
    i, _ = proper_crossings(va[:, :2], vb[:, :2], ra[:, :2], rb[:, :2])
    assert len(i) == 0


def test_no_two_structure_lines_cross(run):
    """No valley crosses a ridge, nor two lines of one network one another: every pair meets
    at most where one of them ends (shapely: their interiors never meet, at a point or along
    a length)."""
    import pyogrio.raw
    import shapely

    def geoms(layer):
        return shapely.force_2d(shapely.from_wkb(pyogrio.raw.read(run, layer=layer)[2]))
    valleys, ridges = geoms("valleys"), geoms("ridges")
    for name, a, b in (("valley x ridge", valleys, ridges), ("valley x valley", valleys, valleys),
                       ("ridge x ridge", ridges, ridges)):
        i, j = shapely.STRtree(b).query(a, predicate="intersects")
        meet = shapely.relate_pattern(a[i], b[j], "T********") & ((a is not b) | (i != j))
        assert not meet.any(), (name, list(zip(i[meet], j[meet]))[:5])


def test_network_fields_consistent(run):
    for layer in ("valleys", "ridges"):
        lines, f = read_lines(run, layer)
        n = len(lines)
        assert (f["line_id"] == np.arange(n)).all()
        raw = np.asarray(f["to_line"], dtype=float)           # (NULL reads as NaN)
        to = np.where(np.isnan(raw), -1, raw).astype(np.int64)
        assert ((to == -1) | ((to >= 0) & (to < n))).all()
        # a valley flows into one that starts where it ends, a ridge into one it shares an
        # end with (SPEC §18, network.next_piece), of an order at least its own
        has = np.flatnonzero(to >= 0)
        if layer == "valleys":
            assert np.allclose([lines[k][-1, :2] for k in has], [lines[t][0, :2] for t in to[has]])
        else:
            for k, t in zip(has, to[has]):
                own, its = lines[k][[0, -1], :2], lines[t][[0, -1], :2]
                assert np.isclose(own[:, None], its[None]).all(axis=2).any(), k
        assert (f["order"][to[has]] >= f["order"][has]).all()
        assert np.allclose(f["z_top"], [f_[:, 2].max() for f_ in lines])
        assert np.allclose(f["z_bottom"], [f_[:, 2].min() for f_ in lines])
        assert (f["levels"] >= 0).all() and (f["area"] > 0).all()


def test_ridges_below_a_gap_climb_on(baranja_2m, tmp_path, monkeypatch):
    """On the dense contours, where valleys cut ridges, parts below a ridge's gap climb on to
    a higher ridge (:func:`~terrain_skeleton.core.structure.flowon.ridges_flow_on`): fewer
    ridges flow into nothing than in the same run without that step, and the valleys are the
    same."""
    import os

    from terrain_skeleton.core.cli.skeleton import main
    from terrain_skeleton.core.structure import builder
    monkeypatch.setattr(builder, "ridges_flow_on", lambda ridges, *args: ridges)
    out = str(tmp_path / "without.gpkg")
    src = os.path.join(os.path.dirname(baranja_2m), "contours.gpkg")
    assert main([src, "-o", out, "--quiet", "--elevation-field", "ELEV"]) == 0

    def roots(path, layer):
        lines, f = read_lines(path, layer)
        return int(np.isnan(np.asarray(f["to_line"], dtype=float)).sum()), lines
    (with_, lines), (without, lines_without) = roots(baranja_2m, "ridges"), roots(out, "ridges")
    assert with_ < without
    # each part that climbed on gained a step, the ridges' vertices one more each (and the
    # receivers split at the joins one more each)
    assert sum(map(len, lines)) > sum(map(len, lines_without))
    valleys, valleys_without = read_lines(baranja_2m, "valleys")[0], read_lines(out, "valleys")[0]
    assert len(valleys) == len(valleys_without)
    assert all(np.array_equal(a, b) for a, b in zip(valleys, valleys_without))


def test_ridges_over_short_flats_of_dense_contours_stay_whole(baranja_2m, tmp_path, monkeypatch):
    """On the dense contours a ridge leaves the contours' reach (a few spacings) over terraces
    for a few times the side of the square at which a line begins; the ridges are cut over a
    flat only from twice that side (:data:`~terrain_skeleton.core.structure.plains.CROSSING_SPACINGS`),
    so fewer ridges end in nothing and the ridges' pieces joined by shared ends are fewer than
    with the cut at the side itself, and the valleys are the same."""
    import functools
    import os

    from test_structure import components

    from terrain_skeleton.core.cli.skeleton import main
    from terrain_skeleton.core.structure import builder, plains
    assert plains.CROSSING_SPACINGS == 2 * builder.MIN_AREA_SPACINGS
    monkeypatch.setattr(builder, "across_flats",
                        functools.partial(plains.across_flats, crossing=builder.MIN_AREA_SPACINGS))
    out = str(tmp_path / "side.gpkg")
    src = os.path.join(os.path.dirname(baranja_2m), "contours.gpkg")
    assert main([src, "-o", out, "--quiet", "--elevation-field", "ELEV"]) == 0

    def roots(path):
        lines, f = read_lines(path, "ridges")
        return int(np.isnan(np.asarray(f["to_line"], dtype=float)).sum()), components(lines)
    (roots_now, pieces_now), (roots_side, pieces_side) = roots(baranja_2m), roots(out)
    assert roots_now < roots_side and pieces_now < pieces_side
    valleys, valleys_side = read_lines(baranja_2m, "valleys")[0], read_lines(out, "valleys")[0]
    assert len(valleys) == len(valleys_side)
    assert all(np.array_equal(a, b) for a, b in zip(valleys, valleys_side))
