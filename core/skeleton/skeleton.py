"""One layer: triangulation, crust/skeleton labels, residuals, classes, pruning, branches.

SPEC §3–§9. :func:`process_layer` is the per-layer stage: one :class:`ContourLayer` in, one
:class:`LayerResult` out, independent of every other layer, so layers can run in parallel.
"""
from __future__ import annotations

import numpy as np

from ..domain import disc_inside
from ..geometry import SegmentGrid, clip_segments, edge_keys, union_labels
from ..model import END, PIT, SUMMIT, Branches, ContourLayer, LayerResult, LevelSurface, Nodes, Params
from ..report import LevelReport, StageClock
from .branches import build_branches, close_rings, node_of, with_nodes
from .crust import Triangulation, points_crust, triangulation
from .graph import (
    STRICT_INSIDE,
    LayerContext,
    contour_faces,
    faces,
    in_spatial_order,
    innermost_rings,
    node_table,
    sampling_bulge,
)
from .medial import MEDIAL_ROUNDS, medial_splits
from .residual import classify, potential_residual
from .sampling import Samples, densify, drop_repeats, insert_samples, join_pieces

#: Voronoi edges shorter than this fraction of their circumradius are collapsed (SPEC §3)
REL_COLLAPSE = 1e-5


# --------------------------------------------------------------------------------------------
# the per-layer stage

def skeleton_graph(s: Samples, tri: Triangulation, crust: np.ndarray, extent, tol):
    """Skeleton edges: Voronoi edges dual to non-crust interior Delaunay edges, zero-length ones
    collapsed, hull rays dropped, edges clipped to the data extent.

    Returns
    -------
    coords : (k, 2) Voronoi vertices (triangle circumcentres, then clip points)
    n_tri_vertices : int, vertices below this index are circumcentres (``vertex_triangle``)
    vertex_triangle : (n_tri_vertices,) a triangle whose circumcentre the vertex is
    u, v : (s,) skeleton edges
    p, q : (s,) their dual Delaunay edges
    collapsed : (vertex, p, q) of the zero-length skeleton edges: the vertex they collapsed into
        and their dual Delaunay edges (the medial axis of a circle is such a single vertex)
    edge_triangle : (s,) a triangle at each skeleton edge (its face is the edge's face)
    dual : (s,) the place of each skeleton edge's dual among the non-crust interior Delaunay
        edges (``~crust & (tri.right >= 0)``, in their order)
    triangle_vertex : (t,) the skeleton vertex of each triangle's circumcentre
    """
    sk = ~crust & (tri.right >= 0)
    left, right = tri.left[sk], tri.right[sk]
    p, q = tri.p[sk], tri.q[sk]
    c = tri.centres
    nt = len(c)
    # zero length: coincident circumcentres of co-circular samples, up to the rounding of the
    # samples, which moves a circumcentre by about eps·R²/edge² (REL_COLLAPSE·R covers it)
    zero = np.hypot(*(c[left] - c[right]).T) <= tol + REL_COLLAPSE * np.minimum(tri.radii[left], tri.radii[right])
    if zero.any():
        rep = union_labels(left[zero], right[zero], nt)
    else:
        rep = np.arange(nt)
    used, vid = np.unique(rep, return_inverse=True)
    collapsed = (vid[left[zero]], p[zero], q[zero])
    u, v = vid[left[~zero]], vid[right[~zero]]
    p, q, et, dual = p[~zero], q[~zero], left[~zero], np.flatnonzero(~zero)
    _, first = np.unique(edge_keys(u, v, len(used)), return_index=True)
    first.sort()
    u, v, p, q, et, dual = u[first], v[first], p[first], q[first], et[first], dual[first]
    coords = c[used]
    lo, hi = extent
    outside = np.any((coords < lo) | (coords > hi), axis=1)
    cut = outside[u] | outside[v]
    if cut.any():
        ci = np.flatnonzero(cut)
        keep, a2, b2 = clip_segments(coords[u[ci]], coords[v[ci]], lo, hi)
        extra = []
        nv = len(coords)
        uu, vv = u.copy(), v.copy()
        mu = outside[u[ci]] & keep
        mv = outside[v[ci]] & keep
        uu[ci[mu]] = nv + np.arange(mu.sum())
        extra.append(a2[mu])
        nv += mu.sum()
        vv[ci[mv]] = nv + np.arange(mv.sum())
        extra.append(b2[mv])
        coords = np.concatenate([coords] + extra)
        alive = np.ones(len(u), dtype=bool)
        alive[ci[~keep]] = False
        u, v, p, q, et, dual = uu[alive], vv[alive], p[alive], q[alive], et[alive], dual[alive]
        keep = ~(np.hypot(*(coords[u] - coords[v]).T) <= tol)         # (not degenerate)
        u, v, p, q, et, dual = u[keep], v[keep], p[keep], q[keep], et[keep], dual[keep]
    return coords, len(used), used, u, v, p, q, collapsed, et, dual, vid


def _empty_result(layer: ContourLayer, stats) -> LayerResult:
    z2 = np.zeros((0, 2))
    return LayerResult(layer.elevation, layer.index, Branches.empty(), Branches.empty(),
                       z2, np.zeros(1, dtype=np.int64), np.zeros(0, dtype=bool),
                       np.zeros(0, dtype=np.int64), z2, z2, z2, np.zeros(0), z2,
                       LevelReport.of(layer.elevation, layer.index, **stats))


#: share of a level's time done at the end of each stage (measured on one level of 10^5-10^6
#: vertices), for the progress inside a level
STAGE_DONE = {"samples": 0.08, "triangulation": 0.38, "graph": 0.40, "faces": 0.62, "rings": 0.86,
              "branches": 0.97}


def process_layer(layer: ContourLayer, params: Params, context: LayerContext, check=None,
                  progress=None) -> LayerResult:
    """Skeleton of one layer and its terrain graph (SPEC §2–§9, §15).

    Parameters
    ----------
    layer : ContourLayer, local coordinates
    params : Params
    context : LayerContext: the data extent (skeleton edges are clipped to it), tolerances,
        the data domain and the raw neighbour levels below and above (None at the ends), whose
        samples decide which side of this level each face lies on
    check : callable or None, called between stages (and densification rounds); it raises
        to stop the work (cancellation)
    progress : callable or None, called as ``progress(fraction)`` after each stage with the
        share of the level's work done (:data:`STAGE_DONE`): a level of millions of vertices
        takes minutes
    """
    extent, tol, min_length = context.extent, context.tol, context.min_length
    if min_length is None:
        min_length = 10.0 * tol
    check = check or (lambda: None)
    clock = StageClock()
    done = progress or (lambda fraction: None)
    stats: dict = dict(elevation=layer.elevation, parts=layer.n_parts)
    if params.mode == "lines":
        layer, repeated, trimmed = drop_repeats(layer, tol)
        stats.update(repeated_parts=repeated, trimmed_parts=trimmed)
        layer, joined = join_pieces(layer, tol)
        stats["joined_pieces"] = joined
        s, tree = densify(layer, tol, min_length, check=check, return_tree=True)
        check()
        clock.lap("contours")
        stats.update(s.stats)
        if len(s.xy) < 3:
            stats["skipped"] = "fewer than three distinct samples"
            return _empty_result(layer, stats)
        crust_s = s
        if params.medial_sampling:
            s, medial, rounds = _medial_sampling(layer, s, params, tol, min_length, check, tree)
            clock.lap("medial sampling")
        del tree                         # (only the medial rounds ask it)
        done(STAGE_DONE["samples"])
        try:
            tri = triangulation(s.xy)
        except ValueError as exc:
            if s is crust_s:
                stats["skipped"] = str(exc)
                return _empty_result(layer, stats)
            # the refined samples lie on the segments of the first ones, which did span
            # triangles: never seen; the level without medial sampling then
            s, medial, rounds = crust_s, 0, 0
            try:
                tri = triangulation(s.xy)
            except ValueError as exc:
                stats["skipped"] = str(exc)
                return _empty_result(layer, stats)
        clock.lap("triangulation")
        if params.medial_sampling:
            first = crust_s.stats
            stats.update(s.stats)        # the Gabriel densification of the refined contours
            # counted against the input, not the refined contours: samples = input (distinct)
            # + Gabriel's + the medial ones
            distinct = first["input_samples"] - first["merged_samples"]
            stats.update(medial_samples=medial, medial_rounds=rounds, input_samples=first["input_samples"],
                         merged_samples=first["merged_samples"],
                         added_samples=max(0, len(s.xy) - distinct - medial))
        n = len(s.xy)
        dkeys = edge_keys(tri.p, tri.q, n)
        skeys = edge_keys(s.seg[:, 0], s.seg[:, 1], n)
        crust = np.isin(dkeys, skeys)
        stats["missing_segments"] = int(len(np.unique(skeys)) - crust.sum())
        crust_closed = s.closed
        crust_coords, crust_offsets = close_rings(crust_s.parts_xy, crust_s.parts_offsets, crust_closed)
        crust_cid = np.asarray(layer.contour_id, dtype=np.int64)
        part_cid = crust_cid
    else:
        try:
            xy, tri, crust, s, (order, offs, closed), pstats = points_crust(layer, params, tol)
        except ValueError as exc:
            stats["skipped"] = str(exc)
            return _empty_result(layer, stats)
        stats.update(pstats)
        clock.lap("crust")
        crust_coords, crust_offsets = close_rings(xy[order], offs, closed)
        crust_closed = closed
        crust_cid = np.full(len(closed), -1, dtype=np.int64)
        part_cid = np.full(len(s.closed), -1, dtype=np.int64)
    done(STAGE_DONE["triangulation"])
    check()
    coords, n_tv, vtri, u, v, p, q, (zv, zp, zq), etri, dual, tri_vertex = skeleton_graph(s, tri, crust, extent, tol)
    clock.lap("skeleton")
    done(STAGE_DONE["graph"])
    # faces and their side (SPEC §15): the landform of each skeleton edge and collapsed point
    edge_part = np.where(s.part[tri.p] == s.part[tri.q], s.part[tri.p], -1)
    tri_bounded = None
    if context.domain is not None:
        # a disc through the level's samples on the domain's border bulges beyond their chord
        # by up to the bulge of its longest segment (not a length set by the threshold: the
        # kept skeleton must shrink as the threshold grows)
        seg = s.xy[s.seg[:, 1]] - s.xy[s.seg[:, 0]]
        spacing = float(np.hypot(*seg.T).max()) if len(seg) else 0.0
        tri_bounded = disc_inside(tri.centres, tri.radii, context.domain,
                                  allowance=sampling_bulge(tri.radii, spacing))
    # the walking direction of each contour segment's Delaunay edge (which side of an open line
    # the plane behind it lies on)
    nsam = np.int64(len(s.xy))
    forward = np.isin(tri.p.astype(np.int64) * nsam + tri.q, s.seg[:, 0].astype(np.int64) * nsam + s.seg[:, 1]) \
        if len(s.seg) else None
    fc = faces(tri, crust, edge_part, len(s.closed), tri.locate, context.below, context.above, tol,
               bounded=tri_bounded, edge_forward=forward)
    tri_landform = fc.landform
    landform = tri_landform[etri]
    clock.lap("faces")
    # data domain: a vertex's empty disc must lie inside it; clip points lie outside the extent
    vertex_bounded = np.full(len(coords), context.domain is None)
    if tri_bounded is not None:
        vertex_bounded[:n_tv] = tri_bounded[vtri]
    bounded = vertex_bounded[u] & vertex_bounded[v]
    # an edge across a contour segment of its level lies in no face (a sliver's circumcentre
    # beyond it, at the data's border): it depends on what the data does not show
    b_idx = np.flatnonzero(bounded) if len(s.seg) else np.zeros(0, dtype=np.int64)
    if params.mode == "lines" and stats.get("non_gabriel", 1) == 0 and stats.get("missing_segments", 1) == 0:
        risky = crossing_suspects(tri.radii, vtri, tri_vertex, len(coords))
        b_idx = b_idx[risky[u[b_idx]] | risky[v[b_idx]]]
    if len(b_idx):
        sa, sb = s.xy[s.seg[:, 0]], s.xy[s.seg[:, 1]]
        qa, qb = coords[u[b_idx]], coords[v[b_idx]]
        # (bounded edges lie inside the domain: their extent is the data's, not the far
        # circumcentres' of the unbounded ones)
        every = np.concatenate([qa, qb, s.xy])
        lo, hi = every.min(axis=0), every.max(axis=0)
        grid = SegmentGrid(sa, sb, bounded_edges_cell(np.hypot(*(sb - sa).T), len(b_idx), hi - lo),
                           bounds=(lo, hi))
        bounded[b_idx[grid.crosses(qa, qb)]] = False
    clock.lap("bounded edges")
    residual = potential_residual(s, p, q)
    zkept = zv[(potential_residual(s, zp, zq) >= params.residual_threshold) & vertex_bounded[zv]]
    # the classes of every non-crust interior Delaunay edge: the skeleton edges' and the
    # internal chords of the rings (innermost_rings)
    sk = ~crust & (tri.right >= 0)
    sk_cls = classify(s, tri.p[sk], tri.q[sk])
    cls = sk_cls[dual]
    part = np.where(s.part[p] == s.part[q], s.part[p], -1)
    kept = (residual >= params.residual_threshold) & bounded
    clock.lap("skeleton")
    done(STAGE_DONE["faces"])
    # hill tops and pit bottoms: one node per innermost ring, at its largest empty circle
    rings, ring_face, ring_tri = innermost_rings(s, tri, crust, fc, sk_cls)
    side = fc.side[ring_face]
    decided = side != 0
    top_v = tri_vertex[ring_tri[decided]]
    top_kind = np.where(side[decided] > 0, SUMMIT, PIT).astype(np.int8)
    # a summit or pit whose empty disc reaches beyond the data domain is none (SPEC §15)
    inside = vertex_bounded[top_v]
    top_v, top_kind = top_v[inside], top_kind[inside]
    top_v, first = np.unique(top_v, return_index=True)
    top_kind = top_kind[first]
    clock.lap("faces")
    done(STAGE_DONE["rings"])
    check()
    kb, k_start, k_end, k_vbranch = build_branches(
        u[kept], v[kept], coords, residual[kept], cls[kept], part[kept], part_cid,
        landform[kept], bounded[kept], breaks=top_v, return_ends=True)
    check()
    pb, p_start, p_end, _ = build_branches(
        u[~kept], v[~kept], coords, residual[~kept], cls[~kept], part[~kept], part_cid,
        landform[~kept], bounded[~kept], return_ends=True)
    done(STAGE_DONE["branches"])
    kv = np.unique(np.concatenate([u[kept], v[kept]]))
    # a kept vertex with no kept edge: the whole medial axis collapsed to a point (a circle),
    # or the top of a ring whose skeleton is all pruned
    point_v = np.setdiff1d(np.union1d(zkept, top_v), kv)
    extra_v = np.concatenate([point_v, top_v])
    extra_kind = np.concatenate([np.full(len(point_v), END, dtype=np.int8), top_kind])
    node_v, node_kind, node_deg, k_from, k_to = node_table(
        len(coords), u[kept], v[kept], extra_v, extra_kind, k_start, k_end)
    nodes = Nodes(coords[node_v], node_kind, node_deg)
    kb = with_nodes(kb, k_from, k_to)
    pb = with_nodes(pb, node_of(node_v, p_start), node_of(node_v, p_end))
    all_kv = np.concatenate([kv, point_v])
    tv = all_kv[all_kv < n_tv]
    stats.update(triangles=len(tri.simplices), skeleton_edges=len(u), kept_edges=int(kept.sum()),
                 kept_branches=len(kb), pruned_branches=len(pb),
                 unbounded_edges=int((~bounded).sum()),
                 summits=int((node_kind == SUMMIT).sum()), pits=int((node_kind == PIT).sum()),
                 unknown_side_faces=int((fc.side == 0).sum()))
    surface = LevelSurface(tri.points, tri.simplices.astype(np.int32), tri.delaunay.neighbors.astype(np.int32),
                           tri.centres, tri.radii, tri_landform,
                           np.ones(len(tri.simplices), dtype=bool) if tri_bounded is None
                           else np.asarray(tri_bounded, dtype=bool),
                           fc.of_triangle[:len(tri.simplices)].astype(np.int32),
                           contour_faces(tri, crust) if params.mode == "lines" else None)
    # the contour face of each kept vertex that is a circumcentre (for the arcs' filter, SPEC
    # §10; clip points and others: -1), by qhull's walk from the previous vertex's triangle in
    # spatial order: the circumcentres of a band's slivers lie many triangles away from their own
    kv_face = np.full(len(all_kv), -1, dtype=np.int32)
    own = np.flatnonzero(all_kv < n_tv)
    if surface.contour_face is not None:
        at = in_spatial_order(lambda pts: tri.locate(pts, rel_eps=STRICT_INSIDE), coords[all_kv[own]])
        kv_face[own] = np.where(at >= 0, surface.contour_face[np.maximum(at, 0)], -1)
    clock.lap("branches")
    stats["seconds"] = clock.items()
    return LayerResult(layer.elevation, layer.index, kb, pb, np.asarray(crust_coords, dtype=float),
                       np.asarray(crust_offsets, dtype=np.int64), crust_closed, crust_cid,
                       s.xy, coords[all_kv], coords[tv], tri.radii[vtri[tv]], coords[point_v],
                       LevelReport.of(layer.elevation, layer.index, **stats),
                       nodes=nodes, kept_vertex_branch=k_vbranch[all_kv],
                       kept_vertex_node=node_of(node_v, all_kv), kept_vertex_face=kv_face, surface=surface)


def bounded_edges_cell(seg_length: np.ndarray, n_queries: int, span: np.ndarray) -> float:
    """The cell of the bounded edges' :class:`SegmentGrid`: the median contour segment, or
    wider when there are few edges to test, so that the grid has about 3·√(queries ·
    segments) cells (its table costs one step per cell, its queries about 9 steps per piece
    of a cell each; the answers do not depend on the cell).

    Parameters
    ----------
    seg_length : (s,) lengths of the contour segments
    n_queries : number of skeleton edges to test
    span : (2,) width and height of the grid's extent
    """
    h = float(np.median(seg_length))
    cells = 3.0 * np.sqrt(float(n_queries) * len(seg_length))
    area = float(span[0]) * float(span[1])
    return max(h, float(np.sqrt(area / cells))) if cells > 0 and area > 0 else h


def crossing_suspects(radii: np.ndarray, vertex_triangle: np.ndarray, triangle_vertex: np.ndarray,
               n_vertices: int) -> np.ndarray:
    """(k,) bool: skeleton vertices whose edges may cross a contour segment even though every
    contour segment is Gabriel and a Delaunay edge.

    A Voronoi edge dual to pq that crossed segment ab at x would make the circle around x
    through p and q empty, so within min(|xa|, |xb|) of x: inside ab's diametral circle, which
    holds no sample but a and b when ab is Gabriel (SPEC §2). That holds for exact
    circumcentres; a flat triangle's vertex is its centroid, a vertex collapsed from several
    triangles (§3) stands for them all, and a clip point is on the extent's border: their
    edges are still tested.

    Parameters
    ----------
    radii : (t,) circumradii (0: a flat triangle)
    vertex_triangle : (c,) a triangle of each circumcentre vertex
    triangle_vertex : (t,) the vertex of each triangle's circumcentre
    n_vertices : skeleton vertices, circumcentres first, then clip points
    """
    risky = np.ones(n_vertices, dtype=bool)
    c = len(vertex_triangle)
    risky[:c] = (np.bincount(triangle_vertex, minlength=c) > 1) | (radii[vertex_triangle] == 0)
    return risky


#: a medial round is given up when its Gabriel densification needs more than this many samples
#: per midpoint (lines that cross or touch)
MEDIAL_DENSIFY_BUDGET = 4


def _medial_sampling(layer, s, params, tol, min_length, check, tree=None):
    """SPEC §14: split contour segments at their midpoints while ``|pq| > ρ·r(pq)`` and
    ``|pq| > L_min``, then make them Gabriel again, at most 8 rounds. r(pq) is found around
    each segment (:func:`densify.segment_radii`): the rounds triangulate nothing, the caller
    triangulates the final samples once. ``tree``: the k-d tree of ``s.xy`` or None.

    Returns the final samples, the samples the rounds added (the medial samples, before
    Gabriel densification of the new segments) and the rounds run.
    """
    added = rounds = 0
    l_min = max(params.medial_min_length, min_length)
    depth = 0                            # halvings used so far (SPEC §14: at most 8)
    while depth < MEDIAL_ROUNDS:
        part, w, mid, m = medial_splits(s, l_min, depth=MEDIAL_ROUNDS - depth, tree=tree)
        if len(part) == 0:
            break
        check()
        # the midpoints keep Gabriel segments Gabriel except next to other lines; where making
        # them Gabriel again needs more than a few samples per midpoint, the lines cross or
        # touch there (r -> 0, SPEC §14 would refine without end): keep the previous round
        budget = len(s.xy) + len(part) + MEDIAL_DENSIFY_BUDGET * len(part) + 64
        layer_new = insert_samples(layer, part, w, mid)
        s_new, tree_new = densify(layer_new, tol, min_length, check=check, max_samples=budget, return_tree=True)
        if s_new.stats.get("over_budget") or s_new.stats.get("non_gabriel", 0) > s.stats.get("non_gabriel", 0):
            break
        rounds += 1
        depth += m
        added += len(part)
        layer, s, tree = layer_new, s_new, tree_new
    return s, added, rounds


