"""Potential residual and classes of skeleton edges (SPEC §6, §7)."""
from __future__ import annotations

import numpy as np

from ..geometry import cross2
from ..model import BACKGROUND, EXTERNAL, INTERNAL
from .sampling import Samples


def potential_residual(s: Samples, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Ogniewicz–Kübler potential residual of the skeleton edges dual to Delaunay edges p-q.

    ``min(|ΔW|, w - |ΔW|)`` on a closed part of perimeter w, ``|ΔW|`` on an open part and
    ``+inf`` between different parts (SPEC §6).
    """
    same = s.part[p] == s.part[q]
    dw = np.abs(s.W[p] - s.W[q])
    per = s.perimeter[s.part[p]]
    ring = s.closed[s.part[p]]
    r = np.where(ring, np.minimum(dw, per - dw), dw)
    return np.where(same, r, np.inf)


def _inside_at(s: Samples, a: np.ndarray, b: np.ndarray):
    """Is the direction a->b inside a's ring at a? Returns (inside, valid)."""
    valid = (s.prev[a] >= 0) & (s.next[a] >= 0)
    nx = np.where(valid, s.next[a], a)
    pv = np.where(valid, s.prev[a], a)
    u = s.xy[nx] - s.xy[a]
    v = s.xy[pv] - s.xy[a]
    ccw = s.ccw[s.part[a]]
    u, v = np.where(ccw[:, None], u, v), np.where(ccw[:, None], v, u)
    d = s.xy[b] - s.xy[a]
    cu, cv = cross2(u, d), cross2(d, v)
    convex = cross2(u, v) >= 0
    inside = np.where(convex, (cu > 0) & (cv > 0), (cu > 0) | (cv > 0))
    return inside, valid


def classify(s: Samples, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Class of the skeleton edges dual to Delaunay edges p-q (SPEC §7).

    Background between different parts; on one closed part, internal when the chord p-q runs
    inside the ring, which the wedge of the ring at p (or at q) decides exactly because no
    Delaunay edge crosses a contour segment; external otherwise and on open parts.
    """
    cls = np.full(len(p), BACKGROUND, dtype=np.int8)
    same = s.part[p] == s.part[q]
    cls[same] = EXTERNAL
    ring = same & s.closed[s.part[p]]
    idx = np.flatnonzero(ring)
    inside_p, valid_p = _inside_at(s, p[idx], q[idx])
    inside_q, valid_q = _inside_at(s, q[idx], p[idx])
    inside = np.where(valid_p, inside_p, valid_q & inside_q)
    cls[idx[inside]] = INTERNAL
    return cls
