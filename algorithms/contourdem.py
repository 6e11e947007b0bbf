"""terrainskeleton:contourdem — DEM from contours (a skeleton-enhanced TIN), SPEC §16."""
from __future__ import annotations

import numpy as np
from qgis.core import (
    Qgis,
    QgsCoordinateReferenceSystem,
    QgsProcessing,
    QgsProcessingException,
    QgsProcessingParameterExtent,
    QgsProcessingParameterFeatureSource,
    QgsProcessingParameterNumber,
    QgsProcessingParameterRasterDestination,
    QgsProcessingParameterRasterLayer,
    QgsRasterBlock,
    QgsRasterFileWriter,
    QgsRectangle,
)
from qgis.PyQt import sip
from qgis.PyQt.QtCore import QByteArray

from ..core.crs import is_undefined
from .base import GROUP_DEM, TerrainSkeletonAlgorithm
from .common import crs_name, domain_problem, read_domain, read_source, same_crs, xy_transform
from .console import RunLog
from .naming import dem_details, name_details, output_name
from .styles import DemStyler

HELP_TEXT = """Interpolates a DEM from contour lines like a TIN of the contour vertices (QGIS's
TIN interpolation), without its flat terraces: where a triangle has all three corners on one
level (ridge crests, hilltops, valley bottoms), the skeleton of that level (the Voronoi vertices
of its contours) gives points with a height, the slope outside the contour continued inward and
capped below the next level. Across each band between two adjacent levels the rise is a
monotone cubic whose slope at each contour follows the bands on both sides (it stays between the
two levels). Cells outside the data domain (the contours' convex hull, or the polygons given) are nodata.

Grid: copy the grid of an existing raster, or give a cell size and an extent (default: the
contours' bounding box; the default cell a quarter of the contours' spacing).

Output: a Float32, compressed GeoTIFF in the contours' CRS (geographic layers go to the UTM zone
of their centre), the same as the command line terrain-dem INPUT -o DEM.tif."""


#: the command line's --cap default
CAP_DEFAULT = 0.6


class ContourDem(TerrainSkeletonAlgorithm):
    HELP = HELP_TEXT
    HELP_PAGE = "contourdem"
    GROUP = GROUP_DEM
    RESOLUTION = "RESOLUTION"
    LIKE = "LIKE"
    EXTENT = "EXTENT"
    CAP = "CAP"
    DOMAIN = "DOMAIN"
    OUTPUT = "OUTPUT"

    def name(self):
        return "contourdem"

    def displayName(self):  # noqa: N802
        return self.tr("DEM from contours")

    def shortDescription(self):  # noqa: N802
        return self.tr("A DEM from contour lines: their TIN without flat terraces at crests and valley floors.")

    def tags(self):
        return [self.tr(t) for t in ("dem", "tin", "interpolation", "raster", "elevation", "contour", "terrain",
                                      "skeleton", "grid", "heights")]

    def initAlgorithm(self, config=None):  # noqa: N802
        add = self.add_parameter

        self.add_input()
        self.add_elevation_field()
        add(QgsProcessingParameterNumber(
            self.RESOLUTION, self.tr("Cell size (ground units)"), QgsProcessingParameterNumber.Double,
            None, optional=True),
            "Size of the square cells in the contours' CRS unit. Empty: a quarter of the contours' "
            "spacing (the median distance between neighbouring levels), rounded to 1, 2 or 5 times a "
            "power of ten, between 250 and 4000 cells along the longer side. Not used with a grid raster.")
        add(QgsProcessingParameterRasterLayer(
            self.LIKE, self.tr("Copy the grid of this raster"), optional=True),
            "The DEM gets this raster's extent and cells: in the contours' CRS, or a grid in degrees (worked "
            "where the contours are, each cell the height at its centre, written in the raster's CRS).")
        add(QgsProcessingParameterExtent(self.EXTENT, self.tr("Extent"), optional=True),
            "Area of the DEM. Empty: the contours' bounding box. Not used with a grid raster.")
        add(QgsProcessingParameterNumber(
            self.CAP, self.tr("Cap c of r/d (a skeleton point rises at most c intervals)"),
            QgsProcessingParameterNumber.Double, CAP_DEFAULT),
            "0 gives the plain TIN of the contour vertices.", advanced=True)
        add(QgsProcessingParameterFeatureSource(
            self.DOMAIN, self.tr("Data domain (polygons; default: convex hull of the contours)"),
            [QgsProcessing.TypeVectorPolygon], optional=True),
            "Cells outside these polygons are nodata, and skeleton branches whose empty discs reach "
            "beyond them give no heights.", advanced=True)
        self.addParameter(QgsProcessingParameterRasterDestination(
            self.OUTPUT, self.tr("DEM")))

    def params_of(self, parameters, context, like=None, extent=None):
        """The core's :class:`~..core.dem.run.DemParams` of a run, by their rules (a copied
        grid ``like`` leaves the cell size out); a value breaking one is refused naming the
        parameter (InputError)."""
        from ..core.dem.run import DemParams
        keys = self.number_keys() if like is None else {"cap": self.CAP}
        return self.core_rule(DemParams, keys, parameters, context, like=like, extent=extent)

    def number_keys(self) -> dict:
        """The core's names of this algorithm's number parameters and their keys here."""
        return {"cap": self.CAP, "resolution": self.RESOLUTION}

    def problem(self, parameters, context) -> str:
        self.params_of(parameters, context)
        return (self.input_problem(parameters, context) or domain_problem(self, parameters, context)
                or self.like_problem(parameters, context))

    def like_problem(self, parameters, context) -> str:
        """The copied grid's CRS checked before the run, by the run's own rule (a projected CRS
        other than the contours' is refused; one written another way, or degrees, are taken)."""
        from ..core.dem.grid import like_crs_refusal
        like_layer = self.parameterAsRasterLayer(parameters, self.LIKE, context)
        source = self.parameterAsSource(parameters, self.INPUT, context)
        if like_layer is None or source is None:
            return ""
        ours, theirs = source.sourceCrs(), like_layer.crs()
        if not (ours.isValid() and theirs.isValid()) or ours.isGeographic() or theirs.isGeographic():
            return ""           # no CRS to compare, or degrees: the run decides and says how
        e = source.sourceExtent()
        xy = np.array([[e.xMinimum(), e.yMinimum()], [e.xMaximum(), e.yMaximum()]])
        if same_crs(ours, theirs, xy, context):
            return ""
        return like_crs_refusal(like_layer.name(), crs_name(theirs), crs_name(ours))

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        from ..core.dem.grid import CopiedGrid
        from ..core.dem.run import run_dem
        from ..core.model import Cancelled, Grid, InputError

        source, field, chosen = self.elevation_field_of(parameters, context)
        log = RunLog(feedback)
        out = self.parameterAsOutputLayer(parameters, self.OUTPUT, context)
        if not out.lower().endswith((".tif", ".tiff")):
            raise QgsProcessingException(f"{out}: the DEM is written as a GeoTIFF (.tif)")
        try:
            contours, crs = read_source(self, source, field, "lines", context, feedback, field_chosen=chosen,
                                       layer=self.parameterAsVectorLayer(parameters, self.INPUT, context))
            like_layer = self.parameterAsRasterLayer(parameters, self.LIKE, context)
            like = extent = None
            if like_layer is not None:
                e = like_layer.extent()
                like = CopiedGrid(Grid(e.xMinimum(), e.yMaximum(), e.width() / like_layer.width(),
                                       e.height() / like_layer.height(), like_layer.width(), like_layer.height()),
                                  like_layer.crs().toWkt() if like_layer.crs().isValid() else None, like_layer.name())
            else:
                if self.parameterAsString(parameters, self.EXTENT, context):
                    r = self.parameterAsExtent(parameters, self.EXTENT, context, crs)
                    extent = (r.xMinimum(), r.yMinimum(), r.xMaximum(), r.yMaximum())
            params = self.params_of(parameters, context, like=like, extent=extent)
            domain_source = self.parameterAsSource(parameters, self.DOMAIN, context)
            domain = read_domain(domain_source, crs, context, log) if domain_source is not None else None
            writer = DemWriter(out, crs, lambda done, rows: feedback.setProgress(80.0 + 20.0 * done / rows),
                               like_layer.crs() if like_layer is not None else None)
            report = run_dem(contours, params, writer, domain=domain, crs_ops=qgis_crs_ops(context),
                             progress=lambda done, total, _n: feedback.setProgress(10.0 + 70.0 * done / total),
                             cancelled=feedback.isCanceled, log=lambda line: log.lines([line]))
            log.info(f"{out}: {report.cells}")
        except Cancelled:
            log.info("Cancelled")
            return {}
        except InputError as exc:
            raise QgsProcessingException(self.refusal(exc, self.number_keys())) from None
        if context.willLoadLayerOnCompletion(out):
            details = context.layerToLoadOnCompletionDetails(out)
            what = dem_details(report.grid.res_x, params.cap, CAP_DEFAULT,
                               like_layer.name() if like_layer is not None else None)
            name_details(details, out, output_name(source.sourceName(), "DEM", what))
            styler = DemStyler(output_name(source.sourceName(), "hillshade", what), details.project)
            details.setPostProcessor(styler)
            sip.transferto(styler, styler)     # lives as long as the C++ side the context owns
        return {self.OUTPUT: out}


class DemWriter:
    """The DEM run's writer for QGIS: the strips to a GeoTIFF with QGIS's own GDAL, in ``crs``
    (a copied grid's CRS, by its WKT, when the contours have none)."""

    def __init__(self, path: str, crs, progress=None, like_crs=None):
        self.path, self.crs, self.progress, self.like_crs = path, crs, progress, like_crs

    def write(self, grid, blocks, crs_wkt=None) -> None:
        from ..core.model import NODATA
        crs = self.crs
        if crs_wkt is not None and not (crs.isValid() and not is_undefined(crs.toWkt())):
            crs = QgsCoordinateReferenceSystem.fromWkt(crs_wkt)
        elif crs_wkt is not None and self.like_crs is not None and crs_wkt == self.like_crs.toWkt() \
                and crs_wkt != crs.toWkt():
            crs = self.like_crs                 # a grid in degrees: written in its own CRS
        progress = None if self.progress is None else (lambda done: self.progress(done, grid.height))
        write_dem(self.path, grid, blocks, crs, NODATA, progress)


def qgis_crs_ops(context):
    """The DEM run's CRS operations done by QGIS (a copied grid's CRS against the contours')."""
    from ..core.dem.grid import CrsOps

    def crs_of(wkt):
        return QgsCoordinateReferenceSystem.fromWkt(wkt)

    return CrsOps(same=lambda a, b, at: same_crs(crs_of(a), crs_of(b), at, context),
                  geographic=lambda w: crs_of(w).isGeographic(),
                  transformer=lambda src, dst: xy_transform(crs_of(src), crs_of(dst), context),
                  name=lambda w: crs_name(crs_of(w)))


def write_dem(path, grid, blocks, crs, nodata, progress=None):
    """Write strips ``(row0, float32 block)`` as a compressed Float32 GeoTIFF with QGIS's GDAL,
    through a temporary file beside ``path`` that replaces it only when complete."""
    from ..core.io.atomic import AtomicFile
    out = AtomicFile(path, "terrain-dem", ".tif")
    provider = None
    try:
        writer = QgsRasterFileWriter(out.tmp)
        writer.setOutputFormat("GTiff")
        options = ["COMPRESS=DEFLATE", "PREDICTOR=3", "BIGTIFF=IF_SAFER"]
        if grid.width >= 256 and grid.height >= 256:
            options += ["TILED=YES", "BLOCKXSIZE=256", "BLOCKYSIZE=256"]
        writer.setCreateOptions(options)
        xmin, ymin, xmax, ymax = grid.bounds
        provider = writer.createOneBandRaster(Qgis.Float32, grid.width, grid.height,
                                              QgsRectangle(xmin, ymin, xmax, ymax), crs)
        if provider is None or not provider.isValid():
            raise QgsProcessingException(f"cannot write {path}: GDAL could not create the file")
        provider.setNoDataValue(1, nodata)
        provider.setEditable(True)
        for row0, block in blocks:
            qb = QgsRasterBlock(Qgis.Float32, grid.width, block.shape[0])
            qb.setData(QByteArray(block.astype("<f4").tobytes()))
            if not provider.writeBlock(qb, 1, 0, row0):
                raise QgsProcessingException(f"cannot write {path}: writing rows from {row0} failed")
            if progress:
                progress(row0 + block.shape[0])
        provider.setEditable(False)
        provider = None                      # closes the file
        out.commit()
    except BaseException:
        provider = None
        out.discard()
        raise
