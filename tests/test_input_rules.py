"""Input rules shared by both doors (core/contours.py): what is taken, skipped or refused."""
import pytest

from terrain_skeleton.core.contours import guess_elevation_field


@pytest.mark.parametrize("fields, expected", [
    (["fid", "ELEV"], "ELEV"),                      # gdal_contour's field
    (["id", "Elevation"], "Elevation"),
    (["Hoehe", "area"], "Hoehe"),
    (["fid", "z"], "z"),
    (["level", "elev"], "elev"),                     # elev is preferred over level
    (["CONTOUR"], "CONTOUR"),
    (["fid", "id", "area"], None),                   # nothing named like an elevation
    (["fid"], None),                                 # fid is never a candidate
    (["elev", "ELEV"], None),                        # ambiguous: refuse to guess
    ([], None),
    (["elevation_m"], None),                         # only whole names
])
def test_guess_elevation_field(fields, expected):
    assert guess_elevation_field(fields) == expected


def _write(path, rows, schema_props, geometry="LineString", crs="EPSG:32633", driver="GPKG"):
    """Write features (geometry dict, properties) with fiona."""
    import fiona
    schema = {"geometry": geometry, "properties": schema_props}
    with fiona.open(path, "w", driver=driver, schema=schema, crs=crs) as dst:
        for geom, props in rows:
            dst.write({"geometry": geom, "properties": props})
    return str(path)


def _ring(cx, cy, r, n=24):
    import numpy as np
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = np.column_stack([cx + r * np.cos(t), cy + r * 0.6 * np.sin(t)])
    return [tuple(p) for p in np.vstack([pts, pts[:1]])]


def test_cli_chooses_the_elevation_field_by_its_name(tmp_path, capsys):
    from terrain_skeleton.core.cli import main
    rows = [({"type": "LineString", "coordinates": _ring(500000, 5000000, r)}, {"fid_": i, "ELEV": z})
            for i, (r, z) in enumerate([(300, 100.0), (200, 110.0), (100, 120.0)])]
    src = _write(tmp_path / "c.gpkg", rows, {"fid_": "int", "ELEV": "float"})
    code = main([src, "-o", str(tmp_path / "o.gpkg")])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "elevation field 'ELEV' (chosen by its name)" in err
    assert "on 3 levels" in err
    # no field named like an elevation: refused as before, naming the numeric fields
    rows = [(g, {"height_m": p["ELEV"]}) for g, p in rows]
    src = _write(tmp_path / "d.gpkg", rows, {"height_m": "float"})
    code = main([src, "-o", str(tmp_path / "p.gpkg")])
    err = capsys.readouterr().err
    assert code == 2 and "height_m" in err and len(err.strip().splitlines()) == 1
