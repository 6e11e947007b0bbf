"""What the QGIS tests share: feedback that records, running an algorithm as QGIS does, reading
a result layer, a clean environment for qgis_process."""
import os
import shutil

import numpy as np
from qgis.core import (
    QgsApplication,
    QgsFeature,
    QgsGeometry,
    QgsProcessingContext,
    QgsProcessingException,
    QgsProcessingFeedback,
    QgsProject,
    QgsVectorLayer,
    QgsVertexId,
)


class Recording(QgsProcessingFeedback):
    """Feedback that keeps the error messages the algorithm reports."""

    def __init__(self):
        super().__init__()
        self.errors = []

    def reportError(self, error, fatalError=False):  # noqa: N802,N803
        self.errors.append(error)
        super().reportError(error, fatalError)


class Logging(Recording):
    """Feedback that also keeps the log lines and the progress it was given."""

    def __init__(self):
        super().__init__()
        self.info = []
        self.warnings = []
        self.progress = []
        self.progressChanged.connect(self.progress.append)

    def pushInfo(self, info):  # noqa: N802
        self.info.append(info)
        super().pushInfo(info)

    def pushWarning(self, warning):  # noqa: N802
        self.warnings.append(warning)
        super().pushWarning(warning)


def run_alg(alg_id, params, feedback=None):
    alg = QgsApplication.processingRegistry().createAlgorithmById(alg_id)
    assert alg is not None, alg_id
    context = QgsProcessingContext()
    context.setProject(QgsProject.instance())
    feedback = feedback or Recording()
    ok_params, msg = alg.checkParameterValues(params, context)
    if not ok_params:
        raise QgsProcessingException(msg)
    result, ok = alg.run(params, context, feedback)
    if not ok:
        raise QgsProcessingException("; ".join(getattr(feedback, "errors", [])) or "algorithm failed")
    return result, context


def features(path, layer=None):
    uri = f"{path}|layername={layer}" if layer else path
    lyr = QgsVectorLayer(uri, "x", "ogr")
    assert lyr.isValid(), uri
    rows = []
    for f in lyr.getFeatures():
        attrs = {name: f[name] for name in [fld.name() for fld in lyr.fields()] if name != "fid"}
        attrs = {k: (None if (v is None or (hasattr(v, "isNull") and v.isNull())) else v) for k, v in attrs.items()}
        geom = f.geometry().constGet()
        rows.append((attrs, geom.nCoordinates(), geom.vertexAt(QgsVertexId(0, 0, 0))))
    return lyr, rows


def table(path, layer=None):
    """A layer as one sorted numeric matrix: its fields (class as a code, NULL as NaN), the
    vertex count and the first and last vertex of each feature; and its CRS."""
    import pyogrio
    import pyogrio.raw
    import shapely
    meta, _, wkb, values = pyogrio.raw.read(path, layer=layer)
    cols = []
    for name, v in zip(meta["fields"], values):
        if name == "fid":
            continue
        if v.dtype == object:
            words = ["internal", "external", "background", "unknown", "ridge", "valley",
                     "summit", "pit", "junction", "end"]
            v = np.array([words.index(x) for x in v], dtype=float)
        cols.append(np.ma.filled(np.ma.asarray(v, dtype=float), np.nan))
    geoms = shapely.from_wkb(wkb)
    xyz, idx = shapely.get_coordinates(geoms, include_z=True, return_index=True)
    count = np.bincount(idx, minlength=len(geoms))
    first = xyz[np.searchsorted(idx, np.arange(len(geoms)))]
    last = xyz[np.cumsum(count) - 1]
    m = np.column_stack(cols + [count, first, last])
    m = m[np.lexsort(m.T[::-1])]
    return m, pyogrio.read_info(path, layer=layer)["crs"]


def memory_layer(definition, feats):
    lyr = QgsVectorLayer(definition, "mem", "memory")
    pr = lyr.dataProvider()
    out = []
    for wkt, attrs in feats:
        f = QgsFeature(lyr.fields())
        f.setGeometry(QgsGeometry.fromWkt(wkt))
        f.setAttributes(attrs)
        out.append(f)
    pr.addFeatures(out)
    lyr.updateExtents()
    return lyr


QGIS_PROCESS = shutil.which("qgis_process.bin") or "/usr/bin/qgis_process.bin"


def headless_env(home, plugins):
    """A clean environment for qgis_process: its own profile (start_app's QGIS_* variables
    dropped), offscreen, the plugin found through QGIS_PLUGINPATH."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("QGIS_")}
    os.makedirs(home, exist_ok=True)
    run = os.path.join(home, "run")
    os.makedirs(run, mode=0o700, exist_ok=True)
    env.update(HOME=str(home), QT_QPA_PLATFORM="offscreen", QGIS_PLUGINPATH=str(plugins), XDG_RUNTIME_DIR=run)
    return env
