"""terrainskeleton:contourdem — Contours to DEM (skeleton-enhanced TIN), SPEC §16."""
from __future__ import annotations

import dataclasses
import os
import tempfile

from qgis.core import (Qgis, QgsHillshadeRenderer, QgsProcessing, QgsProcessingException,
                       QgsProcessingLayerPostProcessorInterface,
                       QgsProcessingParameterExtent, QgsProcessingParameterFeatureSource,
                       QgsProcessingParameterField, QgsProcessingParameterNumber,
                       QgsProcessingParameterRasterDestination, QgsProcessingParameterRasterLayer,
                       QgsRasterBlock, QgsRasterFileWriter, QgsRectangle)
from qgis.PyQt import sip
from qgis.PyQt.QtCore import QByteArray

from .base import GROUP_DEM, TerrainSkeletonAlgorithm
from .common import domain_problem, push_lines, read_domain, read_source

HELP_TEXT = """Interpolates a DEM from contour lines like a TIN of the contour vertices (QGIS's
TIN interpolation), without its flat terraces: where a triangle has all three corners on one
level (ridge crests, hilltops, valley bottoms), the skeleton of that level (the Voronoi vertices
of its contours) gives points with a height, the slope outside the contour continued inward and
capped below the next level. Cells
outside the data domain (the contours' convex hull, or the polygons given) are nodata.

Grid: copy the grid of an existing raster, or give a cell size and an extent (default: the
contours' bounding box, about 1000 cells along its longer side).

Output: a Float32, compressed GeoTIFF in the contours' CRS (geographic layers go to the UTM zone
of their centre), the same as the command line terrain-dem INPUT -o DEM.tif."""


class DemStyler(QgsProcessingLayerPostProcessorInterface):
    """A loaded DEM is drawn as a hillshade (sun from the north-west, 45° high)."""

    def postProcessLayer(self, layer, context, feedback):  # noqa: N802
        renderer = QgsHillshadeRenderer(layer.dataProvider(), 1, 315.0, 45.0)
        renderer.setMultiDirectional(True)
        layer.setRenderer(renderer)
        layer.triggerRepaint()



class ContourDem(TerrainSkeletonAlgorithm):
    HELP = HELP_TEXT
    HELP_PAGE = "contourdem"
    GROUP = GROUP_DEM
    INPUT = "INPUT"
    ELEVATION_FIELD = "ELEVATION_FIELD"
    RESOLUTION = "RESOLUTION"
    LIKE = "LIKE"
    EXTENT = "EXTENT"
    CAP = "CAP"
    DOMAIN = "DOMAIN"
    OUTPUT = "OUTPUT"

    def name(self):
        return "contourdem"

    def displayName(self):  # noqa: N802
        return self.tr("Contours to DEM (skeleton-enhanced TIN)")

    def initAlgorithm(self, config=None):  # noqa: N802
        add = self.add_parameter

        add(QgsProcessingParameterFeatureSource(
            self.INPUT, self.tr("Contour lines"), [QgsProcessing.TypeVectorLine, QgsProcessing.TypeVectorPolygon]),
            "Contour lines or polygons (every ring is a contour), 2D with an elevation field or 3D.")
        add(QgsProcessingParameterField(
            self.ELEVATION_FIELD, self.tr("Elevation field"), None, self.INPUT,
            QgsProcessingParameterField.Numeric, optional=True),
            "Numeric field holding each contour's elevation. Leave empty to use the geometry's Z.")
        add(QgsProcessingParameterNumber(
            self.RESOLUTION, self.tr("Cell size (ground units)"), QgsProcessingParameterNumber.Double,
            None, optional=True, minValue=0.0),
            "Size of the square cells in the contours' CRS unit. Empty: a round size giving about "
            "1000 cells along the longer side. Not used with a grid raster.")
        add(QgsProcessingParameterRasterLayer(
            self.LIKE, self.tr("Copy the grid of this raster"), optional=True),
            "The DEM gets this raster's extent and cells; it must be in the contours' CRS.")
        add(QgsProcessingParameterExtent(self.EXTENT, self.tr("Extent"), optional=True),
            "Area of the DEM. Empty: the contours' bounding box. Not used with a grid raster.")
        add(QgsProcessingParameterNumber(
            self.CAP, self.tr("Cap c of r/d (a skeleton point rises at most c intervals)"),
            QgsProcessingParameterNumber.Double, 0.6, minValue=0.0),
            "0 gives the plain TIN of the contour vertices.", advanced=True)
        add(QgsProcessingParameterFeatureSource(
            self.DOMAIN, self.tr("Data domain (polygons; default: convex hull of the contours)"),
            [QgsProcessing.TypeVectorPolygon], optional=True),
            "Cells outside these polygons are nodata, and skeleton branches whose empty discs reach "
            "beyond them give no heights.", advanced=True)
        self.addParameter(QgsProcessingParameterRasterDestination(
            self.OUTPUT, self.tr("DEM")))

    def checkParameterValues(self, parameters, context):  # noqa: N802
        ok, message = super().checkParameterValues(parameters, context)
        if ok:
            message = domain_problem(self, parameters, context)
            ok = not message
        return ok, message

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        from ..core.dem.grid import default_resolution, rasterize, refuse_outside
        from ..core.dem.surface import build_surface
        from ..core.model import NODATA, Grid
        from ..core.model import Cancelled, InputError
        from ..core.levels import build_layers
        from ..core.report import ReadReport

        source = self.parameterAsSource(parameters, self.INPUT, context)
        if source is None:
            raise QgsProcessingException(self.invalidSourceError(parameters, self.INPUT))
        field = self.parameterAsString(parameters, self.ELEVATION_FIELD, context) or None
        out = self.parameterAsOutputLayer(parameters, self.OUTPUT, context)
        if not out.lower().endswith((".tif", ".tiff")):
            raise QgsProcessingException(f"{out}: the DEM is written as a GeoTIFF (.tif)")
        cap = self.parameterAsDouble(parameters, self.CAP, context)
        try:
            contours, crs = read_source(self, source, field, "lines", context, feedback)
            like = self.parameterAsRasterLayer(parameters, self.LIKE, context)
            if like is not None:
                if crs.isValid() and like.crs().isValid() and like.crs() != crs:
                    if contours.reprojected_to:
                        raise InputError(f"{like.name()}: its CRS ({like.crs().authid()}) differs from the DEM's: the "
                                         f"contours are geographic and go to {crs.authid()}; warp it to "
                                         f"{crs.authid()} or give a cell size and an extent")
                    raise InputError(f"{like.name()}: its CRS ({like.crs().authid()}) differs from the contours' "
                                     f"({crs.authid()}); warp it or give a cell size and an extent")
                e = like.extent()
                grid = Grid(e.xMinimum(), e.yMaximum(), e.width() / like.width(), e.height() / like.height(),
                            like.width(), like.height())
                refuse_outside(grid.bounds, contours, f"{like.name()}'s grid")
            else:
                lo, hi = contours.xy.min(axis=0), contours.xy.max(axis=0)
                box = (lo[0], lo[1], hi[0], hi[1])
                if self.parameterAsString(parameters, self.EXTENT, context):
                    r = self.parameterAsExtent(parameters, self.EXTENT, context, crs)
                    box = (r.xMinimum(), r.yMinimum(), r.xMaximum(), r.yMaximum())
                refuse_outside(box, contours, "the extent")
                text = self.parameterAsString(parameters, self.RESOLUTION, context)
                res = self.parameterAsDouble(parameters, self.RESOLUTION, context) if text not in ("", None) else None
                if res is not None and not res > 0:
                    raise InputError("the cell size must be a positive number")
                if res is None:
                    res = default_resolution(*box)
                    feedback.pushInfo(f"cell size {res:g}")
                grid = Grid.covering(*box, res)
            layers, origin = build_layers(contours.xy, contours.offsets, contours.closed, contours.elevation,
                                          contours.contour_id, contours.part_index)
            read = dataclasses.replace(contours.report or ReadReport(source=source.sourceName()), levels=len(layers))
            push_lines(feedback, read.lines())

            def progress(fraction, message):
                feedback.setProgress(10.0 + 70.0 * fraction)

            domain_source = self.parameterAsSource(parameters, self.DOMAIN, context)
            domain = read_domain(domain_source, crs, context, feedback) if domain_source is not None else None
            surface = build_surface(layers, None, origin, cap=cap,
                                    progress=progress, cancelled=feedback.isCanceled, domain=domain)
            push_lines(feedback, surface.report.lines())
            rows = max(256, (1 << 20) // grid.width // 256 * 256)
            write_dem(out, grid, rasterize(surface, grid, rows, cancelled=feedback.isCanceled), crs, NODATA,
                      lambda done: feedback.setProgress(80.0 + 20.0 * done / grid.height))
            feedback.pushInfo(f"{out}: {grid.width} x {grid.height} cells of {grid.res_x:g} x {grid.res_y:g}")
        except Cancelled:
            feedback.pushInfo("Cancelled")
            return {}
        except InputError as exc:
            raise QgsProcessingException(str(exc)) from None
        if context.willLoadLayerOnCompletion(out):
            details = context.layerToLoadOnCompletionDetails(out)
            details.name = self.tr("DEM (skeleton-enhanced TIN)")
            styler = DemStyler()
            details.setPostProcessor(styler)
            sip.transferto(styler, styler)     # lives as long as the C++ side the context owns
        return {self.OUTPUT: out}


def write_dem(path, grid, blocks, crs, nodata, progress=None):
    """Write strips ``(row0, float32 block)`` as a compressed Float32 GeoTIFF with QGIS's GDAL,
    through a temporary file beside ``path`` that replaces it only when complete."""
    folder = os.path.dirname(os.path.abspath(path)) or "."
    fd, tmp = tempfile.mkstemp(prefix=".terrain-dem-", suffix=".tif", dir=folder)
    os.close(fd)
    os.unlink(tmp)
    provider = None
    try:
        writer = QgsRasterFileWriter(tmp)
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
        del provider
        provider = None
        os.replace(tmp, path)
    except BaseException:
        provider = None
        for leftover in (tmp, tmp + ".aux.xml"):
            if os.path.exists(leftover):
                os.unlink(leftover)
        raise
