"""What the structure lines hold while the levels pass (core/structure/builder.py, nodes.py,
SPEC §18): beyond the previous level nothing in memory grows with the levels added; what
every level leaves for the lines (nodes, contour segments, spacings) waits on disk and comes
back as it went in."""
import os

import numpy as np
import pytest

from terrain_skeleton.core import Params, io
from terrain_skeleton.core.skeleton.run import compute_skeleton
from terrain_skeleton.core.source import ContoursSource
from terrain_skeleton.core.structure import StructureBuilder
from terrain_skeleton.core.structure.nodes import DiskColumn

from paths import ROOT

DEMO = os.path.join(ROOT, "data", "baranja_contours_10m.gpkg")


def array_bytes(obj, skip=(), seen=None) -> int:
    """Bytes of the numpy arrays reachable from ``obj`` (attributes, containers), not through
    the objects in ``skip``."""
    seen = set() if seen is None else seen
    if id(obj) in seen or any(obj is s for s in skip):
        return 0
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        return obj.nbytes
    if isinstance(obj, dict):
        items = list(obj.values())
    elif isinstance(obj, (list, tuple, set)):
        items = list(obj)
    elif hasattr(obj, "__dict__"):
        items = list(vars(obj).values())
    else:
        items = []
    return sum(array_bytes(x, skip, seen) for x in items)


@pytest.fixture(scope="module")
def levels():
    demo = io.read_contours(DEMO, elevation_field="elev", log=lambda m: None)
    return compute_skeleton(ContoursSource(demo), Params(), spheres=False).layers


def test_the_builder_holds_only_the_previous_level_in_memory(levels):
    # the lines need every level's nodes, contour segments and spacings after the last level:
    # held in memory they made the run's memory follow the data set, not its largest level
    builder = StructureBuilder()
    held = []
    for level in levels:
        builder.add(level)
        held.append(array_bytes(builder, skip=(builder._prev,)))
    assert len(levels) > 5 and builder.valleys.n > 0 and builder.ridges.n > 0
    assert held == [0] * len(levels)
    valleys, ridges, _ = builder.finish()
    assert len(valleys) > 0 and len(ridges) > 0


def test_a_disk_column_gives_back_its_chunks_in_order():
    column = DiskColumn()
    parts = [np.arange(6, dtype=np.int32).reshape(3, 2), np.zeros((0, 2), dtype=np.int32),
             np.array([[2 ** 40, -1]], dtype=np.int64), np.array([[7, 8]], dtype=np.int32)]
    for p in parts:
        column.append(p)
    out = column.read()
    assert out.dtype == np.int64 and out.tolist() == [[0, 1], [2, 3], [4, 5], [2 ** 40, -1], [7, 8]]
    column.append(np.array([1.5, 2.5]))
    column.append(None, (3,))                       # three zeros, stored as nothing
    column.append(np.array([4.0]))
    assert column.read(np.float64, keep=True).tolist() == [1.5, 2.5, 0.0, 0.0, 0.0, 4.0]    # kept: again
    assert column.read(np.float64).tolist() == [1.5, 2.5, 0.0, 0.0, 0.0, 4.0]
    assert column.read(np.float64, (2,)).shape == (0, 2)      # read once: empty after


def test_a_disk_column_goes_only_to_a_process_being_started():
    # pickled for anything else it would arrive without its file: refused, not emptied
    import pickle
    column = DiskColumn()
    assert pickle.loads(pickle.dumps(column)).read().size == 0      # (no file: nothing to lose)
    column.append(np.arange(3.0))
    with pytest.raises(TypeError, match="process being started"):
        pickle.dumps(column)
    assert column.read().tolist() == [0.0, 1.0, 2.0]
