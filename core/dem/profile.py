"""The profile across a band between two levels: a monotone cubic instead of the TIN's straight
line (the DEM of SPEC §16, beyond it).

A TIN triangle whose corners are contour vertices of two adjacent levels *z0* < *z1* (a
*band triangle*) rises linearly from one contour to the other. Real slopes bend: where the band
below is gentler than the band above (a concave foot) the terrain leaves *z0* more gently than
the straight line and reaches *z1* more steeply, and the reverse on a convex shoulder. The
linear TIN is then too high on concave slopes and too low on convex ones, by a share of the
interval that does not shrink with the contours' spacing.

Across a band triangle the TIN's fraction of the way up, *u* = (h − z0)/Δ, is replaced by the
cubic Hermite profile

    H(u) = u + (a0 − 1)·u(1 − u)² − (a1 − 1)·u²(1 − u)

whose slope at *z0* is a0 times the band's own slope and at *z1* a1 times it. At each contour
vertex the slope of the profile is that of the parabola through the contours on both sides of
it, (w_up·s_dn + w_dn·s_up) / (w_up + w_dn), with s the slopes of the bands below and above
(the mean gradient of the vertex's band triangles on each side) and w their widths (interval
over slope): exact on a parabolic slope whatever its spacing, and the same on both sides of the
contour, so the profile's slope along the fall line is continuous there. a0 is that slope over
the band's own at the vertex (the triangle's corners on *z0*, weighted as the TIN weights
them), and likewise a1. With a0 and a1 within [0, 3] the cubic is monotone (Fritsch & Carlson 1980): the height
stays between the two levels, equals them on the contours (H(0) = 0, H(1) = 1) and so at every
contour vertex, and is continuous across the TIN's edges (on an edge only its two ends weigh).
A vertex without a band on both sides (the highest or lowest level, a crest's contour next to
flat triangles) keeps the straight line there (a = 1). A triangle holding a skeleton point or
with corners on one level or three is linear, but where it shares an edge across the band with
a band triangle it takes that edge's cubic there, faded to the TIN's toward its third corner
(:func:`beside_heights`): the surface is continuous across every edge but those of slivers
along the data edge (a third corner more than one level beyond the band: no contour between
says how the terrain bends there, and the TIN's straight line is kept).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .tin import Tin

#: the largest slope ratio a0, a1 of the profile: within [0, 3] a cubic Hermite segment is
#: monotone (Fritsch & Carlson 1980), so the heights stay within their band
MOST_RATIO = 3.0

PROFILE_CUBIC = "cubic"
PROFILE_LINEAR = "linear"
PROFILES = (PROFILE_CUBIC, PROFILE_LINEAR)


@dataclass(frozen=True)
class BandProfile:
    """The cubic profile of a TIN's band triangles.

    Attributes
    ----------
    band : (t,) bool, the band triangles (corners: contour vertices on two adjacent levels)
    start : (n,) the profile's slope over the band's own at a vertex, for the band above it
    end : (n,) the same for the band below it
    """

    band: np.ndarray
    start: np.ndarray
    end: np.ndarray
    #: (t, 3) bool: the edge opposite each corner of a triangle that is no band triangle is one
    #: of a band triangle beside it, from a vertex of one level to one of the next (None: none)
    beside: np.ndarray | None = None


def triangle_gradients(tin: Tin) -> np.ndarray:
    """(t,) the slope (gradient magnitude) of each TIN triangle; NaN for a zero-area one."""
    s, xy, z = tin.delaunay.simplices, tin.xy, tin.z
    a = xy[s[:, 0]]
    ab, ac = xy[s[:, 1]] - a, xy[s[:, 2]] - a
    dz1, dz2 = z[s[:, 1]] - z[s[:, 0]], z[s[:, 2]] - z[s[:, 0]]
    den = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        gx = (dz1 * ac[:, 1] - dz2 * ab[:, 1]) / den
        gy = (dz2 * ab[:, 0] - dz1 * ac[:, 0]) / den
    return np.hypot(gx, gy)


def band_profile(tin: Tin) -> BandProfile:
    """The profile's slope ratios at every vertex of ``tin`` (made with its vertices' level
    indices)."""
    s = tin.delaunay.simplices
    n = len(tin.xy)
    lv = tin.vertex_level[s]
    lo, hi = lv.min(axis=1), lv.max(axis=1)
    g = triangle_gradients(tin)
    band = (lo >= 0) & (hi == lo + 1) & np.isfinite(g) & (g > 0)
    t = np.flatnonzero(band)
    corner = s[t].ravel()
    below = (lv[t] == lo[t, None]).ravel()            # the corner is on the band's lower level
    slope = np.repeat(g[t], 3)
    rise = np.repeat(tin.z[s[t]].max(axis=1) - tin.z[s[t]].min(axis=1), 3)
    up_n = np.bincount(corner[below], minlength=n)
    dn_n = np.bincount(corner[~below], minlength=n)
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.bincount(corner[below], weights=slope[below], minlength=n) / up_n
        dn = np.bincount(corner[~below], weights=slope[~below], minlength=n) / dn_n
        # the bands' widths (interval over slope), and the slope at the contour of the parabola
        # through the two bands' ends (each band's slope weighted by the other's width)
        w_up = np.bincount(corner[below], weights=rise[below], minlength=n) / up_n / up
        w_dn = np.bincount(corner[~below], weights=rise[~below], minlength=n) / dn_n / dn
        both = (up_n > 0) & (dn_n > 0)
        mean = (w_up * dn + w_dn * up) / (w_up + w_dn)
        start = np.where(both, mean / up, 1.0)
        end = np.where(both, mean / dn, 1.0)
    # the edges that other triangles share with band triangles, across the band
    nb = tin.delaunay.neighbors
    beside = np.zeros(s.shape, dtype=bool)
    other = np.flatnonzero(~band & np.isfinite(g))                 # not a zero-area one
    for j in range(3):                                             # the edge opposite corner j
        o, a, b, c = nb[other, j], lv[other, (j + 1) % 3], lv[other, (j + 2) % 3], lv[other, j]
        # the third corner a skeleton point or a contour vertex next to the band (one further
        # off is a sliver along the data edge across levels with no contour between: linear)
        near = (c < 0) | ((c >= np.minimum(a, b) - 1) & (c <= np.maximum(a, b) + 1))
        beside[other, j] = ((o >= 0) & band[np.maximum(o, 0)] & (a >= 0) & (b >= 0) & (np.abs(a - b) == 1)
                            & near)
    return BandProfile(band, np.clip(start, 0.0, MOST_RATIO), np.clip(end, 0.0, MOST_RATIO), beside)


def profile_heights(tin: Tin, profile: BandProfile, xy: np.ndarray, simplex: np.ndarray,
                    height: np.ndarray) -> np.ndarray:
    """The heights of the TIN (``height`` at points ``xy`` in triangles ``simplex``, -1
    outside) with the cubic profile across its band triangles, and along the edges other
    triangles share with them (:func:`beside_heights`): a new array."""
    out = np.array(height, dtype=float)
    ok = simplex >= 0
    if profile.beside is not None:
        near = ok.copy()
        near[near] = profile.beside[simplex[near]].any(axis=1)
        idx = np.flatnonzero(near)
        if len(idx):
            out[idx] = beside_heights(tin, profile, xy[idx], simplex[idx], out[idx])
    ok[ok] = profile.band[simplex[ok]]
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return out
    s = tin.delaunay.simplices[simplex[idx]]
    z = tin.z[s]
    lam = _barycentric(tin, s, xy[idx])
    z0, z1 = z.min(axis=1), z.max(axis=1)
    low = z == z0[:, None]
    a0 = _weighted(np.where(low, lam, 0.0), profile.start[s], low)
    a1 = _weighted(np.where(low, 0.0, lam), profile.end[s], ~low)
    u = np.clip((out[idx] - z0) / (z1 - z0), 0.0, 1.0)
    w = 1.0 - u
    out[idx] = z0 + (z1 - z0) * (u + (a0 - 1.0) * u * w * w - (a1 - 1.0) * u * u * w)
    return out


def beside_heights(tin: Tin, profile: BandProfile, xy: np.ndarray, simplex: np.ndarray,
                   height: np.ndarray) -> np.ndarray:
    """The heights (k,) at points ``xy`` in triangles ``simplex`` that are no band triangles but
    share an edge across the band with one (``profile.beside``), ``height`` the TIN's there.

    On such an edge, from *p* on *z0* to *q* on *z1*, the band triangle's profile is the cubic
    of its two ends alone: z0 + Δ·H(u), u the share of the way to *q*, with a0 of *p* and a1 of
    *q*. The triangle beside it, with third corner *r*, takes z0 + Δ·H(u) on the line from *r*
    through the point to the edge, mixed with *r*'s height as the TIN mixes them:

        h = (1 − λr)·(z0 + Δ·H(u)) + λr·z(r),    u = λq / (λp + λq)

    which is the TIN's height plus (1 − λr)·Δ·(H(u) − u). It is the band triangle's on the edge
    (continuous across it), the TIN's on the triangle's two other edges (H(0) = 0, H(1) = 1)
    and at *r*, and lies between *r*'s height and the band's two levels. A triangle with
    several such edges takes the sum of their terms (each vanishes on the others)."""
    out = np.array(height, dtype=float)
    if profile.beside is None:
        return out
    s = tin.delaunay.simplices[simplex]
    lam = _barycentric(tin, s, xy)
    lam /= np.where(lam.sum(axis=1) > 0, lam.sum(axis=1), 1.0)[:, None]
    z = tin.z[s]
    rows = np.arange(len(s))
    for j in range(3):                              # the edge opposite corner j
        on = profile.beside[simplex, j]
        if not on.any():
            continue
        p, q = (j + 1) % 3, (j + 2) % 3
        lower = z[:, p] <= z[:, q]
        lo, hi = np.where(lower, p, q), np.where(lower, q, p)
        l_lo, l_hi = lam[rows, lo], lam[rows, hi]
        w = l_lo + l_hi
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(w > 1e-12, l_hi / w, 0.0)
        a0, a1 = profile.start[s[rows, lo]], profile.end[s[rows, hi]]
        rise = z[rows, hi] - z[rows, lo]
        bend = (a0 - 1.0) * u * (1.0 - u) ** 2 - (a1 - 1.0) * u * u * (1.0 - u)
        out += np.where(on, w * rise * bend, 0.0)
    return out


def _barycentric(tin: Tin, s: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(k, 3) barycentric coordinates of points ``xy`` in triangles ``s`` (k, 3), clipped to [0, 1]."""
    vxy = tin.xy
    a = vxy[s[:, 0]]
    ab, ac, ap = vxy[s[:, 1]] - a, vxy[s[:, 2]] - a, xy - a
    den = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = (ap[:, 0] * ac[:, 1] - ap[:, 1] * ac[:, 0]) / den
        l2 = (ab[:, 0] * ap[:, 1] - ab[:, 1] * ap[:, 0]) / den
    return np.clip(np.nan_to_num(np.column_stack([1.0 - l1 - l2, l1, l2]), nan=1.0 / 3.0), 0.0, 1.0)


def _weighted(weight: np.ndarray, value: np.ndarray, which: np.ndarray) -> np.ndarray:
    """Per row, the mean of ``value`` over the corners ``which`` weighted by ``weight`` (their
    plain mean where the weights vanish: on the opposite edge)."""
    total = weight.sum(axis=1)
    plain = np.where(which, value, 0.0).sum(axis=1) / np.maximum(which.sum(axis=1), 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(total > 1e-12, (weight * value).sum(axis=1) / total, plain)
