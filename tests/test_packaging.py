"""`pip install .` gives terrain_skeleton with terrain_skeleton.core and the console script."""
import os
import subprocess
import sys
import zipfile

from paths import ROOT


def _wheel(tmp_path):
    """The wheel built from a copy of the source without a build/ folder (setuptools would put
    a stale build/lib's modules in the wheel too)."""
    import shutil
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", ".venv*", "build", "dist", "demo_output", "bench", "*.egg-info", "__pycache__", "tests", "docs"))
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                        "-q", "-w", str(tmp_path), str(src)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    return tmp_path / next(f for f in os.listdir(tmp_path) if f.endswith(".whl"))


def test_wheel_contents(tmp_path):
    wheel = _wheel(tmp_path)
    names = zipfile.ZipFile(wheel).namelist()
    for must in ("terrain_skeleton/__init__.py", "terrain_skeleton/core/__init__.py",
                 "terrain_skeleton/core/cli/skeleton.py", "terrain_skeleton/core/__main__.py",
                 "terrain_skeleton/core/skeleton/skeleton.py", "terrain_skeleton/metadata.txt"):
        assert must in names
    assert not any("/tests/" in n or n.startswith("tests/") for n in names)
    entry = next(n for n in names if n.endswith("entry_points.txt"))
    text = zipfile.ZipFile(wheel).read(entry).decode()
    assert "terrain-skeleton = terrain_skeleton.core.cli.skeleton:main" in text


def test_wheel_holds_every_module_of_the_plugin(tmp_path):
    """Every Python file of core/, provider/ and algorithms/ (sub-packages too) is in the wheel
    under terrain_skeleton/: a package left out of pyproject's list fails here."""
    names = set(zipfile.ZipFile(_wheel(tmp_path)).namelist())
    missing = []
    for top in ("core", "provider", "algorithms"):
        for folder, dirs, files in os.walk(os.path.join(ROOT, top)):
            dirs[:] = [d for d in dirs if d != "__pycache__"]
            rel = os.path.relpath(folder, ROOT).replace(os.sep, "/")
            missing += [f"terrain_skeleton/{rel}/{f}" for f in files
                        if f.endswith(".py") and f"terrain_skeleton/{rel}/{f}" not in names]
    assert not missing, missing


def test_installed_wheel_runs_the_engine(tmp_path):
    """The wheel installed (not editable) into a folder of its own: the engine imports from there
    and the command line answers, outside the source tree."""
    target = tmp_path / "site"
    p = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target),
                        str(_wheel(tmp_path))], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    code = ("import sys, terrain_skeleton; assert terrain_skeleton.__file__.startswith(sys.argv[1]), "
            "terrain_skeleton.__file__\n"
            "import terrain_skeleton.core.structure, terrain_skeleton.core.dem.run\n"
            "from terrain_skeleton.core.cli.skeleton import main\n"
            "try:\n    main(['--help'])\nexcept SystemExit as e:\n    sys.exit(e.code)\n")
    env = dict(os.environ, PYTHONPATH=str(target))
    p = subprocess.run([sys.executable, "-c", code, str(target)], capture_output=True, text=True,
                       cwd=str(tmp_path), env=env)
    assert p.returncode == 0, p.stderr
    assert "--min-area" in p.stdout


def test_core_imports_no_qgis():
    code = ("import sys, terrain_skeleton.core, terrain_skeleton.core.cli.skeleton, terrain_skeleton.core.io.vector; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('qgis', 'PyQt5', 'processing')]; "
            "print(bad); sys.exit(1 if bad else 0)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr


def test_compute_path_needs_only_numpy_and_scipy():
    # the engine imported with shapely, fiona, pyproj and pyogrio made unimportable
    code = ("import sys\n"
            "class Block:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.split('.')[0] in ('shapely', 'fiona', 'pyproj', 'pyogrio', 'matplotlib'):\n"
            "            raise ImportError('blocked ' + name)\n"
            "sys.meta_path.insert(0, Block())\n"
            "import numpy as np\n"
            "from terrain_skeleton.core import Params, build_layers, compute_skeleton\n"
            "from terrain_skeleton.core.source import ContoursSource\n"
            "t = np.linspace(0, 6.28, 50, endpoint=False)\n"
            "xy = np.column_stack([np.cos(t) * 100 * (1 + 0.2 * np.sin(3 * t)), np.sin(t) * 100])\n"
            "layers, o = build_layers(np.vstack([xy, xy * 0.5]), [0, 50, 100], [True, True], [0.0, 10.0],\n"
            "                         [1, 2], [0, 0])\n"
            "r = compute_skeleton(ContoursSource.from_layers(layers, o), Params(threshold=1.0))\n"
            "assert len(r.layers[0].kept) > 0 and len(r.arcs.upper) > 0\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr


def test_help_pages_start_with_what_a_user_gets_and_sets():
    """Each help page starts with what the algorithm gives, with its picture (shipped in the
    zip), and what to set for typical data; the method comes below."""
    import re
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    from build_zip import FOLDERS
    assert "help" in FOLDERS
    pages = sorted(f for f in os.listdir(os.path.join(ROOT, "help")) if f.endswith(".html"))
    assert pages == ["contourdem.html", "crustfrompoints.html", "liopenshaw.html", "skeleton3d.html"]
    for page in pages:
        text = open(os.path.join(ROOT, "help", page), encoding="utf-8").read()
        heads = re.findall(r"<h2>(.*?)</h2>", text)
        assert heads[:3] == ["What you get", "What to set for typical data", "The method"], (page, heads)
        pictures = re.findall(r'<img src="([^"]+)"', text)
        assert pictures == [f"img/{page[:-5]}.png"], page
        path = os.path.join(ROOT, "help", pictures[0])
        assert os.path.exists(path) and os.path.getsize(path) < 250_000, path
        typical = text[text.index("What to set"):text.index("The method")]
        assert "1:25 000" in typical or "25 000" in typical or "digitized" in typical.lower(), page
        assert "LiDAR" in typical and "90 m" in typical or page == "crustfrompoints.html", page
