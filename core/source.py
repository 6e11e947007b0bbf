"""The level source the engine consumes (SPEC §13), for a file or contours in memory.

A :class:`LevelSource` is what is left of an input after the input rules
(:mod:`.contours`) and the CRS plan (:mod:`.crs`): ascending ``elevations``, the ``origin``
(world = local + origin), the local ``extent`` and convex ``hull`` of all samples, ``crs_wkt``,
``metres_per_unit``, the :class:`~.report.ReadReport` and ``level(i)``, the
:class:`~.model.ContourLayer` of level *i* in local coordinates. Both doors build one: the
command line from a file (:meth:`LevelSource.from_file`), QGIS from the contours it read
through the same rules (:meth:`LevelSource.from_contours`).

The file source (:meth:`LevelSource.from_file`) reads by elevation ranges where the format
allows it, so that memory follows the largest level (:mod:`.stream`); otherwise it reads the
whole file and keeps the parts in memory, grouped by level. Both give the same levels.
"""
from __future__ import annotations

from .skeleton.run import ContoursSource


class LevelSource(ContoursSource):
    """A :class:`~.engine.ContoursSource` with the constructors of the shared interface."""

    @classmethod
    def from_contours(cls, contours, mode: str | None = None) -> "LevelSource":
        """A source over :class:`~.model.Contours` already read (through the input rules)."""
        return cls(contours, mode=mode)

    @classmethod
    def from_file(cls, path: str, *, layer: str | None = None, elevation_field: str | None = None,
                  mode: str = "lines", crs: str | None = None) -> "LevelSource":
        """A vector or ``x y z`` file (the rules of :func:`~.io.read_contours`), read by
        elevation ranges where the format allows it (:func:`~.stream.open_source`)."""
        from .io.stream import open_source
        return open_source(path, layer=layer, elevation_field=elevation_field, mode=mode, crs=crs)
