"""Analytic terrains contoured by GDAL, for the structure-line tests (SPEC §18)."""
from __future__ import annotations

import numpy as np


def contour_parts(z: np.ndarray, x0: float, y0: float, cell: float, interval: float, offset: float = 0.5):
    """Contours of a grid ``z`` (rows from north to south, ``x0, y0`` the north-west corner)
    with GDAL's contour generator: [(xy, closed, elevation, contour_id)]."""
    from osgeo import gdal, ogr
    rows, cols = z.shape
    ds = gdal.GetDriverByName("MEM").Create("", cols, rows, 1, gdal.GDT_Float64)
    ds.SetGeoTransform((x0, cell, 0.0, y0, 0.0, -cell))
    band = ds.GetRasterBand(1)
    band.WriteArray(z)
    vec = ogr.GetDriverByName("Memory").CreateDataSource("")
    lay = vec.CreateLayer("c")
    lay.CreateField(ogr.FieldDefn("id", ogr.OFTInteger))
    lay.CreateField(ogr.FieldDefn("elev", ogr.OFTReal))
    gdal.ContourGenerate(band, interval, offset, [], 0, 0.0, lay, 0, 1)
    parts = []
    for k, f in enumerate(lay):
        g = f.GetGeometryRef()
        xy = np.array(g.GetPoints(), dtype=float)[:, :2]
        closed = len(xy) > 3 and np.allclose(xy[0], xy[-1])
        if closed:
            xy = xy[:-1]
        if len(xy) >= 2:
            parts.append((xy, closed, f.GetField("elev"), k))
    return parts


def grid(fn, half: float, cell: float):
    """``fn(x, y)`` sampled on a square grid of side 2·half centred on the origin (cell centres)."""
    n = int(round(2 * half / cell))
    c = -half + cell * (np.arange(n) + 0.5)
    x, y = np.meshgrid(c, c[::-1])
    return fn(x, y), -half, half


def tilted_v(x, y):
    """A V valley along the y axis, falling toward -y: thalweg x = 0."""
    return 0.3 * np.abs(x) + 0.1 * y + 200.0


def two_valleys(x, y):
    """Two V valleys meeting at the origin: one along x = y (y > 0 side), one along x = -y,
    the main valley below along x = 0 (y < 0), falling toward -y."""
    d1 = np.abs(x - y) / np.sqrt(2)
    d2 = np.abs(x + y) / np.sqrt(2)
    upper = np.minimum(d1, d2)
    v = np.where(y > 0, upper, np.abs(x))
    return 0.3 * v + 0.1 * y + 200.0


def cone(x, y):
    """A cone: summit at the origin, ridges nowhere in particular (a line to the summit)."""
    return 300.0 - 0.2 * np.hypot(x, y)


def saddle(x, y):
    """Two round hills at (±400, 0) with a saddle between them at the origin."""
    return 100.0 + 80.0 * (np.exp(-((x - 400) ** 2 + y ** 2) / (2 * 250.0 ** 2))
                           + np.exp(-((x + 400) ** 2 + y ** 2) / (2 * 250.0 ** 2)))


def two_hills(x, y):
    """Two round hills of different heights (180 and 140) on a plain at 100, 600 apart."""
    return (100.0 + 80.0 * np.exp(-((x + 300.0) ** 2 + y ** 2) / 150.0 ** 2)
            + 40.0 * np.exp(-((x - 300.0) ** 2 + y ** 2) / 120.0 ** 2))


def tilted_v_hollow(x, y):
    """The tilted V with a closed hollow on its floor, 30 m deep at (0, 150): a pit whose
    water spills down the valley over the hollow's lower rim."""
    return tilted_v(x, y) - 30.0 * np.exp(-(x ** 2 + (y - 150.0) ** 2) / (2 * 60.0 ** 2))


def three_hills(x, y):
    """Three round hills in a row on a plain at 100, summits 150, 170 and 190 at x = -500, 0
    and 500: two saddles, the lowest hill's divide over the middle one to the highest."""
    return 100.0 + sum(dz * np.exp(-((x - x0) ** 2 + y ** 2) / (2 * 150.0 ** 2))
                       for x0, dz in ((-500.0, 50.0), (0.0, 70.0), (500.0, 90.0)))


def roof(x, y):
    """Two planes falling from a crest along the x axis, 0.1 to either side: straight contours
    every 100 m (|y| = 95, 195, ... at 10 m contours), no valley anywhere."""
    return 300.0 - 0.1 * np.abs(y) + 0.0 * x


def hills_on_a_plain(x, y):
    """Two cones (summits 255 and 225 at (∓450, 350), their feet 300 m round) on a plain at
    about 105 that falls 0.002 toward -y, a scarp down to 80 from y = -350 to -500, and a
    trench 10 m deep and 120 m wide across the plain along x = -150 (y < 300) down to the
    scarp: a valley the contours show (the 100.5 contour runs up it), carrying the plain's
    water across it. Elsewhere on the plain, more than about 100 m from the cones' feet, the
    trench and the scarp, the ground is a plane: no valley, no ridge."""
    cones = np.maximum(np.maximum(0.0, 150.0 - 0.5 * np.hypot(x + 450.0, y - 350.0)),
                       np.maximum(0.0, 120.0 - 0.5 * np.hypot(x - 450.0, y - 350.0)))
    plain = 105.0 + 0.002 * y - 25.0 * np.clip((-350.0 - y) / 150.0, 0.0, 1.0)
    trench = 10.0 * np.maximum(0.0, 1.0 - np.abs(x + 150.0) / 60.0) * (y < 300.0)
    return plain + cones - trench
