"""GeoPackage file destinations written in bulk: the command line's layers, without a QgsFeature each.

A Processing sink turns every feature into a ``QgsFeature`` and hands it to QGIS's vector file
writer: on a run of a million arcs that costs about a third of the command line's whole run
(docs/qgis.md). When an output is a plain ``.gpkg`` file of a layer with a CRS, the tables go
in in bulk instead (:class:`LayerFile`), with the fields and features of the command line's
file (SPEC §13). Every other destination (temporary layers, an ``ogr:`` URI naming a table, a
layer added to a GeoPackage, other formats, a database, no CRS) stays a QGIS sink.
"""
from __future__ import annotations

import contextlib
import os
import sqlite3
import struct

import numpy as np
from osgeo import ogr
from qgis.core import (
    QgsProcessingContext,
    QgsProcessingException,
    QgsProcessingOutputLayerDefinition,
    QgsProcessingUtils,
)

#: numpy dtype kind -> OGR field type and subtype (64-bit integers: Integer64), as GDAL types
#: the command line's columns
_FIELD_TYPES = {"i": (ogr.OFTInteger, ogr.OFSTNone), "u": (ogr.OFTInteger64, ogr.OFSTNone),
                "f": (ogr.OFTReal, ogr.OFSTNone), "b": (ogr.OFTInteger, ogr.OFSTBoolean),
                "O": (ogr.OFTString, ogr.OFSTNone), "U": (ogr.OFTString, ogr.OFSTNone)}


def gpkg_destination(value) -> str | None:
    """The path of a destination that is one whole GeoPackage file (``out.gpkg``), or None.

    ``value`` is the output's parameter value: a string or a ``QgsProcessingOutputLayerDefinition``.
    URIs (``ogr:``, ``memory:``, ``postgres:``, ``|layername=``) and temporary outputs are None.
    """
    if isinstance(value, QgsProcessingOutputLayerDefinition):
        value = value.sink.staticValue()
    if not isinstance(value, str) or not value.lower().endswith(".gpkg"):
        return None
    if "|" in value or "TEMPORARY_OUTPUT" in value or value.startswith(("ogr:", "memory:", "postgres:", "spatialite:")):
        return None
    return value


class LayerFile:
    """One output table written to its own GeoPackage file in bulk.

    GDAL (QGIS's own, ``osgeo.ogr``) creates the file and the layer with the fields of the
    table's columns, as the command line's writer gets them from the same columns; the rows then
    go in with SQLite's ``executemany``, each geometry a GeoPackage blob (its 8-byte header and
    the table's ISO WKB). :meth:`close` sets the layer's extent and feature count and builds the
    spatial index when asked (through GDAL, whose R-tree triggers SQLite alone cannot run).
    The layer is named after the file (``skeleton.gpkg`` holds ``skeleton``), as a QGIS sink
    names it.
    """

    def __init__(self, path: str, table: str, crs_wkt: str, spatial_index: bool):
        from ..core.io.tables import LAYER_GEOMETRY
        self.path, self.table, self.crs_wkt, self.spatial_index = path, table, crs_wkt, spatial_index
        self.layer = os.path.splitext(os.path.basename(path))[0]
        self.geometry = LAYER_GEOMETRY[table]
        self.db = None
        self.count_triggers: list = []
        self.insert = ""
        self.header = b""
        self.lo = np.full(2, np.inf)
        self.hi = np.full(2, -np.inf)

    def _create(self, table) -> None:
        """The file and its layer, with the fields of ``table``'s columns."""
        from osgeo import ogr, osr
        if os.path.exists(self.path):
            os.remove(self.path)
        srs = osr.SpatialReference()
        srs.ImportFromWkt(self.crs_wkt)
        kind = ogr.wkbPoint25D if self.geometry.startswith("Point") else ogr.wkbLineString25D
        ds = ogr.GetDriverByName("GPKG").CreateDataSource(self.path)
        if ds is None:
            raise QgsProcessingException(f"{self.path}: cannot create the GeoPackage")
        lyr = ds.CreateLayer(self.layer, srs, kind, ["SPATIAL_INDEX=NO", "FID=fid", "GEOMETRY_NAME=geom"])
        for col in table.columns:
            kind, sub = _FIELD_TYPES.get(col.values.dtype.kind, (ogr.OFTString, ogr.OFSTNone))
            if col.values.dtype.kind == "i" and col.values.dtype.itemsize == 8:
                kind = ogr.OFTInteger64
            field = ogr.FieldDefn(col.name, kind)
            field.SetSubType(sub)
            lyr.CreateField(field)
        lyr = ds = None
        self.db = sqlite3.connect(self.path)
        # GDAL's trigger that counts each inserted row (a third of an insert's cost) is set
        # aside while the rows go in; close() puts it back and writes the count once
        self.count_triggers = self.db.execute(
            "SELECT name, sql FROM sqlite_master WHERE type = 'trigger' AND tbl_name = ? "
            "AND name LIKE 'trigger_insert_feature_count_%'", (self.layer,)).fetchall()
        for name, _ in self.count_triggers:
            self.db.execute(f'DROP TRIGGER "{name}"')
        srs_id = self.db.execute("SELECT srs_id FROM gpkg_geometry_columns WHERE table_name = ?",
                                 (self.layer,)).fetchone()[0]
        self.header = b"GP\x00\x01" + struct.pack("<i", srs_id)    # little endian, no envelope
        names = ", ".join(f'"{c.name}"' for c in table.columns)
        marks = ", ".join("?" * (len(table.columns) + 1))
        self.insert = f'INSERT INTO "{self.layer}" (geom{", " if names else ""}{names}) VALUES ({marks})'

    def _guarded(self, step, *args) -> None:
        """Run a write step; a failure of the file system or of SQLite (a full disk) closes the
        file and becomes one line naming it (the run then removes the file)."""
        try:
            step(*args)
        except (sqlite3.Error, OSError, RuntimeError) as exc:
            from ..core.io.atomic import write_reason
            self.abort()
            folder = os.path.dirname(os.path.abspath(self.path))
            raise QgsProcessingException(f"cannot write {self.path}: {write_reason(exc, folder)}") from None

    def write(self, table) -> None:
        """Append the features of ``table`` (one level's share of the layer)."""
        self._guarded(self._write, table)

    def close(self) -> None:
        """Extent and feature count into the GeoPackage's tables, the file complete; then the
        spatial index when asked."""
        self._guarded(self._close)

    def _write(self, table) -> None:
        if self.db is None:
            self._create(table)
        n = len(table)
        if n == 0:
            return
        data, starts = table.wkb()
        # each feature's blob: the header, then its WKB (one array, cut per feature)
        h = len(self.header)
        size = np.diff(starts) + h
        begin = np.concatenate([[0], np.cumsum(size)])
        blob = np.empty(int(begin[-1]), dtype=np.uint8)
        blob[(begin[:-1, None] + np.arange(h)).ravel()] = np.frombuffer(self.header * n, dtype=np.uint8)
        body = np.ones(len(blob), dtype=bool)
        body[(begin[:-1, None] + np.arange(h)).ravel()] = False
        blob[body] = data
        raw = blob.tobytes()
        a, b = begin[:-1].tolist(), begin[1:].tolist()
        geoms = [raw[i:j] for i, j in zip(a, b)]
        columns = [geoms]
        for col in table.columns:
            values = col.values.tolist()
            if col.null is not None and col.null.any():
                values = [None if m else v for v, m in zip(values, col.null.tolist())]
            columns.append(values)
        self.db.executemany(self.insert, zip(*columns))
        xy = table.coords[:, :2]
        if len(xy):
            self.lo = np.minimum(self.lo, xy.min(axis=0))
            self.hi = np.maximum(self.hi, xy.max(axis=0))

    def _close(self) -> None:
        if self.db is None:
            from ..core.io.tables import empty_table
            self._create(empty_table(self.table))
        db, self.db = self.db, None
        for _, sql in self.count_triggers:
            db.execute(sql)
        count = db.execute(f'SELECT COUNT(*) FROM "{self.layer}"').fetchone()[0]
        if count:
            db.execute("UPDATE gpkg_contents SET min_x = ?, min_y = ?, max_x = ?, max_y = ? WHERE table_name = ?",
                       (*map(float, self.lo), *map(float, self.hi), self.layer))
        with contextlib.suppress(sqlite3.OperationalError):      # a GDAL without gpkg_ogr_contents
            db.execute("UPDATE gpkg_ogr_contents SET feature_count = ? WHERE table_name = ?", (count, self.layer))
        db.commit()
        db.close()
        if self.spatial_index:
            from osgeo import gdal
            ds = gdal.OpenEx(self.path, gdal.OF_VECTOR | gdal.OF_UPDATE)
            if ds is None:
                raise RuntimeError(gdal.GetLastErrorMsg() or "GDAL cannot open it to add the spatial index")
            ds.ExecuteSQL(f"SELECT CreateSpatialIndex('{self.layer}', 'geom')")
            ds = None

    def abort(self) -> None:
        """Close the file (the caller removes it)."""
        if self.db is not None:
            self.db.close()
            self.db = None


def layer_file(alg, parameters, key, context, table, crs_wkt, spatial_index):
    """``(LayerFile, destination)`` for output ``key`` when it is a GeoPackage file, else
    ``(None, None)``. The file is registered to load on completion as ``parameterAsSink`` does
    (when the output asks to be loaded)."""
    value = parameters.get(key)
    path = gpkg_destination(value)
    if path is None or not crs_wkt:
        return None, None
    writer = LayerFile(path, table, crs_wkt, spatial_index)
    if isinstance(value, QgsProcessingOutputLayerDefinition) and value.destinationProject is not None:
        name = value.destinationName or alg.parameterDefinition(key).description()
        context.addLayerToLoadOnCompletion(path, QgsProcessingContext.LayerDetails(
            name, value.destinationProject, key, QgsProcessingUtils.LayerHint.Vector))
    return writer, path
