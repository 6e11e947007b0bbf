"""Command-line fuzzer: small degenerate, tiny, huge, duplicate, crossing and mixed inputs in
real formats (GeoPackage, Shapefile, GeoJSON, .xyz), run through ``cli.main`` in-process.

Whatever the input, the run ends cleanly: exit 0 with a valid GeoPackage holding the layers of
SPEC §13, or exit 2 with exactly one ``terrain-skeleton: error:`` line; never a traceback, never
a file left beside OUTPUT. Under CI (CI=true) the examples are fixed (derandomized profile).
"""
import contextlib
import io
import json
import os
import tempfile

import fiona
import numpy as np
import pyogrio
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from terrain_skeleton.core.cli.skeleton import main

EXAMPLES = int(os.environ.get("TS_FUZZ_EXAMPLES", 60))
#: SPEC §13 layers every run writes (graph's `nodes` and the optional `spheres` may join them)
REQUIRED = {"skeleton": "LineString Z", "pruned": "LineString Z", "arcs": "LineString Z",
            "crust": "LineString Z"}
OPTIONAL = {"spheres": "Point Z", "nodes": "Point Z", "valleys": "LineString Z", "ridges": "LineString Z"}

KINDS = ("ring",) * 8 + ("open",) * 3 + (
    "tiny_line", "tiny_ring", "single", "zero_length", "two_vertex_ring", "duplicate", "crossing",
    "touching", "polygon_hole", "multiline", "point", "empty", "spike", "repeated", "collinear",
    "multipolygon", "multipoint", "collection", "nan_vertex", "varying_z", "far_away")


def _ring(rng, centre, r, n):
    t = np.sort(rng.uniform(0, 2 * np.pi, n))
    rr = r * (1 + 0.15 * rng.uniform(-1, 1) * np.sin(3 * t + rng.uniform(0, 6)))
    xy = centre + np.column_stack([rr * np.cos(t), rr * np.sin(t)])
    if rng.random() < 0.5:
        xy = xy[::-1]                                   # clockwise
    return np.vstack([xy, xy[:1]])


def _geometry(kind, rng, scale, offset, features):
    """(geometry type, list of coordinate arrays or nested lists) for one feature kind."""
    c = offset + scale * rng.uniform(-50, 50, 2)
    if kind == "ring":
        return "LineString", _ring(rng, c, scale * rng.uniform(5, 100), int(rng.integers(3, 40)))
    if kind == "open":
        x = np.linspace(-100, 100, int(rng.integers(2, 30)))
        return "LineString", offset + scale * np.column_stack([x, rng.uniform(-60, 60) + 10 * np.sin(x / 20)])
    if kind == "tiny_line":                            # shorter than the merge tolerance
        return "LineString", np.array([c, c + scale * 1e-8])
    if kind == "tiny_ring":
        return "LineString", _ring(rng, c, scale * 3e-6, 5)
    if kind == "single":
        return "LineString", np.array([c])
    if kind == "zero_length":
        return "LineString", np.array([c, c, c])
    if kind == "two_vertex_ring":
        return "LineString", np.array([c, c + scale, c])
    if kind == "duplicate" and features:
        return features[int(rng.integers(len(features)))][:2]
    if kind == "crossing":
        return "LineString", np.array([c - scale * 80, c + scale * 80, c + scale * np.array([80, -80]),
                                       c - scale * np.array([80, -80])])
    if kind == "touching" and features and features[-1][0] == "LineString" and len(features[-1][1]) > 3:
        v = np.asarray(features[-1][1])[0]
        return "LineString", np.vstack([v, v + scale * np.array([10, 5]), v + scale * np.array([12, -4]), v])
    if kind == "polygon_hole":
        outer = _ring(rng, c, scale * 60, 20)
        hole = _ring(rng, c, scale * 20, 10)
        return "Polygon", [outer, hole]
    if kind == "multiline":
        return "MultiLineString", [_ring(rng, c, scale * 30, 12), _ring(rng, c + scale * 100, scale * 30, 12)]
    if kind == "point":
        return "Point", c
    if kind == "spike":                                # a needle: goes out and straight back
        return "LineString", np.array([c, c + scale * np.array([90, 0.001]), c + scale * np.array([0, 0.002])])
    if kind == "repeated":
        xy = _ring(rng, c, scale * 40, 12)
        return "LineString", np.repeat(xy, 3, axis=0)
    if kind == "collinear":
        return "LineString", c + scale * np.outer(np.linspace(0, 1, 7), [50, 20])
    if kind == "multipolygon":
        return "MultiPolygon", [[_ring(rng, c, scale * 25, 9)], [_ring(rng, c + scale * 70, scale * 25, 9)]]
    if kind == "multipoint":
        return "MultiPoint", c + scale * rng.uniform(-40, 40, (5, 2))
    if kind == "collection":
        return "GeometryCollection", [("LineString", _ring(rng, c, scale * 30, 10)), ("Point", c)]
    if kind == "nan_vertex":
        xy = _ring(rng, c, scale * 30, 10)
        xy[3] = np.nan
        return "LineString", xy
    if kind == "varying_z":                            # a 3D line that is no contour
        xy = _ring(rng, c, scale * 30, 10)
        return "LineStringVZ", np.column_stack([xy, np.arange(len(xy), dtype=float)])
    if kind == "far_away":                             # one feature 1e9 away from the others
        return "LineString", _ring(rng, c + 1e9, scale * 30, 10)
    return "Empty", None


def _geojson(gtype, coords, z, use_z):
    """A GeoJSON-like geometry dict (Z added when the elevation comes from Z)."""
    if coords is None:
        return None
    if gtype == "GeometryCollection":
        return {"type": gtype, "geometries": [_geojson(t, c, z, use_z) for t, c in coords]}
    if gtype == "LineStringVZ":
        return {"type": "LineString", "coordinates": np.asarray(coords).tolist()}
    if use_z and z is not None:
        return {"type": gtype, "coordinates": _with_z(coords, z)}
    return {"type": gtype, "coordinates": _plain(coords)}


def _with_z(coords, z):
    if isinstance(coords, list):
        return [_with_z(c, z) for c in coords]
    coords = np.asarray(coords, dtype=float)
    if coords.ndim == 1:
        return [*coords.tolist(), z]
    return np.column_stack([coords, np.full(len(coords), z)]).tolist()


def _plain(coords):
    if isinstance(coords, list):
        return [_plain(c) for c in coords]
    return np.asarray(coords, dtype=float).tolist()


@st.composite
def inputs(draw):
    fmt = draw(st.sampled_from(["gpkg", "shp", "geojson", "xyz"]))
    scale = draw(st.sampled_from([1e-6, 1e-2, 1.0, 1.0, 1e3, 1e6]))
    offset = np.array(draw(st.sampled_from([(0.0, 0.0), (5e5, 5e6), (5e5, 5e6), (1e7, -1e7), (3e11, 3e11),
                                            (2e12, 0.0)])))
    zbase = draw(st.sampled_from([0.0, 100.5, -50.0, 1e6, 1e200, -1e200]))
    zstep = draw(st.sampled_from([10.0, 1e-9, 1e190]))
    use_z = fmt == "xyz" or draw(st.booleans())
    kinds = draw(st.lists(st.sampled_from(KINDS), min_size=1, max_size=8))
    seed = draw(st.integers(0, 2 ** 32 - 1))
    rng = np.random.default_rng(seed)
    feats = []
    for kind in kinds:
        gtype, coords = _geometry(kind, rng, scale, offset, feats)
        level = int(rng.integers(0, 3))
        z = zbase + zstep * level
        if not use_z and rng.random() < 0.1:
            z = None                                   # NULL elevation
        feats.append((gtype, coords, z))
    crs = draw(st.sampled_from(["EPSG:32633", "EPSG:32633", "EPSG:4326", "EPSG:2229", None]))
    field_type = draw(st.sampled_from(["float", "float", "int", "str"]))
    if not use_z and draw(st.integers(0, 9)) == 0:
        feats.append(("LineString", _ring(rng, offset, scale * 30, 8), float("nan")))
    return (fmt, use_z, feats, crs, field_type, draw(st.sampled_from([None, "0", "5.5"])),
            draw(st.booleans()))


def write_input(folder, fmt, use_z, feats, crs, field_type="float"):
    """The features as a real file; None when the format cannot hold them."""
    if fmt == "xyz":
        path = os.path.join(folder, "in.xyz")
        with open(path, "w") as fh:
            for gtype, coords, z in feats:
                if coords is None or z is None:
                    continue
                if gtype == "GeometryCollection":
                    coords = coords[0][1]
                while isinstance(coords, list):
                    coords = coords[0]
                flat = np.asarray(coords, dtype=float)[..., :2].reshape(-1, 2)
                for x, y in flat:
                    fh.write(f"{x!r} {y!r} {z!r}\n")
        return path
    records = [(k, _geojson(gtype, coords, z, use_z), z) for k, (gtype, coords, z) in enumerate(feats)]
    if fmt == "geojson":
        path = os.path.join(folder, "in.geojson")
        doc = {"type": "FeatureCollection", "features": [
            {"type": "Feature", "id": k, "geometry": g,
             "properties": {"elev": repr(z) if field_type == "str" and z is not None else z}}
            for k, g, z in records]}
        if crs:
            doc["crs"] = {"type": "name", "properties": {"name": f"urn:ogc:def:crs:{crs.replace(':', '::')}"}}
        with open(path, "w") as fh:
            json.dump(doc, fh)
        return path
    if fmt == "shp":
        records = [(k, g, z) for k, g, z in records if g is None or g["type"] in ("LineString", "MultiLineString")]
        gtype = "3D LineString" if use_z else "LineString"
        path = os.path.join(folder, "in.shp")
        driver = "ESRI Shapefile"
    else:
        gtype = "Unknown"
        path = os.path.join(folder, "in.gpkg")
        driver = "GPKG"
    schema = {"geometry": gtype, "properties": {"elev": field_type}}
    convert = {"float": lambda z: z,
               "int": lambda z: None if z is None or not np.isfinite(z) or abs(z) > 2 ** 62 else int(z),
               "str": lambda z: None if z is None else repr(z)}[field_type]
    try:
        with fiona.open(path, "w", driver=driver, schema=schema, crs=crs) as dst:
            for _, g, z in records:
                dst.write({"geometry": g, "properties": {"elev": convert(z)}})
    except Exception:                                 # the format cannot hold it
        return None
    return path


def check_output(path):
    layers = {name: gtype for name, gtype in pyogrio.list_layers(path)}
    for name, gtype in REQUIRED.items():
        assert layers.get(name) == gtype, layers
    for name, gtype in layers.items():
        assert name in REQUIRED or name in OPTIONAL, name
        assert gtype == (REQUIRED.get(name) or OPTIONAL[name])
        info = pyogrio.read_info(path, layer=name)
        if name in ("skeleton", "pruned"):
            assert {"elevation", "class", "residual_min", "residual_max", "length", "contour_id",
                    "layer"} <= set(info["fields"])
        if info["features"]:
            meta, _, wkb, values = pyogrio.raw.read(path, layer=name)
            geoms = shapely.from_wkb(wkb)
            assert len(geoms) == info["features"]
            coords, index = shapely.get_coordinates(geoms, include_z=True, return_index=True)
            assert np.isfinite(coords).all(), name
            if gtype == "LineString Z":
                # every line a real line: two vertices at least, not all at one 3D point
                assert (shapely.get_num_coordinates(geoms) >= 2).all(), name
                first = coords[np.searchsorted(index, np.arange(len(geoms)))]
                moved = np.zeros(len(geoms), dtype=bool)
                np.logical_or.at(moved, index, (coords != first[index]).any(axis=1))
                assert moved.all(), name
            for field, column in zip(meta["fields"], values):
                if column.dtype.kind == "f":
                    assert not np.isinf(column).any(), (name, field)


FUZZ = settings(max_examples=EXAMPLES, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@FUZZ
@given(inputs())
def test_cli_ends_cleanly_on_anything(case):
    fmt, use_z, feats, crs, field_type, threshold, points = case
    with tempfile.TemporaryDirectory() as tmp:
        src_dir, out_dir = os.path.join(tmp, "in"), os.path.join(tmp, "out")
        os.mkdir(src_dir)
        os.mkdir(out_dir)
        src = write_input(src_dir, fmt, use_z, feats, crs, field_type)
        if src is None:
            return
        out = os.path.join(out_dir, "o.gpkg")
        args = [src, "-o", out]
        if not use_z:
            args += ["--elevation-field", "elev"]
        if threshold is not None:
            args += ["--threshold", threshold]
        if points and fmt != "xyz":
            args += ["--mode", "points"]
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            code = main(args)
        err = err.getvalue()
        assert "Traceback" not in err, err
        assert code in (0, 2), err
        errors = [line for line in err.splitlines() if line.startswith("terrain-skeleton: error:")]
        if code == 2:
            assert len(errors) == 1, err
            assert os.listdir(out_dir) == [], os.listdir(out_dir)
        else:
            assert errors == [], err
            assert os.listdir(out_dir) == ["o.gpkg"], os.listdir(out_dir)
            check_output(out)
