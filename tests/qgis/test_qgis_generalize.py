"""terrainskeleton:liopenshaw in real QGIS: registered in its group, equal to terrain-generalize,
in PyQGIS and in headless qgis_process."""
import json
import subprocess

import numpy as np
import pytest

from paths import DEMO

qgis_core = pytest.importorskip("qgis.core", reason="needs PyQGIS (QGIS's Python)")
pytestmark = pytest.mark.qgis

from qgis.core import QgsApplication, QgsProcessingException, QgsVectorLayer  # noqa: E402

from terrain_skeleton.core.cli.generalize import main as cli_main  # noqa: E402

from qgis_helpers import QGIS_PROCESS, Logging, run_alg  # noqa: E402


def rows(path, layer=None):
    lyr = QgsVectorLayer(f"{path}|layername={layer}" if layer else path, "x", "ogr")
    assert lyr.isValid(), path
    out = {}
    for f in lyr.getFeatures():
        geom = f.geometry()
        parts = geom.asMultiPolyline() if geom.isMultipart() else [geom.asPolyline()]
        coords = np.array([[p.x(), p.y()] for part in parts for p in part])
        key = (f["ID"], f["elev"])
        out[key] = coords
    return lyr, out


def test_registered_in_generalization_group(qgis_app):
    alg = QgsApplication.processingRegistry().algorithmById("terrainskeleton:liopenshaw")
    assert alg is not None
    assert alg.displayName() == "Generalize contours"
    assert alg.groupId() == "generalization"
    names = [p.name() for p in alg.parameterDefinitions()]
    for key in ("INPUT", "ELEVATION_FIELD", "METHOD", "SOURCE_SCALE", "TARGET_SCALE", "SVO_DIAMETER",
                "SVO", "TOPOLOGY", "DROP_SMALL_RINGS", "OUTPUT"):
        assert key in names


@pytest.mark.parametrize("extra_qgis,extra_cli", [
    ({}, []),
    ({"METHOD": 1, "TOPOLOGY": False}, ["--method", "raster", "--no-topology"]),
])
def test_equal_to_the_command_line(qgis_app, tmp_path, capsys, extra_qgis, extra_cli):
    out_cli = str(tmp_path / "cli.gpkg")
    assert cli_main([DEMO, "-o", out_cli, "--elevation-field", "elev", "--target-scale", "100000",
                     "--quiet"] + extra_cli) == 0, capsys.readouterr().err
    out_qgis = str(tmp_path / "qgis.gpkg")
    feedback = Logging()
    result, _ = run_alg("terrainskeleton:liopenshaw", dict({
        "INPUT": DEMO, "ELEVATION_FIELD": "elev", "TARGET_SCALE": 100000, "OUTPUT": out_qgis}, **extra_qgis),
        feedback)
    assert result["OUTPUT"] == out_qgis
    lyr_q, q = rows(out_qgis)
    lyr_c, c = rows(out_cli, "contours")
    assert lyr_q.crs().authid() == lyr_c.crs().authid() == "EPSG:32634"
    assert set(q) == set(c) and len(q) == lyr_c.featureCount() > 10
    for key in c:
        assert q[key].shape == c[key].shape
        np.testing.assert_allclose(q[key], c[key], rtol=0, atol=1e-9)
    log = " ".join(feedback.info)
    assert ("Topology safety:" in log) != bool(extra_cli)


def test_bad_input_is_one_message(qgis_app, tmp_path):
    with pytest.raises(QgsProcessingException) as err:
        run_alg("terrainskeleton:liopenshaw", {"INPUT": DEMO, "ELEVATION_FIELD": "ID", "TARGET_SCALE": 5000,
                                               "OUTPUT": str(tmp_path / "o.gpkg")})
    assert "scale" in str(err.value)


def test_qgis_process_equal_to_the_command_line(qgis_process_env, tmp_path, capsys):
    """Two runs of qgis_process with one profile, as a user makes them (the default vector
    method at 1:100 000, then the raster method at 1:250 000): each output has the features and
    vertices of terrain-generalize's on the same input and parameters."""
    for n, (extra_qgis, extra_cli) in enumerate([
            ({"TARGET_SCALE": 100000}, ["--target-scale", "100000"]),
            ({"TARGET_SCALE": 250000, "METHOD": 1}, ["--target-scale", "250000", "--method", "raster"])]):
        out_cli = str(tmp_path / f"cli{n}.gpkg")
        assert cli_main([DEMO, "-o", out_cli, "--elevation-field", "elev", "--quiet"] + extra_cli) == 0, \
            capsys.readouterr().err
        out_qgis = str(tmp_path / f"qgis{n}.gpkg")
        cmd = [QGIS_PROCESS, "run", "terrainskeleton:liopenshaw", "--json", "--", f"INPUT={DEMO}",
               "ELEVATION_FIELD=elev", f"OUTPUT={out_qgis}"] + [f"{k}={v}" for k, v in extra_qgis.items()]
        p = subprocess.run(cmd, env=qgis_process_env, capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stderr[-2000:]
        doc = json.loads(p.stdout[p.stdout.index("{"):])
        assert doc["results"]["OUTPUT"] == out_qgis
        lyr_q, q = rows(out_qgis)
        lyr_c, c = rows(out_cli, "contours")
        assert lyr_q.crs().authid() == lyr_c.crs().authid() == "EPSG:32634"
        assert set(q) == set(c) and len(q) == lyr_c.featureCount() > 10
        for key in c:
            assert q[key].shape == c[key].shape, key
            np.testing.assert_allclose(q[key], c[key], rtol=0, atol=1e-9)
    # the two runs differ: the second one is coarser
    assert sum(len(v) for v in rows(str(tmp_path / "qgis1.gpkg"))[1].values()) < \
        sum(len(v) for v in rows(str(tmp_path / "qgis0.gpkg"))[1].values())
