"""Units in messages: an area is said in the CRS's unit squared (m², ft², US ft²) where the unit
is known, and in "square ground units" only where it is not (no CRS)."""
import math

import fiona
import numpy as np
import pytest

from terrain_skeleton.core.cli.skeleton import main
from terrain_skeleton.core.crs import CrsInfo, plan_crs
from terrain_skeleton.core.units import area_words, unit_symbol

#: a US survey foot in metres, by its definition
US_FOOT = 1200.0 / 3937.0


@pytest.mark.parametrize("name, metres, symbol", [
    ("metre", 1.0, "m"), ("foot", 0.3048, "ft"), ("US survey foot", 0.3048006096012192, "US ft"),
    ("kilometre", 1000.0, "km"), ("Clarke's foot", 0.3047972654, "Clarke's foot"),
])
def test_unit_symbol_by_its_length(name, metres, symbol):
    assert unit_symbol(name, metres) == symbol


def test_area_words():
    assert area_words(140561.2, "m") == "140561 m²"
    assert area_words(2.5e6, "US ft") == "2.5e+06 US ft²"
    assert area_words(7, "Clarke's foot") == "7 square Clarke's foot"
    assert area_words(7, None) == "7 square ground units"


def test_the_crs_plan_knows_the_unit_of_the_coordinates():
    xy = np.array([[500000.0, 5000000.0], [501000.0, 5001000.0]])
    metric = CrsInfo("WKT", "WGS 84 / UTM zone 34N", False, 1.0, "metre")
    feet = CrsInfo("WKT", "NAD83 / New York Long Island (ftUS)", False, US_FOOT, "US survey foot")
    assert plan_crs(metric, xy, "s").unit == "m"
    assert plan_crs(feet, xy, "s").unit == "US ft"
    # degrees are reprojected to UTM: metres
    lonlat = np.array([[18.5, 45.7], [18.6, 45.8]])
    assert plan_crs(CrsInfo("WKT", "WGS 84", True, math.nan, "degree"), lonlat, "s").unit == "m"
    # no CRS, or a unit without a length: taken as metres, but not known
    assert plan_crs(None, xy, "s").unit is None
    assert plan_crs(CrsInfo("WKT", "odd", False, math.nan, "unknown"), xy, "s").unit is None


def _rings(path, crs, scale):
    """Two nested wavy rings (levels 0 and 10), ``scale`` units a metre, in ``crs`` (None: none)."""
    t = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    schema = {"geometry": "LineString", "properties": {"h": "float"}}
    with fiona.open(path, "w", driver="GPKG", schema=schema, crs=crs) as dst:
        for r, z, phase in ((100.0, 0.0, 0.0), (60.0, 10.0, 0.02)):
            a = t + phase
            x = 5e5 + scale * r * np.cos(a) * (1 + 0.2 * np.sin(3 * a))
            y = 5e5 + scale * r * np.sin(a)
            pts = list(zip(x.tolist(), y.tolist()))
            dst.write({"geometry": {"type": "LineString", "coordinates": pts + pts[:1]}, "properties": {"h": z}})
    return str(path)


@pytest.mark.parametrize("crs, scale, says, unit", [
    ("EPSG:32634", 1.0, "contributing area of 5000 m²", "m"),
    ("EPSG:2263", 1.0 / US_FOOT, "contributing area of 5000 US ft²", "US ft"),     # NAD83 / New York LI, US feet
    (None, 1.0, "contributing area of 5000 square ground units", "ground units"),
])
def test_the_run_says_the_minimum_area_in_the_crs_unit_squared(tmp_path, capsys, crs, scale, says, unit):
    """... and the residual threshold, a distance, in the unit itself."""
    src = _rings(tmp_path / "rings.gpkg", crs, scale)
    assert main([src, "-o", str(tmp_path / "out.gpkg"), "--elevation-field", "h", "--min-area", "5000"]) == 0
    err = capsys.readouterr().err
    line = [s for s in err.splitlines() if "structure lines:" in s]
    assert len(line) == 1 and says in line[0], err
    rule = [s for s in err.splitlines() if "residual threshold SVO*pi/2" in s]
    assert len(rule) == 1 and rule[0].endswith(f" {unit}"), err
