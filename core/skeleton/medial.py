"""Samples for the medial axis (SPEC §14): the contour segments too long for the medial axis
of sparse contours, found by the circumradii of the Delaunay triangles beside each segment
(without triangulating), and split into equal pieces.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .sampling import Samples

#: §14: split a contour segment longer than this times the smaller circumradius beside it
MEDIAL_RHO = 0.4
MEDIAL_ROUNDS = 8
#: a number of halvings within this of an integer is that integer
_TIE = 1e-9


def medial_splits(s: Samples, min_length: float, rho: float = MEDIAL_RHO, depth: int = 1, tree=None):
    """Contour segments too long for the medial axis (SPEC §14): ``|pq| > ρ·r(pq)`` and
    ``|pq| > L_min``, r(pq) the smaller circumradius of the Delaunay triangles beside pq.

    With ``depth`` > 1 a segment is cut at once into the 2**m equal pieces that m repeated
    midpoint splits would give with r(pq) unchanged (m ≤ depth the smallest with
    ``|pq| / 2**m ≤ max(ρ·r, L_min)``), so that a few rounds do the work of eight. A ratio
    within 1e-9 of a power of two counts as that power (contours traced on a grid make exact
    ties, which rounding would otherwise decide).

    r(pq) comes from :func:`segment_radii`, which finds the triangles beside each segment
    without triangulating the samples (``tree``: a cKDTree of ``s.xy`` or None).

    Returns
    -------
    part : (k,) int, the part of each new point
    w : (k,) float, its boundary potential along that part
    xy : (k, 2) float, the point (on the segment)
    m : int, the largest number of halvings of a segment (0 when none is split)
    """
    sa, sb, sp = s.seg[:, 0], s.seg[:, 1], s.seg_part
    length = np.hypot(*(s.xy[sb] - s.xy[sa]).T)
    # without per-segment potentials only segments whose samples are the part's own (a sample
    # shared by touching parts carries the other part's potential)
    own = True if s.seg_w is not None else (s.part[sa] == sp) & (s.part[sb] == sp)
    # only radii that can split a segment are sought (r < |pq| / ρ, |pq| > L_min)
    cand = np.flatnonzero(own & (length > min_length))
    r = np.full(len(sa), np.inf)
    r[cand] = segment_radii(s.xy, sa[cand], sb[cand], length[cand] / rho, tree=tree)
    split = cand[length[cand] > rho * r[cand]]
    if len(split) == 0:
        return (np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 2)), 0)
    with np.errstate(divide="ignore"):
        m = np.ceil(np.log2(length[split] / np.maximum(rho * r[split], min_length)) - _TIE)
    m = np.clip(np.nan_to_num(m, nan=1.0, posinf=depth), 1, max(depth, 1)).astype(np.int64)
    pieces = np.left_shift(1, m)
    seg = np.repeat(split, pieces - 1)
    k = np.repeat(pieces, pieces - 1)
    first = np.cumsum(pieces - 1) - (pieces - 1)
    j = np.arange(len(seg)) - np.repeat(first, pieces - 1) + 1
    t = j / k
    if s.seg_w is not None:                # the segment's own potentials along its part
        wa, wb = s.seg_w[seg, 0], s.seg_w[seg, 1]
    else:
        wa, wb = s.W[sa[seg]], s.W[sb[seg]]
    wb = np.where(wb > wa, wb, s.perimeter[sp[seg]])          # the closing segment of a ring
    xy = s.xy[sa[seg]] + t[:, None] * (s.xy[sb[seg]] - s.xy[sa[seg]])
    return sp[seg], wa + t * (wb - wa), xy, int(m.max())


#: a sample closer to a disc's centre than this fraction of its radius lies inside it; nearer the
#: circle it is on it (co-circular: the same radius whichever triangle a triangulation picks)
_INSIDE = 1.0 - 1e-9


def segment_radii(xy: np.ndarray, sa: np.ndarray, sb: np.ndarray, reach, tree=None):
    """For each segment pq of samples ``xy``, the smaller circumradius of the Delaunay triangles
    beside it where it is below ``reach``, without triangulating (SPEC §14's r(pq)).

    The circles through p and q have their centres on pq's bisector, at a signed offset t
    along its left normal; a sample x = (u, v) in pq's frame (origin at the midpoint, half
    length h) lies on the circle of offset t(x) = (u² + v² − h²) / (2v), and a left sample
    (v > 0) is inside the circle of offset t iff t > t(x), a right one iff t < t(x). The
    Delaunay triangle beside pq on the left has the left sample of least t(x), and its circle
    is empty (which also makes pq a Delaunay edge); radius √(h² + t²). Co-circular samples give
    the same radius whichever triangle a triangulation picks.

    Parameters
    ----------
    xy : (n, 2) float array, distinct samples
    sa, sb : (s,) int arrays, segment ends
    reach : float or (s,) float array, the largest radius of interest (≥ |pq| / 2; a few
        times |pq|: samples within 1e-9 of it of a circle count as on it)
    tree : cKDTree of ``xy`` or None

    Returns
    -------
    radius : (s,) float array; inf where pq is not a Delaunay edge, or where neither triangle
        beside it has a radius below ``reach``

    Notes
    -----
    Per side, the circle of radius ``reach`` through p and q is probed first: the sample
    nearest to its centre (a k-d tree query) is inside it when some sample is. A left sample
    inside gives a smaller circle; the sample nearest to that circle's centre replaces it while
    it lies inside, each step lowering t strictly, until the circle is empty. A right sample in
    a left circle lies in every smaller one: no empty circle on that side, so pq is no Delaunay
    edge (or, in the first probe, neither triangle is below ``reach``). A few queries per
    segment, O(s log n).
    """
    xy = np.asarray(xy, dtype=float)
    sa = np.asarray(sa, dtype=np.int64)
    sb = np.asarray(sb, dtype=np.int64)
    s, n = len(sa), len(xy)
    radius = np.full(s, np.inf)
    if s == 0 or n < 3:
        return radius
    tree = cKDTree(xy) if tree is None else tree
    mid = 0.5 * (xy[sa] + xy[sb])
    d = xy[sb] - xy[sa]
    length = np.hypot(*d.T)
    h2 = 0.25 * length * length
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = d / length[:, None]
    nx = np.column_stack([-ux[:, 1], ux[:, 0]])
    reach = np.broadcast_to(np.asarray(reach, dtype=float), (s,))
    far = np.sqrt(np.maximum(reach * reach - h2, 0.0))
    blocked = ~(length > 0)
    found = np.zeros((2, s), dtype=bool)
    best = np.zeros((2, s))
    for k, sign in enumerate((1.0, -1.0)):
        todo = np.flatnonzero(~blocked)
        t = sign * far[todo]
        first = True
        while len(todo):
            centre = mid[todo] + t[:, None] * nx[todo]
            r = np.sqrt(h2[todo] + t * t)
            dist, j = tree.query(centre, k=1)
            inside = dist < r * _INSIDE
            done = ~inside if not first else np.zeros(len(todo), dtype=bool)
            found[k, todo[done]] = True
            best[k, todo[done]] = t[done]
            rel = xy[j] - mid[todo]
            u = (rel * ux[todo]).sum(axis=1)
            v = (rel * nx[todo]).sum(axis=1)
            with np.errstate(divide="ignore", invalid="ignore"):
                tj = (u * u + v * v - h2[todo]) / (2.0 * v)
            same_side = inside & (sign * v > 0)
            other = inside & ~same_side
            # a sample inside on the open segment or across it: no empty circle on this side
            if not first:
                blocked[todo[other]] = True
            go = same_side & (sign * tj < sign * t)
            todo, t = todo[go], tj[go]
            first = False
    r_side = np.sqrt(h2[None, :] + best * best)
    radius = np.where(found, r_side, np.inf).min(axis=0)
    return np.where(blocked | ~(radius < reach), np.inf, radius)
