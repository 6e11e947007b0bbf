"""The generalization run (SPEC §12, §17), the one both doors call: contours in, generalized
contours out, level after level.

    report = run_generalize("contours.gpkg", GeneralizeParams(target_scale=100_000), "gen.gpkg",
                            elevation_field="elev")

The source is a file (read through the input rules) or :class:`~..model.Contours` a door read
itself; the output is a GeoPackage path (layer ``contours`` with the input's fields, written
atomically) or a writer with ``write(table)`` (the QGIS sink). Each level is generalized with
its two neighbours and handed over as a :class:`~..io.tables.Table` of one feature per input
feature and level (:func:`contour_table`).
"""
from __future__ import annotations

import dataclasses
import os
from typing import Callable

import numpy as np

from ..geometry import ranges
from ..io.tables import Column, Table
from ..io.vector import AttributeTable
from ..levels import REL_TOL
from ..model import Contours, InputError
from ..source import ContoursSource
from .level import generalize_levels
from .params import GeneralizedLevel, GeneralizeParams, GeneralizeReport, svo_line

#: the output layer
LAYER = "contours"


def contour_geometry(contours: Contours) -> str:
    """The output's geometry type: MultiLineString when some input feature has several parts,
    Z when the elevation came from the geometry (no elevation field)."""
    cid = np.asarray(contours.contour_id)
    multi = bool(len(cid)) and len(np.unique(cid)) < len(cid)
    field = contours.report.field if contours.report is not None else None
    return ("MultiLineString" if multi else "LineString") + (" Z" if field is None else "")


def contour_table(level: GeneralizedLevel, origin, geometry: str, names, columns_for: Callable) -> Table:
    """One generalized level as features of the ``contours`` layer: one per input feature
    (``MultiLineString``: all its parts, in the input's order) or per part, rings closed, Z the
    level's elevation for a ``... Z`` geometry; ``columns_for(fids)`` gives the fields of the
    features (per name a pair: values, NULL mask or None)."""
    z = geometry.endswith(" Z")
    m = len(level.closed)
    counts = np.diff(level.offsets)
    closed = np.asarray(level.closed, dtype=bool)
    # rings repeat their first vertex
    part = np.repeat(np.arange(m), counts)
    firsts = level.offsets[:-1]
    xy = np.concatenate([level.xy, level.xy[firsts[closed]]]) + np.asarray(origin, dtype=float)
    part = np.concatenate([part, np.flatnonzero(closed)])
    pos = np.concatenate([np.arange(len(level.xy)), level.offsets[1:][closed] - 0.5])
    order = np.lexsort((pos, part))
    xy, part = xy[order], part[order]
    coords = np.column_stack([xy, np.full(len(xy), level.elevation)]) if z else xy
    line_counts = np.bincount(part, minlength=m)
    line_starts = np.concatenate([[0], np.cumsum(line_counts)[:-1]]).astype(np.int64)
    # the parts of a feature together, in the order of the input
    fid = np.asarray(level.contour_id, dtype=np.int64)
    by = np.lexsort((np.asarray(level.part_index), fid))
    coords = coords[ranges(line_starts[by], line_counts[by])]
    offsets = np.concatenate([[0], np.cumsum(line_counts[by])]).astype(np.int64)
    parts = None
    fids = fid[by]
    if geometry.startswith("Multi"):
        fids, per_feature = np.unique(fids, return_counts=True)
        parts = np.concatenate([[0], np.cumsum(per_feature)]).astype(np.int64)
    cols = tuple(Column(name, values, null) for name, (values, null) in zip(names, columns_for(fids)))
    return Table(LAYER, coords, offsets, cols, geometry, parts)


def tolerance(source) -> float:
    """The merge tolerance of the levels: :data:`~..levels.REL_TOL` of the data's extent."""
    lo, hi = source.extent
    diag = float(np.hypot(*(np.asarray(hi) - np.asarray(lo))))
    if not diag > 0:
        raise InputError("the contours have no extent (all vertices coincide)")
    return diag * REL_TOL


def run_generalize(source, params: GeneralizeParams, output, *, layer: str | None = None,
                   elevation_field: str | None = None, crs: str | None = None,
                   attributes: AttributeTable | None = None,
                   progress: Callable[[int, int, GeneralizedLevel], None] | None = None,
                   cancelled: Callable[[], bool] | None = None,
                   log: Callable[[str], None] | None = None) -> GeneralizeReport:
    """Generalize contour lines (Li–Openshaw) so that they never cross (SPEC §12, §17).

    Parameters
    ----------
    source : path of a contour file, or Contours (read through the input rules)
    params : GeneralizeParams (its ``metres_per_unit`` is taken from the input's CRS)
    output : path of the GeoPackage to write (layer ``contours`` with the input file's fields;
        replaced only once complete), or a writer with ``write(table)`` (a Table of layer
        ``contours`` per level: :func:`contour_table`)
    layer, elevation_field, crs : how to read a file ``source``
    attributes : the input's fields by feature id (default: read from a file ``source`` when the
        output is a file; none otherwise)
    progress : called as ``progress(done, total, level)`` after each level
    cancelled : polled between levels; True raises :class:`~..model.Cancelled`
    log : called with each line a user should read, in order

    Returns
    -------
    GeneralizeReport
    """
    say = log or (lambda line: None)
    source = os.fspath(source) if isinstance(source, os.PathLike) else source
    output = os.fspath(output) if isinstance(output, os.PathLike) else output
    if isinstance(source, str):
        from .. import io
        if io.is_xyz(source):
            raise InputError(f"{source}: an x y z text file holds points, not contour lines")
    if isinstance(output, str):
        from ..runsafety import check_output
        if not output.lower().endswith(".gpkg"):
            raise InputError(f"{output}: the output must be a GeoPackage (.gpkg)")
        check_output(output, [source] if isinstance(source, str) else [])
    if isinstance(source, str):
        from .. import io
        contours = io.read_contours(source, layer=layer, elevation_field=elevation_field, mode="lines", crs=crs)
    elif isinstance(source, Contours):
        contours = source
    else:
        raise TypeError(f"run_generalize reads a file or Contours, not {type(source).__name__}")
    params = dataclasses.replace(params, metres_per_unit=contours.metres_per_unit)
    levels = ContoursSource(contours, mode="lines")
    for line in levels.report.lines() + [svo_line(params, levels.report.unit)]:
        say(line)
    tol = tolerance(levels)
    geometry = contour_geometry(contours)
    if attributes is None and isinstance(source, str) and isinstance(output, str):
        from ..io.vector import read_attributes
        attributes = read_attributes(source, layer)
    names = attributes.names if attributes is not None else ()

    def columns_for(fids):
        return attributes.columns_for(fids) if attributes is not None else []

    writer = output
    if isinstance(output, str):
        from ..io.output import GeoPackageWriter
        columns = tuple(Column(n, np.asarray(c)[:0]) for n, c in zip(names, attributes.columns if attributes else ()))
        template = Table(LAYER, np.zeros((0, 3 if geometry.endswith(" Z") else 2)), np.zeros(1, dtype=np.int64),
                         columns, geometry, np.zeros(1, dtype=np.int64) if geometry.startswith("Multi") else None)
        writer = GeoPackageWriter(output, contours.crs_wkt, layers=(LAYER,), spatial_index=True, use_arrow=False,
                                  templates={LAYER: template}, prog="terrain-generalize")
    done = []
    features = 0
    try:
        for res in generalize_levels(levels, params, tol, origin=(0.0, 0.0), progress=progress, cancelled=cancelled):
            table = contour_table(res, levels.origin, geometry, names, columns_for)
            writer.write(table)
            features += len(table)
            done.append(res.report)
        if isinstance(output, str):
            writer.close()
    except BaseException:
        if isinstance(output, str):
            writer.abort()
        raise
    report = GeneralizeReport(tuple(done), params.radius, params, features)
    for line in report.lines():
        say(line)
    if contours.reprojected_to:
        say(f"output CRS: {contours.reprojected_to}")
    return report
