"""QGIS <-> numpy for the algorithms: features to contour arrays, result tables to sinks.

Reading goes through the core's :class:`PartCollector` (the same input rules as the command
line) and writing through the core's output tables (:mod:`~..core.io.tables`: the same features
and attributes), so both doors give identical results on the same input.
"""
from __future__ import annotations

import contextlib
import os

import numpy as np
from qgis.core import (
    QgsCoordinateReferenceSystem,
    QgsCoordinateTransform,
    QgsFeature,
    QgsFeatureRequest,
    QgsFeatureSink,
    QgsField,
    QgsFields,
    QgsGeometry,
    QgsProcessingException,
    QgsUnitTypes,
    QgsWkbTypes,
)
from qgis.PyQt.QtCore import QVariant

from ..core.contours import PartCollector, as_elevation
from ..core.crs import CrsInfo
from ..core.io import wkb
from ..core.model import Cancelled, InputError
from ..core.runsafety import SQLITE_COMPANIONS

FIELD_TYPES = {
    "elevation": QVariant.Double, "class": QVariant.String, "residual_min": QVariant.Double,
    "residual_max": QVariant.Double, "length": QVariant.Double, "contour_id": QVariant.LongLong,
    "layer": QVariant.Int, "z_upper": QVariant.Double, "z_lower": QVariant.Double,
    "length_2d": QVariant.Double, "length_3d": QVariant.Double, "closed": QVariant.Bool,
    "radius": QVariant.Double, "landform": QVariant.String, "bounded": QVariant.Int,
    "branch_id": QVariant.LongLong, "from_node": QVariant.LongLong, "to_node": QVariant.LongLong,
    "upper_branch": QVariant.LongLong, "lower_branch": QVariant.LongLong,
    "upper_node": QVariant.LongLong, "lower_node": QVariant.LongLong, "node_id": QVariant.LongLong,
    "kind": QVariant.String, "degree": QVariant.Int,
    "line_id": QVariant.LongLong, "to_line": QVariant.LongLong, "order": QVariant.Int,
    "area": QVariant.Double, "z_top": QVariant.Double, "z_bottom": QVariant.Double,
    "levels": QVariant.Int,
}


def fields_of(names) -> QgsFields:
    fields = QgsFields()
    for name in names:
        fields.append(QgsField(name, FIELD_TYPES[name]))
    return fields


def crs_info(crs) -> CrsInfo | None:
    """A layer's QgsCoordinateReferenceSystem as the core's :class:`CrsInfo` (None: no CRS or a
    GeoPackage "undefined" SRS, which QGIS reports as a valid CRS in degrees)."""
    from ..core.crs import is_undefined, wkt_linear_unit
    if not crs.isValid() or is_undefined(crs.toWkt()):
        return None
    units = crs.mapUnits()
    geographic = crs.isGeographic() or units == QgsUnitTypes.DistanceDegrees
    factor = QgsUnitTypes.fromUnitToUnitFactor(units, QgsUnitTypes.DistanceMeters)
    if units == QgsUnitTypes.DistanceUnknownUnit:
        factor = float("nan")
    unit = QgsUnitTypes.toString(units)
    from_wkt = None if geographic else wkt_linear_unit(crs.toWkt())
    if from_wkt is not None and from_wkt[1] > 0:
        unit, factor = from_wkt
    return CrsInfo(crs.toWkt(), crs.description() or crs.authid(), geographic, factor, unit)


def _transform(crs, context):
    """The CRS plan's reprojection done by QGIS: all coordinates as one geometry's WKB."""
    def transform(xy, epsg):
        ct = QgsCoordinateTransform(crs, QgsCoordinateReferenceSystem(f"EPSG:{epsg}"), context.transformContext())
        geom = QgsGeometry()
        geom.fromWkb(wkb.linestring_z(np.column_stack([xy, np.zeros(len(xy))])))
        geom.transform(ct)
        return wkb.parse(bytes(geom.asWkb()))[0][0][:, :2]
    return transform


class _Messages(list):
    """GDAL's error messages, and its warnings in ``warnings`` until the reader takes them."""

    def __init__(self):
        super().__init__()
        self.warnings = []

    def take_warnings(self) -> list:
        out, self.warnings = self.warnings, []
        return out


def xy_transform(src, dst, context):
    """(k, 2) -> (k, 2): coordinates of QGIS CRS ``src`` in ``dst``, by QGIS's own transform
    (all points as one geometry's WKB); NaN where a point cannot be carried."""
    ct = QgsCoordinateTransform(src, dst, context.transformContext())

    def transform(xy):
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if len(xy) == 0:
            return xy.copy()
        geom = QgsGeometry()
        geom.fromWkb(wkb.linestring_z(np.column_stack([xy, np.zeros(len(xy))])))
        geom.transform(ct)
        return wkb.parse(bytes(geom.asWkb()))[0][0][:, :2]
    return transform


def same_crs(a, b, xy, context) -> bool:
    """Are QGIS CRSs ``a`` and ``b`` one CRS written two ways? Equal as QGIS sees them, or a
    transform between them that moves the corners and centre of ``xy`` ((k, 2) in ``a``) by
    less than a millimetre (SPEC §16's grid; as :func:`terrain_skeleton.core.io.raster.same_crs`)."""
    from ..core.io.raster import SAME_PLACE_DEGREES, SAME_PLACE_METRES
    if a == b:
        return True
    if a.isGeographic() != b.isGeographic() or len(xy) == 0:
        return False
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    probe = np.array([lo, hi, [lo[0], hi[1]], [hi[0], lo[1]], (lo + hi) / 2])
    try:
        moved = xy_transform(a, b, context)(probe)
    except Exception:
        return False
    tol = SAME_PLACE_DEGREES if a.isGeographic() else SAME_PLACE_METRES
    return bool(np.all(np.isfinite(moved)) and np.max(np.abs(moved - probe)) <= tol)


def coordinates_unit(source) -> str | None:
    """The unit a run on Processing source ``source`` works in, for messages (``m``, ``ft``, ...;
    :attr:`~..core.crs.CrsPlan.unit`), by the core's CRS plan on the layer's CRS and extent: a
    geographic layer in degrees is reprojected to UTM, in metres. None when it is not known (no
    CRS, a unit without a length, a source without features)."""
    from ..core.crs import plan_crs
    e = source.sourceExtent()
    xy = np.zeros((0, 2)) if e.isNull() else np.array([[e.xMinimum(), e.yMinimum()], [e.xMaximum(), e.yMaximum()]])
    try:
        return plan_crs(crs_info(source.sourceCrs()), xy, source.sourceName() or "input").unit
    except (InputError, ValueError):       # the run refuses such an input, in its own words
        return None


def crs_name(crs) -> str:
    """A QGIS CRS for a message: its description and authority id, or its PROJ string."""
    auth, desc = crs.authid(), crs.description()
    if auth and desc:
        return f"{desc} ({auth})"
    return desc or auth or crs.toProj()


@contextlib.contextmanager
def _gdal_errors():
    """The errors GDAL reports while the block reads (a list of messages). QGIS leaves them to
    GDAL's default handler (stderr) and reads on; the command line refuses such a file, so the
    QGIS door must see them too (and the warning of a number read from text only in part,
    :mod:`..core.io.fieldtext`, in ``.warnings``). Without GDAL's Python bindings nothing is
    collected."""
    messages = _Messages()
    try:
        from osgeo import gdal
    except ImportError:  # pragma: no cover - QGIS ships them
        yield messages
        return

    def handler(err_class, err_no, text):
        if err_class >= gdal.CE_Failure:
            messages.append(str(text))
        elif err_class == gdal.CE_Warning:
            messages.warnings.append(str(text))

    gdal.PushErrorHandler(handler)
    try:
        yield messages
    finally:
        gdal.PopErrorHandler()


def _read_features(source, request, collect, name, field_name, idx, mode, feedback, progress_to, messages):
    """Every feature of the request into the collector (the input rules of the core)."""
    from ..core.io.fieldtext import refuse_incomplete
    total = max(source.featureCount(), 1)
    want_points = mode == "points"
    for i, feat in enumerate(source.getFeatures(request)):
        if idx >= 0 and messages.warnings:
            # (GDAL warns while it reads the feature that QGIS then hands out)
            try:
                refuse_incomplete(name, field_name, feat.id(), messages.take_warnings())
            except InputError as exc:
                raise QgsProcessingException(str(exc)) from None
        if feedback.isCanceled():
            raise Cancelled("cancelled")
        geom = feat.geometry()
        if geom.isNull() or geom.isEmpty():
            collect.skip_feature("features with no geometry")
            continue
        if QgsWkbTypes.isCurvedType(geom.wkbType()):
            geom = QgsGeometry(geom.constGet().segmentize())
        gtype = QgsWkbTypes.geometryType(geom.wkbType())
        if gtype == QgsWkbTypes.PointGeometry and not want_points:
            collect.skip_feature("point features in a line layer")
            continue
        try:
            parts = wkb.parse(bytes(geom.asWkb()))
            z = as_elevation(name, field_name, feat.id(), feat.attribute(idx)) if idx >= 0 else None
            collect.add(feat.id(), parts, z)
        except InputError as exc:
            raise QgsProcessingException(str(exc)) from None
        if i % 1000 == 0:
            feedback.setProgress(progress_to * i / total)


def _refuse_stored_text(layer, field_name, name) -> None:
    """A GeoPackage or SQLite layer whose elevation column holds text that is not a number
    (QGIS, through GDAL, reads it as 0.0) is refused naming the feature, as the command line
    does (:func:`~..core.io.fieldtext.refuse_sqlite_text`)."""
    from qgis.core import QgsProviderRegistry

    from ..core.io.fieldtext import SQLITE_DRIVERS, refuse_sqlite_text
    if layer is None or layer.providerType() != "ogr" or layer.dataProvider().storageType() not in SQLITE_DRIVERS:
        return
    parts = QgsProviderRegistry.instance().decodeUri("ogr", layer.source())
    path = parts.get("path")
    if not path or not os.path.exists(path):
        return
    try:
        refuse_sqlite_text(path, parts.get("layerName") or None, field_name, source=name)
    except InputError as exc:
        raise QgsProcessingException(str(exc)) from None


def read_source(alg, source, field_name, mode, context, feedback, progress_to=10.0, field_chosen=False,
                layer=None):
    """Features of a Processing source as :class:`Contours`, through the core's input rules
    (:class:`PartCollector`) and CRS plan (:func:`~terrain_skeleton.core.crs.plan_crs`), as the
    command line reads a file.

    Honours "selected features only" and feature filters (the source does). A geographic
    layer is reprojected, when the plan says so, by QGIS's own transform. Each geometry becomes
    arrays through its WKB (no Python object per vertex). ``field_name`` is the elevation field
    the algorithm resolved (:func:`~.base.elevation_field`; None: the geometry's Z) and
    ``field_chosen`` says that it chose it by its name (the report says so). ``layer``: the
    vector layer behind ``source`` (``parameterAsVectorLayer``), whose file is checked for
    elevations stored as text (None: not checked).

    Returns
    -------
    contours : Contours, with its :class:`ReadReport` (the door prints its lines)
    crs : QgsCoordinateReferenceSystem of the coordinates (invalid when the output has none)
    """
    name = source.sourceName() or "input"
    fields = source.fields()
    request = QgsFeatureRequest()
    idx = -1
    numeric = [f.name() for f in fields if f.isNumeric() and f.name().casefold() != "fid"]
    if field_name:
        idx = fields.lookupField(field_name)
        if idx < 0:
            raise QgsProcessingException(f"{name}: no field {field_name!r}")
        if fields.at(idx).typeName().upper() == "JSON":
            # a GeoJSON property with numbers in some features and text in others: GDAL types
            # it JSON and QGIS 3.22 gives NULL for every value (the command line reads them)
            raise QgsProcessingException(
                f"{name}: field {field_name!r} holds numbers in some features and text in others "
                "(GDAL types it JSON), which QGIS reads as NULL; write it as one type, or run "
                "terrain-skeleton on the file")
        request.setSubsetOfAttributes([idx])
    else:
        request.setNoAttributes()
    src_crs = source.sourceCrs()
    collect = PartCollector(name, mode, field_name or None, numeric, field_chosen=field_chosen)
    if idx >= 0:
        _refuse_stored_text(layer, field_name, name)
    with _gdal_errors() as errors:
        _read_features(source, request, collect, name, field_name, idx, mode, feedback, progress_to, errors)
    try:
        collect.refuse_read_errors(errors, source.featureCount())
    except InputError as exc:
        raise QgsProcessingException(str(exc)) from None
    info = crs_info(src_crs)
    try:
        contours = collect.finish(info, _transform(src_crs, context) if info else None,
                                  crs_hint="set the layer's CRS",
                                  target_wkt=lambda epsg: QgsCoordinateReferenceSystem(f"EPSG:{epsg}").toWkt())
    except InputError as exc:
        raise QgsProcessingException(str(exc)) from None
    if contours.reprojected_to:
        crs = QgsCoordinateReferenceSystem(contours.reprojected_to)
    elif contours.crs_wkt is not None:
        crs = src_crs
    else:
        # no CRS: written as GeoPackage's undefined cartesian SRS, read back as metres (an
        # invalid CRS would be written as the undefined geographic one, read back as degrees)
        from ..core.crs import UNDEFINED_CARTESIAN_WKT
        crs = QgsCoordinateReferenceSystem.fromWkt(UNDEFINED_CARTESIAN_WKT)
        if not crs.isValid():  # pragma: no cover
            crs = QgsCoordinateReferenceSystem()
    return contours, crs


class RunOutputs:
    """The sinks of one run, so that a run failing for a reason other than cancel removes the
    outputs it already wrote: no half output (the command line writes atomically instead).

    Use :meth:`sink` in place of ``alg.parameterAsSink`` and call :meth:`discard` when the run
    fails. Files the sinks created are deleted (a shapefile with its sidecars, a GeoPackage with
    its SQLite companions; files that were there before the run and are no output stay);
    temporary layers leave the context and nothing is loaded on completion.
    """

    #: files a vector file may bring along: a shapefile's, and SQLite's beside a GeoPackage
    COMPANIONS = (".shx", ".dbf", ".prj", ".cpg", ".qpj", ".qix") + SQLITE_COMPANIONS

    def __init__(self, alg, parameters, context):
        self.alg, self.parameters, self.context = alg, parameters, context
        self._made = []          # (sink, dest, files that did not exist before the sink)

    #: file formats whose GDAL driver builds a spatial index unless told not to
    INDEXED = (".gpkg", ".sqlite", ".fgb")

    def sink(self, key, fields, wkb_type, crs, spatial_index=True):
        """``alg.parameterAsSink`` for output ``key``; ``spatial_index=False`` asks a GeoPackage,
        SQLite or FlatGeobuf file for no R-tree (the command line's default)."""
        # the destination as given (parameterAsOutputLayer would register a second layer to
        # load), to know which files exist before the sink makes its own
        raw = self.parameters.get(key)
        if hasattr(raw, "sink"):                       # QgsProcessingOutputLayerDefinition
            raw = raw.sink.staticValue()
        raw = str(raw or "")
        given = self._path(raw)
        before = {f for f in self._candidates(given) if os.path.exists(f)} if given else set()
        # a layer added to a file that held other layers: only that layer is ours
        layer_only = raw.startswith("ogr:") and "table=" in raw and given in before
        options = []
        if not spatial_index and given and given.lower().endswith(self.INDEXED):
            options = ["SPATIAL_INDEX=NO"]
        sink, dest = self.alg.parameterAsSink(self.parameters, key, self.context, fields, wkb_type, crs,
                                              layerOptions=options)
        if sink is not None:
            path = self._path(dest)
            if path is None or not os.path.exists(path):
                path = given
            table = raw.split("table=")[1].split()[0].strip("'\"") if layer_only else None
            self._made.append([sink, dest, path, before, table])
        return sink, dest

    def layer_file(self, key, table, crs_wkt, spatial_index=False):
        """A GeoPackage file destination of output ``key`` written in bulk
        (:mod:`.filesinks`): ``(writer, dest)``, or ``(None, None)`` for a QGIS sink."""
        from .filesinks import layer_file
        writer, dest = layer_file(self.alg, self.parameters, key, self.context, table, crs_wkt, spatial_index)
        if writer is not None:
            given = os.path.abspath(dest)
            before = {f for f in self._candidates(given) if os.path.exists(f)}
            self._made.append([writer, dest, given, before, None])
        return writer, dest

    @staticmethod
    def _path(dest):
        """The file of a destination string (``ogr:`` URIs and ``|layername=`` removed), or None."""
        if not dest:
            return None
        dest = str(dest)
        if dest.startswith("ogr:"):
            dest = dest[4:]
            if dest.startswith("dbname="):
                dest = dest[len("dbname="):].split(" table=")[0].strip("'\"")
        dest = dest.split("|")[0]
        if dest.startswith(("memory:", "postgres:", "spatialite:")) or "TEMPORARY_OUTPUT" in dest:
            return None
        return os.path.abspath(dest)

    @classmethod
    def _candidates(cls, path):
        stem = os.path.splitext(path)[0]
        return [path] + [stem + ext for ext in cls.COMPANIONS if ext.startswith(".")] + \
            [path + ext for ext in cls.COMPANIONS if ext.startswith("-")]

    def discard(self, log=None, exc=None):
        """Remove every output made so far; the run is failing with ``exc``; ``log``: the run's
        :class:`~.console.RunLog`, told what could not be removed."""
        import gc
        import traceback
        made, self._made = self._made, []
        if exc is not None and exc.__traceback__ is not None:
            traceback.clear_frames(exc.__traceback__)   # frames of the failure hold sinks too
        dests = {entry[1] for entry in made}
        for entry in made:
            if hasattr(entry[0], "abort"):               # a file the core writes: its temporary file
                entry[0].abort()
            entry[0] = None                              # close the sink
        gc.collect()
        loads = self.context.layersToLoadOnCompletion()
        if any(d in loads for d in dests):
            self.context.setLayersToLoadOnCompletion({k: v for k, v in loads.items() if k not in dests})
        store = self.context.temporaryLayerStore()
        for _, dest, path, before, table in made:
            if dest and store.mapLayer(dest) is not None:
                store.removeMapLayer(dest)
            if path is None:
                continue
            try:
                if table is not None:
                    from osgeo import ogr
                    ds = ogr.Open(path, 1)
                    if ds is not None:
                        for i in range(ds.GetLayerCount()):
                            if ds.GetLayer(i).GetName() == table:
                                ds.DeleteLayer(i)
                                break
                        ds = None
                    continue
                for f in self._candidates(path):
                    if os.path.exists(f) and (f == path or f not in before):
                        os.remove(f)
            except OSError as err:
                if log is not None:
                    log.warning(f"could not remove the incomplete output {path}: {err.strerror}")


class SinkWriter:
    """The engine's writer for QGIS: each level's tables go to their sinks as they come.

    ``sinks`` maps an output layer name (``skeleton``, ``arcs``, ...) to a QgsFeatureSink or
    to a file the core writes (:class:`~.filesinks.LayerFile`, closed by :meth:`close`);
    tables of layers without a sink are dropped. ``features`` counts what each sink got.
    """

    def __init__(self, sinks, feedback):
        self.sinks = dict(sinks)
        self.feedback = feedback
        self.features = dict.fromkeys(self.sinks, 0)

    def write(self, table) -> None:
        sink = self.sinks.get(table.name)
        if sink is None or not len(table):
            return
        if hasattr(sink, "abort"):
            if self.feedback.isCanceled():
                raise Cancelled("cancelled")
            sink.write(table)
            self.features[table.name] += len(table)
        else:
            self.features[table.name] += write_tables_bulk(table, sink, self.feedback)

    def close(self) -> None:
        """Write out and move into place the files the core writes (the QGIS sinks close when
        the run lets them go)."""
        for sink in self.sinks.values():
            if hasattr(sink, "abort"):
                sink.close()


def write_tables_bulk(table, sink, feedback, progress_from=None, progress_to=None, batch=20000) -> int:
    """Write one :class:`terrain_skeleton.core.io.tables.Table` to a sink.

    The geometries are encoded to WKB for the whole table at once with numpy and the attribute
    rows are built column-wise; what remains per feature is the QgsFeature itself (the sink's
    own per-feature cost, in C++, is the larger part).
    """
    n = len(table)
    if n == 0:
        return 0
    data, starts = table.wkb()
    raw = data.tobytes()
    columns = []
    for col in table.columns:
        values = col.values.tolist()
        if col.null is not None and col.null.any():
            values = [None if m else v for v, m in zip(values, col.null.tolist())]
        columns.append(values)
    rows = list(zip(*columns)) if columns else [()] * n
    a, b = starts[:-1].tolist(), starts[1:].tolist()
    done = 0
    while done < n:
        if feedback.isCanceled():
            raise Cancelled("cancelled")
        stop = min(n, done + batch)
        out = []
        for k in range(done, stop):
            geom = QgsGeometry()
            geom.fromWkb(raw[a[k]:b[k]])
            feat = QgsFeature()
            feat.setGeometry(geom)
            feat.setAttributes(list(rows[k]))
            out.append(feat)
        if not sink.addFeatures(out, QgsFeatureSink.FastInsert):
            raise QgsProcessingException(f"could not write features: {sink.lastError()}")
        done = stop
        if progress_from is not None:
            feedback.setProgress(progress_from + (progress_to - progress_from) * done / n)
    return n


def domain_problem(alg, parameters, context, key="DOMAIN"):
    """Why the algorithm's domain layer cannot be used, or "" (checked with the parameters, so
    that ``qgis_process`` and the dialog report it once, before anything runs)."""
    domain_source = alg.parameterAsSource(parameters, key, context)
    if domain_source is None:
        return ""
    contours = alg.parameterAsSource(parameters, "INPUT", context)
    crs = contours.sourceCrs() if contours is not None else domain_source.sourceCrs()
    try:
        read_domain(domain_source, crs, context)
    except QgsProcessingException as exc:
        return str(exc)
    return ""


def read_domain(source, crs, context, log=None):
    """The polygons of a Processing source as a :class:`~..core.domain.Domain` in ``crs`` (the
    contours' CRS), or raise when it holds none. A geographic source whose coordinates are not
    degrees is taken in ``crs`` (as the command line does), with a warning to ``log`` (the
    run's :class:`~.console.RunLog`)."""
    from ..core.crs import degrees_fit
    from ..core.domain import Domain
    request = QgsFeatureRequest().setNoAttributes()
    src_crs = source.sourceCrs()
    if crs.isValid() and src_crs.isValid() and src_crs != crs:
        e = source.sourceExtent()
        if src_crs.isGeographic() and not e.isEmpty() and \
                not degrees_fit((e.xMinimum(), e.yMinimum()), (e.xMaximum(), e.yMaximum())):
            if log is not None:
                log.warning(f"Domain {source.sourceName()}: its CRS ({src_crs.description()}) is "
                            "geographic but its coordinates are not degrees; they are taken in the "
                            "contours' CRS")
        else:
            request.setDestinationCrs(crs, context.transformContext())
    rings = []
    for feat in source.getFeatures(request):
        geom = feat.geometry()
        if geom.isNull() or geom.isEmpty():
            continue
        if QgsWkbTypes.isCurvedType(geom.wkbType()):
            geom = QgsGeometry(geom.constGet().segmentize())
        rings.extend(np.asarray(c, dtype=float)[:, :2] for c, ring in wkb.parse(bytes(geom.asWkb())) if ring)
    domain = Domain.from_rings(rings)
    if domain is None:
        raise QgsProcessingException(f"{source.sourceName() or 'domain'}: the domain layer holds no polygon")
    return domain
