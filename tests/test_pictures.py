"""The result pictures draw what their titles say: the skeleton picture's 3D panel shows the
structure lines (valleys blue, ridges brown) when the file has them and the kept skeleton by
landform when it has none; pixels counted against the drawing colours."""
import matplotlib.image as mpimg
import numpy as np
import pytest

from terrain_skeleton.core.cli.skeleton import main as skeleton_main
from terrain_skeleton.core.pictures import skeleton, structure

from paths import DEMO


def _share_near(png, colour, half="right", tol=0.08):
    """Share of the pixels of one half of ``png`` within ``tol`` (RGB, 0..1) of ``colour``."""
    img = mpimg.imread(png)[..., :3]
    w = img.shape[1] // 2
    part = img[:, w:] if half == "right" else img[:, :w]
    rgb = np.array([int(colour[k:k + 2], 16) / 255 for k in (1, 3, 5)])
    return float((np.abs(part - rgb).max(axis=-1) < tol).mean())


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("pictures")
    made = {}
    for name, extra in (("lines", []), ("plain", ["--no-structure-lines"])):
        gpkg = str(out / f"{name}.gpkg")
        assert skeleton_main([DEMO, "--elevation-field", "elev", "-o", gpkg, "--quiet", *extra]) == 0
        made[name] = gpkg
    return out, made


def test_3d_panel_draws_structure_lines_when_the_file_has_them(results):
    out, made = results
    png = {}
    for name, gpkg in made.items():
        png[name] = str(out / f"{name}.png")
        skeleton.render(gpkg, png[name])
    brown = structure.STYLE["ridges"][0]
    red = skeleton.LANDFORM_COLOURS["ridge"]           # also the summits' markers
    # with structure lines: the ridges in brown, the per-level ridges not drawn
    assert _share_near(png["lines"], brown) > 1e-4
    assert _share_near(png["plain"], brown) == 0.0
    # without them: the kept skeleton's ridges in red, far more red than the summits alone
    assert _share_near(png["plain"], red) > 3 * _share_near(png["lines"], red)
    # the valleys are blue in both
    for name in made:
        assert _share_near(png[name], skeleton.LANDFORM_COLOURS["valley"], tol=0.06) > 3e-4


def test_structure_picture_warps_a_dem_in_another_crs(results, tmp_path):
    """The hillshade is drawn under the lines when the DEM is in degrees and the lines in UTM
    (the DEM warped to the lines' CRS): far more shaded pixels than without a DEM."""
    import pyogrio
    import rasterio
    from rasterio.transform import from_bounds
    from rasterio.warp import calculate_default_transform, reproject
    _, made = results
    info = pyogrio.read_info(made["lines"], layer="crust")
    x0, y0, x1, y1 = info["total_bounds"]
    n = 200
    xs = np.linspace(x0, x1, n)
    ys = np.linspace(y1, y0, n)
    z = (40 * np.sin(xs[None, :] / 150.0) + 30 * np.cos(ys[:, None] / 110.0)).astype("float32")
    utm = str(tmp_path / "utm.tif")
    profile = dict(driver="GTiff", width=n, height=n, count=1, dtype="float32", crs=info["crs"],
                   transform=from_bounds(x0, y0, x1, y1, n, n), nodata=-9999.0)
    with rasterio.open(utm, "w", **profile) as dst:
        dst.write(z, 1)
    deg = str(tmp_path / "deg.tif")
    with rasterio.open(utm) as src:
        t, w, h = calculate_default_transform(src.crs, "EPSG:4326", n, n, *src.bounds)
        with rasterio.open(deg, "w", **dict(profile, crs="EPSG:4326", transform=t, width=w, height=h)) as dst:
            reproject(rasterio.band(src, 1), rasterio.band(dst, 1), dst_nodata=-9999.0)
    shaded = {}
    for name, dem in (("none", None), ("deg", deg)):
        png = str(tmp_path / f"{name}.png")
        structure.render(made["lines"], png, dem)
        img = mpimg.imread(png)[..., :3]
        shaded[name] = float((img.max(axis=-1) < 0.9).mean())
    assert shaded["deg"] > shaded["none"] + 0.2, shaded
