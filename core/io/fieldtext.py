"""Elevations that a file holds as text in a numeric field, which GDAL reads as a wrong number.

Two ways a numeric elevation field can hold text that is not a number (README, input rules):

- a dBASE (``.dbf``) numeric field is fixed-width text: GDAL reads ``150.00abc`` as 150 and
  ``150,5`` as 150, and says so only in a warning (:func:`incomplete_number` recognises it);
- an SQLite column (GeoPackage, SpatiaLite) takes any value whatever its declared type: GDAL
  reads the text ``about 150`` in a REAL column as 0.0, without a word
  (:func:`sqlite_text_value` finds such a value in the file itself).

Both doors refuse such a value with the line that :func:`~.contours.as_elevation` gives for a
text field: the file, the field, the feature and the value.
"""
from __future__ import annotations

import os
import re
import sqlite3
import urllib.request

from ..contours import not_a_number

#: GDAL's warning when it sets a numeric field from text it could not read to its end
#: (OGRFeature::SetField): "Value '150.00abc' of field contours.elev parsed incompletely to real 150."
_INCOMPLETE = re.compile(r"Value '(?P<value>.*)' of field (?P<field>.+) parsed incompletely to "
                         r"(?:real|integer|integer64)\b", re.DOTALL)

#: drivers whose numeric columns are SQLite columns
SQLITE_DRIVERS = ("GPKG", "SQLite")


def incomplete_number(message: str, field: str) -> str | None:
    """The text of ``field`` that GDAL's ``message`` says it parsed incompletely, else None.

    GDAL names the field as ``layer.field``; a message about another field is not ours.
    """
    found = _INCOMPLETE.search(str(message))
    if found is None:
        return None
    named = found.group("field")
    if named != field and not named.endswith("." + field):
        return None
    return found.group("value")


def refuse_incomplete(source: str, field: str, fid, messages) -> None:
    """Raise the one-line refusal when one of GDAL's ``messages``, given while feature ``fid``
    was read, says that its ``field`` held text that is not a number."""
    for message in messages:
        value = incomplete_number(message, field)
        if value is not None:
            raise not_a_number(source, field, fid, value)


def _quote(name: str) -> str:
    return '"' + str(name).replace('"', '""') + '"'


def _connect(path: str):
    """``path`` opened read-only by SQLite, or None when SQLite cannot open it."""
    uri = "file:" + urllib.request.pathname2url(os.path.abspath(path)) + "?mode=ro"
    try:
        con = sqlite3.connect(uri, uri=True)
        con.execute("SELECT 1 FROM sqlite_master LIMIT 1")
    except sqlite3.Error:
        return None
    return con


def sqlite_text_value(path: str, table: str | None, field: str):
    """The first feature whose ``field`` holds text (or a blob) that is not a number, in the
    table ``table`` of the SQLite file ``path`` (GeoPackage, SpatiaLite): ``(fid, value)``, or
    None when every value is a number, NULL or text that reads as one.

    ``table`` None: the file's only feature table (GeoPackage). A file, table or column
    SQLite cannot read gives None: the reader then says what is wrong.

    Notes
    -----
    One scan of the column in SQLite (``typeof`` is not indexed); rows with numbers are not
    handed to Python.
    """
    con = _connect(path)
    if con is None:
        return None
    try:
        if table is None:
            try:
                rows = con.execute("SELECT table_name FROM gpkg_contents WHERE data_type = 'features'").fetchall()
            except sqlite3.Error:
                return None
            if len(rows) != 1:
                return None
            table = rows[0][0]
        try:
            info = con.execute(f"PRAGMA table_info({_quote(table)})").fetchall()
        except sqlite3.Error:
            return None
        names = {row[1].casefold(): row[1] for row in info}
        column = names.get(str(field).casefold())
        if column is None:
            return None
        pk = [row[1] for row in info if row[5] == 1]
        key = _quote(pk[0]) if len(pk) == 1 else "rowid"
        try:
            cursor = con.execute(f"SELECT {key}, {_quote(column)} FROM {_quote(table)} "
                                 f"WHERE typeof({_quote(column)}) IN ('text', 'blob') ORDER BY {key}")
        except sqlite3.Error:
            return None
        for fid, value in cursor:
            if isinstance(value, bytes):
                return fid, value
            try:
                float(value.strip())
            except ValueError:
                return fid, value
        return None
    finally:
        con.close()


def refuse_sqlite_text(path: str, table: str | None, field: str, source: str | None = None) -> None:
    """Raise the one-line refusal for the first text value that is not a number in ``field``
    of an SQLite file (:func:`sqlite_text_value`); ``source`` names the input in it."""
    found = sqlite_text_value(path, table, field)
    if found is not None:
        raise not_a_number(source or path, field, found[0], found[1])
