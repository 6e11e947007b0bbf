"""The CRS plan of :mod:`..crs` carried out with pyproj: a CRS read from text, the reprojection
to the UTM zone, and the end of reading (the plan applied to the parts collected)."""
from __future__ import annotations

import numpy as np

from ..contours import PartCollector
from ..crs import CrsInfo, is_undefined
from ..model import Contours, InputError
from .gdal import short_error


def crs_info(text: str | None, source: str, given: bool = False) -> CrsInfo | None:
    """A CRS (WKT, ``EPSG:n``, PROJ string) as the :class:`~.crs.CrsInfo` of the CRS plan,
    read with pyproj; None when there is none or it is a GeoPackage "undefined" SRS.

    A CRS given by the user (``given``) that pyproj cannot read is refused; a file's
    unreadable CRS is taken as none (the plan then refuses coordinates that look like degrees).
    """
    if is_undefined(text):
        return None
    from pyproj import CRS
    try:
        crs = CRS.from_user_input(text)
    except Exception as exc:
        if given:
            raise InputError(f"--crs {text!r}: not a CRS pyproj knows ({short_error(exc)})") from None
        return None
    name = _name(crs)
    if crs.is_geographic:
        return CrsInfo(crs.to_wkt(), name, True, float("nan"), "degree")
    axis = next((a for a in crs.axis_info if a.unit_conversion_factor), None)
    factor = float(axis.unit_conversion_factor) if axis else 1.0
    return CrsInfo(crs.to_wkt(), name, False, factor, axis.unit_name if axis else "metre")


def _name(crs) -> str:
    """A CRS's name for messages; a CRS given as a PROJ string has none ("unknown"), so its
    projection and parameters stand for it."""
    if crs.name and crs.name != "unknown":
        return crs.name
    import warnings
    with warnings.catch_warnings():       # pyproj warns that a PROJ string loses detail: it is only said
        warnings.simplefilter("ignore", UserWarning)
        text = crs.to_proj4() or ""
    return text.replace(" +type=crs", "") or "unknown"


def reprojection(info: CrsInfo):
    """The pyproj transform of the CRS plan: (xy, epsg) -> xy in EPSG:epsg."""
    def transform(xy, epsg):
        from pyproj import CRS, Transformer
        tr = Transformer.from_crs(CRS.from_wkt(info.wkt), CRS.from_epsg(epsg), always_xy=True)
        x, y = tr.transform(xy[:, 0], xy[:, 1])
        return np.column_stack([x, y])
    return transform


def epsg_wkt(epsg: int) -> str:
    from pyproj import CRS
    return CRS.from_epsg(epsg).to_wkt()


def finish_read(collect: PartCollector, file_wkt: str | None, crs: str | None) -> Contours:
    """Apply the CRS plan (the file's CRS, or ``crs`` given by the user) and finish."""
    info = crs_info(crs, collect.source, given=True) if crs else crs_info(file_wkt, collect.source)
    if crs and not is_undefined(file_wkt):
        collect.notes.append(f"note: --crs {crs} replaces the input's own CRS")
    elif not crs and not is_undefined(file_wkt) and info is None:
        collect.notes.append("warning: the input's CRS could not be read; it is taken as having none")
    return collect.finish(info, reprojection(info) if info else None, target_wkt=epsg_wkt)
