"""The engine on the shared real contour sets: topology, heights, arcs, points-mode crust."""

import os

import fiona
import numpy as np
import pytest
import shapely
from scipy.spatial import cKDTree

from terrain_skeleton.core import Params, build_layers, io
from terrain_skeleton.core.skeleton.run import compute_skeleton
from terrain_skeleton.core.source import ContoursSource

from paths import large, shared_file

SETS = {
    "jacksboro": (("contours", "jacksboro_utm17_20m.gpkg"), ["--elevation-field", "ELEV"]),
    "olinda3d": (("contours", "olinda_5m_3d.gpkg"), []),
    "baranja": (("contours", "baranja_utm34_5m.shp"), ["--elevation-field", "elev"]),
    "westphila": (("realworld", "westphila", "contours.shp"), ["--elevation-field", "elevation"]),
    "nepal": (("realworld", "nepal", "contour.shp"), ["--elevation-field", "ELEV"]),
}


def read_layer(path, name):
    """(shapely geometries, {field: numpy array}) of one layer, read with pyogrio."""
    import pyogrio.raw
    meta, _, wkb, values = pyogrio.raw.read(path, layer=name)
    fields = {f: np.asarray(v) for f, v in zip(meta["fields"], values)}
    return shapely.from_wkb(wkb), fields


def coords_of(geoms):
    """(v, 3) vertices of geometries and the geometry index of each."""
    xyz, idx = shapely.get_coordinates(geoms, include_z=True, return_index=True)
    return xyz, idx


@pytest.fixture(scope="module", params=[pytest.param(name, marks=pytest.mark.slow) if large(SETS[name][0]) else name
                                        for name in sorted(SETS)])
def output(request, skeleton_run):
    parts, args = SETS[request.param]
    return request.param, skeleton_run(parts, args)


def test_output_layers_and_fields(output):
    _, out = output
    assert sorted(fiona.listlayers(out)) == ["arcs", "crust", "nodes", "pruned", "ridges", "skeleton", "spheres",
                                             "valleys"]
    branch = {"elevation", "class", "residual_min", "residual_max", "length", "contour_id", "layer",
              "branch_id", "from_node", "to_node", "landform", "bounded"}
    expect = {
        "skeleton": (branch, "3D LineString"),
        "pruned": (branch, "3D LineString"),
        "arcs": ({"z_upper", "z_lower", "length_2d", "length_3d", "upper_branch", "lower_branch",
                  "upper_node", "lower_node"}, "3D LineString"),
        "crust": ({"elevation", "closed", "contour_id"}, "3D LineString"),
        "spheres": ({"radius", "layer"}, "3D Point"),
        "nodes": ({"node_id", "kind", "elevation", "layer", "degree"}, "3D Point"),
        "valleys": ({"line_id", "to_line", "order", "area", "z_top", "z_bottom", "length_3d", "levels"},
                    "3D LineString"),
        "ridges": ({"line_id", "to_line", "order", "area", "z_top", "z_bottom", "length_3d", "levels"},
                   "3D LineString"),
    }
    for name, (fields, gtype) in expect.items():
        with fiona.open(out, layer=name) as src:
            assert set(src.schema["properties"]) == fields
            assert src.schema["geometry"] == gtype
            assert src.crs is not None and src.crs.to_epsg() is not None
    with fiona.open(out, layer="skeleton") as src:
        assert len(src) > 0


def test_no_skeleton_edge_crosses_a_contour(output):
    _, out = output
    crust, cf = read_layer(out, "crust")
    crossings = checked = 0
    for name in ("skeleton", "pruned"):
        geoms, f = read_layer(out, name)
        # unbounded edges (SPEC §15, pruned with bounded = 0) depend on what lies beyond the
        # data: beside hull slivers their far circumcentres make straight edges across the map
        keep = f["bounded"] == 1
        geoms, f = geoms[keep], {k: v[keep] for k, v in f.items()}
        for z in np.unique(f["elevation"]):
            tree = shapely.STRtree(crust[cf["elevation"] == z])
            skel = geoms[f["elevation"] == z]
            crossings += tree.query(skel, predicate="intersects").shape[1]
            checked += len(skel)
    assert checked > 0
    assert crossings == 0


def test_every_branch_at_its_level(output):
    _, out = output
    _, cf = read_layer(out, "crust")
    levels = np.unique(cf["elevation"])
    for name in ("skeleton", "pruned", "crust"):
        geoms, f = read_layer(out, name)
        assert np.isin(f["elevation"], levels).all()
        xyz, idx = coords_of(geoms)
        assert np.array_equal(xyz[:, 2], f["elevation"][idx])


def test_arcs_join_consecutive_levels_at_kept_vertices(output):
    _, out = output
    _, cf = read_layer(out, "crust")
    levels = np.unique(cf["elevation"])
    below = dict(zip(levels[1:], levels[:-1]))
    skel, sf = read_layer(out, "skeleton")
    sxyz, sidx = coords_of(skel)
    # collapsed points and summits / pits off the kept branches are nodes that take part in arcs
    nodes, nf = read_layer(out, "nodes")
    nxyz, _ = coords_of(nodes)
    sxyz = np.concatenate([sxyz, nxyz])
    sf = {"elevation": np.concatenate([sf["elevation"], nf["elevation"]])}
    sidx = np.concatenate([sidx, len(skel) + np.arange(len(nodes))])
    trees = {z: cKDTree(sxyz[sf["elevation"][sidx] == z, :2]) for z in np.unique(sf["elevation"])}
    arcs, af = read_layer(out, "arcs")
    assert len(arcs) > 0
    axyz, _ = coords_of(arcs)
    up, lo = axyz[0::2], axyz[1::2]
    zu, zl = af["z_upper"], af["z_lower"]
    assert np.array_equal(up[:, 2], zu) and np.array_equal(lo[:, 2], zl)
    assert all(below[a] == b for a, b in zip(zu, zl))
    for z in np.unique(zu):
        sel = zu == z
        d_up, _ = trees[z].query(up[sel, :2])
        d_lo, _ = trees[below[z]].query(lo[sel, :2])
        assert d_up.max() < 1e-6 and d_lo.max() < 1e-6
        # at most one arc per kept vertex of the upper level ...
        level_verts = sxyz[sf["elevation"][sidx] == z, :2]
        assert sel.sum() <= len(np.unique(np.round(level_verts, 6), axis=0))
        # ... never shorter than to the nearest kept vertex below (SPEC §15 may pick a farther one)
        d_best, _ = trees[below[z]].query(up[sel, :2])
        assert (np.hypot(*(up[sel, :2] - lo[sel, :2]).T) >= d_best - 1e-6).all()
    assert np.allclose(af["length_3d"], np.hypot(af["length_2d"], zu - zl))
    assert np.allclose(af["length_2d"], np.hypot(*(up[:, :2] - lo[:, :2]).T))


def _segment_keys(xy_list, closed_list, decimals=3):
    keys = set()
    for xy, closed in zip(xy_list, closed_list):
        r = np.round(xy, decimals)
        pairs = np.concatenate([r[:-1], r[1:]], axis=1)
        if closed and not np.array_equal(r[0], r[-1]):
            pairs = np.vstack([pairs, np.concatenate([r[-1], r[0]])])
        for a0, a1, b0, b1 in pairs.tolist():
            if (a0, a1) != (b0, b1):
                keys.add(min((a0, a1), (b0, b1)) + max((a0, a1), (b0, b1)))
    return keys


@pytest.mark.parametrize("points,lines,kw,floor", [
    (("contours", "olinda_5m_points.xyz"), ("contours", "olinda_5m_3d.gpkg"), {}, (0.88, 0.94)),
    pytest.param(("contours", "jacksboro_utm17_20m.gpkg"), ("contours", "jacksboro_utm17_20m.gpkg"),
                 {"elevation_field": "ELEV"}, (0.98, 0.99), marks=pytest.mark.slow),
])
def test_points_mode_recovers_the_contours(points, lines, kw, floor, capsys):
    truth_c = io.read_contours(shared_file(*lines), log=lambda m: None, **kw)
    truth = _segment_keys([truth_c.xy[a:b] for a, b in zip(truth_c.offsets[:-1], truth_c.offsets[1:])],
                          truth_c.closed)
    c = io.read_contours(shared_file(*points), mode="points", log=lambda m: None, **kw)
    layers, origin = build_layers(c.xy, c.offsets, c.closed, c.elevation, c.contour_id, c.part_index)
    res = compute_skeleton(ContoursSource.from_layers(layers, origin), Params(mode="points"))
    xy_list, closed_list = [], []
    for lay in res.layers:
        cc = lay.crust_coords + origin
        for k in range(len(lay.crust_closed)):
            xy_list.append(cc[lay.crust_offsets[k]:lay.crust_offsets[k + 1]])
            closed_list.append(False)          # closed chains already repeat their first vertex
    got = _segment_keys(xy_list, closed_list)
    tp = len(truth & got)
    recall, precision = tp / len(truth), tp / len(got)
    with capsys.disabled():
        print(f"\npoints mode {points[-1]}: {len(truth)} contour segments, {len(got)} crust edges, "
              f"recall {recall:.4f}, precision {precision:.4f}")
    assert recall >= floor[0] and precision >= floor[1]


def test_arcs_cross_no_contour_of_their_levels(output):
    """SPEC §15, checked with shapely: an arc meets no contour of its upper or lower level
    except at its own end points (which lie on the skeleton, off the contours)."""
    _, out = output
    crust, cf = read_layer(out, "crust")
    arcs, af = read_layer(out, "arcs")
    flat = shapely.force_2d(arcs)
    # the contours as their segments: a tree of short segments answers fast, and an arc that
    # meets a contour anywhere (crossing it or touching it at a vertex) meets one of them
    xy, part = shapely.get_coordinates(shapely.force_2d(crust), return_index=True)
    same = part[1:] == part[:-1]
    seg = shapely.linestrings(np.stack([xy[:-1][same], xy[1:][same]], axis=1))
    seg_z = cf["elevation"][part[:-1][same]]
    meets = 0
    for z in np.unique(af["z_upper"]):
        sel = np.flatnonzero(af["z_upper"] == z)
        zl = af["z_lower"][sel[0]]
        tree = shapely.STRtree(seg[np.isin(seg_z, [z, zl])])
        meets += tree.query(flat[sel], predicate="intersects").shape[1]
    assert len(arcs) > 0 and meets == 0


def test_no_kept_unbounded_edge_and_spheres_capped(output):
    """SPEC §15: kept branches are bounded; every kept vertex lies inside the convex hull of
    all contour vertices (a necessary condition of its empty disc lying inside), and spheres
    stay local: no radius beyond the size of the data."""
    _, out = output
    crust, _ = read_layer(out, "crust")
    hull = shapely.convex_hull(shapely.force_2d(shapely.multilinestrings(list(crust))))
    skel, sf = read_layer(out, "skeleton")
    assert (sf["bounded"] == 1).all()
    xyz, _ = coords_of(skel)
    inside = shapely.contains_xy(hull.buffer(1e-6 * np.sqrt(hull.area)), xyz[:, 0], xyz[:, 1])
    assert inside.all()
    _, pf = read_layer(out, "pruned")
    assert set(np.unique(pf["bounded"])) <= {0, 1}
    spheres, spf = read_layer(out, "spheres")
    lo, hi = np.array(hull.bounds[:2]), np.array(hull.bounds[2:])
    # an empty disc inside the hull is at most half its smaller width; a sphere at most 3 times that
    assert len(spheres) == 0 or spf["radius"].max() <= 3.0 * 0.5 * (hi - lo).min()


@pytest.mark.parametrize("dem,interval,resolution", [("olinda_dem_utm25s.tif", 5.0, None),
                                                     ("baranja_dem.tif", 5.0, 10.0)])
def test_landform_agrees_with_the_dem(dem, interval, resolution):
    """SPEC §15 on real DEMs: contour the DEM with gdal_contour, run the engine, sample the DEM
    at every kept vertex. Where the DEM is at least Δ/4 off the level, it lies on the side the
    branch's landform says (goal ≥ 0.97), and ridge vertices lie nearer to the DEM's D8 ridge
    lines than to its valley lines (valleys alike)."""
    import importlib.util

    from paths import ROOT
    path = shared_file("dem", dem)
    spec = importlib.util.spec_from_file_location("landform_accuracy",
                                                  os.path.join(ROOT, "scripts", "landform_accuracy.py"))
    la = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(la)
    n, good, unknown, levels, dist = la.accuracy(path, interval, resolution)
    print(f"\n{dem}: {levels} levels, {n} kept vertices off their level by >= Δ/4, agree {good / n:.4f}, "
          f"unknown {unknown / n:.4f}, ridge->R/V {dist['ridge']}, valley->R/V {dist['valley']}")
    assert levels >= 10 and n > 10_000
    assert good / n >= 0.97
    assert dist["ridge"][0] < dist["ridge"][1] and dist["valley"][1] < dist["valley"][0]
