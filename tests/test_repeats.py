"""A level drawn twice is the level drawn once: repeated features and overlapping pieces
(core/skeleton/sampling.drop_repeats) give exactly the skeleton of the contours drawn once."""

import numpy as np
import pytest

from terrain_skeleton.core import Params, io
from terrain_skeleton.core.model import ContourLayer
from terrain_skeleton.core.skeleton.run import run_skeleton
from terrain_skeleton.core.skeleton.sampling import drop_repeats, join_pieces
from terrain_skeleton.core.source import ContoursSource

from collect import Collect, same_tables, signature
from paths import DEMO

TOL = 1e-9


def _layer(parts, closed):
    xy = np.concatenate([np.asarray(p, dtype=float) for p in parts])
    offsets = np.concatenate([[0], np.cumsum([len(p) for p in parts])]).astype(np.int64)
    m = len(parts)
    return ContourLayer(100.0, 0, xy, offsets, np.asarray(closed), np.arange(m, dtype=np.int64),
                        np.zeros(m, dtype=np.int64))


def _square(n=8, size=10.0, shift=(0.0, 0.0)):
    t = np.linspace(0.0, 1.0, n, endpoint=False)
    side = [np.column_stack([t, 0 * t]), np.column_stack([1 + 0 * t, t]),
            np.column_stack([1 - t, 1 + 0 * t]), np.column_stack([0 * t, 1 - t])]
    return np.concatenate(side) * size + shift


def test_a_ring_drawn_again_reversed_from_another_vertex_is_dropped():
    ring = _square()
    again = np.roll(ring[::-1], 5, axis=0)
    out, dropped, trimmed = drop_repeats(_layer([ring, again], [True, True]), TOL)
    assert (dropped, trimmed) == (1, 0)
    assert out.n_parts == 1 and np.array_equal(out.xy, ring) and out.contour_id.tolist() == [0]


def test_an_open_line_drawn_twice_keeps_the_first():
    line = _square()[:12]
    out, dropped, _ = drop_repeats(_layer([line, line[::-1]], [False, False]), TOL)
    assert dropped == 1 and np.array_equal(out.xy, line)


def test_pieces_overlapping_at_their_ends_are_cut_and_then_joined():
    line = np.column_stack([np.arange(21.0), np.sin(np.arange(21.0))])
    a, b = line[:11], line[8:]                  # b draws a's last two segments again
    out, dropped, trimmed = drop_repeats(_layer([a, b], [False, False]), TOL)
    # b has more segments, so it keeps the shared stretch and a ends where b starts (vertex 8)
    assert (dropped, trimmed) == (0, 1)
    assert np.array_equal(out.xy[out.offsets[0]:out.offsets[1]], line[:9])
    joined, n = join_pieces(out, TOL)
    assert n == 1 and joined.n_parts == 1
    got = joined.xy if np.array_equal(joined.xy[0], line[0]) else joined.xy[::-1]
    assert np.array_equal(got, line)


def test_rings_touching_along_a_stretch_are_left_as_they_are():
    a = _square()
    b = _square(shift=(10.0, 0.0))              # shares the side x = 10 with a
    layer = _layer([a, b], [True, True])
    out, dropped, trimmed = drop_repeats(layer, TOL)
    assert out is layer and (dropped, trimmed) == (0, 0)


def _write_like(src_path, dst_path, features):
    import fiona
    with fiona.open(src_path) as src:
        meta = dict(driver="GPKG", schema=src.schema, crs_wkt=src.crs_wkt)
    with fiona.open(dst_path, "w", layer="contours", **meta) as dst:
        for geom, props in features:
            dst.write({"geometry": geom, "properties": props})
    return str(dst_path)


@pytest.fixture(scope="module")
def demo_features():
    """The demo's features of six levels (the lines of a real contour file)."""
    import fiona
    with fiona.open(DEMO) as src:
        feats = [(dict(f.geometry.items()) if hasattr(f.geometry, "items") else
                  {"type": f.geometry.type, "coordinates": f.geometry.coordinates}, dict(f.properties))
                 for f in src]
    levels = sorted({p["elev"] for _, p in feats})[4:10]
    return [(g, p) for g, p in feats if p["elev"] in levels]


def _run(path):
    w = Collect()
    report = run_skeleton(ContoursSource(io.read_contours(path, elevation_field="elev")), Params(), w)
    return w, report


def test_every_feature_of_a_real_file_twice_gives_the_same_output(tmp_path, demo_features):
    once = _write_like(DEMO, tmp_path / "once.gpkg", demo_features)
    # the copies come after the originals, reversed and (rings) from another vertex
    copies = []
    for geom, props in demo_features:
        coords = geom["coordinates"]
        if geom["type"] == "LineString":
            c = list(coords)[::-1]
            if c[0] == c[-1]:
                c = c[3:-1] + c[:4]
            copies.append(({"type": "LineString", "coordinates": c}, props))
        else:
            copies.append((geom, props))
    twice = _write_like(DEMO, tmp_path / "twice.gpkg", demo_features + copies)
    w1, r1 = _run(once)
    w2, r2 = _run(twice)
    same_tables(signature(w1.tables), signature(w2.tables))
    assert r2.total("repeated_parts") == len(demo_features) and r1.total("repeated_parts") == 0
    assert r1.total("kept_branches") == r2.total("kept_branches") > 0
    assert any("repeat other parts of their level" in line for line in r2.lines())


def test_a_real_file_cut_into_overlapping_pieces_gives_the_same_output(tmp_path, demo_features):
    """Every long contour cut in two: pieces that meet at a vertex and pieces that both draw
    three segments there give the same skeleton."""
    k = 3
    meet, overlap = [], []
    for geom, props in demo_features:
        c = list(geom["coordinates"])
        if geom["type"] != "LineString" or len(c) < 4 * k + 4:
            meet.append((geom, props))
            overlap.append((geom, props))
            continue
        i = len(c) // 2
        ring = c[0] == c[-1]
        for pieces, out in (([c[:i + 1], c[i:]], meet),
                            ([c[:i + 1 + k], c[i:] + (c[1:1 + k] if ring else [])], overlap)):
            out.extend(({"type": "LineString", "coordinates": p}, props) for p in pieces)
    w1, r1 = _run(_write_like(DEMO, tmp_path / "meet.gpkg", meet))
    w2, r2 = _run(_write_like(DEMO, tmp_path / "overlap.gpkg", overlap))
    same_tables(signature(w1.tables), signature(w2.tables))
    assert r2.total("trimmed_parts") > 0 and r1.total("trimmed_parts") == 0
    assert r1.total("joined_pieces") == r2.total("joined_pieces") > 0
