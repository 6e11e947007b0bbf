"""Structure lines (SPEC §18): the network kernels on hand-checked cases, and the valleys and
ridges of analytic terrains whose thalwegs and crests are known, contoured by GDAL."""
import numpy as np
import pytest
import terrains

from terrain_skeleton.core.levels import build_layers
from terrain_skeleton.core.model import Params
from terrain_skeleton.core.skeleton.run import run_skeleton
from terrain_skeleton.core.source import ContoursSource
from terrain_skeleton.core.structure import StructureLines, accumulate, network_lines, strahler
from terrain_skeleton.core.structure.crossings import proper_crossings
from terrain_skeleton.core.structure.depressions import spill
from terrain_skeleton.core.structure.network import filled_heights
from terrain_skeleton.core.structure.separate import drop_steps

from shapes import ring_parts

# --------------------------------------------------------------------------------------------
# kernels on hand-made networks

def test_accumulate_sums_everything_upstream():
    #   0 -> 2 <- 1,  2 -> 3 -> (outlet)
    target = np.array([2, 2, 3, -1])
    acc = accumulate(target, np.array([1.0, 2.0, 3.0, 4.0]))
    assert acc.tolist() == [1.0, 2.0, 6.0, 10.0]


def test_accumulate_minimum_upstream():
    target = np.array([2, 2, 3, -1])
    low = accumulate(target, np.array([5.0, 1.0, 3.0, 4.0]), np.minimum)
    assert low.tolist() == [5.0, 1.0, 1.0, 1.0]


def test_accumulate_adds_in_kahns_order_to_the_last_bit():
    """A random forest of 3 000 nodes, one node with 40 children that finish in one round,
    areas of mixed magnitudes (float sums depend on their order): the totals equal, bit for
    bit, a plain loop that adds each round's nodes to their targets one by one in the
    round's order; the minimum upstream likewise."""
    rng = np.random.default_rng(3)
    n = 3000
    target = np.where(rng.random(n) < 0.02, -1, rng.integers(0, n, n))
    target = np.where(target <= np.arange(n), -1, target)          # (upward only: a forest)
    target[:40] = 2999
    area = rng.random(n) * 10.0 ** rng.integers(-8, 8, n)
    for op in (np.add, np.minimum):
        want = area.copy()
        indeg = np.bincount(target[target >= 0], minlength=n)
        frontier = [i for i in range(n) if indeg[i] == 0]
        while frontier:
            done = []
            for i in frontier:
                t = target[i]
                if t >= 0:
                    want[t] = op(want[t], want[i])
                    indeg[t] -= 1
                    if indeg[t] == 0:
                        done.append(t)
            frontier = sorted(set(done))
        got = accumulate(target, area, op)
        assert got.tobytes() == want.tobytes()


def test_gabriel_steps_by_hand():
    """A source at the origin, candidates (2, 0), (1, 0.5), (0, 3), and a second source at
    (10, 0) with the same three shifted: (1, 0.5) lies inside the circles on the steps to
    (2, 0) and to (0, 3), so only the step to (1, 0.5) is a Gabriel edge; a point on a
    circle (not strictly inside) does not count."""
    from terrain_skeleton.core.structure.flow import gabriel
    tgt = np.array([[2.0, 0.0], [1.0, 0.5], [0.0, 3.0], [12.0, 0.0], [11.0, 0.5], [10.0, 3.0]])
    src = np.array([[0.0, 0.0], [10.0, 0.0]])
    cand = np.array([[0, 1, 2], [3, 4, 5]])
    assert gabriel(src, tgt, cand).tolist() == [[False, True, False]] * 2
    # (1, 1) on the circle of the step to (2, 0) (centre (1, 0), radius 1)
    assert gabriel(np.zeros((1, 2)), np.array([[2.0, 0.0], [1.0, 1.0]]), np.array([[0, 1]])).tolist() == [[True, True]]


def test_strahler_orders():
    # lines 0, 1 (heads) -> 2; 2 and 3 (a head) -> 4: 1 + 1 = 2, then 2 + 1 stays 2
    to_line = np.array([2, 2, 4, 4, -1])
    assert strahler(to_line, 5).tolist() == [1, 1, 2, 1, 2]
    # two order-2 lines meeting make order 3
    to_line = np.array([2, 2, 6, 5, 5, 6, -1])
    assert strahler(to_line, 7).tolist() == [1, 1, 2, 1, 1, 2, 3]


def test_network_lines_split_at_confluences_and_heads():
    #   0 -> 2 <- 1,  2 -> 3 -> 4 (outlet); 5 -> 3 joins below; areas 1 each
    target = np.array([2, 2, 3, 4, -1, 3])
    acc = accumulate(target, np.ones(6))
    lines = network_lines(target, acc, min_area=1.0)
    pieces = [lines.nodes[lines.offsets[k]:lines.offsets[k + 1]].tolist() for k in range(len(lines))]
    assert sorted(pieces) == [[0, 2], [1, 2], [2, 3], [3, 4], [5, 3]]
    by_nodes = {tuple(p): k for k, p in enumerate(pieces)}
    into = lines.to_line
    assert into[by_nodes[(0, 2)]] == into[by_nodes[(1, 2)]] == by_nodes[(2, 3)]
    assert into[by_nodes[(2, 3)]] == into[by_nodes[(5, 3)]] == by_nodes[(3, 4)]
    assert into[by_nodes[(3, 4)]] == -1
    assert lines.order[by_nodes[(3, 4)]] == 2 and lines.order[by_nodes[(5, 3)]] == 1
    # a line begins where the area reaches the threshold: 0 and 1 (area 1) are no lines
    lines = network_lines(target, acc, min_area=2.0)
    pieces = sorted(lines.nodes[lines.offsets[k]:lines.offsets[k + 1]].tolist() for k in range(len(lines)))
    assert pieces == [[2, 3, 4]]


def test_spill_joins_a_pit_to_its_lowest_pass():
    # basin A: 0 -> 1 (pit at h 1); basin B: 2 -> 3 (outlet at h 0); candidate steps 0-2
    # (pass at 5) and 1-2 (pass at 4): A spills over the lower pass, from node 1 to node 2
    target = np.array([1, -1, 3, -1])
    h = np.array([5.0, 1.0, 4.0, 0.0])
    cand = np.array([[2, -1], [2, -1], [-1, -1], [-1, -1]])
    out = spill(target, h, cand, outlet=np.array([False, False, False, True]),
                crosses=lambda a, b: np.zeros(len(a), dtype=bool))
    assert out.tolist() == [1, 2, 3, -1]
    # the pass from 1 crosses a contour: it spills over the other one, the chain turned round
    out = spill(target, h, cand, outlet=np.array([False, False, False, True]),
                crosses=lambda a, b: (a == 1) | (b == 1))
    assert out.tolist() == [2, 0, 3, -1]


def test_spill_keeps_a_closed_group_at_its_lowest_sink():
    # two sinks and no outlet: the lower one (node 1) keeps the water, the other spills into it
    target = np.array([1, -1, 3, -1])
    h = np.array([5.0, 1.0, 4.0, 2.0])
    cand = np.array([[2, -1], [-1, -1], [0, -1], [-1, -1]])
    out = spill(target, h, cand, outlet=np.zeros(4, dtype=bool),
                crosses=lambda a, b: np.zeros(len(a), dtype=bool))
    assert out[1] == -1 and out[3] >= 0


def _tied_passes():
    # basins A (sink 0, h 1), B (sink 1, h 0, an outlet), C (sink 2, h 1); nodes 3, 4, 5 at
    # h 10 drain into A, C and B and are each other's candidates: the passes A-B, A-C and B-C
    # are all at 10, so three spanning trees are the lowest
    target = np.array([-1, -1, -1, 0, 2, 1])
    h = np.array([1.0, 0.0, 1.0, 10.0, 10.0, 10.0])
    cand = np.array([[-1, -1], [-1, -1], [-1, -1], [5, 4], [-1, -1], [4, -1]])
    outlet = np.array([False, True, False, False, False, False])
    return target, h, cand, outlet


def test_spill_breaks_tied_passes_by_the_basins_order():
    # among equal passes the pair of the lowest basins (their sinks' order) spills first: A
    # into B over 3-5, then C into A over 4-3 (not C into B over 4-5), each chain turned round
    target, h, cand, outlet = _tied_passes()
    out = spill(target, h, cand, outlet, crosses=lambda a, b: np.zeros(len(a), dtype=bool))
    assert out.tolist() == [3, -1, 4, 5, 3, 1]


def test_spill_does_not_depend_on_how_the_spanning_tree_breaks_ties(monkeypatch):
    # scipy's spanning tree sorts the edges with numpy's unstable sort, whose order of equal
    # weights changed between numpy releases (Baranja's ridges changed with them): a tree
    # that takes tied edges in the opposite order must give the same spills
    from scipy.sparse.csgraph import minimum_spanning_tree

    import terrain_skeleton.core.structure.depressions as depressions

    def reversed_ties(graph):
        g = graph.tocsr(copy=True)
        g.data = g.data + 1e-3 * np.arange(g.nnz, 0, -1) / g.nnz    # later edges first among equals
        return minimum_spanning_tree(g)
    target, h, cand, outlet = _tied_passes()
    free = lambda a, b: np.zeros(len(a), dtype=bool)        # noqa: E731
    plain = spill(target, h, cand, outlet, crosses=free)
    monkeypatch.setattr(depressions, "minimum_spanning_tree", reversed_ties)
    assert spill(target, h, cand, outlet, crosses=free).tolist() == plain.tolist()


def _lines(nodes, offsets, to_line, order=None):
    from terrain_skeleton.core.structure.network import Lines
    n_lines = len(offsets) - 1
    return Lines(np.asarray(nodes), np.asarray(offsets), np.asarray(to_line),
                 np.asarray(order if order is not None else np.ones(n_lines, dtype=int)), np.ones(n_lines))


def test_filled_heights_raise_a_spill_to_its_pass():
    # one chain through a pit (z 1) and over its pass (z 4): the pit and the climb to the pass
    # fill to the pass's height, the rest keeps its own; a side chain into the pit fills too
    z = np.array([5.0, 3.0, 1.0, 2.0, 4.0, 3.0, 1.0, 6.0, 2.5])
    target = np.array([1, 2, 3, 4, 5, 6, -1, 8, 2])
    assert filled_heights(target, z).tolist() == [5.0, 4.0, 4.0, 4.0, 4.0, 3.0, 1.0, 6.0, 4.0]
    assert filled_heights(np.array([-1, 0]), np.array([2.0, 1.0])).tolist() == [2.0, 2.0]


def test_drop_steps_cuts_a_feature():
    coords = np.column_stack([np.arange(6.0), np.zeros(6), -np.arange(6.0)])
    lines = StructureLines(coords, np.array([0, 4, 6]), np.array([1, -1]), np.array([1, 2]),
                           np.array([1.0, 2.0]), np.zeros(6, dtype=bool))
    out = drop_steps(lines, np.array([1]))            # the step 1 -> 2 of feature 0
    parts = [out.coords[out.offsets[k]:out.offsets[k + 1], 0].tolist() for k in range(len(out))]
    assert parts == [[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]]
    assert out.to_line.tolist() == [-1, 2, -1]


def test_proper_crossings_ignore_shared_vertices():
    a0, a1 = np.array([[0.0, 0.0], [0.0, 0.0]]), np.array([[2.0, 2.0], [1.0, 0.0]])
    b0, b1 = np.array([[0.0, 2.0]]), np.array([[2.0, 0.0]])
    i, j = proper_crossings(a0, a1, b0, b1)
    assert i.tolist() == [0] and j.tolist() == [0]
    i, _ = proper_crossings(np.array([[0.0, 0.0]]), np.array([[1.0, 1.0]]), np.array([[1.0, 1.0]]),
                            np.array([[2.0, 0.0]]))
    assert len(i) == 0


# --------------------------------------------------------------------------------------------
# analytic terrains

class _Tables:
    def __init__(self):
        self.t = {}

    def write(self, table):
        self.t.setdefault(table.name, []).append(table)


def structure_of(fn, half=600.0, cell=10.0, interval=10.0, **run):
    pytest.importorskip("osgeo", reason="the analytic terrains are contoured by GDAL's Python bindings")
    z, x0, y0 = terrains.grid(fn, half, cell)
    parts = terrains.contour_parts(z, x0, y0, cell, interval)
    layers, origin = build_layers(*ring_parts(parts))
    w = _Tables()
    report = run_skeleton(ContoursSource.from_layers(layers, origin), Params(), w, **run)
    out = {}
    for name in ("valleys", "ridges"):
        (tab,) = w.t[name]
        cols = {c.name: (c.values, c.null) for c in tab.columns}
        feats = [tab.coords[tab.offsets[k]:tab.offsets[k + 1]] for k in range(len(tab))]
        out[name] = (feats, cols)
    return out, report


def components(feats, tol=1e-6):
    """Connected components of features that share a vertex."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    pts = np.concatenate([f[:, :2] for f in feats])
    owner = np.repeat(np.arange(len(feats)), [len(f) for f in feats])
    key = np.round(pts / tol).astype(np.int64)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.ravel()
    n = len(feats)
    g = coo_matrix((np.ones(len(inv)), (owner, n + inv)), shape=(n + inv.max() + 1,) * 2)
    _, lab = connected_components(g, directed=False)
    return len(np.unique(lab[:n]))


def monotone(feats, falling):
    return all(((np.diff(f[:, 2]) <= 1e-9) if falling else (np.diff(f[:, 2]) >= -1e-9)).all() for f in feats)


def length_share_near(feats, dist_fn, within):
    """Share of the features' length whose segment midpoints lie within ``within`` of a truth."""
    mids = np.concatenate([0.5 * (f[1:, :2] + f[:-1, :2]) for f in feats])
    lens = np.concatenate([np.hypot(*(f[1:, :2] - f[:-1, :2]).T) for f in feats])
    return float(lens[dist_fn(mids) <= within].sum() / lens.sum())


def tree_pieces(feats, cols, ridges=False):
    """(pieces by ``to_line``, pieces by shared end points) of a network's features, checking
    on the way that it is a tree (SPEC §18): each valley's ``to_line`` starts where its line
    ends (``ridges``: a ridge and its ``to_line`` share an end point, the one where the flow on
    the turned terrain leaves the ridge and enters its ``to_line``: a piece written up from a
    saddle toward its summit is run down by that flow), the area never falls downstream and
    the order follows Strahler's rule. Lines ending at one point with ``to_line`` NULL (two
    ridges up to one summit, two valleys out at one outlet) meet there: that point joins them
    in both counts."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    n = len(feats)
    to = np.where(cols["to_line"][1], -1, cols["to_line"][0]).astype(np.int64)
    order, area = cols["order"][0], cols["area"][0]
    has = np.flatnonzero(to >= 0)
    for k in has:
        if ridges:
            assert any(np.allclose(a, b) for a in (feats[k][0], feats[k][-1])
                       for b in (feats[to[k]][0], feats[to[k]][-1])), ("to_line elsewhere", k)
        else:
            assert np.allclose(feats[k][-1], feats[to[k]][0]), ("to_line starts elsewhere", k)
    assert (area[to[has]] >= area[has]).all()
    best, ties = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    np.maximum.at(best, to[has], order[has])
    np.add.at(ties, to[has], (order[has] == best[to[has]]).astype(np.int64))
    assert (order == np.where(best == 0, 1, best + (ties >= 2))).all()

    def count(rows, cols_):
        g = coo_matrix((np.ones(len(rows)), (rows, cols_)), shape=(3 * n,) * 2)
        return len(np.unique(connected_components(g, directed=False)[1][:n]))
    ends = np.concatenate([[f[0, :2], f[-1, :2]] for f in feats])
    _, point = np.unique(np.round(ends * 1e3).astype(np.int64), axis=0, return_inverse=True)
    point = point.ravel().reshape(n, 2) + n
    null = np.flatnonzero(to < 0)
    by_to = count(np.concatenate([has, null]), np.concatenate([to[has], point[null, 1]]))
    by_ends = count(np.repeat(np.arange(n), 2), point.ravel())
    return by_to, by_ends


def assert_file_networks_are_trees(path):
    """The ``valleys`` and ``ridges`` of a result GeoPackage: each a tree by :func:`tree_pieces`
    (as many pieces by ``to_line`` as by shared end points) and Z monotone along every line;
    returns each layer's (features, ``to_line`` with -1 for NULL)."""
    import pyogrio.raw
    import shapely
    out = {}
    for layer in ("valleys", "ridges"):
        meta, _, wkb, values = pyogrio.raw.read(path, layer=layer)
        f = dict(zip(meta["fields"], values))
        feats = [shapely.get_coordinates(g, include_z=True) for g in shapely.from_wkb(wkb)]
        raw = np.asarray(f["to_line"], dtype=float)
        cols = {"to_line": (np.nan_to_num(raw, nan=-1).astype(np.int64), np.isnan(raw)),
                "order": (f["order"], None), "area": (f["area"], None)}
        by_to, by_ends = tree_pieces(feats, cols, ridges=layer == "ridges")
        assert by_to == by_ends, (layer, by_to, by_ends)
        assert monotone(feats, falling=layer == "valleys")
        out[layer] = feats, cols["to_line"][0]
    return out


@pytest.fixture(scope="module")
def hollow():
    return structure_of(terrains.tilted_v_hollow)


@pytest.mark.gdal
def test_a_pit_on_the_valley_floor_spills_down_the_valley(hollow):
    # the hollow's water leaves over its lower rim: one line down the valley from above the
    # hollow to the border, through the pit, its Z filled to the rim there (never rising)
    valleys, cols = hollow[0]["valleys"]
    assert monotone(valleys, falling=True)
    assert tree_pieces(valleys, cols) == (1, 1)
    through = [f for f in valleys if f[:, 1].max() > 300.0 and f[:, 1].min() < 0.0]
    assert through and length_share_near(through, lambda p: np.abs(p[:, 0]), 10.0) > 0.95
    pit = np.argmin(np.abs(through[0][:, 1] - 150.0))
    assert through[0][pit, 2] > terrains.tilted_v_hollow(0.0, 150.0) + 5.0      # (the lake's level)


@pytest.mark.gdal
@pytest.mark.parametrize("name", ["tilted_v", "two_valleys", "saddle", "cone"])
def test_analytic_networks_are_trees(name, request):
    # valleys: one tree per outlet; ridges: one tree per divide system (a divide over a pass
    # between two summits is one tree: the spill of one summit over the pass links them)
    out = request.getfixturevalue(name)[0]
    for layer in ("valleys", "ridges"):
        feats, cols = out[layer]
        if feats:
            by_to, by_ends = tree_pieces(feats, cols, ridges=layer == "ridges")
            assert by_to == by_ends, (layer, by_to, by_ends)


def test_demo_networks_are_trees(tmp_path):
    # the demo's valleys and ridges: the pieces by to_line are those by shared end points; both
    # networks trees (each to_line at its line's end, areas grow downstream, Strahler orders)

    from terrain_skeleton.core.cli.skeleton import main

    from paths import DEMO
    out = str(tmp_path / "demo.gpkg")
    assert main([DEMO, "--elevation-field", "elev", "-o", out, "--quiet"]) == 0
    assert_file_networks_are_trees(out)


@pytest.fixture(scope="module")
def tilted_v():
    return structure_of(terrains.tilted_v)


@pytest.mark.gdal
def test_tilted_v_valley_on_its_thalweg(tilted_v):
    out, report = tilted_v
    valleys, cols = out["valleys"]
    assert report.structure is not None and report.structure[0] == len(valleys)
    # the main valley (highest order) runs down the thalweg x = 0, within a cell
    order = cols["order"][0]
    main = [f for f, o in zip(valleys, order) if o == order.max()]
    inner = [f[np.abs(f[:, 1]) < 550] for f in valleys]       # (away from the bottom border)
    inner = [f for f in inner if len(f) >= 2]
    assert length_share_near(inner, lambda p: np.abs(p[:, 0]), 10.0) > 0.95
    assert sum(np.hypot(*np.diff(f[:, :2], axis=0).T).sum() for f in main) > 400
    # it reaches up the valley: a line begins where the area reaches 8 spacings squared
    top = max(f[:, 1].max() for f in inner)
    assert top > 300.0
    assert monotone(valleys, falling=True)
    assert components(valleys) == 1


@pytest.mark.gdal
def test_tilted_v_heights_exact_at_contours(tilted_v):
    valleys, cols = tilted_v[0]["valleys"]
    # on the thalweg the terrain is 0.1 y + 200: the line's Z within a contour interval there,
    # and the levels it crosses are whole contour levels (x.5)
    for f in valleys:
        keep = np.abs(f[:, 0]) < 5
        assert np.all(np.abs(f[keep, 2] - (0.1 * f[keep, 1] + 200.0)) < 10.0)
    # the line crosses every level it spans (0.1 m a metre of thalweg, 10 m contours) at a
    # contour vertex, at the level's height (levels at 10 k + 0.5)
    levels = cols["levels"][0]
    main = valleys[int(np.argmax(levels))]
    span = main[:, 2].max() - main[:, 2].min()
    assert levels.max() >= int(span // 10.0)
    on_level = np.isclose(np.mod(main[:, 2] - 0.5, 10.0), 0.0, atol=1e-6)
    assert on_level.sum() >= levels.max()


@pytest.fixture(scope="module")
def two_valleys():
    return structure_of(terrains.two_valleys)


@pytest.mark.gdal
def test_two_valleys_join_and_order(two_valleys):
    valleys, cols = two_valleys[0]["valleys"]
    order = cols["order"][0]
    assert monotone(valleys, falling=True)
    assert components(valleys) == 1
    # above the confluence: two order-1 thalwegs on x = ±y; below it the order-2 one on x = 0
    def dist_upper(p):
        return np.where(p[:, 1] > 0, np.minimum(np.abs(p[:, 0] - p[:, 1]), np.abs(p[:, 0] + p[:, 1])) / np.sqrt(2),
                        np.abs(p[:, 0]))
    inner = [f[np.max(np.abs(f[:, :2]), axis=1) < 550] for f in valleys]
    inner = [f for f in inner if len(f) >= 2]
    assert length_share_near(inner, dist_upper, 15.0) > 0.9
    below = [f for f, o in zip(valleys, order) if o == 2 and np.median(f[:, 1]) < -50]
    assert below, "an order-2 line below the confluence"
    above = [f for f, o in zip(valleys, order)
             if o == 1 and np.median(f[:, 1]) > 100 and np.abs(np.median(f[:, 0])) > 50]
    assert len(above) >= 2
    assert {np.sign(np.median(f[:, 0])) for f in above} == {-1.0, 1.0}
    # the confluence: where order 2 begins, near the origin
    start = [f[0, :2] for f, o in zip(valleys, order) if o == 2]
    assert min(np.hypot(*s) for s in start) < 40.0


@pytest.mark.gdal
def test_a_line_begins_where_the_ground_upslope_reaches_min_area():
    # on the roof every contour vertex stands for 10 m of contour times the 100 m of ground
    # below it, which drains straight down to the next contour: the ground between the
    # contours upslope of a point at |y| is 10 (|y| - 95) per vertex (the crest above the
    # highest contour, |y| < 95, lies between no two contours). At min_area 2 500 it reaches
    # min_area at |y| = 345: each line begins at the first contour vertex at or below that,
    # |y| = 395 (counting each vertex's strip at the vertex itself began them at 295, where
    # 2 000 m² lie upslope)
    out, _ = structure_of(terrains.roof, min_area=2500.0)
    valleys, _ = out["valleys"]
    starts = np.array([f[0, :2] for f in valleys]).reshape(-1, 2)
    starts = starts[np.abs(starts[:, 0]) < 500.0]          # (away from the side borders)
    assert len(starts) > 50
    assert (np.abs(starts[:, 1]) >= 345.0).all()
    assert (np.abs(starts[:, 1]) < 445.0).all()


@pytest.fixture(scope="module")
def cone():
    return structure_of(terrains.cone)


@pytest.mark.gdal
def test_cone_ridges_rise_to_the_summit_and_no_valley_near_it(cone):
    ridges, _ = cone[0]["ridges"]
    valleys, _ = cone[0]["valleys"]
    assert monotone(ridges, falling=False)
    top = max(ridges, key=lambda f: f[:, 2].max())
    peak = top[np.argmax(top[:, 2])]
    assert np.hypot(*peak[:2]) < 25.0 and 290.0 <= peak[2] <= 300.0
    # a cone has no valley: none within 400 m of its summit
    assert all(np.hypot(*f[:, :2].T).min() > 400.0 for f in valleys)


@pytest.fixture(scope="module")
def saddle():
    return structure_of(terrains.saddle, half=900.0, min_area=2000.0)


@pytest.mark.gdal
def test_saddle_ridge_over_the_pass_to_both_summits(saddle):
    ridges, cols = saddle[0]["ridges"]
    assert monotone(ridges, falling=False)
    # the crest y = 0 between the hills is a ridge, from the pass up to each summit
    crest = np.column_stack([np.linspace(-330, 330, 67), np.zeros(67)])
    pts = np.concatenate([f[:, :2] for f in ridges])
    segs_a = np.concatenate([f[:-1, :2] for f in ridges])
    segs_b = np.concatenate([f[1:, :2] for f in ridges])
    from shapes import dist_to_segments
    d = dist_to_segments(crest, np.stack([segs_a, segs_b], axis=1))
    assert np.mean(d < 15.0) > 0.9
    # ridges rise to both summits (±400, 0); the network's roots (to_line NULL) are where the
    # flow on the turned terrain ends: at a summit, or down a spur at the data's border, or
    # where a valley drawn over the same flank met it and it was cut there (SPEC §18: lines
    # meet only at their ends), an end on that valley
    ends = [f[-1] for f in ridges]
    for x in (-400.0, 400.0):
        assert min(np.hypot(e[0] - x, e[1]) for e in ends) < 30.0
    import shapely
    valleys = shapely.MultiLineString([f[:, :2] for f in saddle[0]["valleys"][0]])
    roots = [f[[0, -1]] for f, null in zip(ridges, cols["to_line"][1]) if null]
    assert roots and all(any(min(np.hypot(e[0] - x, e[1]) for x in (-400.0, 400.0)) < 30.0
                             or np.abs(e[:2]).max() > 850.0 for e in r)
                         or all(shapely.distance(shapely.Point(e[:2]), valleys) < 1e-6 for e in r) for r in roots)
    # the crest from summit to summit over the pass is one network
    on_crest = [f for f in ridges if ((np.abs(f[:, 1]) < 15.0) & (np.abs(f[:, 0]) < 400.0)).any()]
    assert len(pts) and components(on_crest) == 1


@pytest.mark.gdal
@pytest.mark.parametrize("name", ["tilted_v", "two_valleys", "cone"])
def test_no_line_runs_along_the_data_border(name, request):
    # water reaching the data's border leaves it there: no valley or ridge runs along the
    # border from contour end to contour end (the tilted V's rims and the cone's foot did, by
    # 1.8 km and 0.6 km, before nodes at the border became outlets)
    out = request.getfixturevalue(name)[0]
    z, x0, y0 = terrains.grid(getattr(terrains, name), 600.0, 10.0)
    pts = np.concatenate([p[0] for p in terrains.contour_parts(z, x0, y0, 10.0, 10.0)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    for kind in ("valleys", "ridges"):
        for f in out[kind][0]:
            d = np.minimum(np.min(f[:, :2] - lo, axis=1), np.min(hi - f[:, :2], axis=1))
            assert not ((d[1:] < 10.0) & (d[:-1] < 10.0)).any(), f"a {kind} step along the border"


@pytest.mark.gdal
def test_contributing_areas_add_up_to_the_data(monkeypatch):
    # every contour vertex stands for a strip of terrain: over a level's contours the strips
    # tile the band to the next level, so all of them together are the data's area. The
    # summit ring of the lower hill has no higher contour inside; its strip reached across the
    # plain to the other hill, and the ridges' strips summed to 1.23 times the data's area
    from scipy.spatial import ConvexHull

    from terrain_skeleton.core.structure import nodes
    made = []
    arrays = nodes.FlowNodes.arrays

    def keep(self, *args, **kw):
        made.append(arrays(self, *args, **kw))      # (the graph hands its nodes over to the lines)
        return made[-1]
    monkeypatch.setattr(nodes.FlowNodes, "arrays", keep)
    structure_of(terrains.two_hills)
    assert len(made) == 2                   # valleys, ridges
    for xy, _, area, *_ in made:
        assert area.sum() == pytest.approx(ConvexHull(xy).volume, rel=0.15)


def test_border_distance_inside_a_convex_polygon():
    from terrain_skeleton.core.structure.crossings import border_distance
    square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    pts = np.array([[2.0, 3.0], [5.0, 5.0], [9.5, 1.0], [12.0, 5.0]])
    for hull in (square, square[::-1]):                     # either orientation
        assert border_distance(pts, hull).tolist() == pytest.approx([2.0, 5.0, 0.5, -2.0])
    # a triangle: the foot on the nearest edge's line, (0, 0)-(4, 0)-(0, 3): from (1, 1) the
    # hypotenuse 3x + 4y = 12 is 5 / 5 = 1 away, the legs 1
    tri = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]])
    assert border_distance(np.array([[1.0, 1.0], [0.5, 2.0]]), tri).tolist() == pytest.approx([1.0, 0.5])


def _square(r, n=4):
    """A closed square ring of half side r, ``n`` vertices a side (counter-clockwise)."""
    t = np.linspace(-r, r, n + 1)[:-1]
    return np.concatenate([np.column_stack([t, np.full(n, -r)]), np.column_stack([np.full(n, r), t]),
                           np.column_stack([-t, np.full(n, r)]), np.column_stack([np.full(n, -r), -t])])


def test_band_crossings_against_the_band_levels_and_beyond_the_last_level_every_contour():
    """Three nested squares, levels 0, 1, 2 (half sides 30, 20, 10): a step of the band
    between levels 1 and 2 is tested against those two only; a step of the band beyond the
    lowest level (one level) against every contour."""
    from terrain_skeleton.core.structure.crossings import band_crossings
    rings = [_square(r) for r in (30.0, 20.0, 10.0)]
    xy = [r for r in rings]
    segments, base = [], 0
    for r in rings:
        i = np.arange(len(r))
        segments.append(np.column_stack([base + i, base + (i + 1) % len(r)]))
        base += len(r)
    # four free nodes: (15, 0) and (-15, 0) in the band of levels 1-2 (between the squares of
    # 20 and 10); (25, 0) between 30 and 20 (band 0-1); (35, 0) beyond the lowest level
    free = np.array([[15.0, 0.0], [-15.0, 0.0], [25.0, 0.0], [35.0, 0.0]])
    xy = np.concatenate(xy + [free])
    levels = np.concatenate([np.column_stack([np.full(len(r), k), np.full(len(r), k + 1 if k < 2 else -1)])
                             for k, r in enumerate(rings)] + [np.array([[1, 2], [1, 2], [0, 1], [0, -1]])])
    crosses = band_crossings(xy, levels, np.concatenate(segments))
    n = base
    a = np.array([n, n, n + 2, n + 3, n + 3])
    b = np.array([n + 1, n + 2, n + 0, n + 0, n + 2])
    # (15,0)-(-15,0) crosses the square of 10 (level 2); (15,0)-(25,0) crosses the square of 20
    # (level 1); (25,0)-(15,0), of band 0-1, crosses the square of 20 (level 1) too; (35,0)-(15,0)
    # crosses the squares of 30 and 20; (35,0)-(25,0) the square of 30 (level 0)
    np.testing.assert_array_equal(crosses(a, b), [True, True, True, True, True])
    # steps inside their band cross nothing: (15,0)-(15,5) and (35,0)-(35,-40)
    xy2 = np.concatenate([xy, [[15.0, 5.0], [35.0, -40.0]]])
    lv2 = np.concatenate([levels, [[1, 2], [0, -1]]])
    crosses = band_crossings(xy2, lv2, np.concatenate(segments))
    np.testing.assert_array_equal(crosses(np.array([n, n + 3]), np.array([n + 4, n + 5])), [False, False])


def test_band_crossings_with_steps_and_segments_far_longer_than_the_rest():
    """Dense squares of levels 0 and 1 (half sides 30 and 20, 1 m segments) and, on level 0,
    one segment 2e7 long at y = 100: steps thousands of kilometres long (a spill towards a
    far node) and the long segment are tested like any other, in bounded memory, with the
    answers of a plain test against every segment of the band's levels (a fuzzed input once
    asked for 410 PiB here)."""
    from terrain_skeleton.core.structure.crossings import band_crossings
    rings = [_square(r, n=int(2 * r)) for r in (30.0, 20.0)]
    far = np.array([[-1e7, 100.0], [1e7, 100.0]])
    free = np.array([[25.5, 0.0], [25.5, 200.0], [4e8, 4e8], [25.5, 5.0], [0.5, 50.0], [0.5, 150.0],
                     [0.5, 90.0]])
    xy = np.concatenate(rings + [far, free])
    segments, base = [], 0
    for r in rings:
        i = np.arange(len(r))
        segments.append(np.column_stack([base + i, base + (i + 1) % len(r)]))
        base += len(r)
    segments.append(np.array([[base, base + 1]]))
    segments = np.concatenate(segments)
    levels = np.concatenate([np.tile([0, 1], (len(rings[0]), 1)), np.tile([1, -1], (len(rings[1]), 1)),
                             np.tile([0, 1], (2, 1)), np.tile([0, 1], (len(free), 1))])
    f = base + 2
    a = np.array([f, f + 2, f, f + 4, f + 4])
    b = np.array([f + 1, f, f + 3, f + 5, f + 6])
    got = band_crossings(xy, levels, segments)(a, b)
    i, _ = proper_crossings(xy[a], xy[b], xy[segments[:, 0]], xy[segments[:, 1]])
    truth = np.zeros(len(a), dtype=bool)
    truth[i] = True
    # (25.5,0)-(25.5,200): the square of 30 and the long segment; (4e8,4e8)-(25.5,0): the
    # square of 30; (25.5,0)-(25.5,5): nothing; (0.5,50)-(0.5,150): the long segment alone;
    # (0.5,50)-(0.5,90): nothing
    np.testing.assert_array_equal(got, [True, True, False, True, False])
    np.testing.assert_array_equal(got, truth)


def test_band_crossings_ignore_levels_a_band_does_not_touch():
    """A step of the band between levels 0 and 1 that crosses only the square of level 2 (a
    contour its band does not hold: such a step cannot lie in its band) is not counted; the
    same step in the band of levels 1 and 2 is."""
    from terrain_skeleton.core.structure.crossings import band_crossings
    rings = [_square(r) for r in (30.0, 20.0, 10.0)]
    segments, base = [], 0
    for r in rings:
        i = np.arange(len(r))
        segments.append(np.column_stack([base + i, base + (i + 1) % len(r)]))
        base += len(r)
    free = np.array([[5.0, 0.0], [15.0, 0.0]])
    xy = np.concatenate(rings + [free])
    levels = np.concatenate([np.column_stack([np.full(len(r), k), np.full(len(r), k + 1 if k < 2 else -1)])
                             for k, r in enumerate(rings)] + [np.array([[0, 1], [1, 2]])])
    crosses = band_crossings(xy, levels, np.concatenate(segments))
    np.testing.assert_array_equal(crosses(np.array([base, base + 1]), np.array([base + 1, base])), [False, True])


def test_band_crossings_equal_a_plain_test_against_the_band_levels():
    """Wavy nested rings of six levels (uneven segments) and steps of every band, some from
    or to contour vertices, some through them, some along a segment, some a cell long or
    longer: each answer is that of the exact test against every segment of its band's two
    levels, one by one (a band of one level: every level)."""
    from terrain_skeleton.core.geometry import segments_meet
    from terrain_skeleton.core.structure.crossings import band_crossings
    rng = np.random.default_rng(5)
    rings, segments, base = [], [], 0
    for k in range(6):
        t = np.sort(rng.uniform(0, 2 * np.pi, 60 + 20 * k))
        r = 100.0 - 14.0 * k + 4.0 * np.sin(5 * t + k)
        ring = np.column_stack([r * np.cos(t), r * np.sin(t)])
        rings.append(ring)
        i = np.arange(len(ring))
        segments.append(np.column_stack([base + i, base + (i + 1) % len(ring)]))
        base += len(ring)
    segments = np.concatenate(segments)
    free = rng.uniform(-110, 110, (400, 2))
    xy = np.concatenate(rings + [free])
    ring_level = np.repeat(np.arange(6), [len(r) for r in rings])
    band = rng.integers(0, 6, len(free))                       # free node k: band (k-1, k); 0: (0, -1)
    levels = np.concatenate([np.column_stack([ring_level, np.where(ring_level > 0, ring_level - 1, -1)]),
                             np.column_stack([band, np.where(band > 0, band - 1, -1)])])
    n = len(xy) - len(free)
    a = np.concatenate([n + np.arange(400), rng.integers(0, n, 200), segments[:50, 0]])
    b = np.concatenate([n + rng.permutation(400), n + rng.integers(0, 400, 200), segments[:50, 1]])
    # through a contour vertex exactly: from a free node to the far side of a vertex
    v = rng.integers(0, n, 50)
    xy = np.concatenate([xy, 2 * xy[v] - xy[n:n + 50]])
    levels = np.concatenate([levels, levels[n:n + 50]])
    a = np.concatenate([a, n + np.arange(50)])
    b = np.concatenate([b, len(xy) - 50 + np.arange(50)])
    got = band_crossings(xy, levels, segments)(a, b)
    seg_level = ring_level[segments[:, 0]]
    truth = np.zeros(len(a), dtype=bool)
    for q in range(len(a)):
        lv = levels[a[q]]
        s = segments[np.isin(seg_level, lv) if lv.min() >= 0 else slice(None)]
        k = len(s)
        truth[q] = segments_meet(np.repeat(xy[a[q]][None], k, 0), np.repeat(xy[b[q]][None], k, 0),
                                 xy[s[:, 0]], xy[s[:, 1]]).any()
    assert 0.2 < truth.mean() < 0.9             # (both answers are many)
    np.testing.assert_array_equal(got, truth)


@pytest.mark.gdal
def test_structure_lines_report_their_progress_and_can_be_cancelled():
    """After the last level the structure lines say how far they are (from 0 to 1, never
    back) and stop on ``cancelled`` with no output."""
    from terrain_skeleton.core.model import Cancelled
    pytest.importorskip("osgeo", reason="the analytic terrains are contoured by GDAL's Python bindings")
    z, x0, y0 = terrains.grid(terrains.saddle, 600.0, 10.0)
    layers, origin = build_layers(*ring_parts(terrains.contour_parts(z, x0, y0, 10.0, 10.0)))
    fractions, levels_done = [], []
    run_skeleton(ContoursSource.from_layers(layers, origin), Params(), _Tables(),
                 progress=lambda done, total, n: levels_done.append(done),
                 structure_stage=lambda f: fractions.append((levels_done[-1], f)))
    assert fractions and fractions[0][1] == 0.0 and fractions[-1][1] == 1.0
    assert {done for done, _ in fractions} == {levels_done[-1]}        # all after the last level
    f = [v for _, v in fractions]
    assert f == sorted(f) and len(set(f)) == len(f) >= 4          # each share once
    fractions.clear()
    w = _Tables()
    with pytest.raises(Cancelled):
        run_skeleton(ContoursSource.from_layers(layers, origin), Params(), w,
                     structure_stage=lambda f: fractions.append((0, f)),
                     cancelled=lambda: bool(fractions) and fractions[-1][1] > 0.0)
    assert "valleys" not in w.t and 0.0 < fractions[-1][1] < 1.0
