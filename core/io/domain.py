"""The data domain from a polygon file (SPEC §15), in the contours' CRS."""
from __future__ import annotations

import os
from typing import Callable

import numpy as np

from ..crs import degrees_fit
from ..domain import Domain
from ..model import InputError
from .gdal import fiona_module, short_error
from .vector import geometry_dict, geometry_parts, list_layers


def read_domain(path: str, crs_wkt: str | None, log: Callable[[str], None] = print):
    """The polygons of a vector file as the data domain (SPEC §15), in the contours' CRS.

    Every Polygon / MultiPolygon feature counts (their union by the even-odd rule of
    :class:`~..domain.Domain`); a file in another CRS than ``crs_wkt`` is reprojected.

    Raises
    ------
    InputError when the file cannot be read or holds no polygon.
    """
    fiona = fiona_module()
    if not os.path.exists(path):
        raise InputError(f"{path}: no such file (--domain)")
    layers = list_layers(path)
    rings: list[np.ndarray] = []
    try:
        with fiona.open(path, layer=layers[0] if layers else None) as src:
            src_wkt = src.crs_wkt or None
            for feat in src:
                geom = geometry_dict(feat.geometry)
                if geom is None or geom["type"] not in ("Polygon", "MultiPolygon"):
                    continue
                rings.extend(np.asarray(c, dtype=float)[:, :2] for c, _ in geometry_parts(geom))
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"{path}: cannot read the domain ({short_error(exc)})") from None
    if not rings:
        raise InputError(f"{path}: the domain file holds no polygon")
    if src_wkt and crs_wkt:
        from pyproj import CRS, Transformer
        a, b = CRS.from_user_input(src_wkt), CRS.from_user_input(crs_wkt)
        if a != b:
            every = np.vstack(rings)
            lo, hi = every.min(axis=0), every.max(axis=0)
            if a.is_geographic and not degrees_fit(lo, hi):
                # as for the contours: a GeoJSON without "crs" is WGS 84 by definition, yet
                # often holds the projected coordinates of the data
                log(f"warning: domain {path}: its CRS ({a.name}) is geographic but its coordinates are "
                    "not degrees; they are taken in the contours' CRS")
            else:
                tr = Transformer.from_crs(a, b, always_xy=True)
                with np.errstate(invalid="ignore", over="ignore"):
                    rings = [np.column_stack(tr.transform(r[:, 0], r[:, 1])) for r in rings]
                if not all(np.isfinite(r).all() for r in rings):
                    raise InputError(f"{path}: the domain cannot be reprojected from {a.name} to the "
                                     "contours' CRS (coordinates outside its area of use)")
                log(f"note: domain {path} reprojected to the contours' CRS")
    domain = Domain.from_rings(rings)
    if domain is None:
        raise InputError(f"{path}: the domain's polygons have no area")
    return domain
