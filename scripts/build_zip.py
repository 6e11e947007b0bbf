"""Build the installable QGIS plugin zip: dist/terrain_skeleton-VERSION.zip.

The zip holds one folder, terrain_skeleton/, with the plugin and its engine: metadata.txt,
__init__.py, plugin.py, LICENSE, provider/, algorithms/, core/, icons/ and help/. Tests, scripts,
demo data, benchmarks and caches stay out.
"""
import configparser
import os
import sys
import zipfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FILES = ["metadata.txt", "__init__.py", "plugin.py", "LICENSE"]
FOLDERS = ["provider", "algorithms", "core", "icons", "help"]
SUFFIXES = (".py", ".svg", ".png", ".txt", ".html")


def build(out_dir=None) -> str:
    meta = configparser.ConfigParser()
    meta.read(os.path.join(ROOT, "metadata.txt"), encoding="utf-8")
    version = meta["general"]["version"]
    out_dir = out_dir or os.path.join(ROOT, "dist")
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, f"terrain_skeleton-{version}.zip")
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name in FILES:
            z.write(os.path.join(ROOT, name), f"terrain_skeleton/{name}")
        for folder in FOLDERS:
            for dirpath, dirnames, filenames in os.walk(os.path.join(ROOT, folder)):
                dirnames[:] = [d for d in dirnames if d != "__pycache__"]
                for f in sorted(filenames):
                    if f.endswith(SUFFIXES):
                        full = os.path.join(dirpath, f)
                        z.write(full, "terrain_skeleton/" + os.path.relpath(full, ROOT))
    return path


if __name__ == "__main__":
    print(build(sys.argv[1] if len(sys.argv) > 1 else None))
