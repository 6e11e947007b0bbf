"""Spheres through a level's kept skeleton triangles and the level above (SPEC §11, §15)."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..model import InputError, LayerResult, Spheres

NO_SPHERES = Spheres(np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=np.int64))


def layer_spheres(layer: LayerResult, upper: LayerResult, factor: float | None = None) -> Spheres:
    """Spheres through a kept-skeleton triangle of ``layer`` and the nearest sample above (SPEC §11).

    The triangle's vertices a, b, c lie on the circle of radius r0 around the circumcentre at
    height z; the sphere's centre is above the circumcentre at ``z + t`` with
    ``t = (s + h² - r0²) / (2h)``, s the squared 2D distance of the upper sample d from the
    circumcentre and h the height step, and its radius is ``sqrt(r0² + t²)``. Computed as
    ``t = h/2 + (√s - r0)(√s + r0) / (2h)`` and ``hypot(r0, t)``, which square neither h nor a
    coordinate: elevations near 1e200 (h² overflows) give finite spheres; what overflows even
    so is refused.

    Raises
    ------
    InputError when a centre or radius is not a finite number.

    With ``factor`` a sphere whose radius exceeds ``factor · r0`` is degenerate (a flat area,
    SPEC §15) and left out (:func:`layer_spheres_counted` counts them).
    """
    return layer_spheres_counted(layer, upper, factor)[0]


def layer_spheres_counted(layer: LayerResult, upper: LayerResult, factor: float | None = None):
    """:func:`layer_spheres` and the number of degenerate spheres left out."""
    c = layer.sphere_centres
    if len(c) == 0 or len(upper.samples) == 0:
        return NO_SPHERES, 0
    dist, _ = cKDTree(upper.samples).query(c)
    h = upper.elevation - layer.elevation
    r0 = layer.sphere_radii
    with np.errstate(over="ignore", invalid="ignore"):
        t = 0.5 * h + (dist - r0) * (dist + r0) / (2.0 * h)
        z = layer.elevation + t
        radius = np.hypot(r0, t)
    if not (np.isfinite(z).all() and np.isfinite(radius).all()):
        raise InputError(f"levels {layer.elevation:g} and {upper.elevation:g}: the spheres between "
                         "them overflow floating point (elevations or coordinates too large)")
    centre = np.column_stack([c, z])
    ok = np.ones(len(c), dtype=bool) if factor is None else radius <= factor * r0
    return (Spheres(centre[ok], radius[ok], np.full(int(ok.sum()), layer.index, dtype=np.int64)),
            int((~ok).sum()))
