"""Ridges as one linked network (SPEC §18): the pieces of a divide system are one tree by
``to_line``, a summit's ridges linked over its saddle to the next summit, on hand-made pieces,
on analytic hills whose divides are known and on real contours."""
import numpy as np
import pytest
import terrains
from test_structure import assert_file_networks_are_trees, monotone, structure_of, tree_pieces

from terrain_skeleton.core.structure import StructureLines
from terrain_skeleton.core.structure.network import next_piece
from terrain_skeleton.core.structure.separate import drop_steps


def linked(to):
    """Components of features joined by ``to_line`` alone (no meeting at NULL ends)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    to = np.asarray(to)
    has = np.flatnonzero(to >= 0)
    g = coo_matrix((np.ones(len(has)), (has, to[has])), shape=(len(to),) * 2)
    return connected_components(g, directed=False)[1]


def test_next_piece_follows_the_flow_through_turned_pieces():
    # line 0 is cut into three pieces (up to a summit, then its spill written the other way),
    # line 1 into one; line 0 flows into line 1, line 1 nowhere
    assert next_piece(np.array([0, 0, 0, 1]), np.array([1, -1])).tolist() == [1, 2, 3, -1]
    # a line whose to_line is cut in two flows into the first (the upstream) piece of it
    assert next_piece(np.array([0, 1, 1, 2]), np.array([1, 2, -1])).tolist() == [1, 2, 3, -1]
    assert next_piece(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)).tolist() == []


def test_drop_steps_keeps_a_spill_piece_linked_by_its_lower_end():
    # ridge 0 rises to P (2, 0) where it meets ridge 1, written up from its saddle S (0, 0) to P:
    # the flow on the turned terrain runs 0 to P, down 1 to S, then up ridge 2 from S
    coords = np.array([[2.0, 2.0, 5.0], [2.0, 0.0, 9.0],                     # ridge 0
                       [0.0, 0.0, 1.0], [1.0, 0.0, 4.0], [1.5, 0.0, 6.0], [2.0, 0.0, 9.0],  # 1
                       [0.0, 0.0, 1.0], [-2.0, 0.0, 7.0]])                 # ridge 2
    lines = StructureLines(coords, np.array([0, 2, 6, 8]), np.array([1, 2, -1]), np.ones(3, np.int64),
                           np.array([1.0, 2.0, 3.0]), np.zeros(8, dtype=bool))
    cut = drop_steps(lines, np.array([3]))           # the step (1, 0) - (1.5, 0) of ridge 1
    assert len(cut) == 4
    feats = [cut.coords[cut.offsets[k]:cut.offsets[k + 1], :2].tolist() for k in range(len(cut))]
    assert feats == [[[2, 2], [2, 0]], [[0, 0], [1, 0]], [[1.5, 0], [2, 0]], [[0, 0], [-2, 0]]]
    # ridge 0 flows into the part of 1 holding P; the part holding S keeps 1's to_line; the
    # part above the gap in the flow ends there
    assert cut.to_line.tolist() == [2, 3, -1, -1]


def test_drop_steps_keeps_valleys_linked_by_their_ends():
    # a valley into one that starts where it ends: as before, the first part is entered
    coords = np.array([[0.0, 2.0, 9.0], [0.0, 0.0, 5.0],
                       [0.0, 0.0, 5.0], [1.0, 0.0, 4.0], [2.0, 0.0, 3.0], [3.0, 0.0, 2.0]])
    lines = StructureLines(coords, np.array([0, 2, 6]), np.array([1, -1]), np.ones(2, np.int64),
                           np.array([1.0, 2.0]), np.zeros(6, dtype=bool))
    cut = drop_steps(lines, np.array([3]))
    assert cut.to_line.tolist() == [1, -1, -1]
    assert cut.coords[cut.offsets[1]:cut.offsets[2], 0].tolist() == [0.0, 1.0]


@pytest.fixture(scope="module")
def three_hills():
    return structure_of(terrains.three_hills, half=900.0)


@pytest.mark.gdal
def test_three_hills_one_divide_over_both_saddles(three_hills):
    # summits 150, 170, 190 at x = -500, 0, 500; saddles near x = -250 and x = 250 on y = 0
    ridges, cols = three_hills[0]["ridges"]
    to = np.where(cols["to_line"][1], -1, cols["to_line"][0])
    assert monotone(ridges, falling=False)
    assert tree_pieces(ridges, cols, ridges=True) == (1, 1)
    assert len(np.unique(linked(to))) == 1          # one tree by to_line alone, one root
    assert (to < 0).sum() == 1
    # a ridge up to each summit, within the contour interval below it
    pts = np.concatenate(ridges)
    for x, z in ((-500.0, 150.0), (0.0, 170.0), (500.0, 190.0)):
        near = np.hypot(pts[:, 0] - x, pts[:, 1]) < 30.0
        assert near.any() and z - 11.0 <= pts[near, 2].max() <= z + 1.0, (x, z)
    # at each saddle two ridges begin, one up to either summit; one flows into the other
    for x in (-250.0, 250.0):
        at = [k for k, f in enumerate(ridges) if np.hypot(f[0, 0] - x, f[0, 1]) < 40.0]
        assert len(at) == 2, (x, at)
        a, b = at
        assert to[a] == b or to[b] == a
        assert {np.sign(ridges[k][-1, 0] - ridges[k][0, 0]) for k in at} == {-1.0, 1.0}


@pytest.fixture(scope="module")
def saddle():
    return structure_of(terrains.saddle, half=900.0, min_area=2000.0)


@pytest.mark.gdal
def test_saddle_ridge_links_both_summits(saddle):
    # the crest over the pass between the two hills: its pieces one tree by to_line alone, the
    # two summits' ridges linked over the pass, not two trees that meet at the pass
    ridges, cols = saddle[0]["ridges"]
    to = np.where(cols["to_line"][1], -1, cols["to_line"][0])
    on_crest = [k for k, f in enumerate(ridges) if ((np.abs(f[:, 1]) < 15.0) & (np.abs(f[:, 0]) < 400.0)).any()]
    assert any(f[:, 0].min() < -300.0 for f in (ridges[k] for k in on_crest))
    assert any(f[:, 0].max() > 300.0 for f in (ridges[k] for k in on_crest))
    assert len(np.unique(linked(to)[on_crest])) == 1
    # one tree but for the parts cut where a valley drawn over the same flank met them (SPEC
    # §18: lines meet only at their ends): the root of each other tree ends on a valley
    import shapely
    valleys = shapely.MultiLineString([f[:, :2] for f in saddle[0]["valleys"][0]])
    label = linked(to)
    crest = label[on_crest[0]]
    for r in np.flatnonzero((to < 0) & (label != crest)):
        assert min(shapely.distance(shapely.Point(e[:2]), valleys) for e in ridges[r][[0, -1]]) < 1e-6, r


@pytest.mark.gdal
def test_cone_ridges_one_tree_to_its_summit(request):
    ridges, cols = request.getfixturevalue("cone_ridges")
    to = np.where(cols["to_line"][1], -1, cols["to_line"][0])
    assert tree_pieces(ridges, cols, ridges=True) == (1, 1)
    root = [ridges[k] for k in np.flatnonzero(to < 0)]
    assert len(root) == 1 and np.hypot(*root[0][-1, :2]) < 25.0     # it ends at the summit


@pytest.fixture(scope="module")
def cone_ridges():
    return structure_of(terrains.cone)[0]["ridges"]


@pytest.fixture(scope="module")
def jacksboro_crop(tmp_path_factory):
    """The command line's output on an 8 km square of the Jacksboro contours (summits, saddles
    and their spills)."""
    import pyogrio.raw
    import shapely

    from terrain_skeleton.core.cli.skeleton import main

    from paths import shared_file
    src = shared_file("contours", "jacksboro_utm17_20m.gpkg")
    box = (204000.0, 4048000.0, 212000.0, 4056000.0)
    meta, _, wkb, values = pyogrio.raw.read(src, bbox=box, columns=["ELEV"])
    geoms = shapely.intersection(shapely.from_wkb(wkb), shapely.box(*box))
    parts, index = shapely.get_parts(geoms, return_index=True)
    keep = shapely.get_type_id(parts) == 1               # LineStrings
    folder = tmp_path_factory.mktemp("jacksboro_crop")
    crop, out = str(folder / "crop.gpkg"), str(folder / "out.gpkg")
    pyogrio.raw.write(crop, shapely.to_wkb(parts[keep]), [values[0][index[keep]]], ["ELEV"],
                      geometry_type="LineString", crs=meta["crs"], layer="contours")
    assert main([crop, "--elevation-field", "ELEV", "-o", out, "--quiet"]) == 0
    return out


def test_jacksboro_crop_networks_are_trees(jacksboro_crop):
    from test_structure_real import read_lines, segments

    from terrain_skeleton.core.geometry import crosses_segments
    from terrain_skeleton.core.structure.crossings import proper_crossings
    out = assert_file_networks_are_trees(jacksboro_crop)
    # the ridges reach summits' spills: pieces linked by their lower ends exist (a ridge from
    # a saddle up to a summit that the turned terrain's flow runs down)
    ridges, to = out["ridges"]
    lower = [k for k in np.flatnonzero(to >= 0) if np.allclose(ridges[k][0], ridges[to[k]][0])
             or np.allclose(ridges[k][0], ridges[to[k]][-1])]
    assert len(lower) >= 5
    # no ridge crosses a contour (but at its own height) nor a valley
    crust, _ = read_lines(jacksboro_crop, "crust")
    ca, cb = segments(crust)
    cz = np.concatenate([np.full(len(c) - 1, c[0, 2]) for c in crust])
    a, b = segments(ridges)
    lo, hi = np.minimum(a[:, 2], b[:, 2]), np.maximum(a[:, 2], b[:, 2])
    for z in np.unique(cz):
        off = np.flatnonzero((hi < z - 1e-6) | (lo > z + 1e-6))
        assert not crosses_segments(a[off, :2], b[off, :2], ca[cz == z, :2], cb[cz == z, :2]).any(), z
    va, vb = segments(out["valleys"][0])
    assert len(proper_crossings(va[:, :2], vb[:, :2], a[:, :2], b[:, :2])[0]) == 0
