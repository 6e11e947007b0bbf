"""Reading and writing files outside QGIS (fiona, pyogrio, pyproj, rasterio).

- :mod:`.vector`, :mod:`.xyz`: contours from a vector file or elevation points from an ``x y z``
  file, through the input rules of :mod:`..contours`; :mod:`.stream`: the level source that
  reads a file by elevation ranges; :mod:`.domain`: the data domain from a polygon file.
- :mod:`.output`: the output tables of SPEC §13 and the GeoPackage writer; :mod:`.raster`:
  GeoTIFF grids; :mod:`.atomic`: output files that replace their target only when complete.
- :mod:`.crs`, :mod:`.gdal`, :mod:`.wkb`: the CRS plan with pyproj, GDAL's names and errors,
  WKB with numpy.
"""
from .domain import read_domain
from .output import LAYER_NAMES, GeoPackageWriter, result_tables, write_geopackage, write_tables
from .raster import read_grid, write_geotiff
from .stream import open_source
from .vector import holds_points, is_xyz, list_layers, read_contours
from .xyz import read_xyz

__all__ = ["LAYER_NAMES", "GeoPackageWriter", "holds_points", "is_xyz", "list_layers", "open_source", "read_contours",
           "read_domain", "read_grid", "read_xyz", "result_tables", "write_geopackage", "write_geotiff",
           "write_tables"]
