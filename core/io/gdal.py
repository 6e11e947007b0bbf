"""GDAL through fiona and pyogrio: the library, names it can open, and its errors as one line."""
from __future__ import annotations

import contextlib
import logging
import os
import re
import sys
import tempfile

from ..model import InputError

#: True in a console script's own process (:func:`~..cli.args.run_door` sets it): pyogrio is
#: then imported without pandas and geopandas (:func:`lean_pyogrio`) where a run first needs it
LEAN_PYOGRIO = [False]


def lean_pyogrio() -> None:
    """Import pyogrio without pandas and geopandas, for a console script's own process.

    pyogrio (0.10 and later) imports geopandas and pandas, when they are installed, to detect
    them; the project uses only ``pyogrio.raw`` and arrow, so in a console script they would
    cost about 110 MB of memory and half a second of start-up in every run. They are hidden
    while pyogrio is imported and importable again afterwards (only pyogrio's data-frame
    functions then think they are missing). Not used when the project is imported as a library.
    """
    if "pyogrio" in sys.modules:
        return
    hidden = [m for m in ("geopandas", "pandas") if m not in sys.modules]
    for m in hidden:
        sys.modules[m] = None          # type: ignore[assignment]  # makes ``import m`` raise ImportError
    try:
        import pyogrio  # noqa: F401
    except ImportError:
        pass                           # said where it is needed (reading or writing)
    finally:
        for m in hidden:
            if sys.modules.get(m, 0) is None:
                del sys.modules[m]


def pyogrio_module():
    """pyogrio with its raw reader and writer (ImportError when it is missing), imported lean
    (:func:`lean_pyogrio`) in a console script's process: a run that reads with fiona alone
    (``terrain-dem`` on a GeoPackage) never imports it."""
    if LEAN_PYOGRIO[0]:
        lean_pyogrio()
    import pyogrio
    import pyogrio.raw  # noqa: F401
    return pyogrio


def fiona_module():
    try:
        import fiona
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise InputError("reading vector files needs the Python package fiona (pip install fiona)") from exc
    return fiona


def short_error(exc: Exception) -> str:
    """The first line of a reading error, without GDAL's open flags and the repeated path."""
    text = str(exc).strip().splitlines()
    if not text:
        return type(exc).__name__
    line = re.sub(r" \(flags=\d+\)", "", text[0])
    # "Failed to open dataset: /path/file.gpkg": the path is already at the start of the message
    return re.sub(r":\s*/\S*$|:\s*[A-Za-z]:\\\S*$", "", line) or line


class ReaderErrors(logging.Handler):
    """Collects the errors GDAL reports through fiona's logger while a file is read: GDAL goes
    on after a read error (a truncated ``.dbf`` ends the layer early), the reader must not.
    Its warnings are kept in ``warnings`` until the reader takes them (a number read from text
    only in part, :mod:`.fieldtext`)."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages = []
        self.warnings = []

    def emit(self, record):
        if record.levelno >= logging.ERROR:
            self.messages.append(record.getMessage())
        else:
            self.warnings.append(record.getMessage())

    def take_warnings(self) -> list:
        out, self.warnings = self.warnings, []
        return out

    def __enter__(self):
        logging.getLogger("fiona").addHandler(self)
        return self

    def __exit__(self, *exc):
        logging.getLogger("fiona").removeHandler(self)


@contextlib.contextmanager
def gdal_path(path: str):
    """A name of ``path`` that GDAL can open.

    fiona and pyogrio pass file names to GDAL as UTF-8; a name holding other bytes (decoded
    by Python with ``surrogateescape``) cannot be encoded. Such a file and its sidecar files
    (same stem: ``.shp``, ``.dbf``, ``.shx``, ``.prj``, ``.cpg``, ...) are reached through
    symbolic links with an ASCII name in a temporary folder.
    """
    try:
        path.encode("utf-8")
    except UnicodeEncodeError:
        pass
    else:
        yield path
        return
    raw = os.fsencode(path)
    folder, name = os.path.split(raw)
    stem, ext = os.path.splitext(name)
    with tempfile.TemporaryDirectory(prefix="terrain-skeleton-") as tmp:
        if os.path.isdir(raw):
            link = os.path.join(tmp, "input" + ext.decode("ascii", "replace"))
            os.symlink(os.path.abspath(raw), link)
            yield link
            return
        for entry in os.listdir(folder or b"."):
            s, e = os.path.splitext(entry)
            if s == stem:
                os.symlink(os.path.abspath(os.path.join(folder, entry)),
                           os.path.join(tmp, "input" + e.decode("ascii", "replace")))
        yield os.path.join(tmp, "input" + ext.decode("ascii", "replace"))
