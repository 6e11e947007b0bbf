"""Structure lines meet only at their ends (SPEC §18, :mod:`~terrain_skeleton.core.structure.separate`):
hand-built valleys and ridges that cross at a shared vertex, step across one another or touch
inside both; the truth is shapely's ``crosses`` on every pair and the cuts worked out by hand."""
from dataclasses import replace

import numpy as np
import shapely

from terrain_skeleton.core.structure import StructureLines
from terrain_skeleton.core.structure.separate import drop_steps, meeting_steps, separate


def lines_of(features, to_line=None, area=None, falling=True):
    """StructureLines of 2D polylines, Z falling along each (valleys) or rising (ridges)."""
    n = len(features)
    coords = [np.zeros((0, 3))]
    for f in features:
        f = np.asarray(f, dtype=float)
        z = 100.0 - np.arange(len(f)) if falling else 100.0 + np.arange(len(f))
        coords.append(np.column_stack([f, z]))
    sizes = [len(f) for f in features]
    offsets = np.concatenate([[0], np.cumsum(sizes, dtype=np.int64)]).astype(np.int64)
    return StructureLines(np.concatenate(coords), offsets,
                          np.asarray(to_line if to_line is not None else [-1] * n, dtype=np.int64),
                          np.ones(n, dtype=np.int64), np.asarray(area if area is not None else np.ones(n), float),
                          np.zeros(sum(sizes), dtype=bool))


def features(lines):
    return [lines.coords[lines.offsets[k]:lines.offsets[k + 1], :2].tolist() for k in range(len(lines))]


def crossing_pairs(*networks, inside=False):
    """Pairs of features (of any of the networks) that shapely says cross (``inside``: whose
    interiors meet at all, also along a length)."""
    geoms = np.array([shapely.linestrings(f) for lines in networks for f in features(lines)])
    i, j = shapely.STRtree(geoms).query(geoms, predicate="intersects" if inside else "crosses")
    if inside:
        meet = shapely.relate_pattern(geoms[i], geoms[j], "T********")
        i, j = i[meet], j[meet]
    return sorted({(int(a), int(b)) for a, b in zip(i, j) if a < b})


def test_a_valley_and_a_ridge_through_one_contour_vertex():
    # an X through the vertex (0, 0) that both lines pass: no proper crossing of two steps
    valleys = lines_of([[(0, 2), (0, 0), (0, -1)]], area=[5.0])
    ridges = lines_of([[(-1, 0), (0, 0), (3, 0)]], area=[2.0], falling=False)
    assert crossing_pairs(valleys, ridges) == [(0, 1)]
    v, r = separate(valleys, ridges)
    assert crossing_pairs(v, r) == []
    # the valley (the larger area) is whole; the ridge loses its shorter step at the vertex
    assert features(v) == features(valleys)
    assert features(r) == [[[0, 0], [3, 0]]]


def test_lines_touching_inside_both_at_a_vertex_are_split_there():
    # a valley and a ridge that both bend at (0, 0) without passing through one another:
    # their interiors meet there (shapely: they cross); the smaller, the valley, is split at
    # the vertex, nothing left out, its upper part flowing into its lower
    valleys = lines_of([[(-1, 1), (0, 0), (1, 1), (2, 3)]], area=[1.0])
    ridges = lines_of([[(-2, -1), (0, 0), (1, -1)]], area=[4.0], falling=False)
    assert crossing_pairs(valleys, ridges) == [(0, 1)]
    v, r = separate(valleys, ridges)
    assert crossing_pairs(v, r) == [] and features(r) == features(ridges)
    assert features(v) == [[[-1, 1], [0, 0]], [[0, 0], [1, 1], [2, 3]]]
    assert v.to_line.tolist() == [1, -1] and v.coords[:, 2].tolist() == [100.0, 99.0, 99.0, 98.0, 97.0]


def test_a_vertex_on_the_other_lines_step():
    # the ridge passes (0, 0) inside the valley's step (0, 1)-(0, -1), the valley the smaller
    valleys = lines_of([[(0, 1), (0, -1), (0, -3)]], area=[1.0])
    ridges = lines_of([[(-1, -1), (0, 0), (2, 1)]], area=[4.0], falling=False)
    assert crossing_pairs(valleys, ridges) == [(0, 1)]
    v, r = separate(valleys, ridges)
    assert crossing_pairs(v, r) == [] and features(v) == [[[0, -1], [0, -3]]]
    # the ridge the smaller: it loses its shorter step at (0, 0)
    v, r = separate(valleys, lines_of([[(-1, -1), (0, 0), (2, 1)]], area=[0.5], falling=False))
    assert crossing_pairs(v, r) == [] and features(v) == features(valleys)
    assert features(r) == [[[0, 0], [2, 1]]]


def test_a_tributary_stepping_across_its_receiver():
    # receiver 0 down x = 0 to the confluence (0, 0), line 2 below it; tributary 1 steps
    # from (-2, 3) across x = 0 to (1, 2), then back to the confluence
    valleys = lines_of([[(0, 5), (0, 3), (0, 0)], [(-3, 3), (-2, 3), (1, 2), (0, 0)], [(0, 0), (0, -4)]],
                       to_line=[2, 2, -1], area=[3.0, 1.0, 5.0])
    ridges = lines_of([], falling=False)
    assert crossing_pairs(valleys) == [(0, 1)]
    v, r = separate(valleys, ridges)
    assert crossing_pairs(v) == [] and len(r) == 0
    # the tributary (smaller area) joins its receiver where its step crosses it, at (0, 7/3)
    # (worked by hand): its part above ends there and flows into the receiver's part below
    # the point; the receiver is split there, its upper part flowing into its lower; the
    # tributary's part below the crossing (a gap: it would cross back) still flows into the
    # line below the confluence; the network stays a tree
    assert np.allclose(sum(features(v), []), sum([[[0, 5], [0, 3], [0, 7 / 3]], [[0, 7 / 3], [0, 0]],
                                                  [[-3, 3], [-2, 3], [0, 7 / 3]], [[1, 2], [0, 0]],
                                                  [[0, 0], [0, -4]]], []))
    assert [len(f) for f in features(v)] == [3, 2, 3, 2, 2]
    assert v.to_line.tolist() == [1, 4, 1, 4, -1]
    # the meeting point's height is the receiver's there (99 at (0, 3), 98 at (0, 0))
    assert v.coords[2, 2] == v.coords[3, 2] == v.coords[7, 2] == 99 - 2 / 9


def test_ridges_crossing_within_their_network():
    ridges = lines_of([[(0, 0), (4, 0), (4, 4)], [(2, -2), (2, 2), (0, 3)]], area=[2.0, 1.0], falling=False)
    assert crossing_pairs(ridges) == [(0, 1)]
    v, r = separate(lines_of([]), ridges)
    assert crossing_pairs(r) == [] and len(v) == 0
    # the smaller ridge joins the larger at (2, 0), at its height there (100.5, rising from 100
    # at (0, 0) to 101 at (4, 0)), above its own 100 at (2, -2): the flow on the turned terrain
    # climbs into the larger ridge's part beyond the point; its part beyond the crossing stays
    assert features(r) == [[[0, 0], [2, 0]], [[2, 0], [4, 0], [4, 4]], [[2, -2], [2, 0]], [[2, 2], [0, 3]]]
    assert r.to_line.tolist() == [1, -1, 1, -1]
    assert r.coords[:, 2].tolist() == [100, 100.5, 100.5, 101, 102, 100, 100.5, 101, 102]


def test_a_tributary_through_its_receivers_vertex_joins_there():
    # valleys met exactly at a vertex both pass, (0, 0), as on grid-derived contours: the
    # tributary's upper part ends there, at the receiver's height (98), and flows into the
    # receiver's part below the vertex; its step on from the vertex is left out (its part
    # below would otherwise begin on the receiver, linked elsewhere), here all it had below
    valleys = lines_of([[(0, 3), (0, 1), (0, 0), (0, -3)], [(-2, 1), (-1, 0.5), (0, 0), (2, -1)]],
                       area=[5.0, 1.0])
    v, _ = separate(valleys, lines_of([], falling=False))
    assert crossing_pairs(v) == []
    assert features(v) == [[[0, 3], [0, 1], [0, 0]], [[0, 0], [0, -3]], [[-2, 1], [-1, 0.5], [0, 0]]]
    assert v.to_line.tolist() == [1, -1, 1]
    assert v.coords[:, 2].tolist() == [100, 99, 98, 98, 97, 100, 99, 98]


def test_a_tributary_that_would_rise_to_its_receiver_keeps_the_gap():
    # the receiver runs from 100 down to 98 across x = 0; at the crossing it is at 99.5, above
    # the tributary's 99 at (-1, 1): joining there would make the tributary rise, so it is
    # cut with a gap, its part above ending before the receiver with to_line NULL
    receiver = [[0, 3], [0, -1], [0, -5]]
    valleys = lines_of([receiver, [(-2, 1), (-1, 1), (1, 1)]], area=[5.0, 1.0])
    valleys = replace(valleys, coords=valleys.coords * [1, 1, 0] + np.array([[0, 0, 1]]) *
                      np.array([100, 99, 98, 100, 99, 98.5])[:, None])
    v, _ = separate(valleys, lines_of([], falling=False))
    assert crossing_pairs(v) == []
    assert features(v) == [receiver, [[-2, 1], [-1, 1]]]
    assert v.to_line.tolist() == [-1, -1]


def test_a_valley_crossing_a_ridge_is_not_joined_to_it():
    valleys = lines_of([[(-2, 1), (-1, 1), (1, 1), (2, 0)]], area=[1.0])
    ridges = lines_of([[(0, -3), (0, 0), (0, 3)]], area=[5.0], falling=False)
    v, r = separate(valleys, ridges)
    assert crossing_pairs(v, r) == []
    assert features(r) == features(ridges) and features(v) == [[[-2, 1], [-1, 1]], [[1, 1], [2, 0]]]
    assert v.to_line.tolist() == [-1, -1]


def test_lines_meeting_at_their_ends_are_left_alone():
    # two tributaries and the line below meet at the confluence; a ridge ends on a valley's
    # step and another starts at a valley's inner vertex: all touch where one ends
    valleys = lines_of([[(-1, 2), (0, 1), (0, 0)], [(1, 2), (0, 0)], [(0, 0), (0, -2), (0, -4)]],
                       to_line=[2, 2, -1], area=[1.0, 1.0, 3.0])
    ridges = lines_of([[(3, -1), (0, -1)], [(0, -2), (-2, -3)]], area=[0.1, 0.1], falling=False)
    assert crossing_pairs(valleys, ridges) == []
    v, r = separate(valleys, ridges)
    assert features(v) == features(valleys) and features(r) == features(ridges)
    assert v.to_line.tolist() == [2, 2, -1]


def test_steps_running_along_one_another():
    # a ridge whose only step lies along the valley's: neither end inside the other's
    # interior, but the two run together; the smaller (the ridge) goes
    valleys = lines_of([[(0, 0), (4, 0), (4, -2)]], area=[2.0])
    ridges = lines_of([[(1, 0), (3, 0)]], area=[1.0], falling=False)
    assert crossing_pairs(valleys, ridges) == [] and crossing_pairs(valleys, ridges, inside=True) == [(0, 1)]
    v, r = separate(valleys, ridges)
    assert features(v) == features(valleys) and len(r) == 0


def test_meeting_steps_of_many_random_lines_leave_no_crossing():
    # walks on a grid, each one step east at a time (so none meets itself), many of them
    # through shared grid vertices, across and along one another: after the cuts shapely
    # finds no pair whose interiors meet, and only the steps named were left out (a split
    # keeps every step)
    rng = np.random.default_rng(7)
    feats = []
    for _ in range(80):
        x0, y0 = rng.integers(0, 12, 2)
        n = int(rng.integers(2, 9))
        feats.append(np.column_stack([x0 + np.arange(n), y0 + np.cumsum(rng.integers(-1, 2, n))]).astype(float))
    lines = lines_of(feats, area=rng.permutation(len(feats)).astype(float) + 1)
    assert len(crossing_pairs(lines)) > 30 and len(crossing_pairs(lines, inside=True)) > len(crossing_pairs(lines))
    drop, split = meeting_steps(lines.coords[:, :2], lines.offsets, np.argsort(np.argsort(lines.area)))
    assert len(drop) > 10 and len(split) > 10
    out = drop_steps(lines, drop, split)
    assert crossing_pairs(out, inside=True) == []
    steps = len(lines.coords) - len(lines)
    assert len(out.coords) - len(out) == steps - len(drop)


def test_a_split_ridge_links_its_parts_along_the_flow():
    # ridge 0 rises to P (2, 0), the upper end of ridge 1, written up from its saddle S (0, 0):
    # the flow on the turned terrain runs 0 to P, down 1 to S, then up ridge 2 from S. Split
    # at (1, 0), ridge 1's upper part flows into its lower, which keeps ridge 1's to_line
    coords = np.array([[2.0, 2.0, 5.0], [2.0, 0.0, 9.0],
                       [0.0, 0.0, 1.0], [1.0, 0.0, 4.0], [1.5, 0.0, 6.0], [2.0, 0.0, 9.0],
                       [0.0, 0.0, 1.0], [-2.0, 0.0, 7.0]])
    lines = StructureLines(coords, np.array([0, 2, 6, 8]), np.array([1, 2, -1]), np.ones(3, np.int64),
                           np.array([1.0, 2.0, 3.0]), np.zeros(8, dtype=bool))
    cut = drop_steps(lines, np.zeros(0, dtype=np.int64), np.array([3]))
    assert features(cut) == [[[2, 2], [2, 0]], [[0, 0], [1, 0]], [[1, 0], [1.5, 0], [2, 0]], [[0, 0], [-2, 0]]]
    assert cut.to_line.tolist() == [2, 3, 1, -1]
    # a valley split flows from its upper part into its lower, which keeps the to_line
    valleys = lines_of([[(0, 3), (0, 2), (0, 1), (0, 0)], [(0, 0), (0, -1)]], to_line=[1, -1])
    cut = drop_steps(valleys, np.zeros(0, dtype=np.int64), np.array([1, 2]))
    assert features(cut) == [[[0, 3], [0, 2]], [[0, 2], [0, 1]], [[0, 1], [0, 0]], [[0, 0], [0, -1]]]
    assert cut.to_line.tolist() == [1, 2, 3, -1]


def test_a_flat_tributary_below_its_receiver_keeps_the_gap():
    # a tributary flat at 98 (a filled flat) crossing its receiver where that is at 99: a valley
    # must not rise, so it is cut with a gap, not joined
    valleys = lines_of([[[0, 3], [0, -1]], [(-2, 1), (-1, 1), (1, 1)]], area=[5.0, 1.0])
    valleys = replace(valleys, coords=valleys.coords * [1, 1, 0] + np.array([[0, 0, 1]]) *
                      np.array([100, 98, 98, 98, 98])[:, None])
    v, _ = separate(valleys, lines_of([], falling=False))
    assert crossing_pairs(v) == []
    assert features(v) == [[[0, 3], [0, -1]], [[-2, 1], [-1, 1]]]
    assert v.to_line.tolist() == [-1, -1]
