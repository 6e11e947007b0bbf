"""Output tables (SPEC §13): each output layer's features as columns, and their WKB.

A level's result becomes small column tables (:class:`Table`): world coordinates with feature
offsets and one column per field. The GeoPackage writer (:mod:`.output`) and the QGIS sinks
consume the same tables, so both doors write the same features in the same order. Geometries
are encoded to WKB with numpy in one pass per table (no Python object per vertex or per
feature on the file path).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import CLASS_NAMES, LANDFORM_NAMES, NODE_KINDS, Arcs, LayerResult, Spheres

SKELETON_FIELDS = ("elevation", "class", "residual_min", "residual_max", "length", "contour_id", "layer",
                   "branch_id", "from_node", "to_node", "landform", "bounded")
ARC_FIELDS = ("z_upper", "z_lower", "length_2d", "length_3d", "upper_branch", "lower_branch",
              "upper_node", "lower_node")
CRUST_FIELDS = ("elevation", "closed", "contour_id")
SPHERE_FIELDS = ("radius", "layer")
NODE_FIELDS = ("node_id", "kind", "elevation", "layer", "degree")
#: the structure lines of SPEC §18, layers ``valleys`` and ``ridges``
STRUCTURE_FIELDS = ("line_id", "to_line", "order", "area", "z_top", "z_bottom", "length_3d", "levels")
STRUCTURE_LAYERS = ("valleys", "ridges")
LAYER_NAMES = ("skeleton", "pruned", "arcs", "crust", "spheres", "nodes") + STRUCTURE_LAYERS
LAYER_FIELDS = {"skeleton": SKELETON_FIELDS, "pruned": SKELETON_FIELDS, "arcs": ARC_FIELDS,
                "crust": CRUST_FIELDS, "spheres": SPHERE_FIELDS, "nodes": NODE_FIELDS,
                "valleys": STRUCTURE_FIELDS, "ridges": STRUCTURE_FIELDS}
LAYER_GEOMETRY = {"skeleton": "LineString Z", "pruned": "LineString Z", "arcs": "LineString Z",
                  "crust": "LineString Z", "spheres": "Point Z", "nodes": "Point Z",
                  "valleys": "LineString Z", "ridges": "LineString Z"}
_INT_FIELDS = ("contour_id", "layer", "branch_id", "from_node", "to_node", "bounded", "upper_branch",
               "lower_branch", "upper_node", "lower_node", "node_id", "degree", "line_id", "to_line",
               "order", "levels")


@dataclass(frozen=True)
class Column:
    """One field of a table: values and the mask of NULLs (None: no NULL)."""

    name: str
    values: np.ndarray
    null: np.ndarray | None = None


@dataclass(frozen=True)
class Table:
    """Features of one output layer (all of it or one level's share).

    Attributes
    ----------
    name : output layer name (:data:`LAYER_NAMES`, or ``contours`` for generalized contours)
    coords : (v, 3) float array, world coordinates ((v, 2) for a 2D geometry type)
    offsets : (p + 1,) int array, line (or point) k has vertices ``offsets[k]:offsets[k+1]``;
        without ``parts`` each line is a feature
    columns : tuple of Column, in the layer's field order
    geometry : the geometry type (``LineString``, ``MultiLineString Z``, ``Point Z``, ...);
        None: the layer's of :data:`LAYER_GEOMETRY`
    parts : (f + 1,) int array or None: feature k of a multi-geometry has lines
        ``parts[k]:parts[k+1]``
    """

    name: str
    coords: np.ndarray
    offsets: np.ndarray
    columns: tuple
    geometry: str | None = None
    parts: np.ndarray | None = None

    @property
    def geometry_type(self) -> str:
        return self.geometry or LAYER_GEOMETRY[self.name]

    def __len__(self) -> int:
        return len(self.offsets if self.parts is None else self.parts) - 1

    @property
    def ids(self) -> np.ndarray:
        """(v,) the feature of each vertex."""
        per_line = np.diff(self.offsets)
        if self.parts is not None:
            per_line = np.add.reduceat(per_line, self.parts[:-1]) if len(per_line) else per_line
        return np.repeat(np.arange(len(self)), per_line)

    def wkb(self):
        """ISO WKB of every feature: ``(data, starts)``, feature k is ``data[starts[k]:starts[k+1]]``."""
        if self.geometry_type.startswith("Point"):
            return points_z_wkb(self.coords)
        if self.parts is not None:
            return multilines_wkb(self.coords, self.offsets, self.parts)
        return lines_wkb(self.coords, self.offsets)

    def empty(self) -> "Table":
        """A table of no feature with this one's layer, geometry type and fields."""
        cols = tuple(Column(c.name, c.values[:0]) for c in self.columns)
        return Table(self.name, self.coords[:0], np.zeros(1, dtype=np.int64), cols, self.geometry,
                     None if self.parts is None else np.zeros(1, dtype=np.int64))


def empty_table(name: str) -> Table:
    dtypes = {"class": object, "closed": bool, "landform": object, "kind": object,
              **dict.fromkeys(_INT_FIELDS, np.int64)}
    cols = tuple(Column(f, np.zeros(0, dtype=dtypes.get(f, float))) for f in LAYER_FIELDS[name])
    return Table(name, np.zeros((0, 3)), np.zeros(1, dtype=np.int64), cols)


def concat_tables(tables) -> Table:
    """One table from several of the same layer, features in order."""
    tables = list(tables)
    if len(tables) == 1:
        return tables[0]
    name, first = tables[0].name, tables[0]
    counts = np.concatenate([np.diff(t.offsets) for t in tables])
    parts = None
    if first.parts is not None:
        parts = np.concatenate([[0], np.cumsum(np.concatenate([np.diff(t.parts) for t in tables]))]).astype(np.int64)
    cols = []
    for k, col in enumerate(tables[0].columns):
        values = np.concatenate([t.columns[k].values for t in tables])
        masks = [t.columns[k].null for t in tables]
        null = None
        if any(m is not None for m in masks):
            null = np.concatenate([m if m is not None else np.zeros(len(t), dtype=bool)
                                   for m, t in zip(masks, tables)])
        cols.append(Column(col.name, values, null))
    return Table(name, np.concatenate([t.coords for t in tables]),
                 np.concatenate([[0], np.cumsum(counts)]).astype(np.int64), tuple(cols), first.geometry, parts)


def _lines3d(coords2d, offsets, z, origin):
    coords2d = np.asarray(coords2d, dtype=float).reshape(-1, 2)
    return np.column_stack([coords2d + origin, np.full(len(coords2d), float(z))])


def id_bases(counts):
    """First id of each level from the per-level counts (ids are unique over the whole run)."""
    counts = np.asarray(list(counts), dtype=np.int64)
    return np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)


def _ids(local, base):
    """Column of global ids from local ids (-1: NULL) plus a base (scalar or per row)."""
    local = np.asarray(local, dtype=np.int64)
    return np.where(local >= 0, local + base, 0).astype(np.int64), local < 0


def branch_table(name: str, level: LayerResult, origin, branch_base: int = 0, node_base: int = 0) -> Table:
    """The ``skeleton`` (kept) or ``pruned`` branches of one level.

    Branch ids: a level's kept branches from ``branch_base`` on, then its pruned ones; node ids
    (``from_node``, ``to_node``) from ``node_base`` on (SPEC §15).
    """
    br = level.kept if name == "skeleton" else level.pruned
    b = len(br)
    first = branch_base + (len(level.kept) if name == "pruned" else 0)
    cid = np.asarray(br.contour_id, dtype=np.int64)
    cols = (Column("elevation", np.full(b, level.elevation)),
            Column("class", np.asarray(CLASS_NAMES, dtype=object)[br.cls.astype(np.int64)]),
            Column("residual_min", np.where(np.isfinite(br.residual_min), br.residual_min, 0.0),
                   ~np.isfinite(br.residual_min)),
            Column("residual_max", np.where(np.isfinite(br.residual_max), br.residual_max, 0.0),
                   ~np.isfinite(br.residual_max)),
            Column("length", np.asarray(br.length, dtype=float)),
            Column("contour_id", np.maximum(cid, 0), cid < 0),
            Column("layer", np.full(b, level.index, dtype=np.int64)),
            Column("branch_id", first + np.arange(b, dtype=np.int64)),
            Column("from_node", *_ids(br.from_node, node_base)),
            Column("to_node", *_ids(br.to_node, node_base)),
            Column("landform", np.asarray(LANDFORM_NAMES, dtype=object)[br.landform.astype(np.int64)]),
            Column("bounded", br.bounded.astype(np.int64)))
    return Table(name, _lines3d(br.coords, br.offsets, level.elevation, origin),
                 np.asarray(br.offsets, dtype=np.int64), cols)


def crust_table(level: LayerResult, origin) -> Table:
    m = len(level.crust_closed)
    cid = np.asarray(level.crust_contour_id, dtype=np.int64)
    cols = (Column("elevation", np.full(m, level.elevation)),
            Column("closed", np.asarray(level.crust_closed, dtype=bool)),
            Column("contour_id", np.maximum(cid, 0), cid < 0))
    return Table("crust", _lines3d(level.crust_coords, level.crust_offsets, level.elevation, origin),
                 np.asarray(level.crust_offsets, dtype=np.int64), cols)


def node_table(level: LayerResult, origin, node_base: int = 0) -> Table:
    """The nodes of one level (SPEC §15), ids from ``node_base`` on."""
    nd = level.nodes
    k = len(nd)
    if k == 0:
        return empty_table("nodes")
    xyz = np.column_stack([np.asarray(nd.xy, dtype=float) + origin, np.full(k, level.elevation)])
    cols = (Column("node_id", node_base + np.arange(k, dtype=np.int64)),
            Column("kind", np.asarray(NODE_KINDS, dtype=object)[nd.kind.astype(np.int64)]),
            Column("elevation", np.full(k, level.elevation)),
            Column("layer", np.full(k, level.index, dtype=np.int64)),
            Column("degree", np.asarray(nd.degree, dtype=np.int64)))
    return Table("nodes", xyz, np.arange(k + 1, dtype=np.int64), cols)


def arc_table(arcs: Arcs, origin, upper_bases=(0, 0), lower_bases=(0, 0)) -> Table:
    """Arcs; ``upper_bases`` and ``lower_bases`` are the (branch, node) id bases of the upper
    and lower level (scalars, or arrays per arc)."""
    k = len(arcs.upper)
    if k == 0:
        return empty_table("arcs")
    up = np.column_stack([arcs.upper + origin, arcs.z_upper])
    lo = np.column_stack([arcs.lower + origin, arcs.z_lower])
    cols = (Column("z_upper", np.asarray(arcs.z_upper, dtype=float)),
            Column("z_lower", np.asarray(arcs.z_lower, dtype=float)),
            Column("length_2d", arcs.length_2d), Column("length_3d", arcs.length_3d),
            Column("upper_branch", *_ids(arcs.upper_branch, upper_bases[0])),
            Column("lower_branch", *_ids(arcs.lower_branch, lower_bases[0])),
            Column("upper_node", *_ids(arcs.upper_node, upper_bases[1])),
            Column("lower_node", *_ids(arcs.lower_node, lower_bases[1])))
    return Table("arcs", np.stack([up, lo], axis=1).reshape(-1, 3),
                 np.arange(0, 2 * k + 1, 2, dtype=np.int64), cols)


def sphere_table(spheres: Spheres, origin) -> Table:
    s = len(spheres.radius)
    if s == 0:
        return empty_table("spheres")
    centre = np.asarray(spheres.centre, dtype=float) + np.append(origin, 0.0)
    cols = (Column("radius", np.asarray(spheres.radius, dtype=float)),
            Column("layer", np.asarray(spheres.layer, dtype=np.int64)))
    return Table("spheres", centre, np.arange(s + 1, dtype=np.int64), cols)
def structure_table(name: str, lines, origin) -> Table:
    """The ``valleys`` or ``ridges`` layer (SPEC §18) of :class:`~..structure.StructureLines`
    (local coordinates): line ids from 0 in the order of the lines, ``to_line`` NULL at an
    outlet, a pit or a summit."""
    origin = np.asarray(origin, dtype=float)
    coords = np.asarray(lines.coords, dtype=float).reshape(-1, 3).copy()
    coords[:, :2] += origin
    to_line = np.asarray(lines.to_line, dtype=np.int64)
    cols = (Column("line_id", np.arange(len(lines), dtype=np.int64)),
            Column("to_line", np.maximum(to_line, 0), to_line < 0),
            Column("order", np.asarray(lines.order, dtype=np.int64)),
            Column("area", np.asarray(lines.area, dtype=float)),
            Column("z_top", lines.z_top), Column("z_bottom", lines.z_bottom),
            Column("length_3d", lines.length_3d),
            Column("levels", np.asarray(lines.levels, dtype=np.int64)))
    return Table(name, coords, np.asarray(lines.offsets, dtype=np.int64), cols)


_POINT_Z = np.dtype([("order", "u1"), ("code", "<u4"), ("x", "<f8"), ("y", "<f8"), ("z", "<f8")])
#: the header of a line or multi-geometry: byte order, type code, count of vertices or parts
_HEAD = np.dtype([("order", "u1"), ("code", "<u4"), ("n", "<u4")])


def points_z_wkb(coords: np.ndarray):
    """ISO WKB of Point Z features: ``(data uint8 array, starts (s + 1,))``."""
    coords = np.asarray(coords, dtype=float).reshape(-1, 3)
    rec = np.empty(len(coords), dtype=_POINT_Z)
    rec["order"], rec["code"] = 1, 1001
    rec["x"], rec["y"], rec["z"] = coords.T
    return rec.view(np.uint8), np.arange(len(coords) + 1, dtype=np.int64) * _POINT_Z.itemsize


def lines_wkb(coords: np.ndarray, offsets: np.ndarray):
    """ISO WKB of LineString (2D coordinates) or LineString Z (3D) features: ``(data uint8
    array, starts (f + 1,))``.

    Each feature is a 9-byte header (byte order, type 2 or 1002, vertex count) followed by its
    vertices. Features of one vertex count (the arcs: two each) are records of one numpy
    structured type; others get their headers and vertices placed by :func:`_interleave`.
    """
    coords = np.asarray(coords)
    dim = 2 if coords.ndim == 2 and coords.shape[1] == 2 else 3
    coords = np.ascontiguousarray(coords, dtype="<f8").reshape(-1, dim)
    offsets = np.asarray(offsets, dtype=np.int64)
    counts = np.diff(offsets)
    f = len(counts)
    code = 2 if dim == 2 else 1002
    if f and counts[0] > 0 and (counts == counts[0]).all():
        c = int(counts[0])
        rec = np.empty(f, dtype=np.dtype([("order", "u1"), ("code", "<u4"), ("n", "<u4"),
                                          ("xyz", "<f8", (c * dim,))]))
        rec["order"], rec["code"], rec["n"] = 1, code, c
        rec["xyz"] = coords[offsets[0]:offsets[-1]].reshape(f, c * dim)
        return rec.view(np.uint8), np.arange(f + 1, dtype=np.int64) * rec.dtype.itemsize
    head = np.empty(f, dtype=_HEAD)
    head["order"], head["code"], head["n"] = 1, code, counts
    starts = 8 * dim * offsets + 9 * np.arange(f + 1, dtype=np.int64)
    body = coords[offsets[0]:offsets[-1]].view(np.uint8).ravel()
    return _interleave(head, starts, body), starts - starts[0]


def _interleave(head: np.ndarray, starts: np.ndarray, body: np.ndarray) -> np.ndarray:
    """``body``'s bytes with the 9-byte record ``head[k]`` before the bytes of feature k, which
    then starts at ``starts[k] - starts[0]``: one boolean mask of the header bytes, no sort."""
    size = int(starts[-1] - starts[0])
    data = np.empty(size, dtype=np.uint8)
    where = ((starts[:-1] - starts[0])[:, None] + np.arange(9)).ravel()
    in_body = np.ones(size, dtype=bool)
    in_body[where] = False
    data[where] = head.view(np.uint8).ravel()
    data[in_body] = body
    return data


def linestrings_z_wkb(coords: np.ndarray, offsets: np.ndarray):
    """ISO WKB of LineString Z features from (v, 3) coordinates (:func:`lines_wkb`)."""
    return lines_wkb(np.asarray(coords, dtype=float).reshape(-1, 3), offsets)


def multilines_wkb(coords: np.ndarray, offsets: np.ndarray, parts: np.ndarray):
    """ISO WKB of MultiLineString (Z) features: feature k has the lines ``parts[k]:parts[k+1]``
    of :func:`lines_wkb`, after a 9-byte header (byte order, type 5 or 1005, line count)."""
    lines, at = lines_wkb(coords, offsets)
    parts = np.asarray(parts, dtype=np.int64)
    counts = np.diff(parts)
    f = len(counts)
    head = np.empty(f, dtype=_HEAD)
    dim = 2 if np.asarray(coords).ndim == 2 and np.asarray(coords).shape[1] == 2 else 3
    head["order"], head["code"], head["n"] = 1, 5 if dim == 2 else 1005, counts
    starts = at[parts] + 9 * np.arange(f + 1, dtype=np.int64)
    return _interleave(head, starts, lines[at[parts[0]]:at[parts[-1]]]), starts - starts[0]


def wkb_objects(table: Table) -> np.ndarray:
    """The features' WKB as an object array of bytes (for writers that want Python bytes)."""
    data, starts = table.wkb()
    raw = data.tobytes()
    return np.array([raw[a:b] for a, b in zip(starts[:-1].tolist(), starts[1:].tolist())], dtype=object)
