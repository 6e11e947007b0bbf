"""The CRS plan shared by both doors: reproject or not, to what, and the unit of the threshold.

SPEC §1: the skeleton is computed in a projected CRS, never in degrees. A door describes the
input's CRS as a :class:`CrsInfo` (the command line with pyproj, QGIS with its
``QgsCoordinateReferenceSystem``) and calls :func:`plan_crs` with the coordinates as read; the
plan says what to do, the door does the transform with its own library. No pyproj or QGIS here.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from .model import InputError
from .units import unit_symbol

#: names GeoPackage (and GDAL) give to "no CRS": such a layer is taken as having none
UNDEFINED_NAMES = ("undefined geographic srs", "undefined cartesian srs", "undefined srs")

#: GeoPackage's "no CRS" for cartesian coordinates (srs_id -1), for a writer that needs a CRS
#: object; with no CRS at all QGIS writes srs_id 0, the undefined *geographic* SRS (degrees)
UNDEFINED_CARTESIAN_WKT = ('LOCAL_CS["Undefined Cartesian SRS",LOCAL_DATUM["unknown",32767],'
                           'UNIT["metre",1,AUTHORITY["EPSG","9001"]],AXIS["Easting",EAST],AXIS["Northing",NORTH]]')

#: a CRS-less input whose coordinates all lie in the lon/lat ranges and span less than this
#: many units looks like degrees
DEGREE_SPAN = 10.0

#: a reprojected input spanning more degrees of longitude than this is distorted in one zone
ZONE_WIDTH = 6.0


@dataclass(frozen=True)
class CrsInfo:
    """What a door knows of the input's CRS.

    Attributes
    ----------
    wkt : the CRS as WKT (written to the output when the CRS is kept)
    name : its name, for messages
    geographic : True for longitude/latitude in an angular unit
    metres_per_unit : length of the linear unit in metres (projected CRSs); ignored when geographic
    unit : name of the unit, for messages
    """

    wkt: str
    name: str = ""
    geographic: bool = False
    metres_per_unit: float = 1.0
    unit: str = "metre"


@dataclass(frozen=True)
class CrsPlan:
    """The decision for one input.

    Attributes
    ----------
    output : {"source", "utm", "none"}
        ``source``: the coordinates stay in the input's CRS, which the output gets;
        ``utm``: reproject to ``target_epsg`` (WGS 84 / UTM), the output's CRS;
        ``none``: the coordinates are used as read and the output has no CRS.
    target_epsg : EPSG code of the UTM zone, or None
    metres_per_unit : length of the working unit in metres (the SVO is converted to it)
    message : the decision in words, for the report
    warning : a warning line for the report, or None
    unit : the working unit for messages (:func:`unit_symbol`: ``m``, ``ft``, ...), or None
        when it is not known (no CRS, or a unit without a length: taken as metres)
    """

    output: str
    target_epsg: int | None = None
    metres_per_unit: float = 1.0
    message: str = ""
    warning: str | None = None
    unit: str | None = None

    @property
    def reproject(self) -> bool:
        return self.output == "utm"


def is_undefined(wkt: str | None) -> bool:
    """Is ``wkt`` missing or one of GeoPackage's "undefined" SRSs (srs_id 0, -1, GDAL's 99999)?"""
    if wkt is None or not str(wkt).strip():
        return True
    m = re.match(r'\s*[A-Z_]+\s*\[\s*"([^"]*)"', str(wkt))
    name = (m.group(1) if m else str(wkt)).strip().casefold()
    return name in UNDEFINED_NAMES


_UNIT = re.compile(r'(?:LENGTHUNIT|UNIT)\s*\[\s*"([^"]*)"\s*,\s*([0-9.eE+-]+)')


def wkt_linear_unit(wkt: str):
    """Name and length in metres of a projected CRS's unit, read from its WKT (the last
    ``UNIT``/``LENGTHUNIT`` of WKT 1 and 2); None when there is none. Lets a door whose own
    unit table is coarse (QGIS 3.22 has one foot for international and US survey feet) give
    the same factor as pyproj."""
    found = [(name, float(f)) for name, f in _UNIT.findall(str(wkt or ""))
             if name.casefold() not in ("degree", "radian", "grad", "arc-second", "arc-minute")]
    if not found:
        return None
    return found[-1]


def utm_epsg(lon: float, lat: float) -> int:
    """EPSG code of the WGS 84 UTM zone containing (lon, lat); lon in any turn."""
    lon = (float(lon) + 180.0) % 360.0 - 180.0
    zone = int(math.floor((lon + 180.0) / 6.0)) % 60 + 1
    return (32600 if lat >= 0 else 32700) + zone


def utm_name(epsg: int) -> str:
    return f"WGS 84 / UTM zone {epsg % 100}{'N' if epsg < 32700 else 'S'}"


def longitude_span(lon) -> tuple[float, float]:
    """Centre and width of the smallest arc of the circle holding all longitudes.

    Longitudes on both sides of the antimeridian (179.9 and -179.9) are 0.2 degrees apart,
    not 359.8: the arc left free is the largest gap between consecutive longitudes, and the
    data's centre is the middle of the rest. O(n log n).

    Returns
    -------
    centre : in [-180, 180)
    width : in [0, 360)
    """
    lon = np.unique(np.mod(np.asarray(lon, dtype=float), 360.0))
    if len(lon) == 0:
        return 0.0, 0.0
    gaps = np.diff(np.concatenate([lon, [lon[0] + 360.0]]))
    k = int(np.argmax(gaps))
    start = lon[(k + 1) % len(lon)]                  # first longitude after the largest gap
    width = 360.0 - float(gaps[k])
    centre = (start + 0.5 * width + 180.0) % 360.0 - 180.0
    return float(centre), width


def degrees_fit(lo, hi) -> bool:
    """Can coordinates from ``lo`` to ``hi`` (x, y) be longitude / latitude at all?"""
    return bool(lo[0] >= -360 and hi[0] <= 360 and lo[1] >= -90 and hi[1] <= 90)


def looks_like_degrees(xy: np.ndarray) -> bool:
    """Do these coordinates fit longitude/latitude, spanning less than :data:`DEGREE_SPAN`?"""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(xy) == 0:
        return False
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    return bool(lo[0] >= -180 and hi[0] <= 180 and lo[1] >= -90 and hi[1] <= 90
                and (hi - lo).max() < DEGREE_SPAN)


def plan_crs(info: CrsInfo | None, xy: np.ndarray, source: str,
             crs_hint: str = "give it with --crs") -> CrsPlan:
    """Decide what to do with the CRS of an input (SPEC §1).

    Parameters
    ----------
    info : the input's CRS, or None when it has none (an undefined GeoPackage SRS included:
        the door passes None when :func:`is_undefined` holds)
    xy : (n, 2) float array, the coordinates as read (in ``info``'s axis order x = easting or
        longitude)
    source : name of the input, for messages
    crs_hint : how the user of this door gives a CRS, appended to the refusal

    Returns
    -------
    CrsPlan

    Raises
    ------
    InputError
        A CRS-less input whose coordinates look like degrees: the skeleton must not be
        computed in degrees, and metres cannot be guessed.
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if info is None:
        if looks_like_degrees(xy):
            lo, hi = xy.min(axis=0), xy.max(axis=0)
            raise InputError(
                f"{source}: has no CRS and its coordinates look like degrees (x {lo[0]:.6g} to "
                f"{hi[0]:.6g}, y {lo[1]:.6g} to {hi[1]:.6g}); the skeleton is not computed in degrees: "
                f"{crs_hint} (EPSG:4326 for longitude/latitude)")
        return CrsPlan("none", message="the input has no CRS: its coordinates are taken as metres")
    if not info.geographic:
        factor = info.metres_per_unit
        if not (math.isfinite(factor) and factor > 0):
            return CrsPlan("source", message=f"CRS {info.name}: its unit is unknown, taken as metres")
        if abs(factor - 1.0) > 1e-12:
            return CrsPlan("source", metres_per_unit=float(factor),
                           message=f"CRS {info.name}: its unit is {info.unit} ({factor:g} m); the smallest "
                                   f"visible object is converted to it and a given threshold is in it",
                           unit=unit_symbol(info.unit, factor))
        return CrsPlan("source", message=f"CRS {info.name}", unit="m")
    if len(xy) == 0:
        return CrsPlan("source", message=f"CRS {info.name}")
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    if not degrees_fit(lo, hi):
        # a GeoJSON without a "crs" member is WGS 84 by definition, yet often holds metres
        return CrsPlan("none", message=f"CRS {info.name}: coordinates taken as metres, output without CRS",
                       warning=f"the CRS ({info.name}) is geographic but the coordinates are not degrees "
                               f"(x {lo[0]:.6g} to {hi[0]:.6g}, y {lo[1]:.6g} to {hi[1]:.6g}); they are "
                               "taken as metres and the output has no CRS")
    lon, width = longitude_span(xy[:, 0])
    lat = 0.5 * (lo[1] + hi[1])
    epsg = utm_epsg(lon, lat)
    warning = None
    if width > ZONE_WIDTH:
        warning = f"the input spans {width:.1f} degrees of longitude: one UTM zone distorts it"
    return CrsPlan("utm", target_epsg=epsg,
                   message=f"geographic input ({info.name}) reprojected to {utm_name(epsg)} (EPSG:{epsg})",
                   warning=warning, unit="m")
