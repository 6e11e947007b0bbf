"""The command line of SPEC §13: options, exit codes, one-line errors, atomic output."""
import os
import signal
import subprocess
import sys

import fiona
import pytest

from conftest import ROOT, shared_file
from terrain_skeleton.core.cli import main

DEMO = os.path.join(ROOT, "data", "baranja_contours_10m.gpkg")
BIN = os.path.dirname(sys.executable)


def run_cli(args, capsys):
    code = main(args)
    err = capsys.readouterr().err
    return code, err


def test_demo_run_writes_all_layers(tmp_path, capsys):
    out = tmp_path / "demo.gpkg"
    code, err = run_cli([DEMO, "-o", str(out), "--elevation-field", "elev"], capsys)
    assert code == 0, err
    # spheres are optional (--spheres)
    assert sorted(fiona.listlayers(out)) == ["arcs", "crust", "nodes", "pruned", "skeleton"]
    assert "SVO = 24" in err
    with fiona.open(out, layer="skeleton") as src:
        assert src.crs.to_epsg() == 32634 and len(src) > 100
    # no temporary file left beside the output
    assert os.listdir(tmp_path) == ["demo.gpkg"]


def test_threshold_and_scales_change_pruning(tmp_path, capsys):
    counts = []
    for extra in (["--target-scale", "20000"], ["--target-scale", "200000"], ["--threshold", "0"]):
        out = tmp_path / f"o{len(counts)}.gpkg"
        assert run_cli([DEMO, "-o", str(out), "--elevation-field", "elev", "--quiet"] + extra, capsys)[0] == 0
        with fiona.open(out, layer="pruned") as src:
            # unbounded branches (empty disc beyond the data domain, SPEC §15) are pruned whatever
            # the scale; the scale prunes the bounded ones
            counts.append(sum(f.properties["bounded"] == 1 for f in src))
    assert counts[0] < counts[1] and counts[2] == 0


@pytest.mark.parametrize("args,needle", [
    (["/nonexistent/c.gpkg"], "no such file"),
    ([DEMO, "--elevation-field", "height"], "no field 'height'"),
    ([DEMO, "--elevation-field", "elev", "--layer", "nope"], "no layer 'nope'"),
    ([DEMO, "--elevation-field", "elev", "--target-scale", "5000"], "target scale"),
    ([DEMO, "--elevation-field", "elev", "--svo-mm", "-1"], "positive"),
])
def test_bad_input_is_one_line_exit_2(args, needle, tmp_path, capsys):
    out = tmp_path / "out.gpkg"
    code, err = run_cli(args + ["-o", str(out)], capsys)
    lines = [l for l in err.strip().splitlines() if "error" in l]
    assert code == 2
    assert len(lines) == 1 and lines[0].startswith("terrain-skeleton: error:") and needle in lines[0]
    assert "Traceback" not in err
    assert not out.exists()


def test_failed_run_leaves_earlier_output_untouched(tmp_path, capsys):
    out = tmp_path / "out.gpkg"
    out.write_bytes(b"earlier result")
    code, _ = run_cli([DEMO, "-o", str(out), "--elevation-field", "missing"], capsys)
    assert code == 2 and out.read_bytes() == b"earlier result"
    code, _ = run_cli([DEMO, "-o", str(out), "--elevation-field", "elev", "--quiet"], capsys)
    assert code == 0 and out.read_bytes() != b"earlier result"


def test_output_folder_must_exist(tmp_path, capsys):
    code, err = run_cli([DEMO, "-o", str(tmp_path / "no" / "out.gpkg"), "--elevation-field", "elev"], capsys)
    assert code == 2 and "does not exist" in err


def test_xyz_is_points_mode(tmp_path, capsys):
    xyz = shared_file("contours", "olinda_5m_points.xyz")
    code, err = run_cli([xyz, "-o", str(tmp_path / "p.gpkg"), "--mode", "lines"], capsys)
    assert code == 2 and "points" in err
    code, err = run_cli([xyz, "-o", str(tmp_path / "p.gpkg"), "--quiet"], capsys)
    assert code == 0
    with fiona.open(tmp_path / "p.gpkg", layer="crust") as src:
        assert len(src) > 100


def test_console_script_and_module_entry_points(tmp_path):
    script = os.path.join(BIN, "terrain-skeleton")
    assert os.path.exists(script)
    for cmd in ([script], [sys.executable, "-m", "terrain_skeleton.core"]):
        p = subprocess.run(cmd + ["--help"], capture_output=True, text=True)
        assert p.returncode == 0 and "--target-scale" in p.stdout and "--threshold" in p.stdout
        p = subprocess.run(cmd + ["/nonexistent.gpkg", "-o", str(tmp_path / "x.gpkg")], capture_output=True, text=True)
        assert p.returncode == 2 and p.stderr.strip().startswith("terrain-skeleton: error:")
        assert len(p.stderr.strip().splitlines()) == 1


def test_ctrl_c_exits_130_without_output(tmp_path):
    src = shared_file("contours", "jacksboro_utm17_20m.gpkg")
    out = tmp_path / "big.gpkg"
    out.write_bytes(b"earlier")
    p = subprocess.Popen([os.path.join(BIN, "terrain-skeleton"), src, "-o", str(out), "--elevation-field", "ELEV"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in p.stderr:          # the run has started (not still importing under load)
        if " levels from " in line or "SVO" in line:
            break
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    assert out.read_bytes() == b"earlier"
    assert sorted(os.listdir(tmp_path)) == ["big.gpkg"]
