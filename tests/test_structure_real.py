"""Structure lines on real contours (SPEC §18): no line crosses a contour, every line's Z runs
one way, no valley crosses a ridge, and a valley network that is one on the ground is one."""
import numpy as np
import pytest

from terrain_skeleton.core.geometry import crosses_segments
from terrain_skeleton.core.structure.crossings import proper_crossings


def read_lines(path, layer):
    import pyogrio.raw
    import shapely
    meta, _, wkb, values = pyogrio.raw.read(path, layer=layer)
    fields = dict(zip(meta["fields"], values))
    return [shapely.get_coordinates(g, include_z=True) for g in shapely.from_wkb(wkb)], fields


def segments(lines):
    return (np.concatenate([f[:-1] for f in lines]), np.concatenate([f[1:] for f in lines]))


@pytest.fixture(scope="module", params=[("contours", "olinda_5m_3d.gpkg", None),
                                        ("contours", "baranja_utm34_5m.shp", "elev")],
                ids=["olinda", "baranja"])
def run(request, skeleton_run):
    """The command line's output (the run test_real_data reads too)."""
    *parts, field = request.param
    return skeleton_run(parts, ["--elevation-field", field] if field else [])


def test_no_structure_line_crosses_a_contour(run):
    crust, _ = read_lines(run, "crust")
    ca, cb = segments(crust)
    cz = np.concatenate([np.full(len(c) - 1, c[0, 2]) for c in crust])
    for layer in ("valleys", "ridges"):
        lines, _ = read_lines(run, layer)
        assert len(lines) > 20
        a, b = segments(lines)
        lo, hi = np.minimum(a[:, 2], b[:, 2]), np.maximum(a[:, 2], b[:, 2])
        # a step meets a contour only at a height between its ends' (where it crosses that
        # level); with Z monotone along each line, it crosses each level at most once
        for z in np.unique(cz):
            off = np.flatnonzero((hi < z - 1e-6) | (lo > z + 1e-6))
            on = cz == z
            assert not crosses_segments(a[off, :2], b[off, :2], ca[on, :2], cb[on, :2]).any(), (layer, z)
        falling = layer == "valleys"
        for f in lines:
            dz = np.diff(f[:, 2])
            assert (dz <= 1e-9).all() if falling else (dz >= -1e-9).all()


def test_no_valley_crosses_a_ridge(run):
    va, vb = segments(read_lines(run, "valleys")[0])
    ra, rb = segments(read_lines(run, "ridges")[0])
    i, _ = proper_crossings(va[:, :2], vb[:, :2], ra[:, :2], rb[:, :2])
    assert len(i) == 0


def test_network_fields_consistent(run):
    for layer in ("valleys", "ridges"):
        lines, f = read_lines(run, layer)
        n = len(lines)
        assert (f["line_id"] == np.arange(n)).all()
        raw = np.asarray(f["to_line"], dtype=float)           # (NULL reads as NaN)
        to = np.where(np.isnan(raw), -1, raw).astype(np.int64)
        assert ((to == -1) | ((to >= 0) & (to < n))).all()
        # a valley flows into one that starts where it ends, a ridge into one it shares an
        # end with (SPEC §18, network.next_piece), of an order at least its own
        has = np.flatnonzero(to >= 0)
        if layer == "valleys":
            assert np.allclose([lines[k][-1, :2] for k in has], [lines[t][0, :2] for t in to[has]])
        else:
            for k, t in zip(has, to[has]):
                own, its = lines[k][[0, -1], :2], lines[t][[0, -1], :2]
                assert np.isclose(own[:, None], its[None]).all(axis=2).any(), k
        assert (f["order"][to[has]] >= f["order"][has]).all()
        assert np.allclose(f["z_top"], [f_[:, 2].max() for f_ in lines])
        assert np.allclose(f["z_bottom"], [f_[:, 2].min() for f_ in lines])
        assert (f["levels"] >= 0).all() and (f["area"] > 0).all()
