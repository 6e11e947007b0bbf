"""QGIS <-> numpy for the algorithms: features to contour arrays, result tables to sinks.

Reading goes through the core's :class:`PartCollector` (the same input rules as the command
line) and writing through the core's :func:`output_tables` (the same features and attributes),
so both doors give identical results on the same input.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from qgis.core import (QgsCoordinateReferenceSystem, QgsCoordinateTransform, QgsFeature,
                       QgsFeatureRequest, QgsFeatureSink, QgsField, QgsFields, QgsGeometry,
                       QgsPointXY, QgsProcessingException, QgsUnitTypes, QgsWkbTypes)
from qgis.PyQt.QtCore import QVariant

from ..core.contours import PartCollector, as_elevation
from ..core.io import utm_epsg
from ..core.model import Cancelled, InputError
from ..core import wkb

FIELD_TYPES = {
    "elevation": QVariant.Double, "class": QVariant.String, "residual_min": QVariant.Double,
    "residual_max": QVariant.Double, "length": QVariant.Double, "contour_id": QVariant.LongLong,
    "layer": QVariant.Int, "z_upper": QVariant.Double, "z_lower": QVariant.Double,
    "length_2d": QVariant.Double, "length_3d": QVariant.Double, "closed": QVariant.Bool,
    "radius": QVariant.Double,
}


def fields_of(names) -> QgsFields:
    fields = QgsFields()
    for name in names:
        fields.append(QgsField(name, FIELD_TYPES[name]))
    return fields


def read_source(alg, source, field_name, mode, context, feedback, progress_to=10.0, field_chosen=False):
    """Features of a Processing source as :class:`Contours` in a projected CRS.

    Honours "selected features only" and feature filters (the source does), reprojects a
    geographic layer to the UTM zone of its centre with QGIS's transforms, and turns each
    geometry into arrays through its WKB (no Python object per vertex).

    Returns
    -------
    contours : Contours
    crs : QgsCoordinateReferenceSystem of the coordinates
    """
    name = source.sourceName() or "input"
    fields = source.fields()
    request = QgsFeatureRequest()
    idx = -1
    if field_name:
        idx = fields.lookupField(field_name)
        if idx < 0:
            raise QgsProcessingException(f"{name}: no field {field_name!r}")
        if not fields.at(idx).isNumeric():
            raise QgsProcessingException(
                f"{name}: the elevation field {field_name!r} is {fields.at(idx).typeName()}, not numeric")
        request.setSubsetOfAttributes([idx])
    else:
        request.setNoAttributes()
        if not QgsWkbTypes.hasZ(source.wkbType()):
            numeric = [f.name() for f in fields if f.isNumeric()]
            raise QgsProcessingException(
                f"{name}: the layer has no Z values and no elevation field was chosen"
                + (f" (numeric fields: {', '.join(numeric)})" if numeric else ""))
    crs = source.sourceCrs()
    if crs.isValid() and crs.isGeographic():
        extent = source.sourceExtent()
        to_wgs84 = QgsCoordinateTransform(crs, QgsCoordinateReferenceSystem("EPSG:4326"),
                                          context.transformContext())
        centre = to_wgs84.transform(QgsPointXY(extent.center()))
        epsg = utm_epsg(centre.x(), centre.y())
        target = QgsCoordinateReferenceSystem(f"EPSG:{epsg}")
        request.setDestinationCrs(target, context.transformContext())
        feedback.pushInfo(f"Geographic layer ({crs.authid()}) reprojected to {target.description()} (EPSG:{epsg})")
        crs = target
    elif not crs.isValid():
        feedback.pushWarning("The layer has no CRS: its coordinates are taken as metres")
    collect = PartCollector(name, mode, field_name or None, field_chosen=field_chosen)
    total = max(source.featureCount(), 1)
    want_points = mode == "points"
    for i, feat in enumerate(source.getFeatures(request)):
        if feedback.isCanceled():
            raise Cancelled("cancelled")
        geom = feat.geometry()
        if geom.isNull() or geom.isEmpty():
            collect.skip("features with no geometry")
            continue
        if QgsWkbTypes.isCurvedType(geom.wkbType()):
            geom = QgsGeometry(geom.constGet().segmentize())
        gtype = QgsWkbTypes.geometryType(geom.wkbType())
        if gtype == QgsWkbTypes.PointGeometry and not want_points:
            collect.skip("point features in a line layer")
            continue
        try:
            parts = wkb.parse(bytes(geom.asWkb()))
            z = as_elevation(name, field_name, feat.id(), feat.attribute(idx)) if idx >= 0 else None
            collect.add(feat.id(), parts, z)
        except InputError as exc:
            raise QgsProcessingException(str(exc)) from None
        if i % 1000 == 0:
            feedback.setProgress(progress_to * i / total)
    try:
        contours = collect.finish(crs.toWkt() if crs.isValid() else None)
    except InputError as exc:
        raise QgsProcessingException(str(exc)) from None
    if crs.isValid():
        factor = QgsUnitTypes.fromUnitToUnitFactor(crs.mapUnits(), QgsUnitTypes.DistanceMeters)
        if factor > 0 and abs(factor - 1.0) > 1e-12:
            feedback.pushInfo(f"Map units are {QgsUnitTypes.toString(crs.mapUnits())} ({factor:g} m): "
                              "the smallest visible object is converted to them")
            contours = dataclasses.replace(contours, metres_per_unit=factor)
    return contours, crs


def push_lines(feedback, lines) -> None:
    """Report lines to the Processing log: warnings as warnings, the rest as information."""
    from ..core.report import WARNING
    for line in lines:
        if line.startswith(WARNING):
            feedback.pushWarning(line[len(WARNING):].capitalize())
        else:
            feedback.pushInfo(line[:1].upper() + line[1:])


def write_table(table, sink, feedback, progress_from, progress_to, batch=5000) -> int:
    """Write one output table of :func:`terrain_skeleton.core.io.output_tables` to a sink."""
    gtype, coords, ids, fields = table
    names = list(fields)
    values = []
    for f in names:
        vals, mask = fields[f]
        col = vals.tolist() if hasattr(vals, "tolist") else list(vals)
        if mask is not None:
            col = [None if m else v for v, m in zip(col, mask.tolist())]
        values.append(col)
    rows = list(zip(*values)) if values else []
    n = len(rows)
    if gtype == "Point Z":
        starts = np.arange(n + 1)
    else:
        starts = np.searchsorted(ids, np.arange(n + 1))
    out = []
    for k in range(n):
        if k % 1000 == 0:
            if feedback.isCanceled():
                raise Cancelled("cancelled")
            feedback.setProgress(progress_from + (progress_to - progress_from) * k / max(n, 1))
        geom = QgsGeometry()
        if gtype == "Point Z":
            geom.fromWkb(wkb.point_z(coords[k]))
        else:
            geom.fromWkb(wkb.linestring_z(coords[starts[k]:starts[k + 1]]))
        feat = QgsFeature()
        feat.setGeometry(geom)
        feat.setAttributes(list(rows[k]))
        out.append(feat)
        if len(out) >= batch:
            if not sink.addFeatures(out, QgsFeatureSink.FastInsert):
                raise QgsProcessingException(f"could not write features: {sink.lastError()}")
            out = []
    if out and not sink.addFeatures(out, QgsFeatureSink.FastInsert):
        raise QgsProcessingException(f"could not write features: {sink.lastError()}")
    return n
