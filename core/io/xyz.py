"""Elevation points of an ``x y z`` text file (points mode, SPEC §1), through the input rules."""
from __future__ import annotations

import os
import re
from typing import Callable

import numpy as np

from ..contours import PartCollector
from ..model import InputError
from .crs import finish_read

_SEPARATORS = re.compile(r"\s*[,;]\s*|\s+")


def _xyz_fields(line: str, no: int, path: str) -> list:
    """The x, y, z texts of one line of an ``x y z`` file.

    Values are separated by white space, or by commas or semicolons (``x,y,z``). A line with
    commas that does not split into exactly three values is ambiguous (``502000,00 5000000,00
    100,0`` has decimal commas): it is refused, not guessed.
    """
    if "," in line or ";" in line:
        fields = _SEPARATORS.split(line)
        if len(fields) != 3:
            raise InputError(
                f"{path}: line {no}: {len(fields)} values separated by commas or semicolons in "
                f"{line[:60]!r}; decimal commas are ambiguous: write 'x y z' with decimal points")
        return fields
    fields = line.split()
    if len(fields) < 3:
        raise InputError(f"{path}: line {no}: expected 'x y z', got {line[:60]!r}")
    return fields[:3]


def read_xyz(path: str, log: Callable[[str], None] | None = None, crs: str | None = None):
    """Points of an ``x y z`` text file; blank lines and ``#`` comments pass.

    Values are separated by white space, commas or semicolons (see :func:`_xyz_fields`); a
    malformed or ambiguous line is refused with its line number. A ``.prj`` beside the file
    gives its CRS.
    """
    with open(path, "rb") as fh:
        data = fh.read()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: is not a text file of x y z lines") from None
    rows, numbers = [], []
    for no, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        rows.append(_xyz_fields(line, no, path))
        numbers.append(no)
    if not rows:
        raise InputError(f"{path}: contains no points")
    try:
        arr = np.asarray(rows, dtype=float)
    except ValueError:
        for no, f in zip(numbers, rows):
            try:
                [float(v) for v in f]
            except ValueError:
                raise InputError(f"{path}: line {no}: not numbers: {' '.join(f)[:60]!r}") from None
        raise
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        raise InputError(f"{path}: line {numbers[int(np.flatnonzero(bad)[0])]}: non-finite value")
    prj = os.path.splitext(path)[0] + ".prj"
    crs_wkt = None
    if os.path.exists(prj):
        with open(prj, encoding="utf-8", errors="replace") as fh:
            crs_wkt = fh.read()
    collect = PartCollector(path, "points", None)
    collect.add(None, [(arr, False)])
    collect.features = len(arr)
    return finish_read(collect, crs_wkt, crs)
