"""Arcs between consecutive levels (SPEC §10, §15): each kept-skeleton vertex joined to the
nearest kept vertex of the level below whose arc crosses no contour of either level."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..geometry import SegmentGrid
from ..model import Arcs, LayerResult
from .graph import contour_face_of

NO_ARCS = Arcs(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0))


#: arcs try this many nearest kept vertices of the layer below (SPEC §15)
ARC_CANDIDATES = 8
#: ... then, for the vertices still without one, this many nearest (a wider search: see
#: docs/structure-lines.md)
ARC_CANDIDATES_WIDE = 64


#: the wide search tests its candidates in blocks of ranks, the first this wide, each next one
#: twice the last (one call of the crossing test per block, not per rank)
WIDE_FIRST_BLOCK = 1
#: ... and at most about this many candidate pairs at a time (its memory)
WIDE_PAIRS = 1 << 18


def wide_blocks(n: int) -> list[int]:
    """Widths of the blocks of ranks the wide search tests at once, ``n`` ranks in all: 1, 2,
    4, ... (:data:`WIDE_FIRST_BLOCK`, doubling), the last one what is left (blocks grow as the
    vertices left fall, and the :class:`Shadows` of one block serve the next)."""
    out, width = [], WIDE_FIRST_BLOCK
    while n > 0:
        out.append(min(width, n))
        n -= out[-1]
        width *= 2
    return out


def contour_segments(lay: LayerResult):
    """(s, 2) start and end points of the contour segments of a layer result's crust."""
    c, off = lay.crust_coords, lay.crust_offsets
    if len(c) < 2:
        return np.zeros((0, 2)), np.zeros((0, 2))
    inner = np.ones(len(c) - 1, dtype=bool)
    inner[off[1:-1] - 1] = False                    # no segment from one part to the next
    idx = np.flatnonzero(inner)
    return c[idx], c[idx + 1]


def marked(n: int, parts) -> np.ndarray:
    """The distinct values (in 0 .. n - 1, ascending) of the arrays ``parts`` yields:
    ``np.unique`` of their union without the sort, part by part (millions of candidates of a
    few hundred thousand vertices)."""
    seen = np.zeros(n, dtype=bool)
    for ids in parts:
        seen[np.ravel(ids)] = True
    return np.flatnonzero(seen)


def apart(fu: np.ndarray, fv: np.ndarray) -> np.ndarray:
    """(k,) bool: both ends strictly inside a face of the level, and not the same face."""
    return (fu >= 0) & (fv >= 0) & (fu != fv)


#: each kept vertex remembers the last this many contour segments that its candidates' arcs
#: were found to cross (:class:`Shadows`)
REMEMBERED = 4


class Shadows:
    """The crossing test of candidate arcs, remembering for each kept vertex of the upper level
    (a row) the contour segments its earlier candidates' arcs crossed.

    A candidate behind one of them (its arc crosses that segment, by the exact test of
    :meth:`SegmentGrid.crosses`) crosses, and the grid is not asked: the candidates of a vertex
    mostly lie beyond the same few contour segments (on Nepal nine in ten of the arcs the grid
    would find crossing). The answers are those of :meth:`SegmentGrid.crosses` alone.
    """

    def __init__(self, rows: int, grid: SegmentGrid, remembered: int = REMEMBERED):
        self.grid = grid
        self.seg = np.full((rows, remembered), -1, dtype=np.int32)
        self.count = np.zeros(rows, dtype=np.int64)

    def crossing(self, row: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(k,) bool: does arc a-b (k, 2) of row ``row`` (k,) cross a contour segment?"""
        bad = np.zeros(len(row), dtype=bool)
        slots = self.seg.shape[1]
        for m in range(slots):                      # the row's latest segment first
            at = np.flatnonzero(~bad)
            at = at[self.count[row[at]] > m]
            seg = self.seg[row[at], (self.count[row[at]] - 1 - m) % slots]
            bad[at] = self.grid.crosses_segment(a[at], b[at], seg)
        test = np.flatnonzero(~bad)
        seg = np.full(len(test), -1, dtype=np.int64)
        cut = self.grid.crosses(a[test], b[test], blocker=seg)
        bad[test] = cut
        self.remember(row[test[cut]], seg[cut])
        return bad

    def remember(self, row: np.ndarray, seg: np.ndarray) -> None:
        """Keep segment ``seg`` (k,) for row ``row`` (k,; rows may repeat), over its oldest."""
        if len(row) == 0:
            return
        order = np.argsort(row, kind="stable")
        row, seg = row[order], seg[order]
        nth = np.arange(len(row)) - np.searchsorted(row, row)       # place among the row's
        self.seg[row, (self.count[row] + nth) % self.seg.shape[1]] = seg
        self.count += np.bincount(row, minlength=len(self.count))


def nearest_first(tree: cKDTree, pts: np.ndarray, k: int) -> np.ndarray:
    """(n,) int: the first of the ``k`` nearest points of ``tree`` to each of ``pts``, as the
    query of ``k`` gives it (its order among equal distances): a query of the 2 nearest, and
    that of ``k`` where the two are equally near (most arcs go to the nearest candidate, so its
    other candidates are asked only for the vertices whose nearest arc crosses)."""
    if k <= 2:
        return tree.query(pts, k=k)[1].reshape(len(pts), k)[:, 0]
    d, near = tree.query(pts, k=2)
    out = near[:, 0].copy()
    tie = np.flatnonzero(d[:, 0] == d[:, 1])
    if len(tie):
        out[tie] = tree.query(pts[tie], k=k)[1][:, 0]
    return out


def layer_arcs(upper: LayerResult, lower: LayerResult) -> Arcs:
    """Join each kept-skeleton vertex of ``upper`` to the nearest one of ``lower`` whose arc
    crosses no contour segment of either level (SPEC §10, §15), among the
    :data:`ARC_CANDIDATES` nearest, then the :data:`ARC_CANDIDATES_WIDE` nearest for the
    vertices left; a vertex with none gets no arc (counted by
    :func:`layer_arcs_counted`)."""
    arcs, _ = layer_arcs_counted(upper, lower)
    return arcs


def layer_arcs_counted(upper: LayerResult, lower: LayerResult):
    """:func:`layer_arcs` and the number of kept vertices of ``upper`` left without an arc."""
    if len(upper.kept_vertices) == 0 or len(lower.kept_vertices) == 0:
        return NO_ARCS, 0
    kc = min(ARC_CANDIDATES, len(lower.kept_vertices))
    tree = cKDTree(lower.kept_vertices)
    closest = nearest_first(tree, upper.kept_vertices, kc)
    ua, ub = contour_segments(upper)
    la, lb = contour_segments(lower)
    sa, sb = np.concatenate([ua, la]), np.concatenate([ub, lb])
    choice = np.full(len(closest), -1, dtype=np.int64)
    uv, lv = upper.kept_vertices, lower.kept_vertices
    allxy = np.concatenate([uv, lv, sa, sb])
    # the grid's cell: the geometric mean of the typical arc and contour segment (the larger
    # of the two made cells that held hundreds of segments where levels lie far apart: 2.3
    # times slower on 8 levels of closed contours, the same on Jacksboro; same answers)
    arc_h = float(np.median(np.hypot(*(lv[closest] - uv).T)))
    seg_h = float(np.median(np.hypot(*(sb - sa).T))) if len(sa) else 0.0
    h = max(float(np.sqrt(arc_h * seg_h)), seg_h, arc_h if seg_h == 0 else 0.0)
    grid = SegmentGrid(sa, sb, h, bounds=(allxy.min(axis=0), allxy.max(axis=0)))
    shadows = Shadows(len(closest), grid)
    bad = shadows.crossing(np.arange(len(closest)), uv, lv[closest])
    choice[~bad] = closest[~bad]
    todo = np.flatnonzero(bad)
    if len(todo) and kc > 1:
        # the vertices whose nearest arc crosses: their kc nearest (the same query's rows)
        _, cand = tree.query(uv[todo], k=kc)
        cand = cand.reshape(len(todo), kc)
        for j in range(1, kc):             # candidate rank (at most 8), each round vectorized
            c = cand[:, j]
            bad = shadows.crossing(todo, uv[todo], lv[c])
            choice[todo[~bad]] = c[~bad]
            todo, cand = todo[bad], cand[bad]
            if len(todo) == 0:
                break
    # the vertices left: the next nearest, up to ARC_CANDIDATES_WIDE, nearest first
    kw = min(ARC_CANDIDATES_WIDE, len(lv))
    if len(todo) and kw > kc:
        _, wide = tree.query(uv[todo], k=kw)
        wide = wide.reshape(len(todo), kw)
        # the wide search's candidates mostly cross: an arc whose ends lie strictly inside
        # different contour faces of one of its levels crosses a contour segment of that level
        # and skips the crossing test (its ends located once, in each level's triangulation;
        # (each level's own faces of its kept vertices came with it: located in its own stage)
        step = max(1, WIDE_PAIRS // (kw - kc))          # rows at a time (memory)
        chunks = [slice(lo, lo + step) for lo in range(0, len(todo), step)]
        near = marked(len(lv), (wide[s, kc:] for s in chunks))
        at = np.full(len(lv), -1, dtype=np.int64)
        at[near] = np.arange(len(near)) + len(todo)
        f_lo = np.concatenate([contour_face_of(lower.surface, uv[todo]), lower.kept_vertex_face[near]])
        # in the upper level only the candidates the lower level's faces leave, of vertices
        # inside a face of the upper level (the others it cannot drop)
        f_up = np.concatenate([upper.kept_vertex_face[todo], np.full(len(near), -1, dtype=np.int64)])
        rows = np.arange(len(todo))

        def left(s: slice) -> np.ndarray:
            w = wide[s, kc:]
            keep = ~apart(f_lo[rows[s], None], f_lo[at[w]]) & (f_up[rows[s], None] >= 0)
            return w[keep]

        ask = marked(len(lv), (left(s) for s in chunks))
        f_up[at[ask]] = contour_face_of(upper.surface, lv[ask])

        def crossing(u: np.ndarray, c: np.ndarray) -> np.ndarray:
            """the vertices of ``todo`` at places u against lower vertices c: crossing?"""
            bad = apart(f_up[u], f_up[at[c]]) | apart(f_lo[u], f_lo[at[c]])
            test = np.flatnonzero(~bad)
            bad[test] = shadows.crossing(todo[u[test]], uv[todo[u[test]]], lv[c[test]])
            return bad

        row = np.arange(len(todo))
        j = kc
        for width in wide_blocks(kw - kc):
            if len(row) == 0:
                break
            hit = np.zeros(len(row), dtype=bool)
            step = max(1, WIDE_PAIRS // width)
            for lo in range(0, len(row), step):
                c = wide[lo:lo + step, j:j + width]
                bad = crossing(np.repeat(row[lo:lo + step], width), c.ravel()).reshape(c.shape)
                h = ~bad.all(axis=1)
                first = np.argmin(bad[h], axis=1)        # the nearest that does not cross
                choice[todo[row[lo:lo + step][h]]] = c[h, first]
                hit[lo:lo + step] = h
            row, wide = row[~hit], wide[~hit]
            j += width
    ok = np.flatnonzero(choice >= 0)
    nearest = choice[ok]
    k = len(nearest)
    arcs = Arcs(upper.kept_vertices[ok], lower.kept_vertices[nearest],
                np.full(k, upper.elevation), np.full(k, lower.elevation),
                np.full(k, upper.index, dtype=np.int64),
                upper.kept_vertex_branch[ok], lower.kept_vertex_branch[nearest],
                upper.kept_vertex_node[ok], lower.kept_vertex_node[nearest])
    return arcs, int(len(closest) - k)
