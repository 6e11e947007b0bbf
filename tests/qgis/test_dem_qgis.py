"""terrainskeleton:contourdem in real QGIS: the same DEM as terrain-dem, the grid of --like,
bad input refused with nothing written, the hillshade style on load."""
import os

import numpy as np
import pytest

from paths import DEMO, ROOT

qgis_core = pytest.importorskip("qgis.core", reason="needs PyQGIS (QGIS's Python)")
rasterio = pytest.importorskip("rasterio")
pytestmark = pytest.mark.qgis

from qgis.core import (  # noqa: E402
    QgsApplication,
    QgsProcessingContext,
    QgsProcessingException,
    QgsProcessingFeedback,
    QgsProject,
    QgsRasterLayer,
)

from terrain_skeleton.core.cli.dem import main as dem_main  # noqa: E402

from qgis_helpers import Recording  # noqa: E402

ALG = "terrainskeleton:contourdem"


def run_alg(params, context=None):
    alg = QgsApplication.processingRegistry().createAlgorithmById(ALG)
    assert alg is not None
    context = context or QgsProcessingContext()
    context.setProject(QgsProject.instance())
    feedback = Recording()
    ok, msg = alg.checkParameterValues(params, context)
    if not ok:
        raise QgsProcessingException(msg)
    result, ok = alg.run(params, context, feedback)
    if not ok:
        raise QgsProcessingException("; ".join(feedback.errors) or "algorithm failed")
    return result, context


def read(path):
    with rasterio.open(path) as r:
        return r.read(1), r.transform, r.crs.to_epsg(), r.nodata, r.dtypes[0], r.profile.get("compress")


def cli_dem(tmp_path, name, *extra):
    out = tmp_path / name
    assert dem_main([DEMO, "--elevation-field", "elev", "-o", str(out), "--quiet", *extra]) == 0
    return read(out)


def test_same_dem_as_the_command_line(qgis_app, tmp_path):
    out = str(tmp_path / "qgis.tif")
    result, _ = run_alg({"INPUT": DEMO, "ELEVATION_FIELD": "elev", "RESOLUTION": 20.0, "OUTPUT": out})
    assert result["OUTPUT"] == out
    q = read(out)
    c = cli_dem(tmp_path, "cli.tif", "--resolution", "20")
    np.testing.assert_array_equal(q[0], c[0])
    assert q[1] == c[1] and q[2] == c[2] == 32634 and q[3] == c[3] == -9999.0
    assert q[4] == "float32" and (q[5] or "").lower() == "deflate"
    assert (q[0] != -9999.0).mean() > 0.5 and (q[0] == -9999.0).any()
    assert sorted(os.listdir(tmp_path)) == ["cli.tif", "qgis.tif"]


def test_grid_of_a_raster_and_an_extent(qgis_app, tmp_path):
    like = tmp_path / "like.tif"
    assert dem_main([DEMO, "--elevation-field", "elev", "-o", str(like), "--quiet", "--resolution", "37",
                     "--cap", "0"]) == 0
    out = str(tmp_path / "qgis.tif")
    run_alg({"INPUT": DEMO, "ELEVATION_FIELD": "elev", "LIKE": str(like), "OUTPUT": out})
    q = read(out)
    c = cli_dem(tmp_path, "cli.tif", "--like", str(like))
    np.testing.assert_array_equal(q[0], c[0])
    assert q[1] == c[1] == read(like)[1]
    with rasterio.open(like) as r:
        x0, y0 = r.bounds.left + 100, r.bounds.bottom + 100
    out2 = str(tmp_path / "qgis_extent.tif")
    run_alg({"INPUT": DEMO, "ELEVATION_FIELD": "elev", "RESOLUTION": 25.0,
             "EXTENT": f"{x0},{x0 + 1000},{y0},{y0 + 500} [EPSG:32634]", "OUTPUT": out2})
    e = cli_dem(tmp_path, "cli_extent.tif", "--resolution", "25",
                "--extent", str(x0), str(y0), str(x0 + 1000), str(y0 + 500))
    np.testing.assert_array_equal(read(out2)[0], e[0])
    assert read(out2)[1] == e[1]


def test_grid_in_degrees_as_the_command_line(qgis_app, tmp_path):
    """A grid raster in EPSG:4326 over the UTM contours: worked in UTM, each cell the height at
    its centre, written in EPSG:4326, the same as terrain-dem --like."""
    like = tmp_path / "srtm.tif"
    res = 1.0 / 3600.0
    with rasterio.open(like, "w", driver="GTiff", width=60, height=40, count=1, dtype="uint8", crs="EPSG:4326",
                       transform=rasterio.transform.from_origin(18.672, 45.806, res, res)) as dst:
        dst.write(np.zeros((1, 40, 60), dtype=np.uint8))
    out = str(tmp_path / "qgis.tif")
    run_alg({"INPUT": DEMO, "ELEVATION_FIELD": "elev", "LIKE": str(like), "OUTPUT": out})
    q = read(out)
    c = cli_dem(tmp_path, "cli.tif", "--like", str(like))
    assert q[1].almost_equals(c[1], 1e-12) and c[1] == read(like)[1] and q[2] == c[2] == 4326
    assert (q[0] == -9999.0).sum() == (c[0] == -9999.0).sum() and (q[0] != -9999.0).mean() > 0.5
    # QGIS's PROJ and pyproj's carry the centres within a micrometre of each other
    np.testing.assert_allclose(q[0], c[0], atol=1e-3)


def test_grid_in_the_contours_crs_written_as_a_proj_string(qgis_app, tmp_path):
    """The demo's UTM 34N written as a PROJ string (no EPSG code): the same CRS in both doors."""
    like = tmp_path / "like.tif"
    proj = "+proj=utm +zone=34 +ellps=WGS84 +towgs84=0,0,0 +units=m +no_defs +type=crs"
    with rasterio.open(like, "w", driver="GTiff", width=50, height=40, count=1, dtype="uint8", crs=proj,
                       transform=rasterio.transform.from_origin(319000.0, 5075000.0, 40.0, 40.0)) as dst:
        dst.write(np.zeros((1, 40, 50), dtype=np.uint8))
    assert QgsRasterLayer(str(like), "like").crs().authid() != "EPSG:32634"
    out = str(tmp_path / "qgis.tif")
    run_alg({"INPUT": DEMO, "ELEVATION_FIELD": "elev", "LIKE": str(like), "OUTPUT": out})
    c = cli_dem(tmp_path, "cli.tif", "--like", str(like))
    np.testing.assert_array_equal(read(out)[0], c[0])
    assert (c[0] != -9999.0).mean() > 0.5


def test_bad_input_writes_nothing(qgis_app, tmp_path):
    out = str(tmp_path / "dem.tif")
    with pytest.raises(QgsProcessingException, match="no field"):
        run_alg({"INPUT": DEMO, "ELEVATION_FIELD": "nope", "OUTPUT": out})
    wrong = tmp_path / "wrong_crs.tif"
    with rasterio.open(wrong, "w", driver="GTiff", width=4, height=4, count=1, dtype="uint8", crs="EPSG:32633",
                       transform=rasterio.transform.from_origin(18, 46, 0.1, 0.1)) as dst:
        dst.write(np.zeros((1, 4, 4), dtype=np.uint8))
    with pytest.raises(QgsProcessingException, match=r"its CRS .*EPSG:32633.* differs from the contours' CRS "
                                                     r".*EPSG:32634"):
        run_alg({"INPUT": DEMO, "ELEVATION_FIELD": "elev", "LIKE": str(wrong), "OUTPUT": out})
    # ... before the run (qgis_process then prints it once), in the command line's words
    alg = QgsApplication.processingRegistry().createAlgorithmById(ALG)
    context = QgsProcessingContext()
    context.setProject(QgsProject.instance())
    ok, msg = alg.checkParameterValues({"INPUT": DEMO, "ELEVATION_FIELD": "elev", "LIKE": str(wrong),
                                        "OUTPUT": out}, context)
    assert not ok and "wrong_crs: its CRS" in msg and "warp it to the contours' CRS" in msg, msg
    # geographic contours go to their UTM zone: a grid in another projected CRS is refused, naming the zone
    t = np.linspace(0, 2 * np.pi, 40)
    rings = [{"type": "Feature", "properties": {"elev": 100.0 + 10 * k},
              "geometry": {"type": "LineString", "coordinates": np.column_stack(
                  [18.5 + (0.02 - 0.005 * k) * np.cos(t), 45.5 + (0.015 - 0.004 * k) * np.sin(t)]).tolist()}}
             for k in range(3)]
    geo = tmp_path / "geo.geojson"
    geo.write_text(__import__("json").dumps({"type": "FeatureCollection", "features": rings}))
    with pytest.raises(QgsProcessingException, match="geographic and go to EPSG:32634"):
        run_alg({"INPUT": str(geo), "ELEVATION_FIELD": "elev", "LIKE": str(wrong), "OUTPUT": out})
    geo.unlink()
    with pytest.raises(QgsProcessingException, match="lies outside the contours"):
        run_alg({"INPUT": DEMO, "ELEVATION_FIELD": "elev", "RESOLUTION": 25.0,
                 "EXTENT": "0,1000,0,1000 [EPSG:32634]", "OUTPUT": out})
    # (QGIS itself leaves an .aux.xml beside a raster it opens; no output of ours is there)
    assert sorted(f for f in os.listdir(tmp_path) if not f.endswith(".aux.xml")) == ["wrong_crs.tif"]


def _stripes(layer, renderer, extent, size=600):
    """How striped a rendered raster is: the mean absolute difference between its grey values
    and their 3 x 3 mean (stripes one or two pixels wide are all such difference; a smooth
    shading has almost none)."""
    from qgis.core import QgsMapRendererParallelJob, QgsMapSettings
    from qgis.PyQt.QtCore import QSize
    from qgis.PyQt.QtGui import QColor
    layer.setRenderer(renderer)
    settings = QgsMapSettings()
    settings.setLayers([layer])
    settings.setDestinationCrs(layer.crs())
    settings.setExtent(extent)
    settings.setOutputSize(QSize(size, size))
    settings.setBackgroundColor(QColor("white"))
    job = QgsMapRendererParallelJob(settings)
    job.start()
    job.waitForFinished()
    img = job.renderedImage().convertToFormat(job.renderedImage().Format_Grayscale8)
    ptr = img.constBits()
    ptr.setsize(img.bytesPerLine() * img.height())
    grey = np.frombuffer(ptr, np.uint8).reshape(img.height(), img.bytesPerLine())[:, :img.width()].astype(float)
    mean = sum(grey[1 + dy:grey.shape[0] - 1 + dy, 1 + dx:grey.shape[1] - 1 + dx]
               for dy in (-1, 0, 1) for dx in (-1, 0, 1)) / 9.0
    return float(np.abs(grey[1:-1, 1:-1] - mean).mean())


def test_loaded_dem_is_coloured_by_elevation_under_a_clean_hillshade(qgis_app, tmp_path):
    """The loaded DEM: colours by elevation from its minimum to its maximum, and above it in the
    layer tree a hillshade of the same file multiplied onto them. The hillshade renders without
    the stripes QGIS's default draws (nearest-neighbour cells at the map's pixel size), at three
    zooms, measured against that default on the same file."""
    from qgis.core import QgsHillshadeRenderer, QgsPainting, QgsRasterBandStats, QgsRasterPipe, QgsRectangle
    out = str(tmp_path / "dem.tif")
    project = QgsProject.instance()
    context = QgsProcessingContext()
    context.setProject(project)
    context.addLayerToLoadOnCompletion(out, QgsProcessingContext.LayerDetails("DEM", project, "OUTPUT"))
    run_alg({"INPUT": DEMO, "ELEVATION_FIELD": "elev", "RESOLUTION": 10.0, "OUTPUT": out}, context)
    details = context.layerToLoadOnCompletionDetails(out)
    layer = QgsRasterLayer(out, details.name)
    assert layer.isValid()
    project.addMapLayer(layer)
    try:
        details.postProcessor().postProcessLayer(layer, context, QgsProcessingFeedback())
        renderer = layer.renderer()
        assert renderer.type() == "singlebandpseudocolor"
        stats = layer.dataProvider().bandStatistics(1, QgsRasterBandStats.Min | QgsRasterBandStats.Max)
        items = renderer.shader().rasterShaderFunction().colorRampItemList()
        assert items[0].value == pytest.approx(stats.minimumValue)
        assert items[-1].value == pytest.approx(stats.maximumValue)
        assert len({i.color.name() for i in items}) == len(items) >= 4
        tree = [n.layer() for n in project.layerTreeRoot().findLayers()]
        shade = tree[tree.index(layer) - 1]                   # just above the colours
        assert shade.source() == layer.source() and shade.renderer().type() == "hillshade"
        assert shade.blendMode() == QgsPainting.getCompositionMode(QgsPainting.BlendMultiply)
        assert shade.resamplingStage() == QgsRasterPipe.ResamplingStage.Provider
        e = shade.extent()
        c = e.center()
        for fraction in (1.0, 0.25, 0.0625):                   # about 1, 4 and 16 pixels a cell
            half = max(e.width(), e.height()) * fraction / 2
            box = QgsRectangle(c.x() - half, c.y() - half, c.x() + half, c.y() + half)
            ours = _stripes(shade, shade.renderer().clone(), box)
            plain = QgsRasterLayer(out, "plain")               # QGIS's defaults on the same file
            default = QgsHillshadeRenderer(plain.dataProvider(), 1, 315.0, 45.0)
            default.setMultiDirectional(True)
            theirs = _stripes(plain, default, box)
            assert ours < 1.0 and ours < 0.25 * theirs, (fraction, ours, theirs)
    finally:
        for lyr in list(project.mapLayers().values()):
            if lyr.source() == out:
                project.removeMapLayer(lyr.id())


def test_qgis_process_headless_run(qgis_app, tmp_path):
    """`qgis_process run terrainskeleton:contourdem` writes the command line's DEM."""
    import subprocess

    from qgis_helpers import QGIS_PROCESS, headless_env
    if not os.path.exists(QGIS_PROCESS):
        pytest.skip("qgis_process.bin not installed")
    plugins = tmp_path / "plugins"
    plugins.mkdir()
    os.symlink(ROOT, plugins / "terrain_skeleton")
    env = headless_env(tmp_path / "home", plugins)
    p = subprocess.run([QGIS_PROCESS, "plugins", "enable", "terrain_skeleton"], env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    out = tmp_path / "headless.tif"
    p = subprocess.run([QGIS_PROCESS, "run", ALG, "--", f"INPUT={DEMO}", "ELEVATION_FIELD=elev",
                        "RESOLUTION=40", f"OUTPUT={out}"], env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    np.testing.assert_array_equal(read(out)[0], cli_dem(tmp_path, "cli.tif", "--resolution", "40")[0])


def test_domain_layer_equals_the_command_line_domain(qgis_app, tmp_path):
    """A DOMAIN polygon in EPSG:4326 (reprojected to the contours' UTM 34N by both doors): the
    same DEM as terrain-dem --domain, nodata outside the polygon."""
    import json

    from pyproj import Transformer
    with rasterio.open(cli_dem_path(tmp_path)) as r:
        b = r.bounds
    cx, cy = (b.left + b.right) / 2, (b.bottom + b.top) / 2
    ring_utm = [(b.left, b.bottom), (cx, b.bottom), (cx, cy), (b.left, cy)]
    to_ll = Transformer.from_crs("EPSG:32634", "EPSG:4326", always_xy=True)
    ring = [list(to_ll.transform(x, y)) for x, y in ring_utm]
    dom = tmp_path / "domain.geojson"
    dom.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": [ring + ring[:1]]}}]}))
    out = str(tmp_path / "qgis.tif")
    run_alg({"INPUT": DEMO, "ELEVATION_FIELD": "elev", "RESOLUTION": 20.0, "DOMAIN": str(dom), "OUTPUT": out})
    q = read(out)
    c = cli_dem(tmp_path, "cli.tif", "--resolution", "20", "--domain", str(dom))
    np.testing.assert_array_equal(q[0], c[0])
    t = q[1]
    rows, cols = np.indices(q[0].shape)
    x, y = t.c + (cols + 0.5) * t.a, t.f + (rows + 0.5) * t.e
    outside = (x > cx + 50) | (y > cy + 50)
    assert (q[0][outside] == -9999.0).all() and (q[0][~outside] != -9999.0).sum() > 1000


def cli_dem_path(tmp_path):
    out = tmp_path / "whole.tif"
    assert dem_main([DEMO, "--elevation-field", "elev", "-o", str(out), "--quiet", "--resolution", "100"]) == 0
    return str(out)
