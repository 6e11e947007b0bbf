"""A writer that keeps the output tables it is given, and comparisons of tables and files."""
from __future__ import annotations

import numpy as np
import shapely


class Collect:
    """A writer that keeps every table it is given, in order."""

    def __init__(self):
        self.tables = []

    def write(self, table):
        self.tables.append(table)

    def layer(self, name):
        return [t for t in self.tables if t.name == name]


def signature(tables):
    """Everything a table list says, as plain arrays, in the order written (empty tables dropped)."""
    out = []
    for t in tables:
        if len(t) == 0:
            continue
        out.append((t.name, t.coords, t.offsets, [(c.name, c.values, c.null) for c in t.columns]))
    return out


def by_layer(writer):
    """Each layer's features as one table, in the order written: what a file holds (with
    workers a level's arcs may come after a later level's skeleton; each layer is in level order)."""
    from terrain_skeleton.core.io.tables import concat_tables
    return signature([concat_tables(writer.layer(n)) for n in sorted({t.name for t in writer.tables})])


def same_tables(a, b):
    assert len(a) == len(b)
    for (na, ca, oa, fa), (nb, cb, ob, fb) in zip(a, b):
        assert na == nb
        assert np.array_equal(ca, cb) and np.array_equal(oa, ob)
        for (xa, va, ma), (xb, vb, mb) in zip(fa, fb):
            assert xa == xb and np.array_equal(va, vb)
            assert (ma is None and mb is None) or np.array_equal(ma, mb)


def read_back(path):
    """{layer: (fids, 3D coordinates of all features, {field: values})} read with GDAL."""
    import pyogrio
    import pyogrio.raw
    out = {}
    for name, _ in pyogrio.list_layers(path):
        meta, fids, geoms, values = pyogrio.raw.read(path, layer=name, return_fids=True)
        g = shapely.from_wkb(geoms)
        out[name] = (fids, shapely.get_coordinates(g, include_z=True),
                     dict(zip(meta["fields"], values)))
    return out


def assert_same_files(a, b):
    da, db = read_back(a), read_back(b)
    assert sorted(da) == sorted(db)
    for name in da:
        (fa, ca, va), (fb, cb, vb) = da[name], db[name]
        assert np.array_equal(fa, fb), name           # same fids
        assert np.array_equal(ca, cb), name
        assert list(va) == list(vb)
        for col in va:
            x, y = va[col], vb[col]
            if x.dtype == object:
                assert list(x) == list(y), (name, col)
            else:
                assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), (name, col)
