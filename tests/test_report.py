"""The typed run report: counts from the stages, and the same lines for both doors."""
import numpy as np

from terrain_skeleton.core.levels import build_layers
from terrain_skeleton.core.model import Params
from terrain_skeleton.core.report import LevelReport, ReadReport, RunReport, is_warning, run_report
from terrain_skeleton.core.skeleton.run import compute_skeleton
from terrain_skeleton.core.source import ContoursSource


def _square(x0, y0, side, n_side=5):
    t = np.linspace(0, 1, n_side, endpoint=False)
    edges = [np.column_stack([x0 + side * t, np.full(n_side, y0)]),
             np.column_stack([np.full(n_side, x0 + side), y0 + side * t]),
             np.column_stack([x0 + side * (1 - t), np.full(n_side, y0 + side)]),
             np.column_stack([np.full(n_side, x0), y0 + side * (1 - t)])]
    return np.concatenate(edges)


def test_level_reports_are_typed_and_sum_up():
    # two nested squares on two levels: 20 vertices each, no piece to join
    a, b = _square(0, 0, 100), _square(25, 25, 50)
    xy = np.concatenate([a, b])
    offsets = np.array([0, 20, 40])
    layers, origin = build_layers(xy, offsets, np.array([True, True]), np.array([10.0, 20.0]),
                                  np.array([1, 2]), np.array([0, 0]))
    result = compute_skeleton(ContoursSource.from_layers(layers, origin), Params(threshold=0.0))
    reports = [lay.report for lay in result.layers]
    assert all(isinstance(r, LevelReport) for r in reports)
    assert [r.elevation for r in reports] == [10.0, 20.0] and [r.index for r in reports] == [0, 1]
    assert [r.parts for r in reports] == [1, 1]
    # the densification and the medial sampling only add: the samples are the 20 vertices plus
    # what each added
    assert all(r.samples == 20 + r.added_samples + r.medial_samples for r in reports)
    assert all(r.kept_branches == len(lay.kept) for r, lay in zip(reports, result.layers))
    rep = run_report(ReadReport(source="squares", features=2, parts=2, vertices=40), result)
    assert rep.read.levels == 2
    assert rep.total("kept_branches") == sum(len(lay.kept) for lay in result.layers)
    text = "\n".join(rep.lines())
    assert "read 2 contour parts (40 vertices) on 2 levels from 2 features of squares" in text
    assert f"{rep.total('kept_branches')} kept and {rep.total('pruned_branches')} pruned branches" in text
    assert f"{len(result.arcs.upper)} arcs" in text


def test_report_lines_name_skips_and_skipped_levels():
    read = ReadReport(source="f.shp", features=5, parts=3, vertices=30, levels=2,
                      skipped=(("zero-length lines", 2),), mode="lines")
    levels = (LevelReport(10.0, 0, parts=2, joined_pieces=1),
              LevelReport(20.0, 1, parts=1, skipped="fewer than three distinct samples"))
    lines = RunReport(read, levels).lines()
    warnings = [line for line in lines if is_warning(line)]
    assert warnings == ["warning: skipped 2 zero-length lines",
                        "warning: level 20 has no skeleton: fewer than three distinct samples"]
    assert "joined 1 line pieces to the contours they continue" in lines
    # after reading, a door prints only the rest
    assert not any(line.startswith("read ") for line in RunReport(read, levels).lines(include_read=False))


def test_level_report_of_ignores_unknown_counts():
    r = LevelReport.of(5.0, 3, parts=4, something_else=7, skipped="why")
    assert (r.elevation, r.index, r.parts, r.skipped) == (5.0, 3, 4, "why")


def test_the_read_says_where_the_elevations_come_from():
    from_z = ReadReport(source="c.gpkg", features=3, parts=3, vertices=30, levels=2).lines()
    assert "elevations from the geometries' Z" in from_z
    by_field = ReadReport(source="c.gpkg", features=3, field="elev").lines()
    assert "elevation field 'elev'" in by_field and not any("geometries' Z" in s for s in by_field)
