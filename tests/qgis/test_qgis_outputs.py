"""QGIS: a run that fails for a reason other than cancel leaves no half output."""
import os

import pytest

from paths import DEMO

pytest.importorskip("qgis.core", reason="needs PyQGIS (QGIS's Python)")
pytestmark = pytest.mark.qgis

from qgis.core import QgsProcessingContext, QgsProcessingException, QgsProcessingFeedback, QgsProject, QgsVectorLayer  # noqa: E402


def run(params, alg_class=None):
    # the algorithm itself, not through the registry: another module's provider may be gone
    from terrain_skeleton.algorithms.skeleton3d import Skeleton3D
    alg = (alg_class or Skeleton3D)().create()
    context = QgsProcessingContext()
    context.setProject(QgsProject.instance())
    feedback = QgsProcessingFeedback()
    result, ok = alg.run(params, context, feedback)
    return ok, result, context


def failing_after(monkeypatch, n_tables, module="skeleton3d"):
    """The n-th table written to a sink fails half-way, like a full disk would (the skeleton
    streams its tables level by level through ``common.write_tables_bulk``; crust from points
    writes its one table with it too)."""
    import importlib

    from qgis.core import QgsFeature, QgsFeatureSink
    if module == "skeleton3d":
        alg_module, name = importlib.import_module("terrain_skeleton.algorithms.common"), "write_tables_bulk"
    else:
        alg_module, name = importlib.import_module(f"terrain_skeleton.algorithms.{module}"), "write_tables_bulk"
    real = getattr(alg_module, name)
    calls = []

    def write(table, sink, *args, **kwargs):
        calls.append(1)
        if len(calls) == n_tables:
            sink.addFeatures([QgsFeature()], QgsFeatureSink.FastInsert)
            raise QgsProcessingException("could not write features: No space left on device")
        return real(table, sink, *args, **kwargs)
    monkeypatch.setattr(alg_module, name, write)


@pytest.mark.parametrize("n_tables", [1, 3, 5])
def test_failed_run_removes_the_outputs_it_wrote(qgis_app, tmp_path, monkeypatch, n_tables):
    keep = tmp_path / "notes.qml"          # a file of the user's beside the outputs stays
    keep.write_text("mine")
    failing_after(monkeypatch, n_tables)
    params = {"INPUT": DEMO, "ELEVATION_FIELD": "elev",
              "SKELETON": str(tmp_path / "skeleton.gpkg"), "PRUNED": str(tmp_path / "pruned.shp"),
              "ARCS": str(tmp_path / "arcs.geojson"), "CRUST": str(tmp_path / "crust.gpkg"),
              "SPHERES": "TEMPORARY_OUTPUT"}
    ok, _, context = run(params)
    assert not ok
    assert sorted(os.listdir(tmp_path)) == ["notes.qml"]
    assert context.layersToLoadOnCompletion() == {}
    # only the input stays in the run's store (QGIS loads a file input there)
    assert all(DEMO in lyr.source() for lyr in context.temporaryLayerStore().mapLayers().values())


def test_failed_run_keeps_other_layers_of_a_geopackage(qgis_app, tmp_path, monkeypatch):
    shared = tmp_path / "results.gpkg"
    import shutil
    shutil.copy(DEMO, shared)
    failing_after(monkeypatch, 2)
    params = {"INPUT": DEMO, "ELEVATION_FIELD": "elev",
              "SKELETON": f"ogr:dbname='{shared}' table=\"skeleton\" (geom)",
              "PRUNED": f"ogr:dbname='{shared}' table=\"pruned\" (geom)",
              "ARCS": "TEMPORARY_OUTPUT"}
    ok, _, _ = run(params)
    assert not ok
    from osgeo import ogr
    ds = ogr.Open(str(shared))
    names = [ds.GetLayer(i).GetName() for i in range(ds.GetLayerCount())]
    assert "contours" in names and "skeleton" not in names and "pruned" not in names
    assert QgsVectorLayer(f"{shared}|layername=contours", "c", "ogr").featureCount() > 0


def test_successful_run_keeps_its_outputs(qgis_app, tmp_path):
    params = {"INPUT": DEMO, "ELEVATION_FIELD": "elev", "SKELETON": str(tmp_path / "s.gpkg"),
              "PRUNED": str(tmp_path / "p.gpkg"), "ARCS": str(tmp_path / "a.gpkg")}
    ok, result, _ = run(params)
    assert ok and sorted(os.listdir(tmp_path)) == ["a.gpkg", "p.gpkg", "s.gpkg"]
    assert QgsVectorLayer(result["SKELETON"], "s", "ogr").featureCount() > 0


def test_failed_crust_from_points_removes_its_output(qgis_app, tmp_path, monkeypatch):
    from terrain_skeleton.algorithms.crust_from_points import CrustFromPoints

    from paths import shared_file
    src = shared_file("contours", "olinda_5m_3d.gpkg")
    for out in ("crust.gpkg", "crust.shp"):
        failing_after(monkeypatch, 1, "crust_from_points")
        ok, _, _ = run({"INPUT": src, "OUTPUT": str(tmp_path / out)}, CrustFromPoints)
        assert not ok and os.listdir(tmp_path) == []


def test_valleys_and_ridges_alone_are_a_run_and_no_output_is_refused_once(qgis_process_env, tmp_path):
    """A hydrologist asks qgis_process for VALLEYS and RIDGES only: they are written (the command
    line's lines, field for field) and nothing else; a run with no output at all is refused in
    the parameter check, once."""
    import subprocess

    import numpy as np

    from terrain_skeleton.core.cli.skeleton import main as cli_main

    from qgis_helpers import QGIS_PROCESS, table
    cmd = [QGIS_PROCESS, "run", "terrainskeleton:skeleton3d", "--", f"INPUT={DEMO}", "ELEVATION_FIELD=elev"]
    p = subprocess.run(cmd + [f"VALLEYS={tmp_path / 'v.gpkg'}", f"RIDGES={tmp_path / 'r.gpkg'}"],
                       env=qgis_process_env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    assert sorted(os.listdir(tmp_path)) == ["r.gpkg", "v.gpkg"]
    cli = str(tmp_path / "cli" / "all.gpkg")
    os.makedirs(os.path.dirname(cli))
    assert cli_main([DEMO, "--elevation-field", "elev", "-o", cli, "--quiet"]) == 0
    for name in ("valleys", "ridges"):
        np.testing.assert_array_equal(table(str(tmp_path / f"{name[0]}.gpkg"))[0], table(cli, name)[0])
    p = subprocess.run(cmd, env=qgis_process_env, capture_output=True, text=True, timeout=600)
    text = p.stdout + p.stderr
    assert p.returncode != 0 and text.count("no output chosen") == 1, text
