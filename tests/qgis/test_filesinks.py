"""GeoPackage file outputs of the QGIS door written in bulk (algorithms/filesinks.py): the
command line's file, field for field and byte for byte of every geometry, read by GDAL; every
other destination stays a QGIS sink with the same features."""
import sqlite3

import numpy as np
import pytest

from paths import DEMO

qgis_core = pytest.importorskip("qgis.core", reason="needs PyQGIS (QGIS's Python)")
pytestmark = pytest.mark.qgis

from osgeo import ogr  # noqa: E402
from qgis.core import QgsProcessingOutputLayerDefinition, QgsVectorLayer  # noqa: E402

from terrain_skeleton.algorithms.filesinks import gpkg_destination  # noqa: E402
from terrain_skeleton.core.cli.skeleton import main as cli_main  # noqa: E402

from qgis_helpers import run_alg, table  # noqa: E402

LAYERS = {"SKELETON": "skeleton", "PRUNED": "pruned", "ARCS": "arcs", "CRUST": "crust", "SPHERES": "spheres",
          "NODES": "nodes", "VALLEYS": "valleys", "RIDGES": "ridges"}


def _layer(path, name=None):
    """A GDAL layer read whole: field (name, type, subtype), geometry type, EPSG code, and
    each feature's ISO WKB and attributes."""
    ds = ogr.Open(path)
    lyr = ds.GetLayerByName(name) if name else ds.GetLayer(0)
    defn = lyr.GetLayerDefn()
    fields = [(defn.GetFieldDefn(i).GetName(), defn.GetFieldDefn(i).GetType(), defn.GetFieldDefn(i).GetSubType())
              for i in range(defn.GetFieldCount())]
    rows = [(bytes(f.GetGeometryRef().ExportToIsoWkb()), [f.GetField(i) for i in range(len(fields))]) for f in lyr]
    srs = lyr.GetSpatialRef()
    return fields, lyr.GetGeomType(), srs.GetAuthorityCode(None) if srs else None, rows


def _extent(path, name):
    with sqlite3.connect(path) as db:
        return db.execute("SELECT min_x, min_y, max_x, max_y FROM gpkg_contents WHERE table_name = ?",
                          (name,)).fetchone()


def _bookkeeping(path, name):
    """The layer's triggers and the feature count GDAL keeps for it."""
    with sqlite3.connect(path) as db:
        triggers = sorted(r[0] for r in db.execute("SELECT sql FROM sqlite_master WHERE type = 'trigger' "
                                                   "AND tbl_name = ?", (name,)))
        count = db.execute("SELECT feature_count FROM gpkg_ogr_contents WHERE table_name = ?", (name,)).fetchone()
    return triggers, count


def test_gpkg_file_outputs_are_the_command_lines_layers(qgis_app, tmp_path):
    cli_out = str(tmp_path / "cli.gpkg")
    assert cli_main([DEMO, "--elevation-field", "elev", "-o", cli_out, "--quiet", "--spheres"]) == 0
    outs = {key: str(tmp_path / f"{name}.gpkg") for key, name in LAYERS.items()}
    result, _ = run_alg("terrainskeleton:skeleton3d", {"INPUT": DEMO, "ELEVATION_FIELD": "elev", **outs})
    assert set(result) == set(outs)
    for key, name in LAYERS.items():
        fields, kind, epsg, rows = _layer(outs[key])
        c_fields, c_kind, c_epsg, c_rows = _layer(cli_out, name)
        assert (fields, kind, epsg) == (c_fields, c_kind, c_epsg), key
        assert len(rows) == len(c_rows) > 0, key
        assert rows == c_rows, key
        assert np.allclose(_extent(outs[key], name), _extent(cli_out, name)), key
        triggers, count = _bookkeeping(outs[key], name)
        assert count == (len(rows),) and (triggers, count) == _bookkeeping(cli_out, name), key
        assert any("feature_count" in t for t in triggers), key
        lyr = QgsVectorLayer(outs[key], "x", "ogr")
        assert lyr.isValid() and lyr.featureCount() == len(c_rows), key
        assert lyr.extent().xMinimum() == pytest.approx(_extent(cli_out, name)[0]), key


def test_other_destinations_stay_qgis_sinks_with_the_same_features(qgis_app, tmp_path):
    target = str(tmp_path / "both.gpkg")
    run_alg("terrainskeleton:skeleton3d", {"INPUT": DEMO, "ELEVATION_FIELD": "elev", "PRUNED": None, "ARCS": None,
                                           "VALLEYS": None, "RIDGES": None, "NODES": None,
                                           "SKELETON": str(tmp_path / "skeleton.gpkg")})
    params = {"INPUT": DEMO, "ELEVATION_FIELD": "elev", "PRUNED": None, "ARCS": None, "VALLEYS": None,
              "RIDGES": None, "NODES": "TEMPORARY_OUTPUT",
              "SKELETON": f"ogr:dbname='{target}' table=\"kept\" (geom)"}
    result, context = run_alg("terrainskeleton:skeleton3d", params)
    q, _ = table(target, "kept")
    f, _ = table(str(tmp_path / "skeleton.gpkg"))
    assert q.shape == f.shape and len(f) > 100 and np.allclose(q, f, equal_nan=True)
    assert context.takeResultLayer(result["NODES"]).featureCount() > 100


@pytest.mark.parametrize("value,path", [
    ("out.gpkg", "out.gpkg"), ("/data/Out.GPKG", "/data/Out.GPKG"),
    ("out.shp", None), ("TEMPORARY_OUTPUT", None), ("memory:", None), ("out.gpkg|layername=a", None),
    ("ogr:dbname='out.gpkg' table=\"a\" (geom)", None), ("", None), (None, None),
])
def test_which_destinations_are_written_in_bulk(qgis_app, value, path):
    assert gpkg_destination(value) == path
    if value:
        assert gpkg_destination(QgsProcessingOutputLayerDefinition(value)) == path


def test_file_outputs_asked_to_load_are_named_styled_and_loadable(qgis_app, tmp_path):
    from qgis.core import QgsApplication, QgsProcessingContext, QgsProject

    from qgis_helpers import Recording
    alg = QgsApplication.processingRegistry().createAlgorithmById("terrainskeleton:skeleton3d")
    context = QgsProcessingContext()
    context.setProject(QgsProject.instance())
    paths = {key: str(tmp_path / f"{key.lower()}.gpkg") for key in ("SKELETON", "VALLEYS")}
    params = {"INPUT": DEMO, "ELEVATION_FIELD": "elev", "PRUNED": None, "ARCS": None, "RIDGES": None,
              "NODES": None}
    params.update({k: QgsProcessingOutputLayerDefinition(p, QgsProject.instance()) for k, p in paths.items()})
    result, ok = alg.run(params, context, Recording())
    assert ok and {result[k] for k in paths} == set(paths.values())
    details = context.layersToLoadOnCompletion()
    assert set(details) == set(paths.values())
    stem = "baranja_contours_10m — "
    assert sorted(d.name for d in details.values()) == [stem + "skeleton 1:50 000", stem + "valleys 1:50 000"]
    for path, d in details.items():
        assert d.outputName in paths and d.postProcessor() is not None
        lyr = QgsVectorLayer(path, "x", "ogr")
        assert lyr.isValid() and lyr.featureCount() > 10
        d.postProcessor().postProcessLayer(lyr, context, Recording())
        # the skeleton by rules (landform, class, scale), the valleys one colour wider with the order
        kind = lyr.renderer().type()
        assert kind == ("RuleRenderer" if d.outputName == "SKELETON" else "singleSymbol"), (d.outputName, kind)


def test_a_full_disk_is_one_line_naming_the_file_and_leaves_no_file(qgis_app, tmp_path, monkeypatch):
    from qgis.core import QgsProcessingException

    from terrain_skeleton.algorithms import filesinks

    class FullDisk:
        """The layer's SQLite connection, but every insert meets a full disk."""

        def __init__(self, db):
            self.db = db

        def __getattr__(self, name):
            return getattr(self.db, name)

        def executemany(self, *args):
            raise sqlite3.OperationalError("database or disk is full")

    create = filesinks.LayerFile._create

    def create_full(self, table):
        create(self, table)
        self.db = FullDisk(self.db)

    monkeypatch.setattr(filesinks.LayerFile, "_create", create_full)
    out = tmp_path / "skeleton.gpkg"
    with pytest.raises(QgsProcessingException) as err:
        run_alg("terrainskeleton:skeleton3d", {"INPUT": DEMO, "ELEVATION_FIELD": "elev", "SKELETON": str(out),
                                               "PRUNED": None, "ARCS": None, "VALLEYS": None, "RIDGES": None,
                                               "NODES": None})
    assert str(err.value) == f"cannot write {out}: database or disk is full"
    assert not out.exists() and not list(tmp_path.iterdir())
