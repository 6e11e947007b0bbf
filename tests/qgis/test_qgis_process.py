"""Headless qgis_process with the plugin enabled in a profile of its own: list and help, a run,
refusals printed once, and what a terminal shows while a run goes."""
import json
import subprocess

import pytest

from paths import DEMO

pytest.importorskip("qgis.core", reason="needs PyQGIS (QGIS's Python)")
pytestmark = pytest.mark.qgis

from qgis.core import QgsVectorLayer  # noqa: E402

from qgis_helpers import QGIS_PROCESS  # noqa: E402


def test_qgis_process_list_and_help(qgis_process_env):
    p = subprocess.run([QGIS_PROCESS, "list"], env=qgis_process_env, capture_output=True, text=True, timeout=120)
    assert "terrainskeleton:skeleton3d" in p.stdout and "terrainskeleton:crustfrompoints" in p.stdout
    p = subprocess.run([QGIS_PROCESS, "help", "terrainskeleton:skeleton3d"], env=qgis_process_env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0
    for key in ("INPUT", "ELEVATION_FIELD", "TARGET_SCALE", "SVO_DIAMETER", "THRESHOLD", "SKELETON", "SPHERES"):
        assert key in p.stdout
    # the help reads as text in a terminal: no markup, no entities, paragraphs kept apart
    assert "smallest visible object" in p.stdout.lower()
    for markup in ("<p>", "</p>", "<b>", "<i>", "&amp;", "&lt;", "&gt;", "&nbsp;"):
        assert markup not in p.stdout, markup
    assert "Scale rule." in p.stdout and "Gold and Snoeyink" in p.stdout


def test_qgis_process_run_json(qgis_process_env, tmp_path):
    outs = {k: str(tmp_path / f"{k.lower()}.gpkg") for k in ("SKELETON", "PRUNED", "ARCS", "SPHERES")}
    cmd = [QGIS_PROCESS, "run", "terrainskeleton:skeleton3d", "--json", "--", f"INPUT={DEMO}",
           "ELEVATION_FIELD=elev", "TARGET_SCALE=100000"] + [f"{k}={v}" for k, v in outs.items()]
    p = subprocess.run(cmd, env=qgis_process_env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    doc = json.loads(p.stdout[p.stdout.index("{"):])
    assert set(doc["results"]) >= set(outs)
    for path in outs.values():
        lyr = QgsVectorLayer(path, "x", "ogr")
        assert lyr.isValid() and lyr.featureCount() > 0


def demo_without_elevation_name(tmp_path):
    """The demo contours with their elevation field renamed to a name no rule guesses."""
    path = str(tmp_path / "renamed.gpkg")
    subprocess.run(["ogr2ogr", "-f", "GPKG", path, DEMO, "-nln", "contours", "-sql",
                    "SELECT elev AS hgt, geom FROM contours"], check=True, capture_output=True)
    return path


def test_qgis_process_bad_input_message(qgis_process_env, tmp_path):
    """Stopped by checkParameterValues: one line, no traceback, and no output file created."""
    src = demo_without_elevation_name(tmp_path)
    outs = [tmp_path / f"{k}.gpkg" for k in ("s", "p", "a")]
    cmd = [QGIS_PROCESS, "run", "terrainskeleton:skeleton3d", "--", f"INPUT={src}",
           f"SKELETON={outs[0]}", f"PRUNED={outs[1]}", f"ARCS={outs[2]}"]
    p = subprocess.run(cmd, env=qgis_process_env, capture_output=True, text=True, timeout=300)
    assert p.returncode != 0
    text = p.stdout + p.stderr
    assert "no Z values" in text and "numeric fields: hgt" in text and "Traceback" not in text
    assert not any(o.exists() for o in outs)
    # a threshold that is not a number is refused too, not silently dropped
    cmd = [QGIS_PROCESS, "run", "terrainskeleton:skeleton3d", "--", f"INPUT={DEMO}", "THRESHOLD=abc",
           f"SKELETON={outs[0]}", f"PRUNED={outs[1]}", f"ARCS={outs[2]}"]
    p = subprocess.run(cmd, env=qgis_process_env, capture_output=True, text=True, timeout=300)
    assert p.returncode != 0
    assert "must be a number, not 'abc'" in p.stdout + p.stderr
    assert not any(o.exists() for o in outs)


@pytest.mark.parametrize("alg_id, out", [("liopenshaw", "OUTPUT=o.gpkg"), ("contourdem", "OUTPUT=o.tif"),
                                        ("skeleton3d", "SKELETON=o.gpkg"), ("crustfrompoints", "OUTPUT=o.gpkg")])
def test_qgis_process_says_a_refused_input_once(qgis_process_env, tmp_path, alg_id, out):
    """Checked before the run, a problem is printed once (one raised during a run is printed
    three times by QGIS itself: docs/qgis.md says why)."""
    src = demo_without_elevation_name(tmp_path)
    name, value = out.split("=")
    cmd = [QGIS_PROCESS, "run", f"terrainskeleton:{alg_id}", "--", f"INPUT={src}", f"{name}={tmp_path / value}"]
    p = subprocess.run(cmd, env=qgis_process_env, capture_output=True, text=True, timeout=300)
    text = p.stdout + p.stderr
    assert p.returncode != 0 and text.count("no elevation field was chosen") == 1, text
    assert "numeric fields: hgt" in text and "fid" not in text.split("checking parameter values")[-1]
    assert not (tmp_path / value).exists()


def demo_in_degrees_without_crs(tmp_path):
    """The demo contours in longitude/latitude, in a shapefile without a .prj (no CRS)."""
    import fiona
    import numpy as np
    import pyogrio.raw
    import shapely
    from pyproj import Transformer
    _, _, geoms, (elev,) = pyogrio.raw.read(DEMO, columns=["elev"])
    to_degrees = Transformer.from_crs("EPSG:32634", "EPSG:4326", always_xy=True)
    path = str(tmp_path / "degrees.shp")
    schema = {"geometry": "LineString", "properties": {"elev": "float"}}
    with fiona.open(path, "w", driver="ESRI Shapefile", schema=schema) as dst:
        for g, z in zip(shapely.from_wkb(geoms), elev):
            for part in shapely.get_parts(g):
                xy = shapely.get_coordinates(part)
                lon, lat = to_degrees.transform(xy[:, 0], xy[:, 1])
                dst.write({"geometry": {"type": "LineString", "coordinates": list(zip(lon, lat))},
                           "properties": {"elev": float(z)}})
    assert not (tmp_path / "degrees.prj").exists() and np.all(np.abs(lon) < 180)
    return path


@pytest.mark.parametrize("alg_id, out", [("skeleton3d", "SKELETON=o.gpkg"), ("liopenshaw", "OUTPUT=o.gpkg"),
                                        ("contourdem", "OUTPUT=o.tif")])
def test_qgis_process_refuses_crs_less_degrees_once(qgis_process_env, tmp_path, alg_id, out):
    """A layer without a CRS whose coordinates are degrees: refused before the run, in one line
    printed once (the run's own refusal was printed three times), nothing written."""
    src = demo_in_degrees_without_crs(tmp_path)
    name, value = out.split("=")
    cmd = [QGIS_PROCESS, "run", f"terrainskeleton:{alg_id}", "--", f"INPUT={src}", "ELEVATION_FIELD=elev",
           f"{name}={tmp_path / value}"]
    p = subprocess.run(cmd, env=qgis_process_env, capture_output=True, text=True, timeout=300)
    text = p.stdout + p.stderr
    assert p.returncode != 0 and "Traceback" not in text, text
    said = [line for line in text.splitlines() if "look like degrees" in line]
    assert len(said) == 1, text
    assert said[0].rstrip().endswith("set the layer's CRS (EPSG:4326 for longitude/latitude)"), said
    assert "checking parameter values" in text
    assert not (tmp_path / value).exists()


def test_qgis_process_domain_without_polygons_is_refused_once(qgis_process_env, tmp_path):
    """A DOMAIN layer of lines: refused while the parameters are checked, named once, nothing
    written (for the skeleton and the DEM alike)."""
    lines = str(tmp_path / "lines.gpkg")
    subprocess.run(["ogr2ogr", "-f", "GPKG", lines, DEMO, "-sql", "SELECT * FROM contours LIMIT 3"],
                   check=True, capture_output=True)
    for alg, outs in (("skeleton3d", {k: tmp_path / f"{k}.gpkg" for k in ("SKELETON", "PRUNED", "ARCS")}),
                      ("contourdem", {"OUTPUT": tmp_path / "dem.tif"})):
        cmd = [QGIS_PROCESS, "run", f"terrainskeleton:{alg}", "--", f"INPUT={DEMO}", "ELEVATION_FIELD=elev",
               f"DOMAIN={lines}"] + [f"{k}={v}" for k, v in outs.items()]
        p = subprocess.run(cmd, env=qgis_process_env, capture_output=True, text=True, timeout=300)
        text = p.stdout + p.stderr
        assert p.returncode != 0, alg
        assert text.count("the domain layer holds no polygon") == 1, text[-1500:]
        assert "Traceback" not in text
        assert not any(o.exists() for o in outs.values())


def test_qgis_process_keeps_its_progress_dots_apart_from_the_log(qgis_process_env, tmp_path):
    """qgis_process draws its bar as dots and tens on one line ("0...10...20") and prints each
    progress text and log line as a line: the levels done and the time left stand on lines of
    their own between the bar's stretches, once per tenth of the bar and at the last level, and
    no line runs into the dots."""
    import re

    import numpy as np
    import pyogrio.raw
    levels = len(np.unique(pyogrio.raw.read(DEMO, columns=["elev"], read_geometry=False)[3][0]))
    cmd = [QGIS_PROCESS, "run", "terrainskeleton:skeleton3d", "--", f"INPUT={DEMO}", "ELEVATION_FIELD=elev",
           f"SKELETON={tmp_path / 's.gpkg'}", f"VALLEYS={tmp_path / 'v.gpkg'}"]
    p = subprocess.run(cmd, env=qgis_process_env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    lines = p.stdout.split("Inputs")[1].split("Results")[0].splitlines()
    bar = [line for line in lines if re.fullmatch(r"[0-9.]+( - done\.)?", line)]
    assert "".join(bar) == "0...10...20...30...40...50...60...70...80...90...100 - done.", bar
    said = [line for line in lines if line not in bar and line.strip()]
    glued = [line for line in said if re.match(r"[0-9.]*\.[0-9.]*\S|[0-9]*0[A-Za-z]", line)]
    assert not glued, p.stdout
    assert all(line.startswith("Levels ") for line in said if "Levels " in line), p.stdout
    shown = [line for line in said if line.startswith("Levels ")]
    done = [int(re.match(r"Levels (\d+)/(\d+), ", line).group(1)) for line in shown]
    assert 2 <= len(shown) <= 11 and done == sorted(set(done)), shown
    assert shown[-1].startswith(f"Levels {levels}/{levels}, ") and all(" left" in s for s in shown[:-1]), shown
    assert any(line.startswith("Structure lines: ") for line in said) and "valleys: " in p.stdout
