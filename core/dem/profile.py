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
flat triangles) keeps the straight line there (a = 1). Triangles holding a skeleton point or
with corners on one level or three are left linear.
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
    return BandProfile(band, np.clip(start, 0.0, MOST_RATIO), np.clip(end, 0.0, MOST_RATIO))


def profile_heights(tin: Tin, profile: BandProfile, xy: np.ndarray, simplex: np.ndarray,
                    height: np.ndarray) -> np.ndarray:
    """The heights of the TIN (``height`` at points ``xy`` in triangles ``simplex``, -1
    outside) with the cubic profile across its band triangles (a new array)."""
    out = np.array(height, dtype=float)
    ok = simplex >= 0
    ok[ok] = profile.band[simplex[ok]]
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return out
    s = tin.delaunay.simplices[simplex[idx]]
    vxy, z = tin.xy, tin.z[s]
    a = vxy[s[:, 0]]
    ab, ac, ap = vxy[s[:, 1]] - a, vxy[s[:, 2]] - a, xy[idx] - a
    den = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]
    l1 = (ap[:, 0] * ac[:, 1] - ap[:, 1] * ac[:, 0]) / den
    l2 = (ab[:, 0] * ap[:, 1] - ab[:, 1] * ap[:, 0]) / den
    lam = np.clip(np.column_stack([1.0 - l1 - l2, l1, l2]), 0.0, 1.0)
    z0, z1 = z.min(axis=1), z.max(axis=1)
    low = z == z0[:, None]
    a0 = _weighted(np.where(low, lam, 0.0), profile.start[s], low)
    a1 = _weighted(np.where(low, 0.0, lam), profile.end[s], ~low)
    u = np.clip((out[idx] - z0) / (z1 - z0), 0.0, 1.0)
    w = 1.0 - u
    out[idx] = z0 + (z1 - z0) * (u + (a0 - 1.0) * u * w * w - (a1 - 1.0) * u * u * w)
    return out


def _weighted(weight: np.ndarray, value: np.ndarray, which: np.ndarray) -> np.ndarray:
    """Per row, the mean of ``value`` over the corners ``which`` weighted by ``weight`` (their
    plain mean where the weights vanish: on the opposite edge)."""
    total = weight.sum(axis=1)
    plain = np.where(which, value, 0.0).sum(axis=1) / np.maximum(which.sum(axis=1), 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(total > 1e-12, (weight * value).sum(axis=1) / total, plain)
