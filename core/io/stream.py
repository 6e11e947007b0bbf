"""A level source that reads a file by elevation ranges, so that memory follows the largest level.

The command line's source (SPEC §13). Two passes over the file:

1. **Rules pass.** Every feature goes through the input rules (:class:`~.contours.PartCollector`,
   as for any door) in batches of :data:`BATCH_VERTICES` vertices. Of each batch only what the
   run needs before its first level is kept, per part: elevation, feature id, part index, vertex
   count, bounding box and the step lengths that decide whether the part outlasts the merge
   tolerance; the candidates for the convex hull of all samples; the rings of polygons (for
   the elevation-band refusal). The coordinates are dropped.
2. **Level pass.** The levels, in ascending order, are read again in loads of consecutive levels
   (:data:`LOAD_VERTICES` vertices, at least one level) by feature id through pyogrio, and built
   into :class:`~.model.ContourLayer` s exactly as :func:`~..levels.build_layers` builds them.
   The engine asks for each level with its neighbours; two loads are held at a time.

The outcome is the in-memory source's (:class:`~.engine.ContoursSource` over
:func:`~.read_contours`) to the bit: the same levels, origin, extent, hull, report and layers
(tested). Inputs that cannot be re-read by feature id the same way are read whole
(:func:`open_source` decides): ``x y z`` text, points mode, a CRS-less name GDAL cannot be given
(non-UTF-8 bytes), formats without fast reads by id (GeoJSON, CSV, FlatGeobuf, ...), JSON-typed
fields, geometry collections and layers of unknown geometry type, feature ids that are not
non-negative 32-bit integers or are repeated, and layers whose ids pyogrio gives to other
features than fiona (views: the two carry different GDAL versions), found by comparing every
feature's bounding box as pyogrio reads it (one fast pass) with the rules pass's, and by the
file's own catalogue for GeoPackage and SQLite views.

A file edited during the run is refused (``changed while it was read``): every part read again
must have the vertex count, bounding box, elevation and coordinate checksum (an integer sum
over its coordinates' bits and their order) the rules pass saw. File times are not looked at:
SQLite writes its journal back into a GeoPackage without changing the data, and other
programs' lock files come and go. GeoPackage and SQLite views are read whole. A geographic
input is read three times: the rules pass keeps only ids, counts and what the CRS plan needs of
the longitudes; the parts are then read again by id, reprojected, for what the rules pass keeps
of a projected input; then the level pass.
"""
from __future__ import annotations

import collections
import dataclasses
import os

import numpy as np

from ..contours import MAX_COORDINATE, PartCollector, as_elevation
from ..crs import CrsPlan, is_undefined, plan_crs
from ..geometry import ranges
from ..hull import convex_hull, hull_vertices
from ..levels import check_ranges, group_levels
from ..model import ContourLayer, InputError
from ..source import ContoursSource
from . import wkb
from .crs import crs_info as read_crs
from .crs import epsg_wkt, reprojection
from .gdal import short_error
from .vector import (
    LayerInfo,
    NotStreamable,
    collect_features,
    is_xyz,
    number_text_of,
    numeric_fields,
    open_fiona,
    open_layer,
    read_contours,
)

#: the rules pass keeps the coordinates of at most about this many vertices at a time
BATCH_VERTICES = 200_000
#: a load of the level pass holds consecutive levels of about this many vertices (at least one level)
LOAD_VERTICES = 300_000
#: drivers whose features pyogrio reads by id without reading the file from its start
#: (FlatGeobuf is not one: without its spatial index a read by id starts from the beginning)
RANDOM_READ_DRIVERS = {"GPKG", "ESRI Shapefile", "SQLite", "OpenFileGDB", "MapInfo File"}
#: geometry types read level by level (a collection's parts are not re-read the same way)
STREAM_GEOMETRIES = {"LineString", "MultiLineString", "Polygon", "MultiPolygon"}

_PIDX_BITS = 20
#: pyogrio reads feature ids as 32-bit integers
_MAX_FID = 1 << 31


def open_source(path: str, *, layer: str | None = None, elevation_field: str | None = None,
                mode: str = "lines", crs: str | None = None, stream: bool = True):
    """The level source of a file: read by elevation ranges where it can be (see the module),
    else read whole into a :class:`~.engine.ContoursSource`. Both give the same levels."""
    if stream and mode == "lines" and not is_xyz(path):
        try:
            source = StreamSource.open(path, layer=layer, elevation_field=elevation_field, crs=crs)
        except NotStreamable:
            source = None
        if source is not None:
            return source
    return ContoursSource(read_contours(path, layer=layer, elevation_field=elevation_field, mode=mode,
                                           crs=crs), mode=mode)


class _Parts:
    """What the rules pass keeps of each part (one list entry per batch)."""

    def __init__(self):
        self.counts, self.closed, self.z, self.cid, self.pidx = [], [], [], [], []
        self.lo, self.hi, self.crit, self.sums = [], [], [], []
        self.hull_xy, self.hull_part = [], []
        self.ring_xy, self.ring_counts, self.ring_part = [], [], []
        self.n = 0

    def add(self, drained) -> None:
        xy, counts, closed, z, cid, pidx, ring = drained
        m = len(counts)
        if (cid < 0).any() or (cid >= _MAX_FID).any() or (pidx >= (1 << _PIDX_BITS)).any():
            raise NotStreamable("feature ids")
        off = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        starts = off[:-1]
        self.lo.append(np.minimum.reduceat(xy, starts, axis=0))
        self.hi.append(np.maximum.reduceat(xy, starts, axis=0))
        self.crit.append(_critical_steps(xy, counts, off, closed))
        self.sums.append(_checksums(xy, counts))
        for name, value in (("counts", counts), ("closed", closed), ("z", z), ("cid", cid), ("pidx", pidx)):
            getattr(self, name).append(value)
        pid = np.repeat(np.arange(m), counts)
        at = hull_vertices(xy)
        self.hull_xy.append(xy[at])
        self.hull_part.append(pid[at] + self.n)
        if ring.any():
            take = np.repeat(ring, counts)
            self.ring_xy.append(xy[take])
            self.ring_counts.append(counts[ring])
            self.ring_part.append(np.flatnonzero(ring) + self.n)
        self.n += m

    def arrays(self):
        cat = lambda v, empty: np.concatenate(v) if v else empty  # noqa: E731
        return dict(counts=cat(self.counts, np.zeros(0, np.int64)), closed=cat(self.closed, np.zeros(0, bool)),
                    z=cat(self.z, np.zeros(0)), cid=cat(self.cid, np.zeros(0, np.int64)),
                    pidx=cat(self.pidx, np.zeros(0, np.int64)), lo=cat(self.lo, np.zeros((0, 2))),
                    hi=cat(self.hi, np.zeros((0, 2))), crit=cat(self.crit, np.zeros(0)),
                    sums=cat(self.sums, np.zeros(0, np.uint64)))


class DegreeSummary:
    """What the rules pass keeps of a geographic input: each part's feature id and vertex count,
    and of the coordinates only what the CRS plan (:func:`~.crs.plan_crs`) looks at: the extent
    and, per 0.1 degree of longitude (modulo 360), the two longitudes nearest its edges."""

    #: buckets of longitude; the largest gap between longitudes (which centres the UTM zone)
    #: is found exactly when it is wider than one bucket, that is for any input narrower than
    #: 359.9 degrees
    BUCKETS = 3600

    def __init__(self):
        self.cid, self.pidx, self.counts = [], [], []
        self.lo = np.full(2, np.inf)
        self.hi = np.full(2, -np.inf)
        self.at_lo = np.full(self.BUCKETS, np.inf)     # per bucket the smallest longitude mod 360
        self.at_hi = np.full(self.BUCKETS, -np.inf)
        self.raw_lo = np.zeros(self.BUCKETS)            # ... and that longitude as read
        self.raw_hi = np.zeros(self.BUCKETS)
        self.n = 0

    def add(self, drained) -> None:
        xy, counts, closed, z, cid, pidx, ring = drained
        if (cid < 0).any() or (cid >= _MAX_FID).any() or (pidx >= (1 << _PIDX_BITS)).any():
            raise NotStreamable("feature ids")
        self.cid.append(cid)
        self.pidx.append(pidx)
        self.counts.append(counts)
        self.lo = np.minimum(self.lo, xy.min(axis=0))
        self.hi = np.maximum(self.hi, xy.max(axis=0))
        lon = np.mod(xy[:, 0], 360.0)
        b = np.clip((lon * (self.BUCKETS / 360.0)).astype(np.int64), 0, self.BUCKETS - 1)
        for order, best, raw, better in ((np.lexsort((lon, b)), self.at_lo, self.raw_lo, np.less),
                                         (np.lexsort((-lon, b)), self.at_hi, self.raw_hi, np.greater)):
            first = order[np.concatenate([[True], b[order][1:] != b[order][:-1]])]
            bb = b[first]
            win = better(lon[first], best[bb])
            best[bb[win]] = lon[first][win]
            raw[bb[win]] = xy[first[win], 0]
        self.n += len(counts)

    def keys(self) -> np.ndarray:
        return _keys(np.concatenate(self.cid), np.concatenate(self.pidx))

    def summary(self) -> np.ndarray:
        """Points whose extent is the data's and whose longitudes have the data's largest gap."""
        x = np.concatenate([[self.lo[0], self.hi[0]], self.raw_lo[np.isfinite(self.at_lo)],
                            self.raw_hi[np.isfinite(self.at_hi)]])
        y = np.full(len(x), self.lo[1])
        y[1] = self.hi[1]
        return np.column_stack([x, y])

    def batches(self):
        """The feature ids, ascending, in batches of about :data:`BATCH_VERTICES` vertices."""
        cid = np.concatenate(self.cid)
        counts = np.concatenate(self.counts)
        fids, at = np.unique(cid, return_inverse=True)
        per = np.bincount(at.reshape(-1), weights=counts, minlength=len(fids))
        edge = np.searchsorted(np.cumsum(per), np.arange(1, int(per.sum() // BATCH_VERTICES) + 1) * BATCH_VERTICES)
        for chunk in np.split(fids, np.unique(np.minimum(edge + 1, len(fids)))):
            if len(chunk):
                yield chunk


def _critical_steps(xy, counts, off, closed) -> np.ndarray:
    """(m,) per part a length s such that the part certainly outlasts the merge tolerance
    (:meth:`PartCollector.long_enough`) when s > tol: the K-th longest step (K = 2 for a line,
    3 for a ring), or the (K-1)-th when the last step and the closing distance are also longer.
    0 when the part has too few steps: its fate is then decided on its coordinates."""
    m = len(counts)
    n = len(xy)
    pid = np.repeat(np.arange(m), counts)
    step = np.full(n, -np.inf)
    if n > 1:
        step[1:] = np.hypot(*(xy[1:] - xy[:-1]).T)
    step[off[:-1]] = -np.inf                       # no step into a part's first vertex
    order = np.lexsort((-step, pid))               # per part, longest first
    rank = np.arange(n) - np.repeat(off[:-1], counts)
    k = np.where(closed, 3, 2)
    srt = step[order]

    def kth(r):
        out = np.zeros(m)
        sel = rank == r[pid]
        val = srt[sel]
        out[pid[sel]] = np.where(np.isfinite(val), val, 0.0)
        return out

    s_k, s_k1 = kth(k - 1), kth(k - 2)
    last = off[1:] - 1
    last_step = np.where(counts > 1, step[last], -np.inf)
    close = np.hypot(*(xy[last] - xy[off[:-1]]).T)
    return np.maximum(s_k, np.minimum(np.minimum(s_k1, last_step), close)).clip(min=0.0)


@dataclasses.dataclass
class _Load:
    levels: range
    fids: np.ndarray            # features to read (ascending)
    keys: np.ndarray            # (cid << bits | pidx) of the kept parts, by level, then key
    layer_of: np.ndarray        # level of each key (ascending)
    counts: np.ndarray          # vertices of each key's part
    check: np.ndarray           # (k, 5) each part's box (x0, y0, x1, y1) and elevation
    sums: np.ndarray            # (k,) each part's checksum (:func:`_checksums`)


class StreamSource:
    """A level source over a file read by elevation ranges (see the module). Has the
    attributes of :class:`~.engine.ContoursSource` and ``sizes`` (vertices per level)."""

    _path: str
    _info: LayerInfo
    _mode: str
    #: (transform, EPSG, CRS name) where the CRS plan reprojects, else None
    _transform: tuple | None
    _geo_plan: CrsPlan | None
    _loads: list[_Load]

    @classmethod
    def open(cls, path, *, layer=None, elevation_field=None, crs=None) -> "StreamSource":
        try:
            path.encode("utf-8")
        except UnicodeEncodeError:
            raise NotStreamable("file name") from None
        if not os.path.exists(path) or (os.path.isdir(path) and not path.rstrip("/\\").lower().endswith(".gdb")):
            raise NotStreamable("not a file")      # read_contours says why
        if not os.access(path, os.R_OK):
            raise NotStreamable("permission")
        info = open_layer(path, path, layer, elevation_field)
        geometry = info.geometry.replace("3D ", "")
        if (info.driver not in RANDOM_READ_DRIVERS or geometry not in STREAM_GEOMETRIES
                or any(str(t).startswith("json") for t in info.fields.values())):
            raise NotStreamable(info.driver)
        if info.driver in ("GPKG", "SQLite") and _is_view(path, info.layer):
            raise NotStreamable("a view")             # (its ids differ between GDAL versions)
        crs_info = read_crs(crs, path, given=True) if crs else read_crs(info.crs_wkt, path)
        geographic = crs_info is not None and crs_info.geographic
        self = cls.__new__(cls)
        self._path, self._info, self._mode = path, info, "lines"
        self._transform = None
        collect = PartCollector(path, "lines", info.field, numeric_fields(info.fields), field_chosen=info.chosen,
                                number_text=number_text_of(info))
        # geographic input: the rules pass keeps only ids, counts and the longitudes the CRS
        # plan needs; the parts are then read again, reprojected, for the rest
        degrees = DegreeSummary() if geographic else None
        parts = _Parts()

        def keep(c):
            drained = c.drain()
            if drained is not None:
                (parts if degrees is None else degrees).add(drained)

        with open_fiona(path, info) as src:
            collect_features(path, src, info.field, "lines", collect, batch=BATCH_VERTICES, on_batch=keep,
                                collections=False)
        self._geo_plan = None
        if degrees is not None and crs_info is not None:
            if not degrees.n:
                collect.refuse_empty()
            plan = self._geo_plan = plan_crs(crs_info, degrees.summary(), path, "give it with --crs")
            if plan.reproject:
                self._transform = (reprojection(crs_info), plan.target_epsg, crs_info.name)
            projected = _Parts()
            for fids in degrees.batches():             # one iteration per batch of features
                drained = self._read_drained(fids)
                if drained is None:
                    raise InputError(f"{path}: changed while it was read")
                projected.add(drained)
            # the second reader must see the parts the rules pass saw (feature ids of views
            # differ between GDAL versions): else the file is read whole
            if not np.array_equal(np.sort(_keys(np.concatenate(projected.cid), np.concatenate(projected.pidx))),
                                  np.sort(degrees.keys())):
                raise NotStreamable("feature ids")
            parts = projected
        else:
            self._same_ids(parts)
        self._finish(collect, parts, crs_info, crs)
        return self

    def _same_ids(self, parts) -> None:
        """Does pyogrio (the level pass's reader) give each feature id the feature the rules
        pass (fiona) saw? Compared by the features' bounding boxes, which pyogrio reads in
        one fast pass; ids repeated, missing or on other features (a view's ids differ
        between GDAL versions) make the file be read whole (:class:`NotStreamable`)."""
        a = parts.arrays()
        keys = _keys(a["cid"], a["pidx"])
        if len(np.unique(keys)) != len(keys):
            raise NotStreamable("repeated feature ids")
        fid, at = np.unique(a["cid"], return_inverse=True)
        at = at.reshape(-1)
        lo = np.full((len(fid), 2), np.inf)
        hi = np.full((len(fid), 2), -np.inf)
        np.minimum.at(lo, at, a["lo"])
        np.maximum.at(hi, at, a["hi"])
        import warnings
        try:
            from .gdal import pyogrio_module
            pyogrio = pyogrio_module()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                got_fid, bounds = pyogrio.read_bounds(self._info.name, layer=self._info.layer)
        except Exception:
            raise NotStreamable("bounds") from None
        got_fid = np.asarray(got_fid, dtype=np.int64)
        order = np.argsort(got_fid, kind="stable")
        got_fid, bounds = got_fid[order], np.asarray(bounds, dtype=float)[:, order]
        if len(np.unique(got_fid)) != len(got_fid):
            raise NotStreamable("repeated feature ids")
        pos = np.minimum(np.searchsorted(got_fid, fid), max(len(got_fid) - 1, 0))
        if len(got_fid) == 0 or not (got_fid[pos] == fid).all() or \
                not (np.array_equal(bounds[0, pos], lo[:, 0]) and np.array_equal(bounds[1, pos], lo[:, 1])
                     and np.array_equal(bounds[2, pos], hi[:, 0]) and np.array_equal(bounds[3, pos], hi[:, 1])):
            raise NotStreamable("feature ids")

    # -- after the rules pass: the rules that need the whole data, the plan of the loads

    def _finish(self, collect, parts, crs_info, crs):
        path = self._path
        a = parts.arrays()
        counts, closed = a["counts"], a["closed"]
        if not len(counts):
            collect.refuse_empty()
        lo_all, hi_all = a["lo"].min(axis=0), a["hi"].max(axis=0)
        # the CRS plan: for a projected input or none it needs only the extent; a geographic
        # input's was made from its longitudes (the extent here is the reprojected one)
        if self._geo_plan is not None:
            plan = self._geo_plan
        else:
            plan = plan_crs(crs_info, np.array([lo_all, hi_all]), path, "give it with --crs")
        if crs and not is_undefined(self._info.crs_wkt):
            collect.notes.append(f"note: --crs {crs} replaces the input's own CRS")
        elif not crs and not is_undefined(self._info.crs_wkt) and crs_info is None:
            collect.notes.append("warning: the input's CRS could not be read; it is taken as having none")
        big = float(np.abs(np.array([lo_all, hi_all])).max())
        if big > MAX_COORDINATE:
            raise InputError(f"{path}: coordinates up to {big:.3g} are beyond any map "
                             f"(more than {MAX_COORDINATE:g} units from the origin)")
        # parts shorter than the merge tolerance: decided on the kept lengths, and on the
        # coordinates of the few whose lengths do not decide
        tol = PartCollector.skip_tolerance(lo_all, hi_all)
        keep = a["crit"] > tol
        doubt = np.flatnonzero(~keep)
        keys = _keys(a["cid"], a["pidx"])
        if len(doubt):
            got = self._read_parts(np.unique(a["cid"][doubt]))
            at = np.searchsorted(got["keys"], keys[doubt])
            at = np.minimum(at, len(got["keys"]) - 1)
            if len(got["keys"]) == 0 or not (got["keys"][at] == keys[doubt]).all():
                raise InputError(f"{path}: changed while it was read")
            sub_counts = got["counts"][at]
            if not (sub_counts == counts[doubt]).all():
                raise InputError(f"{path}: changed while it was read")
            starts = got["off"][at]
            take = ranges(starts, sub_counts)
            sub_off = np.concatenate([[0], np.cumsum(sub_counts)]).astype(np.int64)
            keep[doubt] = PartCollector.long_enough(got["xy"][take], sub_off, closed[doubt], tol)
        collect.skip_short(keep, closed)
        # elevation bands: the rings of polygons, kept parts only
        if parts.ring_part:
            ring_part = np.concatenate(parts.ring_part)
            ring_counts = np.concatenate(parts.ring_counts)
            ring_xy = np.concatenate(parts.ring_xy)
            rk = keep[ring_part]
            take = np.repeat(rk, ring_counts)
            collect.refuse_bands(ring_xy[take], ring_counts[rk], a["z"][ring_part][rk], np.ones(int(rk.sum()), bool))
            del ring_xy
        kept = np.flatnonzero(keep)
        lo, hi = a["lo"][kept].min(axis=0), a["hi"][kept].max(axis=0)
        z = a["z"][kept]
        check_ranges(lo, hi, z.min(), z.max())                 # build_layers' checks
        notes = (f"warning: {plan.warning}",) if plan.warning else ()
        levels, layer_of = group_levels(z)
        report = dataclasses.replace(collect.report(len(kept), int(counts[kept].sum())), crs=plan.message,
                                     unit=plan.unit, notes=notes + tuple(collect.notes))
        self.report = dataclasses.replace(report, levels=len(levels))
        self.origin = lo
        self.extent = (lo - lo, hi - lo)
        self.elevations = np.array([float(v) for v in levels])
        self.crs_wkt = crs_info.wkt if (crs_info is not None and plan.output == "source") else None
        self.reprojected_to = None
        if plan.reproject and plan.target_epsg is not None:
            self.crs_wkt = epsg_wkt(plan.target_epsg)
            self.reprojected_to = f"EPSG:{plan.target_epsg}"
        self.metres_per_unit = plan.metres_per_unit
        # the loads: consecutive levels, about LOAD_VERTICES vertices each
        kcounts = counts[kept]
        self.sizes = np.bincount(layer_of, weights=kcounts, minlength=len(levels)).astype(np.int64).tolist()
        kkeys, kcid = keys[kept], a["cid"][kept]
        # what the level pass must find again: each part's box and elevation
        check = np.column_stack([a["lo"][kept], a["hi"][kept], a["z"][kept]])
        self._sums = a["sums"][kept]
        self._loads, self._load_of = [], np.zeros(len(levels), dtype=np.int64)
        start, total = 0, 0
        for li, size in enumerate(self.sizes):          # one iteration per level
            if li > start and total + size > LOAD_VERTICES:
                self._add_load(range(start, li), layer_of, kkeys, kcid, kcounts, check, self._sums)
                start, total = li, 0
            total += size
        self._add_load(range(start, len(levels)), layer_of, kkeys, kcid, kcounts, check, self._sums)
        self._cache = collections.OrderedDict()
        # the hull of all samples from the batches' hull vertices; when a part left out held
        # some of them, points inside its batch's hull may be on the hull of what is kept: the
        # kept parts are then read once more for it (rare: a tiny part on the data's outline)
        hull_part = np.concatenate(parts.hull_part)
        if keep[hull_part].all():
            self.hull = convex_hull(np.concatenate(parts.hull_xy) - lo)
        else:
            cands = []
            for load in self._loads:                 # one iteration per load
                xy = np.concatenate([lay.xy for lay in self._layers_of(load).values()])
                cands.append(xy[hull_vertices(xy)])
            self.hull = convex_hull(np.concatenate(cands))

    def _add_load(self, levels, layer_of, keys, cid, counts, check, sums):
        sel = (layer_of >= levels.start) & (layer_of < levels.stop)
        # parts of a level in the order of their ids, as build_layers: keys ascend by (id, part)
        order = np.lexsort((keys[sel], layer_of[sel]))
        self._load_of[levels.start:levels.stop] = len(self._loads)
        self._loads.append(_Load(levels, np.unique(cid[sel]), keys[sel][order], layer_of[sel][order],
                                 counts[sel][order], check[sel][order], sums[sel][order]))

    # -- the level pass

    def _read_parts(self, fids: np.ndarray):
        """The parts of features ``fids`` through the input rules, by key (ascending)."""
        drained = self._read_drained(fids)
        if drained is None:
            return dict(keys=np.zeros(0, np.int64), counts=np.zeros(0, np.int64), off=np.zeros(1, np.int64),
                        xy=np.zeros((0, 2)), closed=np.zeros(0, bool), cid=np.zeros(0, np.int64),
                        pidx=np.zeros(0, np.int64), z=np.zeros(0), lo=np.zeros((0, 2)), hi=np.zeros((0, 2)),
                        sums=np.zeros(0, np.uint64))
        xy, counts, closed, z, cid, pidx, ring = drained
        keys = _keys(cid, pidx)
        order = np.argsort(keys, kind="stable")
        off = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        lo = np.minimum.reduceat(xy, off[:-1], axis=0)       # (every part has vertices)
        hi = np.maximum.reduceat(xy, off[:-1], axis=0)
        sums = _checksums(xy, counts)
        return dict(keys=keys[order], counts=counts[order], off=off[:-1][order], xy=xy, closed=closed[order],
                    cid=cid[order], pidx=pidx[order], z=z[order], lo=lo[order], hi=hi[order], sums=sums[order])

    def _read_drained(self, fids: np.ndarray):
        """The parts of features ``fids`` through the input rules, as
        :meth:`PartCollector.drain` gives them, reprojected by the CRS plan; None if none."""
        info = self._info
        import warnings
        try:
            from .gdal import pyogrio_module
            pyogrio = pyogrio_module()
            with warnings.catch_warnings():              # (said once by the rules pass)
                warnings.simplefilter("ignore")
                meta, got_fids, geoms, values = pyogrio.raw.read(
                    info.name, layer=info.layer, fids=np.asarray(fids, dtype=np.int64),
                    columns=[info.field] if info.field else [], return_fids=True)
        except Exception as exc:
            raise InputError(f"{self._path}: cannot read layer {info.layer!r} ({short_error(exc)})") from None
        if info.field and (len(values) != 1 or list(meta["fields"]) != [info.field]):
            raise InputError(f"{self._path}: changed while it was read")
        collect = PartCollector(self._path, "lines", info.field, numeric_fields(info.fields))
        zs = values[0].tolist() if info.field else [None] * len(geoms)
        for fid, g, zv in zip(got_fids.tolist(), geoms, zs):      # one iteration per feature
            if g is None:
                continue
            z_attr = as_elevation(self._path, info.field, fid, zv) if info.field else None
            # empty members are parts too, as fiona gives them: the part numbers must agree
            collect.add(fid, wkb.parse(g, keep_empty=True), z_attr)
        drained = collect.drain()
        if drained is None or self._transform is None:
            return drained
        transform, epsg, name = self._transform
        xy = np.asarray(transform(drained[0], epsg), dtype=float).reshape(-1, 2)
        if not np.isfinite(xy).all():
            raise InputError(f"{self._path}: coordinates outside the valid range of {name}")
        return (xy,) + tuple(drained[1:])

    def _layers_of(self, load: _Load) -> dict:
        changed = InputError(f"{self._path}: changed while it was read")
        got = self._read_parts(load.fids)
        at = np.searchsorted(got["keys"], load.keys)
        at = np.minimum(at, max(len(got["keys"]) - 1, 0))
        if len(got["keys"]) == 0 or not (got["keys"][at] == load.keys).all() or \
                not (got["counts"][at] == load.counts).all():
            raise changed
        if not np.array_equal(np.column_stack([got["lo"][at], got["hi"][at], got["z"][at]]), load.check) or \
                not np.array_equal(got["sums"][at], load.sums):
            raise changed
        out = {}
        bounds = np.searchsorted(load.layer_of, np.arange(load.levels.start, load.levels.stop + 1))
        for j, li in enumerate(load.levels):            # one iteration per level
            sel = at[bounds[j]:bounds[j + 1]]
            c = got["counts"][sel]
            take = ranges(got["off"][sel], c)
            lay_off = np.concatenate([[0], np.cumsum(c)])
            out[li] = ContourLayer(float(self.elevations[li]), li, got["xy"][take] - self.origin, lay_off,
                                   got["closed"][sel], got["cid"][sel], got["pidx"][sel])
        return out

    def __len__(self) -> int:
        return len(self.elevations)

    def level(self, i: int) -> ContourLayer:
        j = int(self._load_of[i])
        if j not in self._cache:
            self._cache[j] = self._layers_of(self._loads[j])
            while len(self._cache) > 2:          # the engine's window spans at most two loads
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(j)
        return self._cache[j][i]


def _is_view(path: str, layer: str) -> bool:
    """Is ``layer`` of the SQLite file ``path`` (a GeoPackage) a view? Unknown: True."""
    import sqlite3
    import urllib.parse
    try:
        uri = "file:" + urllib.parse.quote(os.path.abspath(path)) + "?mode=ro"
        con = sqlite3.connect(uri, uri=True)
        try:
            row = con.execute("SELECT type FROM sqlite_master WHERE name = ? COLLATE NOCASE", (layer,)).fetchone()
        finally:
            con.close()
    except sqlite3.Error:
        return True
    return row is None or row[0] != "table"


def _checksums(xy: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """(m,) uint64 per part, of its coordinates' bits and their order: integer sums, so the
    same part gives the same number in whatever array it is read (a vertex moved inside the
    part's box, with the same count, changes it)."""
    n = len(xy)
    if n == 0:
        return np.zeros(len(counts), dtype=np.uint64)
    bits = np.ascontiguousarray(xy, dtype=float).view(np.uint64).reshape(n, 2)
    off = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    j = (np.arange(n) - np.repeat(off[:-1], counts)).astype(np.uint64)
    with np.errstate(over="ignore"):
        h = (bits[:, 0] * np.uint64(0x9E3779B97F4A7C15) + (bits[:, 1] ^ (bits[:, 1] >> np.uint64(29)))
             * np.uint64(0xBF58476D1CE4E5B9)) * (j * np.uint64(2) + np.uint64(1))
    return np.add.reduceat(h, off[:-1])


def _keys(cid, pidx) -> np.ndarray:
    return (np.asarray(cid, dtype=np.int64) << _PIDX_BITS) | np.asarray(pidx, dtype=np.int64)
