"""One module, one job: no module of the plugin's code (what the plugin zip ships) is longer
than MAX_MODULE_LINES; a longer one is split along its jobs."""
import os

from paths import ROOT

#: the longest module of the plugin's code
MAX_MODULE_LINES = 600


def test_no_module_over_600_lines():
    folders = ["core", "algorithms", "provider"]
    paths = [os.path.join(ROOT, f) for f in os.listdir(ROOT) if f.endswith(".py")]
    for folder in folders:
        for dirpath, dirnames, filenames in os.walk(os.path.join(ROOT, folder)):
            dirnames[:] = [d for d in dirnames if d != "__pycache__"]
            paths += [os.path.join(dirpath, f) for f in filenames if f.endswith(".py")]
    assert len(paths) > 50
    lines = {os.path.relpath(p, ROOT): sum(1 for _ in open(p, encoding="utf-8")) for p in paths}
    long = {p: n for p, n in lines.items() if n > MAX_MODULE_LINES}
    assert not long, f"modules over {MAX_MODULE_LINES} lines (split them along their jobs): {long}"
